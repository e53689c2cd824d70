"""The scheduler: runs a plan's jobs as launcher processes, several at a time.

Each job is a plain subprocess, `python -m sfagents.launch.main ...` of this sfagents
(`plan.SOURCE_DIR` on its path), its output appended to its log. A job whose run
directory has `results.json` is finished and reused; any other resumes from its
checkpoints, so rerunning after a stop (Ctrl-C, a crash) picks up where it left off.

Runs side by side each get their own share of the cores and keep their operations on one
thread (`sfagents.runtime.placement`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from sfagents.reproduce.plan import SOURCE_DIR, Job, ReproduceError
from sfagents.runtime import placement


def finished(runs: str, job: Job) -> bool:
    return os.path.exists(os.path.join(runs, job.name, "results.json"))


def start(
    argv: list[str], env: dict, log: str, cpus=(), module: str = "sfagents.launch.main"
) -> subprocess.Popen:
    """Starts `python -m module *argv` with environment `env`, on
    the CPU cores `cpus` (every core when empty). Its command line, then its stdout and
    stderr, are appended to `log`; its stdin is empty."""
    command = [sys.executable, "-m", module, *argv]
    with open(log, "a") as f:
        f.write(" ".join(command) + "\n")
        f.flush()
        return subprocess.Popen(
            command,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=f,
            stderr=subprocess.STDOUT,
            preexec_fn=placement.pin(cpus),
        )


def run_jobs(
    jobs: list[Job],
    runs: str,
    logs: str,
    parallel: int = 1,
    devices: int = 1,
    echo=print,
) -> dict[str, dict]:
    """Runs the unfinished jobs, up to `parallel` at once, each after the jobs it needs.

    Each is `python -m sfagents.launch.main ... --cpu_devices=devices` (`start`: the caller's
    XLA_FLAGS, the job's own and the side-by-side ones, on the cores of
    `placement.run_cores`), its output in `logs/<name>.log`. A job that
    fails stops new starts; the running ones finish, then `ReproduceError` names the
    failed job and its log. Stopped (KeyboardInterrupt, which the caller raises on
    SIGTERM too), it sends the running ones SIGTERM so that they checkpoint, and waits for
    them. Returns per job {"wall_s", "status": "ran" | "reused"}.
    """
    os.makedirs(logs, exist_ok=True)
    timings = {j.name: {"wall_s": 0.0, "status": "reused"} for j in jobs if finished(runs, j)}
    done = set(timings)
    pending = [j for j in jobs if j.name not in done]
    running: dict[str, tuple[subprocess.Popen, float, tuple]] = {}
    failed: list[str] = []
    path = os.environ.get("PYTHONPATH")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SOURCE_DIR, *([path] if path else [])]))
    try:
        while pending or running:
            ready = [j for j in pending if all(n in done for n in j.needs)]
            while ready and len(running) < parallel and not failed:
                job = ready.pop(0)
                pending.remove(job)
                log = os.path.join(logs, f"{job.name}.log")
                argv = [*job.argv(runs), "--progress=false", f"--cpu_devices={devices}"]
                flags = placement.xla_flags(
                    env.get("XLA_FLAGS", ""), job.xla_flags, parallel=parallel
                )
                job_env = {**env, "XLA_FLAGS": flags} if flags else env
                busy = {c for _, _, cpus in running.values() for c in cpus}
                cpus = placement.run_cores(sorted(os.sched_getaffinity(0)), busy, parallel)
                running[job.name] = (start(argv, job_env, log, cpus), time.time(), cpus)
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
