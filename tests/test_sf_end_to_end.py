"""A tiny SF library run through the launcher, then the gpi_eval job on it."""

import json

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


def test_sf_library_run_then_gpi_eval(tmp_path):
    run = tmp_path / "sf_12"
    out = launch("--config=configs/sf_library.py:policies=12,quick", f"--workdir={run}", *TINY)
    assert out.returncode == 0, out.stderr[-2000:]
    meta = json.loads((run / "library" / "metadata.json").read_text())
    assert meta["members"][0]["policies"] == [[1.0, 0.0], [0.0, 1.0]]
    assert meta["num_seeds"] == 2 and meta["feature"] == "phi"
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and rows[-1]["transitions"] == 40 * 40

    evaluation = tmp_path / "fig5a"
    out = launch(
        "--config=configs/gpi_eval.py:figure=5a,quick",
        f"--config.gpi_eval.libraries=('Pi12={run / 'library'}',)",
        "--config.gpi_eval.num_episodes=4",
        f"--workdir={evaluation}",
    )
    assert out.returncode == 0, out.stderr[-2000:]
    results = json.loads((evaluation / "results.json").read_text())
    entry = results["sets"]["Pi12"]
    assert len(entry["tasks"]) == 19 and entry["w3"]["n_seeds"] == 2
    assert np.isfinite(entry["task_means"]).all()
    assert (evaluation / "fig5a.png").stat().st_size > 1000


def test_gpi_eval_refuses_a_missing_library(tmp_path):
    out = launch(
        "--config=configs/gpi_eval.py:figure=5a",
        f"--config.gpi_eval.libraries=('Pi12={tmp_path / 'nowhere'}',)",
        f"--workdir={tmp_path / 'out'}",
    )
    assert out.returncode == 2
    assert "not found" in out.stderr and out.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_gpi_eval_set_specs_name_each_sets_libraries_in_order():
    from configs import gpi_eval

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
