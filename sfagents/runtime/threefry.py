"""The unrolled threefry2x32 lowering on the CPU."""

from __future__ import annotations

from sfagents.runtime import jax_private

# XLA's CPU flag that emits fusions as plain loops, not through its MLIR fusion emitters.
LOOP_EMITTERS = "--xla_cpu_use_fusion_emitters=false"


def unrolled_compiles_sooner(xla_flags: str) -> bool:
    """Whether the unrolled hash compiles sooner than JAX's rolled loop under `xla_flags`.

    With XLA's fusion emitters (its default) it does. With `LOOP_EMITTERS` (the test
    suite's build) the rolled loop compiles sooner (BENCHMARKS.md has both).
    """
    return LOOP_EMITTERS not in xla_flags.split()


def unroll_threefry() -> bool:
    """Lowers the threefry2x32 hash behind every `jax.random` call unrolled on the CPU too,
    as JAX lowers it on its other backends.

    JAX's CPU lowering is a rolled loop of five iterations, one `while` per hash, which XLA
    compiles more slowly than the straight-line hash (with its fusion emitters); the
    compiled programs run as fast (BENCHMARKS.md has the times). The hash is integer
    arithmetic, so the bits are the same (tests/test_runtime.py: the Random123 known
    answers, and keys and draws against the rolled loop). It uses JAX's private lowering
    table (`jax_private`); returns False and changes nothing when a JAX release has moved it.
    """
    found = jax_private.threefry_lowering()
    if found is None:
        return False
    register, primitive, rule = found
    register(primitive, rule, platform="cpu")
    return True
