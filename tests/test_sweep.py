"""Sweeps (`sfagents.sweep`, `python -m launch.sweep`): axes parse or fail in one line,
members are the product of the axes, batching groups only what can share a program, and a
member of a group equals the same member run alone through `launch.main`."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
from launcher import environment, launch

from sfagents import config, sweep
from sfagents.configs import dqn_w3
from sfagents.trainer import slots_of

CONFIG = "dqn_w3:quick"
TINY = (
    "--config.train.num_episodes=40",
    "--config.train.eval_every_episodes=20",
    "--config.train.final_eval_episodes=10",
    "--config.actor.num_envs=2",
    "--progress=false",
)
AXES = ("--sweep=learner.learning_rate=[3e-4,1e-3]", "--sweep=seed=[0,5]")


# -- axes and members ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "field", "values"),
    [
        ("learner.learning_rate=[1e-4,3e-4,1e-3]", "learner.learning_rate", (1e-4, 3e-4, 1e-3)),
        ("seed=range(3)", "seed", (0, 1, 2)),
        ("seed=range(2, 8, 3)", "seed", (2, 5)),
        ("config.actor.epsilon=[0.1, 0.2]", "actor.epsilon", (0.1, 0.2)),
        ("network.hidden=[(64,), [32, 32]]", "network.hidden", ((64,), (32, 32))),
        ("env.respawn=[true,false]", "env.respawn", (True, False)),
        (
            "regress_w.estimator=['online','closed_form']",
            "regress_w.estimator",
            ("online", "closed_form"),
        ),
    ],
)
def test_axes_parse(text, field, values):
    assert sweep.parse_axis(text) == sweep.Axis(field, values)


@pytest.mark.parametrize(
    "text",
    ["seed", "seed=", "seed=3", "seed=range(a)", "seed=[]", "seed=[1,1]", "a..b=[1]", "seed=[1,"],
)
def test_bad_axes_fail_naming_the_syntax(text):
    with pytest.raises(sweep.SweepError, match="is invalid: allowed"):
        sweep.parse_axis(text)


def test_a_field_swept_twice_fails():
    with pytest.raises(sweep.SweepError, match="given twice"):
        sweep.parse_axes(["seed=[1]", "config.seed=[2]"])


def test_members_are_the_product_first_axis_outermost():
    axes = sweep.parse_axes(["learner.learning_rate=[0.001,0.0003]", "seed=range(2)"])
    members = sweep.members(dqn_w3.get_config("quick"), axes)
    assert [m.name for m in members] == [
        "learning_rate=0.001,seed=0",
        "learning_rate=0.001,seed=1",
        "learning_rate=0.0003,seed=0",
        "learning_rate=0.0003,seed=1",
    ]
    assert members[2].settings.learner.learning_rate == 0.0003 and members[2].settings.seed == 0
    assert members[2].overrides == {"learner.learning_rate": 0.0003, "seed": 0}


def test_unknown_fields_and_bad_values_fail_in_one_line():
    base = dqn_w3.get_config("quick")
    with pytest.raises(sweep.SweepError, match="'learner.lr' is not a field"):
        sweep.members(base, sweep.parse_axes(["learner.lr=[1]"]))
    with pytest.raises(sweep.SweepError, match="'seed.x' is not a field"):
        sweep.members(base, sweep.parse_axes(["seed.x=[1]"]))
    with pytest.raises(sweep.SweepError, match="'network' is a section"):
        sweep.members(base, sweep.parse_axes(["network=[1]"]))
    with pytest.raises(sweep.SweepError, match="seed=0.5 is invalid"):
        sweep.members(base, sweep.parse_axes(["seed=[0.5]"]))
    with pytest.raises(config.ConfigError, match=r"config.learner.learning_rate=-1.0 is invalid"):
        sweep.members(base, sweep.parse_axes(["learner.learning_rate=[1e-3,-1.0]"]))
    # The summary compares members by their final evaluation, so a sweep needs one.
    with pytest.raises(sweep.SweepError, match="final_eval_episodes=0 is invalid in a sweep"):
        sweep.members(base, sweep.parse_axes(["train.final_eval_episodes=[10,0]"]))


def test_groups_batch_seeds_and_traced_hyperparameters_only():
    axes = sweep.parse_axes(
        ["network.hidden=[(8,),(16,)]", "learner.learning_rate=[1e-3,1e-4]", "seed=[0,3]"]
    )
    groups = sweep.groups(sweep.members(dqn_w3.get_config("quick"), axes))
    assert [len(g.members) for g in groups] == [4, 4]
    assert {m.settings.hidden for m in groups[1].members} == {(16,)}
    assert len({g.id for g in groups}) == 2


def test_group_slots_repeat_each_members_own_seeds_and_pad():
    axes = sweep.parse_axes(["learner.learning_rate=[1e-3,1e-4]", "seed=[0,7]"])
    base = dqn_w3.get_config("quick")
    base.num_seeds = 3
    (group,) = sweep.groups(sweep.members(base, axes))
    slots, starts = sweep.group_slots(group, 5)
    assert starts == [0, 3, 6, 9]
    np.testing.assert_array_equal(slots.seed, [0, 1, 2, 7, 8, 9, 0, 1, 2, 7, 8, 9, 9, 9, 9])
    np.testing.assert_array_equal(slots.index, [0, 1, 2] * 4 + [2, 2, 2])
    np.testing.assert_array_equal(slots.final_seed[:6], [10**6] * 3 + [10**6 + 7] * 3)
    lr = slots.hypers["learner.learning_rate"]
    np.testing.assert_array_equal(lr[:12], np.repeat(np.float32([1e-3, 1e-4]), 6))
    alone = slots_of(group.members[1].settings)
    np.testing.assert_array_equal(slots.seed[3:6], alone.seed)
    np.testing.assert_array_equal(slots.final_seed[3:6], alone.final_seed)


# -- the launcher --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("axis", "message"),
    [
        (
            "--sweep=learner.learning_rate=1e-3",
            "error: --sweep='learner.learning_rate=1e-3' is invalid",
        ),
        ("--sweep=learner.lr=[1e-3]", "error: --sweep field 'learner.lr' is not a field"),
    ],
)
def test_bad_sweeps_exit_2_with_one_line_and_write_nothing(tmp_path, axis, message):
    workdir = tmp_path / "sweep"
    result = launch(f"--config={CONFIG}", f"--workdir={workdir}", axis, module="launch.sweep")
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(message), result.stderr
    assert not workdir.exists()


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> pathlib.Path:
    """2 learning rates x 2 seeds of a 2-seed config: one group of 8 slots on 2 devices."""
    workdir = tmp_path_factory.mktemp("sweep") / "dqn"
    result = launch(
        f"--config={CONFIG}", f"--workdir={workdir}", *AXES, *TINY, module="launch.sweep"
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return workdir


def rows_of(workdir) -> list[dict]:
    return [json.loads(line) for line in pathlib.Path(workdir, "metrics.jsonl").open()]


def results_of(workdir) -> dict:
    return json.loads(pathlib.Path(workdir, "results.json").read_text())


def test_a_grouped_member_equals_the_member_run_alone(swept, tmp_path):
    """Member (1e-3, seed 5) of the group against launch.main with those values on one
    device: counts and returns (sums of rewards) exactly, float statistics to rounding."""
    alone = tmp_path / "alone"
    result = launch(
        f"--config={CONFIG}",
        f"--workdir={alone}",
        "--config.learner.learning_rate=1e-3",
        "--config.seed=5",
        "--cpu_devices=1",
        *TINY,
        env=environment(cpu_devices=1),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    member = swept / "learning_rate=0.001,seed=5"
    assert json.loads((member / "config.json").read_text()) == json.loads(
        (alone / "config.json").read_text()
    )
    grouped, single = rows_of(member), rows_of(alone)
    assert len(grouped) == len(single) == 2
    for a, b in zip(grouped, single, strict=True):
        for key in ("transitions", "episodes", "eval_return", "train_return"):
            assert a[key] == b[key], key
        for key in ("loss", "q_mean", "eval_return_ema"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-5, atol=1e-7, err_msg=key)
    a, b = results_of(member), results_of(alone)
    assert a["final_eval"] == b["final_eval"]
    assert a["final_eval_return"] == b["final_eval_return"]


def test_members_differ_and_the_summary_lists_each(swept):
    summary = json.loads((swept / "summary.json").read_text())["members"]
    assert [m["member"] for m in summary] == [
        "learning_rate=0.0003,seed=0",
        "learning_rate=0.0003,seed=5",
        "learning_rate=0.001,seed=0",
        "learning_rate=0.001,seed=5",
    ]
    losses = [rows_of(swept / m["member"])[-1]["loss"] for m in summary]
    assert len({json.dumps(x) for x in losses}) == 4
    assert summary[3]["final_eval"] == {
        k: results_of(swept / summary[3]["member"])["final_eval"][k]
        for k in ("mean", "sem", "n_seeds")
    }
    table = (swept / "summary.md").read_text().splitlines()
    assert len(table) == 2 + 4 and table[-1].startswith("| learning_rate=0.001,seed=5 |")
    assert (swept / "summary.png").stat().st_size > 1000


def test_a_finished_sweep_reprints_its_summary_without_training(swept):
    before = {p: p.stat().st_mtime_ns for p in swept.glob("*/metrics.jsonl")}
    result = launch(f"--config={CONFIG}", f"--workdir={swept}", *AXES, *TINY, module="launch.sweep")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "| learning_rate=0.001,seed=5 |" in result.stdout
    assert "group" not in result.stderr
    assert before == {p: p.stat().st_mtime_ns for p in swept.glob("*/metrics.jsonl")}


def test_a_changed_member_config_is_refused(swept):
    result = launch(
        f"--config={CONFIG}",
        f"--workdir={swept}",
        *AXES,
        *TINY,
        "--config.actor.epsilon=0.2",
        module="launch.sweep",
    )
    assert result.returncode == 2
    assert "actor.epsilon (0.1 -> 0.2)" in result.stderr and "--restart" in result.stderr
