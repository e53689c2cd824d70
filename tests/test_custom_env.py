"""docs/custom_env.md, run as written: an environment from a module outside the package
trains SFs through `launch.main`, sweeps through `launch.sweep`, and GPI over its library
solves tasks it was not trained for. Also the gymnax adapter, on a gymnax-shaped stand-in."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from launcher import environment

from sfagents import feature_learning
from sfagents.envs import gymnax_adapter, wrappers

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, "docs", "custom_env.md")


def doc_blocks():
    """The doc's files ({name: code}) and its shell commands, in order."""
    text = open(DOC).read()
    files, commands = {}, []
    for lang, body in re.findall(r"```(\w+)\n(.*?)```", text, re.S):
        if lang == "python":
            name = re.match(r"# file: (\S+)\n", body).group(1)
            files[name] = body
        elif lang == "bash":
            commands += [line for line in body.splitlines() if line.strip()]
    return files, commands


def test_the_custom_environment_walkthrough_runs_as_written(tmp_path):
    files, commands = doc_blocks()
    assert set(files) == {"my_corridor.py", "my_corridor_config.py", "gpi_third_task.py"}
    assert len(commands) == 4
    for name, code in files.items():
        (tmp_path / name).write_text(code)
    env = environment()
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), ROOT])
    outputs = []
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "python"
        argv = [sys.executable, *argv[1:], *_quiet(argv)]
        out = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True)
        assert out.returncode == 0, (command, out.stderr[-3000:])
        outputs.append(out.stdout)
    meta = json.loads((tmp_path / "runs/corridor/library/metadata.json").read_text())
    assert meta["env"] == {
        "name": "my_corridor:make_env",
        "kwargs": {"length": 9},
        "episode_length": 12,
    }
    for member in ("learning_rate=0.001", "learning_rate=0.003"):
        results = json.loads((tmp_path / "runs/corridor_lr" / member / "results.json").read_text())
        assert results["num_seeds"] == 2 and len(results["final_eval"]["per_seed"]) == 2
    # GPI over the two policies solves both new tasks: return 2 on each (the doc's claim).
    found = dict(re.findall(r"GPI on w=(\(.*?\)): (-?[\d.]+)", outputs[2]))
    assert found == {"(1.0, 2.0)": "2.00", "(2.0, -1.0)": "2.00"}, outputs[2]
    # the command line alone: the factory's arguments and its own time limit (12 steps)
    cli = json.loads((tmp_path / "runs/corridor_cli/results.json").read_text())
    assert cli["transitions"] == 100 * 12
    config = json.loads((tmp_path / "runs/corridor_cli/config.json").read_text())
    assert config["env"]["kwargs"] == {"length": 9} and config["env"]["episode_length"] == 0


def _quiet(argv):
    return ["--progress=false"] if argv[1:3] == ["-m", "launch.main"] else []


# -- gymnax ----------------------------------------------------------------------------


@struct.dataclass
class CoinParams:
    """gymnax-style params (a pytree)."""

    max_steps_in_episode: int = 6


@struct.dataclass
class Counter:
    """gymnax-style state: a position and gymnax's own clock."""

    x: jax.Array
    time: jax.Array


class Box:
    def __init__(self, shape):
        self.shape = shape


class CoinWalk:
    """A gymnax-shaped environment: walk right (action 1) from 0; done at x = 3, or at
    gymnax's own limit of 6 steps."""

    num_actions = 2
    default_params = CoinParams()

    def observation_space(self, params):
        return Box((4,))

    def reset_env(self, key, params):
        state = Counter(x=jnp.int32(0), time=jnp.int32(0))
        return jax.nn.one_hot(state.x, 4), state

    def step_env(self, key, state, action, params):
        x = jnp.clip(state.x + action, 0, 3)
        new = Counter(x=x, time=state.time + 1)
        done = (x == 3) | (new.time >= params.max_steps_in_episode)
        return jax.nn.one_hot(x, 4), new, jnp.float32(0), done, {}


def coin_phi(obs, state, action, next_state):
    return jnp.stack([next_state.x == 3, action == 0]).astype(jnp.float32)


@pytest.mark.parametrize(
    "actions, terminated, truncated",
    [
        ([1, 1, 1], [False, False, True], [False, False, False]),  # reaches x = 3
        ([0] * 6, [False] * 6, [False] * 5 + [True]),  # gymnax's own limit: a truncation
    ],
)
def test_gymnax_adapter_adds_phi_and_tells_termination_from_truncation(
    actions, terminated, truncated
):
    env = gymnax_adapter.from_gymnax(CoinWalk(), coin_phi, num_features=2, episode_length=10)
    assert (env.num_actions, env.num_features, env.obs_shape) == (2, 2, (4,))
    params = env.default_params()._replace(w=jnp.array([10.0, -1.0]))
    obs, state = env.reset(jax.random.key(0), params)
    rewards, ends = [], []
    for a in actions:
        obs, state, out = jax.jit(env.step)(jax.random.key(1), state, jnp.int32(a), params)
        rewards.append(float(out.reward))
        ends.append((bool(out.terminated), bool(out.truncated)))
    assert [e[0] for e in ends] == terminated and [e[1] for e in ends] == truncated
    # phi = [reached x = 3, stepped left], w = [10, -1]
    expected = [10.0 * t - (a == 0) for a, t in zip(actions, terminated, strict=True)]
    np.testing.assert_allclose(rewards, expected)


def test_gymnax_adapter_runs_in_the_wrappers_and_resets_where_episodes_end():
    env = gymnax_adapter.from_gymnax(CoinWalk(), coin_phi, num_features=2, episode_length=10)
    params = env.default_params()
    vec = wrappers.reset(jax.random.key(0), env, params, (2,))
    step = jax.jit(lambda k, v, a: wrappers.step(k, v, a, env, params))
    for _ in range(3):
        vec, out = step(jax.random.key(1), vec, jnp.array([1, 0], jnp.int32))
    # Member 0 reached x = 3 on the third step and starts over; member 1 walks on.
    np.testing.assert_array_equal(out.terminated, [True, False])
    np.testing.assert_array_equal(out.obs_tp1[0], [0, 0, 0, 1])
    np.testing.assert_array_equal(vec.obs[0], [1, 0, 0, 0])
    np.testing.assert_array_equal(vec.env.t, [0, 3])


def test_features_are_learned_on_the_walkthrough_corridor(tmp_path):
    """Feature learning (paper Exp. 10) reads nothing of Scavenger: on the doc's corridor,
    which terminates and has no `observe`, phi_tilde learns to predict where an object is
    collected well enough that a held-out task's reward is a linear function of it, and
    the saved model is refused by an environment with other observations."""
    namespace: dict = {}
    exec(compile(doc_blocks()[0]["my_corridor.py"], "my_corridor.py", "exec"), namespace)
    env = namespace["make_env"](length=5)
    s = feature_learning.Settings(
        dim=2,
        hidden=(32, 32),
        learning_rate=1e-2,
        iterations=150,
        fill_iterations=30,
        episode_length=12,
        min_size=100,
        tasks=((1.0, 0.0), (0.0, 1.0), (1.0, 1.0)),
    )
    key = jax.random.key(0)
    params, _, losses = jax.jit(feature_learning.train, static_argnums=(1, 2))(key, s, env)
    losses = np.asarray(losses)
    assert np.isfinite(losses[-1]) and losses[-1] < 1e-3 * np.nanmax(losses)
    net = feature_learning.model(s.dim, s.hidden, env)
    heldout = feature_learning.heldout_regression_error(net, params, key, (1.0, -1.0), env, 50)
    assert float(heldout["unexplained"]) < 1e-2  # seeds 0-3: about 2e-6

    path = str(tmp_path / "phi")
    stacked = jax.tree.map(lambda x: x[None], params)
    feature_learning.save_model(path, stacked, s.dim, s.hidden, env)
    model = feature_learning.load_model(path, env)
    obs, state = env.reset(key, env.default_params())
    np.testing.assert_allclose(
        model(params, obs[None], jnp.zeros(1, jnp.int32)),
        feature_learning.phi_tilde(net, params, obs[None], jnp.zeros(1, jnp.int32), s.dim),
    )
    with pytest.raises(ValueError, match="reads observations \\[5\\] with 2 actions"):
        feature_learning.load_model(path, namespace["make_env"](length=7))


def test_an_environments_own_arguments_and_time_limit_on_the_command_line(tmp_path):
    """Another env.name starts env.kwargs empty and takes the factory's own arguments; an
    argument it does not take, or two time limits that disagree, is one line naming it."""
    from launcher import launch_forked

    base = ["--config=dqn_w3:quick", "--config.env.name=deep_sea_treasure", "--progress=false"]
    unknown, conflict, built_in = launch_forked(
        [
            ([*base, "--config.env.kwargs.num_objects=3", f"--workdir={tmp_path / 'a'}"], ROOT),
            (
                [
                    *base,
                    "--config.env.kwargs.episode_length=40",
                    "--config.env.episode_length=30",
                    f"--workdir={tmp_path / 'b'}",
                ],
                ROOT,
            ),
            (
                [
                    "--config=mo_env:env=deep_sea_treasure",
                    "--config.env.kwargs.map=bogus",
                    f"--workdir={tmp_path / 'c'}",
                ],
                ROOT,
            ),
        ]
    )
    assert unknown.returncode == 2
    assert unknown.stderr.strip() == (
        "error: --config.env.kwargs.num_objects=3: 'num_objects' is not an argument of "
        "env.name='deep_sea_treasure': allowed episode_length, map, float_state"
    )
    assert conflict.returncode == 2 and "config.env.episode_length=30 conflicts with " in (
        conflict.stderr
    )
    assert "config.env.kwargs.episode_length=40" in conflict.stderr
    # a built-in's own argument is accepted where the config's kwargs section is empty: its
    # bad value is the environment's own one-line refusal
    assert built_in.returncode == 2 and "map" in built_in.stderr and "bogus" in built_in.stderr
    assert not any((tmp_path / d).exists() for d in "abc")


@pytest.mark.parametrize(
    "mistake, message",
    [
        ("phi", "Walk.step's phi has shape (1,): allowed shape (2,), its (num_features,)"),
        ("obs_changes", "Walk.step's obs has shape (2,): allowed shape (4,), its obs_shape"),
        ("obs_shape", "Walk.reset's obs has shape (4,): allowed shape (3,), its obs_shape"),
        ("state", "Walk.step's state differs from reset's in structure, shape or dtype"),
        ("gym", "Walk.step returned a tuple of 5 (gym's (obs, reward, terminated, truncated"),
        ("class", "gave a NotADataclass, which is not a dataclass"),
        ("raises", "the factory raised RuntimeError: the map file is missing"),
    ],
)
def test_an_environments_mistake_is_one_line_naming_it(mistake, message):
    from sfagents import envs

    with pytest.raises(envs.EnvError) as raised:
        envs.make("env_mistakes:make", {"mistake": mistake})
    text = str(raised.value)
    assert text.startswith("env.name='env_mistakes:make': ") and message in text
    assert "\n" not in text
    envs.make("env_mistakes:make")  # the same environment without the mistake builds


def test_an_environments_mistake_on_the_command_line_is_exit_2(tmp_path):
    from launcher import launch_forked

    env = environment()
    env["PYTHONPATH"] = os.pathsep.join([os.path.join(ROOT, "tests"), env["PYTHONPATH"]])
    (result,) = launch_forked(
        [
            (
                [
                    "--config=dqn_w3:quick",
                    "--config.env.name=env_mistakes:make",
                    "--config.env.kwargs.mistake=phi",
                    f"--workdir={tmp_path / 'run'}",
                ],
                ROOT,
            )
        ],
        env=env,
    )
    assert result.returncode == 2
    assert result.stderr.strip().startswith("error: config.env.name='env_mistakes:make': Walk.step")
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_real_gymnax_environment_steps_as_gymnax_and_trains(tmp_path):
    """gymnax's CartPole-v1 (the `gymnax` extra) through the adapter: the same observations
    and episode ends as gymnax's own step given the same keys, and a training run."""
    gymnax = pytest.importorskip("gymnax")
    from launcher import launch

    from sfagents import envs

    env = envs.make("gymnax_cartpole:make")
    inner, inner_params = gymnax.make("CartPole-v1")
    params = env.default_params()
    key = jax.random.key(3)
    obs, state = env.reset(key, params)
    ref_obs, ref_state = inner.reset_env(key, inner_params)
    np.testing.assert_array_equal(obs, ref_obs)
    for t in range(40):
        key, k_step = jax.random.split(key)
        action = jnp.int32(t % 2)
        obs, state, out = env.step(k_step, state, action, params)
        ref_obs, ref_state, reward, done, _ = inner.step_env(
            k_step, ref_state, action, inner_params
        )
        np.testing.assert_array_equal(obs, ref_obs)
        assert bool(out.terminated) == bool(done) and not bool(out.truncated)
        assert float(out.phi[0]) == 1.0 and float(out.phi[1]) == abs(float(ref_state.x))
        if done:
            break
    assert done, "alternating pushes end an episode well within 40 steps"

    run = tmp_path / "run"
    environ = environment()
    environ["PYTHONPATH"] = os.pathsep.join([os.path.join(ROOT, "tests"), environ["PYTHONPATH"]])
    done = launch(
        "--config=dqn_w3:quick", "--config.env.name=gymnax_cartpole:make",
        "--config.env.w=(1.0,0.0)", "--config.num_seeds=1", "--config.train.num_episodes=20",
        "--config.train.eval_every_episodes=10", "--config.train.final_eval_episodes=2",
        f"--workdir={run}", "--progress=false", env=environ,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((run / "results.json").read_text())
    assert results["transitions"] == 20 * 500  # episodes of the adapter's time limit
    assert np.isfinite(results["final_eval"]["mean"])


def test_the_time_limits_are_the_environments_own_unless_the_config_sets_them():
    """0 (the default) takes the environment's own limit: Scavenger's 50 for training and
    for evaluation (protocol section 3), also where a config trains on shorter episodes
    (sf_library's 40); another environment's own (Deep Sea Treasure's 100)."""
    import ml_collections

    from sfagents import config as config_lib
    from sfagents.configs import base, sf_library

    plain = config_lib.validate(base.get_config())
    assert (plain.env.episode_length, plain.eval_env.episode_length) == (50, 50)
    short = config_lib.validate(sf_library.get_config())
    assert (short.env.episode_length, short.eval_env.episode_length) == (40, 50)
    c = base.get_config()
    c.env.name, c.env.kwargs, c.env.w = "deep_sea_treasure", ml_collections.ConfigDict(), ()
    other = config_lib.validate(c)
    assert (other.env.episode_length, other.eval_env.episode_length) == (100, 100)
    c.train.eval_episode_length = 30
    assert config_lib.validate(c).eval_env.episode_length == 30
