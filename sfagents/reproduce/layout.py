"""The batch layout of an update, side by side (an opt-in extra: `--figures=all,layout`).

The figures update on E = 10 environments x T = 1 step (`actor.num_envs=10
learner.unroll_length=1`): ten fresh transitions per Adam step, gathered in parallel.
The reference takes ten consecutive transitions of one environment (E = 1 x T = 10).
This section runs Fig. 5A's Q-learning and the SFs of Pi12 in the reference's layout
and reports both layouts' final scores and the transitions Q-learning needs to reach
the zero-shot GPI level (the paper: about 60,000). It is opt-in: its two runs repeat
Fig. 5A's two longest ones, which would add more to the default plan than the
reproduction's other checks cost together.

Runs (DIR/runs/<name>): dqn_w3 and sf_12 (Fig. 5A's, E = 10 x T = 1), dqn_w3_e1t10 and
sf_12_e1t10 (the same configs with E = 1 x T = 10).
"""

from __future__ import annotations

import dataclasses
import os

from sfagents import figures, plots
from sfagents.reproduce import stats
from sfagents.reproduce.common import final_per_seed, final_score, fmt, transitions_to_reach
from sfagents.reproduce.plan import Budget, Job, sf_12, training

OPT_IN = True  # not in the default plan: `--figures=all,layout`
REFERENCE = ("actor.num_envs=1", "learner.unroll_length=10")
LAYOUTS = {"E = 10 x T = 1 (the figures')": "", "E = 1 x T = 10 (the reference's)": "_e1t10"}


def jobs(b: Budget, runs: str) -> list[Job]:
    dqn = Job("dqn_w3", "dqn_w3.py", tuple(training(b, b.dqn_episodes, 20_000)))
    sf = sf_12(b)
    return [
        dqn,
        sf,
        dataclasses.replace(dqn, name="dqn_w3_e1t10", overrides=(*dqn.overrides, *REFERENCE)),
        dataclasses.replace(sf, name="sf_12_e1t10", overrides=(*sf.overrides, *REFERENCE)),
    ]


def collect(runs: str) -> dict:
    r = lambda name: os.path.join(runs, name)
    out = {}
    for label, suffix in LAYOUTS.items():
        gpi = final_score(r(f"sf_12{suffix}"))
        out[label] = {
            "dqn_final": final_score(r(f"dqn_w3{suffix}")),
            "gpi_true_w": gpi,
            "dqn_transitions_to_reach_gpi": transitions_to_reach(r(f"dqn_w3{suffix}"), gpi["mean"]),
        }
    ours, reference = LAYOUTS.values()
    out["reference_minus_figures"] = {
        run: stats.difference(
            final_per_seed(r(f"{run}{reference}")), final_per_seed(r(f"{run}{ours}"))
        )._asdict()
        for run in ("dqn_w3", "sf_12")
    }
    return out


def draw(runs: str, out_dir: str) -> list[str]:
    r = lambda name: os.path.join(runs, name)
    path = os.path.join(out_dir, "layout.png")
    curves, lines = {}, {}
    for label, suffix in LAYOUTS.items():
        curves[f"Q-learning, {label}"] = figures.curve(r(f"dqn_w3{suffix}"))
        gpi = final_score(r(f"sf_12{suffix}"))
        lines[f"GPE + GPI, true w3, {label}"] = (gpi["mean"], gpi["sem"])
    plots.learning_curves(path, curves, lines, title="Task w3: the two batch layouts", xscale="log")
    return [path]


def section(f: dict) -> list[str]:
    rows = []
    for label in LAYOUTS:
        v = f[label]
        reach = v["dqn_transitions_to_reach_gpi"]
        iv = reach["interval"]
        rows.append(
            f"| {label} | {fmt(v['dqn_final'])} | {fmt(v['gpi_true_w'])} | "
            f"{reach['mean']:,.0f} [{iv['low']:,.0f}, {iv['high']:,.0f}] "
            f"({reach['n_reached']} of {reach['n_seeds']} seeds) |"
        )
    diff = {k: stats.Interval(**v) for k, v in f["reference_minus_figures"].items()}
    return [
        "## Batch layout: E = 10 x T = 1 against the reference's E = 1 x T = 10",
        "",
        "Every figure updates on 10 environments x 1 step (ten fresh transitions per Adam "
        "step, in parallel); the reference on 10 consecutive steps of one environment. "
        "Fig. 5A's Q-learning and SFs of Pi12 in both layouts (runs `dqn_w3`, `sf_12` and "
        "`dqn_w3_e1t10`, `sf_12_e1t10`):",
        "",
        "| layout | Q-learning, final score | GPE + GPI, true w3 | transitions for "
        "Q-learning to reach that level, per seed: mean [95% CI] |",
        "|---|---|---|---|",
        *rows,
        "",
        "The reference's layout minus the figures' (final scores, 95% interval over seeds): "
        f"Q-learning {diff['dqn_w3'].text()}; GPE + GPI {diff['sf_12'].text()}.",
        "",
        "![Batch layout](layout.png)",
        "",
    ]
