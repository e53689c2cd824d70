"""Tests of the auto-reset wrapper (`sfagents.envs.wrappers`) against protocol section 1.

The wrapper must keep the episode's own last observation as the bootstrap
target on the last step, hand back the first observation of a fresh episode
to act on, and report each episode's return. Expectations are hand-computed
or come from numpy re-implementations of the spec's rules.

Scavenger is fixed-horizon (its batch resets all together); `Corridor`, at the end, is
a tiny environment that terminates, whose batch resets member by member.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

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

from sfagents import actor
from sfagents.envs import base, scavenger, task_params, wrappers
from sfagents.envs.scavenger import Scavenger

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
ENV_PLAIN = Scavenger(episode_length=4, num_objects=30)  # reference protocol
ENV_RESPAWN = Scavenger(episode_length=4, respawn=True, num_objects=30)
W3 = ENV_PLAIN.default_params()  # w = (1, -1), the params of both


@functools.cache
def jitted_reset(env: base.Environment, batch_shape: tuple[int, ...]):
    """`wrappers.reset` with `env` and `batch_shape` closed over, jitted: (key, params)."""
    return jax.jit(lambda key, params: wrappers.reset(key, env, params, batch_shape))


@functools.cache
def jitted_step(env: base.Environment):
    """`wrappers.step` with `env` closed over, jitted: (key, state, action, params)."""
    return jax.jit(
        lambda key, state, action, params: wrappers.step(key, state, action, env, params)
    )


@functools.cache
def jitted_env_step(env: Scavenger):
    """`scavenger.step` vmapped over a flat batch (its key is unused when respawn is off)."""
    fn = lambda state, action, params: scavenger.step(jax.random.key(0), state, action, env, params)
    return jax.jit(jax.vmap(fn, in_axes=(0, 0, None)))


@functools.cache
def jitted_scan(env: base.Environment):
    """A lax.scan of `wrappers.step`: (state, keys [T], actions [T, ...], params) -> (state,
    outs)."""

    def scanned(state, keys, actions, params):
        def body(state, xs):
            key, action = xs
            return wrappers.step(key, state, action, env, params)

        return jax.lax.scan(body, state, (keys, actions))

    return jax.jit(scanned)


def assert_trees_equal(actual, expected):
    """Leaf-wise exact equality of two pytrees."""
    jax.tree.map(np.testing.assert_array_equal, actual, expected)


# --------------------------------------------------------------------------
# Reset and batch shapes.
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "env, batch_shape",
    [
        pytest.param(ENV_PLAIN, (4,), id="E"),
        pytest.param(ENV_RESPAWN, (2, 3), id="S_E"),
    ],
)
def test_reset_batch_shapes(env, batch_shape):
    """Fresh episodes of any batch shape: shapes, dtypes, t = 0, obs matching the state."""
    state = jax.device_get(jitted_reset(env, batch_shape)(jax.random.key(0), W3))
    assert state.env.grid.shape == (*batch_shape, 11, 11) and state.env.grid.dtype == np.int8
    assert state.env.agent.shape == (*batch_shape, 2)
    assert state.env.counts.shape == (*batch_shape, 2)
    assert state.obs.shape == (*batch_shape, 11, 11, 4) and state.obs.dtype == np.float32
    assert state.episode_return.shape == batch_shape
    assert state.episode_return.dtype == np.float32
    assert (state.episode_return == 0).all() and (state.env.t == 0).all()
    envs, obs = flat(state.env, len(batch_shape)), flat(state.obs, len(batch_shape))
    for i in range(envs.grid.shape[0]):
        assert (envs.grid[i] > 0).sum() == env.num_objects
        assert envs.grid[i][tuple(envs.agent[i])] == 0
        np.testing.assert_array_equal(obs[i], reference_obs(envs.grid[i], envs.agent[i]))
    # Independent environments: no two of them start alike.
    distinct = {envs.grid[i].tobytes() for i in range(envs.grid.shape[0])}
    assert len(distinct) == envs.grid.shape[0]


def test_raw_uint32_keys_work():
    """Old-style raw keys (uint32 [2]) work for reset and a respawning step, batch (S, E)."""

    @jax.jit
    def reset_and_step(key_reset, key_step, action):
        state = wrappers.reset(key_reset, ENV_RESPAWN, W3, (2, 3))
        return wrappers.step(key_step, state, action, ENV_RESPAWN, W3)

    action = jnp.full((2, 3), RIGHT, jnp.int32)
    new, out = reset_and_step(jax.random.PRNGKey(0), jax.random.PRNGKey(1), action)
    assert new.obs.shape == (2, 3, 11, 11, 4) and out.reward.shape == (2, 3)
    assert out.phi.shape == (2, 3, 2) and out.done.shape == (2, 3)
    assert out.terminated.shape == (2, 3) and not out.terminated.any()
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
    step = functools.partial(jitted_step(ENV_PLAIN), params=W3)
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
        np.testing.assert_array_equal(out.terminated, [False] * 4)
        np.testing.assert_array_equal(state.obs, out.obs_tp1)
        np.testing.assert_array_equal(state.episode_return, expected_running[i])
        np.testing.assert_array_equal(out.episode_return, expected_running[i])
        np.testing.assert_array_equal(state.env.t, [i + 1] * 4)

    state, out = jax.device_get(step(keys[3], state, action))
    np.testing.assert_array_equal(out.done, [True] * 4)
    np.testing.assert_array_equal(out.terminated, [False] * 4)  # a time limit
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
    "env, batch_shape",
    [
        pytest.param(ENV_PLAIN, (4,), id="E-no_respawn"),
        pytest.param(ENV_RESPAWN, (2, 3), id="S_E-respawn"),
    ],
)
def test_auto_reset_random_rollout(env, batch_shape):
    """Random rollouts over 2.5 episodes: every step's output and every reset checked.

    Without respawn the env step is key-free, so each wrapper output is
    compared with `scavenger.step` on the state acted on (the episode's last
    step included, before the reset). In both cases the observation returned
    shows the move from the state acted on, and the object count it should.
    """
    length, num_steps, n = env.episode_length, 10, env.num_objects
    params = W3
    w = np.asarray(params.w)
    ndim = len(batch_shape)
    rng = np.random.default_rng(0)
    key_reset, key_steps = jax.random.split(jax.random.key(1))
    keys = jax.random.split(key_steps, num_steps)
    state = jax.device_get(jitted_reset(env, batch_shape)(key_reset, params))
    step = functools.partial(jitted_step(env), params=params)
    running = np.zeros(batch_shape, np.float32)
    episodes_ended = 0
    for i in range(1, num_steps + 1):
        action = rng.integers(0, 4, batch_shape).astype(np.int32)
        new, out = jax.device_get(step(keys[i - 1], state, action))
        assert out.obs_tp1.shape == (*batch_shape, 11, 11, 4)
        assert out.phi.shape == (*batch_shape, 2) and out.done.shape == batch_shape
        assert out.done.dtype == np.bool_ and out.reward.dtype == np.float32
        assert out.phi.dtype == np.float32 and out.episode_return.dtype == np.float32
        assert out.terminated.dtype == np.bool_ and out.terminated.shape == batch_shape
        end = i % length == 0
        np.testing.assert_array_equal(out.done, np.full(batch_shape, end))
        np.testing.assert_array_equal(out.terminated, np.zeros(batch_shape, bool))
        running = running + out.reward
        np.testing.assert_array_equal(new.env.t, np.full(batch_shape, i % length))

        prev_env, prev_obs = flat(state.env, ndim), flat(state.obs, ndim)
        obs_tp1, acts, phi = flat(out.obs_tp1, ndim), action.reshape(-1), flat(out.phi, ndim)
        if not env.respawn:  # the wrapper's step is the env's step, element by element
            env_obs, _, env_ts = jax.device_get(jitted_env_step(env)(prev_env, acts, params))
            np.testing.assert_array_equal(obs_tp1, env_obs)
            np.testing.assert_array_equal(out.reward.reshape(-1), env_ts.reward)
            np.testing.assert_array_equal(phi, env_ts.phi)
            np.testing.assert_array_equal(out.done.reshape(-1), env_ts.truncated)
            np.testing.assert_array_equal(out.terminated.reshape(-1), env_ts.terminated)
        for e in range(acts.size):
            np.testing.assert_array_equal(
                prev_obs[e], reference_obs(prev_env.grid[e], prev_env.agent[e])
            )
            assert agent_from_obs(obs_tp1[e]) == reference_move(prev_env.agent[e], acts[e])
            objects_shown = obs_tp1[e][..., :2].sum()
            objects_before = prev_obs[e][..., :2].sum()
            assert objects_shown == (n if env.respawn else objects_before - phi[e].sum())
            np.testing.assert_array_equal(out.reward.reshape(-1)[e], phi[e] @ w)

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
    env = ENV_RESPAWN
    state0 = jitted_reset(env, (NUM_ENVS,))(jax.random.key(2), W3)
    keys = jax.random.split(jax.random.key(3), NUM_STEPS)
    actions = np.random.default_rng(2).integers(0, 4, (NUM_STEPS, NUM_ENVS)).astype(np.int32)

    final_scan, outs_scan = jax.device_get(jitted_scan(env)(state0, keys, actions, W3))

    step = jitted_step(env)
    state, outs = state0, []
    for i in range(NUM_STEPS):
        state, out = step(keys[i], state, actions[i], W3)
        outs.append(out)
    final_loop = jax.device_get(state)
    outs_loop = jax.device_get(jax.tree.map(lambda *xs: jnp.stack(xs), *outs))

    assert_trees_equal(final_scan, final_loop)
    assert_trees_equal(outs_scan, outs_loop)
    expected_done = [(i + 1) % env.episode_length == 0 for i in range(NUM_STEPS)]
    assert outs_loop.done[:, 0].tolist() == expected_done
    assert outs_loop.phi.sum() > 0  # the rollout exercised pickups and respawns


def _split_seed(seed_key):
    """One seed's keys: (reset key, step keys [T])."""
    key_reset, key_steps = jax.random.split(seed_key)
    return key_reset, jax.random.split(key_steps, NUM_STEPS)


def _seeds_rollout(env, explicit_end):
    """A jitted rollout of S seeds of NUM_ENVS envs, vmapped over seeds inside the scan.

    Args:
      env: the static environment (fixed-horizon).
      explicit_end: pass episode_end from an unbatched step counter (in_axes
        None), or omit it (the wrapper reads the batched env clocks).

    Returns:
      rollout(seed_keys [S], actions [T, S, E], params) -> (final VecState,
      StepOutput [T, S, ...]); the params are shared by the seeds.
    """
    length = env.episode_length

    def step(key, state, action, params, episode_end):
        if explicit_end:
            fn = lambda k, s, a, e: wrappers.step(k, s, a, env, params, e)
            return jax.vmap(fn, in_axes=(0, 0, 0, None))(key, state, action, episode_end)
        return jax.vmap(lambda k, s, a: wrappers.step(k, s, a, env, params))(key, state, action)

    def rollout(seed_keys, actions, params):
        key_reset, step_keys = jax.vmap(_split_seed)(seed_keys)
        state = jax.vmap(lambda k: wrappers.reset(k, env, params, (NUM_ENVS,)))(key_reset)

        def body(state, xs):
            i, key, action = xs
            return step(key, state, action, params, (i + 1) % length == 0)

        xs = (jnp.arange(NUM_STEPS), jnp.swapaxes(step_keys, 0, 1), actions)
        return jax.lax.scan(body, state, xs)

    return rollout


def test_explicit_episode_end_under_vmap_matches_default_and_separate_seeds():
    """episode_end passed unbatched (in_axes None) under a seeds vmap changes nothing.

    It must equal the default (episode_end from the env clock) and each seed
    run on its own; and the reset must stay a `cond` in the program.
    """
    env, params, num_seeds = ENV_RESPAWN, W3, 2
    seed_keys = jax.random.split(jax.random.key(4), num_seeds)
    actions = np.random.default_rng(3).integers(0, 4, (NUM_STEPS, num_seeds, NUM_ENVS))
    actions = actions.astype(np.int32)
    explicit = _seeds_rollout(env, explicit_end=True)
    result_explicit = jax.device_get(jax.jit(explicit)(seed_keys, actions, params))
    default = _seeds_rollout(env, False)
    result_default = jax.device_get(jax.jit(default)(seed_keys, actions, params))
    assert_trees_equal(result_explicit, result_default)

    for s in range(num_seeds):
        key_reset, step_keys = _split_seed(seed_keys[s])
        state0 = jitted_reset(env, (NUM_ENVS,))(key_reset, params)
        final, outs = jax.device_get(jitted_scan(env)(state0, step_keys, actions[:, s], params))
        assert_trees_equal(at(result_explicit[0], s), final)
        assert_trees_equal(jax.tree.map(lambda x, s=s: x[:, s], result_explicit[1]), outs)

    done = result_explicit[1].done  # [T, S, E]
    expected = np.array([(i + 1) % env.episode_length == 0 for i in range(NUM_STEPS)])
    np.testing.assert_array_equal(done, np.broadcast_to(expected[:, None, None], done.shape))
    assert not np.array_equal(result_explicit[0].env.grid[0], result_explicit[0].env.grid[1])
    # With an unbatched episode_end the reset stays a branch, not a select of both.
    assert "cond[" in str(jax.make_jaxpr(explicit)(seed_keys, actions, params))


# --------------------------------------------------------------------------
# An environment that terminates: members reset one by one.
# --------------------------------------------------------------------------

GO_LEFT, GO_RIGHT = 0, 1


class CorridorState(NamedTuple):
    """Attributes: pos: int32 [], the cell 0..length-1; t: int32 [], steps this episode."""

    pos: jax.Array
    t: jax.Array


@dataclasses.dataclass(frozen=True)
class Corridor(base.Environment):
    """A corridor of `length` cells, every episode starting at cell 0; action 0 steps left,
    1 right, and the ends stop the agent. Reaching the right end gives phi = [1] and
    terminates the episode; `episode_length` steps truncate it. The observation is the
    one-hot position [length]."""

    episode_length: int = 8
    length: int = 5

    num_actions = 2
    num_features = 1
    fixed_horizon = False

    @property
    def obs_shape(self) -> tuple[int]:
        return (self.length,)

    def observe(self, state: CorridorState) -> jax.Array:
        return jax.nn.one_hot(state.pos, self.length, dtype=jnp.float32)

    def reset(self, key, params):
        state = CorridorState(pos=jnp.zeros((), jnp.int32), t=jnp.zeros((), jnp.int32))
        return self.observe(state), state

    def step(self, key, state, action, params):
        move = jnp.where(action == GO_RIGHT, 1, -1)
        pos = jnp.clip(state.pos + move, 0, self.length - 1).astype(jnp.int32)
        state = CorridorState(pos=pos, t=state.t + 1)
        goal = pos == self.length - 1
        phi = goal.astype(jnp.float32)[None]
        ts = base.TimeStep(
            reward=jnp.dot(phi, params.w),
            phi=phi,
            terminated=goal,
            truncated=state.t >= self.episode_length,
        )
        return self.observe(state), state, ts


CORRIDOR = Corridor()


def one_hot(positions, length=5) -> np.ndarray:
    """float32 [len(positions), length]: the corridor's observations of these cells."""
    return np.eye(length, dtype=np.float32)[np.asarray(positions)]


@pytest.mark.parametrize(
    "batch_shape", [pytest.param((6,), id="E"), pytest.param((2, 3), id="S_E")]
)
def test_terminating_env_resets_exactly_the_members_that_ended(batch_shape):
    """One hand-computed step of six corridors (w = (2.5,)), cell/clock/action:

      m0: 3 / 2 / right -> the goal 4: terminated, done, reward 2.5;
      m1: 1 / 2 / right -> 2, carries on;
      m2: 2 / 7 / left  -> 1 at t = 8: truncated (done, not terminated), reward 0;
      m3: 3 / 7 / right -> the goal at t = 8: terminated and truncated, reward 2.5;
      m4: 0 / 6 / left  -> stays at 0 (a fresh episode's cell, but no reset: t = 7);
      m5: 3 / 1 / left  -> 2, carries on.

    The running returns are set by hand (the wrapper only adds to them): the ended
    episodes report theirs plus this step's reward and restart at 0; the others keep
    theirs. The ended members' obs_tp1 is their episode's own last observation, the next
    obs a fresh episode's (cell 0, t = 0); the others act on obs_tp1.
    """
    params = task_params(CORRIDOR, (2.5,))
    pos = jnp.asarray([3, 1, 2, 3, 0, 3], jnp.int32)
    t = jnp.asarray([2, 2, 7, 7, 6, 1], jnp.int32)
    ret = jnp.asarray([0.5, 1.5, -1.0, 0.25, 0.0, 1.0], jnp.float32)
    action = jnp.asarray([GO_RIGHT, GO_RIGHT, GO_LEFT, GO_RIGHT, GO_LEFT, GO_LEFT], jnp.int32)
    state = wrappers.VecState(
        env=CorridorState(pos=pos, t=t), obs=jnp.asarray(one_hot(pos)), episode_return=ret
    )
    shaped = lambda x: x.reshape(*batch_shape, *x.shape[1:])
    state, action = jax.tree.map(shaped, state), shaped(action)
    new, out = jax.device_get(jitted_step(CORRIDOR)(jax.random.key(0), state, action, params))
    new, out = flat(new, len(batch_shape)), flat(out, len(batch_shape))

    np.testing.assert_array_equal(out.reward, [2.5, 0, 0, 2.5, 0, 0])
    np.testing.assert_array_equal(out.phi, [[1], [0], [0], [1], [0], [0]])
    np.testing.assert_array_equal(out.terminated, [True, False, False, True, False, False])
    np.testing.assert_array_equal(out.done, [True, False, True, True, False, False])
    np.testing.assert_array_equal(out.obs_tp1, one_hot([4, 2, 1, 4, 0, 2]))
    np.testing.assert_array_equal(out.episode_return, [3.0, 1.5, -1.0, 2.75, 0.0, 1.0])
    np.testing.assert_array_equal(new.env.pos, [0, 2, 0, 0, 0, 2])
    np.testing.assert_array_equal(new.env.t, [0, 3, 0, 0, 7, 2])
    np.testing.assert_array_equal(new.obs, one_hot([0, 2, 0, 0, 0, 2]))
    np.testing.assert_array_equal(new.episode_return, [0.0, 1.5, 0.0, 0.0, 0.0, 1.0])
    # Without auto-reset (one-episode loops) the same step leaves every member where it
    # ended: the same outputs, and the next state is the step's own.
    kept, same = jax.device_get(
        jax.jit(lambda k, v, a: wrappers.step(k, v, a, CORRIDOR, params, auto_reset=False))(
            jax.random.key(0), state, action
        )
    )
    kept, same = flat(kept, len(batch_shape)), flat(same, len(batch_shape))
    for a, b in zip(jax.tree.leaves(same), jax.tree.leaves(out), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(kept.env.pos, [4, 2, 1, 4, 0, 2])
    np.testing.assert_array_equal(kept.env.t, [3, 3, 8, 8, 7, 2])
    np.testing.assert_array_equal(kept.obs, out.obs_tp1)
    np.testing.assert_array_equal(kept.episode_return, out.episode_return)


def test_terminating_env_hand_computed_rollout():
    """Twelve steps of five corridors from reset (w = ones = (1,), episode_length 8), the
    cells after each step worked out by hand:

      m0 always right: the goal at steps 4, 8 and 12 (three episodes, each terminated);
      m1 always left: stays at 0, truncated at step 8, then a new episode's clock;
      m2 right, left, ...: truncated at step 8;
      m3 left x4, then right: the goal at step 8, the time limit's step too, and at 12;
      m4 right x3, left, right x6, left x2: the goal at steps 6 and 10.
    """
    R, L = GO_RIGHT, GO_LEFT
    actions = np.array(
        [
            [R] * 12,
            [L] * 12,
            [R, L] * 6,
            [L] * 4 + [R] * 8,
            [R, R, R, L] + [R] * 6 + [L, L],
        ],
        np.int32,
    ).T  # [T, E]
    cells = np.array(  # the cell after each step
        [
            [1, 2, 3, 4, 1, 2, 3, 4, 1, 2, 3, 4],
            [0] * 12,
            [1, 0] * 6,
            [0, 0, 0, 0, 1, 2, 3, 4, 1, 2, 3, 4],
            [1, 2, 3, 2, 3, 4, 1, 2, 3, 4, 0, 0],
        ]
    ).T
    ends = [{4, 8, 12}, {8}, {8}, {8, 12}, {6, 10}]  # steps (1-based) that end an episode
    goals = [{4, 8, 12}, set(), set(), {8, 12}, {6, 10}]  # ... in the terminal cell
    params = CORRIDOR.default_params()
    np.testing.assert_array_equal(params.w, [1.0])
    state = jitted_reset(CORRIDOR, (5,))(jax.random.key(0), params)
    np.testing.assert_array_equal(state.obs, one_hot([0] * 5))
    step = jitted_step(CORRIDOR)
    keys = jax.random.split(jax.random.key(1), 12)
    clock = np.zeros(5, int)  # steps into the current episode, by hand
    for i in range(12):
        new, out = jax.device_get(step(keys[i], state, actions[i], params))
        n = i + 1
        done = np.array([n in e for e in ends])
        goal = np.array([n in g for g in goals])
        clock += 1
        np.testing.assert_array_equal(out.obs_tp1, one_hot(cells[i]), f"step {n}")
        np.testing.assert_array_equal(out.terminated, goal, f"step {n}")
        np.testing.assert_array_equal(out.done, done, f"step {n}")
        np.testing.assert_array_equal(out.done, goal | (clock == 8), f"step {n}")
        np.testing.assert_array_equal(out.reward, goal.astype(np.float32), f"step {n}")
        np.testing.assert_array_equal(out.phi[:, 0], goal.astype(np.float32), f"step {n}")
        # Rewards come only at the goal, which ends the episode: the return is 1 there.
        np.testing.assert_array_equal(out.episode_return, goal.astype(np.float32), f"step {n}")
        clock[done] = 0
        np.testing.assert_array_equal(new.env.t, clock, f"step {n}")
        np.testing.assert_array_equal(new.env.pos, np.where(done, 0, cells[i]), f"step {n}")
        np.testing.assert_array_equal(
            new.obs, np.where(done[:, None], one_hot([0] * 5), out.obs_tp1), f"step {n}"
        )
        np.testing.assert_array_equal(new.episode_return, np.zeros(5), f"step {n}")
        state = new


def test_evaluate_stops_counting_at_termination():
    """`actor.evaluate` runs episode_length steps; an episode that terminated earlier plays
    on in a fresh episode, uncounted. Always right in the 8-step corridor reaches the goal
    at steps 4 and 8; the return is that of the first episode only: w."""
    key = jax.random.key(2)

    def constant(action):
        return lambda obs, s: (jnp.full(obs.shape[:1], action, jnp.int32), s)

    right, left = constant(GO_RIGHT), constant(GO_LEFT)
    params = CORRIDOR.default_params()
    returns = actor.evaluate(right, CORRIDOR, params, key, 3)
    assert returns.shape == (3,) and returns.dtype == jnp.float32
    np.testing.assert_array_equal(returns, [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(
        actor.evaluate(right, CORRIDOR, task_params(CORRIDOR, (2.5,)), key, 2), [2.5, 2.5]
    )
    # A run-time w scores phi . w instead of the env's reward.
    np.testing.assert_array_equal(
        actor.evaluate(right, CORRIDOR, params, key, 2, w=jnp.asarray([-4.0])), [-4.0, -4.0]
    )
    np.testing.assert_array_equal(actor.evaluate(left, CORRIDOR, params, key, 2), [0.0, 0.0])
    # The goal on the last step counts; a time limit before the goal gives nothing.
    np.testing.assert_array_equal(
        actor.evaluate(right, Corridor(episode_length=4), params, key, 1), [1.0]
    )
    np.testing.assert_array_equal(
        actor.evaluate(right, Corridor(episode_length=3), params, key, 1), [0.0]
    )
    # Members apart: the policy state holds each member's action.
    per_member = lambda obs, s: (s, s)
    held = jnp.asarray([GO_RIGHT, GO_LEFT, GO_RIGHT], jnp.int32)
    np.testing.assert_array_equal(
        actor.evaluate(per_member, CORRIDOR, params, key, 3, policy_state=held), [1.0, 0.0, 1.0]
    )
