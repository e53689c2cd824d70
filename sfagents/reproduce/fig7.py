"""Fig. 7: the "more abundant" task, preferences as actions (omega) against Q-learning.

Runs (DIR/runs/<name>):
  sf_12              Pi12 trained together (Fig. 5A's), the library omega executes.
  omega              Q-learning over the 8 preference vectors, each action one step of
                     GPI over sf_12's library; it also writes the fixed-w GPI baselines
                     (`fixed_w.json`).
  dqn_more_abundant  Q-learning over primitive actions on the same task.
"""

from __future__ import annotations

import json
import os

from sfagents import figures
from sfagents.reproduce.common import above, at, curve_points, final_score, fmt, verdict
from sfagents.reproduce.plan import Budget, Job, library, sf_12, training


def jobs(b: Budget, runs: str) -> list[Job]:
    budget = tuple(training(b, b.fig7_episodes, 20_000))
    return [
        sf_12(b),
        Job("dqn_more_abundant", "dqn_more_abundant.py", budget),
        Job("omega", f"omega.py:library={library(runs)}", budget, ("sf_12",)),
    ]


def collect(runs: str) -> dict:
    r = lambda name: os.path.join(runs, name)
    with open(os.path.join(r("omega"), "fixed_w.json")) as f:
        fixed = json.load(f)
    return {
        "omega": {"final": final_score(r("omega")), "curve": curve_points(r("omega"), "episodes")},
        "dqn": {
            "final": final_score(r("dqn_more_abundant")),
            "curve": curve_points(r("dqn_more_abundant"), "episodes"),
        },
        "fixed_w": fixed,
    }


def draw(runs: str, out_dir: str) -> list[str]:
    """fig7.png (the plain means) and fig7_ema.png (their EMA)."""
    return figures.fig7(
        os.path.join(runs, "omega"), os.path.join(runs, "dqn_more_abundant"), out_dir
    )


def section(f: dict) -> list[str]:
    om, dq = f["omega"], f["dqn"]
    best_fixed = max(f["fixed_w"].values(), key=lambda v: v["mean"])
    n = om["curve"][-1]["episodes"] if om["curve"] else 0
    rows = []
    for e in (n // 8, n // 4, n // 2, n):
        po, pd = at(om["curve"], "episodes", e), at(dq["curve"], "episodes", e)
        if po and pd:
            rows.append(f"| {po['episodes']:,} | {fmt(po)} | {fmt(pd)} |")
    early = [
        (at(om["curve"], "episodes", e)["mean"], at(dq["curve"], "episodes", e)["mean"])
        for e in (n // 8, n // 4)
        if om["curve"] and dq["curve"]
    ]
    return [
        "## Fig. 7: the 'more abundant' task, preferences as actions",
        "",
        f"omega (Q-learning over the 8 preference vectors, executing GPI over Pi12 of "
        f"`sf_12`; run `omega`) against Q-learning over primitive actions "
        f"(`dqn_more_abundant`), {n:,} episodes each, and GPE + GPI with a fixed w.",
        "",
        "| episodes | omega | Q-learning |",
        "|---|---|---|",
        *rows,
        "",
        "| final score | measured |",
        "|---|---|",
        f"| omega | {fmt(om['final'])} |",
        f"| Q-learning | {fmt(dq['final'])} |",
        *[f"| GPI, fixed w = [{k}] | {fmt(v)} |" for k, v in f["fixed_w"].items()],
        "",
        "Paper (protocol 4.4): omega learns faster than Q-learning and ends above both "
        "baselines. Faster (ahead at 1/8 and 1/4 of the budget): "
        f"{verdict(all(o > d for o, d in early) if early else None)}; ends above "
        f"Q-learning: {above(om['final'], dq['final'])}; above the best fixed w: "
        f"{above(om['final'], best_fixed)}.",
        "",
        "![Fig. 7](fig7.png)",
        "",
    ]
