"""Sweep throughput: the same members on 1 device, 2 devices (1 process), 2 processes x 1 device.

  PYTHONPATH=. .venv/bin/python -m bench.sweep_throughput --repeats=3

Members: 4 learning rates x 2 seeds of Q-learning on w3 (sfagents/configs/dqn_w3.py,
one seed each), 2,000 episodes of 50 steps per member (10^5 transitions),
evaluated every 500: one group of 8 slots, 4 chunks. Each run is
`python -m launch.sweep` in fresh processes and directory; throughput is the
transitions of chunks 2..4 over all 8 members divided by the time between the
first and the last metric row (so the first chunk's compile is left out;
evaluation and the final checkpoint are in). `wall` is the whole command,
start-up and compiles included. Medians over repeats.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time

from absl import app, flags

_REPEATS = flags.DEFINE_integer("repeats", 3, "Timed repeats (median reported).")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EPISODES, EVERY, LENGTH = 2000, 500, 50
ARGS = (
    "--config=dqn_w3",
    "--sweep=learner.learning_rate=[1e-4,3e-4,1e-3,3e-3]",
    "--sweep=seed=[0,1]",
    "--config.num_seeds=1",
    f"--config.train.num_episodes={EPISODES}",
    f"--config.train.eval_every_episodes={EVERY}",
    "--config.train.final_eval_episodes=10",
    "--config.checkpoint.every_evals=4",
    "--progress=false",
)
SLOTS = 8


def _env(devices: int) -> dict:
    env = dict(os.environ, JAX_NUM_CPU_DEVICES=str(devices))
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_once(devices: int, processes: int) -> dict:
    """One sweep in fresh processes: its steady transitions/s and its wall time."""
    workdir = tempfile.mkdtemp(prefix="sweep_bench_")
    cluster = []
    if processes > 1:
        cluster = [f"--coordinator_address=127.0.0.1:{_port()}", f"--num_processes={processes}"]
    start = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "launch.sweep", *ARGS, f"--workdir={workdir}", *cluster]
            + ([f"--process_id={i}"] if processes > 1 else []),
            cwd=ROOT,
            env=_env(devices),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(processes)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=1200)
        if proc.returncode:
            raise RuntimeError(f"sweep exited {proc.returncode}: {err[-2000:]}")
    wall = time.perf_counter() - start
    with open(os.path.join(workdir, "learning_rate=0.001,seed=0", "metrics.jsonl")) as f:
        rows = [json.loads(line) for line in f]
    steady = rows[-1]["elapsed_s"] - rows[0]["elapsed_s"]
    transitions = (len(rows) - 1) * EVERY * LENGTH * SLOTS
    return {"transitions_per_s": transitions / steady, "wall_s": wall}


def main(argv):
    del argv
    settings = {
        "1 device": (1, 1),
        "2 devices, 1 process": (2, 1),
        "2 processes x 1 device": (1, 2),
    }
    medians = {}
    for name, (devices, processes) in settings.items():
        runs = [run_once(devices, processes) for _ in range(_REPEATS.value)]
        rates = [r["transitions_per_s"] for r in runs]
        medians[name] = statistics.median(rates)
        print(
            f"{name}: {medians[name]:,.0f} transitions/s (median of {len(runs)}: "
            + ", ".join(f"{x:,.0f}" for x in rates)
            + f"); wall {statistics.median(r['wall_s'] for r in runs):.1f} s",
            flush=True,
        )
    base = medians["1 device"]
    print("ratios to 1 device: " + ", ".join(f"{k} {v / base:.2f}x" for k, v in medians.items()))


if __name__ == "__main__":
    app.run(main)
