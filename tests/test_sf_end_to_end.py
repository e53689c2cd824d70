"""A tiny SF library run through the launcher, then the gpi_eval job on it."""

import json
import shutil

import numpy as np
import pytest
from launcher import launch

TINY = [
    "--config.num_seeds=2",
    "--config.train.num_episodes=40",
    "--config.train.eval_every_episodes=20",
    "--config.train.eval_episodes=2",
    "--config.actor.num_envs=2",
    "--progress=false",
]


@pytest.fixture(scope="module")
def sf_library(tmp_path_factory):
    """A tiny sf_12 run through the launcher: its directory."""
    run = tmp_path_factory.mktemp("sf") / "sf_12"
    out = launch("--config=sf_library:policies=12,quick", f"--workdir={run}", *TINY)
    assert out.returncode == 0, out.stderr[-2000:]
    return run


def gpi_eval(sf_library, workdir, *overrides):
    return launch(
        "--config=gpi_eval:figure=5a,quick",
        f"--config.gpi_eval.libraries=('Pi12={sf_library / 'library'}',)",
        "--config.gpi_eval.num_episodes=4",
        f"--workdir={workdir}",
        *overrides,
    )


@pytest.fixture(scope="module")
def evaluation(sf_library, tmp_path_factory):
    """gpi_eval of that library: its directory and the command's output."""
    workdir = tmp_path_factory.mktemp("gpi_eval") / "fig5a"
    out = gpi_eval(sf_library, workdir)
    assert out.returncode == 0, out.stderr[-2000:]
    return workdir, out


def test_sf_library_run_then_gpi_eval(sf_library, evaluation):
    run = sf_library
    meta = json.loads((run / "library" / "metadata.json").read_text())
    assert meta["members"][0]["policies"] == [[1.0, 0.0], [0.0, 1.0]]
    assert meta["num_seeds"] == 2 and meta["feature"] == "phi"
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and rows[-1]["transitions"] == 40 * 40

    workdir, out = evaluation
    results = json.loads((workdir / "results.json").read_text())
    entry = results["sets"]["Pi12"]
    assert len(entry["tasks"]) == 19 and entry["w3"]["n_seeds"] == 2
    assert np.isfinite(entry["task_means"]).all()
    assert (workdir / "fig5a.png").stat().st_size > 1000
    assert out.stdout.startswith("Pi12: w3 ")


def test_gpi_eval_is_a_job_like_train_finished_refused_if_changed_restarted(
    sf_library, evaluation, tmp_path
):
    """A finished evaluation prints its results and evaluates nothing again; a changed
    config is refused in one line naming the field, as a training run's is, until --restart."""
    workdir = tmp_path / "fig5a"
    shutil.copytree(evaluation[0], workdir)  # contents and mtimes
    files = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in workdir.iterdir()}

    again = gpi_eval(sf_library, workdir)
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stdout == evaluation[1].stdout.replace(str(evaluation[0]), str(workdir))
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in workdir.iterdir()} == files

    refused = gpi_eval(sf_library, workdir, "--config.gpi_eval.num_episodes=5")
    assert refused.returncode == 2, refused.stderr[-2000:]
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and refused.stdout == "", refused.stderr
    assert "gpi_eval.num_episodes (4 -> 5)" in lines[0] and "--restart" in lines[0]
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in workdir.iterdir()} == files

    restarted = gpi_eval(sf_library, workdir, "--config.gpi_eval.num_episodes=5", "--restart")
    assert restarted.returncode == 0, restarted.stderr[-2000:]
    assert json.loads((workdir / "results.json").read_text())["num_episodes"] == 5
    assert json.loads((workdir / "config.json").read_text())["gpi_eval"]["num_episodes"] == 5


def test_gpi_eval_set_specs_name_each_sets_libraries_in_order():
    from sfagents.configs import gpi_eval

    libraries = lambda figure, sets: dict(  # noqa: E731
        pair.split("=", 1)
        for pair in gpi_eval.get_config(f"figure={figure},root=R,sets={sets}").gpi_eval.libraries
    )
    assert libraries("6a", "trained")["Pi34"] == "R/sf_34/library"
    assert libraries("6b", "grown")["Pi42"] == "R/sf_4/library+R/sf_2/library"
    cut = libraries("6b", "cut")
    assert cut["Pi4"] == "R/sf_34/library[1]"
    assert cut["Pi425"] == "R/sf_34/library[1]+R/sf_12/library[1]+R/sf_5/library"
    # a library's policies are one part, where its first one is: its network runs once
    assert cut["Pi42513"] == "R/sf_34/library[1,0]+R/sf_12/library[1,0]+R/sf_5/library"
    assert libraries("6a", "cut") == {
        "Pi12": "R/sf_12/library[0,1]",
        "Pi34": "R/sf_34/library[0,1]",
        "Pi5": "R/sf_5/library",
    }
    with pytest.raises(ValueError, match="sets='mixed' is invalid: allowed"):
        gpi_eval.get_config("figure=6a,sets=mixed")
