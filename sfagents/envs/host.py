"""The bridge to environments stepped on the host: any MO-Gymnasium environment, by name.

`--config.env.name=mo_gymnasium:<env-id>` (e.g. `mo_gymnasium:mo-mountaincar-v0`) runs an
environment that has no JAX port. Its vector reward is phi (the features of the
transition), and the reward of the task w is phi . w computed in JAX, so w stays data as
for every environment. The learner and the agents are unchanged: the actor's jitted loop
calls out to the host once per batch step (`jax.experimental.io_callback`), where a pool
of Gymnasium environments, one per member of the batch, takes the actions.

What differs from a JAX environment (docs/environments.md):
  - It runs in batches only: `envs/wrappers.py` routes `reset` and `step` of a
    `HostEnvironment` here, and the host resets an ended episode itself.
  - Its state is host state. The JAX state names the pool's slots and counts the steps
    each has taken (`HostState`); stepping a state twice, or a state from another process
    (a checkpoint), is refused with one line instead of silently diverging.
  - Episodes start from seeds drawn from the JAX key (Gymnasium's `reset(seed=...)` for
    a slot's first episode; its own generator afterwards), so runs repeat exactly.

The pool steps its environments one after another in the calling thread. A slot whose
episode ended while nothing resets it (evaluation's one-episode loops) repeats its last
observation with phi = 0, and once all slots of its batch have ended their environments
return to the pool for the next batch.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import io_callback

from sfagents.envs import base

PREFIX = "mo_gymnasium:"


class HostState(NamedTuple):
    """Attributes: slot: int32 [E], the pool's slot of each member; tick: int32 [E], the
    steps the slot has taken (the host checks it, so a state is stepped once)."""

    slot: jax.Array
    tick: jax.Array


class HostError(RuntimeError):
    """A host state that the pool cannot step (stale, or from another process)."""


@dataclasses.dataclass(frozen=True)
class MOGymnasium(base.Environment):
    """An MO-Gymnasium environment on the host (module docstring).

    Attributes:
      env_id: the Gymnasium id, e.g. "four-room-v0" (the part of the name after
        `mo_gymnasium:`).
      episode_length: the time limit; 0 takes the registered `max_episode_steps`.
      make_kwargs: keyword arguments of `gymnasium.make`, as sorted (name, value) pairs
        (a dict is accepted).
    """

    env_id: str
    episode_length: int = 0
    make_kwargs: tuple = ()

    host = True

    def __post_init__(self):
        kwargs = self.make_kwargs
        if isinstance(kwargs, dict):
            kwargs = kwargs.items()
        object.__setattr__(self, "make_kwargs", tuple(sorted((str(k), v) for k, v in kwargs)))
        probe = _make(self.env_id, 0, self.make_kwargs)
        try:
            if self.episode_length == 0:
                limit = getattr(probe.spec, "max_episode_steps", None)
                if not limit:
                    base.fail(
                        "MOGymnasium",
                        "episode_length",
                        0,
                        f"{self.env_id!r} registers no max_episode_steps; give a time limit >= 1",
                    )
                object.__setattr__(self, "episode_length", int(limit))
            base.check_count("MOGymnasium", "episode_length", self.episode_length)
            space = probe.action_space
            if not hasattr(space, "n"):
                base.fail(
                    "MOGymnasium",
                    "name",
                    PREFIX + self.env_id,
                    f"needs discrete actions, and its action space is {space}",
                )
            reward_space = getattr(probe.unwrapped, "reward_space", None)
            if reward_space is None or len(reward_space.shape) != 1:
                base.fail(
                    "MOGymnasium",
                    "name",
                    PREFIX + self.env_id,
                    "needs a vector reward (an MO-Gymnasium reward_space of shape [D])",
                )
            shape = tuple(probe.observation_space.shape or (1,))
        finally:
            probe.close()
        object.__setattr__(self, "_sizes", (int(space.n), int(reward_space.shape[0]), shape))

    @property
    def num_actions(self) -> int:
        return self._sizes[0]

    @property
    def num_features(self) -> int:
        return self._sizes[1]

    @property
    def obs_shape(self) -> tuple[int, ...]:
        return self._sizes[2]

    def spec(self) -> dict:
        """What `envs.make(PREFIX + env_id, ...)` takes back (the id is in the name)."""
        return {"episode_length": self.episode_length, "make_kwargs": base._json(self.make_kwargs)}

    def reset(self, key, params):
        raise TypeError(f"{PREFIX}{self.env_id} runs in batches: use sfagents.envs.wrappers")

    step = reset

    # The batched interface `envs/wrappers.py` calls.

    def reset_batch(self, key: jax.Array, size: int) -> tuple[jax.Array, HostState]:
        """Fresh episodes in `size` new slots: (obs [size, *obs_shape], state)."""
        seeds = jax.random.randint(key, (size,), 0, np.iinfo(np.int32).max, jnp.int32)
        shapes = (
            jax.ShapeDtypeStruct((size, *self.obs_shape), jnp.float32),
            jax.ShapeDtypeStruct((size,), jnp.int32),
        )
        obs, slot = io_callback(_pool(self).reset, shapes, seeds)
        return obs, HostState(slot=slot, tick=jnp.zeros_like(slot))

    def step_batch(self, state: HostState, action: jax.Array, auto_reset: bool):
        """One step of every slot: (obs_tp1, next_obs, state, phi, terminated, truncated),
        all [E, ...]; `next_obs` is the next episode's first where the episode ended and
        `auto_reset`, else `obs_tp1`."""
        size = action.shape[0]
        obs = jax.ShapeDtypeStruct((size, *self.obs_shape), jnp.float32)
        flag = jax.ShapeDtypeStruct((size,), jnp.bool_)
        shapes = (
            obs,
            obs,
            jax.ShapeDtypeStruct((size, self.num_features), jnp.float32),
            flag,
            flag,
        )
        call = _pool(self).step_reset if auto_reset else _pool(self).step
        obs_tp1, next_obs, phi, terminated, truncated = io_callback(
            call, shapes, state.slot, state.tick, action.astype(jnp.int32)
        )
        return obs_tp1, next_obs, state._replace(tick=state.tick + 1), phi, terminated, truncated


def from_name(name: str):
    """The factory of a `mo_gymnasium:<env-id>` name (`envs.resolve`)."""
    env_id = name[len(PREFIX) :]

    def factory(**kwargs) -> MOGymnasium:
        return MOGymnasium(env_id=env_id, **kwargs)

    return factory


def _make(env_id: str, episode_length: int, make_kwargs: tuple):
    try:
        import gymnasium
        import mo_gymnasium  # noqa: F401  (registers the MO-Gymnasium ids)
    except ImportError as error:
        base.fail("MOGymnasium", "name", PREFIX + env_id, f"needs mo-gymnasium installed ({error})")
    extra = {"max_episode_steps": episode_length} if episode_length else {}
    try:
        return gymnasium.make(env_id, disable_env_checker=True, **extra, **dict(make_kwargs))
    except Exception as error:  # gymnasium's own errors name the id or the argument
        message = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
        base.fail("MOGymnasium", "name", PREFIX + env_id, f"gymnasium.make failed: {message}")


class _Slot:
    """One Gymnasium environment and what the pool knows of its episode."""

    __slots__ = ("env", "tick", "obs", "ended", "batch")

    def __init__(self, env, batch: int):
        self.env, self.tick, self.obs, self.ended, self.batch = env, 0, None, None, batch


class _Pool:
    """The Gymnasium environments of one `MOGymnasium`, by slot number (host side)."""

    def __init__(self, env: MOGymnasium):
        self.spec = env
        self.slots: dict[int, _Slot] = {}
        self.free: list = []  # Gymnasium environments of finished batches
        self.batches: dict[int, list[_Slot]] = {}
        self.live: dict[int, int] = {}  # batch -> its slots whose episodes have not ended
        self.next_slot = 0
        self.next_batch = 0
        self.lock = threading.Lock()

    def _obs(self, obs) -> np.ndarray:
        return np.asarray(obs, np.float32).reshape(self.spec.obs_shape)

    def reset(self, seeds: np.ndarray):
        with self.lock:
            batch, self.next_batch = self.next_batch, self.next_batch + 1
            start, self.next_slot = self.next_slot, self.next_slot + len(seeds)
            obs = np.empty((len(seeds), *self.spec.obs_shape), np.float32)
            for i, seed in enumerate(np.asarray(seeds).tolist()):
                env = (
                    self.free.pop()
                    if self.free
                    else _make(self.spec.env_id, self.spec.episode_length, self.spec.make_kwargs)
                )
                slot = self.slots[start + i] = _Slot(env, batch)
                slot.obs = obs[i] = self._obs(env.reset(seed=seed)[0])
            self.batches[batch] = [self.slots[start + i] for i in range(len(seeds))]
            self.live[batch] = len(seeds)
            return obs, np.arange(start, start + len(seeds), dtype=np.int32)

    def step_reset(self, slots, ticks, actions):
        return self._step(slots, ticks, actions, auto_reset=True)

    def step(self, slots, ticks, actions):
        return self._step(slots, ticks, actions, auto_reset=False)

    def _step(self, slots, ticks, actions, auto_reset: bool):
        size = len(slots)
        obs_tp1 = np.empty((size, *self.spec.obs_shape), np.float32)
        next_obs = np.empty_like(obs_tp1)
        phi = np.zeros((size, self.spec.num_features), np.float32)
        terminated = np.zeros(size, bool)
        truncated = np.zeros(size, bool)
        rows = zip(*(np.asarray(a).tolist() for a in (slots, ticks, actions)), strict=True)
        with self.lock:
            for i, (number, tick, action) in enumerate(rows):
                slot = self._slot(number, tick)
                slot.tick += 1
                if slot.ended is not None:  # ended, not reset: repeat the last step, phi = 0
                    obs_tp1[i] = next_obs[i] = slot.obs
                    terminated[i], truncated[i] = slot.ended
                    continue
                obs, reward, terminated[i], truncated[i], _ = slot.env.step(action)
                obs_tp1[i] = next_obs[i] = slot.obs = self._obs(obs)
                phi[i] = reward
                if terminated[i] or truncated[i]:
                    if auto_reset:
                        next_obs[i] = slot.obs = self._obs(slot.env.reset()[0])
                    else:
                        slot.ended = (terminated[i], truncated[i])
                        self._release(slot)
        return obs_tp1, next_obs, phi, terminated, truncated

    def _slot(self, number: int, tick: int) -> _Slot:
        slot = self.slots.get(number)
        if slot is None:
            raise HostError(
                f"{PREFIX}{self.spec.env_id}: slot {number} is not in this process's pool "
                "(a bridged environment's episodes are host state, which a checkpoint does "
                "not hold)"
            )
        if slot.tick != tick:
            raise HostError(
                f"{PREFIX}{self.spec.env_id}: slot {number} was asked for step {tick} but has "
                f"taken {slot.tick} (a bridged environment's state can be stepped only once)"
            )
        return slot

    def _release(self, slot: _Slot) -> None:
        """Returns a batch's environments to the pool once all its episodes have ended."""
        self.live[slot.batch] -= 1
        if self.live[slot.batch] == 0:
            del self.live[slot.batch]
            for s in self.batches.pop(slot.batch):
                self.free.append(s.env)
                s.env = None


_POOLS: dict[MOGymnasium, _Pool] = {}
_POOLS_LOCK = threading.Lock()


def _pool(env: MOGymnasium) -> _Pool:
    """The process's pool of `env`: equal environments share one, as jit shares their
    programs."""
    with _POOLS_LOCK:
        if env not in _POOLS:
            _POOLS[env] = _Pool(env)
        return _POOLS[env]
