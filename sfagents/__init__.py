"""sfagents: generalized policy updates (Barreto et al., PNAS 2020) in JAX.

Importing it changes nothing in JAX; the launchers turn on `sfagents.runtime`.
"""
