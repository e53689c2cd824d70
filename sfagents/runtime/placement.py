"""Runs side by side on one machine: each on its own share of the cores, its operations on
one thread. Otherwise XLA's CPU client spreads every run's matmuls over every core and the
runs fight over all of them. Nothing here changes a number (BENCHMARKS.md has the times).
"""

from __future__ import annotations

import os

SIDE_BY_SIDE_XLA_FLAGS = "--xla_cpu_multi_thread_eigen=false"


def run_cores(cores: list[int], busy: set[int], parallel: int) -> tuple[int, ...]:
    """The cores a run starting now gets when `parallel` runs go side by side: an equal
    share of `cores` that no running run holds (`busy`). One run at a time, or more runs
    than cores: () (every core)."""
    share = len(cores) // parallel if parallel > 1 else 0
    free = [c for c in cores if c not in busy]
    return tuple(free[:share]) if share and len(free) >= share else ()


def xla_flags(*flags: str, parallel: int) -> str:
    """A run's XLA_FLAGS: the given ones (empty ones dropped) and, when `parallel` runs go
    side by side, `SIDE_BY_SIDE_XLA_FLAGS`."""
    side = SIDE_BY_SIDE_XLA_FLAGS if parallel > 1 else ""
    return " ".join(f for f in (*flags, side) if f)


def pin(cpus: tuple[int, ...]):
    """A `preexec_fn` that keeps a child process on the cores `cpus` (None for every core)."""
    return (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
