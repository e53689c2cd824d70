"""Beyond Scavenger: SFs + GPI and Q-learning on the three MO-Gymnasium ports.

Opt-in (`--figures=mo`, or all,mo); docs/environments.md has the setting.

Per environment (four_room, deep_sea_treasure, minecart), from sfagents/configs/mo_env.py:
  <env>_sf   the SFs of the one-hot tasks, trained together and saved as a library; its
             curve and final score are GPE + GPI on the environment's training task w.
  <env>_dqn  Q-learning on the same w, the same budget.
  <env>_gpi  zero-shot GPI of <env>_sf's library on the test tasks (Four-Room: Alegre et
             al. 2022's 33, gamma 0.95), discounted returns beside each task's exact
             optimum where the environment is tabular (`envs/exact.py`).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from sfagents import figures, plots
from sfagents.reproduce.common import curve_points, final_score, fmt, read_results
from sfagents.reproduce.plan import Budget, Job, final_eval, library

OPT_IN = True  # not in the default plan: `--figures=mo` (or all,mo)
ENVS = ("four_room", "deep_sea_treasure", "minecart")
FINAL = 100  # sfagents/configs/mo_env.py's final evaluation, a ceiling at every scale
# The GPI jobs solve each test task exactly (a few hundred backups over every state):
# compute-bound, so they are optimised at every scale, `tiny`'s unoptimised build included.
OPTIMISED = "--xla_backend_optimization_level=3"


def training_job(b: Budget, env: str, agent: str) -> Job:
    """`<env>_<agent>`: sfagents/configs/mo_env.py's training run at budget `b` (usfa.py's report
    shares four_room_sf)."""
    budget = [
        f"num_seeds={b.seeds}",
        *final_eval(dataclasses.replace(b, final_eval_episodes=min(b.final_eval_episodes, FINAL))),
    ]
    if b.mo_episodes is not None:
        budget.append(f"train.num_episodes={b.mo_episodes}")
        points = b.eval_points or 20
        budget.append(f"train.eval_every_episodes={max(1, b.mo_episodes // points)}")
    return Job(f"{env}_{agent}", f"mo_env.py:env={env},agent={agent}", tuple(budget))


def jobs(b: Budget, runs: str) -> list[Job]:
    out = []
    for env in ENVS:
        out += [training_job(b, env, agent) for agent in ("sf", "dqn")]
        out.append(
            Job(
                f"{env}_gpi",
                f"mo_env.py:env={env},agent=gpi,library={library(runs, f'{env}_sf')}",
                needs=(f"{env}_sf",),
                xla_flags=OPTIMISED,
            )
        )
    return out


def collect(runs: str) -> dict:
    out = {}
    for env in ENVS:
        r = lambda name: os.path.join(runs, f"{env}_{name}")  # noqa: B023 (used at once)
        gpi = read_results(r("gpi"))
        (entry,) = gpi["sets"].values()
        tasks = [
            {"w": w, **t, "optimal": None if gpi["optimal"] is None else gpi["optimal"][i]}
            for i, (w, t) in enumerate(zip(gpi["tasks"], entry["tasks"], strict=True))
        ]
        out[env] = {
            "sf_gpi": {"final": final_score(r("sf")), "curve": curve_points(r("sf"), "episodes")},
            "dqn": {"final": final_score(r("dqn")), "curve": curve_points(r("dqn"), "episodes")},
            "test_tasks": {
                "discount": gpi["discount"],
                "gpi_mean": entry["mean"],
                "optimal_mean": None if gpi["optimal"] is None else float(np.mean(gpi["optimal"])),
                "of_optimal": entry.get("of_optimal"),
                "tasks": tasks,
            },
        }
    return out


def draw(runs: str, out_dir: str) -> list[str]:
    """mo_<env>.png (training curves on the env's w) and mo_<env>_tasks.png (GPI on the
    test tasks against their optima) per environment."""
    paths = []
    for env in ENVS:
        r = lambda name: os.path.join(runs, f"{env}_{name}")  # noqa: B023
        curves = {
            "GPE + GPI over the one-hot SFs": figures.curve(r("sf"), x="episodes"),
            "Q-learning": figures.curve(r("dqn"), x="episodes"),
        }
        path = os.path.join(out_dir, f"mo_{env}.png")
        plots.learning_curves(path, curves, xlabel="episodes", title=f"{env}: the training task")
        gpi = read_results(r("gpi"))
        (entry,) = gpi["sets"].values()
        tasks = os.path.join(out_dir, f"mo_{env}_tasks.png")
        mean = [t["mean"] for t in entry["tasks"]]
        sem = [t["sem"] for t in entry["tasks"]]
        plots.task_returns(
            tasks,
            {"GPI, one-hot SFs": (mean, sem)},
            gpi["optimal"],
            f"{env}: zero-shot GPI on {len(mean)} test tasks (gamma {gpi['discount']})",
        )
        paths += [path, tasks]
    return paths


def section(f: dict) -> list[str]:
    rows, lines = [], []
    for env, v in f.items():
        t = v["test_tasks"]
        optimum = "n/a" if t["optimal_mean"] is None else f"{t['optimal_mean']:.3f}"
        share = fmt(t["of_optimal"], 3) if t["of_optimal"] else "n/a (not tabular)"
        rows.append(
            f"| {env} | {fmt(v['sf_gpi']['final'])} | {fmt(v['dqn']['final'])} | "
            f"{len(t['tasks'])} | {fmt(t['gpi_mean'], 3)} | {optimum} | {share} |"
        )
        lines += [f"![{env}](mo_{env}.png) ![{env}: test tasks](mo_{env}_tasks.png)", ""]
    return [
        "## Beyond Scavenger: the MO-Gymnasium ports",
        "",
        "Per environment (the mo_env config): the SFs of the one-hot tasks trained together "
        "(`<env>_sf`; its score is GPE + GPI on the environment's training task w), "
        "Q-learning on the same w with the same budget (`<env>_dqn`), both final scores "
        "undiscounted; then the SF library's zero-shot GPI on the test tasks (`<env>_gpi`), "
        "returns discounted, beside each task's exact optimum where the environment is "
        "tabular. The share of the optimum is GPI's mean over the tasks divided by the "
        "optima's mean, per seed.",
        "",
        "| environment | GPE + GPI on w | Q-learning on w | test tasks | GPI, mean over "
        "tasks | exact optimum, mean | GPI / optimum |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        *lines,
    ]
