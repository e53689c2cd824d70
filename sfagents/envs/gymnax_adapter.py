"""A gymnax environment plus a feature function phi, as an sfagents environment.

gymnax environments already have the protocol's shape (`reset_env(key, params)`,
`step_env(key, state, action, params)`, params as a pytree); what they lack are features.
`from_gymnax(env, phi, num_features)` adds them: phi(obs, state, action, next_state) [D] of
each transition, and the reward of the linear task phi . w (paper Exp. 6). gymnax is not a
dependency: any object with that interface works.

Episode ends: gymnax's `done` counts as a termination unless the adapter's own time limit
(`episode_length`) or gymnax's `max_steps_in_episode` (when its params have one) was
reached on that step, which is a truncation (agents bootstrap through it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from sfagents.envs.base import Environment, TimeStep


class GymnaxParams(NamedTuple):
    """Attributes: w: float32 [D], the task vector; env: the gymnax environment's params."""

    w: jax.Array
    env: Any


class GymnaxState(NamedTuple):
    """Attributes: env: gymnax's state; obs: its last observation; t: int32 [] steps taken."""

    env: Any
    obs: jax.Array
    t: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class Gymnax(Environment):
    """Attributes: env: the gymnax environment; phi: (obs, state, action, next_state) -> [D];
    num_features: D; episode_length: the time limit."""

    env: Any
    phi: Callable
    num_features: int
    episode_length: int = 1000

    @property
    def num_actions(self) -> int:
        return int(self.env.num_actions)

    @property
    def obs_shape(self) -> tuple:
        return tuple(self.env.observation_space(self.env.default_params).shape)

    def default_params(self) -> GymnaxParams:
        return GymnaxParams(
            w=jnp.ones((self.num_features,), jnp.float32), env=self.env.default_params
        )

    def reset(self, key, params: GymnaxParams):
        obs, state = self.env.reset_env(key, params.env)
        obs = jnp.asarray(obs, jnp.float32)
        return obs, GymnaxState(env=state, obs=obs, t=jnp.zeros((), jnp.int32))

    def step(self, key, state: GymnaxState, action, params: GymnaxParams):
        obs, env_state, _, done, _ = self.env.step_env(key, state.env, action, params.env)
        obs = jnp.asarray(obs, jnp.float32)
        phi = jnp.asarray(self.phi(state.obs, state.env, action, env_state), jnp.float32)
        t = state.t + 1
        limit = t >= self.episode_length
        own_limit = getattr(params.env, "max_steps_in_episode", None)
        if own_limit is not None and hasattr(env_state, "time"):
            limit = limit | (env_state.time >= own_limit)
        done = jnp.asarray(done, bool)
        out = TimeStep(reward=phi @ params.w, phi=phi, terminated=done & ~limit, truncated=limit)
        return obs, GymnaxState(env=env_state, obs=obs, t=t), out


def from_gymnax(env, phi: Callable, num_features: int, episode_length: int = 1000) -> Gymnax:
    """The sfagents environment of a gymnax `env` with features `phi` (module docstring)."""
    return Gymnax(env=env, phi=phi, num_features=num_features, episode_length=episode_length)
