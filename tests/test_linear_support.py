"""Optimistic linear support (sfagents/library_building/linear_support.py): corner weights
by hand, and OLS with the exact solver as its oracle on Deep Sea Treasure, where it must
find the convex coverage set of the known front."""

import numpy as np
import pytest

from sfagents import morl_metrics
from sfagents.envs import deep_sea_treasure, exact
from sfagents.library_building import linear_support as ls


def same_rows(a, b) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return a.shape == b.shape and all(np.isclose(b, row, atol=1e-6).all(1).any() for row in a)


def test_corner_weights_by_hand():
    # two objectives, each point best at one end: the ends and where they cross
    assert same_rows(ls.corner_weights([[1, 0], [0, 1]]), [[1, 0], [0, 1], [0.5, 0.5]])
    # (1, 0) and (0, 2) cross where w1 = 2 w2
    assert same_rows(ls.corner_weights([[1, 0], [0, 2]]), [[1, 0], [0, 1], [2 / 3, 1 / 3]])
    # a dominated point adds no corner
    assert same_rows(ls.corner_weights([[1, 0], [0, 1], [0.2, 0.2]]), [[1, 0], [0, 1], [0.5, 0.5]])
    # three objectives, the one-hot points: the extremes, the edges' midpoints, the centre
    third = 1 / 3
    want = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]
    assert same_rows(ls.corner_weights(np.eye(3)), want + [[third, third, third]])


def test_the_optimistic_value_interpolates_the_known_optima():
    asked = [[1, 0], [0, 1]]
    # V* = 1 at both ends: no convex V* can exceed 1 in between
    assert ls.optimistic_value([0.5, 0.5], asked, [1.0, 1.0]) == pytest.approx(1.0)
    assert ls.optimistic_value([0.25, 0.75], asked, [2.0, 0.0]) == pytest.approx(0.5)
    assert ls.optimistic_value([0.5, 0.5, 0], [[1, 0, 0], [0, 1, 0]], [1.0, 1.0]) == 1.0
    assert ls.optimistic_value([0, 0, 1], [[1, 0, 0], [0, 1, 0]], [1.0, 1.0]) == np.inf


@pytest.mark.parametrize("name", ["concave", "convex"])
def test_ols_with_the_exact_solver_finds_the_convex_coverage_set(name):
    gamma = 0.95
    env = deep_sea_treasure.DeepSeaTreasure(map=name)
    table = exact.tabulate(env)
    start = int(table.starts[0])

    def solve(w):  # the optimal policy's value vector for w
        return np.asarray(exact.solve(table, w, gamma, env.episode_length).psi[start])

    steps = ls.ols(solve, env.num_features)
    front = np.asarray(env.pareto_front(gamma))
    ccs = front[morl_metrics.convex_coverage_set(front)]
    found = np.unique(np.round([s.v for s in steps], 5), axis=0)
    assert same_rows(found, ccs), (found, ccs)
    # as many calls as the set has corners: one per point (the two extremes' and one per
    # point found between them) and one per corner between neighbours, which improves nothing
    assert len(steps) == 2 * len(ccs) - 1
    assert steps[0].priority == steps[1].priority == np.inf
    assert all(s.priority > 0 for s in steps)


@pytest.mark.parametrize("seed", range(6))
def test_ols_over_a_hidden_set_of_points_finds_its_convex_coverage_set(seed):
    # The oracle returns the best of 12 random points in three objectives for w: OLS must
    # end with exactly the points that are the only best for some w, each found once.
    points = np.random.default_rng(seed).uniform(0.0, 1.0, (12, 3))
    calls = []

    def solve(w):
        calls.append(w)
        return points[np.argmax(points @ w)]

    steps = ls.ols(solve, 3)
    ccs = points[morl_metrics.convex_coverage_set(points)]
    assert same_rows(np.unique([s.v for s in steps], axis=0), ccs)
    assert len(calls) == len(steps) < 100
    # at the end no corner of the found set promises more than the set already gives
    final = np.asarray([s.v for s in steps])
    for w in ls.corner_weights(final):
        assert np.max(points @ w) <= np.max(final @ w) + 1e-9


def exact_gpi(env, table, gamma):
    """An exact oracle that also keeps each policy's psi(s, a) [S, A, D], and the value of
    GPI over the policies found so far, by following GPI's actions from the start."""
    keep = gamma * (1.0 - np.asarray(table.terminated, np.float64))
    phi, nxt = np.asarray(table.phi, np.float64), np.asarray(table.next_index)
    start = int(table.starts[0])
    psis = []

    def solve(w):
        psi = np.asarray(exact.solve(table, w, gamma, env.episode_length).psi, np.float64)
        psis.append(phi + keep[..., None] * psi[nxt])  # [S, A, D]
        return psis[-1][start, np.argmax(psis[-1][start] @ w)]

    def gpi_value(w, steps):
        q = np.max(np.stack([p @ w for p in psis[: len(steps)]]), axis=0)  # [S, A]
        state, discount, total = start, 1.0, np.zeros(phi.shape[-1])
        for _ in range(env.episode_length):
            action = int(np.argmax(q[state]))
            total += discount * phi[state, action]
            if table.terminated[state, action]:
                break
            discount *= gamma
            state = int(nxt[state, action])
        return float(total @ w)

    return solve, gpi_value


@pytest.mark.parametrize("name", ["concave", "convex"])
def test_gpi_ls_with_exact_gpi_finds_optimal_policies_and_never_a_negative_priority(name):
    gamma = 0.95
    env = deep_sea_treasure.DeepSeaTreasure(map=name)
    table = exact.tabulate(env)
    solve, gpi_value = exact_gpi(env, table, gamma)
    steps = ls.ols(solve, env.num_features, priority=ls.gpi_improvement(gpi_value))
    front = np.asarray(env.pareto_front(gamma))
    ccs = front[morl_metrics.convex_coverage_set(front)]
    found = np.asarray([s.v for s in steps])
    # every call returns a policy optimal for its w, so the set is on the optimal surface
    for s in steps:
        assert s.w @ s.v == pytest.approx(np.max(front @ s.w), abs=1e-4)
    weights = morl_metrics.simplex_lattice(2, 100)
    assert morl_metrics.expected_utility(found, weights) <= (
        morl_metrics.expected_utility(ccs, weights) + 1e-6
    )
    # GPI is never worse than the best policy it combines (the GPI theorem)
    assert all(s.priority >= -1e-9 for s in steps)
    assert same_rows(found[:2], [ccs[-1], ccs[0]])  # the extremes: most treasure, least time


def test_exact_ccs_is_the_fronts_convex_coverage_set():
    env = deep_sea_treasure.DeepSeaTreasure(map="convex")
    front = np.asarray(env.pareto_front(0.9))
    found = np.unique(np.round([s.v for s in ls.exact_ccs(env, 0.9)], 5), axis=0)
    assert same_rows(found, front[morl_metrics.convex_coverage_set(front)])
