"""Issue 36's goals, scored task by task: sfagents' `build_library` beside morl-baselines'
GPI-LS on Deep Sea Treasure or Four-Room, both judged against the exact optima, or its
GPI-PD on Minecart, against MO-Gymnasium's approximate CCS (`--ccs`, written by
bench/morl_baselines/minecart_ccs.py; EUM over the test tasks, both sides run with
`weights=` the test tasks).

  taskset -c 0 .venv/bin/python -m launch.main \
      --config=build_library:env=deep_sea_treasure,method=gpi_ls \
      --config.seed=2026 --workdir=runs/goals/dst_gpi_ls --noprogress
  taskset -c 1 bench/.venv-morl/bin/python bench/morl_baselines/run_gpi_ls.py \
      --env deep-sea-treasure-v0 --total_steps 40000 --seeds 3 --eval_every_steps 5000 \
      --eval_episodes 1 --weights_json W.json --out runs/goals/morl_dst.json
  .venv/bin/python -m bench.library_goals --env=deep_sea_treasure \
      --runs=runs/goals/dst_sfols,runs/goals/dst_gpi_ls --baseline=runs/goals/morl_dst.json \
      --png=runs/goals/dst.png

W.json is `--write_weights`'s file: the evaluation lattice of sfagents' config, then its
test tasks, so that morl-baselines' recorded fronts hold GPI's value vector at every
evaluation weight and at every test task. Both sides are scored the same way: EUM over
the lattice (the best of the front's lattice vectors for each weight), and the per-task
score, each test task's return w . v_GPI(w) against that task's exact optimum
(`morl_metrics.per_task_scores`), the mean over tasks; per iteration (sfagents) or
recorded point (morl-baselines), with 95% t-intervals over seeds. Wall-clock is each
experiment's own: sfagents trains its seeds together in one job; morl-baselines trains
them one after another, so its time to a point is the sum of its seeds' times (their
front evaluations excluded). A baseline stopped before its last seed ended is scored on
the seeds it finished.
"""

from __future__ import annotations

import json
import os

import numpy as np
from absl import app, flags

from sfagents import config as config_lib
from sfagents import morl_metrics
from sfagents.configs import build_library
from sfagents.envs import exact

_ENV = flags.DEFINE_enum(
    "env", "deep_sea_treasure", ["deep_sea_treasure", "four_room", "minecart"], "env."
)
_CCS = flags.DEFINE_string(
    "ccs", None, "Minecart: minecart_ccs.py's JSON, MO-Gymnasium's approximate CCS (the optima)."
)
_RUNS = flags.DEFINE_list("runs", [], "sfagents build_library run directories.")
_BASELINE = flags.DEFINE_string("baseline", None, "run_gpi_ls.py's JSON (lattice + tasks).")
_PNG = flags.DEFINE_string("png", None, "Write the curves here.")
_WRITE_WEIGHTS = flags.DEFINE_string("write_weights", None, "Write W.json here and stop.")
_GOAL = {"deep_sea_treasure": 0.99, "four_room": 0.95, "minecart": 1.0}


def setting():
    """The EUM weights, the test tasks and their optima. Minecart's EUM is over its test
    tasks (run both sides with weights=W.json) and its optima are MO-Gymnasium's
    approximate CCS's (`--ccs`): max_{v in CCS} w . v."""
    c = build_library.get_config(f"env={_ENV.value}")
    env, _ = config_lib.environment(c)
    tasks = np.asarray(c.build.test_tasks, np.float64)
    if _ENV.value == "minecart":
        with open(_CCS.value) as f:
            ccs = np.asarray(json.load(f)["ccs"], np.float64)
        optimal = np.max(tasks @ ccs.T, axis=1)
        return tasks, tasks, optimal, optimal
    lattice = morl_metrics.simplex_lattice(env.num_features, c.build.eval_divisions)
    optimal = exact.optimal_returns(env, tasks, c.learner.discount)
    lattice_optimal = exact.optimal_returns(env, lattice, c.learner.discount)
    return lattice, tasks, np.asarray(optimal, np.float64), lattice_optimal


def interval(values) -> tuple[float, float]:
    """The mean and the half-width of its 95% t-interval over seeds."""
    from scipy import stats

    values = np.asarray(values, np.float64)
    if len(values) < 2:
        return float(values.mean()), float("nan")
    half = stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))
    return float(values.mean()), float(half)


def ours(run: str, optimal) -> dict:
    with open(os.path.join(run, "results.json")) as f:
        r = json.load(f)
    points = []
    for k, c in enumerate(r["curves"]):
        with open(os.path.join(run, "iterations", str(k), "record.json")) as f:
            record = json.load(f)
        if "of_optimal" in record:
            per_task = record["of_optimal"]
        else:  # no exact optimum in the job: against `setting`'s
            per_task = morl_metrics.per_task_scores(record["test_returns"], optimal).mean(1)
        points.append(
            {
                "env_steps": c["env_steps"]["mean"],
                "seconds": c["seconds"],
                "eum": interval(record["eum"]),
                "per_task": interval(per_task),
                "returns": np.mean(record["test_returns"], axis=0),
            }
        )
    return {"name": f"sfagents {r['method']}", "points": points, "seeds": r["num_seeds"]}


def theirs(path: str, lattice, tasks, optimal) -> dict:
    with open(path) as f:
        b = json.load(f)
    L = len(lattice)
    n = max(len(c["points"]) for c in b["curves"])
    complete = [c for c in b["curves"] if len(c["points"]) == n]  # a stopped run's last seed
    points = []
    for i in range(n):
        rows = [c["points"][i] for c in complete]
        eum, per_task, each = [], [], []
        for p in rows:
            front = np.asarray(p["front"], np.float64)
            eum.append(morl_metrics.expected_utility(front[:L], lattice))
            returns = np.sum(front[len(front) - len(tasks) :] * tasks, axis=1)
            per_task.append(morl_metrics.per_task_scores(returns, optimal).mean())
            each.append(returns)
        points.append(
            {
                "env_steps": float(np.mean([p["env_steps"] for p in rows])),
                "seconds": float(sum(p["seconds"] - p.get("eval_seconds", 0.0) for p in rows)),
                "eum": interval(eum),
                "per_task": interval(per_task),
                "returns": np.mean(each, axis=0),
            }
        )
    name = b["implementation"]
    return {"name": name, "points": points, "seeds": len(complete), "versions": b["versions"]}


def first(points, key: str, level: float):
    return next((p for p in points if p[key][0] >= level), None)


def draw(curves: list[dict], best_eum: float, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharey="row")
    for row, key in enumerate(("per_task", "eum")):
        for col, x in enumerate(("env_steps", "seconds")):
            ax = axes[row, col]
            for c in curves:
                xs = [p[x] for p in c["points"]]
                ys = np.array([p[key][0] for p in c["points"]])
                hw = np.nan_to_num(np.array([p[key][1] for p in c["points"]]))
                ax.plot(xs, ys, marker=".", label=f"{c['name']} ({c['seeds']} seeds)")
                if c["seeds"] >= 3:  # a t-interval of 2 seeds spans the plot
                    ax.fill_between(xs, ys - hw, ys + hw, alpha=0.2)
            ax.set_xscale("log")
            if key == "eum":
                label = "MO-Gymnasium's CCS" if _ENV.value == "minecart" else "exact CCS"
                ax.axhline(best_eum, color="k", lw=0.8, ls="--", label=label)
            else:
                ax.axhline(_GOAL[_ENV.value], color="k", lw=0.8, ls=":", label="goal")
                ax.set_ylim(-1.0, 1.05)  # scores below -1 (far below a negative optimum) cut
            ax.set_xlabel("environment steps per seed" if x == "env_steps" else "wall-clock (s)")
            ax.set_ylabel("per-task score" if key == "per_task" else "EUM")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{_ENV.value}: GPI per task against the exact optima, and EUM")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv):
    del argv
    lattice, tasks, optimal, lattice_optimal = setting()
    if _WRITE_WEIGHTS.value:
        with open(_WRITE_WEIGHTS.value, "w") as f:
            json.dump(lattice.tolist() + tasks.tolist(), f)
        return
    curves = [ours(r, optimal) for r in _RUNS.value]
    if _BASELINE.value:
        curves.append(theirs(_BASELINE.value, lattice, tasks, optimal))
    best_eum = float(np.mean(lattice_optimal))  # the exact CCS's EUM over the lattice
    goal = _GOAL[_ENV.value]
    where = (
        "MO-Gymnasium's CCS's EUM over the test tasks"
        if _ENV.value == "minecart"
        else ("exact EUM over the lattice")
    )
    print(f"{_ENV.value}: {where} {best_eum:.4f}; per-task goal {goal}")
    print("| run | seeds | env steps per seed | seconds | per-task score | EUM | EUM / exact |")
    print("|---|---|---|---|---|---|---|")
    for c in curves:
        last = c["points"][-1]
        per, eum = last["per_task"], last["eum"]
        print(
            f"| {c['name']} | {c['seeds']} | {last['env_steps']:,.0f} | {last['seconds']:.1f} "
            f"| {per[0]:.4f} ± {per[1]:.4f} | {eum[0]:.4f} ± {eum[1]:.4f} "
            f"| {eum[0] / best_eum:.4f} |"
        )
    for c in curves:
        best = max(c["points"], key=lambda p: p["per_task"][0])
        at_goal = first(c["points"], "per_task", goal)
        when = (
            f"reaches {goal} at {at_goal['env_steps']:,.0f} steps, {at_goal['seconds']:.1f} s"
            if at_goal
            else f"never reaches {goal}"
        )
        print(
            f"{c['name']}: best per-task {best['per_task'][0]:.4f} at {best['seconds']:.1f} s "
            f"({best['env_steps']:,.0f} steps); {when}"
        )
        if c is curves[-1] and _BASELINE.value and len(curves) > 1:
            for o in curves[:-1]:
                hit = first(o["points"], "per_task", best["per_task"][0])
                if hit:
                    print(
                        f"  {o['name']} reaches that in {hit['seconds']:.1f} s: "
                        f"{best['seconds'] / hit['seconds']:.0f}x less wall-clock"
                    )
    if len(curves) > 1:  # task by task: how many each side's last library wins
        a, b = curves[0]["points"][-1]["returns"], curves[-1]["points"][-1]["returns"]
        higher, lower = int(np.sum(a > b + 1e-6)), int(np.sum(a < b - 1e-6))
        print(
            f"{curves[0]['name']} against {curves[-1]['name']}, last points, mean return over "
            f"the test tasks: {a.mean():.4f} vs {b.mean():.4f}; higher on {higher}, "
            f"lower on {lower} of {len(a)} tasks"
        )
    if _PNG.value:
        draw(curves, best_eum, _PNG.value)


if __name__ == "__main__":
    app.run(main)
