"""Fig. 5A: on task w3 = [1, -1], GPE + GPI zero shot and with a regressed w, against
Q-learning.

Runs (DIR/runs/<name>):
  dqn_w3     Q-learning on w3.
  sf_12      Pi12 = {pi_[1,0], pi_[0,1]} trained together; its final evaluation is GPE +
             GPI with the true w3 (the zero-shot line).
  regress_w  GPE + GPI over sf_12's library with a w regressed online from the reward,
             evaluated after every training episode. Fig. 5B shows its first 30 episodes.
             At `full` it trains for 100 episodes (5,000 transitions): the paper's claim
             is about the first 800, and over 400 episodes the curve was flat from about
             the 150th transition on. Its data come from the reference's behaviour, GPI
             under a fresh random w at every step.
  regress_w_closed_form, regress_w_random, regress_w_random_closed_form
             the same with the closed-form estimator, with the paper's data (a uniformly
             random policy, `regress_w.behaviour=random`), and with both. The verdict on
             "about 800 transitions" reads regress_w_random, the paper's protocol.
"""

from __future__ import annotations

import os

from sfagents import figures
from sfagents.reproduce import stats
from sfagents.reproduce.common import (
    curve_points,
    final_per_seed,
    final_score,
    fmt,
    transitions_to_reach,
)
from sfagents.reproduce.plan import Budget, Job, final_eval, library, sf_12, training

# Run name -> (estimator, behaviour): the reference's protocol first (Fig. 5B's too).
REGRESSED = {
    "regress_w": ("online", "gpi_random_w"),
    "regress_w_closed_form": ("closed_form", "gpi_random_w"),
    "regress_w_random": ("online", "random"),
    "regress_w_random_closed_form": ("closed_form", "random"),
}
PAPERS_PROTOCOL = "regress_w_random"


def regress_w(b: Budget, runs: str, name: str = "regress_w") -> Job:
    """GPE + GPI over sf_12's library with a regressed w (Figs. 5A and 5B), by the
    estimator and on the data of `REGRESSED[name]`."""
    estimator, behaviour = REGRESSED[name]
    return Job(
        name,
        f"regress_w.py:figure=5a,library={library(runs)},estimator={estimator}",
        (
            f"num_seeds={b.seeds}",
            *final_eval(b),
            f"train.num_episodes={b.regress_episodes}",
            f"train.eval_episodes={b.regress_eval_episodes}",
            f"checkpoint.every_evals={max(1, b.regress_episodes // 4)}",
            f"regress_w.behaviour={behaviour}",
        ),
        ("sf_12",),
    )


def jobs(b: Budget, runs: str) -> list[Job]:
    return [
        Job("dqn_w3", "dqn_w3.py", tuple(training(b, b.dqn_episodes, 20_000))),
        sf_12(b),
        *(regress_w(b, runs, name) for name in REGRESSED),
    ]


def collect(runs: str) -> dict:
    r = lambda name: os.path.join(runs, name)
    gpi = final_score(r("sf_12"))
    dqn, zero_shot = final_per_seed(r("dqn_w3")), final_per_seed(r("sf_12"))
    regressed = final_per_seed(r(PAPERS_PROTOCOL))
    variants = {
        name: {
            "final": final_score(r(name)),
            "transitions_to_95pct_gpi": transitions_to_reach(r(name), 0.95 * gpi["mean"]),
        }
        for name in REGRESSED
    }
    return {
        "dqn_final": final_score(r("dqn_w3")),
        "gpi_true_w": gpi,
        "dqn_transitions_to_reach_gpi": transitions_to_reach(r("dqn_w3"), gpi["mean"]),
        "regressed_w_variants": variants,
        # the claims' statistics (stats.py), on the paper's protocol
        "zero_shot_minus_70pct_dqn": stats.difference(zero_shot, dqn, 0.7)._asdict(),
        "regressed_minus_95pct_true_w": stats.difference(regressed, zero_shot, 0.95)._asdict(),
        "dqn": curve_points(r("dqn_w3"), "transitions"),
        "regressed_w": curve_points(r("regress_w"), "transitions"),
    }


def draw(runs: str, out_dir: str) -> list[str]:
    r = lambda name: os.path.join(runs, name)
    gpi = final_score(r("sf_12"))
    path = figures.fig5(
        {f"GPE + GPI, {_label(name)}": r(name) for name in REGRESSED},
        os.path.join(out_dir, "fig5a.png"),
        (gpi["mean"], gpi["sem"]),
        r("dqn_w3"),
        title="Fig. 5A: task w3 = [1, -1]",
        xscale="log",
    )
    return [path]


def _transitions(n) -> str:
    """A transition count as the report writes it (None: the level is never reached)."""
    return "never" if n is None else f"{n:,}"


def _label(name: str) -> str:
    estimator, behaviour = REGRESSED[name]
    data = "random-policy data" if behaviour == "random" else "GPI-under-random-w data"
    return f"{estimator.replace('_', '-')} w, {data}"


def section(f: dict) -> list[str]:
    dqn, gpi = f["dqn_final"], f["gpi_true_w"]
    frac = gpi["mean"] / dqn["mean"] if dqn["mean"] > 0 else None
    reach = f["dqn_transitions_to_reach_gpi"]
    last = f["dqn"][-1]["transitions"] if f["dqn"] else 0
    variants = f["regressed_w_variants"]
    paper = variants[PAPERS_PROTOCOL]
    hit_per_seed = paper["transitions_to_95pct_gpi"]
    interval = lambda key: stats.Interval(**f[key])  # noqa: E731
    rows = []
    for name, v in variants.items():
        seeds = v["transitions_to_95pct_gpi"]
        curve = seeds["seed_mean_curve"]
        rows.append(
            f"| `{name}` | {_label(name)} | {fmt(v['final'])} | "
            f"{_transitions(curve)} | {seeds['mean']:,.0f} "
            f"[{seeds['interval']['low']:,.0f}, {seeds['interval']['high']:,.0f}], "
            f"{seeds['n_reached']} of {seeds['n_seeds']} |"
        )
    return [
        "## Fig. 5A: task w3 = [1, -1]",
        "",
        f"Q-learning for {last:,} transitions (run `dqn_w3`); GPE + GPI over Pi12 = "
        "{pi_[1,0], pi_[0,1]} trained together (`sf_12`), with the true w3 and with a w "
        "regressed from the reward. The paper regresses w on data of a uniformly random "
        "policy (`regress_w_random`, its protocol, which the verdicts read); the reference "
        "on data of GPI under a fresh random w at every step (`regress_w`, which Fig. 5B "
        "shows); each also with the closed-form estimator.",
        "",
        "| run | w, data | final score | transitions to 95% of the true-w level, seed-mean "
        "curve | per seed: mean [95% CI], seeds reaching it |",
        "|---|---|---|---|---|",
        *rows,
        "",
        "| quantity | measured | paper (protocol 4.1) | agrees |",
        "|---|---|---|---|",
        f"| Q-learning, final score | {fmt(dqn)} | | |",
        f"| GPE + GPI, true w3 (zero shot) | {fmt(gpi)} | | |",
        f"| zero shot / Q-learning final | {frac:.0%} | more than 70% | "
        f"{stats.above(interval('zero_shot_minus_70pct_dqn'))}: zero shot - 0.7 x Q-learning |"
        if frac is not None
        else "| zero shot / Q-learning final | n/a | more than 70% | n/a |",
        f"| transitions for Q-learning to reach the zero-shot level (per seed) | "
        f"{reach['mean']:,.0f} ± {reach['sem']:,.0f} ({reach['n_reached']} of "
        f"{reach['n_seeds']} seeds reach it) | about 60,000 | |",
        f"| the same, on the seed-mean curve | "
        f"{_transitions(reach['seed_mean_curve'])} "
        "| about 60,000 | |",
        f"| GPE + GPI, regressed w (`{PAPERS_PROTOCOL}`), final score | {fmt(paper['final'])} "
        "| the true-w level | "
        f"{stats.above(interval('regressed_minus_95pct_true_w'))}: regressed - 0.95 x true |",
        f"| transitions until it gives 95% of the true-w level, per seed "
        f"({hit_per_seed['n_reached']} of {hit_per_seed['n_seeds']} seeds reach it) | "
        f"{hit_per_seed['mean']:,.0f} | about 800 | "
        f"{stats.at_most(stats.Interval(**hit_per_seed['interval']), 800)} |",
        "",
        "Each verdict holds at 95% confidence: yes where the whole interval (a bootstrap "
        "over seeds, `sfagents/reproduce/stats.py`) is on the claim's side, **no** where it "
        "is all on the other, not shown where it straddles the line.",
        "",
        "![Fig. 5A](fig5a.png)",
        "",
    ]
