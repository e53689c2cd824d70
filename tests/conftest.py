"""Test set-up: two CPU devices (JAX_NUM_CPU_DEVICES), so that sharding is exercised in
every test run, programs compiled for a short compilation (`launcher.UNOPTIMISED`), and
the launchers' runtime.

XLA reads its flags when JAX initialises its backend, so they are set here, before any
test module imports jax. Tests are mostly compilation, which LLVM at -O0 and XLA's plain
loop emitters for fusions shorten; the programs (XLA's HLO and its passes) are the same,
and every equality the tests assert holds in either build. The launchers' subprocesses
(tests/launcher.py) inherit the flags; the test of the -O0 build itself
(tests/test_train.py) compiles its reference at LLVM's -O3 explicitly.
"""

import os

from launcher import UNOPTIMISED

os.environ["XLA_FLAGS"] = " ".join([os.environ.get("XLA_FLAGS", ""), UNOPTIMISED]).strip()
os.environ["JAX_NUM_CPU_DEVICES"] = "2"  # JAX's public setting (jax_num_cpu_devices)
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


# Files longest first (each one's share of the suite, BENCHMARKS.md), so that the two
# workers of `make test` end together: --dist loadfile --no-loadscope-reorder hands out
# whole files in this order, each to the worker that runs out of work first.
_LONGEST_FIRST = [
    "test_launch.py",
    "test_reproduce.py",
    "test_faults.py",
    "test_train.py",
    "test_learning.py",
    "test_distributed.py",
    "test_omega.py",
    "test_phi_learning.py",
    "test_feature_learning.py",
    "test_library_building.py",
    "test_tabular_sf.py",
    "test_conditioned.py",
    "test_sweep.py",
    "test_tutorial.py",
    "test_custom_env.py",
    "test_sf_end_to_end.py",
    "test_host_env.py",
    "test_runtime.py",
    "test_usfa.py",
    "test_scavenger.py",
    "test_library.py",
]


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable within a file
