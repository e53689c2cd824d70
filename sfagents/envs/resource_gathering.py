"""Resource Gathering: fetch gold and a gem past two enemies and bring them home (Barrett
and Narayanan 2008), as MO-Gymnasium's `resource-gathering-v0` has it, in JAX.

The authority is MO-Gymnasium 1.3.3,
`mo_gymnasium/envs/resource_gathering/resource_gathering.py`; this port gives the same
observations, reward vectors, terminations and truncations step by step given the same
attack outcomes, and its attacks come as often as MO-Gymnasium's
(`tests/test_resource_gathering.py` checks both against that version).

The 5 x 5 map (`MAP`, rows top to bottom) has home `H` at (4, 2), where every episode
starts, the gold `G` at (0, 2), the gem `D` at (1, 4) and enemies `E` at (1, 2) and
(0, 3). Actions 0..3 move up, down, left, right; a move off the map leaves the agent where
it is. Where the agent stands after the move decides the step:

  gold or gem   it is carried from now on (stepping there again changes nothing);
  an enemy      with probability `attack_probability` (0.1) the enemy kills it: the
                episode ends (terminated) with phi = [-1, 0, 0]; otherwise nothing happens.
                Standing still on an enemy (a move off the map) risks another attack;
  home          the episode ends (terminated) with phi = [0, gold, gem], what it carries,
                also with nothing (a move down at home, off the map, ends the episode
                at once with phi = 0).

Every other step has phi = 0; the reward of a task w is phi . w. The time limit is 100
steps (MO-Gymnasium's registration; `truncated` on the 100th, as gymnasium's TimeLimit
sets it, also when that step terminates).

Observation: float32 [4] = (row, col, carries gold, carries gem), integers 0..4
(MO-Gymnasium's int32 vector, in float32).

Differences from MO-Gymnasium: the observation's dtype; a draw at every step rather than
on enemy cells only (the attacks are the same: below); `attack_probability` a field (0.1,
MO-Gymnasium's constant, by default); no rendering.

The randomness: each step draws `draws(key)`, one uniform number u in [0, 1), whether or
not the agent ends on an enemy; an enemy attacks when u < attack_probability. MO-Gymnasium
draws `np_random.random()` only on enemy cells, so a test that hands it u of each step
where it draws gets the same attacks (as float64 numbers: no float32 lies between 0.1 and
its float32 rounding, so the float32 comparison here decides as MO-Gymnasium's does).
`step_given` takes u directly: u = 0 is the attack on an enemy cell and u = 1 its absence,
the two outcomes of a transition.

Known front: MO-Gymnasium's `pareto_front(gamma)` is the non-dominated part of six paths'
expected returns, and lacks a seventh: both resources by the 18-step path that meets no
enemy, return (0, gamma^17, gamma^17), which none of the six dominates. At gamma = 0.99 it
dominates the list's one point that risks a death, at gamma = 1 every point of the list,
and the exact values of the tests need it in the convex coverage set there (at gamma 0.9
the six suffice).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs import base

MAP = (
    "  GE ",
    "  E D",
    "     ",
    "     ",
    "  H  ",
)
# Row a is the (d_row, d_col) of action a: up, down, left, right.
MOVES = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], np.int32)
SIZE = len(MAP)


def _cells(kind: str) -> np.ndarray:
    """int32 [n, 2]: the (row, col) of each cell of `MAP` marked `kind`, row by row."""
    return np.array(
        [(r, c) for r, row in enumerate(MAP) for c, x in enumerate(row) if x == kind], np.int32
    )


(HOME,), (GOLD,), (GEM,) = _cells("H"), _cells("G"), _cells("D")
ENEMIES = _cells("E")


class State(NamedTuple):
    """Attributes: cell: int32 [2] (row, col); gold, gem: bool [] carried; t: int32 []
    steps taken."""

    cell: jax.Array
    gold: jax.Array
    gem: jax.Array
    t: jax.Array


@dataclasses.dataclass(frozen=True)
class ResourceGathering(base.Environment):
    """Attributes: episode_length: the time limit (100); attack_probability: the chance that
    an enemy kills the agent on each step it ends on the enemy's cell (0.1)."""

    episode_length: int = 100
    attack_probability: float = 0.1

    num_actions = 4
    num_features = 3
    obs_shape = (4,)
    obs_dtype = jnp.uint8  # coordinates 0..4 and 0/1 flags
    step_uses_key = True  # the attacks
    max_feature_steps = 1  # phi is nonzero only on the step that ends the episode

    def __post_init__(self):
        base.check_count("ResourceGathering", "episode_length", self.episode_length)
        p = self.attack_probability
        if isinstance(p, bool) or not isinstance(p, int | float | np.floating) or not 0 <= p <= 1:
            base.fail("ResourceGathering", "attack_probability", p, "must be a number in [0, 1]")
        object.__setattr__(self, "attack_probability", float(p))

    def observe(self, state: State) -> jax.Array:
        flags = jnp.stack([state.gold, state.gem]).astype(jnp.int32)
        return jnp.concatenate([state.cell, flags]).astype(jnp.float32)

    def reset(self, key: jax.Array, params: base.EnvParams) -> tuple[jax.Array, State]:
        """At home, carrying nothing; `key` is unused."""
        state = State(
            cell=jnp.asarray(HOME, jnp.int32),
            gold=jnp.zeros((), bool),
            gem=jnp.zeros((), bool),
            t=jnp.zeros((), jnp.int32),
        )
        return self.observe(state), state

    def draws(self, key: jax.Array) -> jax.Array:
        """float32 []: the uniform number u in [0, 1) of one step (module docstring)."""
        return jax.random.uniform(key, (), jnp.float32)

    def step(self, key, state: State, action, params: base.EnvParams):
        """One move (module docstring), its attack decided by `draws(key)`.

        Returns: obs float32 [4]; the new `State`; `TimeStep` with phi = (killed, gold home,
        gem home) float32 [3] and reward phi . w.
        """
        return self.step_given(self.draws(key), state, action, params)

    def step_given(self, u, state: State, action, params: base.EnvParams):
        """`step` with the uniform number u (float32 []) given instead of drawn."""
        target = state.cell + jnp.asarray(MOVES)[action]
        inside = ((target >= 0) & (target < SIZE)).all()
        cell = jnp.where(inside, target, state.cell)
        at = lambda where: (cell == jnp.asarray(where, jnp.int32)).all(axis=-1)  # noqa: E731
        gold = state.gold | at(GOLD)
        gem = state.gem | at(GEM)
        home = at(HOME)
        killed = at(ENEMIES).any() & (u < self.attack_probability)
        phi = jnp.stack(
            [
                jnp.where(killed, -1.0, 0.0),
                (home & gold).astype(jnp.float32),
                (home & gem).astype(jnp.float32),
            ]
        )
        new_state = State(cell=cell, gold=gold, gem=gem, t=state.t + 1)
        out = base.TimeStep(
            reward=phi @ params.w,
            phi=phi,
            terminated=home | killed,
            truncated=new_state.t >= self.episode_length,
        )
        return self.observe(new_state), new_state, out

    # The listing of `envs/exact.py`: a state is numbered (row * 5 + col) * 4 + 2 gold + gem.
    # The environment is not tabular in exact.py's sense (the attack is random); with
    # `step_given` at u = 0 and u = 1 it gives both outcomes of every transition.

    def enumerate_states(self) -> State:
        """Every (cell, gold, gem), t = 0: [100]."""
        index = jnp.arange(SIZE * SIZE * 4)
        cell, bits = jnp.divmod(index, 4)
        return State(
            cell=jnp.stack(jnp.divmod(cell, SIZE), axis=1).astype(jnp.int32),
            gold=(bits >> 1).astype(bool),
            gem=(bits & 1).astype(bool),
            t=jnp.zeros_like(index, jnp.int32),
        )

    def start_states(self) -> State:
        return jax.tree.map(lambda x: x[None], self.reset(jax.random.key(0), None)[1])

    def state_index(self, state: State) -> jax.Array:
        cell = state.cell[0] * SIZE + state.cell[1]
        return cell * 4 + 2 * state.gold.astype(jnp.int32) + state.gem.astype(jnp.int32)
