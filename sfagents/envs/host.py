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

The pool steps its environments one after another in the calling thread, or, with
`workers=N`, in N processes (slot s in worker s mod N; each batch step is sent to all of
them at once, so they step side by side). A slot whose episode ended while nothing
resets it (evaluation's one-episode loops) repeats its last observation with phi = 0,
and once all slots of its batch have ended their environments are kept for the next
batch's resets.
"""

from __future__ import annotations

import dataclasses
import functools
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
      workers: processes that step the environments (slot s in worker s mod workers),
        each batch step split between them; 0 steps them in this process.
    """

    env_id: str
    episode_length: int = 0
    make_kwargs: tuple = ()
    workers: int = 0

    host = True  # `base.Environment.host`: wrappers route it to the batched interface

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
                        "MOGymnasium", "episode_length", 0,
                        f"{self.env_id!r} registers no max_episode_steps; give a time limit >= 1",
                    )  # fmt: skip
                object.__setattr__(self, "episode_length", int(limit))
            base.check_count("MOGymnasium", "episode_length", self.episode_length)
            base.check_count("MOGymnasium", "workers", self.workers, minimum=0)
            space = probe.action_space
            if not hasattr(space, "n"):
                _refuse(self.env_id, f"needs discrete actions, and its action space is {space}")
            reward_space = getattr(probe.unwrapped, "reward_space", None)
            if reward_space is None or len(reward_space.shape) != 1:
                _refuse(self.env_id, "needs a vector reward (a reward_space of shape [D])")
            observation = probe.observation_space
            if observation.shape is None:  # Dict, Tuple, ...: no array observation
                _refuse(self.env_id, f"needs array observations, not {observation}")
            shape = tuple(observation.shape or (1,))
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
        return {
            "episode_length": self.episode_length,
            "make_kwargs": base._json(self.make_kwargs),
            "workers": self.workers,
        }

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
        call = functools.partial(_pool(self).step, auto_reset=auto_reset)
        obs_tp1, next_obs, phi, terminated, truncated = io_callback(
            call, shapes, state.slot, state.tick, action.astype(jnp.int32)
        )
        return obs_tp1, next_obs, state._replace(tick=state.tick + 1), phi, terminated, truncated


def from_name(name: str):
    """The factory of a `mo_gymnasium:<env-id>` name (`envs.resolve`)."""
    return functools.partial(MOGymnasium, name[len(PREFIX) :])


def _refuse(env_id: str, allowed: str):
    """The one-line error of an environment the bridge cannot run (`envs.make` anchors it
    on `env.name`)."""
    base.fail("MOGymnasium", "name", PREFIX + env_id, allowed)


def _make(env_id: str, episode_length: int, make_kwargs: tuple):
    try:
        import gymnasium
        import mo_gymnasium  # noqa: F401  (registers the MO-Gymnasium ids)
    except ImportError as error:
        _refuse(env_id, f"needs mo-gymnasium installed ({error})")
    extra = {"max_episode_steps": episode_length} if episode_length else {}
    try:
        return gymnasium.make(env_id, disable_env_checker=True, **extra, **dict(make_kwargs))
    except Exception as error:  # gymnasium's own errors name the id or the argument
        message = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
        _refuse(env_id, f"gymnasium.make failed: {message}")


class _Envs:
    """Gymnasium environments by slot number, stepped one after another: the pool's own
    (`workers=0`) or one worker process's."""

    def __init__(self, env_id: str, episode_length: int, make_kwargs: tuple, obs_shape: tuple):
        self.make = lambda: _make(env_id, episode_length, make_kwargs)
        self.obs_shape = obs_shape
        self.envs: dict[int, object] = {}
        self.free: list = []  # environments of released slots, for the next resets

    def _obs(self, obs) -> np.ndarray:
        return np.asarray(obs, np.float32).reshape(self.obs_shape)

    def reset(self, slots: list[int], seeds: list[int]) -> np.ndarray:
        obs = np.empty((len(slots), *self.obs_shape), np.float32)
        for i, (slot, seed) in enumerate(zip(slots, seeds, strict=True)):
            env = self.envs[slot] = self.free.pop() if self.free else self.make()
            obs[i] = self._obs(env.reset(seed=seed)[0])
        return obs

    def step(self, slots: list[int], actions: list[int], auto_reset: bool):
        """(obs_tp1, next_obs, phi, terminated, truncated) of the slots, each [n, ...]."""
        n = len(slots)
        obs_tp1 = np.empty((n, *self.obs_shape), np.float32)
        next_obs = np.empty_like(obs_tp1)
        phi, terminated, truncated = [], np.zeros(n, bool), np.zeros(n, bool)
        for i, (slot, action) in enumerate(zip(slots, actions, strict=True)):
            env = self.envs[slot]
            obs, reward, terminated[i], truncated[i], _ = env.step(action)
            obs_tp1[i] = next_obs[i] = self._obs(obs)
            phi.append(reward)
            if auto_reset and (terminated[i] or truncated[i]):
                next_obs[i] = self._obs(env.reset()[0])
        return obs_tp1, next_obs, np.asarray(phi, np.float32), terminated, truncated

    def release(self, slots: list[int]) -> None:
        self.free.extend(self.envs.pop(slot) for slot in slots)


def _serve(connection, args: tuple) -> None:
    """A worker process: `_Envs(*args)`, whose methods the pool calls over `connection`."""
    envs = _Envs(*args)
    while (message := connection.recv()) is not None:
        method, call_args = message
        try:
            connection.send((True, getattr(envs, method)(*call_args)))
        except Exception as error:  # noqa: BLE001 - reported in the pool's process
            connection.send((False, f"{type(error).__name__}: {error}"))


class _Slot:
    """What the pool knows of one slot's episode (its environment lives in `_Envs`)."""

    __slots__ = ("tick", "obs", "ended", "batch")

    def __init__(self, batch: int):
        self.tick, self.obs, self.ended, self.batch = 0, None, None, batch


class _Pool:
    """The slots of one `MOGymnasium` (host side): their step counts and episode ends here,
    their environments in `workers` processes (slot s in worker s mod workers) or, with
    none, in this one."""

    def __init__(self, env: MOGymnasium):
        self.spec = env
        args = (env.env_id, env.episode_length, env.make_kwargs, env.obs_shape)
        self.local = None if env.workers else _Envs(*args)
        self.connections = []
        if env.workers:
            import multiprocessing  # spawned: the workers start no JAX backend

            context = multiprocessing.get_context("spawn")
            for _ in range(env.workers):
                ours, theirs = context.Pipe()
                context.Process(target=_serve, args=(theirs, args), daemon=True).start()
                self.connections.append(ours)
        self.slots: dict[int, _Slot] = {}
        self.batches: dict[int, list[int]] = {}
        self.live: dict[int, int] = {}  # batch -> its slots whose episodes have not ended
        self.next_slot = 0
        self.next_batch = 0
        self.lock = threading.Lock()

    def _call(self, method: str, slots: list[int], *columns: list, extra: tuple = ()) -> list:
        """`_Envs.method` over the slots, split by worker; the results of each in order:
        [(positions in `slots`, result)]."""
        if not slots:
            return []
        if self.local is not None:
            return [(list(range(len(slots))), getattr(self.local, method)(slots, *columns, *extra))]
        parts = {}
        for i, slot in enumerate(slots):
            parts.setdefault(slot % len(self.connections), []).append(i)
        for worker, positions in parts.items():
            picked = [[column[i] for i in positions] for column in (slots, *columns)]
            self.connections[worker].send((method, (*picked, *extra)))
        out = []
        for worker, positions in parts.items():
            ok, result = self.connections[worker].recv()
            if not ok:
                raise HostError(f"{PREFIX}{self.spec.env_id}: a worker failed: {result}")
            out.append((positions, result))
        return out

    def reset(self, seeds: np.ndarray):
        with self.lock:
            batch, self.next_batch = self.next_batch, self.next_batch + 1
            start, self.next_slot = self.next_slot, self.next_slot + len(seeds)
            numbers = list(range(start, start + len(seeds)))
            obs = np.empty((len(seeds), *self.spec.obs_shape), np.float32)
            for positions, part in self._call("reset", numbers, np.asarray(seeds).tolist()):
                obs[positions] = part
            for number in numbers:
                self.slots[number] = _Slot(batch)
            self.batches[batch] = numbers
            self.live[batch] = len(seeds)
            return obs, np.asarray(numbers, np.int32)

    def step(self, slots, ticks, actions, auto_reset: bool):
        size = len(slots)
        obs_tp1 = np.empty((size, *self.spec.obs_shape), np.float32)
        next_obs = np.empty_like(obs_tp1)
        phi = np.zeros((size, self.spec.num_features), np.float32)
        terminated = np.zeros(size, bool)
        truncated = np.zeros(size, bool)
        rows = zip(*(np.asarray(a).tolist() for a in (slots, ticks, actions)), strict=True)
        with self.lock:
            stepped, numbers, moves = [], [], []
            for i, (number, tick, action) in enumerate(rows):
                slot = self._slot(number, tick)
                slot.tick += 1
                if slot.ended is not None:  # ended, not reset: repeat the last step, phi = 0
                    obs_tp1[i] = next_obs[i] = slot.obs
                    terminated[i], truncated[i] = slot.ended
                else:
                    stepped.append(i)
                    numbers.append(number)
                    moves.append(action)
            for positions, part in self._call("step", numbers, moves, extra=(auto_reset,)):
                at = [stepped[p] for p in positions]
                obs_tp1[at], next_obs[at], phi[at], terminated[at], truncated[at] = part
            if not auto_reset:
                for i, number in zip(stepped, numbers, strict=True):
                    if terminated[i] or truncated[i]:
                        slot = self.slots[number]
                        slot.obs, slot.ended = obs_tp1[i], (terminated[i], truncated[i])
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
        """Returns a batch's environments for reuse once all its episodes have ended."""
        self.live[slot.batch] -= 1
        if self.live[slot.batch] == 0:
            del self.live[slot.batch]
            self._call("release", self.batches.pop(slot.batch))


_POOLS: dict[MOGymnasium, _Pool] = {}
_POOLS_LOCK = threading.Lock()


def _pool(env: MOGymnasium) -> _Pool:
    """The process's pool of `env`: equal environments share one, as jit shares their
    programs."""
    with _POOLS_LOCK:
        if env not in _POOLS:
            _POOLS[env] = _Pool(env)
        return _POOLS[env]
