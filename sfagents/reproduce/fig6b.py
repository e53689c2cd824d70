"""Fig. 6B: GPE + GPI of sets that grow one policy at a time, Pi4 to Pi42513, on 19 tasks.

Runs: sf_12, sf_34 and sf_5 (Fig. 6A's sets), and gpi_6b, which grows its sets from
policies cut out of them and evaluates them; fig6.py has what this figure shares with
Fig. 6A.
"""

from __future__ import annotations

import os

from sfagents.reproduce import fig6, stats
from sfagents.reproduce.common import read_results
from sfagents.reproduce.plan import Budget, Job

DROP = 0.05  # how far the mean over tasks may fall as a policy is added


def jobs(b: Budget, runs: str) -> list[Job]:
    return fig6.jobs(b, runs, "6b")


def collect(runs: str) -> dict:
    """fig6.collect's, and under "steps" each added policy's change of the mean over the
    19 tasks: the paired difference over seeds (the grown sets share their seeds' SFs)."""
    out = fig6.collect(runs, "6b")
    sets = read_results(os.path.join(runs, "gpi_6b"))["sets"]
    names = list(sets)
    if all("seed_task_means" in s for s in sets.values()):  # runs from before: without
        out["steps"] = {
            f"{a} -> {b}": stats.paired_difference(
                sets[b]["seed_task_means"], sets[a]["seed_task_means"]
            )._asdict()
            for a, b in zip(names, names[1:], strict=False)
        }
    return out


def draw(runs: str, out_dir: str) -> list[str]:
    return fig6.draw(runs, out_dir, "6b")


def _claim(means: dict[str, float], f: dict) -> str:
    """Whether the mean over tasks never drops (by more than DROP) as the set grows: each
    step's paired difference over seeds above -DROP at 95% (`stats.above`)."""
    steps = {k: stats.above(stats.Interval(**v), -DROP) for k, v in f.get("steps", {}).items()}
    words = [s.split(" (")[0] for s in steps.values()]
    if not words:
        overall = "n/a (its gpi_eval run kept no per-seed scores)"
    elif "**no**" in words:
        overall = "**no**"
    else:
        overall = "yes" if all(w == "yes" for w in words) else "not shown"
    return (
        "Paper: generalization depends on the set, and a set that grows covers more of "
        f"the task space. Mean over tasks never drops by more than {DROP} as policies are "
        f"added, each step's change with its 95% interval over seeds: {overall}"
        + "".join(f"; {k}: {v}" for k, v in steps.items())
        + "."
    )


def section(f: dict) -> list[str]:
    origin = (
        "Each set is grown by adding, in the order named, policies cut from the sets "
        "trained together: pi_1, pi_2 from `sf_12`, pi_3, pi_4 from `sf_34`, pi_5 from `sf_5`."
    )
    return fig6.section(f, "6b", "growing sets", origin, _claim)
