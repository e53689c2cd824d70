"""How many CPU devices JAX makes (seeds shard over them)."""

from __future__ import annotations

import os

XLA_DEVICE_COUNT = "xla_force_host_platform_device_count"


def set_cpu_devices(count: int, env=os.environ) -> None:
    """Gives JAX `count` CPU devices unless the environment already names a count
    (XLA_FLAGS' --xla_force_host_platform_device_count, or JAX_NUM_CPU_DEVICES): that wins.

    Through JAX's `jax_num_cpu_devices` setting, which must be set before JAX starts its
    backend (its first computation). A JAX without the setting reads XLA_FLAGS instead,
    once, when it starts its backend, so there the count is added to XLA_FLAGS.
    """
    flags = env.get("XLA_FLAGS", "")
    if XLA_DEVICE_COUNT in flags or env.get("JAX_NUM_CPU_DEVICES"):
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", int(count))
    except AttributeError:  # "Unrecognized config option": a JAX from before the setting
        env["XLA_FLAGS"] = f"{flags} --{XLA_DEVICE_COUNT}={int(count)}".strip()
