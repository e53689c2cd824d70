"""JAX's persistent compilation cache, on by default for a launcher's runs."""

from __future__ import annotations

import os


def set_compilation_cache_default(env=os.environ) -> None:
    """Compiled programs are kept across runs in ~/.cache/sfagents/jax unless
    JAX_COMPILATION_CACHE_DIR says otherwise (empty: no cache), so a resumed or repeated
    run finds its programs compiled. JAX reads the variable when it is imported: call this
    before (`sfagents.runtime.enable` also hands the default to a JAX already imported)."""
    env.setdefault(
        "JAX_COMPILATION_CACHE_DIR",
        os.path.join(os.path.expanduser("~"), ".cache", "sfagents", "jax"),
    )
    if not env["JAX_COMPILATION_CACHE_DIR"]:
        del env["JAX_COMPILATION_CACHE_DIR"]
