"""Matplotlib figures of results; each redraws from numbers on disk, without retraining."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from sfagents import atomic


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> None:
    """Writes a figure atomically."""
    with atomic.replace(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")


def polar_returns(
    path: str, angles_deg: Sequence[float], curves: Mapping[str, Sequence[float]], title: str
) -> None:
    """Paper Fig. 6: one closed line per policy set; direction = task, radius = mean return.

    A task at angle theta has direction u = [sin theta, cos theta] in the (w[0], w[1])
    plane, drawn at polar angle atan2(u[1], u[0]) = 90 deg - theta.
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    directions = np.deg2rad(90.0 - np.asarray(angles_deg, float))
    for name, radius in curves.items():
        ax.plot(
            directions, np.maximum(np.asarray(radius, float), 0.0), marker="o", ms=3, label=name
        )
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.1))
    _save(fig, path)
    plt.close(fig)


def learning_curves(
    path: str,
    curves: Mapping[str, tuple[Sequence[float], Sequence[float], Sequence[float]]],
    hlines: Mapping[str, tuple[float, float]] | None = None,
    xlabel: str = "transitions",
    title: str = "",
    xscale: str = "linear",
    ylabel: str = "average sum of rewards",
) -> None:
    """Mean curves with one standard error shaded.

    Args:
      curves: name -> (x, mean, sem). hlines: name -> (mean, sem), drawn dashed.
      xscale: "linear" or "log" (Fig. 5A spans 50 to 10^6 transitions).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name, (x, mean, sem) in curves.items():
        x, mean, sem = (np.asarray(v, float) for v in (x, mean, sem))
        (line,) = ax.plot(x, mean, label=name)
        ax.fill_between(x, mean - sem, mean + sem, color=line.get_color(), alpha=0.2)
    for i, (name, (mean, sem)) in enumerate((hlines or {}).items()):
        color = f"C{len(curves) + i}"
        ax.axhline(mean, linestyle="--", label=name, color=color)
        ax.axhspan(mean - sem, mean + sem, color=color, alpha=0.1)
    ax.set_xscale(xscale)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    _save(fig, path)
    plt.close(fig)


def task_returns(
    path: str,
    sets: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    optimal: Sequence[float] | None,
    title: str,
) -> None:
    """Returns on K test tasks, the tasks ordered by their optimum where it is known.

    Args:
      sets: name -> (mean [K], sem [K]) over seeds. optimal: [K] or None.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    first = np.asarray(next(iter(sets.values()))[0], float)
    order = np.argsort(np.asarray(optimal if optimal is not None else first, float))
    x = np.arange(len(order))
    if optimal is not None:
        ax.plot(x, np.asarray(optimal, float)[order], "k-", label="exact optimum")
    for name, (mean, sem) in sets.items():
        mean, sem = np.asarray(mean, float)[order], np.asarray(sem, float)[order]
        ax.errorbar(x, mean, yerr=sem, fmt="o", ms=3, capsize=2, label=name)
    ax.set_xlabel("test task (ordered by its optimum)" if optimal is not None else "test task")
    ax.set_ylabel("discounted return")
    ax.set_title(title)
    ax.legend(fontsize=8)
    _save(fig, path)
    plt.close(fig)
