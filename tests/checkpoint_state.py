"""A small state with every kind of node a training state has (NamedTuples, Flax-style
nested dicts, optax's state tuple, a PRNG key, scalars, an empty node and None), its
values fixed, for the checkpoint format's tests and their committed old-format
checkpoint (tests/data/leaf_format_checkpoint, written by the format before names)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax


class Seeds(NamedTuple):
    params: dict
    opt_state: tuple
    key: jax.Array
    nothing: tuple


class State(NamedTuple):
    seeds: Seeds
    num_evals: jax.Array
    absent: None


def state(offset: float = 0.0) -> State:
    """The state, its arrays shifted by `offset` (0: the values the old checkpoint holds)."""
    params = {
        "params": {
            "torso": {
                "Dense_0": {
                    "kernel": jnp.arange(6.0).reshape(2, 3) + offset,
                    "bias": jnp.arange(3.0) + offset,
                },
                "Dense_1": {"kernel": -jnp.arange(3.0).reshape(3, 1) + offset},
            },
            "head": {"kernel": jnp.full((1, 2), 0.5 + offset)},
        }
    }
    opt_state = optax.adam(1e-3).init(params)
    opt_state = jax.tree.map(lambda x: x + 1 + offset, opt_state)
    key = jax.random.key(7 + int(offset))
    return State(Seeds(params, opt_state, key, ()), jnp.int32(5 + int(offset)), None)
