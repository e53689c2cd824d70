"""Starts `launch.main` runs by forking one process that has already imported JAX and the
framework, instead of a fresh interpreter per run (about 1.7 s of imports each on this
machine; `launch.reproduce` starts 13 runs).

  python -m launch.zygote      # driven by `Zygote` below, one JSON request per line

The zygote imports the libraries but never starts a JAX backend, so each forked run
still reads its own XLA_FLAGS (device count, optimisation level) when it first touches
JAX. A request is {"argv": [...], "env": {...}, "log": path}; the run gets that
environment, its stdout and stderr appended to `log`, and runs `launch.main` as
`__main__` with `argv`. JAX reads its JAX_* environment variables when it is imported,
so they are the zygote's: a `Zygote` is started with the environment of its runs.
Replies: {"pid": N} when a run starts, {"exit": N, "code": C} when it ends (C < 0: killed
by signal -C, as in `subprocess`).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading

from sfagents.runtime.cache import set_compilation_cache_default

# Libraries every run imports; matplotlib for the figures of the GPI evaluations.
PRELOAD = ("jax", "flax.linen", "optax", "orbax.checkpoint", "ml_collections", "matplotlib")
PRELOAD_OWN = ("sfagents.train", "sfagents.phi_learning", "sfagents.gpi_eval", "sfagents.plots")


def _exit_code(status: int) -> int:
    return -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)


def _run(request: dict) -> None:
    """In the forked child: becomes the requested run, then exits with its status."""
    code = 1
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a fresh interpreter
        os.environ.clear()
        os.environ.update(request["env"])
        if request.get("cpus"):
            os.sched_setaffinity(0, request["cpus"])
        log = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        for fd, target in ((null, 0), (log, 1), (log, 2)):
            os.dup2(fd, target)
        module = request.get("module", "launch.main")
        sys.argv = [module, *request["argv"]]
        import runpy

        try:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    except BaseException:  # noqa: BLE001 - the run's own traceback goes to its log
        import traceback

        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def serve() -> None:
    """The zygote: preloads, then forks a run per request until stdin closes."""
    set_compilation_cache_default()
    import importlib

    for name in PRELOAD + PRELOAD_OWN:
        importlib.import_module(name)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the runs, one by one
    out = sys.stdout
    children: set[int] = set()
    stdin_open = True
    while stdin_open or children:
        if stdin_open and select.select([sys.stdin], [], [], 0.05)[0]:
            line = sys.stdin.readline()
            if not line:
                stdin_open = False
            else:
                pid = os.fork()
                if pid == 0:
                    _run(json.loads(line))
                children.add(pid)
                out.write(json.dumps({"pid": pid}) + "\n")
                out.flush()
        elif not stdin_open:
            select.select([], [], [], 0.05)
        for pid in list(children):
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                children.discard(pid)
                out.write(json.dumps({"exit": pid, "code": _exit_code(status)}) + "\n")
                out.flush()


class Run:
    """A forked run, with the part of `subprocess.Popen` that `run_jobs` uses."""

    def __init__(self, zygote: Zygote, pid: int):
        self.zygote, self.pid, self.returncode = zygote, pid, None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self.zygote.exits.get(self.pid)
        return self.returncode

    def terminate(self) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass

    def wait(self) -> int:
        with self.zygote.changed:
            self.zygote.changed.wait_for(lambda: self.poll() is not None or self.zygote.gone)
        if self.returncode is None:
            raise RuntimeError(f"the zygote stopped before run {self.pid} ended")
        return self.returncode


class Zygote:
    """The parent's handle: `start` a run, `close` when no more will start."""

    def __init__(self, cwd: str, env: dict):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "launch.zygote"],
            cwd=cwd,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self.exits: dict[int, int] = {}
        self.pids: list[int] = []
        self.gone = False
        self.changed = threading.Condition()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        try:
            for line in self.proc.stdout:
                try:
                    reply = json.loads(line)
                except json.JSONDecodeError:  # a library printed on the zygote's stdout
                    sys.stderr.write(line)
                    continue
                with self.changed:
                    if "pid" in reply:
                        self.pids.append(reply["pid"])
                    elif "exit" in reply:
                        self.exits[reply["exit"]] = reply["code"]
                    self.changed.notify_all()
        finally:
            with self.changed:
                self.gone = True
                self.changed.notify_all()

    def start(
        self, argv: list[str], env: dict, log: str, module: str = "launch.main", cpus=()
    ) -> Run:
        """Forks `python -m module *argv` with `env`, its output appended to `log`, on the
        CPU cores `cpus` (all when empty)."""
        request = {"argv": argv, "env": env, "log": log, "module": module, "cpus": list(cpus)}
        with self.changed:
            started = len(self.pids)
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
            self.changed.wait_for(lambda: len(self.pids) > started or self.gone)
            if self.gone:
                raise RuntimeError("the zygote stopped; see the log of the run it was starting")
            return Run(self, self.pids[started])

    def close(self) -> None:
        """No more runs: the zygote exits once its runs have ended."""
        if self.proc.stdin and not self.proc.stdin.closed:
            self.proc.stdin.close()
        self.proc.wait()


if __name__ == "__main__":
    serve()
