"""Wall time of the one-command reproduction, with a per-run breakdown.

  python -m bench.reproduce_time --scale=quick --repeats=3
  python -m bench.reproduce_time --scale=quick --repeats=3 --schedules=2x1,1x2 --cache=cold
  python -m bench.reproduce_time --scale=quick --schedules=auto --trees=.,/path/to/baseline \
      --keep=/tmp/kept

`--trees` times the same command in other checkouts too (each its own `launch.reproduce`
on its own code, PYTHONPATH and working directory), alternating with this one: the
baseline of a change, measured side by side. `auto` is the reproduction's own schedule.

Each repeat runs `python -m launch.reproduce --scale=S` into a fresh directory,
once per schedule ("JxD": J runs at a time, D CPU devices each; the default
2x1 against the baseline 1x2, one run at a time on both devices), alternating
schedules so both see the same machine load. `--cache=cold` gives every
repeat an empty JAX compilation cache (a fresh machine); `warm` shares one
cache that the first, untimed, repeat fills (a second `make run`). Prints the
median total and, per run, the median of its wall time. `--keep=DIR` saves each
repeat's results.json there and, with several trees, says whether every tree's numbers
are the same (wall-clock fields and the machine's description aside).
"""

from __future__ import annotations

import json
import os
import shutil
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
_TREES = flags.DEFINE_list("trees", ["."], "Checkouts to time, alternating (. is this one).")
_KEEP = flags.DEFINE_string("keep", "", "Folder for each repeat's results.json ('' keeps none).")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def once(
    scale: str, schedule: str, cache: str, tree: str = ".", keep: str = ""
) -> tuple[float, dict]:
    tree = os.path.abspath(os.path.join(ROOT, tree))
    layout = []
    if schedule != "auto":
        jobs, devices = schedule.split("x")
        layout = [f"--jobs={jobs}", f"--devices={devices}"]
    with tempfile.TemporaryDirectory(prefix="reproduce-") as tmp:
        env = dict(os.environ, PYTHONPATH=tree, JAX_COMPILATION_CACHE_DIR=cache)
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "launch.reproduce",
                f"--scale={scale}",
                f"--workdir={tmp}/repro",
                *layout,
            ],
            cwd=tree,
            env=env,
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - start
        if keep:
            os.makedirs(os.path.dirname(keep), exist_ok=True)
            shutil.copyfile(os.path.join(tmp, "repro", "results.json"), keep)
        with open(os.path.join(tmp, "repro", "timings.json")) as f:
            return wall, {name: t["wall_s"] for name, t in json.load(f).items()}


def main(argv):
    del argv
    variants = [(tree, s) for tree in _TREES.value for s in _SCHEDULES.value]
    label = {v: (f"{v[0]}:{v[1]}" if len(_TREES.value) > 1 else v[1]) for v in variants}
    totals = {v: [] for v in variants}
    per_run = {v: {} for v in variants}
    kept = {}
    with tempfile.TemporaryDirectory(prefix="jax-cache-") as shared:
        if _CACHE.value == "warm":
            for tree, schedule in variants:  # fills the cache, untimed
                once(_SCALE.value, schedule, shared, tree)
        for i in range(_REPEATS.value):
            for v in variants:
                with tempfile.TemporaryDirectory(prefix="jax-cache-") as fresh:
                    cache = shared if _CACHE.value == "warm" else fresh
                    keep = ""
                    if _KEEP.value:
                        name = f"{os.path.basename(os.path.abspath(v[0]))}-{v[1]}-{i + 1}.json"
                        keep = os.path.join(os.path.abspath(_KEEP.value), name)
                        kept.setdefault(v[0], []).append(keep)
                    wall, runs = once(_SCALE.value, v[1], cache, v[0], keep)
                totals[v].append(wall)
                for name, t in runs.items():
                    per_run[v].setdefault(name, []).append(t)
                print(f"repeat {i + 1} {label[v]}: {wall:.1f} s", flush=True)
    print(f"\nscale {_SCALE.value}, {_CACHE.value} compilation cache, {_REPEATS.value} repeats")
    print("| variant | median total (s) | min | max |")
    print("|---|---|---|---|")
    for v, walls in totals.items():
        median, low, high = statistics.median(walls), min(walls), max(walls)
        print(f"| {label[v]} | {median:.1f} | {low:.1f} | {high:.1f} |")
    names = list(per_run[variants[0]])
    print("\n| run | " + " | ".join(f"{label[v]} median (s)" for v in variants) + " |")
    print("|---|" + "---|" * len(variants))
    for name in names:
        cells = [f"{statistics.median(per_run[v].get(name, [0])):.1f}" for v in variants]
        print(f"| {name} | " + " | ".join(cells) + " |")
    if len(kept) > 1:
        numbers = {tree: [_numbers(p) for p in paths] for tree, paths in kept.items()}
        first = next(iter(numbers.values()))[0]
        same = all(n == first for runs in numbers.values() for n in runs)
        print(f"\nnumbers: {len(first)} in each results.json; every tree the same: {same}")


def _numbers(path: str) -> dict:
    """A results.json's numbers by path, without its machine and wall-clock fields."""
    with open(path) as f:
        results = json.load(f)
    results.pop("meta", None)
    out = {}

    def walk(node, at):
        if isinstance(node, dict):
            for key, value in node.items():
                if "wall" not in key and "elapsed" not in key:
                    walk(value, f"{at}.{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{at}[{i}]")
        elif isinstance(node, int | float) and not isinstance(node, bool):
            out[at] = node

    walk(results, "")
    return out


if __name__ == "__main__":
    app.run(main)
