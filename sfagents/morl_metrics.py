"""The metrics of multi-objective RL, on value vectors: what a library of policies is worth
over the tasks w of the simplex.

A library gives one value vector per policy (the expected discounted sum of phi, a
point in R^D); the utility of a point v for the task w is w . v (paper Exp. 6, linear
tasks). Plain numpy, no JAX: these run on results.

  expected_utility     EUM (Zintgraf et al. 2015): the mean over a set of weights of the best
                       utility any point reaches.
  max_utility_loss     the largest shortfall, over a set of weights, of the best point's
                       utility from the optimum.
  per_task_scores      each task's return as a share of its own optimum (GPI's return at
                       the task's own w, not the best point's).
  hypervolume          the volume of the region the points dominate above a reference point.
  convex_coverage_set  the points that are the best, and the only best, for some w.
  simplex_lattice      weights evenly spaced on the simplex, to evaluate EUM over.

The GPI value of a library on any task, the other number the field reports, is
`sfagents.library.evaluate` (returns of GPI's policy in the environment, not of points).
"""

from __future__ import annotations

import itertools

import numpy as np


def _points(values, name: str = "values") -> np.ndarray:
    points = np.asarray(values, np.float64)
    if points.ndim != 2 or points.shape[0] == 0 or not np.all(np.isfinite(points)):
        raise ValueError(f"{name} has shape {points.shape}: allowed [N >= 1, D] finite values")
    return points


def simplex_lattice(dim: int, divisions: int) -> np.ndarray:
    """Every w >= 0 with sum 1 whose entries are multiples of 1 / `divisions` (Das and
    Dennis's lattice): [C(divisions + dim - 1, dim - 1), dim], in lexicographic order.

    morl-baselines evaluates EUM on pymoo's Riesz s-energy points instead (a seeded
    optimisation); with dim = 2 both are the evenly spaced points of the segment.
    """
    if dim < 1 or divisions < 1:
        raise ValueError(f"simplex_lattice({dim}, {divisions}): allowed dim >= 1, divisions >= 1")
    rows = [c for c in itertools.product(range(divisions + 1), repeat=dim) if sum(c) == divisions]
    return np.asarray(rows, np.float64) / divisions


def utilities(values, weights) -> np.ndarray:
    """The best utility for each weight: max_n w_k . v_n, values [N, D], weights [K, D] -> [K]."""
    return np.max(_points(weights, "weights") @ _points(values).T, axis=1)


def expected_utility(values, weights) -> float:
    """EUM = mean over k of max_n w_k . v_n (values [N, D], weights [K, D])."""
    return float(np.mean(utilities(values, weights)))


def max_utility_loss(values, weights, optimal) -> float:
    """max over k of (u*_k - max_n w_k . v_n), with u*_k the optimal utility of w_k: `optimal`
    is [K] utilities (e.g. exact optima) or [M, D] value vectors (a known front)."""
    optimal = np.asarray(optimal, np.float64)
    best = optimal if optimal.ndim == 1 else utilities(optimal, weights)
    return float(np.max(best - utilities(values, weights)))


def per_task_scores(returns, optimal) -> np.ndarray:
    """Each task's return against its own optimum: 1 - (R*_t - R_t) / |R*_t|, which is
    R_t / R*_t where the optimum is positive and the relative shortfall from it where it
    is not (Deep Sea Treasure's time-heavy tasks), so one policy's value never counts for
    another task, as it may in EUM. returns [..., T], optimal [T] (none 0) -> [..., T]."""
    optimal = np.asarray(optimal, np.float64)
    if optimal.ndim != 1 or not np.all(np.isfinite(optimal)) or np.any(optimal == 0):
        raise ValueError(f"optimal is {optimal.tolist()}: allowed [T] finite nonzero optima")
    return 1.0 - (optimal - np.asarray(returns, np.float64)) / np.abs(optimal)


def hypervolume(values, reference) -> float:
    """The volume of {x : reference <= x <= v for some point v} (every objective maximised).

    Points not strictly above the reference in every objective add nothing. Exact: the
    points are swept along the last objective, and each slab between consecutive levels
    adds its height times the (D - 1)-dimensional hypervolume of the points above it.
    """
    points = _points(values)
    reference = np.asarray(reference, np.float64)
    if reference.shape != (points.shape[1],):
        raise ValueError(f"reference has shape {reference.shape}: allowed [{points.shape[1]}]")
    return _hypervolume(points[np.all(points > reference, axis=1)], reference)


def _hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    if len(points) == 0:
        return 0.0
    if points.shape[1] == 1:
        return float(points[:, 0].max() - reference[0])
    levels = np.unique(points[:, -1])[::-1]  # descending
    volume = 0.0
    for i, level in enumerate(levels):
        below = levels[i + 1] if i + 1 < len(levels) else reference[-1]
        above = points[points[:, -1] >= level, :-1]
        volume += (level - below) * _hypervolume(above, reference[:-1])
    return volume


def convex_coverage_set(values, tolerance: float = 1e-9) -> np.ndarray:
    """The indices (ascending) of the points that are the unique best for some w of the
    simplex: max delta over w >= 0, sum w = 1, of min over the other distinct points u of
    w . (v - u) is above `tolerance` (a linear program, `witness`). Of equal points only
    the first counts; a point that is never strictly best (it ties everywhere it is best,
    or is dominated) is left out, so no point of the set is redundant."""
    points = _points(values)
    _, first = np.unique(points, axis=0, return_index=True)
    keep = []
    for i in sorted(first):
        others = np.delete(points, i, axis=0)
        if not np.any(np.any(others != points[i], axis=1)):
            keep.append(i)
            continue
        found = witness(points, i)
        if found is not None and found[1] > tolerance:
            keep.append(i)
    return np.asarray(keep, np.int64)


def witness(values, i: int) -> tuple[np.ndarray, float] | None:
    """The w of the simplex where point i beats every other distinct point by the most, and
    that margin: max delta s.t. w . (v_i - u) >= delta for each other u (a linear
    program); None if the program fails. values [N, D] -> (w [D], delta)."""
    from scipy.optimize import linprog  # imported here: only this needs it

    points = _points(values)
    d = points.shape[1]
    others = np.delete(points, i, axis=0)
    others = others[np.any(others != points[i], axis=1)]
    # variables (w [D], delta); minimise -delta s.t. w . (u - v) + delta <= 0 for each u
    result = linprog(
        c=np.r_[np.zeros(d), -1.0],
        A_ub=np.c_[others - points[i], np.ones(len(others))],
        b_ub=np.zeros(len(others)),
        A_eq=np.r_[np.ones(d), 0.0][None],
        b_eq=[1.0],
        bounds=[(0, None)] * d + [(None, None)],
        method="highs",
    )
    return (result.x[:d], -result.fun) if result.status == 0 else None
