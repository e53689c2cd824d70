"""What the figure modules share: numbers read from run directories, and their text.

A run directory (DIR/runs/<name>) holds `metrics.jsonl` (one row per evaluation point,
each with the return of every seed) and `results.json` (its final evaluation, and
whatever else the job writes there).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from sfagents import figures, metrics

# -- numbers from run directories -----------------------------------------------------------


def read_results(run_dir: str) -> dict:
    """A run's results.json."""
    with open(os.path.join(run_dir, "results.json")) as f:
        return json.load(f)


def final_score(run_dir: str) -> dict:
    """A run's final evaluation: {mean, sem, n_seeds} over seeds."""
    f = read_results(run_dir)["final_eval"]
    return {"mean": f["mean"], "sem": f["sem"], "n_seeds": f["n_seeds"]}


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


def transitions_to_reach(run_dir: str, level: float) -> dict:
    """Per seed, the first evaluation point's transitions at which its return reaches `level`
    (a seed that never does counts as its last point); mean, sem, n_seeds, n_reached, and
    the seed-mean curve's first point at `level` (`figures.transitions_to_reach`)."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    x = np.asarray([r["transitions"] for r in rows])
    values = np.asarray([r["eval_return"] for r in rows])  # [points, S]
    reached = values >= level
    first = np.where(reached.any(0), x[np.argmax(reached, 0)], x[-1])
    return {
        **metrics.mean_sem(first),
        "n_reached": int(reached.any(0).sum()),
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


def verdict(ok: bool | None) -> str:
    """Whether a measurement agrees with the paper's claim: yes, **no**, or n/a (None)."""
    return "n/a" if ok is None else ("yes" if ok else "**no**")


def above(a: dict, b: dict) -> str:
    """Whether a's mean is above b's, beyond one standard error of the difference."""
    gap, se = a["mean"] - b["mean"], math.hypot(a["sem"], b["sem"])
    if abs(gap) <= se:
        return f"**tied** ({gap:+.2f}, within one standard error, {se:.2f})"
    return verdict(gap > 0) + f" ({gap:+.2f} ± {se:.2f})"
