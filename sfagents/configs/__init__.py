"""The experiment configs that ship with sfagents: one file each, which ml_collections'
config flag loads. A launcher's `--config` names one by name (`--config=dqn_w3:quick`) or
any config file by path (`--config=my_configs/exp.py:quick`); `resolve` does the naming.
"""

from __future__ import annotations

import os

DIR = os.path.dirname(os.path.abspath(__file__))


def names() -> list[str]:
    """The shipped configs' names (base.py holds the fields they share, and is no config)."""
    return sorted(
        f[:-3] for f in os.listdir(DIR) if f.endswith(".py") and f[0] != "_" and f != "base.py"
    )


def path(name: str) -> str:
    """The file of the shipped config `name`."""
    return os.path.join(DIR, f"{name}.py")


def resolve(value: str) -> str:
    """`--config`'s value `FILE[:ARG]` with a shipped config's name replaced by its path.

    A FILE that exists is a path and stays. Otherwise NAME, NAME.py and configs/NAME.py
    (where a clone kept them before they shipped) name the shipped config NAME. Anything
    else stays too, for the flag to refuse as a missing file.
    """
    file, sep, arg = value.partition(":")
    if os.path.exists(file):
        return value
    name = file.removeprefix("configs/").removesuffix(".py")
    return path(name) + sep + arg if name in names() else value
