"""Tests of the Scavenger environment against protocol section 1.

Expectations are computed by hand from the specification (positions, phi,
rewards, counts) or by small numpy re-implementations of the rules written
from the spec (`reference_obs`, `reference_move`), never copied from runs of
the code under test.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from spec_reference import (  # noqa: I001
    ARENA,
    DOWN,
    LEFT,
    RIGHT,
    SPEC_WALL,
    UP,
    make_state,
    nonzero_inputs,
    reference_move,
    reference_obs,
)

from sfagents.envs import base, scavenger, task_params
from sfagents.envs.base import EnvParams
from sfagents.envs.scavenger import Scavenger
from sfagents.types import Inputs

ENV = Scavenger()  # linear, 10 objects, 50 steps, no respawn
DEFAULT = ENV.default_params()  # w = (1, -1)


def type_counts(grid, num_types=2) -> np.ndarray:
    """Per-type object counts of a grid (any leading batch axes): int [..., D]."""
    grid = np.asarray(grid)
    return np.stack([(grid == k + 1).sum(axis=(-2, -1)) for k in range(num_types)], axis=-1)


def assert_trees_equal(actual, expected):
    """Leaf-wise exact equality of two pytrees."""
    jax.tree.map(np.testing.assert_array_equal, actual, expected)


def stack(trees):
    """Stacks a list of pytrees along a new leading axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


@functools.cache
def jitted_step(env: Scavenger, batched: bool):
    """`scavenger.step` with `env` closed over, jitted (and vmapped over all but the params
    if `batched`): (key, state, action, params) -> (obs, state, TimeStep)."""
    fn = lambda key, state, action, params: scavenger.step(key, state, action, env, params)
    if batched:
        fn = jax.vmap(fn, in_axes=(0, 0, 0, None))
    return jax.jit(fn)


@functools.cache
def jitted_reset(env: Scavenger, batched: bool):
    """`scavenger.reset` with `env` closed over, jitted (and vmapped if `batched`)."""
    fn = lambda key: scavenger.reset(key, env)
    if batched:
        fn = jax.vmap(fn)
    return jax.jit(fn)


# --------------------------------------------------------------------------
# Tables of hand-built one-step cases, each run under jit and under vmap.
# --------------------------------------------------------------------------


class Case(NamedTuple):
    """One hand-computed step.

    Attributes:
      name: test id.
      agent: (x, y) before the step.
      objects: ((x, y), type) pairs on the grid before the step.
      action: the action.
      agent_after: (x, y) expected after the step.
      collected: the type expected to be collected, or None.
      reward: the expected reward.
      t: the clock before the step.
    """

    name: str
    agent: tuple[int, int]
    objects: tuple
    action: int
    agent_after: tuple[int, int]
    collected: int | None
    reward: float
    t: int = 3


# Objects that no move case below walks onto.
_SCENERY = (((8, 8), 0), ((2, 9), 1), ((9, 2), 1))

MOVE_CASES = (
    Case("up", (5, 5), _SCENERY, UP, (5, 6), None, 0.0),
    Case("down", (5, 5), _SCENERY, DOWN, (5, 4), None, 0.0),
    Case("left", (5, 5), _SCENERY, LEFT, (4, 5), None, 0.0),
    Case("right", (5, 5), _SCENERY, RIGHT, (6, 5), None, 0.0),
    Case("up_from_corner", (1, 1), _SCENERY, UP, (1, 2), None, 0.0),
    Case("right_from_corner", (1, 1), _SCENERY, RIGHT, (2, 1), None, 0.0),
    Case("left_into_wall_x0", (1, 5), _SCENERY, LEFT, (1, 5), None, 0.0),
    Case("down_into_wall_y0", (5, 1), _SCENERY, DOWN, (5, 1), None, 0.0),
    Case("left_into_wall_corner", (1, 1), _SCENERY, LEFT, (1, 1), None, 0.0),
    Case("down_into_wall_corner", (1, 1), _SCENERY, DOWN, (1, 1), None, 0.0),
    # x = 10 + 1 wraps to x = 0, a wall: the agent stays.
    Case("right_wraps_into_wall", (10, 5), _SCENERY, RIGHT, (10, 5), None, 0.0),
    # y = 10 + 1 wraps to y = 0, a wall: the agent stays.
    Case("up_wraps_into_wall", (5, 10), _SCENERY, UP, (5, 10), None, 0.0),
    Case("right_wraps_at_far_corner", (10, 10), _SCENERY, RIGHT, (10, 10), None, 0.0),
    Case("up_wraps_at_far_corner", (10, 10), _SCENERY, UP, (10, 10), None, 0.0),
    Case("left_from_far_edge", (10, 5), _SCENERY, LEFT, (9, 5), None, 0.0),
    Case("down_from_far_edge", (5, 10), _SCENERY, DOWN, (5, 9), None, 0.0),
)

# w = (1, -1): collecting type 0 gives +1, type 1 gives -1.
_PICKUP_OBJECTS = (((4, 5), 0), ((4, 3), 1), ((3, 4), 1), ((5, 4), 0), ((9, 9), 1))
PICKUP_CASES = (
    Case("up_type0", (4, 4), _PICKUP_OBJECTS, UP, (4, 5), 0, 1.0),
    Case("down_type1", (4, 4), _PICKUP_OBJECTS, DOWN, (4, 3), 1, -1.0),
    Case("left_type1", (4, 4), _PICKUP_OBJECTS, LEFT, (3, 4), 1, -1.0),
    Case("right_type0", (4, 4), _PICKUP_OBJECTS, RIGHT, (5, 4), 0, 1.0),
    Case("edge_type1", (10, 8), (((10, 9), 1),), UP, (10, 9), 1, -1.0),
    Case("blocked_by_wall_no_pickup", (1, 4), _PICKUP_OBJECTS, LEFT, (1, 4), None, 0.0),
    Case("empty_cell_no_pickup", (7, 7), _PICKUP_OBJECTS, UP, (7, 8), None, 0.0),
)


def _linear_cases(w):
    """Pickups of each type and an empty step for the linear task w."""
    objects = (((2, 3), 0), ((3, 2), 1), ((6, 6), 0))
    return (
        Case("type0", (2, 2), objects, UP, (2, 3), 0, w[0]),
        Case("type1", (2, 2), objects, RIGHT, (3, 2), 1, w[1]),
        Case("nothing", (2, 2), objects, DOWN, (2, 1), None, 0.0),
    )


def _abundant_case(name, count0, count1, collected, reward):
    """Agent at (5, 5) steps UP onto (5, 6); the grid holds count0/count1 objects in all.

    The object at (5, 6) is of type `collected` (or absent when None); the rest
    fill rows x = 8 (type 0) and x = 9 (type 1).
    """
    objects = []
    left = [count0, count1]
    if collected is not None:
        objects.append(((5, 6), collected))
        left[collected] -= 1
    objects += [((8, y), 0) for y in range(1, 1 + left[0])]
    objects += [((9, y), 1) for y in range(1, 1 + left[1])]
    return Case(name, (5, 5), tuple(objects), UP, (5, 6), collected, reward)


# Counts are those before the pickup, including the object collected.
ABUNDANT_CASES = (
    _abundant_case("more_of_type0_take0", 3, 2, 0, 1.0),
    _abundant_case("fewer_of_type0_take0", 2, 3, 0, -1.0),
    _abundant_case("tie_take0", 3, 3, 0, 1.0),
    # After the pickup type 1 would be scarcer (2 vs 1): counts before decide.
    _abundant_case("tie_take1_counts_before", 2, 2, 1, 1.0),
    _abundant_case("fewer_of_type1_take1", 3, 2, 1, -1.0),
    _abundant_case("more_of_type1_take1", 1, 5, 1, 1.0),
    _abundant_case("last_object", 1, 0, 0, 1.0),
    _abundant_case("minority_single", 1, 9, 0, -1.0),
    _abundant_case("nothing_collected", 4, 4, None, 0.0),
)

# The clock: done exactly when the step brings t to episode_length (50).
TRUNCATION_CASES = (
    Case("t0", (5, 5), _SCENERY, UP, (5, 6), None, 0.0, t=0),
    Case("t48_not_done", (5, 5), _SCENERY, UP, (5, 6), None, 0.0, t=48),
    Case("t49_done", (5, 5), _SCENERY, UP, (5, 6), None, 0.0, t=49),
    Case("t49_blocked_still_counts", (1, 5), _SCENERY, LEFT, (1, 5), None, 0.0, t=49),
)

# (env, params, cases); the two linear tables share one env (one program), w is data.
TABLES = {
    "moves": (ENV, DEFAULT, MOVE_CASES),
    "pickups": (ENV, DEFAULT, PICKUP_CASES),
    "linear_w_a": (ENV, task_params(ENV, (0.3, -0.7)), _linear_cases((0.3, -0.7))),
    "linear_w_b": (
        ENV,
        EnvParams(w=jnp.asarray((-2.5, 4.0), jnp.float32)),
        _linear_cases((-2.5, 4.0)),
    ),
    "more_abundant": (Scavenger(task="more_abundant"), DEFAULT, ABUNDANT_CASES),
    "truncation": (ENV, DEFAULT, TRUNCATION_CASES),
}


@functools.cache
def run_table(table: str, mode: str):
    """Runs every case of a table once: one jitted call per case, or one vmapped batch.

    Returns:
      A list, per case, of (state_before, obs, state_after, TimeStep) as numpy values.
    """
    env, params, cases = TABLES[table]
    states = [make_state(c.agent, c.objects, c.t, env.num_types) for c in cases]
    actions = jnp.asarray([c.action for c in cases], jnp.int32)
    keys = jax.random.split(jax.random.key(0), len(cases))
    if mode == "jit":
        fn = jitted_step(env, batched=False)
        outs = [fn(keys[i], states[i], actions[i], params) for i in range(len(cases))]
        outs = [jax.device_get(o) for o in outs]
    else:
        fn = jitted_step(env, batched=True)
        batch = jax.device_get(fn(keys, stack(states), actions, params))
        outs = [jax.tree.map(lambda x, i=i: x[i], batch) for i in range(len(cases))]
    return [(jax.device_get(s), *o) for s, o in zip(states, outs, strict=True)]


def table_params(table):
    """pytest parameters (table, index, mode) for every case of a table."""
    _, _, cases = TABLES[table]
    return [
        pytest.param(table, i, mode, id=f"{table}-{c.name}-{mode}")
        for i, c in enumerate(cases)
        for mode in ("jit", "vmap")
    ]


def check_case(table, index, mode):
    """Asserts every hand-computed consequence of one step case."""
    env, _, cases = TABLES[table]
    case = cases[index]
    before, obs, after, ts = run_table(table, mode)[index]
    reward, phi = ts.reward, ts.phi
    d = env.num_types

    np.testing.assert_array_equal(after.agent, case.agent_after)
    assert after.t == case.t + 1
    assert ts.truncated.dtype == np.bool_ and ts.terminated.dtype == np.bool_
    assert ts.truncated == (case.t + 1 >= env.episode_length)
    assert not ts.terminated  # Scavenger never terminates
    assert reward.dtype == np.float32

    expected_phi = np.zeros(d, np.float32)
    expected_grid = np.array(before.grid)
    expected_counts = np.array(before.counts)
    if case.collected is not None:
        expected_phi[case.collected] = 1.0
        assert expected_grid[case.agent_after] == case.collected + 1, "bad fixture"
        expected_grid[case.agent_after] = 0
        expected_counts[case.collected] -= 1
    assert phi.dtype == np.float32
    np.testing.assert_array_equal(phi, expected_phi)
    assert reward == np.float32(case.reward)
    np.testing.assert_array_equal(after.grid, expected_grid)
    np.testing.assert_array_equal(after.counts, expected_counts)
    np.testing.assert_array_equal(after.counts, type_counts(after.grid, d))
    np.testing.assert_array_equal(obs, reference_obs(after.grid, after.agent, d))


@pytest.mark.parametrize("table, index, mode", table_params("moves"))
def test_moves_and_walls(table, index, mode):
    """Each move, walls and the modulo wrap into the wall cross; the step always counts."""
    check_case(table, index, mode)


@pytest.mark.parametrize("table, index, mode", table_params("pickups"))
def test_pickups(table, index, mode):
    """Pickup of each type: phi one-hot, object removed, count decremented; none: phi zeros."""
    check_case(table, index, mode)


@pytest.mark.parametrize(
    "table, index, mode",
    table_params("linear_w_a") + table_params("linear_w_b"),
)
def test_linear_reward_is_phi_dot_w(table, index, mode):
    """The linear task's reward is exactly phi . w, for several w."""
    check_case(table, index, mode)


@pytest.mark.parametrize("table, index, mode", table_params("more_abundant"))
def test_more_abundant_reward(table, index, mode):
    """+1 for the type whose count before the pickup is >= the other's, -1 otherwise."""
    check_case(table, index, mode)


@pytest.mark.parametrize("table, index, mode", table_params("truncation"))
def test_truncation(table, index, mode):
    """truncated is false before episode_length and true on the step that reaches it."""
    check_case(table, index, mode)


def test_more_abundant_reward_function_three_types():
    """With three types the collected type must be >= every other type's count."""
    env = Scavenger(task="more_abundant", num_types=3)
    w = jnp.zeros(3, jnp.float32)  # not used by this task
    fn = jax.jit(lambda phi, counts: scavenger.reward(phi, counts, env, w))
    eye = np.eye(3, dtype=np.float32)
    cases = [  # (collected type, counts before, expected)
        (0, (3, 1, 2), 1.0),
        (1, (3, 1, 2), -1.0),
        (2, (3, 1, 2), -1.0),
        (2, (1, 1, 4), 1.0),
        (1, (2, 2, 1), 1.0),
        (2, (2, 2, 1), -1.0),
    ]
    for kind, counts, expected in cases:
        assert fn(eye[kind], jnp.asarray(counts, jnp.int32)) == expected, (kind, counts)
    assert fn(np.zeros(3, np.float32), jnp.asarray((1, 2, 3), jnp.int32)) == 0.0


def test_episode_truncates_after_episode_length_steps():
    """Stepping from reset, truncated is false for the first L - 1 steps and true at step L;
    terminated is never set."""
    length = 7
    env = Scavenger(episode_length=length)
    params = env.default_params()

    @jax.jit
    def episode(key):
        _, state = scavenger.reset(key, env)

        def body(state, action):
            _, state, ts = scavenger.step(key, state, action, env, params)
            return state, (ts.truncated, ts.terminated, state.t)

        return jax.lax.scan(body, state, jnp.arange(length) % 4)[1]

    done, terminated, t = jax.device_get(episode(jax.random.key(3)))
    np.testing.assert_array_equal(done, [False] * (length - 1) + [True])
    np.testing.assert_array_equal(terminated, [False] * length)
    np.testing.assert_array_equal(t, np.arange(1, length + 1))


# --------------------------------------------------------------------------
# Respawn.
# --------------------------------------------------------------------------


def _full_grid_objects(empty):
    """Objects of alternating type on every walkable cell except the `empty` ones."""
    return tuple(
        ((x, y), (x + y) % 2)
        for x in range(1, ARENA)
        for y in range(1, ARENA)
        if (x, y) not in empty
    )


@functools.cache
def _respawn_many_keys(env: Scavenger):
    """One state, one action, many keys: jit(vmap over keys) of `scavenger.step` (w = (1, -1))."""
    params = env.default_params()
    fn = lambda key, state, action: scavenger.step(key, state, action, env, params)
    return jax.jit(jax.vmap(fn, in_axes=(0, None, None)))


@pytest.mark.parametrize(
    "free_cells",
    [
        pytest.param(((4, 4), (9, 9)), id="two_candidate_cells"),
        pytest.param(((4, 4),), id="only_the_agents_old_cell"),
    ],
)
def test_respawn_never_on_agent_object_or_wall(free_cells):
    """On a nearly full grid the new object lands only on a free cell, uniformly.

    The agent at (4, 4) steps UP onto an object at (4, 5). The cells free
    afterwards, the agent's excluded, are the agent's old cell (4, 4) and, in
    the first variant, (9, 9): the respawn must pick one of them, each with
    probability 1 / len(candidates), and its type is uniform.
    """
    num_keys = 2000
    objects = _full_grid_objects(empty=set(free_cells))
    env = Scavenger(respawn=True, num_objects=len(objects))
    state = make_state((4, 4), objects)
    kind_at_target = (4 + 5) % 2
    fn = _respawn_many_keys(env)
    keys = jax.random.split(jax.random.key(1), num_keys)
    _, after, ts = jax.device_get(fn(keys, state, jnp.int32(UP)))
    reward, phi = ts.reward, ts.phi

    np.testing.assert_array_equal(after.agent, np.broadcast_to([4, 5], (num_keys, 2)))
    np.testing.assert_array_equal(phi, np.broadcast_to(np.eye(2)[kind_at_target], (num_keys, 2)))
    np.testing.assert_array_equal(reward, np.full(num_keys, -1.0, np.float32))
    grids = after.grid
    assert (grids[:, 4, 5] == 0).all(), "respawned onto the agent"
    assert (grids[:, SPEC_WALL] == 0).all(), "respawned onto a wall"
    np.testing.assert_array_equal((grids > 0).sum(axis=(1, 2)), len(objects))
    np.testing.assert_array_equal(after.counts, type_counts(grids))
    # Nothing else changed: the old objects stay, only free cells can be filled.
    before = np.asarray(state.grid)
    changed = grids != before
    allowed = np.zeros((ARENA, ARENA), bool)
    allowed[4, 5] = True
    for cell in free_cells:
        allowed[cell] = True
    assert not changed[:, ~allowed].any(), "an existing object was overwritten"
    chosen = np.stack([grids[:, x, y] > 0 for x, y in free_cells], axis=1)
    np.testing.assert_array_equal(chosen.sum(axis=1), 1)
    # Uniform cell and type: binomial counts within 5 standard errors.
    p = 1.0 / len(free_cells)
    tol = 5 * math.sqrt(num_keys * p * (1 - p)) + 1e-9
    assert abs(chosen[:, 0].sum() - num_keys * p) <= tol
    new_types = np.where(chosen, np.stack([grids[:, x, y] for x, y in free_cells], 1), 0).sum(1)
    assert abs((new_types == 1).sum() - num_keys / 2) <= 5 * math.sqrt(num_keys / 4)


def test_respawn_without_pickup_adds_nothing():
    """With respawn on, a step that collects nothing (here a bump into x = 0) adds nothing."""
    num_keys = 2000
    objects = _full_grid_objects(empty={(1, 5), (9, 9)})
    env = Scavenger(respawn=True, num_objects=len(objects))
    state = make_state((1, 5), objects)
    fn = _respawn_many_keys(env)
    keys = jax.random.split(jax.random.key(2), num_keys)
    _, after, ts = jax.device_get(fn(keys, state, jnp.int32(LEFT)))
    reward, phi = ts.reward, ts.phi
    shape = (num_keys, ARENA, ARENA)
    np.testing.assert_array_equal(after.grid, np.broadcast_to(state.grid, shape))
    np.testing.assert_array_equal(after.counts, np.broadcast_to(state.counts, (num_keys, 2)))
    assert (phi == 0).all() and (reward == 0).all()


def test_no_respawn_pickup_removes_object_for_every_key():
    """Reference protocol: a pickup leaves one object fewer, whatever the key."""
    objects = _full_grid_objects(empty={(4, 4), (9, 9)})
    env = Scavenger(respawn=False, num_objects=len(objects))
    state = make_state((4, 4), objects)
    fn = _respawn_many_keys(env)
    keys = jax.random.split(jax.random.key(3), 64)
    _, after, _ = jax.device_get(fn(keys, state, jnp.int32(UP)))
    expected = np.array(state.grid)
    expected[4, 5] = 0
    np.testing.assert_array_equal(after.grid, np.broadcast_to(expected, (64, ARENA, ARENA)))
    np.testing.assert_array_equal(after.counts, type_counts(after.grid))


# --------------------------------------------------------------------------
# Observation.
# --------------------------------------------------------------------------


@pytest.mark.parametrize("agent", [(1, 1), (3, 7), (10, 10), (10, 1), (6, 4)])
def test_observation_is_egocentric(agent):
    """obs[(p - agent) % 11] holds what is at p; agent at [0, 0]; the wall cross moves."""
    objects = (((5, 2), 1), ((2, 9), 0), ((9, 9), 1), ((1, 10), 0))
    objects = tuple(o for o in objects if o[0] != agent)
    state = make_state(agent, objects)
    obs = np.asarray(jax.jit(lambda s: scavenger.observe(s, ENV))(state))
    np.testing.assert_array_equal(jax.jit(ENV.observe)(state), obs)  # the method, the same
    assert obs.dtype == np.float32
    assert obs.shape == (11, 11, 4) == ENV.obs_shape
    ax, ay = agent
    for (x, y), kind in objects:
        i, j = (x - ax) % 11, (y - ay) % 11
        assert obs[i, j, kind] == 1.0 and obs[i, j].sum() == 1.0
    # Object channels hold exactly the objects.
    assert obs[..., 0].sum() + obs[..., 1].sum() == len(objects)
    # Agent channel: one-hot at [0, 0].
    expected_agent = np.zeros((11, 11), np.float32)
    expected_agent[0, 0] = 1.0
    np.testing.assert_array_equal(obs[..., 2], expected_agent)
    # Wall channel: row x = 0 lands at i = -ax mod 11, column y = 0 at j = -ay mod 11.
    expected_wall = np.zeros((11, 11), np.float32)
    expected_wall[(-ax) % 11, :] = 1.0
    expected_wall[:, (-ay) % 11] = 1.0
    np.testing.assert_array_equal(obs[..., 3], expected_wall)
    assert obs[..., 3].sum() == 21
    np.testing.assert_array_equal(obs, reference_obs(state.grid, agent))


@pytest.mark.parametrize("num_types", [2, 3])
def test_nonzero_inputs_are_the_entries_some_state_sets(num_types):
    """Over many random states, the observation entries ever nonzero are exactly
    the spec's `nonzero_inputs`: none outside it is ever set, and every one inside it is set
    somewhere; `nonzero_part` cuts out exactly those, in order."""
    env = Scavenger(num_types=num_types, respawn=True)
    params = task_params(env, (1.0,) * num_types)
    n = 3000
    keys = jax.random.split(jax.random.key(7), 2)
    obs0, states = jax.vmap(lambda k: scavenger.reset(k, env))(jax.random.split(keys[0], n))
    actions = jax.random.randint(keys[1], (n,), 0, 4)
    after = jax.vmap(lambda s, a: scavenger.step(keys[1], s, a, env, params))(states, actions)
    obs = np.concatenate([obs0, after[0]])
    ever = np.flatnonzero(obs.reshape(len(obs), -1).any(axis=0))
    rows = nonzero_inputs(env.num_channels)
    np.testing.assert_array_equal(ever, rows)
    assert len(rows) == 1 + 120 * (env.num_channels - 1)
    agent_at_origin = env.num_types  # flat index of [0, 0, agent channel]
    assert (obs.reshape(len(obs), -1)[:, agent_at_origin] == 1.0).all()
    # nonzero_part cuts out the same entries in the same order, here on values that are not
    # an observation's, so that any entry out of place shows
    noise = jax.random.uniform(jax.random.key(1), (3, 2, *env.obs_shape))
    np.testing.assert_array_equal(scavenger.nonzero_part(noise), noise.reshape(3, 2, -1)[..., rows])
    # ... and it is what the env tells the networks to read
    np.testing.assert_array_equal(env.inputs().flat(noise), noise.reshape(3, 2, -1)[..., rows])


def test_observation_hand_example():
    """A fully hand-placed check: agent (3, 7), type-1 object at (5, 2) -> obs[2, 6, 1]."""
    state = make_state((3, 7), (((5, 2), 1),))
    obs = np.asarray(scavenger.observe(state, ENV))
    assert obs[2, 6, 1] == 1.0
    assert obs[..., 1].sum() == 1.0 and obs[..., 0].sum() == 0.0
    assert obs[8, 3, 3] == 1.0  # the wall cell (0, 10): ((0 - 3) % 11, (10 - 7) % 11)
    assert obs[1, 4, 3] == 1.0  # the wall cell (4, 0): ((4 - 3) % 11, (0 - 7) % 11)
    assert obs[1, 5, 3] == 0.0  # (4, 1) is floor


# --------------------------------------------------------------------------
# The environment protocol: settings, their validation, the params (w as data).
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        pytest.param({"task": "fetch"}, r"Scavenger\.task='fetch'", id="unknown_task"),
        pytest.param({"num_objects": 100}, r"Scavenger\.num_objects=100\b", id="too_many_100"),
        pytest.param({"num_objects": 150}, r"Scavenger\.num_objects=150\b", id="too_many_150"),
        pytest.param({"episode_length": 0}, r"Scavenger\.episode_length=0\b", id="length_zero"),
        pytest.param({"episode_length": -5}, r"Scavenger\.episode_length=-5\b", id="length_neg"),
    ],
)
def test_env_validation(kwargs, match):
    """Invalid settings raise ValueError naming the field and the value."""
    with pytest.raises(ValueError, match=match):
        Scavenger(**kwargs)
    if "episode_length" in kwargs:  # the protocol's replace validates too
        with pytest.raises(ValueError, match=match):
            ENV.with_episode_length(kwargs["episode_length"])


@pytest.mark.parametrize(
    "w, field, match",
    [
        pytest.param((1.0,), "w", r"^w=\(1\.0,\) is invalid: allowed .* 2 finite", id="short"),
        pytest.param((1.0, 2.0, 3.0), "w", r"^w=\(1\.0, 2\.0, 3\.0\) is invalid", id="long"),
        pytest.param((1.0, np.nan), "w", r"^w=\(1\.0, nan\) is invalid: .*finite", id="w_nan"),
        pytest.param((np.inf, 0.0), "w", r"^w=\(inf, 0\.0\) is invalid: .*finite", id="w_inf"),
        pytest.param(("a", "b"), "w", r"^w=\('a', 'b'\) is invalid: .*2 finite", id="w_text"),
        pytest.param((True, False), "w", r"^w=\(True, False\) is invalid", id="w_bools"),
        pytest.param(None, "w", r"^w=None is invalid", id="w_none"),
        pytest.param("12", "w", r"^w='12' is invalid", id="w_string"),
        pytest.param((1.0,), "tasks[3]", r"^tasks\[3\]=\(1\.0,\) is invalid", id="named_field"),
    ],
)
def test_task_params_validation(w, field, match):
    """A task vector of the wrong length, or not finite, or not numbers: ValueError naming
    the field (`w` unless told) and the value."""
    with pytest.raises(ValueError, match=match):
        task_params(ENV, w, field)


def test_task_params_and_default_params():
    """Default w: the paper's w3 = (1, -1) for two types, ones otherwise; `task_params`
    gives float32 [D] from any sequence of numbers (ints included)."""
    w = DEFAULT.w
    assert isinstance(DEFAULT, EnvParams) and w.dtype == jnp.float32 and w.shape == (2,)
    np.testing.assert_array_equal(w, [1.0, -1.0])
    for num_types in (1, 3):
        w = Scavenger(num_types=num_types).default_params().w
        assert w.dtype == jnp.float32
        np.testing.assert_array_equal(w, np.ones(num_types))
    params = task_params(ENV, [2, -1])
    assert params.w.dtype == jnp.float32 and params.w.shape == (2,)
    np.testing.assert_array_equal(params.w, [2.0, -1.0])


def test_env_valid_edges_are_hashable():
    """The boundaries 99 objects and episode_length 1 are valid; environments are static
    arguments: equal settings give equal, equally hashed environments (numpy scalars and
    bools normalised or equal), other settings another one; `spec` is their JSON."""
    env = Scavenger(num_objects=99, episode_length=1)
    same = Scavenger(num_objects=np.int64(99), episode_length=1, respawn=np.bool_(False))
    assert same.respawn is False
    assert env == same and hash(env) == hash(same)
    assert env != Scavenger(num_objects=98, episode_length=1)
    assert env != Scavenger(num_objects=99, episode_length=1, respawn=True)
    assert len({env, same, Scavenger(num_objects=99, episode_length=1)}) == 1
    spec = same.spec()
    assert spec == {
        "episode_length": 1,
        "num_objects": 99,
        "num_types": 2,
        "respawn": False,
        "task": "linear",
    }
    assert type(spec["num_objects"]) is int
    assert Scavenger(**spec) == env
    assert ENV.with_episode_length(40) == Scavenger(episode_length=40)


def test_protocol_attributes():
    """The protocol's attributes, from the settings."""
    for env in (ENV, Scavenger(num_types=3, respawn=True, task="more_abundant")):
        assert isinstance(env, base.Environment)
        d = env.num_types
        assert env.num_actions == scavenger.NUM_ACTIONS == 4
        assert env.num_features == d and env.num_channels == d + 2
        assert env.obs_shape == (11, 11, d + 2)
        assert env.fixed_horizon is True
        assert env.step_uses_key is env.respawn
        assert env.inputs() == Inputs(env.obs_shape, scavenger.nonzero_part)
        assert env.inputs().keep is scavenger.nonzero_part
        assert env.default_params().w.shape == (d,)


def test_methods_are_the_module_functions():
    """`env.reset` / `env.step` / `env.observe` give what the module functions give, respawn
    (the step's key) included."""
    env = Scavenger(respawn=True, num_objects=60)
    params = task_params(env, (0.5, 2.0))
    key_reset, key_step = jax.random.split(jax.random.key(11))
    obs, state = jax.jit(env.reset)(key_reset, params)
    assert_trees_equal((obs, state), jax.jit(lambda k: scavenger.reset(k, env))(key_reset))
    np.testing.assert_array_equal(env.observe(state), obs)
    method = jax.jit(env.step)
    function = jax.jit(lambda k, s, a: scavenger.step(k, s, a, env, params))
    actions = jnp.arange(8, dtype=jnp.int32) % 4
    keys = jax.random.split(key_step, 8)
    for key, action in zip(keys, actions, strict=True):
        by_method = method(key, state, action, params)
        assert_trees_equal(by_method, function(key, state, action))
        assert isinstance(by_method[2], base.TimeStep)
        state = by_method[1]


def test_task_vector_is_data_one_program_for_every_w():
    """w lives in the params: a jitted function of (state, params) closing over the env
    traces once for every w, and each call's reward is that w's phi . w."""
    traces = []

    @jax.jit
    def rewards(state, params):
        traces.append(None)  # runs at trace time only
        steps = [ENV.step(jax.random.key(0), state, jnp.int32(a), params) for a in (UP, RIGHT)]
        return jnp.stack([ts.reward for _, _, ts in steps])

    state = make_state((2, 2), (((2, 3), 0), ((3, 2), 1)))  # UP: type 0, RIGHT: type 1
    for w in ((1.0, -1.0), (0.3, -0.7), (-2.5, 4.0), (0.0, 0.0)):
        np.testing.assert_array_equal(rewards(state, task_params(ENV, w)), np.float32(w))
    np.testing.assert_array_equal(rewards(state, DEFAULT), [1.0, -1.0])
    assert len(traces) == 1


def test_reset_with_99_objects_fills_every_cell_but_the_agents():
    """With 99 objects the agent gets the one walkable cell left."""
    env = Scavenger(num_objects=99)
    keys = jax.random.split(jax.random.key(4), 16)
    _, state = jax.device_get(jitted_reset(env, batched=True)(keys))
    occupied = state.grid > 0
    occupied[np.arange(16), state.agent[:, 0], state.agent[:, 1]] = True
    np.testing.assert_array_equal(occupied, np.broadcast_to(~SPEC_WALL, (16, 11, 11)))
    np.testing.assert_array_equal(state.counts.sum(axis=1), 99)


# --------------------------------------------------------------------------
# Reset: distribution of types and placement.
# --------------------------------------------------------------------------


def test_reset_distribution():
    """Types are Binomial(10, 1/2); placement uniform; agent never on a wall or an object."""
    n = 4000
    keys = jax.random.split(jax.random.key(5), n)
    obs, state = jax.device_get(jitted_reset(ENV, batched=True)(keys))
    assert state.grid.dtype == np.int8 and state.grid.shape == (n, 11, 11)
    assert state.agent.dtype == np.int32 and state.counts.dtype == np.int32
    assert state.t.dtype == np.int32 and (state.t == 0).all()
    assert obs.dtype == np.float32 and obs.shape == (n, 11, 11, 4)

    np.testing.assert_array_equal(state.counts, type_counts(state.grid))
    np.testing.assert_array_equal(state.counts.sum(axis=1), 10)
    assert ((state.grid >= 0) & (state.grid <= 2)).all()

    # Binomial(10, 1/2): mean 5, variance 2.5; fourth central moment
    # n p q (1 + 3 (n - 2) p q) = 17.5, so Var(s^2) ~ (17.5 - 2.5^2) / N.
    c0 = state.counts[:, 0].astype(np.float64)
    assert abs(c0.mean() - 5.0) <= 5 * math.sqrt(2.5 / n)
    assert abs(c0.var(ddof=1) - 2.5) <= 5 * math.sqrt((17.5 - 2.5**2) / n)
    # Not a 5/5 split: P(5) = C(10, 5) / 2^10 = 0.246.
    p5 = math.comb(10, 5) / 2**10
    assert abs((c0 == 5).mean() - p5) <= 5 * math.sqrt(p5 * (1 - p5) / n)

    # Placement: each walkable cell holds an object with probability 10/100.
    per_cell = (state.grid > 0).sum(axis=0)
    assert (per_cell[SPEC_WALL] == 0).all()
    free_counts = per_cell[~SPEC_WALL]
    assert abs(free_counts - 0.1 * n).max() <= 5 * math.sqrt(n * 0.1 * 0.9)

    # Agent: on a walkable, object-free cell; every walkable cell is visited.
    ax, ay = state.agent[:, 0], state.agent[:, 1]
    assert ((ax >= 1) & (ax <= 10) & (ay >= 1) & (ay <= 10)).all()
    assert (state.grid[np.arange(n), ax, ay] == 0).all()
    agent_cells = np.zeros((11, 11), int)
    np.add.at(agent_cells, (ax, ay), 1)
    assert (agent_cells[~SPEC_WALL] > 0).all()
    assert abs(agent_cells[~SPEC_WALL] - n / 100).max() <= 5 * math.sqrt(n * 0.01 * 0.99)

    for i in range(0, n, 500):  # the observation matches the state
        np.testing.assert_array_equal(obs[i], reference_obs(state.grid[i], state.agent[i]))


# --------------------------------------------------------------------------
# Property tests over random keys and action sequences (hypothesis).
# --------------------------------------------------------------------------

HYP_STEPS = 60  # longer than an episode: the env itself never resets
ENV_PLAIN = Scavenger()
# Respawn on a busier grid (60 objects), with the "more abundant" task.
ENV_RESPAWN = Scavenger(respawn=True, task="more_abundant", num_objects=60)


def _rollout(seed, actions, env, params):
    """Reset from `seed`, then one step per action.

    Returns:
      (state0, obs0, (states, obs, rewards, phis, dones, terminated)) with a leading [T].
    """
    key_reset, key_steps = jax.random.split(jax.random.key(seed))
    obs0, state0 = scavenger.reset(key_reset, env)
    keys = jax.random.split(key_steps, actions.shape[0])

    def body(state, xs):
        key, action = xs
        obs, state, ts = scavenger.step(key, state, action, env, params)
        return state, (state, obs, ts.reward, ts.phi, ts.truncated, ts.terminated)

    _, trajectory = jax.lax.scan(body, state0, (keys, actions))
    return state0, obs0, trajectory


_rollout_jit = jax.jit(_rollout, static_argnums=2)
_rollout_batched_jit = jax.jit(jax.vmap(_rollout, in_axes=(0, 0, None, None)), static_argnums=2)


def rollout(seed, actions, env):
    """`_rollout` under jit with the env's default params (w = (1, -1))."""
    return _rollout_jit(seed, actions, env, env.default_params())


def rollout_batched(seeds, actions, env):
    """`_rollout` vmapped over (seed, actions), jitted, with the env's default params."""
    return _rollout_batched_jit(seeds, actions, env, env.default_params())


seeds = st.integers(0, 2**32 - 1).map(np.uint32)
action_sequences = st.lists(st.integers(0, 3), min_size=HYP_STEPS, max_size=HYP_STEPS).map(
    lambda a: np.asarray(a, np.int32)
)


def check_trajectory(state0, obs0, trajectory, actions, env):
    """Asserts the per-step invariants of a rollout (default params), rule by rule, in numpy."""
    states, obs, rewards, phis, dones, terminated = trajectory
    n = env.num_objects
    w = np.asarray(env.default_params().w, np.float32)
    np.testing.assert_array_equal(w, [1.0, -1.0])
    assert not terminated.any()
    np.testing.assert_array_equal(obs0, reference_obs(state0.grid, state0.agent))
    assert state0.grid[tuple(state0.agent)] == 0
    prev = state0
    picked = 0
    for i, action in enumerate(actions):
        grid, agent, counts = states.grid[i], states.agent[i], states.counts[i]
        # Movement follows the spec's rule.
        assert tuple(agent) == reference_move(prev.agent, action)
        # phi is the one-hot of what was on the new cell before the step.
        kind_there = int(prev.grid[tuple(agent)]) - 1
        expected_phi = np.zeros(2, np.float32)
        if kind_there >= 0:
            expected_phi[kind_there] = 1.0
        np.testing.assert_array_equal(phis[i], expected_phi)
        picked += int(kind_there >= 0)
        # Reward.
        if env.task == "linear":
            assert rewards[i] == np.float32(expected_phi @ w)
        elif kind_there < 0:
            assert rewards[i] == 0.0
        else:
            more = prev.counts[kind_there] >= prev.counts[1 - kind_there]
            assert rewards[i] == (1.0 if more else -1.0)
        # Object count.
        on_grid = int((grid > 0).sum())
        assert on_grid == (n if env.respawn else n - picked)
        # No two things on one cell; nothing on a wall; counts match the grid.
        assert grid[tuple(agent)] == 0, "agent on an object after a step"
        assert (grid[SPEC_WALL] == 0).all(), "object on a wall"
        assert ((grid >= 0) & (grid <= 2)).all()
        np.testing.assert_array_equal(counts, type_counts(grid))
        # Objects never move: apart from the pickup (and a respawn) the grid is unchanged.
        changed = np.argwhere(grid != prev.grid)
        expected_changes = 0 if kind_there < 0 else (2 if env.respawn else 1)
        assert len(changed) == expected_changes
        # Clock and observation.
        assert states.t[i] == i + 1
        assert dones[i] == (i + 1 >= env.episode_length)
        np.testing.assert_array_equal(obs[i], reference_obs(grid, agent))
        left_out = np.ones(obs[i].size, bool)
        left_out[nonzero_inputs(obs[i].shape[-1])] = False
        assert (obs[i].ravel()[left_out] == 0).all(), "an input the networks leave out is set"
        prev = jax.tree.map(lambda x, i=i: x[i], states)


@settings(max_examples=25, deadline=None)
@given(seed=seeds, actions=action_sequences)
def test_property_no_respawn(seed, actions):
    """Reference protocol: objects only disappear, one per pickup; all invariants hold."""
    state0, obs0, trajectory = jax.device_get(rollout(seed, actions, ENV_PLAIN))
    check_trajectory(state0, obs0, trajectory, actions, ENV_PLAIN)


@settings(max_examples=25, deadline=None)
@given(seed=seeds, actions=action_sequences)
def test_property_respawn(seed, actions):
    """Respawn: the object count stays at num_objects; all invariants hold."""
    state0, obs0, trajectory = jax.device_get(rollout(seed, actions, ENV_RESPAWN))
    check_trajectory(state0, obs0, trajectory, actions, ENV_RESPAWN)


# --------------------------------------------------------------------------
# Determinism and batching.
# --------------------------------------------------------------------------


def test_same_key_same_trajectory():
    """The same key and actions give the same trajectory; another key gives another."""
    actions = np.random.default_rng(0).integers(0, 4, HYP_STEPS).astype(np.int32)
    first = jax.device_get(rollout(np.uint32(7), actions, ENV_RESPAWN))
    second = jax.device_get(rollout(np.uint32(7), actions, ENV_RESPAWN))
    jax.tree.map(np.testing.assert_array_equal, first, second)
    other = jax.device_get(rollout(np.uint32(8), actions, ENV_RESPAWN))
    assert not np.array_equal(first[0].grid, other[0].grid)


def test_vmap_over_envs_equals_separate_runs():
    """vmap over N (seed, actions) pairs gives the N separate runs."""
    n = 4
    rng = np.random.default_rng(1)
    seeds_ = np.arange(100, 100 + n, dtype=np.uint32)
    actions = rng.integers(0, 4, (n, HYP_STEPS)).astype(np.int32)
    batched = jax.device_get(rollout_batched(seeds_, actions, ENV_RESPAWN))
    for i in range(n):
        single = jax.device_get(rollout(seeds_[i], actions[i], ENV_RESPAWN))
        jax.tree.map(lambda b, s, i=i: np.testing.assert_array_equal(b[i], s), batched, single)


@settings(max_examples=40, deadline=None)
@given(
    values=st.lists(st.integers(0, 5), min_size=100, max_size=100),
    k=st.sampled_from((1, 11, 100)),
)
def test_largest_is_top_k_ties_to_the_lower_index(values, k):
    """`largest` (the reset's cell draw: 11 of the 100 free cells) gives `lax.top_k`'s
    indices, ties included; many ties here, since the values are small integers. Three k
    and one length, so that the test compiles a few programs, not one per example."""
    x = jnp.asarray(values, jnp.float32)
    expected = sorted(range(len(values)), key=lambda i: (-values[i], i))[:k]
    np.testing.assert_array_equal(scavenger.largest(x, k), expected)
    np.testing.assert_array_equal(scavenger.largest(x, k), jax.lax.top_k(x, k)[1])
