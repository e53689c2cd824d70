"""A batch of Scavenger environments with auto-reset and episode statistics.

All environments of a batch start together and share the episode length, so
their episodes end on the same step. The reset is then one `lax.cond` on a
scalar, computed only where episodes end, instead of a fresh reset at every
step selected by a `where` (resets are far costlier than steps).

Bootstrapping through the time limit (SPEC section 1): on the last step of an
episode `StepOutput.obs_tp1` is the episode's own last observation, and the
returned `VecState.obs` is the first observation of the next episode, which is
what the actor acts on next. No transition spans two episodes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from sfagents.envs import scavenger
from sfagents.envs.scavenger import EnvParams


class VecState(NamedTuple):
    """E environments in lock step (any leading batch shape works; E is shown).

    Attributes:
      env: `scavenger.State` with leading [E].
      obs: float32 [E, 11, 11, C]; the observation to act on.
      episode_return: float32 [E]; undiscounted return so far this episode.
    """

    env: scavenger.State
    obs: jax.Array
    episode_return: jax.Array


class StepOutput(NamedTuple):
    """What one step of E environments produced.

    Attributes:
      obs_tp1: float32 [E, 11, 11, C]; the observation after the action (on
        `done`, the episode's last one: the bootstrap target).
      reward: float32 [E].
      phi: float32 [E, D]; features of the transition.
      done: bool [E]; true on an episode's last step (time limit).
      episode_return: float32 [E]; the return of the episode that ended on
        this step (meaningful where `done`).
    """

    obs_tp1: jax.Array
    reward: jax.Array
    phi: jax.Array
    done: jax.Array
    episode_return: jax.Array


def _batched(fn, ndim: int):
    for _ in range(ndim):
        fn = jax.vmap(fn)
    return fn


def reset(key: jax.Array, params: EnvParams, batch_shape: tuple[int, ...]) -> VecState:
    """Fresh episodes for a batch of environments of shape `batch_shape` (e.g. (E,))."""
    size = math.prod(batch_shape)
    keys = jax.random.split(key, size).reshape(*batch_shape, *key.shape)
    obs, env = _batched(lambda k: scavenger.reset(k, params), len(batch_shape))(keys)
    return VecState(env=env, obs=obs, episode_return=jnp.zeros(batch_shape, jnp.float32))


def step(
    key: jax.Array,
    state: VecState,
    action: jax.Array,
    params: EnvParams,
    episode_end: jax.Array | None = None,
) -> tuple[VecState, StepOutput]:
    """Steps every environment, then resets them all if their episodes ended.

    Args:
      key: one PRNG key for the whole batch.
      state: `VecState` with batch shape `action.shape`.
      action: int32 [E] (or any batch shape).
      params: static `EnvParams`.
      episode_end: optional bool []; whether this step ends the episodes.
        Computed from the first environment's clock when omitted. Pass it from
        an unbatched counter when this function runs under `vmap` (e.g. over
        seeds), so the reset stays a real branch instead of a select.

    Returns:
      The next `VecState` and the `StepOutput` of this step.
    """
    batch_shape = action.shape
    ndim = len(batch_shape)
    key_step, key_reset = jax.random.split(key)
    size = math.prod(batch_shape)
    if params.respawn:
        step_keys = jax.random.split(key_step, size).reshape(*batch_shape, *key.shape)
    else:  # the key is unused: broadcast one instead of splitting E of them
        step_keys = jnp.broadcast_to(key_step, (*batch_shape, *key.shape))
    obs_tp1, env, reward, phi, done = _batched(
        lambda k, s, a: scavenger.step(k, s, a, params), ndim
    )(step_keys, state.env, action)
    episode_return = state.episode_return + reward
    if episode_end is None:
        episode_end = done.reshape(-1)[0]

    def fresh(_):
        new = reset(key_reset, params, batch_shape)
        return new.env, new.obs, jnp.zeros_like(episode_return)

    def carry_on(_):
        return env, obs_tp1, episode_return

    next_env, next_obs, next_return = jax.lax.cond(episode_end, fresh, carry_on, None)
    out = StepOutput(
        obs_tp1=obs_tp1, reward=reward, phi=phi, done=done, episode_return=episode_return
    )
    return VecState(env=next_env, obs=next_obs, episode_return=next_return), out
