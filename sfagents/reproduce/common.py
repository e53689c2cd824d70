"""What the figure modules share: numbers read from run directories, and their text.

A run directory (DIR/runs/<name>) holds `metrics.jsonl` (one row per evaluation point,
each with the return of every seed) and `results.json` (its final evaluation, and
whatever else the job writes there).
"""

from __future__ import annotations

import json
import os

import numpy as np

from sfagents import figures, metrics
from sfagents.reproduce import stats

# -- numbers from run directories -----------------------------------------------------------


def read_results(run_dir: str) -> dict:
    """A run's results.json."""
    with open(os.path.join(run_dir, "results.json")) as f:
        return json.load(f)


def final_score(run_dir: str) -> dict:
    """A run's final evaluation: {mean, sem, n_seeds} over seeds."""
    f = read_results(run_dir)["final_eval"]
    return {"mean": f["mean"], "sem": f["sem"], "n_seeds": f["n_seeds"]}


def final_per_seed(run_dir: str) -> np.ndarray:
    """A run's final evaluation, each seed's mean return: [S]."""
    return np.asarray(read_results(run_dir)["final_eval"]["per_seed"], np.float64)


def returns_at(run_dir: str, x: str, value: float) -> np.ndarray:
    """Each seed's evaluation return at the curve's point nearest to `x == value`: [S]."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    return np.asarray(min(rows, key=lambda r: abs(r[x] - value))["eval_return"], np.float64)


def curve_points(run_dir: str, x: str, max_x: float | None = None) -> list[dict]:
    """A run's evaluation curve: per point {transitions, episodes, mean, sem, n_seeds},
    up to `x` == `max_x` (None: every point)."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    return [
        {
            "transitions": r["transitions"],
            "episodes": r["episodes"],
            **metrics.mean_sem(r["eval_return"]),
        }
        for r in rows
        if max_x is None or r[x] <= max_x
    ]


def first_reach(run_dir: str, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Per seed, the first evaluation point's transitions at which its return reaches
    `level` (a seed that never does counts as its last point), and whether it does:
    ([S], bool [S])."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    x = np.asarray([r["transitions"] for r in rows])
    values = np.asarray([r["eval_return"] for r in rows])  # [points, S]
    reached = values >= level
    return np.where(reached.any(0), x[np.argmax(reached, 0)], x[-1]), reached.any(0)


def transitions_to_reach(run_dir: str, level: float) -> dict:
    """`first_reach` over the seeds: mean, sem, n_seeds, n_reached, its 95% interval
    (`stats.mean`), and the seed-mean curve's first point at `level`
    (`figures.transitions_to_reach`)."""
    first, reached = first_reach(run_dir, level)
    return {
        **metrics.mean_sem(first),
        "n_reached": int(reached.sum()),
        "interval": stats.mean(first)._asdict(),
        "seed_mean_curve": figures.transitions_to_reach(run_dir, level),
    }


def at(curve: list[dict], key: str, value: float) -> dict | None:
    """The curve's point nearest to `key == value` (None for an empty curve)."""
    return min(curve, key=lambda p: abs(p[key] - value)) if curve else None


# -- the report's text ----------------------------------------------------------------------


def fmt(x: dict | None, digits: int = 2) -> str:
    """A {mean, sem} as "mean ± sem" ("n/a" for None)."""
    if x is None:
        return "n/a"
    return f"{x['mean']:.{digits}f} ± {x['sem']:.{digits}f}"
