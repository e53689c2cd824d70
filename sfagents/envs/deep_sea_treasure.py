"""Deep Sea Treasure: the submarine of multi-objective RL, as MO-Gymnasium's
`deep-sea-treasure-v0` has it, in JAX.

The authority is MO-Gymnasium 1.3.3,
`mo_gymnasium/envs/deep_sea_treasure/deep_sea_treasure.py`; this port gives the same
observations, reward vectors, terminations and truncations step by step
(`tests/test_mo_gymnasium.py` checks it against that version), for its three maps:
"convex" (Yang et al. 2019, the default), "concave" (Vamplew et al. 2018) and "mirrored"
(Felten et al. 2022).

The submarine starts at the top, row 0 (column 0, or 10 on the mirrored map). Actions
0..3 move up, down, left, right; a move off the map or into the sea floor (-10) leaves it
where it is. Each step has phi = [treasure, -1]: the value of the treasure it stands on
after the move (0 in open water), and a time penalty. Standing on a treasure ends the
episode (terminated). The time limit is 100 steps (`truncated`, as gymnasium's TimeLimit
sets it).

Observation: float32 [2], (row, col); with `float_state`, 0.1 * (row, col) in float32.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs import base

FLOOR = -10.0
# The treasures of each map by (row, col); every other cell of the top-right part is open
# water and every cell below a column's treasure is sea floor.
TREASURES = {
    "convex": {
        (1, 0): 0.7, (2, 1): 8.2, (3, 2): 11.5, (4, 3): 14.0, (4, 4): 15.1,
        (4, 5): 16.1, (7, 6): 19.6, (7, 7): 20.3, (9, 8): 22.4, (10, 9): 23.7,
    },
    "concave": {
        (1, 0): 1.0, (2, 1): 2.0, (3, 2): 3.0, (4, 3): 5.0, (4, 4): 8.0,
        (4, 5): 16.0, (7, 6): 24.0, (7, 7): 50.0, (9, 8): 74.0, (10, 9): 124.0,
    },
}  # fmt: skip
# Row a is the (d_row, d_col) of action a: up, down, left, right.
MOVES = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], np.int32)


def _column_map(treasures: dict) -> np.ndarray:
    """float64 [11, 11]: each column open water down to its treasure, floor below it."""
    sea = np.zeros((11, 11))
    for (row, col), value in treasures.items():
        sea[row, col] = value
        sea[row + 1 :, col] = FLOOR
    return sea


def _mirrored(concave: np.ndarray) -> np.ndarray:
    """float64 [11, 20]: the concave map's first ten columns on the right, and on the left
    its sea floor reflected, without treasures: a second, empty staircase."""
    left = np.where(concave[:, 9::-1] == FLOOR, FLOOR, 0.0)
    return np.hstack([left, concave[:, :10]])


MAPS = {name: _column_map(treasures) for name, treasures in TREASURES.items()}
MAPS["mirrored"] = _mirrored(MAPS["concave"])
STARTS = {"convex": (0, 0), "concave": (0, 0), "mirrored": (0, 10)}


class State(NamedTuple):
    """Attributes: cell: int32 [2] (row, col); t: int32 [] steps taken."""

    cell: jax.Array
    t: jax.Array


@dataclasses.dataclass(frozen=True)
class DeepSeaTreasure(base.Environment):
    """Attributes: episode_length: the time limit (100); map: "convex", "concave" or
    "mirrored"; float_state: observe 0.1 * (row, col) instead of (row, col)."""

    episode_length: int = 100
    map: str = "convex"
    float_state: bool = False

    num_actions = 4
    num_features = 2
    step_uses_key = False

    def __post_init__(self):
        base.check_count("DeepSeaTreasure", "episode_length", self.episode_length)
        if self.map not in MAPS:
            base.fail("DeepSeaTreasure", "map", self.map, f"allowed {sorted(MAPS)}")
        if not isinstance(self.float_state, bool):
            base.fail("DeepSeaTreasure", "float_state", self.float_state, "must be true or false")

    obs_shape = (2,)

    @property
    def obs_dtype(self):
        return jnp.float32 if self.float_state else jnp.uint8

    @property
    def sea(self) -> np.ndarray:
        """float64 [H, W]: 0 open water, a treasure's value, or -10 the floor."""
        return MAPS[self.map]

    @property
    def max_feature_steps(self) -> int:
        return self.episode_length  # the time penalty makes every phi nonzero

    def observe(self, state: State) -> jax.Array:
        cell = state.cell.astype(jnp.float32)
        return cell * 0.1 if self.float_state else cell

    def reset(self, key: jax.Array, params: base.EnvParams) -> tuple[jax.Array, State]:
        state = State(cell=jnp.asarray(STARTS[self.map], jnp.int32), t=jnp.zeros((), jnp.int32))
        return self.observe(state), state

    # Tabular (`envs/exact.py`): a state is numbered row * W + col.

    def enumerate_states(self) -> State:
        """Every cell, the floor included (never reached), t = 0: [H W]."""
        height, width = self.sea.shape
        index = jnp.arange(height * width)
        cell = jnp.stack(jnp.divmod(index, width), axis=1).astype(jnp.int32)
        return State(cell=cell, t=jnp.zeros_like(index, jnp.int32))

    def start_states(self) -> State:
        return State(cell=jnp.asarray([STARTS[self.map]], jnp.int32), t=jnp.zeros((1,), jnp.int32))

    def state_index(self, state: State) -> jax.Array:
        return state.cell[0] * self.sea.shape[1] + state.cell[1]

    def step(self, key, state: State, action, params: base.EnvParams):
        """Moves unless off the map or into the floor; a treasure ends the episode.

        Returns: obs float32 [2]; the new `State`; `TimeStep` with phi = [treasure, -1]
        float32 [2] and reward phi . w. `key` is unused.
        """
        sea = jnp.asarray(self.sea, jnp.float32)
        height, width = self.sea.shape
        target = state.cell + jnp.asarray(MOVES)[action]
        inside = (target >= 0).all() & (target < jnp.array([height, width])).all()
        row = jnp.clip(target[0], 0, height - 1)
        col = jnp.clip(target[1], 0, width - 1)
        cell = jnp.where(inside & (sea[row, col] != FLOOR), target, state.cell)
        value = sea[cell[0], cell[1]]
        terminated = (value != 0) & (value != FLOOR)
        phi = jnp.stack([jnp.where(terminated, value, 0.0), jnp.float32(-1.0)])
        new_state = State(cell=cell, t=state.t + 1)
        out = base.TimeStep(
            reward=phi @ params.w,
            phi=phi,
            terminated=terminated,
            truncated=new_state.t >= self.episode_length,
        )
        return self.observe(new_state), new_state, out

    def pareto_front(self, gamma: float = 1.0) -> np.ndarray:
        """float64 [n, 2]: the (discounted) returns of the shortest path to each treasure
        that no other treasure dominates, in order of treasure value.

        A path of n steps to a treasure of value v returns (gamma^(n-1) v,
        -(1 + gamma + ... + gamma^(n-1))); the distances come from a breadth-first search
        of the map, not from a table.
        """
        steps = _distances(self.sea, STARTS[self.map])
        found = sorted((value, steps[cell]) for cell, value in _treasures(self.sea).items())
        dominated = lambda v, n: any(  # noqa: E731
            v2 >= v and n2 <= n and (v2, n2) != (v, n) for v2, n2 in found
        )
        front = [(v, n) for v, n in found if not dominated(v, n)]
        discounted = [(v * gamma ** (n - 1), -sum(gamma**i for i in range(n))) for v, n in front]
        return np.array(discounted)


def _treasures(sea: np.ndarray) -> dict:
    return {(int(r), int(c)): float(sea[r, c]) for r, c in np.argwhere((sea != 0) & (sea != FLOOR))}


def _distances(sea: np.ndarray, start: tuple[int, int]) -> dict:
    """Steps from `start` to each cell reachable without passing through a treasure."""
    steps = {start: 0}
    queue = collections.deque([start])
    while queue:
        cell = queue.popleft()
        if sea[cell] not in (0.0, FLOOR):
            continue  # the episode ends on a treasure
        for d_row, d_col in MOVES:
            nxt = (cell[0] + int(d_row), cell[1] + int(d_col))
            inside = 0 <= nxt[0] < sea.shape[0] and 0 <= nxt[1] < sea.shape[1]
            if inside and sea[nxt] != FLOOR and nxt not in steps:
                steps[nxt] = steps[cell] + 1
                queue.append(nxt)
    return steps
