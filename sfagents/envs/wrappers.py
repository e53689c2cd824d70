"""A batch of environments with auto-reset and episode statistics, for any `base.Environment`.

Bootstrapping (protocol section 1): on an episode's last step `StepOutput.obs_tp1` is the
episode's own last observation (the bootstrap target after a time limit), and the returned
`VecState.obs` is the first observation of the next episode, which is what the actor acts
on next. No transition spans two episodes.

A fixed-horizon environment's batch starts together and shares the episode length, so its
episodes end on the same step: the reset is one `lax.cond` on a scalar, computed only where
episodes end. Any other environment resets each member where its episode ended, by a
select over fresh resets computed at every step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from sfagents.envs.base import Environment, EnvParams, PyTree, is_host


class VecState(NamedTuple):
    """E environments (any leading batch shape works; E is shown).

    Attributes:
      env: the environment's state with leading [E].
      obs: float32 [E, *obs_shape]; the observation to act on.
      episode_return: float32 [E]; undiscounted return so far this episode.
    """

    env: PyTree
    obs: jax.Array
    episode_return: jax.Array


class StepOutput(NamedTuple):
    """What one step of E environments produced.

    Attributes:
      obs_tp1: float32 [E, *obs_shape]; the observation after the action (on `done`,
        the episode's last one: the bootstrap target of a time limit).
      reward: float32 [E].
      phi: float32 [E, D]; features of the transition.
      terminated: bool [E]; the episode ended in a terminal state (no bootstrap).
      done: bool [E]; true on an episode's last step (terminated or truncated).
      episode_return: float32 [E]; the return of the episode that ended on
        this step (meaningful where `done`).
    """

    obs_tp1: jax.Array
    reward: jax.Array
    phi: jax.Array
    terminated: jax.Array
    done: jax.Array
    episode_return: jax.Array


def _batched(fn, ndim: int):
    for _ in range(ndim):
        fn = jax.vmap(fn)
    return fn


def reset(
    key: jax.Array, env: Environment, params: EnvParams, batch_shape: tuple[int, ...]
) -> VecState:
    """Fresh episodes for a batch of environments of shape `batch_shape` (e.g. (E,))."""
    size = math.prod(batch_shape)
    if is_host(env):  # stepped on the host in batches (`envs/host.py`)
        obs, state = jax.tree.map(
            lambda x: x.reshape(*batch_shape, *x.shape[1:]), env.reset_batch(key, size)
        )
    else:
        keys = jax.random.split(key, size).reshape(*batch_shape, *key.shape)
        obs, state = _batched(lambda k: env.reset(k, params), len(batch_shape))(keys)
    return VecState(env=state, obs=obs, episode_return=jnp.zeros(batch_shape, jnp.float32))


def step(
    key: jax.Array,
    state: VecState,
    action: jax.Array,
    env: Environment,
    params: EnvParams,
    episode_end: jax.Array | None = None,
    auto_reset: bool = True,
) -> tuple[VecState, StepOutput]:
    """Steps every environment, then (with `auto_reset`) resets those whose episodes ended.

    Args:
      key: one PRNG key for the whole batch.
      state: `VecState` with batch shape `action.shape`.
      action: int32 [E] (or any batch shape).
      env: the static environment. params: its data (the task vector w), shared.
      episode_end: fixed-horizon environments only: optional bool [], whether this step
        ends the episodes. Computed from the first environment's clock when omitted. Pass
        it from an unbatched counter when this function runs under `vmap` (e.g. over
        seeds), so the reset stays a real branch instead of a select.
      auto_reset: False for loops of one episode (evaluation, data collection): nothing
        is reset, and no reset is computed.

    Returns:
      The next `VecState` and the `StepOutput` of this step.
    """
    batch_shape = action.shape
    ndim = len(batch_shape)
    if is_host(env):
        return _host_step(state, action, env, params, auto_reset)
    key_step, key_reset = jax.random.split(key)
    size = math.prod(batch_shape)
    if env.step_uses_key:
        step_keys = jax.random.split(key_step, size).reshape(*batch_shape, *key.shape)
    else:  # the key is unused: broadcast one instead of splitting E of them
        step_keys = jnp.broadcast_to(key_step, (*batch_shape, *key.shape))
    obs_tp1, env_state, ts = _batched(lambda k, s, a: env.step(k, s, a, params), ndim)(
        step_keys, state.env, action
    )
    episode_return = state.episode_return + ts.reward
    done = ts.terminated | ts.truncated
    out = StepOutput(
        obs_tp1=obs_tp1,
        reward=ts.reward,
        phi=ts.phi,
        terminated=ts.terminated,
        done=done,
        episode_return=episode_return,
    )
    if not auto_reset:
        return VecState(env=env_state, obs=obs_tp1, episode_return=episode_return), out
    if env.fixed_horizon:
        if episode_end is None:
            episode_end = done.reshape(-1)[0]

        def fresh(_):
            new = reset(key_reset, env, params, batch_shape)
            return new.env, new.obs, jnp.zeros_like(episode_return)

        def carry_on(_):
            return env_state, obs_tp1, episode_return

        next_env, next_obs, next_return = jax.lax.cond(episode_end, fresh, carry_on, None)
    else:
        new = reset(key_reset, env, params, batch_shape)
        next_env, next_obs = where_done(done, (new.env, new.obs), (env_state, obs_tp1))
        next_return = jnp.where(done, 0.0, episode_return)
    return VecState(env=next_env, obs=next_obs, episode_return=next_return), out


def _host_step(state, action, env, params, auto_reset):
    """`step` of a host environment, which resets ended episodes itself (`envs/host.py`)."""
    batch_shape = action.shape
    flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[len(batch_shape) :]), state.env)
    obs_tp1, next_obs, env_state, phi, terminated, truncated = jax.tree.map(
        lambda x: x.reshape(*batch_shape, *x.shape[1:]),
        env.step_batch(flat, action.reshape(-1), auto_reset),
    )
    reward = phi @ params.w
    episode_return = state.episode_return + reward
    done = terminated | truncated
    out = StepOutput(obs_tp1, reward, phi, terminated, done, episode_return)
    next_return = jnp.where(done, 0.0, episode_return) if auto_reset else episode_return
    return VecState(env=env_state, obs=next_obs, episode_return=next_return), out


def where_done(done: jax.Array, fresh: PyTree, old: PyTree) -> PyTree:
    """Per member of the batch: `fresh` where `done` [E], else `old` (trees of [E, ...])."""

    def pick(a, b):
        return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - done.ndim)), a, b)

    return jax.tree.map(pick, fresh, old)
