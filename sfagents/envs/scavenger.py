"""Scavenger: the paper's gridworld with two kinds of object (protocol section 1, paper Fig. 4).

The walkable room is 10 x 10, stored as an 11 x 11 arena whose row x = 0 and
column y = 0 are walls. Coordinates wrap modulo 11, so the wall cross closes
the room. Ten objects of random type lie on free cells; walking onto one
collects it. The features phi(s, a, s') are the one-hot of the type collected
on this step (or zeros), and the linear task w has reward phi . w exactly
(paper Exp. 6).

`Scavenger` implements the environment protocol (`envs/base.py`): a frozen, hashable
dataclass of static settings whose `reset` and `step` are pure functions of explicit
arguments (they jit and vmap), with the task vector w as data in `base.EnvParams`. There
is no auto-reset in `step`: `envs/wrappers.py` adds it.

State encoding: `grid[x, y]` is 0 for an empty cell and 1 + k for an object of
type k; walls are the constant mask `WALL`, never stored in `grid`.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs import base
from sfagents.types import Inputs

ARENA = 11
NUM_ACTIONS = 4
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
# Row a is the (dx, dy) of action a.
MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]], np.int32)
# [11, 11] bool: the wall cross, row x = 0 and column y = 0.
WALL = np.zeros((ARENA, ARENA), bool)
WALL[0, :] = True
WALL[:, 0] = True
# [100] int32: flat indices (x * 11 + y) of the walkable cells.
FREE_CELLS = np.flatnonzero(~WALL.ravel()).astype(np.int32)

TASKS = ("linear", "more_abundant")


def _fail(field: str, value, allowed: str) -> None:
    raise ValueError(f"Scavenger.{field}={value!r} is invalid: {allowed}")


@dataclasses.dataclass(frozen=True)
class Scavenger(base.Environment):
    """Static settings of one Scavenger environment (the params hold the task vector w).

    Attributes:
      episode_length: steps before truncation (50 for tasks and evaluation,
        40 for SF pretraining, 100 for feature-learning data).
      num_objects: objects on the grid (10).
      num_types: object types, the feature dimension D (2).
      respawn: False is the reference protocol (no new objects); True is the
        paper's text: each pickup spawns an object of uniform type on a
        uniform cell holding neither the agent nor an object.
      task: "linear" (r = phi . w, w from the params) or "more_abundant" (+1 for
        collecting a type whose count before the pickup is >= every other type's, else -1).
    """

    episode_length: int = 50
    num_objects: int = 10
    num_types: int = 2
    respawn: bool = False
    task: str = "linear"

    num_actions = NUM_ACTIONS
    fixed_horizon = True  # nothing terminates; every episode lasts episode_length steps
    obs_dtype = jnp.uint8  # the images are 0/1

    def __post_init__(self):
        for field in ("episode_length", "num_objects", "num_types"):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                _fail(field, value, "must be an int")
        if self.episode_length <= 0:
            _fail("episode_length", self.episode_length, "must be a positive int")
        if self.num_types <= 0:
            _fail("num_types", self.num_types, "must be a positive int")
        free = len(FREE_CELLS) - 1  # one cell is the agent's
        if not 0 <= self.num_objects <= free:
            _fail(
                "num_objects", self.num_objects, f"allowed 0..{free} (free cells minus the agent)"
            )
        if self.num_types + 2 > 127:
            _fail("num_types", self.num_types, "allowed 1..125")
        if self.task not in TASKS:
            _fail("task", self.task, f"allowed {list(TASKS)}")
        if not isinstance(self.respawn, bool | np.bool_):
            _fail("respawn", self.respawn, "must be a bool")
        object.__setattr__(self, "respawn", bool(self.respawn))

    @property
    def step_uses_key(self) -> bool:
        return self.respawn  # only a respawn draws

    @property
    def num_features(self) -> int:
        return self.num_types

    @property
    def max_feature_steps(self) -> int:
        """Without respawns an episode collects at most its `num_objects` objects."""
        return self.episode_length if self.respawn else min(self.num_objects, self.episode_length)

    @property
    def num_channels(self) -> int:
        """Observation channels: one per type, then agent, then wall."""
        return self.num_types + 2

    @property
    def obs_shape(self) -> tuple[int, int, int]:
        return (ARENA, ARENA, self.num_channels)

    def default_params(self) -> base.EnvParams:
        """w3 = [1, -1] of the paper for two types, else ones [D]."""
        w = (1.0, -1.0) if self.num_types == 2 else (1.0,) * self.num_types
        return base.EnvParams(w=jnp.asarray(w, jnp.float32))

    def inputs(self) -> Inputs:
        """The entries some observation makes nonzero (`nonzero_part`)."""
        return Inputs(self.obs_shape, nonzero_part)

    def reset(self, key: jax.Array, params: base.EnvParams) -> tuple[jax.Array, State]:
        return reset(key, self)

    def observe(self, state: State) -> jax.Array:
        """The observation of `state` (`observe`)."""
        return observe(state, self)

    def step(self, key, state, action, params):
        return step(key, state, action, self, params)


class State(NamedTuple):
    """One environment's state (add leading axes for batches).

    Attributes:
      grid: int8 [11, 11]; 0 empty, 1 + k an object of type k.
      agent: int32 [2]; the agent's (x, y), each in 1..10.
      counts: int32 [D]; objects of each type on the grid.
      t: int32 []; steps taken in this episode.
    """

    grid: jax.Array
    agent: jax.Array
    counts: jax.Array
    t: jax.Array


def largest(x: jax.Array, k: int) -> jax.Array:
    """Indices of the k largest entries of x [n], largest first, ties to the lower index:
    int32 [k], what `lax.top_k` gives, bit for bit.

    Computed from ranks (rank_i = #{j : x_j > x_i, or x_j = x_i and j < i}) by n x n
    comparisons: elementwise work, which the SPMD partitioner splits over sharded seeds.
    It cannot split `lax.top_k`. For that, at every reset, each device gathered every
    seed's draws, so the devices (or the processes of a `jax.distributed` sweep) waited
    for each other and each did all the seeds' top-k.

    For 50 environments the comparisons cost about as much as `lax.top_k` over twice as
    many, which is what each of two devices did, and about a third of a stable sort.
    """
    i = jnp.arange(x.shape[0])
    before = (x[None, :] > x[:, None]) | ((x[None, :] == x[:, None]) & (i[None, :] < i[:, None]))
    rank = jnp.sum(before, axis=1)
    return jnp.sum(jnp.where(rank[None, :] == jnp.arange(k)[:, None], i[None, :], 0), axis=1)


def reset(key: jax.Array, env: Scavenger) -> tuple[jax.Array, State]:
    """A fresh episode: objects placed one by one on uniform free cells, then the agent.

    Drawing `num_objects + 1` distinct cells in random order (the cells of the
    largest iid uniforms over the 100 walkable cells) is the same distribution as placing
    them one at a time uniformly among the cells still free. Types are iid
    uniform over `num_types`, so with two types the counts are Binomial(10, 1/2).

    Returns:
      obs: float32 [11, 11, D + 2]; state: `State`.
    """
    key_cells, key_types = jax.random.split(key)
    n = env.num_objects
    order = largest(jax.random.uniform(key_cells, (FREE_CELLS.size,)), n + 1)
    cells = jnp.asarray(FREE_CELLS)[order]
    types = jax.random.randint(key_types, (n,), 0, env.num_types)
    grid = jnp.zeros(ARENA * ARENA, jnp.int8).at[cells[:n]].set((types + 1).astype(jnp.int8))
    agent = jnp.stack([cells[n] // ARENA, cells[n] % ARENA]).astype(jnp.int32)
    counts = jnp.sum(types[:, None] == jnp.arange(env.num_types), axis=0, dtype=jnp.int32)
    state = State(
        grid=grid.reshape(ARENA, ARENA), agent=agent, counts=counts, t=jnp.zeros((), jnp.int32)
    )
    return observe(state, env), state


def reward(phi: jax.Array, counts: jax.Array, env: Scavenger, w: jax.Array) -> jax.Array:
    """The task's reward for features `phi` [D] given the type `counts` [D] before the pickup.

    linear: phi . w (paper Exp. 6), w [D] from the params. more_abundant: +1 if the
    collected type's count is >= every other type's count (ties give +1), -1 otherwise,
    0 when nothing is collected (paper Fig. 7's task; w is not used).
    """
    if env.task == "linear":
        return jnp.dot(phi, w)
    others = jnp.where(jnp.eye(env.num_types, dtype=bool), -1, counts[None, :]).max(axis=1)
    sign = jnp.where(counts >= others, 1.0, -1.0)
    return jnp.dot(phi, sign)


def step(
    key: jax.Array, state: State, action: jax.Array, env: Scavenger, params: base.EnvParams
) -> tuple[jax.Array, State, base.TimeStep]:
    """Moves the agent, collects what it lands on, and (optionally) respawns.

    Args:
      key: PRNG key, used only when `env.respawn`.
      state: `State` before the action.
      action: int []; 0 UP (y+1), 1 DOWN (y-1), 2 LEFT (x-1), 3 RIGHT (x+1).
      env: the static settings. params: the task vector w [D].

    Returns:
      obs: float32 [11, 11, D + 2] after the step; state: the new `State`; the
      `TimeStep`: reward float32 []; phi float32 [D], one-hot of the collected type or
      zeros; never terminated; truncated on the episode's last step.
    """
    target = (state.agent + jnp.asarray(MOVES)[action]) % ARENA
    blocked = jnp.asarray(WALL)[target[0], target[1]]
    agent = jnp.where(blocked, state.agent, target)
    flat = agent[0] * ARENA + agent[1]
    grid = state.grid.reshape(-1)
    kind = grid[flat].astype(jnp.int32) - 1  # -1 when the cell is empty
    phi = (jnp.arange(env.num_types) == kind).astype(jnp.float32)
    r = reward(phi, state.counts, env, params.w)
    grid = grid.at[flat].set(0)
    counts = state.counts - phi.astype(jnp.int32)
    if env.respawn:
        grid, counts = _respawn(key, grid, counts, flat, kind >= 0, env)
    t = state.t + 1
    new_state = State(grid=grid.reshape(ARENA, ARENA), agent=agent, counts=counts, t=t)
    out = base.TimeStep(
        reward=r, phi=phi, terminated=jnp.zeros((), bool), truncated=t >= env.episode_length
    )
    return observe(new_state, env), new_state, out


def _respawn(key, grid, counts, agent_flat, collected, env):
    """Adds one object of uniform type on a uniform cell free of walls, objects and the agent."""
    key_cell, key_type = jax.random.split(key)
    free = (grid == 0) & ~jnp.asarray(WALL.ravel())
    free = free & (jnp.arange(grid.size) != agent_flat)
    scores = jnp.where(free, jax.random.uniform(key_cell, grid.shape), -1.0)
    cell = jnp.argmax(scores)
    kind = jax.random.randint(key_type, (), 0, env.num_types)
    grid = jnp.where(collected, grid.at[cell].set((kind + 1).astype(jnp.int8)), grid)
    counts = counts + (collected & (jnp.arange(env.num_types) == kind)).astype(jnp.int32)
    return grid, counts


def observe(state: State, env: Scavenger) -> jax.Array:
    """The egocentric image: float32 [11, 11, D + 2], channels [type 0..D-1, agent, wall].

    Every position p is drawn at (p - agent) mod 11, so the agent is always at
    [0, 0] and the wall cross, which moves, carries the absolute position.
    """
    # The grid with walls as an extra code, tiled 2 x 2 so that the rolled view is one
    # contiguous 11 x 11 window starting at the agent (cheaper than a 2-D gather under vmap).
    codes = jnp.where(jnp.asarray(WALL), env.num_types + 2, state.grid.astype(jnp.int32))
    tiled = jnp.tile(codes, (2, 2))
    rolled = jax.lax.dynamic_slice(tiled, (state.agent[0], state.agent[1]), (ARENA, ARENA))
    channel_code = np.arange(1, env.num_channels + 1)  # types 1..D, agent D+1, wall D+2
    obs = (rolled[..., None] == channel_code).astype(jnp.float32)
    agent_plane = np.zeros((ARENA, ARENA, env.num_channels), np.float32)
    agent_plane[0, 0, env.num_types] = 1.0
    return obs + agent_plane


def nonzero_part(obs: jax.Array) -> jax.Array:
    """obs [..., 11, 11, C] -> [..., 1 + 120 * (C - 1)]: the entries that are not 0 in every
    state, in the flattened image's order (361 of 484 for C = 4), cut out with slices.

    The agent is always drawn at [0, 0], and no object or wall is ever there (a pickup removes
    the object, and a respawn never lands on the agent). So the agent channel is 1 at [0, 0]
    and 0 elsewhere, and the other channels are 0 at [0, 0]; what is left is the agent's 1
    at [0, 0] and every other channel at the 120 other cells.
    """
    num_channels = obs.shape[-1]
    agent = num_channels - 2
    cells = obs.reshape(*obs.shape[:-3], ARENA * ARENA, num_channels)
    rest = jnp.concatenate([cells[..., 1:, :agent], cells[..., 1:, agent + 1 :]], axis=-1)
    return jnp.concatenate(
        [cells[..., 0, agent : agent + 1], rest.reshape(*rest.shape[:-2], -1)], axis=-1
    )


# RGB colours of the rendering: empty floor, wall, agent, then one per object type.
_FLOOR, _WALL_RGB, _AGENT = (235, 235, 235), (60, 60, 60), (40, 110, 220)
_TYPE_RGB = ((220, 60, 50), (40, 160, 70), (230, 170, 30), (150, 60, 180))


def render(state: State, cell_px: int = 12) -> np.ndarray:
    """A top-down picture of one (unbatched) state: uint8 [11 * cell_px, 11 * cell_px, 3].

    Drawn in absolute coordinates with x along the image's columns and y
    growing upwards, so UP moves the agent up the picture.
    """
    grid = np.asarray(state.grid)
    agent = np.asarray(state.agent)
    image = np.empty((ARENA, ARENA, 3), np.uint8)
    image[:] = _FLOOR
    image[WALL] = _WALL_RGB
    for k in range(int(grid.max(initial=0))):
        image[grid == k + 1] = _TYPE_RGB[k % len(_TYPE_RGB)]
    image[agent[0], agent[1]] = _AGENT
    # [x, y] -> [row, col] with y up: transpose, then flip rows.
    image = image.transpose(1, 0, 2)[::-1]
    return np.repeat(np.repeat(image, cell_px, axis=0), cell_px, axis=1)
