"""Fig. 6B: GPE + GPI of sets that grow one policy at a time, Pi4 to Pi42513, on 19 tasks.

Runs: sf_12, sf_34 and sf_5 (Fig. 6A's sets), and gpi_6b, which grows its sets from
policies cut out of them and evaluates them; fig6.py has what this figure shares with
Fig. 6A.
"""

from __future__ import annotations

from sfagents.reproduce import fig6
from sfagents.reproduce.common import verdict
from sfagents.reproduce.plan import Budget, Job


def jobs(b: Budget, runs: str) -> list[Job]:
    return fig6.jobs(b, runs, "6b")


def collect(runs: str) -> dict:
    return fig6.collect(runs, "6b")


def draw(runs: str, out_dir: str) -> list[str]:
    return fig6.draw(runs, out_dir, "6b")


def _claim(means: dict[str, float]) -> str:
    """Whether the mean over tasks never drops (by more than 0.05) as the set grows."""
    m = list(means.values())
    grows = all(a <= b + 0.05 for a, b in zip(m, m[1:], strict=False))
    return (
        "Paper: generalization depends on the set, and a set that grows covers more of "
        f"the task space. Mean over tasks never drops as policies are added: {verdict(grows)}."
    )


def section(f: dict) -> list[str]:
    origin = (
        "Each set is grown by adding, in the order named, policies cut from the sets "
        "trained together: pi_1, pi_2 from `sf_12`, pi_3, pi_4 from `sf_34`, pi_5 from `sf_5`."
    )
    return fig6.section(f, "6b", "growing sets", origin, _claim)
