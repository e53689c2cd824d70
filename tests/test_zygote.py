"""launch.zygote: runs forked from one preloaded process behave like fresh interpreters."""

import os
import signal
import time

from launch import zygote as zygote_lib
from sfagents import reproduce


def _env(**extra):
    return dict(os.environ, PYTHONPATH=reproduce.REPO, **extra)


def test_each_run_gets_its_own_environment_flags_log_and_exit_code(tmp_path):
    z = zygote_lib.Zygote(reproduce.REPO, _env())
    try:
        runs = []
        for i, devices in enumerate((1, 3)):
            env = _env(
                PROBE=f"run{i}",
                PROBE_EXIT=str(i + 4),
                XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}",
            )
            log = str(tmp_path / f"run{i}.log")
            runs.append((z.start(["--x", str(i)], env, log, module="tests.zygote_probe"), log))
        for i, (run, log) in enumerate(runs):
            assert run.wait() == i + 4
            with open(log) as f:
                text = f.read()
            # The backend starts in the run, so it reads the run's own XLA_FLAGS.
            assert f"devices={(1, 3)[i]} probe=run{i} argv=['--x', '{i}']" in text
    finally:
        z.close()


def test_a_run_can_be_held_to_some_cores(tmp_path):
    z = zygote_lib.Zygote(reproduce.REPO, _env())
    try:
        log = str(tmp_path / "cores.log")
        core = sorted(os.sched_getaffinity(0))[-1]
        run = z.start([], _env(), log, module="tests.zygote_probe", cpus=(core,))
        assert run.wait() == 0
        with open(log) as f:
            assert f"cores=[{core}]" in f.read()
    finally:
        z.close()


def test_a_run_that_raises_exits_1_with_its_traceback_in_its_log(tmp_path):
    z = zygote_lib.Zygote(reproduce.REPO, _env())
    try:
        log = str(tmp_path / "bad.log")
        run = z.start([], _env(), log, module="tests.no_such_module")
        assert run.wait() == 1
        with open(log) as f:
            assert "No module named tests.no_such_module" in f.read()
    finally:
        z.close()


def test_terminate_signals_the_run(tmp_path):
    z = zygote_lib.Zygote(reproduce.REPO, _env())
    try:
        env = _env(PROBE_EXIT="0")
        run = z.start(["-c"], env, str(tmp_path / "t.log"), module="tests.zygote_sleeper")
        time.sleep(0.5)
        assert run.poll() is None
        run.terminate()
        assert run.wait() == -signal.SIGTERM
    finally:
        z.close()
