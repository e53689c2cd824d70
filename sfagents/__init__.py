"""sfagents: generalized policy updates (Barreto et al., PNAS 2020) in JAX."""

from sfagents import compilation as _compilation

_compilation.unroll_threefry()  # same random bits, faster CPU compiles
