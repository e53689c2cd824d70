"""Scavenger's rules from protocol section 1 in plain numpy, for the tests to check against.

Shared by the environment and wrapper tests; nothing here imports the rules
from the code under test except the `State` container.
"""

import jax.numpy as jnp
import numpy as np

from sfagents.envs import scavenger

ARENA = 11
# The wall cross written from the spec: row x = 0 and column y = 0.
SPEC_WALL = np.zeros((ARENA, ARENA), bool)
SPEC_WALL[0, :] = True
SPEC_WALL[:, 0] = True
# (dx, dy) of actions 0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, from the spec.
SPEC_MOVES = {0: (0, 1), 1: (0, -1), 2: (-1, 0), 3: (1, 0)}
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def nonzero_inputs(num_channels: int) -> np.ndarray:
    """Flat indices into the flattened observation [11 * 11 * C] of the entries that some
    state sets, from the spec: all but the agent channel away from [0, 0] (the agent is
    always drawn there) and the other channels at [0, 0] (nothing else is ever under it)."""
    index = np.arange(ARENA * ARENA * num_channels).reshape(ARENA, ARENA, num_channels)
    agent = num_channels - 2  # channels [types..., agent, wall]
    keep = np.ones(index.shape, bool)
    keep[..., agent] = False
    keep[0, 0, :] = False
    keep[0, 0, agent] = True
    return index[keep]


# --------------------------------------------------------------------------
# Helpers: hand-built states and numpy references written from the spec.
# --------------------------------------------------------------------------


def make_state(agent, objects=(), t=0, num_types=2) -> scavenger.State:
    """Builds a `State` by hand.

    Args:
      agent: (x, y) of the agent.
      objects: iterable of ((x, y), type) pairs.
      t: steps already taken.
      num_types: D, the length of `counts`.

    Returns:
      A `State` whose counts are the per-type counts of the objects.
    """
    grid = np.zeros((ARENA, ARENA), np.int8)
    counts = np.zeros(num_types, np.int32)
    for (x, y), kind in objects:
        assert grid[x, y] == 0 and not SPEC_WALL[x, y], "bad fixture"
        grid[x, y] = kind + 1
        counts[kind] += 1
    assert tuple(agent) not in {cell for cell, _ in objects}, "bad fixture"
    return scavenger.State(
        grid=jnp.asarray(grid, jnp.int8),
        agent=jnp.asarray(agent, jnp.int32),
        counts=jnp.asarray(counts, jnp.int32),
        t=jnp.asarray(t, jnp.int32),
    )


def reference_obs(grid, agent, num_types=2) -> np.ndarray:
    """The spec's egocentric image: what is at p is drawn at (p - agent) mod 11.

    Args:
      grid: int [11, 11]; 0 empty, 1 + k an object of type k.
      agent: (x, y).
      num_types: D.

    Returns:
      float32 [11, 11, D + 2], channels [type 0..D-1, agent, wall].
    """
    grid = np.asarray(grid)
    ax, ay = (int(v) for v in np.asarray(agent))
    absolute = np.zeros((ARENA, ARENA, num_types + 2), np.float32)
    for kind in range(num_types):
        absolute[..., kind] = grid == kind + 1
    absolute[ax, ay, num_types] = 1.0
    absolute[..., num_types + 1] = SPEC_WALL
    xs, ys = np.meshgrid(np.arange(ARENA), np.arange(ARENA), indexing="ij")
    obs = np.zeros_like(absolute)
    obs[(xs - ax) % ARENA, (ys - ay) % ARENA] = absolute[xs, ys]
    return obs


def reference_move(agent, action) -> tuple[int, int]:
    """The spec's movement rule: wrap modulo 11, a move into a wall stays put."""
    dx, dy = SPEC_MOVES[int(action)]
    x, y = (int(agent[0]) + dx) % ARENA, (int(agent[1]) + dy) % ARENA
    if SPEC_WALL[x, y]:
        return int(agent[0]), int(agent[1])
    return x, y
