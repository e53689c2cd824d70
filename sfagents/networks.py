"""Flax modules of SPEC section 2: flatten(484) -> Dense 64 -> ReLU -> Dense 128 -> ReLU -> Dense.

Weights are truncated normal (at two standard deviations) with stddev
1/sqrt(fan_in); biases are zero.

The first layer reads only the 361 of the 484 inputs that some observation makes nonzero
(`scavenger.nonzero_part`): the other 123 are 0 in every state, so in the reference's
[484, 64] kernel their rows never contribute, get a zero gradient at every step, and stay
where they were initialised (Adam's update of a parameter whose gradients were all zero is
0). The kernel here is the other rows, [361, 64], drawn as those rows of the reference's
[484, 64] initialisation (fan_in 484). It computes the same function and takes the same
steps as the reference's layer, up to the float summation order of the first product
(tests/test_networks.py), on 25% less work in the largest layer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from sfagents.envs import scavenger


def fan_in_truncated_normal(key: jax.Array, shape, dtype=jnp.float32) -> jax.Array:
    """Truncated normal in [-2, 2] standard deviations, scaled by 1/sqrt(fan_in = shape[0])."""
    stddev = 1.0 / jnp.sqrt(jnp.asarray(shape[0], dtype))
    return jax.random.truncated_normal(key, -2.0, 2.0, shape, dtype) * stddev


def nonzero_rows(obs_shape):
    """An initialiser of the first kernel [361, N]: the rows of the inputs `nonzero_part`
    keeps, cut from the reference's fan-in draw [484, N] (fan_in 484)."""

    def init(key: jax.Array, shape, dtype=jnp.float32) -> jax.Array:
        full = fan_in_truncated_normal(key, (math.prod(obs_shape), shape[-1]), dtype)
        return scavenger.nonzero_part(full.T.reshape(shape[-1], *obs_shape)).T

    return init


class MLP(nn.Module):
    """Flattens the last three axes (an image [11, 11, C]), keeps the inputs that can be
    nonzero (module docstring), and applies the torso and a linear head.

    Attributes:
      hidden: widths of the ReLU layers, (64, 128) in the reference.
      num_outputs: width of the linear output.
    """

    hidden: Sequence[int] = (64, 128)
    num_outputs: int = 4

    @nn.compact
    def __call__(self, obs: jax.Array, cut: bool = False) -> jax.Array:
        """obs: an image [..., 11, 11, C], or with `cut` its kept inputs already cut out,
        `scavenger.nonzero_part(image)` [..., 1 + 120 (C - 1)] (the same parameters)."""
        if cut:
            x, first = obs, _cut_rows
        elif obs.shape[-3:-1] != (scavenger.ARENA, scavenger.ARENA):
            raise ValueError(f"MLP: observation shape {obs.shape} is not [..., 11, 11, C]")
        else:
            x, first = scavenger.nonzero_part(obs), nonzero_rows(obs.shape[-3:])
        for i, width in enumerate(self.hidden):
            init = first if i == 0 else fan_in_truncated_normal
            x = nn.relu(nn.Dense(width, kernel_init=init)(x))
        return nn.Dense(self.num_outputs, kernel_init=fan_in_truncated_normal)(x)


def _cut_rows(key: jax.Array, shape, dtype=jnp.float32) -> jax.Array:
    """`nonzero_rows` for the image whose cut inputs number shape[0] = 1 + 120 (C - 1)."""
    cells = scavenger.ARENA * scavenger.ARENA - 1
    channels = (shape[0] - 1) // cells + 1
    if 1 + cells * (channels - 1) != shape[0]:
        raise ValueError(f"MLP: {shape[0]} cut inputs are not 1 + 120 (C - 1) for any C")
    return nonzero_rows((scavenger.ARENA, scavenger.ARENA, channels))(key, shape, dtype)


class SFNetwork(nn.Module):
    """Successor features psi[..., P, A, D] of P policies (SPEC section 2).

    One torso per feature k (the reference's layout), each ending in P x A
    outputs; the D heads are stacked on the last axis.

    Attributes:
      num_policies: P. num_actions: A. num_features: D. hidden: torso widths.
    """

    num_policies: int
    num_actions: int = 4
    num_features: int = 2
    hidden: Sequence[int] = (64, 128)

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        P, A = self.num_policies, self.num_actions
        heads = [
            MLP(self.hidden, P * A, name=f"feature_{k}")(obs).reshape(*obs.shape[:-3], P, A)
            for k in range(self.num_features)
        ]
        return jnp.stack(heads, axis=-1)
