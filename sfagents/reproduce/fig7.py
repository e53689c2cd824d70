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

import numpy as np

from sfagents import figures
from sfagents.reproduce import stats
from sfagents.reproduce.common import (
    at,
    curve_points,
    final_per_seed,
    final_score,
    fmt,
    returns_at,
)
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
    omega, dqn = r("omega"), r("dqn_more_abundant")
    curve = curve_points(omega, "episodes")
    n = curve[-1]["episodes"] if curve else 0
    best = max(fixed, key=lambda k: fixed[k]["mean"])
    ahead = {
        f"{e}": stats.difference(
            returns_at(omega, "episodes", e), returns_at(dqn, "episodes", e)
        )._asdict()
        for e in (n // 8, n // 4)
        if e > 0
    }
    omega_final = final_per_seed(omega)
    return {
        "omega": {"final": final_score(omega), "curve": curve},
        "dqn": {"final": final_score(dqn), "curve": curve_points(dqn, "episodes")},
        "fixed_w": {k: {n: v[n] for n in ("mean", "sem", "n_seeds")} for k, v in fixed.items()},
        # the claims' statistics (stats.py): omega minus its baseline
        "omega_ahead_of_dqn_at_episode": ahead,
        "omega_minus_dqn_final": stats.difference(omega_final, final_per_seed(dqn))._asdict(),
        "omega_minus_best_fixed_w": {
            "w": best,
            **stats.difference(omega_final, np.asarray(fixed[best]["per_seed"]))._asdict(),
        }
        if "per_seed" in fixed[best]  # fixed_w.json of an omega run before it kept them
        else {"w": best},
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
    ahead = [
        f"episode {int(e):,}: {stats.above(stats.Interval(**d))}"
        for e, d in f["omega_ahead_of_dqn_at_episode"].items()
    ]
    final = stats.Interval(**f["omega_minus_dqn_final"])
    best = f["omega_minus_best_fixed_w"]
    fixed = stats.Interval(best["estimate"], best["low"], best["high"]) if "low" in best else None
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
        "baselines. Each verdict is omega's score minus the baseline's with its 95% "
        "interval over seeds (`sfagents/reproduce/stats.py`): yes where the whole interval "
        "is above 0, **no** where it is all at or below, not shown where it straddles 0.",
        "",
        "- faster, ahead of Q-learning at 1/8 and 1/4 of the budget: "
        + ("; ".join(ahead) if ahead else "n/a"),
        f"- ends above Q-learning: {stats.above(final)}",
        f"- ends above the best fixed w ([{best['w']}], {fmt(best_fixed)}): "
        + (stats.above(fixed) if fixed else "n/a (its run kept no per-seed scores)"),
        "",
        "![Fig. 7](fig7.png)",
        "",
    ]
