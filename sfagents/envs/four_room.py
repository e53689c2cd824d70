"""Four-Room: the shapes gridworld of successor-feature transfer (Barreto et al. 2017),
as MO-Gymnasium's `four-room-v0` has it (Alegre et al. 2022), in JAX.

The authority is MO-Gymnasium 1.3.3, `mo_gymnasium/envs/four_room/four_room.py`; this
port gives the same observations, features, terminations and truncations step by step
(`tests/test_mo_gymnasium.py` checks it against that version).

The 13 x 13 grid holds walls `X`, twelve shapes of three types `1`, `2`, `3`, the start
`_` and the goal `G`. Actions 0..3 move left, up, right, down; a move off the grid or into
a wall leaves the agent where it is. Walking onto a shape not yet collected collects it:
phi is the one-hot of its type. Walking onto the goal ends the episode (terminated) with
phi = [1, 1, 1]. Every other step has phi = 0; the reward of a task w is phi . w. The
time limit is 200 steps (`truncated` on the 200th, as gymnasium's TimeLimit sets it, also
when that step terminates).

Observation: float32 [2 + K] = (row, col, collected_0, ..., collected_{K-1}), the shapes
numbered column by column (MO-Gymnasium's order), K = 12 for the default maze.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs import base

MAZE = (
    "1    2X     G",
    "      X      ",
    "      1      ",
    "             ",
    "      X      ",
    "2    3X      ",
    "XX3 XXXXX 1XX",
    "      X2    3",
    "      X      ",
    "             ",
    "      2      ",
    "      X      ",
    "_     X3    1",
)
SHAPE_TYPES = "123"
# Row a is the (d_row, d_col) of action a: left, up, right, down.
MOVES = np.array([[0, -1], [-1, 0], [0, 1], [1, 0]], np.int32)


class Layout(NamedTuple):
    """The static tables of a maze (numpy; `layout`).

    Attributes:
      wall: bool [H, W].
      shape_id: int32 [H, W]; the shape's number (column by column), -1 where none.
      shape_type: int32 [K]; each shape's type, 0..2.
      starts: int32 [n, 2]; the start cells (row, col), column by column.
      goal: int32 [2].
    """

    wall: np.ndarray
    shape_id: np.ndarray
    shape_type: np.ndarray
    starts: np.ndarray
    goal: np.ndarray


@functools.cache
def layout(maze: tuple[str, ...]) -> Layout:
    """The tables of `maze` (rows of equal length over ' ', 'X', '_', 'G', '1'..'3')."""
    allowed = "allowed rows of one length over ' X_G123', one G, at least one _ and one shape"
    if not maze or len({len(row) for row in maze}) != 1 or set("".join(maze)) - set(" X_G123"):
        base.fail("FourRoom", "maze", maze, allowed)
    grid = np.array([list(row) for row in maze])
    goals = np.argwhere(grid.T == "G")[:, ::-1]  # column by column, as (row, col)
    starts = np.argwhere(grid.T == "_")[:, ::-1]
    shapes = np.argwhere(np.isin(grid.T, list(SHAPE_TYPES)))[:, ::-1]
    if len(goals) != 1 or len(starts) == 0 or len(shapes) == 0:
        base.fail("FourRoom", "maze", maze, allowed)
    shape_id = np.full(grid.shape, -1, np.int32)
    shape_id[shapes[:, 0], shapes[:, 1]] = np.arange(len(shapes))
    shape_type = np.array([SHAPE_TYPES.index(grid[r, c]) for r, c in shapes], np.int32)
    return Layout(
        wall=grid == "X",
        shape_id=shape_id,
        shape_type=shape_type.reshape(-1),
        starts=starts.astype(np.int32),
        goal=goals[0].astype(np.int32),
    )


class State(NamedTuple):
    """Attributes: cell: int32 [2] (row, col); collected: bool [K]; t: int32 [] steps."""

    cell: jax.Array
    collected: jax.Array
    t: jax.Array


@dataclasses.dataclass(frozen=True)
class FourRoom(base.Environment):
    """Attributes: episode_length: the time limit (200); maze: the grid's rows (`MAZE`)."""

    episode_length: int = 200
    maze: tuple[str, ...] = MAZE

    num_actions = 4
    num_features = len(SHAPE_TYPES)
    step_uses_key = False
    obs_dtype = jnp.uint8  # coordinates and 0/1 flags

    def __post_init__(self):
        base.check_count("FourRoom", "episode_length", self.episode_length)
        object.__setattr__(self, "maze", tuple(self.maze))
        layout(self.maze)

    @property
    def layout(self) -> Layout:
        return layout(self.maze)

    @property
    def num_shapes(self) -> int:
        return len(self.layout.shape_type)

    @property
    def obs_shape(self) -> tuple[int]:
        return (2 + self.num_shapes,)

    @property
    def max_feature_steps(self) -> int:
        """phi is nonzero on each shape's pickup and on reaching the goal."""
        return min(self.num_shapes + 1, self.episode_length)

    def observe(self, state: State) -> jax.Array:
        return jnp.concatenate([state.cell, state.collected.astype(jnp.int32)]).astype(jnp.float32)

    def reset(self, key: jax.Array, params: base.EnvParams) -> tuple[jax.Array, State]:
        """A start cell drawn uniformly (the default maze has one), nothing collected."""
        starts = jnp.asarray(self.layout.starts)
        if len(starts) == 1:  # the default maze: no draw
            cell = starts[0]
        else:
            cell = starts[jax.random.randint(key, (), 0, len(starts))]
        state = State(
            cell=cell,
            collected=jnp.zeros((self.num_shapes,), bool),
            t=jnp.zeros((), jnp.int32),
        )
        return self.observe(state), state

    # Tabular (`envs/exact.py`): a state is numbered (row * W + col) * 2^K + collected bits.

    def enumerate_states(self) -> State:
        """Every (cell, collected) pair, walls included (never reached), t = 0: [H W 2^K]."""
        height, width = self.layout.wall.shape
        index = jnp.arange(height * width * 2**self.num_shapes)
        cell, bits = jnp.divmod(index, 2**self.num_shapes)
        collected = (bits[:, None] >> jnp.arange(self.num_shapes)) & 1
        return State(
            cell=jnp.stack(jnp.divmod(cell, width), axis=1).astype(jnp.int32),
            collected=collected.astype(bool),
            t=jnp.zeros_like(index, jnp.int32),
        )

    def start_states(self) -> State:
        starts = jnp.asarray(self.layout.starts)
        return State(
            cell=starts,
            collected=jnp.zeros((len(starts), self.num_shapes), bool),
            t=jnp.zeros((len(starts),), jnp.int32),
        )

    def state_index(self, state: State) -> jax.Array:
        width = self.layout.wall.shape[1]
        bits = jnp.sum(state.collected.astype(jnp.int32) << jnp.arange(self.num_shapes))
        return (state.cell[0] * width + state.cell[1]) * 2**self.num_shapes + bits

    def step(self, key, state: State, action, params: base.EnvParams):
        """Moves, collects, ends at the goal (module docstring); `key` is unused.

        Returns: obs float32 [2 + K]; the new `State`; `TimeStep` with reward phi . w and
        phi float32 [3].
        """
        tables = self.layout
        height, width = tables.wall.shape
        target = state.cell + jnp.asarray(MOVES)[action]
        inside = (target >= 0).all() & (target < jnp.array([height, width])).all()
        row = jnp.clip(target[0], 0, height - 1)
        col = jnp.clip(target[1], 0, width - 1)
        moved = inside & ~jnp.asarray(tables.wall)[row, col]
        cell = jnp.where(moved, target, state.cell)
        at_goal = moved & (cell == jnp.asarray(tables.goal)).all()
        shape = jnp.asarray(tables.shape_id)[cell[0], cell[1]]
        fresh = moved & (shape >= 0) & ~state.collected[jnp.maximum(shape, 0)]
        kind = jnp.asarray(tables.shape_type)[jnp.maximum(shape, 0)]
        one_hot = (jnp.arange(self.num_features) == kind) & fresh
        phi = jnp.where(at_goal, True, one_hot).astype(jnp.float32)
        collected = state.collected | (fresh & (jnp.arange(self.num_shapes) == shape))
        new_state = State(cell=cell, collected=collected, t=state.t + 1)
        out = base.TimeStep(
            reward=phi @ params.w,
            phi=phi,
            terminated=at_goal,
            truncated=new_state.t >= self.episode_length,
        )
        return self.observe(new_state), new_state, out
