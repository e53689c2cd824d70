"""The unrolled threefry2x32 lowering on the CPU."""

from __future__ import annotations


def unroll_threefry() -> bool:
    """Lowers the threefry2x32 hash behind every `jax.random` call unrolled on the CPU too,
    as JAX lowers it on its other backends.

    JAX's CPU lowering is a rolled loop of five iterations, one `while` per hash, which XLA
    compiles more slowly than the straight-line hash; the compiled programs run as fast
    (BENCHMARKS.md has the times). The hash is integer arithmetic, so the bits are the same
    (tests/test_runtime.py: the Random123 known answers, and keys and draws against the
    rolled loop). It uses JAX's private lowering table; returns False and changes nothing
    when a JAX release has moved it.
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
