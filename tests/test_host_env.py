"""The bridge to host environments (`mo_gymnasium:<env-id>`, sfagents/envs/host.py).

Four-Room exists twice, as MO-Gymnasium's `four-room-v0` stepped on the host and as the
JAX port that conforms to it (tests/test_mo_gymnasium.py), and both start every episode
in the same cell. So the same actions must give the same transitions, and the same
training (whose randomness is all in JAX keys) the same numbers, bit for bit.
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
pytest.importorskip("mo_gymnasium")

from test_train import run_chunks  # noqa: E402

from sfagents import actor, checkpointing, config, envs, train  # noqa: E402
from sfagents.configs import mo_env  # noqa: E402
from sfagents.envs import wrappers  # noqa: E402
from sfagents.trainer import Trainer  # noqa: E402

BRIDGED = "mo_gymnasium:four-room-v0"


def play(env, actions, auto_reset=True):
    """The observations acted on [T, E, ...] and the `StepOutput`s [T, E] of `actions`."""
    params = envs.task_params(env, (1.0, -1.0, 0.5))

    def run(actions):
        state = wrappers.reset(jax.random.key(0), env, params, actions.shape[1:])

        def body(state, inputs):
            key, action = inputs
            next_state, out = wrappers.step(key, state, action, env, params, auto_reset=auto_reset)
            return next_state, (state.obs, out)

        keys = jax.random.split(jax.random.key(1), actions.shape[0])
        return jax.lax.scan(body, state, (keys, actions))[1]

    return jax.device_get(jax.jit(run)(actions))


@pytest.mark.parametrize("auto_reset", [True, False])
def test_bridged_four_room_gives_the_native_transitions_for_the_same_actions(auto_reset):
    # 600 steps of 3 x 2 environments, drifting up and right (towards the goal): goals
    # reached, time limits, and episodes after either
    logits = jnp.log(jnp.array([0.1, 0.4, 0.4, 0.1]))
    actions = jax.random.categorical(jax.random.key(2), logits, shape=(600, 3, 2))
    bridged = play(envs.make(BRIDGED), actions, auto_reset)
    native = play(envs.make("four_room"), actions, auto_reset)
    (obs_b, out_b), (obs_n, out_n) = bridged, native
    # without resets, the steps after an episode's end are not counted (and differ)
    alive = np.cumsum(out_n.done, axis=0) - out_n.done == 0
    for field in ("obs", *out_n._fields):
        b, n = (obs_b, obs_n) if field == "obs" else (getattr(out_b, field), getattr(out_n, field))
        if not auto_reset:
            b, n = b[alive], n[alive]
        np.testing.assert_array_equal(b, n, err_msg=field)
    assert out_n.terminated[alive].sum() >= 3 and (out_n.done & ~out_n.terminated)[alive].any()


def test_worker_processes_step_the_same_transitions():
    # 3 x 2 slots over 2 processes; the second one-episode run reuses released environments
    logits = jnp.log(jnp.array([0.1, 0.4, 0.4, 0.1]))
    actions = jax.random.categorical(jax.random.key(4), logits, shape=(300, 3, 2))
    workers, native = envs.make(BRIDGED, {"workers": 2}), envs.make("four_room")
    for auto_reset in (True, False, False):
        (obs_w, out_w), (obs_n, out_n) = (
            play(workers, actions, auto_reset),
            play(native, actions, auto_reset),
        )
        kept = np.ones(out_n.done.shape, bool)
        if not auto_reset:
            kept = np.cumsum(out_n.done, axis=0) - out_n.done == 0
        for w, n in ((obs_w, obs_n), (out_w.phi, out_n.phi), (out_w.done, out_n.done)):
            np.testing.assert_array_equal(w[kept], n[kept])


def test_bridged_evaluation_of_a_policy_equals_the_native_one():
    def policy(obs, state):  # deterministic, and not constant: depends on the cell and shapes
        return (jnp.sum(obs * jnp.arange(obs.shape[-1]), -1).astype(jnp.int32) % 4), state

    def returns(name):
        env = envs.make(name)
        run = jax.jit(
            lambda key: actor.evaluate(
                policy,
                env,
                env.default_params(),
                key,
                5,
                w=jnp.array([1.0, 0.5, -1.0]),
                discount=0.95,
            )
        )
        return np.asarray(run(jax.random.key(3)))

    np.testing.assert_array_equal(returns(BRIDGED), returns("four_room"))


def settings(name: str, num_episodes: int = 20):
    c = mo_env.get_config("env=four_room,agent=sf,quick")
    c.env.name = name
    c.num_seeds = 2
    c.actor.num_envs = 2
    c.train.num_episodes = num_episodes
    c.train.eval_every_episodes = 5
    c.train.eval_episodes = 2
    return config.validate(c)


def test_sf_training_through_the_bridge_equals_the_port_and_resumes_on_fresh_episodes(
    tmp_path,
):
    # two seeds vmapped: the bridge's callback runs once per seed
    s = settings(BRIDGED)
    bridged = Trainer(s)
    native = Trainer(settings("four_room"))
    state, rows_b = run_chunks(bridged, bridged.init(), 1)
    ckpt = checkpointing.Checkpointer(str(tmp_path / "ckpt"), keep=1)
    ckpt.save(1, state)
    ckpt.close()
    slots = jax.device_get(state.seeds.actor.env.env.slot)
    rows_b += run_chunks(bridged, state, 1)[1]  # the host's episodes move on past the checkpoint
    _, rows_n = run_chunks(native, native.init(), 2)
    for a, b in zip(rows_b, rows_n, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert np.all(rows_n[-1]["loss"] > 0)

    # Stepping the checkpoint's state would be refused (test_a_state_is_stepped_once; in
    # a program over two devices the refusal aborts the process): a resume swaps in the
    # fresh state's new episodes, as train.run does.
    fresh = bridged.init()
    restored = checkpointing.Checkpointer(str(tmp_path / "ckpt"), keep=1).restore_latest(fresh)
    resumed = train._fresh_host_episodes(s, restored[1], fresh)
    assert not np.isin(jax.device_get(resumed.seeds.actor.env.env.slot), slots).any()
    _, rows = run_chunks(bridged, resumed, 1)
    assert np.all(np.isfinite(rows[0]["loss"]))


@pytest.mark.parametrize(
    "name, kwargs, message",
    [
        ("mo_gymnasium:no-such-env-v0", {}, "env.name='mo_gymnasium:no-such-env-v0' is invalid"),
        ("mo_gymnasium:mo-mountaincarcontinuous-v0", {}, "needs discrete actions"),
        ("mo_gymnasium:breakable-bottles-v0", {}, "needs array observations"),
        ("mo_gymnasium:fruit-tree-v0", {}, "registers no max_episode_steps"),
        ("mo_gymnasium:", {}, "env.name='mo_gymnasium:' is invalid"),
        (BRIDGED, {"episode_length": -3}, "env.kwargs.episode_length=-3 is invalid"),
    ],
)
def test_a_bad_bridged_environment_is_one_line(name, kwargs, message):
    with pytest.raises(envs.EnvError) as raised:
        envs.make(name, kwargs)
    assert message in str(raised.value)
    assert "\n" not in str(raised.value)


def test_a_bridged_environment_declares_the_protocol_and_rebuilds_from_its_spec():
    env = envs.make(BRIDGED, {"make_kwargs": {}})
    native = envs.make("four_room")
    assert (env.num_actions, env.num_features, env.obs_shape, env.episode_length) == (
        native.num_actions,
        native.num_features,
        native.obs_shape,
        native.episode_length,
    )
    assert envs.make(BRIDGED, env.spec()) == env
    assert env.with_episode_length(7).episode_length == 7
    with pytest.raises(TypeError, match="runs in batches"):
        env.reset(jax.random.key(0), env.default_params())
