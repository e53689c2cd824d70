"""Runs the launchers (`python -m launch.main`, `launch.sweep`) as subprocesses from the
repository root."""

import os
import pathlib
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# conftest.py's flag: LLVM at -O0, in the tests and in the launchers they start.
UNOPTIMISED = "--xla_backend_optimization_level=0"


def environment(cpu_devices: int | None = None) -> dict:
    """This process's environment (conftest.py's XLA_FLAGS and compilation cache) with the
    repository on the path; `cpu_devices` replaces the CPU device count that conftest.py
    puts in XLA_FLAGS."""
    env = dict(os.environ, PYTHONPATH=ROOT)
    flags = env.get("XLA_FLAGS", "").split()
    if cpu_devices is not None:
        flags = [f for f in flags if "device_count" not in f]
        flags.append(f"--xla_force_host_platform_device_count={cpu_devices}")
    env["XLA_FLAGS"] = " ".join(flags)
    return env


def launch(*args, timeout: int = 300, module: str = "launch.main", env=None):
    """Runs `python -m module args` to the end: a `subprocess.CompletedProcess`."""
    argv, options = _process(module, args, env)
    return subprocess.run(argv, **options, capture_output=True, text=True, timeout=timeout)


def start(logs: pathlib.Path, *args, module: str = "launch.sweep", env=None) -> subprocess.Popen:
    """`python -m module args` in the background, its output in `logs`.stdout / .stderr
    (files: a pipe could fill and block it)."""
    logs.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{logs}.stdout", "w") as out, open(f"{logs}.stderr", "w") as err:
        argv, options = _process(module, args, env)
        return subprocess.Popen(argv, **options, stdout=out, stderr=err)


def _process(module: str, args, env) -> tuple[list[str], dict]:
    return [sys.executable, "-m", module, *args], {"cwd": ROOT, "env": env or environment()}
