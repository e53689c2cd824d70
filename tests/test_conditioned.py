"""The w-conditioned library-building learner (`library_building/conditioned.py`): its TD
target by hand, its switches, and the job on Deep Sea Treasure (learning, resume, the
library it saves)."""

from __future__ import annotations

import json
import os
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from bandit import POINTS

from sfagents import library
from sfagents.envs import deep_sea_treasure
from sfagents.library_building import builder, conditioned, linear_support

W = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], np.float32)  # the support, 3 slots


class TableNet:
    """psi(s, a, z) read from a table [S, P, A, D]: z must be a row of W (its slot)."""

    @staticmethod
    def apply(params, obs, z):
        slot = jnp.argmin(jnp.abs(z[..., None, :] - W).sum(-1), axis=-1)  # [..., Z]
        state = obs[:, 0].astype(jnp.int32)
        if slot.ndim == 1:  # z [Z, D] shared by the batch
            slot = jnp.broadcast_to(slot, (state.shape[0], slot.shape[0]))
        return params[state[:, None], slot]  # [B, Z, A, D]


def settings(**changes) -> conditioned.Settings:
    base = dict(
        num_envs=2, batch_size=8, updates=1, learning_rate=1e-3, target_every=10,
        capacity=64, learning_starts=0, own_fraction=0.5, share_buffer=True, gpi_act=True,
        gpi_targets=True, resample_w=True, steps=16, epsilon=0.1, epsilon_start=1.0,
        epsilon_decay=8, gamma=0.5, hidden=(8,),
    )  # fmt: skip
    base.update(changes)
    return conditioned.Settings(**base)


def test_td_error_by_hand():
    # two states, 2 actions; at s' = 1 under z = (1, 0): slot 0 (w = (1, 0)) gives
    # q = (1, 0); slot 1 (w = (0, 1)) gives q = (3, 0) at a = 0 with psi (3, 5); slot 2
    # is outside the support (count 2) and would give 9
    table = np.zeros((2, 3, 2, 2), np.float32)
    table[0, 0, 1] = (0.25, 0.5)  # psi(s=0, a=1, z=(1,0)): the value being learned
    table[1, 0] = [(1.0, 7.0), (0.0, 2.0)]
    table[1, 1] = [(3.0, 5.0), (0.0, 0.0)]
    table[1, 2] = [(9.0, 9.0), (9.0, 9.0)]
    batch = {
        "obs": jnp.array([[0.0]]),
        "action": jnp.array([1]),
        "phi": jnp.array([[1.0, -1.0]]),
        "next_obs": jnp.array([[1.0]]),
        "terminated": jnp.array([False]),
    }
    z = jnp.array([[1.0, 0.0]])
    net, params = TableNet(), jnp.asarray(table)
    gpi = conditioned.td_error(net, params, params, batch, z, jnp.asarray(W), 2, settings())
    # GPI: (a', z') = (0, slot 1): phi + 0.5 (3, 5) - (0.25, 0.5)
    np.testing.assert_allclose(gpi[0], [1.0 + 1.5 - 0.25, -1.0 + 2.5 - 0.5])
    own = conditioned.td_error(
        net, params, params, batch, z, jnp.asarray(W), 2, settings(gpi_targets=False)
    )
    # Q-learning on z itself: a' = argmax (1, 0) = 0, psi (1, 7)
    np.testing.assert_allclose(own[0], [1.0 + 0.5 - 0.25, -1.0 + 3.5 - 0.5])
    batch["terminated"] = jnp.array([True])
    end = conditioned.td_error(net, params, params, batch, z, jnp.asarray(W), 2, settings())
    np.testing.assert_allclose(end[0], [1.0 - 0.25, -1.0 - 0.5])


def test_support_q_reads_only_the_support():
    psi = jnp.zeros((3, 2, 2)).at[0, 1].set((1.0, 0.0)).at[2, 0].set((5.0, 5.0))
    q = conditioned.support_q(psi, jnp.array([1.0, 0.0]), 2)
    np.testing.assert_allclose(q, [0.0, 1.0])
    np.testing.assert_allclose(conditioned.support_q(psi, jnp.array([1.0, 0.0]), 3), [5.0, 1.0])


def _state(s, seeds=2, slots=3):
    env = deep_sea_treasure.DeepSeaTreasure()
    return env, conditioned.init(env, env.default_params(), s, seeds, slots, jax.random.key(0))


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_a_seed_that_is_not_active_keeps_its_network_and_buffer():
    s = settings()
    env, state = _state(s)
    before = _leaves((state.params, state.buffer.data))
    w = np.array([[1.0, 0.0], [0.0, 1.0]])
    state = conditioned.train(state, 0, w, [True, False], env, env.default_params(), s)
    after = _leaves((state.params, state.buffer.data))
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a[1], b[1])
    assert any(not np.array_equal(a[0], b[0]) for b, a in zip(before, after, strict=True))
    assert int(state.steps[0]) == 16 and int(state.steps[1]) == 0
    np.testing.assert_array_equal(np.asarray(state.w)[:, 0], w)  # both slots filled


@pytest.mark.parametrize("share", [True, False])
def test_the_buffer_is_kept_across_iterations_only_when_shared(share):
    s = settings(share_buffer=share)
    env, state = _state(s)
    w = np.array([[1.0, 0.0], [1.0, 0.0]])
    for k in range(2):
        state = conditioned.train(state, k, w, [True, True], env, env.default_params(), s)
    assert np.asarray(state.buffer.size).tolist() == ([32, 32] if share else [16, 16])


def test_the_target_network_is_copied_every_target_every_updates():
    s = settings(target_every=8, steps=16)  # 8 steps of 2 envs: 8 updates, one copy
    env, state = _state(s)
    w = np.array([[1.0, 0.0], [0.0, 1.0]])
    state = conditioned.train(state, 0, w, [True, True], env, env.default_params(), s)
    for p, t in zip(_leaves(state.params), _leaves(state.target), strict=True):
        np.testing.assert_array_equal(p, t)
    s = s._replace(steps=8)
    state = conditioned.train(state, 1, w, [True, True], env, env.default_params(), s)
    assert any(
        not np.array_equal(p, t)
        for p, t in zip(_leaves(state.params), _leaves(state.target), strict=True)
    )


def bandit_config(**changes):
    from test_library_building import bandit_config as network_config

    c = network_config()
    c.build.learner = "usfa"
    c.build.usfa.update(
        dict(
            num_envs=4, batch_size=32, learning_rate=1e-2, capacity=8000, learning_starts=0,
            epsilon_start=1.0, epsilon=1.0, target_every=50,
        )
    )  # fmt: skip
    c.build.usfa.update(changes)
    return c


def test_sfols_with_one_conditioned_network_asks_exact_ols_calls_and_resumes(tmp_path):
    """On the bandit psi(s, a, z) = POINTS[a] for every z, so one network learned across
    the build must answer each call as the exact oracle does: SFOLS makes exact OLS's
    calls and ends with the CCS. DIR/library is one "usfa" member whose GPI runs over M
    and scores the last front again; a resume retrains deleted iterations to the same
    numbers, and a changed record stops it."""
    from test_library_building import assert_exact_calls, comparable

    exact = linear_support.ols(
        lambda w: POINTS[np.argmax(POINTS @ w)], 2, tolerance=1e-3, max_iterations=20
    )
    config = bandit_config()
    workdir = str(tmp_path / "build")
    results = builder.run(config, workdir, builder.validate(config), progress=False)
    assert results["learner"] == "usfa"
    assert_exact_calls(results, exact)
    lib = library.load(os.path.join(workdir, "library"))
    assert len(lib.members) == 1 and library.is_usfa(lib.members[0])
    np.testing.assert_allclose(lib.policies[0, : len(exact)], [s.w for s in exact], atol=1e-6)
    weights = np.asarray(results["eval_weights"])
    front = library.value_vectors(lib, weights, jax.random.key(0), 1, 0.99)
    np.testing.assert_allclose(front, results["fronts"], atol=1e-6)

    iterations = os.path.join(workdir, "iterations")
    os.remove(os.path.join(iterations, "2", "record.json"))
    for k in range(3, len(exact)):
        shutil.rmtree(os.path.join(iterations, str(k)))
    os.remove(os.path.join(workdir, "results.json"))
    again = builder.run(config, workdir, builder.validate(config), progress=False)
    assert comparable(again) == comparable(results)

    path = os.path.join(iterations, "1", "record.json")
    with open(path) as f:
        record = json.load(f)
    record["fingerprint"][0] += 1.0
    with open(path, "w") as f:
        json.dump(record, f)
    os.remove(os.path.join(iterations, "2", "record.json"))
    with pytest.raises(RuntimeError, match="retraining iteration 1 on resume"):
        builder.run(config, workdir, builder.validate(config), progress=False)


def test_the_usfa_learner_validates_its_section():
    config = bandit_config(capacity=10)
    with pytest.raises(Exception, match=r"capacity=10 .*multiple of build.usfa.num_envs=4"):
        builder.validate(config)
    config = bandit_config(own_fraction=1.5)
    with pytest.raises(Exception, match="build.usfa.own_fraction=1.5"):
        builder.validate(config)


def test_min_policies_asks_past_the_stopping_rule():
    """With every answer equal linear support has nothing left after the extremes; below
    build.min_policies the builder asks on (a random w where no corner is left)."""
    config = bandit_config()
    config.build.method = "extremes"
    config.build.max_policies = 4
    config.train.num_episodes = config.train.eval_every_episodes = 200
    checked = builder.validate(config)
    assert checked[1].min_policies == 0
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        plain = builder.run(config, d, checked, progress=False)
    config.build.min_policies = 4
    with tempfile.TemporaryDirectory() as d:
        forced = builder.run(config, d, builder.validate(config), progress=False)
    assert len(plain["per_seed"][0]["w"]) == 2 and len(forced["per_seed"][0]["w"]) == 4
    w = np.asarray(forced["per_seed"][0]["w"])
    assert np.allclose(w.sum(1), 1) and np.all(w >= 0)


def test_a_batch_learns_the_new_w_and_every_older_one():
    slots = np.asarray(conditioned.pair_slots(jax.random.key(3), 4000, 1000, 2, 3))
    assert np.all(slots[:1000] == 2)
    counts = np.bincount(slots[1000:], minlength=4)
    assert counts[3] == 0 and np.all(np.abs(counts[:3] / 3000 - 1 / 3) < 0.04)


def test_the_member_repeats_the_last_w_of_the_support_in_its_empty_slots():
    s = settings()
    _, state = _state(s, slots=4)
    state = state._replace(w=jnp.asarray(np.arange(16, dtype=np.float32).reshape(2, 4, 2)))
    member = conditioned.member(state, 2, s, 4)
    np.testing.assert_array_equal(member.policies[:, 2:], member.policies[:, 1:2].repeat(2, 1))
    np.testing.assert_array_equal(member.policies[:, :2], np.asarray(state.w)[:, :2])
    assert member.info["candidates"] == ["tasks"]
