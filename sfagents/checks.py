"""One-line config errors: every check names the field as it is written on the command line
(`config.actor.epsilon`), the value, and what is allowed. `config.validate` and each
agent's own section (`sfagents/agents/`) use them.
"""

from __future__ import annotations

import math
from typing import Any


class ConfigError(ValueError):
    """A config value outside what is allowed."""


def check(field: str, value: Any, ok: bool, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"config.{field}={value!r} is invalid: allowed {allowed}")


def get_int(c, field, low: int = 0) -> int:
    value = get(c, field)
    is_int = isinstance(value, int) and not isinstance(value, bool)
    check(field, value, is_int and value >= low, f"an int >= {low}")
    return value


def get_float(c, field, low=None, high=None, low_open=False) -> float:
    value = get(c, field)
    number = isinstance(value, int | float) and not isinstance(value, bool)
    check(field, value, number and math.isfinite(value), "a finite number")
    if low is not None:
        ok = value > low if low_open else value >= low
        bound = f"{'>' if low_open else '>='} {low}" + (
            f" and <= {high}" if high is not None else ""
        )
        check(field, value, ok, f"a number {bound}")
    if high is not None:
        check(field, value, value <= high, f"a number <= {high}")
    return float(value)


def finite(vectors) -> bool:
    """Whether every entry of nested tuples/lists of numbers (task vectors) is a finite int
    or float (not a bool)."""
    if isinstance(vectors, tuple | list):
        return all(finite(v) for v in vectors)
    number = isinstance(vectors, int | float) and not isinstance(vectors, bool)
    return number and math.isfinite(vectors)


def get(c, field):
    node = c
    for part in field.split("."):
        node = node[part]
    return node
