"""How a run's programs are compiled; the numbers they compute stay the same.

- `compile_side_by_side` compiles a run's programs at once, one thread each, before they
  are needed.
- `jit_unoptimised` compiles a program a run executes once (a final evaluation) without
  LLVM's optimisations.

Domain code reaches them through `sfagents.runtime.side_by_side` and `.jit_once`, which
use them only where the runtime is enabled.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent import futures

import jax
import numpy as np


def compile_side_by_side(programs: list[tuple[Callable, tuple]]) -> None:
    """Compiles jitted functions for their arguments (arrays, or `jax.ShapeDtypeStruct`s
    with the arrays' shardings), one thread each; a later call with arguments of those
    shapes and shardings runs the compiled program without compiling again.

    XLA compiles a program on one core and releases Python's lock while it does, and a run
    otherwise compiles its programs one after the other as it first calls them, so where a
    core is free the compilations overlap. Lowering (tracing to StableHLO) is Python and
    holds the lock, so it runs here, one program after the other in the order given, and
    each program's compilation starts as soon as it is lowered: put the longest first.
    Single-process only: a mesh over processes compiles collectively, in step, and there
    this does nothing.
    """
    if jax.process_count() > 1 or not programs:
        return
    compiling = {}
    with futures.ThreadPoolExecutor(len(programs)) as pool:
        for f, a in programs:
            if (f, _signature(a)) not in compiling:  # a repeat is the same program
                compiling[f, _signature(a)] = pool.submit(f.lower(*a).compile)
        for done in compiling.values():
            done.result()


def _signature(args: tuple) -> tuple:
    """What a jitted function's program depends on in its arguments: the tree, and each
    leaf's shape, dtype and sharding."""
    leaves, tree = jax.tree.flatten(args)
    return tree, tuple(
        (np.shape(x), str(getattr(x, "dtype", type(x))), str(getattr(x, "sharding", None)))
        for x in leaves
    )


def jit_unoptimised(fn, **kwargs):
    """`jax.jit` for a program a run executes once and whose numbers do not depend on the
    build (a final evaluation: greedy returns are sums of rewards): LLVM skips its
    optimisations, so the program compiles sooner and runs slower, which pays for a program
    that runs once and briefly (BENCHMARKS.md has the times). A final evaluation scores
    exactly as the optimised build does (tests/test_train.py). Not for float results such
    as a regression error (they change in the last bit), nor for the initial state:
    unoptimised, its truncated normals differ in the last bit between a batch of seeds and
    a seed alone, and a run of one seed must repeat that seed of a larger run."""
    return jax.jit(fn, compiler_options={"xla_backend_optimization_level": 0}, **kwargs)
