"""A uniform replay buffer kept as a pytree of arrays, updated inside jit (an option; off in
the reference configs).

Batches are written contiguously at `position`; the capacity is a multiple of
the insert size so a batch never straddles the end.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from sfagents.types import PyTree


class ReplayState(NamedTuple):
    """Attributes: data: pytree of [N, ...] arrays; position: int32 []; size: int32 []."""

    data: PyTree
    position: jax.Array
    size: jax.Array


def init(example: PyTree, capacity: int) -> ReplayState:
    """An empty buffer of `capacity` items shaped like `example` (one item, no batch axis)."""
    data = jax.tree.map(
        lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example
    )
    return ReplayState(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(state: ReplayState, batch: PyTree) -> ReplayState:
    """Writes a batch [B, ...] at the current position (capacity % B == 0)."""
    num = jax.tree.leaves(batch)[0].shape[0]
    capacity = jax.tree.leaves(state.data)[0].shape[0]
    data = jax.tree.map(
        lambda buf, x: jax.lax.dynamic_update_slice_in_dim(
            buf, x.astype(buf.dtype), state.position, 0
        ),
        state.data,
        batch,
    )
    return ReplayState(
        data=data,
        position=(state.position + num) % capacity,
        size=jnp.minimum(state.size + num, capacity),
    )


def sample(state: ReplayState, key: jax.Array, batch_size: int) -> PyTree:
    """`batch_size` items drawn uniformly with replacement from the filled part."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))
    return jax.tree.map(lambda buf: buf[idx], state.data)
