"""Successor-feature TD targets and losses, per example (callers vmap them).

The SFs of a policy satisfy a Bellman equation with the features as rewards
(paper Exp. 6 and the text after it):
  psi^pi(s, a) = E[phi(s, a, s') + gamma * psi^pi(s', pi(s'))].
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def sf_td_error(
    psi_tm1: jax.Array, a_tm1: jax.Array, phi_t: jax.Array, psi_t: jax.Array, a_t: jax.Array, gamma
) -> jax.Array:
    """delta = phi_t + gamma * psi_t[a_t] - psi_tm1[a_tm1], with the target under stop-gradient.

    Args:
      psi_tm1: [A, D]; psi(s_{t-1}, .). a_tm1: int []. phi_t: [D].
      psi_t: [A, D]; psi(s_t, .). a_t: int []; the bootstrap action.
      gamma: discount of this transition (0 where s_t is terminal).

    Returns:
      delta: [D].
    """
    chex.assert_rank([psi_tm1, a_tm1, phi_t, psi_t, a_t, gamma], [2, 0, 1, 2, 0, 0])
    chex.assert_equal_shape([psi_tm1, psi_t])
    chex.assert_shape(phi_t, psi_tm1.shape[1:])
    target = phi_t + gamma * jax.lax.stop_gradient(psi_t[a_t])
    return target - psi_tm1[a_tm1]


def sf_control_td_error(
    psi_tm1: jax.Array, a_tm1: jax.Array, phi_t: jax.Array, psi_t: jax.Array, w: jax.Array, gamma
) -> jax.Array:
    """The SF agent's control target (protocol section 2): a' = argmax_a psi_t[a] . w, first
    on ties.

    Args: as `sf_td_error`, with w [D] the policy's own task vector in place of a_t.

    Returns:
      delta: [D].
    """
    chex.assert_shape(w, psi_t.shape[1:])
    a_t = jnp.argmax(psi_t @ w)
    return sf_td_error(psi_tm1, a_tm1, phi_t, psi_t, a_t, gamma)


def sf_loss(delta: jax.Array) -> jax.Array:
    """1/2 |delta|^2 for one example; the agent sums it over the batch."""
    return 0.5 * jnp.sum(delta**2)
