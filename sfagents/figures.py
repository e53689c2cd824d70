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


def transitions_to_reach(run_dir: str, level: float, key: str = "eval_return") -> int | None:
    """The first `transitions` (per seed) at which the seed-mean `key` reaches `level`."""
    x, mean, _ = curve(run_dir, key)
    hits = np.flatnonzero(mean >= level)
    return int(x[hits[0]]) if hits.size else None


def gpi_true_w(fig_dir: str, name: str = "Pi12") -> tuple[float, float]:
    """GPE + GPI with the true w3, (mean, sem) over seeds, from a gpi_eval results.json."""
    with open(os.path.join(fig_dir, "results.json")) as f:
        entry = json.load(f)["sets"][name]["w3"]
    return entry["mean"], entry["sem"]


def fig5(
    regressed: dict[str, str],
    out_path: str,
    true_w: tuple[float, float] | None = None,
    dqn_dir: str | None = None,
    x: str = "transitions",
    key: str = "eval_return",
    max_x: float | None = None,
    title: str = "Fig. 5: task w3 = [1, -1]",
    xscale: str = "linear",
) -> str:
    """Fig. 5A/5B: curves of GPI with a regressed w (name -> run dir), optionally Q-learning,
    and the GPI-with-the-true-w3 line; `max_x` clips the x axis (5B: the first episodes)."""
    curves = {}
    for name, run_dir in {**regressed, **({"Q-learning": dqn_dir} if dqn_dir else {})}.items():
        cx, mean, sem = curve(run_dir, key, x)
        keep = cx <= max_x if max_x is not None else np.ones_like(cx, bool)
        curves[name] = (cx[keep], mean[keep], sem[keep])
    hlines = {"GPE + GPI, true w3": true_w} if true_w else None
    plots.learning_curves(out_path, curves, hlines, xlabel=x, title=title, xscale=xscale)
    return out_path
