"""An environment checked once, when it is built (`envs.make`): `reset` and `step` are
evaluated abstractly (`jax.eval_shape`: shapes and dtypes, no computation) against what
the environment declares, so that a mistake is one line naming the entry point, the field
and what was expected, not a traceback from deep inside training.

Nothing runs: the checks trace (no array is made and no JAX backend starts, so a
multi-process run can still join its cluster afterwards). Checked: the environment is a
dataclass (it is a static argument of every jitted
program, so it must be hashable and compare by value); `reset(key, params)` returns
(obs, state) with obs of `obs_shape`; `step(key, state, action, params)` returns
(obs, state, TimeStep) (not gym's 5-tuple) with obs of the same shape, a state of the
reset's structure, shapes and dtypes, and a TimeStep whose `phi` is [num_features] and
whose reward, terminated and truncated are scalars. A Python `if` on a traced value is
left to JAX, whose error names the user's own line.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sfagents.envs.base import TimeStep


class ProtocolError(ValueError):
    """An environment that does not do what it declares (one line)."""


def check(env, where: str) -> None:
    """Raises `ProtocolError` naming `where` (e.g. "env.name='my_module:make_env'") if
    `env`'s reset and step disagree with its declared shapes (module docstring)."""
    name = type(env).__name__
    if not dataclasses.is_dataclass(env):
        _fail(
            where,
            f"gave a {name}, which is not a dataclass: declare it @dataclasses.dataclass("
            "frozen=True) (it is a static argument of jitted code)",
        )
    try:
        hash(env)
    except TypeError:
        _fail(where, f"gave a {name} that is not hashable: make the dataclass frozen=True")
    obs_shape = tuple(env.obs_shape)

    def reset():  # traced, never run: no array is made, no backend starts
        return env.reset(jax.random.key(0), env.default_params())

    out = _abstract(where, f"{name}.reset(key, params)", reset)
    if not (isinstance(out, tuple) and len(out) == 2):
        _fail(where, f"{name}.reset(key, params) returned {_kind(out)}: allowed (obs, state)")
    obs, state = out
    _shape(where, f"{name}.reset's obs", obs, obs_shape, "obs_shape")

    def step():
        key, params = jax.random.key(0), env.default_params()
        _, first = env.reset(key, params)
        return env.step(key, first, jnp.zeros((), jnp.int32), params)

    out = _abstract(where, f"{name}.step(key, state, action, params)", step)
    if not (isinstance(out, tuple) and len(out) == 3):
        gym = " (gym's (obs, reward, terminated, truncated, info)?)" if _len(out) == 5 else ""
        _fail(
            where,
            f"{name}.step returned {_kind(out)}{gym}: allowed (obs, state, TimeStep) with "
            "TimeStep(reward, phi, terminated, truncated) from sfagents.envs",
        )
    next_obs, next_state, step = out
    _shape(where, f"{name}.step's obs", next_obs, obs_shape, "obs_shape (and reset's obs)")
    if jax.tree.structure(next_state) != jax.tree.structure(state) or any(
        a.shape != b.shape or a.dtype != b.dtype
        for a, b in zip(jax.tree.leaves(next_state), jax.tree.leaves(state), strict=True)
    ):
        _fail(
            where,
            f"{name}.step's state differs from reset's in structure, shape or dtype: allowed "
            "the same state type (a jitted loop carries it)",
        )
    if not isinstance(step, TimeStep):
        _fail(
            where,
            f"{name}.step's third value is {_kind(step)}: allowed a TimeStep(reward, phi, "
            "terminated, truncated) from sfagents.envs",
        )
    _shape(where, f"{name}.step's phi", step.phi, (env.num_features,), "(num_features,)")
    for field in ("reward", "terminated", "truncated"):
        _shape(where, f"{name}.step's {field}", getattr(step, field), (), "a scalar, shape ()")


def _abstract(where: str, call: str, fn):
    try:
        return jax.eval_shape(fn)
    except jax.errors.ConcretizationTypeError:
        raise  # a Python `if` on a traced value: JAX's own error names the user's line
    except Exception as error:  # noqa: BLE001 - the user's code: any error, in one line
        text = " ".join(str(error).split())[:200]
        _fail(where, f"{call} raised {type(error).__name__}: {text}")


def _shape(where: str, what: str, x, expected: tuple, declared: str) -> None:
    shape = getattr(x, "shape", None)
    if shape is None or tuple(shape) != tuple(expected):
        got = f"shape {tuple(shape)}" if shape is not None else _kind(x)
        _fail(where, f"{what} has {got}: allowed shape {tuple(expected)}, its {declared}")


def _kind(x) -> str:
    if isinstance(x, tuple):
        return f"a tuple of {len(x)}"
    return f"a {type(x).__name__}"


def _len(x) -> int:
    return len(x) if isinstance(x, tuple) else -1


def _fail(where: str, message: str):
    raise ProtocolError(f"{where}: {message}")
