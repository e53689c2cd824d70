"""Tests of the auto-reset wrapper (`sfagents.envs.wrappers`) against SPEC section 1.

The wrapper must keep the episode's own last observation as the bootstrap
target on the last step, hand back the first observation of a fresh episode
to act on, and report each episode's return. Expectations are hand-computed
or come from numpy re-implementations of the spec's rules.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from spec_reference import (  # noqa: I001
    ARENA,
    DOWN,
    LEFT,
    RIGHT,
    UP,
    make_state,
    reference_move,
    reference_obs,
)

from sfagents.envs import scavenger, wrappers
from sfagents.envs.scavenger import EnvParams

BATCH_SHAPES = [pytest.param((4,), id="E"), pytest.param((2, 3), id="S_E")]


# --------------------------------------------------------------------------
# Helpers.
# --------------------------------------------------------------------------


def agent_from_obs(obs) -> tuple[int, int]:
    """Reads the agent's absolute (x, y) off the moving wall cross of an observation."""
    wall = np.asarray(obs)[..., 3]
    (row,) = np.flatnonzero(wall.all(axis=1))  # where x = 0 is drawn: (0 - ax) % 11
    (col,) = np.flatnonzero(wall.all(axis=0))  # where y = 0 is drawn: (0 - ay) % 11
    return (-int(row)) % ARENA, (-int(col)) % ARENA


def flat(tree, batch_ndim):
    """Merges the leading `batch_ndim` axes of every leaf into one."""
    return jax.tree.map(lambda x: x.reshape(-1, *x.shape[batch_ndim:]), tree)


def at(tree, i):
    """Leaf-wise `x[i]`."""
    return jax.tree.map(lambda x: x[i], tree)


# Shared settings, so that compiled functions are reused across tests.
PARAMS_PLAIN = EnvParams(episode_length=4, num_objects=30)  # reference protocol
PARAMS_RESPAWN = EnvParams(episode_length=4, respawn=True, num_objects=30)


@functools.cache
def jitted_reset(params: EnvParams, batch_shape: tuple[int, ...]):
    """`wrappers.reset` with `params` and `batch_shape` closed over, jitted."""
    return jax.jit(lambda key: wrappers.reset(key, params, batch_shape))


@functools.cache
def jitted_step(params: EnvParams):
    """`wrappers.step` with `params` closed over, jitted."""
    return jax.jit(lambda key, state, action: wrappers.step(key, state, action, params))


@functools.cache
def jitted_env_step(params: EnvParams):
    """`scavenger.step` vmapped over a flat batch (its key is unused when respawn is off)."""
    fn = lambda state, action: scavenger.step(jax.random.key(0), state, action, params)
    return jax.jit(jax.vmap(fn))


@functools.cache
def jitted_scan(params: EnvParams):
    """A lax.scan of `wrappers.step`: (state, keys [T], actions [T, ...]) -> (state, outs)."""

    def scanned(state, keys, actions):
        def body(state, xs):
            key, action = xs
            return wrappers.step(key, state, action, params)

        return jax.lax.scan(body, state, (keys, actions))

    return jax.jit(scanned)


def assert_trees_equal(actual, expected):
    """Leaf-wise exact equality of two pytrees."""
    jax.tree.map(np.testing.assert_array_equal, actual, expected)


# --------------------------------------------------------------------------
# Reset and batch shapes.
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params, batch_shape",
    [
        pytest.param(PARAMS_PLAIN, (4,), id="E"),
        pytest.param(PARAMS_RESPAWN, (2, 3), id="S_E"),
    ],
)
def test_reset_batch_shapes(params, batch_shape):
    """Fresh episodes of any batch shape: shapes, dtypes, t = 0, obs matching the state."""
    state = jax.device_get(jitted_reset(params, batch_shape)(jax.random.key(0)))
    assert state.env.grid.shape == (*batch_shape, 11, 11) and state.env.grid.dtype == np.int8
    assert state.env.agent.shape == (*batch_shape, 2)
    assert state.env.counts.shape == (*batch_shape, 2)
    assert state.obs.shape == (*batch_shape, 11, 11, 4) and state.obs.dtype == np.float32
    assert state.episode_return.shape == batch_shape
    assert state.episode_return.dtype == np.float32
    assert (state.episode_return == 0).all() and (state.env.t == 0).all()
    envs, obs = flat(state.env, len(batch_shape)), flat(state.obs, len(batch_shape))
    for i in range(envs.grid.shape[0]):
        assert (envs.grid[i] > 0).sum() == params.num_objects
        assert envs.grid[i][tuple(envs.agent[i])] == 0
        np.testing.assert_array_equal(obs[i], reference_obs(envs.grid[i], envs.agent[i]))
    # Independent environments: no two of them start alike.
    distinct = {envs.grid[i].tobytes() for i in range(envs.grid.shape[0])}
    assert len(distinct) == envs.grid.shape[0]


def test_raw_uint32_keys_work():
    """Old-style raw keys (uint32 [2]) work for reset and a respawning step, batch (S, E)."""

    @jax.jit
    def reset_and_step(key_reset, key_step, action):
        state = wrappers.reset(key_reset, PARAMS_RESPAWN, (2, 3))
        return wrappers.step(key_step, state, action, PARAMS_RESPAWN)

    action = jnp.full((2, 3), RIGHT, jnp.int32)
    new, out = reset_and_step(jax.random.PRNGKey(0), jax.random.PRNGKey(1), action)
    assert new.obs.shape == (2, 3, 11, 11, 4) and out.reward.shape == (2, 3)
    assert out.phi.shape == (2, 3, 2) and out.done.shape == (2, 3)
    np.testing.assert_array_equal(new.env.t, np.ones((2, 3)))
    np.testing.assert_array_equal((new.env.grid > 0).sum(axis=(2, 3)), np.full((2, 3), 30))


# --------------------------------------------------------------------------
# Auto-reset.
# --------------------------------------------------------------------------


def test_auto_reset_hand_built_episode():
    """A hand-computed 4-step episode of four envs (w = (1, -1)), the reset, the next episode.

    Each env repeats one action:
      env 0: (2, 2) UP over type 0, type 1, type 0, floor   -> +1, -1, +1, 0 (return 1);
      env 1: (5, 5) RIGHT over type 0, type 0, floor, floor -> +1, +1, 0, 0 (return 2);
      env 2: (1, 1) LEFT into the wall four times           -> 0 (return 0);
      env 3: (3, 3) DOWN over type 1, type 1, then the wall -> -1, -1, 0, 0 (return -2).
    """
    params = PARAMS_PLAIN
    envs = [
        make_state((2, 2), (((2, 3), 0), ((2, 4), 1), ((2, 5), 0), ((7, 7), 1))),
        make_state((5, 5), (((6, 5), 0), ((7, 5), 0), ((1, 9), 1))),
        make_state((1, 1), (((1, 2), 1),)),
        make_state((3, 3), (((3, 2), 1), ((3, 1), 1), ((4, 4), 0))),
    ]
    env = jax.tree.map(lambda *xs: jnp.stack(xs), *envs)
    obs = jnp.stack([reference_obs(e.grid, e.agent) for e in envs])
    state = wrappers.VecState(env=env, obs=obs, episode_return=jnp.zeros(4, jnp.float32))
    action = jnp.asarray([UP, RIGHT, LEFT, DOWN], jnp.int32)
    step = jitted_step(params)
    keys = jax.random.split(jax.random.key(0), 8)

    expected_rewards = [[1, 1, 0, -1], [-1, 1, 0, -1], [1, 0, 0, 0], [0, 0, 0, 0]]
    expected_phi = [
        [[1, 0], [1, 0], [0, 0], [0, 1]],
        [[0, 1], [1, 0], [0, 0], [0, 1]],
        [[1, 0], [0, 0], [0, 0], [0, 0]],
        [[0, 0], [0, 0], [0, 0], [0, 0]],
    ]
    expected_running = [[1, 1, 0, -1], [0, 2, 0, -2], [1, 2, 0, -2]]
    for i in range(3):
        state, out = jax.device_get(step(keys[i], state, action))
        np.testing.assert_array_equal(out.reward, expected_rewards[i])
        np.testing.assert_array_equal(out.phi, expected_phi[i])
        np.testing.assert_array_equal(out.done, [False] * 4)
        np.testing.assert_array_equal(state.obs, out.obs_tp1)
        np.testing.assert_array_equal(state.episode_return, expected_running[i])
        np.testing.assert_array_equal(out.episode_return, expected_running[i])
        np.testing.assert_array_equal(state.env.t, [i + 1] * 4)

    state, out = jax.device_get(step(keys[3], state, action))
    np.testing.assert_array_equal(out.done, [True] * 4)
    np.testing.assert_array_equal(out.reward, expected_rewards[3])
    np.testing.assert_array_equal(out.phi, expected_phi[3])
    np.testing.assert_array_equal(out.episode_return, [1, 2, 0, -2])
    # The bootstrap target is the episode's own last observation (end states by hand).
    last = [  # (agent, {cell: grid code}) at the end of the episode
        ((2, 6), {(7, 7): 2}),
        ((9, 5), {(1, 9): 2}),
        ((1, 1), {(1, 2): 2}),
        ((3, 1), {(4, 4): 1}),
    ]
    for e, (agent, cells) in enumerate(last):
        grid = np.zeros((11, 11), np.int8)
        for cell, code in cells.items():
            grid[cell] = code
        np.testing.assert_array_equal(out.obs_tp1[e], reference_obs(grid, agent))
    # The state to act on next is a fresh episode.
    np.testing.assert_array_equal(state.env.t, [0] * 4)
    np.testing.assert_array_equal(state.episode_return, [0] * 4)
    for e in range(4):
        grid, agent = state.env.grid[e], state.env.agent[e]
        assert (grid > 0).sum() == 30 and state.env.counts[e].sum() == 30
        assert grid[tuple(agent)] == 0
        np.testing.assert_array_equal(state.obs[e], reference_obs(grid, agent))
        assert not np.array_equal(state.obs[e], out.obs_tp1[e])

    # The next episode ends after four more steps with its own return.
    rewards = np.zeros(4, np.float32)
    for i in range(4, 8):
        state, out = jax.device_get(step(keys[i], state, (action + i) % 4))
        rewards += out.reward
        np.testing.assert_array_equal(out.done, [i == 7] * 4)
    np.testing.assert_array_equal(out.episode_return, rewards)


@pytest.mark.parametrize(
    "params, batch_shape",
    [
        pytest.param(PARAMS_PLAIN, (4,), id="E-no_respawn"),
        pytest.param(PARAMS_RESPAWN, (2, 3), id="S_E-respawn"),
    ],
)
def test_auto_reset_random_rollout(params, batch_shape):
    """Random rollouts over 2.5 episodes: every step's output and every reset checked.

    Without respawn the env step is key-free, so each wrapper output is
    compared with `scavenger.step` on the state acted on (the episode's last
    step included, before the reset). In both cases the observation returned
    shows the move from the state acted on, and the object count it should.
    """
    length, num_steps, n = params.episode_length, 10, params.num_objects
    ndim = len(batch_shape)
    rng = np.random.default_rng(0)
    key_reset, key_steps = jax.random.split(jax.random.key(1))
    keys = jax.random.split(key_steps, num_steps)
    state = jax.device_get(jitted_reset(params, batch_shape)(key_reset))
    step = jitted_step(params)
    running = np.zeros(batch_shape, np.float32)
    episodes_ended = 0
    for i in range(1, num_steps + 1):
        action = rng.integers(0, 4, batch_shape).astype(np.int32)
        new, out = jax.device_get(step(keys[i - 1], state, action))
        assert out.obs_tp1.shape == (*batch_shape, 11, 11, 4)
        assert out.phi.shape == (*batch_shape, 2) and out.done.shape == batch_shape
        assert out.done.dtype == np.bool_ and out.reward.dtype == np.float32
        assert out.phi.dtype == np.float32 and out.episode_return.dtype == np.float32
        end = i % length == 0
        np.testing.assert_array_equal(out.done, np.full(batch_shape, end))
        running = running + out.reward
        np.testing.assert_array_equal(new.env.t, np.full(batch_shape, i % length))

        prev_env, prev_obs = flat(state.env, ndim), flat(state.obs, ndim)
        obs_tp1, acts, phi = flat(out.obs_tp1, ndim), action.reshape(-1), flat(out.phi, ndim)
        if not params.respawn:  # the wrapper's step is the env's step, element by element
            env_obs, _, env_reward, env_phi, env_done = jax.device_get(
                jitted_env_step(params)(prev_env, acts)
            )
            np.testing.assert_array_equal(obs_tp1, env_obs)
            np.testing.assert_array_equal(out.reward.reshape(-1), env_reward)
            np.testing.assert_array_equal(phi, env_phi)
            np.testing.assert_array_equal(out.done.reshape(-1), env_done)
        for e in range(acts.size):
            np.testing.assert_array_equal(
                prev_obs[e], reference_obs(prev_env.grid[e], prev_env.agent[e])
            )
            assert agent_from_obs(obs_tp1[e]) == reference_move(prev_env.agent[e], acts[e])
            objects_shown = obs_tp1[e][..., :2].sum()
            objects_before = prev_obs[e][..., :2].sum()
            assert objects_shown == (n if params.respawn else objects_before - phi[e].sum())
            np.testing.assert_array_equal(out.reward.reshape(-1)[e], phi[e] @ params.w)

        if end:
            episodes_ended += 1
            np.testing.assert_array_equal(out.episode_return, running)
            np.testing.assert_array_equal(new.episode_return, np.zeros(batch_shape))
            new_env, new_obs = flat(new.env, ndim), flat(new.obs, ndim)
            np.testing.assert_array_equal((new_env.grid > 0).sum(axis=(1, 2)), n)
            for e in range(acts.size):
                np.testing.assert_array_equal(
                    new_obs[e], reference_obs(new_env.grid[e], new_env.agent[e])
                )
            running = np.zeros(batch_shape, np.float32)
        else:
            np.testing.assert_array_equal(new.obs, out.obs_tp1)
            np.testing.assert_array_equal(new.episode_return, running)
            np.testing.assert_array_equal(out.episode_return, running)
        state = new
    assert episodes_ended == num_steps // length


# --------------------------------------------------------------------------
# Equivalences.
# --------------------------------------------------------------------------

NUM_ENVS, NUM_STEPS = 3, 10


def test_scan_equals_python_loop():
    """A lax.scan rollout equals a Python loop over the jitted step with the same keys."""
    params = PARAMS_RESPAWN
    state0 = jitted_reset(params, (NUM_ENVS,))(jax.random.key(2))
    keys = jax.random.split(jax.random.key(3), NUM_STEPS)
    actions = np.random.default_rng(2).integers(0, 4, (NUM_STEPS, NUM_ENVS)).astype(np.int32)

    final_scan, outs_scan = jax.device_get(jitted_scan(params)(state0, keys, actions))

    step = jitted_step(params)
    state, outs = state0, []
    for i in range(NUM_STEPS):
        state, out = step(keys[i], state, actions[i])
        outs.append(out)
    final_loop = jax.device_get(state)
    outs_loop = jax.device_get(jax.tree.map(lambda *xs: jnp.stack(xs), *outs))

    assert_trees_equal(final_scan, final_loop)
    assert_trees_equal(outs_scan, outs_loop)
    expected_done = [(i + 1) % params.episode_length == 0 for i in range(NUM_STEPS)]
    assert outs_loop.done[:, 0].tolist() == expected_done
    assert outs_loop.phi.sum() > 0  # the rollout exercised pickups and respawns


def _split_seed(seed_key):
    """One seed's keys: (reset key, step keys [T])."""
    key_reset, key_steps = jax.random.split(seed_key)
    return key_reset, jax.random.split(key_steps, NUM_STEPS)


def _seeds_rollout(params, explicit_end):
    """A jitted rollout of S seeds of NUM_ENVS envs, vmapped over seeds inside the scan.

    Args:
      params: static `EnvParams`.
      explicit_end: pass episode_end from an unbatched step counter (in_axes
        None), or omit it (the wrapper reads the batched env clocks).

    Returns:
      rollout(seed_keys [S], actions [T, S, E]) -> (final VecState, StepOutput [T, S, ...]).
    """
    length = params.episode_length

    def step(key, state, action, episode_end):
        if explicit_end:
            fn = lambda k, s, a, e: wrappers.step(k, s, a, params, e)
            return jax.vmap(fn, in_axes=(0, 0, 0, None))(key, state, action, episode_end)
        return jax.vmap(lambda k, s, a: wrappers.step(k, s, a, params))(key, state, action)

    def rollout(seed_keys, actions):
        key_reset, step_keys = jax.vmap(_split_seed)(seed_keys)
        state = jax.vmap(lambda k: wrappers.reset(k, params, (NUM_ENVS,)))(key_reset)

        def body(state, xs):
            i, key, action = xs
            return step(key, state, action, (i + 1) % length == 0)

        xs = (jnp.arange(NUM_STEPS), jnp.swapaxes(step_keys, 0, 1), actions)
        return jax.lax.scan(body, state, xs)

    return rollout


def test_explicit_episode_end_under_vmap_matches_default_and_separate_seeds():
    """episode_end passed unbatched (in_axes None) under a seeds vmap changes nothing.

    It must equal the default (episode_end from the env clock) and each seed
    run on its own; and the reset must stay a `cond` in the program.
    """
    params, num_seeds = PARAMS_RESPAWN, 2
    seed_keys = jax.random.split(jax.random.key(4), num_seeds)
    actions = np.random.default_rng(3).integers(0, 4, (NUM_STEPS, num_seeds, NUM_ENVS))
    actions = actions.astype(np.int32)
    explicit = _seeds_rollout(params, explicit_end=True)
    result_explicit = jax.device_get(jax.jit(explicit)(seed_keys, actions))
    result_default = jax.device_get(jax.jit(_seeds_rollout(params, False))(seed_keys, actions))
    assert_trees_equal(result_explicit, result_default)

    for s in range(num_seeds):
        key_reset, step_keys = _split_seed(seed_keys[s])
        state0 = jitted_reset(params, (NUM_ENVS,))(key_reset)
        final, outs = jax.device_get(jitted_scan(params)(state0, step_keys, actions[:, s]))
        assert_trees_equal(at(result_explicit[0], s), final)
        assert_trees_equal(jax.tree.map(lambda x, s=s: x[:, s], result_explicit[1]), outs)

    done = result_explicit[1].done  # [T, S, E]
    expected = np.array([(i + 1) % params.episode_length == 0 for i in range(NUM_STEPS)])
    np.testing.assert_array_equal(done, np.broadcast_to(expected[:, None, None], done.shape))
    assert not np.array_equal(result_explicit[0].env.grid[0], result_explicit[0].env.grid[1])
    # With an unbatched episode_end the reset stays a branch, not a select of both.
    assert "cond[" in str(jax.make_jaxpr(explicit)(seed_keys, actions))
