"""Wall time of the one-command reproduction, with a per-run breakdown (issue 7's targets).

  python -m bench.reproduce_time --scale=quick --repeats=3
  python -m bench.reproduce_time --scale=quick --repeats=3 --schedules=2x1,1x2 --cache=cold

Each repeat runs `python -m launch.reproduce --scale=S` into a fresh directory,
once per schedule ("JxD": J runs at a time, D CPU devices each; the default
2x1 against the baseline 1x2, one run at a time on both devices), alternating
schedules so both see the same machine load. `--cache=cold` gives every
repeat an empty JAX compilation cache (a fresh machine); `warm` shares one
cache that the first, untimed, repeat fills (a second `make run`). Prints the
median total and, per run, the median of its wall time.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from absl import app, flags

_SCALE = flags.DEFINE_string("scale", "quick", "Reproduction scale.")
_REPEATS = flags.DEFINE_integer("repeats", 3, "Timed repeats per schedule.")
_SCHEDULES = flags.DEFINE_list("schedules", ["2x1", "1x2"], "JxD: J runs at a time, D devices.")
_CACHE = flags.DEFINE_enum("cache", "cold", ["cold", "warm"], "JAX compilation cache.")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def once(scale: str, schedule: str, cache: str) -> tuple[float, dict]:
    jobs, devices = schedule.split("x")
    with tempfile.TemporaryDirectory(prefix="reproduce-") as tmp:
        env = dict(os.environ, PYTHONPATH=ROOT, JAX_COMPILATION_CACHE_DIR=cache)
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "launch.reproduce",
                f"--scale={scale}",
                f"--workdir={tmp}/repro",
                f"--jobs={jobs}",
                f"--devices={devices}",
            ],
            cwd=ROOT,
            env=env,
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - start
        with open(os.path.join(tmp, "repro", "timings.json")) as f:
            return wall, {name: t["wall_s"] for name, t in json.load(f).items()}


def main(argv):
    del argv
    totals = {s: [] for s in _SCHEDULES.value}
    per_run = {s: {} for s in _SCHEDULES.value}
    with tempfile.TemporaryDirectory(prefix="jax-cache-") as shared:
        if _CACHE.value == "warm":
            once(_SCALE.value, _SCHEDULES.value[0], shared)  # fills the cache, untimed
        for i in range(_REPEATS.value):
            for schedule in _SCHEDULES.value:
                with tempfile.TemporaryDirectory(prefix="jax-cache-") as fresh:
                    cache = shared if _CACHE.value == "warm" else fresh
                    wall, runs = once(_SCALE.value, schedule, cache)
                totals[schedule].append(wall)
                for name, t in runs.items():
                    per_run[schedule].setdefault(name, []).append(t)
                print(f"repeat {i + 1} {schedule}: {wall:.1f} s", flush=True)
    print(f"\nscale {_SCALE.value}, {_CACHE.value} compilation cache, {_REPEATS.value} repeats")
    print("| schedule | median total (s) | min | max |")
    print("|---|---|---|---|")
    for s, walls in totals.items():
        print(f"| {s} | {statistics.median(walls):.1f} | {min(walls):.1f} | {max(walls):.1f} |")
    names = list(per_run[_SCHEDULES.value[0]])
    print("\n| run | " + " | ".join(f"{s} median (s)" for s in _SCHEDULES.value) + " |")
    print("|---|" + "---|" * len(_SCHEDULES.value))
    for name in names:
        cells = [f"{statistics.median(per_run[s].get(name, [0])):.1f}" for s in _SCHEDULES.value]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    app.run(main)
