"""Estimators of the task vector w from (phi, r) pairs: paper Exp. 9 with p = 2.

Two estimators, both jittable and vmappable over seeds:
- online (protocol section 2): w_hat ~ N(0, 0.1^2) per entry, Adam steps (lr 3e-2)
  on the sum over a batch of (w_hat . phi - r)^2;
- closed form: ridge least squares from running sufficient statistics,
  w_hat = (sum phi phi^T + ridge * I)^{-1} sum phi r, which is online and
  O(D^2) in memory. With no data yet (or rank-deficient features) the ridge
  keeps the solve finite: the estimate is 0 along directions never seen.
  The ridge is relative to the data's scale (see `solve`).
"""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp

INIT_STDDEV = 0.1
RIDGE = 1e-6


def init_online(key: jax.Array, num_features: int) -> jax.Array:
    """w_hat [D] ~ N(0, 0.1^2) per entry."""
    return INIT_STDDEV * jax.random.normal(key, (num_features,))


def regression_loss(w: jax.Array, phi: jax.Array, r: jax.Array) -> jax.Array:
    """Sum over the batch of (w . phi - r)^2; phi [B, D], r [B] (paper Exp. 9, p = 2)."""
    _check_batch(phi, r, w.shape[0])
    return jnp.sum((phi @ w - r) ** 2)


def _check_batch(phi: jax.Array, r: jax.Array, num_features: int) -> None:
    chex.assert_rank([phi, r], [2, 1])
    chex.assert_shape(phi, (r.shape[0], num_features))


class Statistics(NamedTuple):
    """Sufficient statistics of least squares.

    Attributes: phi_phi [D, D] = sum phi phi^T; phi_r [D] = sum phi r.
    """

    phi_phi: jax.Array
    phi_r: jax.Array


def init_statistics(num_features: int) -> Statistics:
    return Statistics(
        phi_phi=jnp.zeros((num_features, num_features)), phi_r=jnp.zeros((num_features,))
    )


def accumulate(stats: Statistics, phi: jax.Array, r: jax.Array) -> Statistics:
    """Adds a batch, phi [B, D] and r [B], to the statistics."""
    _check_batch(phi, r, stats.phi_r.shape[0])
    return Statistics(phi_phi=stats.phi_phi + phi.T @ phi, phi_r=stats.phi_r + phi.T @ r)


def solve(stats: Statistics, ridge: float = RIDGE) -> jax.Array:
    """The ridge least-squares estimate [D]: argmin_w sum (w . phi - r)^2 + lam |w|^2.

    lam = ridge * (trace(sum phi phi^T) / D + 1) scales with the data, so that in
    float32 the ridge is never lost to rounding: exactly collinear features still
    give a finite (minimum-norm-like) estimate.
    """
    d = stats.phi_r.shape[0]
    lam = ridge * (jnp.trace(stats.phi_phi) / d + 1.0)
    eye = jnp.eye(d, dtype=stats.phi_r.dtype)
    return jnp.linalg.solve(stats.phi_phi + lam * eye, stats.phi_r)
