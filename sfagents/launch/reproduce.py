"""One command reproduces the paper: every run the chosen figures need, then one report.

  python -m launch.reproduce --scale=quick|full --workdir=DIR [--figures=5a,7]

Runs go to DIR/runs/<name> (each an ordinary `launch.main` run, its log in
DIR/logs/<name>.log); finished runs are reused and unfinished ones resume, so
rerunning after a stop (Ctrl-C, a crash) picks up where it left off. Then it
writes DIR/REPORT.md, DIR/results.json and the figures' PNGs beside them.
`--jobs` runs that many at a time, each on `--devices` CPU devices (default
cores / jobs). The default is one run per core at the small scales, which are
compile-bound (compilation is single-threaded, so two runs side by side, each
held to its own core, keep both cores busy), and one run at a time on every core at `full`, which is
compute-bound. `--figures` picks some of the figures (default: all but the opt-in
layout comparison; `--figures=all,layout` adds it). Which
runs serve which figure: each figure's module in sfagents/reproduce/; what each scale
changes: sfagents/reproduce/plan.py.
"""

from __future__ import annotations

import json
import os
import platform
import signal
import sys
import time

from absl import app, flags

_SCALE = flags.DEFINE_string(
    "scale", "quick", "full (the protocol's budgets, 10 seeds), quick or tiny."
)
_WORKDIR = flags.DEFINE_string("workdir", None, "Directory of the runs and the report.")
_FIGURES = flags.DEFINE_string(
    "figures",
    "all",
    "Comma-separated figures (5a,5b,6a,6b,7; layout, opt-in), all (every one but the "
    "opt-in ones) or e.g. all,layout.",
)
_JOBS = flags.DEFINE_integer("jobs", 0, "Runs at a time (0: the scale's default).")
_DEVICES = flags.DEFINE_integer("devices", 0, "CPU devices per run (0: cores / jobs).")


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def _check_scale(workdir: str, scale: str) -> None:
    """A directory holds one scale's runs: mixing them would mix budgets in one report."""
    path = os.path.join(workdir, "plan.json")
    if os.path.exists(path):
        with open(path) as f:
            old = json.load(f)["scale"]
        if old != scale:
            fail(
                f"--workdir={workdir} holds a reproduction at --scale={old}; pass --scale={old} "
                "to resume it or another --workdir"
            )


def cpu_name() -> str:
    """The processor's model name (/proc/cpuinfo on Linux): float results can differ in
    the last bits between processors (XLA compiles for the host's), so results say which."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


VERSIONED = ("jax", "jaxlib", "flax", "optax", "orbax-checkpoint", "numpy")


def versions() -> dict:
    """The installed versions of the libraries the numbers depend on (requirements.lock
    pins them; results.json records what actually ran)."""
    from importlib import metadata

    return {name: metadata.version(name) for name in VERSIONED}


def _interrupt(signum, _frame):
    raise KeyboardInterrupt(signum)


def main(argv):
    del argv
    from sfagents import atomic, metrics
    from sfagents.reproduce.plan import SCALES, ReproduceError, chosen, plan
    from sfagents.reproduce.report import collect, draw, report
    from sfagents.reproduce.scheduler import run_jobs

    workdir = _WORKDIR.value
    if not workdir:
        fail("--workdir is required: the directory of the runs and the report")
    cores = os.cpu_count() or 1
    scale = SCALES.get(_SCALE.value)
    jobs = _JOBS.value or (cores if scale is None or scale.side_by_side else 1)
    if jobs < 1 or _DEVICES.value < 0:
        fail(f"--jobs={jobs} and --devices={_DEVICES.value} are invalid: allowed ints >= 1")
    devices = _DEVICES.value or max(1, cores // jobs)
    wanted = tuple(f.strip().lower() for f in _FIGURES.value.split(",") if f.strip())
    runs = os.path.abspath(os.path.join(workdir, "runs"))
    try:
        wanted = tuple(chosen(wanted))
        jobs_planned = plan(_SCALE.value, wanted, runs)
    except ReproduceError as error:
        fail(str(error))
    _check_scale(workdir, _SCALE.value)
    os.makedirs(workdir, exist_ok=True)
    metrics.write_json(
        os.path.join(workdir, "plan.json"),
        {"scale": _SCALE.value, "jobs": [j.name for j in jobs_planned], "figures": list(wanted)},
    )
    timings_path = os.path.join(workdir, "timings.json")
    earlier = {}
    if os.path.exists(timings_path):
        with open(timings_path) as f:
            earlier = json.load(f)
    signal.signal(signal.SIGTERM, _interrupt)
    start = time.time()
    print(f"{len(jobs_planned)} runs in {runs}, {jobs} at a time, {devices} device(s) each")
    try:
        timings = run_jobs(
            jobs_planned,
            runs,
            os.path.join(workdir, "logs"),
            parallel=jobs,
            devices=devices,
        )
    except ReproduceError as error:
        fail(str(error))
    except KeyboardInterrupt:
        print("stopped; rerun the same command to resume", file=sys.stderr)
        return 130
    timings = {
        name: earlier.get(name, t) if t["status"] == "reused" else t for name, t in timings.items()
    }
    metrics.write_json(timings_path, {**earlier, **timings})
    results = collect(runs, wanted)
    results["meta"] = {
        "scale": _SCALE.value,
        "figures": list(wanted),
        "wall_s": round(time.time() - start, 2),
        "machine": f"{platform.machine()}, {cores} cores, {platform.system()}",
        "cpu": cpu_name(),
        "cores": cores,
        "python": platform.python_version(),
        "versions": versions(),
    }
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    draw(runs, workdir, wanted)
    text = report(results, jobs_planned, timings, _SCALE.value, runs)
    path = os.path.join(workdir, "REPORT.md")
    with atomic.replace(path, ".md.tmp") as tmp, open(tmp, "w") as f:
        f.write(text + "\n")
    print(f"report: {os.path.abspath(path)} ({time.time() - start:.0f} s)")
    return 0


def entry() -> None:
    """The installed command (pyproject.toml's [project.scripts])."""
    app.run(main)


if __name__ == "__main__":
    entry()
