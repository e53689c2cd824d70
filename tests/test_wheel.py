"""`pip install .` (not editable) gives working commands from any directory: the wheel,
installed into a fresh virtualenv, runs a shipped `:quick` config by name."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = (
    "--config.num_seeds=1",
    "--config.train.num_episodes=20",
    "--config.train.eval_every_episodes=10",
    "--config.train.eval_episodes=1",
    "--config.train.final_eval_episodes=2",
    "--config.actor.num_envs=2",
    "--progress=false",
)


def _run(argv, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=300, **kwargs)


def test_the_installed_wheel_runs_a_quick_config_by_name_from_another_directory(tmp_path):
    # The wheel, built from a copy of the sources (pip would build inside the clone).
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(os.path.join(ROOT, name), source)
    shutil.copytree(
        os.path.join(ROOT, "sfagents"),
        source / "sfagents",
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    pip = [sys.executable, "-m", "pip"]
    built = _run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", tmp_path / "dist", source]
    )
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = (tmp_path / "dist").glob("sfagents-*.whl")

    # A fresh virtualenv: the wheel installed into it, its dependencies those of this one
    # (a path entry, not a site directory: this virtualenv's editable sfagents stays out).
    venv = tmp_path / "venv"
    assert _run([sys.executable, "-m", "venv", "--without-pip", venv]).returncode == 0
    python = venv / "bin" / "python"
    installed = _run([*pip, "--python", python, "install", "--no-deps", "--no-index", wheel])
    assert installed.returncode == 0, installed.stderr[-3000:]
    purelib = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
    site = purelib.stdout.strip()
    with open(os.path.join(site, "dependencies.pth"), "w") as f:
        f.write(sysconfig.get_paths()["purelib"] + "\n")

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = _run(
        [python, "-c", "import sfagents; print(sfagents.__file__)"], cwd=elsewhere, env=env
    )
    assert where.stdout.strip().startswith(site), where.stdout + where.stderr

    run = elsewhere / "run"
    trained = _run(
        [venv / "bin" / "sfagents-train", "--config=dqn_w3:quick", f"--workdir={run}", *TINY],
        cwd=elsewhere,
        env=env,
    )
    assert trained.returncode == 0, trained.stderr[-3000:]
    results = json.loads((run / "results.json").read_text())
    assert results["episodes"] == 20 and results["num_seeds"] == 1
    assert json.loads((run / "config.json").read_text())["job"] == "train"

    refused = _run(
        [venv / "bin" / "sfagents-gpi-eval", "--config=dqn_w3:quick", f"--workdir={run}"],
        cwd=elsewhere,
        env=env,
    )
    assert refused.returncode == 2 and "sfagents-train" in refused.stderr.strip().splitlines()[-1]
    # The other commands start and list their own flags (absl's --helpfull, exit status 1).
    for name in ("sweep", "figure", "reproduce", "demo"):
        helped = _run([venv / "bin" / f"sfagents-{name}", "--helpfull"], cwd=elsewhere, env=env)
        assert f"sfagents.launch.{name}:" in helped.stdout, (name, helped.stderr[-2000:])
