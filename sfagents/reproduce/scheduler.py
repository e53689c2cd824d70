"""The scheduler: runs a plan's jobs as launcher processes, several at a time.

Each job is `python -m launch.main ...`, forked from `launch.zygote` (which has the
libraries imported), its output appended to its log. A job whose run directory has `results.json` is
finished and reused; any other resumes from its checkpoints, so rerunning after a stop
(Ctrl-C, a crash) picks up where it left off.

Runs side by side each get their own share of the cores (`run_cores`) and keep their
operations on one thread (`SIDE_BY_SIDE_XLA_FLAGS`): otherwise XLA's CPU client spreads
each run's matmuls over every core and the runs fight over all of them. The numbers stay
the same (BENCHMARKS.md has the times).
"""

from __future__ import annotations

import os
import sys
import time

from sfagents.reproduce.plan import REPO, Job, ReproduceError

SIDE_BY_SIDE_XLA_FLAGS = "--xla_cpu_multi_thread_eigen=false"


def finished(runs: str, job: Job) -> bool:
    return os.path.exists(os.path.join(runs, job.name, "results.json"))


def run_cores(cores: list[int], busy: set[int], parallel: int) -> tuple[int, ...]:
    """The cores a run starting now gets when `parallel` runs go side by side: an equal
    share of `cores` that no running run holds (`busy`). One run at a time, or more runs
    than cores: () (every core)."""
    share = len(cores) // parallel if parallel > 1 else 0
    free = [c for c in cores if c not in busy]
    return tuple(free[:share]) if share and len(free) >= share else ()


def job_flags(base: str, job: Job, parallel: int) -> str:
    """A job's XLA_FLAGS: `base` (the caller's), the job's own, and, when `parallel` runs go
    side by side, `SIDE_BY_SIDE_XLA_FLAGS`."""
    side = SIDE_BY_SIDE_XLA_FLAGS if parallel > 1 else ""
    return " ".join(f for f in (base, job.xla_flags, side) if f)


def run_jobs(
    jobs: list[Job],
    runs: str,
    logs: str,
    parallel: int = 1,
    devices: int = 1,
    echo=print,
) -> dict[str, dict]:
    """Runs the unfinished jobs, up to `parallel` at once, each after the jobs it needs.

    Each is `python -m launch.main ... --cpu_devices=devices` (XLA_FLAGS from
    `job_flags`, on the cores of `run_cores`), forked from a `launch.zygote` that has
    the libraries imported, its output in `logs/<name>.log`. A job that fails stops new
    starts; the running ones finish, then `ReproduceError` names the failed job and its
    log. Returns per job {"wall_s", "status": "ran" | "reused"}.
    """
    os.makedirs(logs, exist_ok=True)
    timings = {j.name: {"wall_s": 0.0, "status": "reused"} for j in jobs if finished(runs, j)}
    done = set(timings)
    pending = [j for j in jobs if j.name not in done]
    running: dict[str, tuple[object, float, tuple]] = {}
    failed: list[str] = []
    env = dict(os.environ, PYTHONPATH=REPO)
    from launch import zygote as zygote_lib

    zygote = zygote_lib.Zygote(REPO, env) if pending else None
    try:
        while pending or running:
            ready = [j for j in pending if all(n in done for n in j.needs)]
            while ready and len(running) < parallel and not failed:
                job = ready.pop(0)
                pending.remove(job)
                log = os.path.join(logs, f"{job.name}.log")
                argv = [*job.argv(runs), "--progress=false", f"--cpu_devices={devices}"]
                with open(log, "a") as f:
                    f.write(" ".join([sys.executable, "-m", "launch.main", *argv]) + "\n")
                flags = job_flags(env.get("XLA_FLAGS", ""), job, parallel)
                job_env = {**env, "XLA_FLAGS": flags} if flags else env
                busy = {c for _, _, cpus in running.values() for c in cpus}
                cpus = run_cores(sorted(os.sched_getaffinity(0)), busy, parallel)
                running[job.name] = (zygote.start(argv, job_env, log, cpus=cpus), time.time(), cpus)
                echo(f"started {job.name}")
            if failed and not running:
                break
            if not running and pending:  # nothing can start: a dependency is missing
                raise ReproduceError(
                    f"jobs {[j.name for j in pending]} need runs that are not in the plan"
                )
            time.sleep(0.1)
            for name, (proc, started, _) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[name]
                if proc.returncode != 0:
                    failed.append(f"{name} (exit {proc.returncode})")
                    continue
                timings[name] = {"wall_s": round(time.time() - started, 2), "status": "ran"}
                done.add(name)
                echo(f"finished {name} in {timings[name]['wall_s']:.1f} s")
    finally:
        for proc, _, _ in running.values():  # interrupted: let the runs checkpoint and stop
            proc.terminate()
        for proc, _, _ in running.values():
            proc.wait()
        if zygote is not None:
            zygote.close()
    if failed:
        name = failed[0].split(" ")[0]
        raise ReproduceError(
            f"job {failed[0]} failed: {_last_line(os.path.join(logs, name + '.log'))} "
            f"(log: {os.path.join(logs, name + '.log')}); rerun to resume"
        )
    return timings


def _last_line(path: str) -> str:
    with open(path) as f:
        lines = [line.strip() for line in f if line.strip()]
    return lines[-1] if lines else "no output"
