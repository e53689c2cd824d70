"""launch.zygote: runs forked from one preloaded process behave like fresh interpreters."""

import os
import signal
import time

import pytest

from launch import zygote as zygote_lib
from sfagents import reproduce


def _env(**extra):
    return dict(os.environ, PYTHONPATH=reproduce.REPO, **extra)


@pytest.fixture(scope="module")
def zygote():
    z = zygote_lib.Zygote(reproduce.REPO, _env())
    yield z
    z.close()


def _log(path) -> str:
    with open(path) as f:
        return f.read()


def test_each_run_gets_its_own_environment_flags_log_and_exit_code(zygote, tmp_path):
    runs = []
    for i, devices in enumerate((1, 3)):
        env = _env(
            PROBE=f"run{i}",
            PROBE_EXIT=str(i + 4),
            XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}",
        )
        log = str(tmp_path / f"run{i}.log")
        runs.append((zygote.start(["--x", str(i)], env, log, module="tests.zygote_probe"), log))
    for i, (run, log) in enumerate(runs):
        assert run.wait() == i + 4
        # The backend starts in the run, so it reads the run's own XLA_FLAGS.
        assert f"devices={(1, 3)[i]} probe=run{i} argv=['--x', '{i}']" in _log(log)


def test_a_run_can_be_held_to_some_cores(zygote, tmp_path):
    log = str(tmp_path / "cores.log")
    core = sorted(os.sched_getaffinity(0))[-1]
    assert zygote.start([], _env(), log, module="tests.zygote_probe", cpus=(core,)).wait() == 0
    assert f"cores=[{core}]" in _log(log)


def test_a_run_that_raises_exits_1_with_its_traceback_in_its_log(zygote, tmp_path):
    log = str(tmp_path / "bad.log")
    assert zygote.start([], _env(), log, module="tests.no_such_module").wait() == 1
    assert "No module named tests.no_such_module" in _log(log)


def test_terminate_signals_the_run(zygote, tmp_path):
    run = zygote.start([], _env(), str(tmp_path / "t.log"), module="tests.zygote_sleeper")
    time.sleep(0.5)
    assert run.poll() is None
    run.terminate()
    assert run.wait() == -signal.SIGTERM
