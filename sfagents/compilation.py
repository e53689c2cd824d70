"""How programs are compiled: changes that cut XLA's compile time on the CPU (or hide it)
and leave every number as it is. Most small runs (the quick reproduction, the tests) spend
more time compiling than computing.

- `side_by_side` compiles a run's programs at once, one thread each, before they are needed.
- `jit_once` compiles a program a run executes once (a final evaluation) without LLVM's
  optimisations.
- `unroll_threefry` gives the CPU the unrolled threefry2x32 lowering that JAX uses on
  other backends (`sfagents/__init__.py` applies it on import).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent import futures

import jax
import numpy as np


def side_by_side(programs: list[tuple[Callable, tuple]]) -> None:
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


def jit_once(fn, **kwargs):
    """`jax.jit` for a program a run executes once and whose numbers do not depend on the
    build (a final evaluation: greedy returns are sums of rewards): LLVM skips its
    optimisations, which cuts the compile time by about two thirds for a slower run that
    is short anyway. A final evaluation scores exactly as the optimised build does
    (tests/test_train.py). Not for float results such as a regression error (they
    change in the last bit), nor for the initial state: unoptimised, its truncated
    normals differ in the last bit between a batch of seeds and a seed alone, and a run
    of one seed must repeat that seed of a larger run."""
    return jax.jit(fn, compiler_options={"xla_backend_optimization_level": 0}, **kwargs)


def unroll_threefry() -> bool:
    """Lowers the threefry2x32 hash behind every `jax.random` call unrolled on the CPU too.

    JAX's CPU lowering is a rolled loop of five iterations, one `while` per hash, which
    XLA compiles slowly: the SF training chunk compiled in 2.6-2.8 s instead of 3.9-4.2 s,
    and ran as fast (bench notes in BENCHMARKS.md). The hash is integer arithmetic, so
    the bits are the same (tests/test_compilation.py: the Random123 known answers, and
    keys and draws against the rolled loop). It uses JAX's private lowering table;
    returns False and changes nothing when a JAX release has moved it.
    """
    try:
        from jax._src.interpreters import mlir
        from jax._src.random import threefry2x32
    except ImportError:
        return False
    rule = getattr(threefry2x32, "_threefry2x32_lowering_rule", None)
    primitive = getattr(threefry2x32, "threefry2x32_p", None)
    if rule is None or primitive is None:
        return False
    mlir.register_lowering(primitive, rule, platform="cpu")
    return True
