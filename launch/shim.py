"""Runs sfagents.launch.<name> as the program, as `python -m sfagents.launch.<name>` would."""

import runpy


def run(name: str) -> None:
    runpy.run_module(f"sfagents.launch.{name}", run_name="__main__", alter_sys=True)
