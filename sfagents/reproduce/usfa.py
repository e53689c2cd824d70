"""Universal successor features and constrained GPI (issue 24) against the SF library sets.

Opt-in (`--figures=usfa`); docs/usfa.md has the setting.

Scavenger, Fig. 6's protocol:
  sf_12, sf_34, sf_5   Fig. 6A's SF sets (shared with fig6a.py).
  usfa_12_<z>          a USFA of Pi12's tasks w1, w2 with Pi12's budget, per z distribution
                       (sfagents/configs/sf_library.py `Z_DISTRIBUTIONS`: tasks, gaussian, wide).
  gpi_usfa             every set and USFA by GPI and by constrained GPI on the 19 tasks
                       (gpi_eval.constrained), with the polar plot figusfa.png.
Four-Room, SFOLS's protocol (gamma 0.95, the 33 test tasks against their exact optima):
  four_room_sf         the SFs of the three one-hot tasks (shared with mo.py).
  four_room_usfa       a USFA of the same tasks with the same budget.
  four_room_gpi_usfa   both by GPI and by constrained GPI on the test tasks.
"""

from __future__ import annotations

import os
import shutil

import numpy as np

from sfagents import atomic, metrics
from sfagents.reproduce import mo
from sfagents.reproduce.common import fmt, read_results
from sfagents.reproduce.plan import Budget, Job, library, sf_12, sf_library, training

OPT_IN = True  # not in the default plan: `--figures=usfa` (or all,usfa)
Z = ("tasks", "gaussian", "wide")
SETS = ("12", "34", "5")


def jobs(b: Budget, runs: str) -> list[Job]:
    usfa = [
        Job(
            f"usfa_12_{z}",
            f"sf_library.py:policies=12,agent=usfa,z={z}",
            tuple(training(b, b.sf_episodes, 20_000, read_final=False)),
        )
        for z in Z
    ]
    named = [(f"Pi{n}", f"sf_{n}") for n in SETS] + [(f"USFA_{z}", f"usfa_12_{z}") for z in Z]
    libraries = ",".join(f"'{name}={library(runs, job)}'" for name, job in named)
    evaluation = (
        f"gpi_eval.libraries=({libraries})",
        "gpi_eval.constrained=True",
        "gpi_eval.figure=usfa",
        f"gpi_eval.num_episodes={b.gpi_episodes}",
    )
    four_room = mo.training_job(b, "four_room", "sf"), mo.training_job(b, "four_room", "usfa")
    four_room_libs = (
        f"library={library(runs, 'four_room_sf')},usfa={library(runs, 'four_room_usfa')}"
    )
    return [
        sf_12(b),
        *[sf_library(b, n, read_final=False) for n in SETS[1:]],
        *usfa,
        Job("gpi_usfa", "gpi_eval.py:figure=6a", evaluation, tuple(job for _, job in named)),
        *four_room,
        Job(
            "four_room_gpi_usfa",
            f"mo_env.py:env=four_room,agent=gpi,{four_room_libs}",
            ("gpi_eval.constrained=True",),
            ("four_room_sf", "four_room_usfa"),
            xla_flags=mo.OPTIMISED,
        ),
    ]


def collect(runs: str) -> dict:
    """Scavenger: per set and method, the mean over the 19 tasks (over seeds) and each
    task's mean; Four-Room: per library and method, the test tasks' mean and its share
    of the optimum."""
    res = read_results(os.path.join(runs, "gpi_usfa"))
    scavenger = {
        name: {
            "mean_over_tasks": metrics.mean_sem(np.asarray(s["seed_task_means"])),
            "task_means": s["task_means"],
            "w3": s["w3"],
        }
        for name, s in res["sets"].items()
    }
    four = read_results(os.path.join(runs, "four_room_gpi_usfa"))
    four_room = {
        name: {"mean": s["mean"], "of_optimal": s.get("of_optimal")}
        for name, s in four["sets"].items()
    }
    return {"angles_deg": res["angles_deg"], "scavenger": scavenger, "four_room": four_room}


def draw(runs: str, out_dir: str) -> list[str]:
    """The polar plot the evaluation run drew, copied beside the report."""
    target = os.path.join(out_dir, "figusfa.png")
    with atomic.replace(target, ".png.tmp") as tmp:
        shutil.copyfile(os.path.join(runs, "gpi_usfa", "figusfa.png"), tmp)
    return [target]


def section(f: dict) -> list[str]:
    rows = [
        f"| {name} | {fmt(v['mean_over_tasks'], 3)} | {fmt(v['w3'], 3)} |"
        for name, v in f["scavenger"].items()
    ]
    four = [
        f"| {name} | {fmt(v['mean'], 4)} | {fmt(v['of_optimal'], 3)} |"
        for name, v in f["four_room"].items()
    ]
    return [
        "## Universal successor features and constrained GPI",
        "",
        "Scavenger under Fig. 6's protocol: Fig. 6A's SF sets and a USFA of Pi12's tasks "
        "(w1, w2) with Pi12's budget, for three distributions of its policy vectors z "
        "(docs/usfa.md), each by GPI and by constrained GPI (CGPI, the sets' policies or "
        "the USFA's training tasks as sources). Mean return over the 19 tasks (each "
        "seed's mean over them, then over seeds) and on w3:",
        "",
        "| set | mean over the 19 tasks | w3 |",
        "|---|---|---|",
        *rows,
        "",
        "![USFA and CGPI](figusfa.png)",
        "",
        "Four-Room under SFOLS's protocol: the SFs of the three one-hot tasks and a USFA of "
        "the same tasks, the same budget, on the 33 test tasks (returns discounted by "
        "0.95), against their exact optima:",
        "",
        "| library | mean over the test tasks | share of the optimum |",
        "|---|---|---|",
        *four,
        "",
    ]
