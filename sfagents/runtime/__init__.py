"""Speed only, and opt-in: how a launcher's process compiles its programs.

Nothing here changes a number a run computes, and nothing here happens until a launcher
calls `enable()`: importing `sfagents` or any of its modules leaves JAX as it is, so
library code run from a plain Python session is plain JAX. `enable()` (the launchers:
sfagents/launch/main.py, and sweep.py through it; bench scripts that time work in their
own process):

- keeps compiled programs across runs (`cache`: JAX's persistent compilation cache, in
  ~/.cache/sfagents/jax unless JAX_COMPILATION_CACHE_DIR says otherwise);
- gives JAX the CPU devices asked for (`devices`);
- lowers the threefry2x32 hash behind `jax.random` unrolled on the CPU (`threefry`): the
  same bits, compiled sooner (unless XLA_FLAGS turns XLA's fusion emitters off, under
  which JAX's rolled loop compiles sooner);
- turns on `side_by_side` and `jit_once` (`programs`), which domain code calls: without
  the runtime the first does nothing (each program compiles when it is first called) and
  the second is `jax.jit`.

`jax_private` holds the only imports of JAX's private modules: the coordination client
and its fatal-error hook that sfagents/distributed.py's fault handling needs, and the
threefry lowering, each degrading when the private name is gone.

`placement` is for launchers that start several runs side by side (the reproduction's
scheduler): each run's share of the cores and its XLA threading.

Importing this package imports no JAX, so that a launcher can set JAX's environment
before JAX reads it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

_enabled = False


def enable(cpu_devices: int | None = None) -> None:
    """Turns the runtime on for this process. Call it before the first JAX computation:
    JAX fixes its device count when it starts its backend, and its cache directory at
    the first compilation. `cpu_devices`: the CPU devices JAX makes (None: JAX's
    default); a count the environment names wins (`devices.set_cpu_devices`)."""
    global _enabled
    from sfagents.runtime import cache, devices, threefry

    cache.set_compilation_cache_default()
    if "jax" in sys.modules:  # imported before the default was set: it read no directory
        import jax

        directory = os.environ.get("JAX_COMPILATION_CACHE_DIR")
        if directory and jax.config.jax_compilation_cache_dir != directory:
            jax.config.update("jax_compilation_cache_dir", directory)
    if cpu_devices is not None:
        devices.set_cpu_devices(cpu_devices)
    if threefry.unrolled_compiles_sooner(os.environ.get("XLA_FLAGS", "")):
        threefry.unroll_threefry()
    _enabled = True


def enabled() -> bool:
    """Whether `enable()` has run in this process."""
    return _enabled


def side_by_side(programs: list[tuple[Callable, tuple]]) -> None:
    """Where the runtime is enabled, compiles (jitted function, arguments) pairs at once,
    one thread each, before they are needed (`programs.compile_side_by_side`); elsewhere
    it does nothing, and each program compiles when it is first called. The programs are
    the same either way, and so are the numbers."""
    if _enabled:
        from sfagents.runtime.programs import compile_side_by_side

        compile_side_by_side(list(programs))


def jit_once(fn: Callable, **kwargs):
    """`jax.jit` for a program a run executes once and whose numbers do not depend on the
    build (a final evaluation): without LLVM's optimisations where the runtime is enabled
    (`programs.jit_unoptimised`), plain `jax.jit` elsewhere. The returns are equal either
    way (tests/test_train.py)."""
    if _enabled:
        from sfagents.runtime.programs import jit_unoptimised

        return jit_unoptimised(fn, **kwargs)
    import jax

    return jax.jit(fn, **kwargs)
