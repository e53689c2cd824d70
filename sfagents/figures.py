"""Paper figures drawn from run directories on disk (metrics.jsonl, fixed_w.json, results.json).

Every function here reads files and draws; nothing retrains.
"""

from __future__ import annotations

import json
import os

import numpy as np

from sfagents import metrics, plots


def curve(run_dir: str, key: str = "eval_return", x: str = "transitions"):
    """(x, mean, sem) over seeds of one metric of a run's rows."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    if not rows:
        raise FileNotFoundError(f"{run_dir}: no metric rows (metrics.jsonl missing or empty)")
    values = np.asarray([row[key] for row in rows], np.float64)  # [points, S]
    sem = (
        values.std(axis=1, ddof=1) / np.sqrt(values.shape[1])
        if values.shape[1] > 1
        else 0 * values[:, 0]
    )
    return np.asarray([row[x] for row in rows]), values.mean(axis=1), sem


def fig7(omega_dir: str, dqn_dir: str | None, out_dir: str) -> list[str]:
    """Fig. 7: omega and Q-learning curves with the fixed-w GPI lines; raw means and the EMA.

    Returns the PNG paths written (fig7.png, fig7_ema.png).
    """
    with open(os.path.join(omega_dir, "fixed_w.json")) as f:
        fixed = json.load(f)
    hlines = {f"GPI, fixed w=[{name}]": (v["mean"], v["sem"]) for name, v in fixed.items()}
    paths = []
    for key, suffix in (("eval_return", ""), ("eval_return_ema", "_ema")):
        curves = {"omega (preferences as actions)": curve(omega_dir, key, "episodes")}
        if dqn_dir:
            curves["Q-learning"] = curve(dqn_dir, key, "episodes")
        path = os.path.join(out_dir, f"fig7{suffix}.png")
        plots.learning_curves(
            path,
            curves,
            hlines,
            xlabel="episodes",
            title="Fig. 7: the 'more abundant' task" + (" (EMA 0.995)" if suffix else ""),
        )
        paths.append(path)
    return paths
