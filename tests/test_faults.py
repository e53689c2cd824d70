"""The fault matrix (issue 39): each fault a user can meet ends in one line and the exit
status the launchers promise, loses nothing already on disk, and the rerun after the
fault is mended gives the numbers of an uninterrupted run.

  sweeps      the sweep holds its directory's and every member's run lock
  values      non-finite task and policy vectors; learner.data_parallel; weights=FILE
  cluster     a peer that never joins (exit 3 at --peer_timeout), a bad coordinator address
  filesystem  a workdir that is a file or under one, read-only, full (a small tmpfs where
              this process may mount one, as root; the conversion of orbax's error always)
  signals     SIGINT and SIGTERM at start-up and between a library build's iterations
  noise       a broken tensorboardX, a corrupt latest checkpoint: one line, no traceback
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from launcher import ROOT, environment, launch, launch_forked

from sfagents import checkpointing
from sfagents import config as config_lib
from sfagents.checks import ConfigError
from sfagents.configs import base, build_library

QUICK = (
    "--config=dqn_w3:quick",
    "--config.num_seeds=1",
    "--config.train.num_episodes=40",
    "--config.train.eval_every_episodes=10",
    "--config.train.final_eval_episodes=2",
    "--config.actor.num_envs=2",
    "--config.checkpoint.every_evals=1",
    "--progress=false",
)
BUILD = (
    "--config=build_library:env=deep_sea_treasure,method=gpi_ls",
    "--config.num_seeds=1",
    "--config.build.max_policies=4",
    "--config.train.num_episodes=50",
    "--config.train.eval_every_episodes=50",
    "--progress=false",
)


def one_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-3000:]
    return lines[0]


def comparable(path) -> dict:
    """results.json without its clock readings."""
    with open(path) as f:
        r = json.load(f)
    r.pop("wall_s", None)
    for row in [*r.get("curves", []), r.get("final", {})]:
        if isinstance(row, dict):
            row.pop("seconds", None)
    for key in ("elapsed_s",):
        r.pop(key, None)
    return r


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The quick run and the quick build, each run once from start to end."""
    root = tmp_path_factory.mktemp("uninterrupted")
    for name, args in (("run", QUICK), ("build", BUILD)):
        done = launch(*args, f"--workdir={root / name}")
        assert done.returncode == 0, done.stderr[-3000:]
    return root


# -- sweeps --------------------------------------------------------------------------------


def _held(lock: str) -> bool:
    """Whether another process holds the flock on `lock`."""
    if not os.path.exists(lock):
        return False
    fd = os.open(lock, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_a_sweep_holds_its_directory_and_its_members(tmp_path):
    sweep = tmp_path / "sweep"
    args = [*QUICK, "--config.train.num_episodes=200", "--sweep=learner.learning_rate=[3e-4,1e-3]"]
    env = environment(cpu_devices=1)
    with open(tmp_path / "log", "w") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "launch.sweep", *args, f"--workdir={sweep}"],
            cwd=ROOT, env=env, stdout=log, stderr=log,
        )  # fmt: skip
    member = sweep / "learning_rate=0.0003"
    try:
        deadline = time.time() + 120
        while not _held(str(sweep / ".learning_rate=0.0003.lock")):
            assert proc.poll() is None and time.time() < deadline, (tmp_path / "log").read_text()
            time.sleep(0.2)
        (restart,) = launch_forked(
            [([*args, f"--workdir={sweep}", "--restart"], ROOT)], module="launch.sweep", env=env
        )
        run = launch(*QUICK, f"--workdir={member}", env=env)
        assert restart.returncode == 2 and "is in use by another run" in one_line(restart)
        assert run.returncode == 2 and "is in use by another run" in one_line(run)
        assert proc.wait(timeout=300) == 0, (tmp_path / "log").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
    for name in ("learning_rate=0.0003", "learning_rate=0.001"):
        rows = (sweep / name / "metrics.jsonl").read_text().splitlines()
        assert len(rows) == 20  # every evaluation point: nothing cut by the refused restart


# -- values --------------------------------------------------------------------------------


def _validate(**fields):
    c = base.get_config()
    for dotted, value in fields.items():
        node = c
        *path, last = dotted.split("__")
        for part in path:
            node = node[part]
        node[last] = value
    return config_lib.validate(c)


@pytest.mark.parametrize(
    "fields, field",
    [
        ({"agent": "usfa", "usfa__tasks": ((float("inf"), 0.0), (0.0, 1.0))}, "usfa.tasks"),
        ({"agent": "sf", "sf__policies": ((float("nan"), 0.0), (0.0, 1.0))}, "sf.policies"),
        ({"learner__data_parallel": 3}, "learner.data_parallel"),
    ],
)
def test_values_the_config_refuses(fields, field):
    with pytest.raises(ConfigError, match=f"config.{field}=.* is invalid: allowed"):
        _validate(**fields)


def test_a_weights_file_that_is_missing_or_malformed(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"a":')
    shape = tmp_path / "shape.json"
    shape.write_text('[[1, 0], [0, "x"]]')
    cases = [
        (tmp_path / "missing.json", "No such file or directory"),
        (bad, r"not JSON \(Expecting value"),
        (shape, "allowed a JSON list of task vectors"),
    ]
    for path, what in cases:
        with pytest.raises(ValueError, match=rf"weights='{path}' is invalid: {what}"):
            build_library.get_config(f"env=deep_sea_treasure,weights={path}")


# -- cluster -------------------------------------------------------------------------------


def test_a_peer_that_never_joins_and_a_coordinator_without_a_port(tmp_path):
    common = [*QUICK, "--sweep=seed=[0,1]", "--num_processes=2", "--process_id=0"]
    with socket.socket() as probe:  # a port nobody listens on once it is closed
        probe.bind(("localhost", 0))
        port = probe.getsockname()[1]
    start = time.time()
    alone = launch(
        *common, "--peer_timeout=2", f"--coordinator_address=localhost:{port}",
        f"--workdir={tmp_path / 'a'}", module="launch.sweep",
    )  # fmt: skip
    assert alone.returncode == 3 and "not joined within --peer_timeout=2 s" in one_line(alone)
    assert time.time() - start < 60
    (bad,) = launch_forked(
        [([*common, "--coordinator_address=nohost", f"--workdir={tmp_path / 'b'}"], ROOT)],
        module="launch.sweep",
    )
    assert bad.returncode == 2 and "--coordinator_address='nohost' is invalid" in one_line(bad)


# -- filesystem ----------------------------------------------------------------------------


def _mount(path, options: str) -> bool:
    """A tmpfs at `path` with `options`, where this process may mount one."""
    os.makedirs(path, exist_ok=True)
    if os.geteuid() != 0:
        return False
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)])
    return done.returncode == 0


def _unmount(path) -> None:
    subprocess.run(["umount", str(path)], check=False)


def test_a_workdir_that_is_a_file_or_under_one_or_read_only(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("")
    cases = [
        (afile, f"--workdir={afile} is a file"),
        (afile / "run", f"lies under {afile}, which is a file"),
    ]
    readonly = tmp_path / "ro"
    if _mount(readonly, "ro,size=1m"):
        cases.append((readonly / "run", f"{readonly} cannot be written"))
    else:
        os.makedirs(readonly)
        os.chmod(readonly, 0o555)  # not root: permission bits hold
        cases.append((readonly / "run", f"{readonly} cannot be written"))
    try:
        results = launch_forked([([*QUICK, f"--workdir={w}"], ROOT) for w, _ in cases])
    finally:
        _unmount(readonly)
    for result, (_, what) in zip(results, cases, strict=True):
        assert result.returncode == 2 and what in one_line(result)
    assert sorted(os.listdir(tmp_path)) == ["afile", "ro"]  # no lock file left behind


def test_a_full_disk_is_one_line_and_the_rerun_resumes(tmp_path, uninterrupted):
    small = tmp_path / "small"
    if not _mount(small, "size=600k"):
        pytest.skip("no tmpfs can be mounted here (not root): the conversion test below holds")
    try:
        full = launch(*QUICK, f"--workdir={small / 'run'}")
        assert full.returncode == 1, full.stderr[-3000:]
        assert "No space left on device" in one_line(full)
        subprocess.run(["mount", "-o", "remount,size=64m", str(small)], check=True)
        again = launch(*QUICK, f"--workdir={small / 'run'}")
        assert again.returncode == 0, again.stderr[-3000:]
        assert comparable(small / "run" / "results.json") == comparable(
            uninterrupted / "run" / "results.json"
        )
    finally:
        _unmount(small)


def test_orbax_filesystem_errors_become_os_errors():
    wrapped = ValueError("RESOURCE_EXHAUSTED: Error writing ... [os_error_code='28'] [spec]")
    error = checkpointing._os_error(wrapped, "/d")
    assert isinstance(error, OSError) and error.errno == 28 and error.filename == "/d"
    assert checkpointing._os_error(ValueError("other"), "/d").args == ("other",)
    long = ValueError("DATA_LOSS: bad manifest [tensorstore_spec='" + "x" * 2000 + "']")
    assert checkpointing.brief(long) == "DATA_LOSS: bad manifest"


# -- signals -------------------------------------------------------------------------------


def _signalled(tmp_path, workdir, signum, when) -> subprocess.CompletedProcess:
    """The build, sent `signum` at start-up (`when` 0.2 s) or once iteration 0 is recorded."""
    with open(tmp_path / "out", "w") as out, open(tmp_path / "err", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "launch.main", *BUILD, f"--workdir={workdir}"],
            cwd=ROOT, env=environment(), stdout=out, stderr=err,
        )  # fmt: skip
    if when == "start-up":
        time.sleep(0.2)
    else:
        record = workdir / "iterations" / "0" / "record.json"
        while not record.exists() and proc.poll() is None:
            time.sleep(0.05)
    proc.send_signal(signum)
    rc = proc.wait(timeout=300)
    return subprocess.CompletedProcess(
        proc.args, rc, (tmp_path / "out").read_text(), (tmp_path / "err").read_text()
    )


@pytest.mark.parametrize(
    "signum, when", [(signal.SIGTERM, "start-up"), (signal.SIGINT, "build")]
)  # each signal once, each phase once: both take the same paths in either phase
def test_a_signal_stops_a_library_build_in_one_line_and_it_resumes(
    tmp_path, uninterrupted, signum, when
):
    workdir = tmp_path / "build"
    stopped = _signalled(tmp_path, workdir, signum, when)
    assert stopped.returncode == 128 + signum
    assert one_line(stopped) == f"stopped by signal {signum}; rerun the same command to resume"
    again = launch(*BUILD, f"--workdir={workdir}")
    assert again.returncode == 0, again.stderr[-3000:]
    assert comparable(workdir / "results.json") == comparable(
        uninterrupted / "build" / "results.json"
    )


# -- noise ---------------------------------------------------------------------------------


def test_a_broken_tensorboardx_is_one_line_and_writes_nothing(tmp_path):
    fake = tmp_path / "site" / "tensorboardX"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text('raise ImportError("libfoo.so: cannot open")\n')
    env = environment()
    env["PYTHONPATH"] = f"{tmp_path / 'site'}{os.pathsep}{env['PYTHONPATH']}"
    (result,) = launch_forked(
        [([*QUICK, "--config.train.tensorboard=True", f"--workdir={tmp_path / 'run'}"], ROOT)],
        env=env,
    )
    assert result.returncode == 2
    assert "tensorboardX is installed but does not import (ImportError" in one_line(result)
    assert not (tmp_path / "run").exists()


def test_a_corrupt_latest_checkpoint_falls_back_without_tracebacks(tmp_path, uninterrupted):
    workdir = tmp_path / "run"
    done = launch(*QUICK, f"--workdir={workdir}", "--config.checkpoint.keep=3")
    assert done.returncode == 0, done.stderr[-3000:]
    os.remove(workdir / "results.json")
    latest = workdir / "checkpoints" / "4" / "default"
    for dirpath, _, files in os.walk(latest):
        for name in files:
            if dirpath.endswith(os.path.join("ocdbt.process_0", "d")):
                os.remove(os.path.join(dirpath, name))  # the arrays of the latest: gone
    again = launch(*QUICK, f"--workdir={workdir}", "--config.checkpoint.keep=3")
    assert again.returncode == 0, again.stderr[-3000:]
    warning = one_line(again)
    assert "checkpoint 4 in" in warning and "trying the previous one" in warning
    assert len(warning) < 600
    assert comparable(workdir / "results.json") == comparable(
        uninterrupted / "run" / "results.json"
    )


@pytest.mark.parametrize("corruption", ["truncated member array data", "member directory deleted"])
def test_a_corrupt_library_is_one_line(tmp_path, corruption):
    from test_library import CORRUPTIONS, tiny_library

    from sfagents import library

    root = str(tmp_path / "lib")
    library.save(root, tiny_library())
    CORRUPTIONS[corruption](root)
    (result,) = launch_forked(
        [
            (
                [
                    "--config=gpi_eval:figure=5a",
                    f"--config.gpi_eval.libraries=('A={root}',)",
                    f"--workdir={tmp_path / 'eval'}",
                    "--progress=false",
                ],
                ROOT,
            )
        ]
    )
    assert result.returncode == 2 and "is corrupt" in one_line(result)
    assert len(one_line(result)) < 600
