"""Runs the launchers (`python -m launch.main`, `launch.sweep`: the clone's forwards to
sfagents/launch/) as subprocesses from the repository root."""

import json
import os
import pathlib
import subprocess
import sys
import tempfile

from sfagents.runtime.threefry import LOOP_EMITTERS  # imports no JAX

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# conftest.py's flags, in the tests and in the launchers they start: LLVM at -O0, and XLA's
# CPU backend emitting fusions as plain loops rather than through its MLIR fusion emitters
# (compiles about a third sooner; BENCHMARKS.md).
UNOPTIMISED = f"--xla_backend_optimization_level=0 {LOOP_EMITTERS}"


def environment(cpu_devices: int | None = None) -> dict:
    """This process's environment (conftest.py's XLA_FLAGS, device count and compilation
    cache) with the repository on the path; `cpu_devices` replaces the CPU device count."""
    env = dict(os.environ, PYTHONPATH=ROOT)
    if cpu_devices is not None:
        env["JAX_NUM_CPU_DEVICES"] = str(cpu_devices)
    return env


def launch(*args, timeout: int = 300, module: str = "launch.main", env=None):
    """Runs `python -m module args` to the end: a `subprocess.CompletedProcess`."""
    argv, options = _process(module, args, env)
    return subprocess.run(argv, **options, capture_output=True, text=True, timeout=timeout)


def launch_forked(
    commands: list[tuple[list[str], os.PathLike]], module: str = "launch.main", env=None
) -> list[subprocess.CompletedProcess]:
    """Each (args, cwd) of `commands` as `python -m module args` run in cwd, all forked from
    one Python start-up (tests/forked_launches.py): for command lines refused before they
    train, which would otherwise spend most of their time starting Python and JAX."""
    with tempfile.TemporaryDirectory() as folder:
        cases = [
            {
                "module": module,
                "args": [str(a) for a in args],
                "cwd": str(cwd),
                **{out: os.path.join(folder, f"{i}.{out}") for out in ("stdout", "stderr", "rc")},
            }
            for i, (args, cwd) in enumerate(commands)
        ]
        spec = os.path.join(folder, "cases.json")
        with open(spec, "w") as f:
            json.dump(cases, f)
        probe = os.path.join(ROOT, "tests", "forked_launches.py")
        done = subprocess.run(
            [sys.executable, probe, spec], cwd=ROOT, env=env or environment(), timeout=300
        )
        assert done.returncode == 0, "tests/forked_launches.py failed"
        return [
            subprocess.CompletedProcess(
                [module, *case["args"]],
                int(pathlib.Path(case["rc"]).read_text()),
                pathlib.Path(case["stdout"]).read_text(),
                pathlib.Path(case["stderr"]).read_text(),
            )
            for case in cases
        ]


def start(logs: pathlib.Path, *args, module: str = "launch.sweep", env=None) -> subprocess.Popen:
    """`python -m module args` in the background, its output in `logs`.stdout / .stderr
    (files: a pipe could fill and block it)."""
    logs.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{logs}.stdout", "w") as out, open(f"{logs}.stderr", "w") as err:
        argv, options = _process(module, args, env)
        return subprocess.Popen(argv, **options, stdout=out, stderr=err)


def _process(module: str, args, env) -> tuple[list[str], dict]:
    return [sys.executable, "-m", module, *args], {"cwd": ROOT, "env": env or environment()}
