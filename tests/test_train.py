"""The training framework against equivalences: sharded = unsharded, vmapped seeds = separate
runs, resumed = uninterrupted, scan = Python loop; and guards (one trace, seeds differ)."""

import dataclasses
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compiles import Compiles

from sfagents import actor, checkpointing, config, parallel, runtime, train
from sfagents.agents import dqn
from sfagents.configs import dqn_w3
from sfagents.envs import wrappers
from sfagents.envs.scavenger import Scavenger
from sfagents.runtime import programs
from sfagents.trainer import Trainer, ema_update

DEFAULT_LEVEL = {"xla_backend_optimization_level": 3}  # an optimised build (LLVM -O3)


def settings(**overrides):
    c = dqn_w3.get_config("quick")
    c.num_seeds = 2
    c.actor.num_envs = 2
    c.train.num_episodes = 40
    c.train.eval_every_episodes = 10
    c.train.eval_episodes = 3
    for name, value in overrides.items():
        node = c
        *path, leaf = name.split(".")
        for part in path:
            node = node[part]
        node[leaf] = value
    return config.validate(c)


def run_chunks(trainer, state, n):
    rows = []
    for _ in range(n):
        state, row = trainer.chunk(state)
        rows.append(jax.device_get(row))
    return state, rows


def leaves(state):
    return [
        np.asarray(jax.random.key_data(x) if checkpointing._is_key(x) else x)
        for x in jax.tree.leaves(state)
    ]


def test_train_step_is_traced_once_learns_something_and_seeds_differ():
    trainer = Trainer(settings())
    state = trainer.init()
    state, rows = run_chunks(trainer, state, 4)
    assert trainer.num_traces == 1
    assert int(state.num_evals) == 4
    assert int(state.env_steps) == 4 * 10 * 50 // 2
    assert all(np.isfinite(r["loss"]).all() and (r["loss"] > 0).all() for r in rows)
    assert all(r["loss"][0] != r["loss"][1] for r in rows)  # two seeds, two different runs


@pytest.fixture(scope="module")
def two_devices():
    """settings() with its two seeds sharded over two devices."""
    assert len(jax.devices()) >= 2, "conftest gives JAX two CPU devices"
    return Trainer(settings(), mesh=parallel.seed_mesh(2, 2))


def test_sharded_over_two_devices_equals_one_device(two_devices):
    one = Trainer(settings(), mesh=parallel.seed_mesh(2, 1))
    state_one, rows_one = run_chunks(one, one.init(), 2)
    state_two, rows_two = run_chunks(two_devices, two_devices.init(), 2)
    assert state_two.seeds.ema.sharding.num_devices == 2
    for a, b in zip(rows_one, rows_two, strict=True):
        for k in a:
            np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-7, err_msg=k)
    for a, b in zip(leaves(state_one), leaves(state_two), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_sharded_seeds_never_communicate_inside_a_chunk(two_devices):
    """Each device steps only its own seeds: the sharded chunk has no collective (a top-k in
    the environment's reset once gathered every seed's draws at every episode start)."""
    two = two_devices
    compiled = two._chunk.lower(two.init(), two._hypers, two._env_params).compile()
    assert "_spmd" in compiled.as_text()  # partitioned over the two devices
    assert parallel.collectives(compiled) == []


def test_vmapped_seeds_equal_separate_runs():
    both = Trainer(settings(num_seeds=2, seed=0))
    alone = Trainer(settings(num_seeds=1, seed=1))
    _, rows_both = run_chunks(both, both.init(), 2)
    _, rows_alone = run_chunks(alone, alone.init(), 2)
    for a, b in zip(rows_both, rows_alone, strict=True):
        for k in a:
            np.testing.assert_allclose(a[k][1], b[k][0], rtol=1e-5, atol=1e-6, err_msg=k)


def test_resumed_from_a_checkpoint_equals_uninterrupted(tmp_path):
    s = settings()
    first = Trainer(s)
    _, rows_straight = run_chunks(first, first.init(), 4)
    state, rows_a = run_chunks(first, first.init(), 2)
    ckpt = checkpointing.Checkpointer(str(tmp_path / "ckpt"), keep=2)
    ckpt.save(2, state)
    ckpt.close()

    second = Trainer(s)
    ckpt = checkpointing.Checkpointer(str(tmp_path / "ckpt"), keep=2)
    step, restored = ckpt.restore_latest(second.init())
    assert step == 2 and int(restored.num_evals) == 2
    _, rows_b = run_chunks(second, restored, 2)
    for a, b in zip(rows_straight, rows_a + rows_b, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_ema_update_matches_the_reference_loop():
    returns = jnp.array([1.0, -2.0, 3.5, 0.0, 4.0])
    ema = 0.3
    for r in np.asarray(returns):
        ema = 0.995 * ema + 0.005 * r
    np.testing.assert_allclose(ema_update(jnp.float32(0.3), returns), ema, rtol=1e-6)
    # It lags: 39% of a constant level after 100 updates (protocol section 3).
    np.testing.assert_allclose(ema_update(0.0, jnp.ones(100)), 1 - 0.995**100, rtol=1e-5)
    assert abs(float(ema_update(0.0, jnp.ones(100))) - 0.394) < 0.001


@pytest.mark.parametrize("num_envs, num_steps, start", [(3, 7, 0), (2, 12, 45)])
def test_scanned_rollout_equals_python_loop(num_envs, num_steps, start):
    env, env_params = Scavenger(episode_length=50), Scavenger().default_params()
    agent = dqn.make(env.inputs())
    params = agent.init_params(jax.random.key(0))
    state = actor.init(agent, env, env_params, num_envs, jax.random.key(1))
    key = jax.random.key(2)
    clock = jnp.int32(start)
    scanned_state, scanned, _ = jax.jit(
        lambda p, s, k, t: actor.rollout(agent, env, env_params, p, s, k, t, num_steps, 0.3)
    )(params, state, key, clock)

    act = jax.jit(lambda p, o, k: agent.act(p, (), o, k, 0.3)[0])
    step = jax.jit(lambda k, s, a, end: wrappers.step(k, s, a, env, env_params, end))
    vec = state.env
    for i, k in enumerate(jax.random.split(key, num_steps)):
        key_act, key_env, _ = jax.random.split(k, 3)
        action = act(params, vec.obs, key_act)
        obs_tm1 = vec.obs
        vec, out = step(key_env, vec, action, (start + i + 1) % 50 == 0)
        np.testing.assert_array_equal(scanned.obs_tm1[i], obs_tm1)
        np.testing.assert_array_equal(scanned.action_tm1[i], action)
        np.testing.assert_array_equal(scanned.reward_t[i], out.reward)
        np.testing.assert_array_equal(scanned.obs_t[i], out.obs_tp1)
    for a, b in zip(jax.tree.leaves(scanned_state.env), jax.tree.leaves(vec), strict=True):
        np.testing.assert_array_equal(a, b)


def test_final_evaluation_compiles_unoptimised_to_the_same_numbers(monkeypatch):
    """`train.final_eval_unoptimised` (`runtime.jit_once`: LLVM at -O0 where the runtime is
    enabled) scores a trained state exactly as the default optimised build does."""
    s = settings(**{"train.final_eval_episodes": 8, "train.final_eval_unoptimised": True})
    built = []
    unoptimised = programs.jit_unoptimised
    monkeypatch.setattr(runtime, "jit_once", lambda f: built.append(f) or unoptimised(f))
    trainer = Trainer(s)
    state, _ = run_chunks(trainer, trainer.init(), 2)
    unoptimised = trainer.final_evaluation(state)
    with monkeypatch.context() as m:  # optimised, though conftest.py compiles at -O0
        m.setattr(jax, "jit", functools.partial(jax.jit, compiler_options=DEFAULT_LEVEL))
        optimised = Trainer(dataclasses.replace(s, final_eval_unoptimised=False))
    assert len(built) == 1  # the first trainer's final evaluation only
    optimised = optimised.final_evaluation(state)
    np.testing.assert_array_equal(unoptimised, optimised)
    assert np.unique(optimised).size > 1  # episodes that differ: a real evaluation


@pytest.mark.parametrize("devices", [1, 2])
def test_precompiled_run_compiles_nothing_more_and_gives_the_same_numbers(devices):
    """`Trainer.precompile` compiles init, chunk and final evaluation side by side; the run
    then calls exactly those programs: no compilation, and the numbers of a run without."""
    s = settings(**{"train.final_eval_episodes": 4})
    mesh = parallel.seed_mesh(2, devices)
    fresh, precompiled = Trainer(s, mesh=mesh), Trainer(s, mesh=mesh)
    with Compiles() as before:
        precompiled.precompile()
    assert before.count >= 3
    with Compiles() as after:
        state, rows = run_chunks(precompiled, precompiled.init(), 2)
        final = precompiled.final_evaluation(state)
    assert after.count == 0
    state_ref, rows_ref = run_chunks(fresh, fresh.init(), 2)
    np.testing.assert_array_equal(final, fresh.final_evaluation(state_ref))
    for a, b in zip(rows, rows_ref, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_run_without_final_evaluation_compiles_and_runs_none(tmp_path):
    """`train.final_eval_episodes=0`: the run compiles only init and chunk, writes
    `final_eval: null`, and trains exactly as the run that evaluates at the end."""
    outputs = {}
    for episodes in (0, 4):
        s = settings(**{"train.final_eval_episodes": episodes})
        workdir = tmp_path / str(episodes)
        workdir.mkdir()
        with Compiles() as compiled:
            (results,) = train.run_outputs(
                Trainer(s), [train.Output(s, str(workdir))], str(workdir / "checkpoints")
            )
        outputs[episodes] = compiled.names, results, (workdir / "metrics.jsonl").read_text()
    (names_none, none, rows_none), (names_final, final, rows_final) = outputs[0], outputs[4]
    assert none["final_eval"] is None
    assert final["final_eval"]["n_seeds"] == 2 and final["final_eval"]["episodes_per_seed"] == 4
    assert "jit(_final_one)" in names_final and "jit(_final_one)" not in names_none
    strip = lambda text: [  # noqa: E731
        {k: v for k, v in json.loads(line).items() if k != "elapsed_s"}
        for line in text.splitlines()
    ]
    assert strip(rows_none) == strip(rows_final)
    assert none["final_eval_return"] == final["final_eval_return"]


def test_seeds_trained_in_groups_match_the_seeds_trained_together():
    """`train.seed_groups`: each device's seeds in groups one after the other give each seed
    what training them all together gives (up to the last bits of XLA's batched products),
    in the same slots; a number of groups above a device's seeds is refused."""
    mesh = parallel.seed_mesh(6, 2)  # 3 seeds a device: groups of 2 and 1
    out = {}
    for groups in (1, 2):
        s = settings(num_seeds=6, **{"train.seed_groups": groups})
        trainer = Trainer(s, mesh=mesh)
        state, rows = run_chunks(trainer, trainer.init(), 1)
        out[groups] = jax.tree.map(np.asarray, (state.seeds.learner.params, rows))
    for a, b in zip(jax.tree.leaves(out[1]), jax.tree.leaves(out[2]), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    kernel = max(jax.tree.leaves(out[1][0]), key=np.size)
    assert not np.allclose(kernel[0], kernel[1])  # six different seeds, each in its slot
    with pytest.raises(ValueError, match=r"train.seed_groups=4 is invalid: allowed 1 to 3"):
        Trainer(settings(num_seeds=6, **{"train.seed_groups": 4}), mesh=mesh)
