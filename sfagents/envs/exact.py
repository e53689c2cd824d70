"""Exact optimal values of tabular environments: finite-horizon value iteration over the
full state, for any task vector w.

An environment is tabular when it lists its states (`enumerate_states() -> State` with a
leading axis [S], every episode clock at 0) and the states `reset` draws uniformly from
(`start_states()`, the same with [n]), numbers any state (`state_index(state) -> int32
[]`), and its `step` is deterministic (`step_uses_key` False). `tabulate` reads the
transition table off the environment's own `step`, so the solver and the environment
cannot disagree about the rules. Four-Room, Deep Sea Treasure and Fruit Tree are tabular.

The time limit makes the optimal policy depend on the steps left, h. With V_0 = 0 and
psi_0 = 0,

    Q_h(s, a)   = phi(s, a) . w + gamma (1 - term(s, a)) V_{h-1}(s'(s, a))
    V_h(s)      = max_a Q_h(s, a)
    psi_h(s)    = phi(s, a*) + gamma (1 - term(s, a*)) psi_{h-1}(s'(s, a*)),  a* = argmax_a Q_h

so V_H(s0) is the optimal discounted return of an episode of H = `episode_length` steps
and psi_H(s0) the successor features of that optimal policy (V = psi . w), ties going to
the lowest action.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs.base import Environment


class Table(NamedTuple):
    """The deterministic transitions of a tabular environment.

    Attributes:
      next_index: int32 [S, A]; the state after action a in state s.
      phi: float32 [S, A, D]; the transition's features.
      terminated: bool [S, A]; the transition ends the episode.
      starts: int32 [n]; the states `reset` draws from, uniformly.
    """

    next_index: jax.Array
    phi: jax.Array
    terminated: jax.Array
    starts: jax.Array


class Solution(NamedTuple):
    """Attributes: value: float32 [S], V_H; psi: float32 [S, D], psi_H; q: float32 [S, A],
    Q_H (module docstring)."""

    value: jax.Array
    psi: jax.Array
    q: jax.Array


NEEDED = ("enumerate_states", "start_states", "state_index")


def is_tabular(env: Environment) -> bool:
    """Whether the solver can solve `env` (module docstring)."""
    return all(hasattr(env, a) for a in NEEDED) and not env.step_uses_key


def _check_tabular(env: Environment) -> None:
    if not is_tabular(env):
        raise ValueError(
            f"env={type(env).__name__} is not tabular: the exact solver needs "
            f"{', '.join(NEEDED)} and a deterministic step (step_uses_key False)"
        )


def tabulate(env: Environment) -> Table:
    """The transition table of `env`, from its own `step` on every state and action."""
    _check_tabular(env)
    params = env.default_params()
    key = jax.random.key(0)
    states = env.enumerate_states()
    actions = jnp.arange(env.num_actions)

    def one(state, action):
        _, next_state, ts = env.step(key, state, action, params)
        return env.state_index(next_state), ts.phi, ts.terminated

    per_action = jax.vmap(one, in_axes=(None, 0))
    next_index, phi, terminated = jax.jit(jax.vmap(per_action, in_axes=(0, None)))(states, actions)
    starts = jax.jit(jax.vmap(env.state_index))(env.start_states())
    return Table(next_index, phi, terminated, starts)


@jax.jit
def _solve(table: Table, w: jax.Array, gamma: jax.Array, horizon: jax.Array) -> Solution:
    reward = table.phi @ w  # [S, A]
    keep = gamma * (1.0 - table.terminated.astype(jnp.float32))  # [S, A]
    num_states, num_actions = reward.shape

    def backup(_, carry):
        value, psi, _ = carry
        q = reward + keep * value[table.next_index]
        best = jnp.argmax(q, axis=1)
        rows = jnp.arange(num_states)
        nxt = table.next_index[rows, best]
        psi = table.phi[rows, best] + keep[rows, best, None] * psi[nxt]
        return q[rows, best], psi, q

    zeros = (
        jnp.zeros((num_states,), jnp.float32),
        jnp.zeros((num_states, w.shape[0]), jnp.float32),
        jnp.zeros((num_states, num_actions), jnp.float32),
    )
    # the horizon is traced: one program serves every time limit
    return Solution(*jax.lax.fori_loop(0, horizon, backup, zeros))


def solve(table: Table, w, gamma: float, horizon: int) -> Solution:
    """V_H, psi_H and Q_H over all states for task w [D], discount `gamma`, H = `horizon`."""
    return _solve(table, jnp.asarray(w, jnp.float32), jnp.float32(gamma), jnp.int32(horizon))


@jax.jit
def _values(table: Table, ws: jax.Array, gamma: jax.Array, horizon: jax.Array) -> jax.Array:
    """V_H of K tasks at once, values only: ws [K, D] -> [S, K]."""
    reward = jnp.einsum("sad,kd->sak", table.phi, ws)  # [S, A, K]
    keep = (gamma * (1.0 - table.terminated.astype(jnp.float32)))[..., None]  # [S, A, 1]

    def backup(_, value):
        return jnp.max(reward + keep * value[table.next_index], axis=1)

    zeros = jnp.zeros((reward.shape[0], ws.shape[0]), jnp.float32)
    return jax.lax.fori_loop(0, horizon, backup, zeros)


def optimal_returns(env: Environment, ws, gamma: float, table: Table | None = None) -> np.ndarray:
    """The optimal expected discounted return of each task of ws [K, D] from `env`'s reset
    (the mean over its start states), over an episode of `env.episode_length` steps: [K].
    The tasks share one pass over the states per backup."""
    table = tabulate(env) if table is None else table
    ws = jnp.asarray(ws, jnp.float32).reshape(-1, table.phi.shape[-1])
    value = _values(table, ws, jnp.float32(gamma), jnp.int32(env.episode_length))
    return np.asarray(jnp.mean(value[table.starts], axis=0))


def optimal_return(env: Environment, w, gamma: float, table: Table | None = None) -> float:
    """`optimal_returns` of one task w [D]."""
    return float(optimal_returns(env, [w], gamma, table)[0])
