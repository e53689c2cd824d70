"""The environment protocol: what every sfagents environment implements (docs/custom_env.md).

The shape is gymnax's: an environment is a static, hashable description (a frozen
dataclass: sizes, rules, the time limit) with pure `reset` and `step` functions of explicit
PRNG keys, and the data that may change between runs without a new program, the task
vector w above all, lives in a separate `params` pytree. Everything jits and vmaps.

    env = Scavenger()                          # static: hashable, a closure constant
    params = env.default_params()              # data: EnvParams(w=[D])
    obs, state = env.reset(key, params)
    obs, state, step = env.step(key, state, action, params)   # step: `TimeStep`

A step reports the features phi [D] of the transition (paper Exp. 6: for a linear task
the reward is phi . w) and tells apart the two ways an episode ends: `terminated` (a
terminal state: agents do not bootstrap) and `truncated` (the time limit: agents bootstrap
from the returned observation). The environment counts its own steps and sets `truncated`
when `episode_length` is reached; `envs/wrappers.py` resets it.

An environment whose episodes never terminate and all last `episode_length` steps sets
`fixed_horizon = True`, and its batches then reset all together at known steps (one
branch instead of a select over fresh resets at every step).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.types import Inputs

PyTree = Any


class EnvParams(NamedTuple):
    """The data of an environment (add fields in a subclass's own NamedTuple when needed).

    Attributes:
      w: float32 [D]; the task vector of the linear task, r = phi . w (paper Exp. 6).
    """

    w: jax.Array


class TimeStep(NamedTuple):
    """What one step produced besides the observation and the state (one environment).

    Attributes:
      reward: float32 []; the task's reward.
      phi: float32 [D]; the features (cumulants) of the transition.
      terminated: bool []; the episode ended in a terminal state (no bootstrap).
      truncated: bool []; the episode hit its time limit (bootstrap from the observation).
    """

    reward: jax.Array
    phi: jax.Array
    terminated: jax.Array
    truncated: jax.Array


class Environment:
    """The protocol. An environment is a frozen dataclass subclassing this one, with an
    `episode_length` field (the time limit), and these attributes (class attributes or
    properties of its fields):

      num_actions: A, the discrete actions 0..A-1.
      num_features: D, the length of phi and of w.
      obs_shape: the shape of one observation (float32).
      fixed_horizon: True when no episode terminates and every episode lasts
        `episode_length` steps (module docstring); False by default.
      step_uses_key: False when `step` ignores its key (the batch then shares one
        instead of splitting a key per member); True by default.
      obs_dtype: a dtype that holds every value of an observation exactly, in which
        buffers may store observations (Scavenger's 0/1 images: uint8); float32 by default.
      max_feature_steps: the most steps of one episode whose phi is nonzero, a bound that
        sizes buffers of such steps (feature learning); `episode_length` by default.
      host: True for an environment stepped on the host in batches (`envs/host.py`),
        which `envs/wrappers.py` routes to its `reset_batch` and `step_batch`; False by
        default.

    Optional: `observe(state) -> obs`, the observation of a state, lets batched code draw
    the observations of many stored states in one pass (feature learning's data).
    """

    episode_length: int
    num_actions: int
    num_features: int
    obs_shape: tuple[int, ...]
    fixed_horizon: bool = False
    step_uses_key: bool = True
    host: bool = False
    obs_dtype = jnp.float32

    @property
    def max_feature_steps(self) -> int:
        return self.episode_length

    def default_params(self) -> EnvParams:
        """The params of the default task: w = ones [D]."""
        return EnvParams(w=jnp.ones((self.num_features,), jnp.float32))

    def reset(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, PyTree]:
        """A fresh episode: (obs [*obs_shape], state)."""
        raise NotImplementedError

    def step(
        self, key: jax.Array, state: PyTree, action: jax.Array, params: EnvParams
    ) -> tuple[jax.Array, PyTree, TimeStep]:
        """One transition from `state` under `action` (int32 []): (obs, state, TimeStep).

        On the episode's last step the returned obs is that episode's own last observation;
        the wrappers reset.
        """
        raise NotImplementedError

    def inputs(self) -> Inputs:
        """What a network torso reads from an observation: by default every entry."""
        return Inputs(tuple(self.obs_shape))

    def with_episode_length(self, episode_length: int) -> Environment:
        """The same environment with another time limit."""
        return dataclasses.replace(self, episode_length=episode_length)

    def spec(self) -> dict:
        """The constructor's keyword arguments, as JSON data (saved with a library)."""
        return {f.name: _json(getattr(self, f.name)) for f in dataclasses.fields(self) if f.init}


def is_host(env) -> bool:
    """Whether `env` is stepped on the host (`Environment.host`; an environment that does
    not subclass `Environment` is not)."""
    return getattr(env, "host", False)


def fail(owner: str, field: str, value, allowed: str):
    """Raises the one-line ValueError of a bad constructor argument, `Owner.field=value`."""
    raise ValueError(f"{owner}.{field}={value!r} is invalid: {allowed}")


def check_count(owner: str, field: str, value, minimum: int = 1) -> None:
    """`value` must be an int (not a bool) >= `minimum`, else `fail`."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        fail(owner, field, value, f"must be an int >= {minimum}")


def _json(value):
    if isinstance(value, tuple | list):
        return [_json(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def check_w(env: Environment, w, field: str = "w") -> np.ndarray:
    """`w` as float32 [D] if it is a task vector of `env`, else ValueError naming `field`.
    Plain numpy: it starts no JAX backend (configs are checked before `jax.distributed`)."""
    allowed = f"allowed a sequence of {env.num_features} finite numbers (num_features)"
    if np.ndim(w) != 1 or any(isinstance(x, bool | np.bool_ | str) for x in w):
        raise ValueError(f"{field}={w!r} is invalid: {allowed}")
    try:
        array = np.asarray(w, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{field}={w!r} is invalid: {allowed}") from None
    if array.shape != (env.num_features,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{field}={w!r} is invalid: {allowed}")
    return array.astype(np.float32)


def task_params(env: Environment, w, field: str = "w") -> EnvParams:
    """The env's default params with the task vector `w` [D] (`check_w`)."""
    return env.default_params()._replace(w=jnp.asarray(check_w(env, w, field)))
