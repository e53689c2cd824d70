"""Sweeps: `--sweep` axes, their product as members, and members batched into groups.

An axis is `field=[v1, v2, ...]` (Python or JSON literals) or
`field=range(a[, b[, c]])`, on any field of `sfagents/configs/base.py` (`seed`,
`learner.learning_rate`, `network.hidden`, ...). The sweep's members are the
product of the axes, the first axis outermost; each is the base config with
one value per axis, validated like a single run (`config.validate`).

Members whose configs differ only in `BATCHED` fields (the seed and the
hyperparameters of `TRACED_HYPERS`) form one group: one `Trainer` whose
seeds axis holds every (member, seed) slot, exactly as each member's own run
would seed it, with the learning rate and epsilon as traced per-slot values.
Groups differ in something that changes the program (agent, shapes, budgets)
and run in turn. A member's numbers equal its own run's up to float32
rounding: XLA's reductions may group differently for a different number of
slots per device (discrete results, such as evaluation returns, match exactly).
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import hashlib
import itertools
import json
import re
from typing import Any, NamedTuple

import ml_collections
import numpy as np

from sfagents import config as config_lib
from sfagents.trainer import TRACED_HYPERS, Slots, slots_of

BATCHED = ("seed", *TRACED_HYPERS)  # fields in which members of one group may differ
SYNTAX = "field=[v1,v2,...] (Python or JSON literals) or field=range(a[,b[,c]])"
_RANGE = re.compile(r"range\(\s*(-?\d+)\s*(?:,\s*(-?\d+)\s*)?(?:,\s*(-?\d+)\s*)?\)")


class SweepError(ValueError):
    """A `--sweep` axis that does not parse or names no field (reported in one line)."""


class Axis(NamedTuple):
    """field: a dotted config field, e.g. "learner.learning_rate"; values: its values."""

    field: str
    values: tuple


@dataclasses.dataclass(frozen=True)
class Member:
    """One run of the sweep: its directory name, its axis values and its validated config."""

    name: str
    overrides: dict[str, Any]
    config: ml_collections.ConfigDict
    settings: config_lib.Settings


@dataclasses.dataclass(frozen=True)
class Group:
    """Members that run as one trainer; `id` names its checkpoint directory and changes
    with its members (so a resumed checkpoint always holds the same slots)."""

    id: str
    members: tuple[Member, ...]


def parse_axis(text: str) -> Axis:
    """`field=[...]` or `field=range(...)` -> Axis; raises SweepError naming what is allowed."""
    field, sep, spec = text.partition("=")
    field = field.strip().removeprefix("config.")
    spec = spec.strip()
    if not sep or not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", field):
        raise SweepError(f"--sweep={text!r} is invalid: allowed {SYNTAX}")
    match = _RANGE.fullmatch(spec)
    if match:
        values = tuple(range(*(int(g) for g in match.groups() if g is not None)))
    elif spec.startswith("[") and spec.endswith("]"):
        values = _literal_list(text, spec)
    else:
        raise SweepError(f"--sweep={text!r} is invalid: allowed {SYNTAX}")
    if not values:
        raise SweepError(f"--sweep={text!r} is invalid: allowed a non-empty list of values")
    if len(set(map(repr, values))) != len(values):
        raise SweepError(f"--sweep={text!r} is invalid: allowed distinct values")
    return Axis(field, values)


def _literal_list(text: str, spec: str) -> tuple:
    for parse in (ast.literal_eval, json.loads):
        try:
            values = parse(spec)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            continue
        if isinstance(values, list | tuple):
            return tuple(tuple(v) if isinstance(v, list) else v for v in values)
    raise SweepError(f"--sweep={text!r} is invalid: allowed {SYNTAX}")


def parse_axes(texts: list[str]) -> list[Axis]:
    """Every `--sweep` flag; a field may appear in one axis only."""
    axes = [parse_axis(t) for t in texts]
    fields = [a.field for a in axes]
    for field in fields:
        if fields.count(field) > 1:
            raise SweepError(f"--sweep field {field!r} is given twice: allowed once per field")
    return axes


def _format(value) -> str:
    if isinstance(value, tuple | list):
        return "x".join(_format(v) for v in value)
    return re.sub(r"[^\w.+-]", "_", repr(value) if isinstance(value, float) else str(value))


def member_name(axes: list[Axis], values: tuple) -> str:
    """`leaf=value,...` (the full field where two axes share a leaf), safe as a directory."""
    leaves = [a.field.rsplit(".", 1)[-1] for a in axes]
    keys = [
        leaf if leaves.count(leaf) == 1 else a.field for a, leaf in zip(axes, leaves, strict=True)
    ]
    return ",".join(f"{k}={_format(v)}" for k, v in zip(keys, values, strict=True)) or "base"


def _assign(c: ml_collections.ConfigDict, field: str, value) -> None:
    node = c
    *path, leaf = field.split(".")
    try:
        for part in path:
            node = node[part]
        if not isinstance(node, ml_collections.ConfigDict) or leaf not in node:
            raise KeyError(field)
        if isinstance(node[leaf], ml_collections.ConfigDict):
            raise SweepError(
                f"--sweep field {field!r} is a section of the config: allowed one of its "
                f"fields, e.g. {field}.{next(iter(node[leaf].keys()))}"
            )
        node[leaf] = value
    except KeyError:
        raise SweepError(
            f"--sweep field {field!r} is not a field of the config; "
            "fields: sfagents/configs/base.py"
        ) from None
    except (TypeError, ValueError) as error:
        raise SweepError(f"--sweep {field}={value!r} is invalid: {error}") from None


def members(base: ml_collections.ConfigDict, axes: list[Axis]) -> list[Member]:
    """The product of the axes over `base`, each validated; raises SweepError or ConfigError."""
    out = []
    for values in itertools.product(*(a.values for a in axes)):
        c = copy.deepcopy(base)
        for axis, value in zip(axes, values, strict=True):
            _assign(c, axis.field, value)
        name = member_name(axes, values)
        overrides = {a.field: v for a, v in zip(axes, values, strict=True)}
        settings = config_lib.validate(c)
        if settings.final_eval_episodes == 0:  # the summary compares the members by it
            raise SweepError(
                f"config.train.final_eval_episodes=0 is invalid in a sweep (member {name}): "
                "allowed an int >= 1"
            )
        out.append(Member(name, overrides, c, settings))
    return out


def _without(data: dict, fields: tuple[str, ...]) -> dict:
    data = copy.deepcopy(data)
    for field in fields:
        *path, leaf = field.split(".")
        node = data
        for part in path:
            node = node[part]
        node.pop(leaf)
    return data


def groups(all_members: list[Member]) -> list[Group]:
    """Members batched by everything but the `BATCHED` fields, in order of first member."""
    by_key: dict[str, list[Member]] = {}
    for m in all_members:
        key = json.dumps(_without(m.config.to_dict(), BATCHED), sort_keys=True)
        by_key.setdefault(key, []).append(m)
    out = []
    for key, ms in by_key.items():
        layout = [(m.name, m.overrides) for m in ms]
        digest = hashlib.sha1(json.dumps([key, layout], sort_keys=True, default=repr).encode())
        out.append(Group(digest.hexdigest()[:12], tuple(ms)))
    return out


def hypers_of(s: config_lib.Settings) -> dict[str, float]:
    """The settings' values of `TRACED_HYPERS`."""
    return {"learner.learning_rate": s.learner.learning_rate, "actor.epsilon": s.epsilon}


def group_slots(group: Group, multiple: int) -> tuple[Slots, list[int]]:
    """The group's slots, member after member, padded to a multiple of `multiple` devices by
    repeating the last slot (padding is computed and dropped); and each member's first slot."""
    parts = [slots_of(m.settings) for m in group.members]
    starts = list(np.cumsum([0] + [len(p.seed) for p in parts[:-1]]).tolist())
    hypers = [hypers_of(m.settings) for m in group.members]
    slots = Slots(
        seed=np.concatenate([p.seed for p in parts]),
        index=np.concatenate([p.index for p in parts]),
        final_seed=np.concatenate([p.final_seed for p in parts]),
        hypers={
            k: np.concatenate(
                [np.full(len(p.seed), h[k], np.float32) for p, h in zip(parts, hypers, strict=True)]
            )
            for k in TRACED_HYPERS
        },
    )
    pad = -len(slots.seed) % multiple
    take = np.concatenate([np.arange(len(slots.seed)), np.full(pad, len(slots.seed) - 1)])
    return _take(slots, take), starts


def _take(slots: Slots, index: np.ndarray) -> Slots:
    return Slots(
        seed=slots.seed[index],
        index=slots.index[index],
        final_seed=slots.final_seed[index],
        hypers={k: v[index] for k, v in slots.hypers.items()},
    )
