"""Test set-up: two CPU devices, so that sharding is exercised in every test run, and the
launchers' runtime.

XLA reads the flag when JAX initialises its backend, so it is set here, before
any test module imports jax; XLA_FLAGS also reaches the launchers' subprocesses.
"""

import os

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
).strip()
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# Identical programs compiled by different tests (and by the launcher's subprocesses,
# which inherit the environment) are compiled once: JAX's persistent compilation cache.
_CACHE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".cache", "jax")
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

# The launchers' runtime (sfagents.runtime): tests compile and run what the launchers do,
# in less time (BENCHMARKS.md). A plain session without it: tests/test_runtime.py.
from sfagents import runtime  # noqa: E402

runtime.enable()
