"""Meshes and shardings: the one place that touches devices.

Seeds of a run are a leading array axis, sharded over a 1-D mesh named
"seeds"; run-wide scalars (the episode clock) are replicated.
"""

from __future__ import annotations

import jax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

SEEDS = "seeds"


def seed_mesh(num_seeds: int, num_devices: int = 0) -> Mesh:
    """A mesh over `num_devices` local devices (0: the most devices that divide `num_seeds`)."""
    devices = jax.local_devices()
    if num_devices > len(devices):
        raise ValueError(
            f"config.num_devices={num_devices} is invalid: allowed 0..{len(devices)} "
            "(local devices)"
        )
    if num_devices and num_seeds % num_devices:
        raise ValueError(
            f"config.num_devices={num_devices} is invalid: must divide num_seeds={num_seeds}"
        )
    if not num_devices:
        num_devices = max(n for n in range(1, len(devices) + 1) if num_seeds % n == 0)
    return Mesh(devices[:num_devices], (SEEDS,))


def per_seed(mesh: Mesh) -> NamedSharding:
    """Sharding of an array whose leading axis is the seeds."""
    return NamedSharding(mesh, PartitionSpec(SEEDS))


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())
