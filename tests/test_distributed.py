"""Sweeps over several processes (`jax.distributed` on 127.0.0.1, gloo collectives): a
killed process stops its peer with one line within the peer timeout, and rerunning the 2
processes x 1 device resumes to the same bytes as 1 process x 2 devices writes without a
stop. Cluster settings resolve from flags, then JAX's and SLURM's variables."""

from __future__ import annotations

import json
import pathlib
import socket
import time

import pytest
from launcher import environment, launch, start

from sfagents import distributed

CONFIG = "configs/dqn_w3.py:quick"  # the path a clone had before configs shipped: a name
# 2 learning rates of a 2-seed config, 8 evaluation points with a checkpoint at each. Programs
# over several processes are compiled anew by each run (JAX's cache does not keep them).
ARGS = (
    f"--config={CONFIG}",
    "--sweep=learner.learning_rate=[3e-4,1e-3]",
    "--config.train.num_episodes=160",
    "--config.train.eval_every_episodes=20",
    "--config.train.final_eval_episodes=10",
    "--config.actor.num_envs=2",
    "--progress=false",
)
MEMBERS = ("learning_rate=0.0003", "learning_rate=0.001")
PEER_TIMEOUT = 5  # seconds a silent peer is waited for; the surviving process waits this long
TIMEOUT = 240


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_pair(workdir: pathlib.Path, logs: pathlib.Path) -> list:
    """The sweep as 2 processes of 1 CPU device each."""
    port = free_port()
    return [
        start(
            logs / f"process{i}",
            *ARGS,
            f"--workdir={workdir}",
            f"--coordinator_address=127.0.0.1:{port}",
            "--num_processes=2",
            f"--process_id={i}",
            f"--peer_timeout={PEER_TIMEOUT}",
            env=environment(cpu_devices=1),
        )
        for i in range(2)
    ]


def finish(procs, logs: pathlib.Path) -> None:
    for i, proc in enumerate(procs):
        rc = proc.wait(timeout=TIMEOUT)
        assert rc == 0, pathlib.Path(f"{logs}/process{i}.stderr").read_text()[-3000:]


def outputs(workdir: pathlib.Path) -> dict:
    """Every member's metric rows and results, wall-clock fields dropped."""
    out = {}
    for name in MEMBERS:
        rows = [json.loads(x) for x in (workdir / name / "metrics.jsonl").open()]
        results = json.loads((workdir / name / "results.json").read_text())
        for row in rows:
            row.pop("elapsed_s")
        results.pop("wall_s")
        out[name] = (rows, results)
    return out


@pytest.fixture(scope="module")
def one_process(tmp_path_factory) -> pathlib.Path:
    workdir = tmp_path_factory.mktemp("one") / "sweep"
    result = launch(
        *ARGS, f"--workdir={workdir}", module="launch.sweep", env=environment(cpu_devices=2)
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return workdir


def test_a_killed_process_stops_its_peer_and_a_rerun_resumes(one_process, tmp_path):
    workdir, logs = tmp_path / "sweep", tmp_path / "logs"
    procs = start_pair(workdir, logs)
    rows = workdir / MEMBERS[0] / "metrics.jsonl"
    deadline = time.monotonic() + TIMEOUT
    while not (rows.exists() and len(rows.read_text().splitlines()) >= 2):
        assert procs[0].poll() is None and time.monotonic() < deadline, "ended before the kill"
        time.sleep(0.05)
    procs[1].kill()
    killed = time.monotonic()
    rc = procs[0].wait(timeout=PEER_TIMEOUT + 30)
    assert time.monotonic() - killed < PEER_TIMEOUT + 10
    assert rc == distributed.EXIT_PEER_LOST
    err = pathlib.Path(f"{logs}/process0.stderr").read_text().strip().splitlines()[-1]
    assert err.startswith("error: process 0: ") and "Rerun the same command" in err, err
    assert len(rows.read_text().splitlines()) < 8  # stopped mid-run

    # The rerun resumes the two processes' checkpoint: the rows before the kill and after it,
    # and the results, are what one process with two devices writes without a stop.
    finish(start_pair(workdir, tmp_path / "logs2"), tmp_path / "logs2")
    assert outputs(workdir) == outputs(one_process)
    assert (workdir / "summary.md").read_text().count("| learning_rate=") == 2


@pytest.mark.parametrize(
    ("flags", "environ", "expected"),
    [
        ((None, None, None), {}, None),
        (("h:1", 2, 1), {}, distributed.Cluster("h:1", 2, 1)),
        (
            (None, None, None),
            {"JAX_COORDINATOR_ADDRESS": "h:2", "JAX_NUM_PROCESSES": "3", "JAX_PROCESS_ID": "2"},
            distributed.Cluster("h:2", 3, 2),
        ),
        (
            (None, None, None),
            {"SFAGENTS_COORDINATOR": "h:3", "SLURM_NTASKS": "4", "SLURM_PROCID": "1"},
            distributed.Cluster("h:3", 4, 1),
        ),
        (
            (None, None, None),
            {"SLURM_NTASKS": "2", "SLURM_PROCID": "0"},
            distributed.Cluster(None, 2, 0),
        ),
        (("h:4", 2, 0), {"JAX_PROCESS_ID": "1"}, distributed.Cluster("h:4", 2, 0)),
    ],
)
def test_the_cluster_resolves_from_flags_then_variables(flags, environ, expected):
    assert distributed.resolve(*flags, environ=environ) == expected


@pytest.mark.parametrize(
    ("flags", "environ", "message"),
    [
        ((None, 2, 0), {}, "--coordinator_address is required"),
        (("h:1", 2, 2), {}, r"--process_id=2 is invalid: allowed 0..1"),
        (("h:1", None, None), {}, "needs --num_processes"),
        ((None, None, None), {"JAX_NUM_PROCESSES": "two"}, "JAX_NUM_PROCESSES='two' is invalid"),
    ],
)
def test_bad_cluster_settings_fail_in_one_line(flags, environ, message):
    with pytest.raises(distributed.DistributedError, match=message):
        distributed.resolve(*flags, environ=environ)


class FakeStore:
    """The distributed client's key-value store, in memory; `down` makes it unreachable."""

    def __init__(self):
        self.data, self.down = {}, False

    def key_value_set(self, key, value, allow_overwrite):
        if self.down:
            raise RuntimeError("UNAVAILABLE: Socket closed")
        self.data[key] = value

    def key_value_try_get(self, key):
        if self.down:
            raise RuntimeError("UNAVAILABLE: Socket closed")
        if key not in self.data:
            raise RuntimeError(f"NOT_FOUND: {key}")
        return self.data[key]


def watch(store, timeout=0.5):
    messages = []
    dog = distributed.Watchdog(store, 0, 2, timeout, on_lost=messages.append)
    dog.start()
    return dog, messages


def test_the_watchdog_reports_a_silent_peer_and_an_unreachable_coordinator():
    store = FakeStore()
    dog, messages = watch(store)
    for beat in range(10):  # a live peer: no report
        store.data["sfagents/heartbeat/1"] = str(beat)
        time.sleep(0.1)
    assert messages == []
    dog._thread.join(timeout=5)  # the peer falls silent
    assert len(messages) == 1 and "process 1 of 2 sent no heartbeat for 0.5 s" in messages[0]

    store.down = True
    dog, messages = watch(store)
    dog._thread.join(timeout=5)
    assert len(messages) == 1 and "the coordinator (process 0) has not answered" in messages[0]


def test_the_private_jax_handles_degrade_where_jax_lacks_them(monkeypatch):
    """runtime.jax_private on a JAX whose private modules are gone (simulated by hiding
    them from the import system): no client, no handler, and a public barrier instead."""
    import sys

    import jax

    from sfagents.runtime import jax_private

    jax.devices()  # JAX loaded, its private modules with it
    lib = sys.modules["jax._src.lib"]
    factory = lib._jax.get_distributed_runtime_client
    with jax_private.fatal_errors_to(print):
        assert lib._jax.get_distributed_runtime_client is not factory
    assert lib._jax.get_distributed_runtime_client is factory
    assert jax_private.distributed_client() is None  # a single process never connects

    with monkeypatch.context() as hidden:
        hidden.setitem(sys.modules, "jax._src.lib", None)
        entered = []
        with jax_private.fatal_errors_to(print):
            entered.append(True)
        assert entered and lib._jax.get_distributed_runtime_client is factory
    monkeypatch.setitem(sys.modules, "jax._src.distributed", None)
    assert jax_private.distributed_client() is None
    distributed.barrier("alone", 1.0)  # JAX's public sync: one process passes at once
    distributed.Watchdog(None, 0, 1, 1.0).stop()  # never started, stops cleanly
