"""What Figs. 6A and 6B share (each has its own module: fig6a.py, fig6b.py).

Both evaluate GPE + GPI of sets of policies zero shot on the 19 tasks at angles -90 to
180 degrees (protocol 4.3), from the same three SF runs:
  sf_12, sf_34, sf_5   the disjoint sets of Fig. 6A, each trained together (protocol 2: 20,000
                       episodes each, so 10,000 per policy in sf_12 and sf_34). The
                       report does not read their final scores (sf_12's is Fig. 5A's),
                       so sf_34 and sf_5 skip the final evaluation.
  gpi_6a, gpi_6b       one evaluation run per figure (`gpi_eval ... sets=cut`), which
                       evaluates its sets and draws its figure. Fig. 6B's sets are
                       grown by adding libraries, with policies cut out of the three
                       runs (protocol section 4.5, `library.select`): Pi42513 is
                       sf_34[pi_4] + sf_12[pi_2] + sf_5 + sf_12[pi_1] + sf_34[pi_3].
Three training runs serve all eight sets, and every policy had at least its 10,000
episodes.
"""

from __future__ import annotations

import os
import shutil

import numpy as np

from sfagents import atomic
from sfagents.reproduce.common import fmt, read_results
from sfagents.reproduce.plan import Budget, Job, sf_12, sf_library

TRAINED = ("34", "5")  # the SF runs besides sf_12 (gpi_eval's `TRAINED` sets)


def jobs(b: Budget, runs: str, figure: str) -> list[Job]:
    """The three SF runs and `figure`'s evaluation run, gpi_<figure>."""
    eval_flags = " ".join(f for f in (b.xla_flags, b.eval_xla_flags) if f)
    return [
        sf_12(b),
        *[sf_library(b, n, read_final=False) for n in TRAINED],
        Job(
            f"gpi_{figure}",
            f"gpi_eval.py:figure={figure},root={runs},sets=cut",
            (f"gpi_eval.num_episodes={b.gpi_episodes}",),
            ("sf_12", *(f"sf_{n}" for n in TRAINED)),
            xla_flags=eval_flags,
        ),
    ]


def collect(runs: str, figure: str) -> dict:
    """Per set, its return on each task ({angle_deg, mean, sem, ...}), and under "w3" its
    score on w3."""
    res = read_results(os.path.join(runs, f"gpi_{figure}"))
    out = {
        name: [{"angle_deg": a, **t} for a, t in zip(res["angles_deg"], s["tasks"], strict=True)]
        for name, s in res["sets"].items()
    }
    out["w3"] = {name: s["w3"] for name, s in res["sets"].items()}
    return out


def draw(runs: str, out_dir: str, figure: str) -> list[str]:
    """The figure that the evaluation run drew, copied beside the report."""
    target = os.path.join(out_dir, f"fig{figure}.png")
    with atomic.replace(target, ".png.tmp") as tmp:
        shutil.copyfile(os.path.join(runs, f"gpi_{figure}", f"fig{figure}.png"), tmp)
    return [target]


def section(f: dict, figure: str, title: str, origin: str, claim) -> list[str]:
    """The figure's report section: a table of the sets' returns per task, their means
    over tasks, and `claim(means, f)` (the paper's claim against those means, by set, and
    whatever else the figure collected)."""
    sets = [n for n in f if n not in ("w3", "steps")]
    angles = [p["angle_deg"] for p in f[sets[0]]]
    lines = [
        f"## Fig. {figure.upper()}: GPE + GPI on 19 tasks, {title}",
        "",
        "Zero-shot GPE + GPI of each set on the tasks at angles -90 to 180 degrees "
        f"(protocol 4.3). {origin} Mean return per task:",
        "",
        "| set | w3 | " + " | ".join(f"{a}°" for a in angles) + " |",
        "|---|---|" + "---|" * len(angles),
    ]
    for name in sets:
        lines.append(
            f"| {name} | {fmt(f['w3'][name])} | "
            + " | ".join(f"{p['mean']:.2f}" for p in f[name])
            + " |"
        )
    mean_all = {n: float(np.mean([p["mean"] for p in f[n]])) for n in sets}
    return lines + [
        "",
        "Mean over the 19 tasks: " + ", ".join(f"{n} {v:.2f}" for n, v in mean_all.items()),
        "",
        claim(mean_all, f),
        "",
        f"![Fig. {figure.upper()}](fig{figure}.png)",
        "",
    ]
