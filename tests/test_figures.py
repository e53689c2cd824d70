"""Figures and curve analysis from run directories written by hand."""

import json

import numpy as np
import pytest

from sfagents import figures, metrics


def fake_run(path, values, key="eval_return"):
    """A run directory whose rows hold `values` [points, seeds] at 500 transitions per point."""
    path.mkdir()
    rows = [
        {
            "transitions": 500 * (i + 1),
            "episodes": 10 * (i + 1),
            key: list(map(float, v)),
            "eval_return_ema": list(map(float, v)),
        }
        for i, v in enumerate(values)
    ]
    metrics.write_rows(str(path / "metrics.jsonl"), rows)
    return str(path)


def test_curve_is_the_mean_and_sem_over_seeds(tmp_path):
    run = fake_run(tmp_path / "a", [[1.0, 3.0], [2.0, 6.0]])
    x, mean, sem = figures.curve(run)
    np.testing.assert_array_equal(x, [500, 1000])
    np.testing.assert_allclose(mean, [2.0, 4.0])
    np.testing.assert_allclose(
        sem, [np.std([1, 3], ddof=1) / np.sqrt(2), np.std([2, 6], ddof=1) / np.sqrt(2)]
    )


@pytest.mark.parametrize("level, expected", [(1.0, 500), (2.5, 1000), (3.0, 1500), (9.0, None)])
def test_transitions_to_reach_is_the_first_point_at_the_level(tmp_path, level, expected):
    run = fake_run(tmp_path / "a", [[1.0, 1.0], [3.0, 2.0], [2.0, 4.0]])  # means 1, 2.5, 3
    assert figures.transitions_to_reach(run, level) == expected


def test_fig7_and_fig5_write_pngs(tmp_path):
    omega = fake_run(tmp_path / "omega", [[1.0, 2.0], [3.0, 4.0]])
    (tmp_path / "omega" / "fixed_w.json").write_text(
        json.dumps({"1,1": {"mean": 2.0, "sem": 0.1, "n_seeds": 2}})
    )
    dqn = fake_run(tmp_path / "dqn", [[0.0, 1.0], [1.0, 2.0]])
    for path in figures.fig7(omega, dqn, str(tmp_path / "out")):
        assert (tmp_path / "out").joinpath(path.rsplit("/", 1)[1]).stat().st_size > 1000
    gpi = tmp_path / "gpi"
    gpi.mkdir()
    (gpi / "results.json").write_text(
        json.dumps({"sets": {"Pi12": {"w3": {"mean": 3.0, "sem": 0.2, "n_seeds": 2}}}})
    )
    assert figures.gpi_true_w(str(gpi)) == (3.0, 0.2)
    out = figures.fig5({"online": omega}, str(tmp_path / "f5.png"), (3.0, 0.2), dqn, max_x=600)
    assert (tmp_path / "f5.png").stat().st_size > 1000 and out.endswith("f5.png")


def test_curve_of_a_missing_run_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no metric rows"):
        figures.curve(str(tmp_path))
