"""End-to-end tests of the training launcher (`python -m launch.main`), run as subprocesses.

They check the launcher's contract (issue 3 and launch/main.py's docstring):
a run writes its resolved config, one metric row per evaluation point,
checkpoints and results; a killed, stopped or corrupted run resumes to exactly
the results of an uninterrupted one; a finished run is not trained again; a
different config is refused unless --restart; bad input exits 2 with one line
and writes nothing; and member s of a vmapped run equals a separate run seeded
with seed + s.

Every run uses one tiny config (COMMON) so that the runs compile the same
programs; a JAX persistent compilation cache shared by the module's
subprocesses (conftest.py's, or a fresh one) pays each compilation once. Runs
that several tests only read are module-scoped fixtures; a test that changes a
run directory works on a copy of it.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import pathlib
import shutil
import signal
import struct
import subprocess
import sys
import time
import types

import numpy as np
import pytest
from launcher import environment, launch_forked

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = "dqn_w3:quick"  # a shipped config by name
FILE = "dqn_w3.py:quick"  # and by path
# 2 seeds x 8 evaluation points of 10 episodes (500 transitions, 250 updates each), a checkpoint
# every 2 points and the default keep=3: checkpoints 4, 6 and 8 remain on disk.
NUM_EVALS, EVERY_EPISODES, EPISODE_LENGTH, CKPT_EVERY = 8, 10, 50, 2
COMMON = (
    "--config.num_seeds=2",
    f"--config.train.num_episodes={NUM_EVALS * EVERY_EPISODES}",
    f"--config.train.eval_every_episodes={EVERY_EPISODES}",
    "--config.train.eval_episodes=2",
    "--config.train.final_eval_episodes=4",
    f"--config.checkpoint.every_evals={CKPT_EVERY}",
    "--config.actor.num_envs=2",
)
ROW_KEYS = {"transitions", "episodes", "eval_return", "eval_return_ema", "loss", "elapsed_s"}
PER_SEED_KEYS = ("eval_return", "eval_return_ema", "loss", "train_return")
TIMEOUT = 300


# -- running the launcher ------------------------------------------------------------------


@pytest.fixture(scope="module")
def env(tmp_path_factory) -> dict:
    """The subprocesses' environment: the repo on the path, one compilation cache for all.

    The cache is the one the environment names (conftest.py may set one), else a new one.
    """
    env = {
        "JAX_PLATFORMS": "cpu",
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
        **environment(),
    }
    if not env.get("JAX_COMPILATION_CACHE_DIR"):
        env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax_cache"))
    return env


def command(workdir, *overrides, config=CONFIG, common=True) -> list[str]:
    args = [sys.executable, "-m", "launch.main", "--progress=false"]
    if config is not None:
        args.append(f"--config={config}")
    if workdir is not None:
        args.append(f"--workdir={workdir}")
    return args + (list(COMMON) if common else []) + list(overrides)


def launch(env, workdir, *overrides, cwd=ROOT, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        command(workdir, *overrides, **kwargs),
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def start(env, workdir, logs: pathlib.Path, *overrides) -> subprocess.Popen:
    """A run in the background; its output goes to files (a pipe could fill and block it)."""
    logs.mkdir(parents=True, exist_ok=True)
    with open(logs / "stdout", "w") as out, open(logs / "stderr", "w") as err:
        return subprocess.Popen(
            command(workdir, *overrides), cwd=ROOT, env=env, stdout=out, stderr=err
        )


def finish(proc: subprocess.Popen, logs: pathlib.Path) -> tuple[int, str, str]:
    rc = proc.wait(timeout=TIMEOUT)
    return rc, (logs / "stdout").read_text(), (logs / "stderr").read_text()


def ok(result: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert result.returncode == 0, f"exit {result.returncode}\n{result.stderr[-4000:]}"
    return result


def read_rows(workdir) -> list[dict]:
    """The complete rows of DIR/metrics.jsonl (a torn last line is not a row)."""
    path = pathlib.Path(workdir, "metrics.jsonl")
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines(keepends=True):
        if not line.endswith("\n"):
            break
        rows.append(json.loads(line))
    return rows


def read_results(workdir) -> dict:
    return json.loads(pathlib.Path(workdir, "results.json").read_text())


def wait_for_rows(proc, workdir, count: int, logs: pathlib.Path, timeout=TIMEOUT) -> int:
    """Polls until metrics.jsonl holds `count` rows; the run must still be going."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rows = len(read_rows(workdir))
        if rows >= count:
            return rows
        if proc.poll() is not None:
            pytest.fail(
                f"the run exited ({proc.returncode}) after {rows} rows before it could be "
                f"interrupted\n{(logs / 'stderr').read_text()[-4000:]}"
            )
        time.sleep(0.01)
    proc.kill()
    pytest.fail(f"no {count} metric rows in {timeout} s")


def steps(workdir) -> list[int]:
    folder = pathlib.Path(workdir, "checkpoints")
    return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit())


def without(items: list[dict] | dict, key: str):
    if isinstance(items, dict):
        return {k: v for k, v in items.items() if k != key}
    return [without(item, key) for item in items]


def assert_same_run(workdir, reference) -> None:
    """Exactly the uninterrupted run's rows and results, wall-clock times aside."""
    rows = read_rows(workdir)
    assert without(rows, "elapsed_s") == without(reference.rows, "elapsed_s")
    assert without(read_results(workdir), "wall_s") == without(reference.results, "wall_s")
    elapsed = [row["elapsed_s"] for row in rows]  # the clock carries on across a resume
    assert elapsed == sorted(elapsed), elapsed


def member(rows: list[dict], s: int) -> dict[str, np.ndarray]:
    """Seed member s's per-seed metrics over the evaluation points."""
    return {key: np.array([row[key][s] for row in rows]) for key in PER_SEED_KEYS}


def assert_same_member(rows_a, s_a: int, rows_b, s_b: int) -> None:
    assert len(rows_a) == len(rows_b)
    a, b = member(rows_a, s_a), member(rows_b, s_b)
    for key in PER_SEED_KEYS:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-5, atol=1e-7, err_msg=key)


def finished_run(env, workdir, *overrides) -> types.SimpleNamespace:
    result = ok(launch(env, workdir, *overrides))
    return types.SimpleNamespace(
        dir=pathlib.Path(workdir),
        result=result,
        rows=read_rows(workdir),
        results=read_results(workdir),
    )


@pytest.fixture(scope="module")
def reference(env, tmp_path_factory):
    """The uninterrupted COMMON run (seed 0, seeds 0 and 1) that the other runs are held to."""
    return finished_run(env, tmp_path_factory.mktemp("reference") / "run")


@pytest.fixture(scope="module")
def single_seed(env, tmp_path_factory):
    """COMMON with num_seeds=1 and seed 1: a separate run of the reference's member 1."""
    folder = tmp_path_factory.mktemp("single_seed")
    return finished_run(env, folder / "seed1", "--config.num_seeds=1", "--config.seed=1")


def copy_run(reference, tmp_path) -> pathlib.Path:
    workdir = tmp_path / "run"
    shutil.copytree(reference.dir, workdir)  # copy2: contents and mtimes
    return workdir


# -- 1. a run end to end -------------------------------------------------------------------


def expected_config() -> dict:
    """configs/dqn_w3.py:quick with COMMON applied, as JSON data."""
    sys.path.insert(0, str(ROOT))
    try:
        from sfagents.configs import dqn_w3
    finally:
        sys.path.remove(str(ROOT))
    config = dqn_w3.get_config("quick")
    for arg in COMMON:
        name, value = arg.removeprefix("--config.").split("=")
        node = config
        *parents, leaf = name.split(".")
        for part in parents:
            node = node[part]
        node[leaf] = type(node[leaf])(value)
    return json.loads(json.dumps(config.to_dict()))


def test_run_writes_config_metrics_checkpoints_and_results(reference):
    workdir, rows, results = reference.dir, reference.rows, reference.results
    assert json.loads((workdir / "config.json").read_text()) == expected_config()

    assert len(rows) == NUM_EVALS
    for k, row in enumerate(rows, start=1):
        assert ROW_KEYS <= set(row), row.keys()
        assert row["transitions"] == k * EVERY_EPISODES * EPISODE_LENGTH
        assert row["episodes"] == k * EVERY_EPISODES
        for key in PER_SEED_KEYS:
            assert isinstance(row[key], list) and len(row[key]) == 2, (key, row[key])
            assert all(isinstance(x, float) and math.isfinite(x) for x in row[key]), (key, row)
        assert math.isfinite(row["elapsed_s"]) and row["elapsed_s"] > 0
    elapsed = [row["elapsed_s"] for row in rows]
    assert elapsed == sorted(elapsed)
    assert any(loss > 0 for row in rows for loss in row["loss"])

    # Every CKPT_EVERY points; the default keep=3 leaves the last three.
    assert steps(workdir) == [4, 6, 8]

    assert results["final_eval_return"] == rows[-1]["eval_return"]
    assert results["final_eval_return_ema"] == rows[-1]["eval_return_ema"]
    assert results["transitions"] == NUM_EVALS * EVERY_EPISODES * EPISODE_LENGTH
    assert results["episodes"] == NUM_EVALS * EVERY_EPISODES
    assert results["num_seeds"] == 2
    assert math.isfinite(results["wall_s"]) and results["wall_s"] >= rows[-1]["elapsed_s"] - 1e-9
    assert np.isclose(results["final"]["mean"], np.mean(rows[-1]["eval_return"]))
    assert json.loads(reference.result.stdout) == results


# -- 2. stopped by SIGINT, SIGTERM, killed by SIGKILL: each time resumed ---------------------


def test_a_run_stopped_by_signals_and_killed_resumes_to_the_uninterrupted_run(
    env, reference, tmp_path
):
    """One run through every way to stop it, resumed after each: SIGINT and SIGTERM write a
    checkpoint where they stop and exit 128 + signum; SIGKILL leaves the last periodic
    checkpoint. The run that finishes equals the uninterrupted one. It writes TensorBoard
    events too, which end as metrics.jsonl's rows, and shows a progress bar."""
    workdir, logs = tmp_path / "run", tmp_path / "logs"
    board = ("--config.train.tensorboard=True", "--progress=true")
    done = 0
    for signum in (signal.SIGINT, signal.SIGTERM):
        proc = start(env, workdir, logs, *board)
        wait_for_rows(proc, workdir, done + 1, logs)
        proc.send_signal(signum)
        rc, _, stderr = finish(proc, logs)
        assert rc == 128 + signum, stderr[-4000:]
        assert f"stopped by signal {int(signum)}" in stderr
        assert "eval return" in stderr and "<" in stderr  # tqdm's time left: elapsed<left
        done = len(read_rows(workdir))
        assert done < NUM_EVALS and not (workdir / "results.json").exists()
        assert done in steps(workdir), "no checkpoint at the point where the run stopped"

    proc = start(env, workdir, logs, *board)
    wait_for_rows(proc, workdir, done + 2, logs)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=TIMEOUT) == -signal.SIGKILL
    assert not (workdir / "results.json").exists()
    assert len(read_rows(workdir)) < NUM_EVALS, "the run finished before it was killed"

    ok(launch(env, workdir, *board))
    assert_same_run(workdir, reference)
    assert_tensorboard_holds(workdir / "tensorboard", read_rows(workdir))


def tensorboard_events(logdir: pathlib.Path) -> dict[tuple[str, int], list[float]]:
    """Every scalar in the event files under `logdir`: (tag, step) -> values written."""
    from tensorboardX.proto import event_pb2

    found: dict[tuple[str, int], list[float]] = {}
    for path in sorted(logdir.rglob("events.out.tfevents.*")):
        data = path.read_bytes()
        at = 0
        while at < len(data):  # TFRecord: length (8), its crc (4), the event, its crc (4)
            (length,) = struct.unpack("<Q", data[at : at + 8])
            event = event_pb2.Event.FromString(data[at + 12 : at + 12 + length])
            at += 16 + length
            for value in event.summary.value:
                found.setdefault((value.tag, event.step), []).append(value.simple_value)
    return found


def assert_tensorboard_holds(logdir: pathlib.Path, rows: list[dict]) -> None:
    """The events are the rows, each once: per seed, their mean, and the shared scalars."""
    events = tensorboard_events(logdir)
    want = {}
    for row in rows:
        t = row["transitions"]
        for key in PER_SEED_KEYS:
            for s, x in enumerate(row[key]):
                want[(f"{key}/seed_{s}", t)] = x
            want[(f"{key}/mean", t)] = float(np.mean(row[key]))
        want[("episodes", t)] = row["episodes"]
        want[("elapsed_s", t)] = row["elapsed_s"]
    for key, x in want.items():
        assert events.get(key) == pytest.approx([x], rel=1e-6, nan_ok=True), key
    # Nothing else (rows cut back on a resume leave no events): a value per seed and their
    # mean for each per-seed metric, one for each shared one.
    count = sum(
        len(v) + 1 if isinstance(v, list) else 1
        for row in rows
        for k, v in row.items()
        if k != "transitions"
    )
    assert sum(map(len, events.values())) == count


# -- 3. a finished run ----------------------------------------------------------------------


def test_finished_run_prints_results_without_training(env, reference, tmp_path):
    """... and not while another process holds its directory (here this one holds its
    lock): that launch exits 2 with one line and touches nothing."""
    import fcntl

    from sfagents.launch.main import lock_path

    workdir = copy_run(reference, tmp_path)
    files = ("metrics.jsonl", "results.json", "config.json")
    before = {name: (workdir / name).read_bytes() for name in files}
    mtimes = {name: (workdir / name).stat().st_mtime_ns for name in files}
    listing = sorted(str(p.relative_to(workdir)) for p in workdir.rglob("*"))

    with open(lock_path(str(workdir)), "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        refused = launch(env, workdir)
    assert refused.returncode == 2, refused.stderr[-4000:]
    (line,) = refused.stderr.strip().splitlines()
    assert "in use by another run" in line and str(workdir) in line
    assert {name: (workdir / name).stat().st_mtime_ns for name in files} == mtimes

    result = ok(launch(env, workdir))
    assert "final_eval_return" in result.stdout
    assert json.loads(result.stdout) == reference.results
    assert {name: (workdir / name).read_bytes() for name in files} == before
    assert {name: (workdir / name).stat().st_mtime_ns for name in files} == mtimes
    assert sorted(str(p.relative_to(workdir)) for p in workdir.rglob("*")) == listing


# -- 4. a different config ------------------------------------------------------------------


def test_different_config_is_refused_then_restart_starts_over(env, reference, tmp_path):
    workdir = copy_run(reference, tmp_path)
    before = {p: p.read_bytes() for p in workdir.rglob("*") if p.is_file()}

    refused = launch(env, workdir, "--config.actor.epsilon=0.2")
    assert refused.returncode == 2, refused.stderr[-4000:]
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1, refused.stderr
    assert "actor.epsilon" in lines[0] and "0.2" in lines[0], lines[0]
    assert "--restart" in lines[0]
    assert "final_eval_return" not in refused.stdout
    assert {p: p.read_bytes() for p in workdir.rglob("*") if p.is_file()} == before

    # --restart with a bad value is refused before anything of the old run is discarded.
    bad = launch(env, workdir, "--config.actor.epsilon=1.5", "--restart")
    assert bad.returncode == 2, bad.stderr[-4000:]
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert {p: p.read_bytes() for p in workdir.rglob("*") if p.is_file()} == before

    # --restart discards the old run. The new config (seed 1: members seeded 1 and 2) compiles
    # like the old one; its member 0 is the reference's member 1, which it can only be if the
    # run started from scratch rather than from the old checkpoints.
    restarted = ok(launch(env, workdir, "--config.seed=1", "--restart"))
    assert "final_eval_return" in restarted.stdout
    assert json.loads((workdir / "config.json").read_text())["seed"] == 1
    rows = read_rows(workdir)
    assert [row["episodes"] for row in rows] == [row["episodes"] for row in reference.rows]
    assert_same_member(rows, 0, reference.rows, 1)
    assert read_results(workdir)["final_eval_return"] == rows[-1]["eval_return"]


# -- 5. a corrupt latest checkpoint ---------------------------------------------------------


def test_corrupt_latest_checkpoint_falls_back_to_the_previous_one(env, reference, tmp_path):
    workdir = copy_run(reference, tmp_path)
    (workdir / "results.json").unlink()
    latest = steps(workdir)[-1]
    for path in (workdir / "checkpoints" / str(latest)).rglob("*"):
        if path.is_file():
            path.write_bytes(b"garbage")

    result = launch(env, workdir)
    assert f"checkpoint {latest}" in result.stderr and "does not restore" in result.stderr
    ok(result)
    assert_same_run(workdir, reference)


# -- 6. bad command lines -------------------------------------------------------------------

# (id, arguments, strings the one line must contain); a case gives its own --config or none.
# No case gets COMMON, so that each bad value is the only one for its field.
BAD_INPUT = [
    ("unknown_field", ["--config.nope=1"], ["nope", "1"]),
    ("unknown_nested_field", ["--config.actor.nope=1"], ["actor.nope", "1"]),
    ("unknown_flag", ["--nope=1"], ["nope"]),
    ("int_not_a_number", ["--config.num_seeds=abc"], ["num_seeds", "abc"]),
    ("int_given_a_float", ["--config.num_seeds=1.5"], ["num_seeds", "1.5"]),
    ("float_not_a_number", ["--config.actor.epsilon=abc"], ["actor.epsilon", "abc"]),
    ("epsilon_above_1", ["--config.actor.epsilon=1.5"], ["actor.epsilon", "1.5"]),
    ("epsilon_nan", ["--config.actor.epsilon=nan"], ["actor.epsilon", "nan"]),
    ("learning_rate_negative", ["--config.learner.learning_rate=-1"], ["learning_rate", "-1"]),
    ("num_seeds_zero", ["--config.num_seeds=0"], ["num_seeds", "0"]),
    ("unknown_task", ["--config.env.kwargs.task=foo"], ["env.kwargs.task", "foo"]),
    ("unknown_env", ["--config.env.name=no_such_env"], ["env.name", "no_such_env", "scavenger"]),
    (
        "env_module_missing",
        ["--config.env.name=no_such_pkg.envs:make"],
        ["env.name", "no_such_pkg.envs"],
    ),
    ("w_wrong_length", ["--config.env.w=(1.0,2.0,3.0)"], ["env.w", "3.0"]),
    ("eval_not_a_divisor", ["--config.train.eval_every_episodes=7"], ["eval_every_episodes", "7"]),
    ("bad_config_argument", [f"--config={ROOT}/sfagents/configs/dqn_w3.py:quik"], ["quik"]),
    ("bad_argument_of_a_config_named_apart", ["--config", "dqn_w3:quik"], ["quik"]),
    (
        "missing_config_file",
        [f"--config={ROOT}/sfagents/configs/nothere.py"],
        ["configs/nothere.py"],
    ),
    (
        "phi_features_bad_dims",
        [f"--config={ROOT}/sfagents/configs/phi_features.py:dims=25"],
        ["dims", "25", "2, 3, 4"],
    ),
    (
        "phi_features_repeated_dims",
        [f"--config={ROOT}/sfagents/configs/phi_features.py", "--config.phi_learning.dims=(2,2)"],
        ["phi_learning.dims", "(2, 2)"],
    ),
    (
        "phi_features_task_of_another_dimension",
        [
            f"--config={ROOT}/sfagents/configs/phi_features.py",
            "--config.phi_learning.heldout_w=(1.0,)",
        ],
        ["phi_learning.heldout_w", "(1.0,)", "2 finite numbers"],
    ),
    (
        "phi_learning_missing_model",
        [
            f"--config={ROOT}/sfagents/configs/phi_learning.py",
            "--config.phi_learning.model=nowhere",
        ],
        ["phi_learning.model", "nowhere", "not found"],
    ),
    (
        "unknown_job",
        ["--config.job=nope"],
        ["config.job", "'nope'", "'train', 'gpi_eval', 'phi_learning', 'phi_features'"],
    ),
    (
        "omega_hold_argument_zero",
        [f"--config={ROOT}/sfagents/configs/omega.py:quick,library=nowhere,hold=0"],
        ["hold"],
    ),
    (
        "omega_hold_steps_zero",
        [f"--config={ROOT}/sfagents/configs/omega.py:quick", "--config.omega.hold_steps=0"],
        ["omega.hold_steps"],
    ),
    (
        "omega_missing_library",
        [f"--config={ROOT}/sfagents/configs/omega.py:quick,library=nowhere"],
        ["not found", "nowhere"],
    ),
    (
        "gpi_eval_missing_library",
        [
            f"--config={ROOT}/sfagents/configs/gpi_eval.py:figure=5a",
            "--config.gpi_eval.libraries=('a=b',)",
        ],
        ["not found", "gpi_eval.libraries"],
    ),
    ("cpu_devices_zero", ["--cpu_devices=0"], ["cpu_devices", "0"]),
    ("missing_workdir", ["--no-workdir"], ["--workdir"]),
    ("missing_config", ["--no-config"], ["--config"]),
    (
        "num_devices_not_dividing_num_seeds",
        ["--config.num_seeds=3", "--config.num_devices=2"],
        ["num_devices", "2"],
    ),
    (
        "seed_groups_above_a_devices_seeds",
        ["--config.num_seeds=2", "--config.num_devices=2", "--config.train.seed_groups=2"],
        ["train.seed_groups", "2", "allowed 1 to 1"],
    ),
]
BAD_IDS = [case.values[0] if hasattr(case, "values") else case[0] for case in BAD_INPUT]


# Run as plain subprocesses, the Python start-up included: a flag error, a config error and a
# refusal after JAX is imported. The others fork from one start-up (launcher.launch_forked).
PLAIN = {"unknown_flag", "unknown_field", "num_seeds_zero"}


@pytest.fixture(scope="module")
def bad_input_runs(env, tmp_path_factory) -> dict:
    """Every BAD_INPUT case, each run in an empty folder of its own (the config named by
    absolute path); DIR is a folder in it that must not come to exist."""
    folder = tmp_path_factory.mktemp("bad_input")
    commands = {}
    for case in BAD_INPUT:
        name, args, _ = case.values if hasattr(case, "values") else case
        cwd = folder / name
        cwd.mkdir()
        workdir = None if "--no-workdir" in args else cwd / "run"
        config = None if "--no-config" in args else f"{ROOT}/sfagents/configs/{FILE}"
        args = [a for a in args if a not in ("--no-workdir", "--no-config")]
        if any(a == "--config" or a.startswith("--config=") for a in args):
            config = None
        commands[name] = (command(workdir, *args, config=config, common=False)[3:], cwd)

    def plain(name):
        args, cwd = commands[name]
        return subprocess.run(
            [sys.executable, "-m", "launch.main", *args],
            cwd=cwd,
            env=env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )

    with concurrent.futures.ThreadPoolExecutor(max_workers=len(PLAIN)) as pool:
        runs = dict(zip(PLAIN, pool.map(plain, PLAIN), strict=True))
        forked = [name for name in commands if name not in PLAIN]
        results = launch_forked([commands[name] for name in forked], env=env)
    runs.update(zip(forked, results, strict=True))
    return {name: (commands[name][1], runs[name]) for name in commands}


@pytest.mark.parametrize(("name", "args", "names"), BAD_INPUT, ids=BAD_IDS)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(bad_input_runs, name, args, names):
    cwd, result = bad_input_runs[name]
    assert result.returncode == 2, result.stderr[-4000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-4000:]
    for text in names:
        assert text in lines[0], lines[0]
    assert result.stdout == ""
    assert sorted(str(p.relative_to(cwd)) for p in cwd.rglob("*")) == []


# -- 7. seeds -------------------------------------------------------------------------------


def test_different_seeds_give_different_runs(reference, single_seed):
    assert all(len(row["eval_return"]) == 1 for row in single_seed.rows)
    seed0, seed1 = member(reference.rows, 0), member(reference.rows, 1)
    assert seed0["loss"].tolist() != seed1["loss"].tolist()
    assert member(single_seed.rows, 0)["loss"].tolist() != seed0["loss"].tolist()


def test_vmapped_seeds_equal_separate_runs(reference, single_seed):
    """Member 1 of the 2-seed run (seed 0) is the 1-seed run with seed 1: seeds are seed + s,
    and a member's numbers do not depend on how many run beside it."""
    assert_same_member(reference.rows, 1, single_seed.rows, 0)
    assert single_seed.results["transitions"] == reference.results["transitions"]
