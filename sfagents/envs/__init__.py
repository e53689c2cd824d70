"""Environments: the protocol (`base`), the built-ins, and `make`, which builds one by name.

A name is a built-in (`BUILTIN`, an explicit table) or an entry point
`package.module:factory`, a function (or class) of keyword arguments that returns a
`base.Environment`: a user's environment runs without editing sfagents
(docs/custom_env.md). `mo_gymnasium:<env-id>` bridges any MO-Gymnasium environment
(`envs/host.py`). The entry point is the one place that imports by name.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable

from sfagents.envs import (
    checks,
    deep_sea_treasure,
    four_room,
    fruit_tree,
    host,
    minecart,
    resource_gathering,
    scavenger,
)
from sfagents.envs.base import Environment, EnvParams, TimeStep, check_w, is_host, task_params

__all__ = [
    "BUILTIN",
    "EnvParams",
    "Environment",
    "TimeStep",
    "check_w",
    "make",
    "resolve",
    "task_params",
]

# Built-in name -> factory of keyword arguments.
BUILTIN: dict[str, Callable[..., Environment]] = {
    "scavenger": scavenger.Scavenger,
    "four_room": four_room.FourRoom,
    "deep_sea_treasure": deep_sea_treasure.DeepSeaTreasure,
    "minecart": minecart.Minecart,
    "resource_gathering": resource_gathering.ResourceGathering,
    "fruit_tree": fruit_tree.FruitTree,
}


class EnvError(ValueError):
    """An environment name that does not resolve, or a factory that fails (one line)."""


def resolve(name: str, field: str = "env.name") -> Callable[..., Environment]:
    """The factory a name stands for: a `BUILTIN` key or `package.module:attribute`."""
    if name in BUILTIN:
        return BUILTIN[name]
    if str(name).startswith(host.PREFIX) and len(name) > len(host.PREFIX):
        return host.from_name(name)
    module_name, sep, attribute = str(name).partition(":")
    if not sep or not module_name or not attribute:
        raise EnvError(
            f"{field}={name!r} is invalid: allowed a built-in ({', '.join(sorted(BUILTIN))}) "
            "an entry point 'package.module:factory' or 'mo_gymnasium:<env-id>'"
        )
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise EnvError(
            f"{field}={name!r}: module {module_name!r} does not import ({error})"
        ) from None
    factory = module
    for part in attribute.split("."):
        if not hasattr(factory, part):
            raise EnvError(
                f"{field}={name!r}: module {module_name!r} has no attribute {attribute!r}"
            )
        factory = getattr(factory, part)
    if not callable(factory):
        raise EnvError(f"{field}={name!r}: {attribute!r} is not callable")
    return factory


def make(name: str, kwargs: dict | None = None, field: str = "env") -> Environment:
    """Builds the environment `name` with `kwargs`; `EnvError` (one line) when it fails.

    `field` anchors messages on the config: "env" gives `env.name=...` and `env.kwargs...`.
    """
    factory = resolve(name, f"{field}.name")
    kwargs = dict(kwargs or {})
    try:
        env = factory(**kwargs)
    except (TypeError, ValueError) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        # "Scavenger.task='x' is invalid: ..." names the constructor's own field, and
        # "MOGymnasium.name=..." the environment's name (the bridge's id)
        anchored = re.sub(
            r"^[A-Za-z_]\w*\.(\w+)=",
            lambda m: f"{field}.name=" if m[1] == "name" else f"{field}.kwargs.{m[1]}=",
            message,
        )
        if anchored != message:
            raise EnvError(anchored) from None
        raise EnvError(f"{field}.kwargs for {name!r}: {message}") from None
    except Exception as error:  # noqa: BLE001 - the user's factory: any failure in one line
        text = " ".join(str(error).split())[:200]
        raise EnvError(
            f"{field}.name={name!r}: the factory raised {type(error).__name__}: {text}"
        ) from None
    missing = [
        a
        for a in ("episode_length", "num_actions", "num_features", "obs_shape", "reset", "step")
        if not hasattr(env, a)
    ]
    if missing:
        raise EnvError(
            f"{field}.name={name!r} gave a {type(env).__name__}, which lacks {missing} of the "
            "environment protocol (sfagents.envs.base.Environment)"
        )
    if not is_host(env):  # a bridged environment steps on the host: nothing to trace
        try:
            checks.check(env, f"{field}.name={name!r}")
        except checks.ProtocolError as error:
            raise EnvError(str(error)) from None
    return env
