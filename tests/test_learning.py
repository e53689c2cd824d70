"""Agents that learn (issue 21, item 5): short runs on Scavenger whose scores must beat a
baseline by a stated margin, not merely be finite; and SFs that converge to the exact
solution of a small Four-Room maze (the last test).

The baseline is the uniformly random policy's mean return on the same task, measured here
over 2,000 episodes (its standard error is about 0.02 on every task used). Each margin is
about half of the gap the runs reach with the seeds below (`MARGINS`), so it holds for
other seeds of the same runs and fails for an agent that does not learn. Each test runs
in under 20 s.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfagents import config, library, metrics, train
from sfagents.configs import dqn_w3, omega, regress_w, sf_library
from sfagents.envs import wrappers
from sfagents.envs.scavenger import Scavenger


def run(c, workdir) -> dict:
    """A training run of config `c` in `workdir`, as the launcher runs it."""
    workdir.mkdir(parents=True)
    metrics.write_json(str(workdir / "config.json"), json.loads(json.dumps(c.to_dict())))
    return train.run(config.validate(c), str(workdir), progress=False)


def random_return(w, task="linear", episodes=2000, episode_length=50) -> float:
    """The uniformly random policy's mean return on task `w` of Scavenger."""
    env = Scavenger(episode_length=episode_length, task=task)
    params = env.default_params()._replace(w=jnp.asarray(w, jnp.float32))

    @jax.jit
    def returns(key):
        key_reset, key_run = jax.random.split(key)
        state = wrappers.reset(key_reset, env, params, (episodes,))

        def step(carry, key):
            state, total = carry
            key_action, key_env = jax.random.split(key)
            action = jax.random.randint(key_action, (episodes,), 0, env.num_actions)
            state, out = wrappers.step(key_env, state, action, env, params, auto_reset=False)
            return (state, total + out.reward), None

        keys = jax.random.split(key_run, episode_length)
        (_, total), _ = jax.lax.scan(step, (state, jnp.zeros(episodes)), keys)
        return total

    return float(np.mean(returns(jax.random.key(123))))


def short(c, episodes: int, seeds: int = 2):
    c.num_seeds = seeds
    c.train.num_episodes = episodes
    c.train.eval_every_episodes = episodes
    c.train.eval_episodes = 10
    c.train.final_eval_episodes = 100
    c.train.final_eval_unoptimised = True
    return c


@pytest.fixture(scope="module")
def sf_12(tmp_path_factory):
    """Pi12's SFs, trained together briefly: the library of the runs below."""
    c = short(sf_library.get_config("policies=12"), 1500)
    workdir = tmp_path_factory.mktemp("sf_12") / "run"
    run(c, workdir)
    return str(workdir / "library")


def test_q_learning_beats_a_random_policy(tmp_path):
    c = short(dqn_w3.get_config(), 600)
    final = run(c, tmp_path / "dqn")["final_eval"]["per_seed"]
    baseline = random_return((1.0, -1.0))
    assert min(final) > baseline + MARGINS["dqn"], (final, baseline)


def test_each_sf_policy_beats_a_random_policy_on_its_own_task(sf_12):
    lib = library.load(sf_12)
    for p, w in enumerate(lib.policies):
        alone = library.select(lib, [p])
        returns = np.asarray(library.evaluate(alone, [w], jax.random.key(p), 100))  # [S, 1, E]
        per_seed = returns.mean(axis=-1)[:, 0]
        baseline = random_return(w, episode_length=lib.env.episode_length)
        assert per_seed.min() > baseline + MARGINS["sf"], (p, per_seed, baseline)


def test_the_regressed_w_aligns_with_the_true_one(sf_12, tmp_path):
    c = short(regress_w.get_config(f"figure=5a,library={sf_12}"), 20)
    run(c, tmp_path / "regress")
    rows = metrics.read_rows(str(tmp_path / "regress" / "metrics.jsonl"))
    w_hat = np.stack([rows[-1]["w_hat_0"], rows[-1]["w_hat_1"]], axis=-1)  # [S, 2]
    true = np.array([1.0, -1.0])
    cosine = w_hat @ true / (np.linalg.norm(w_hat, axis=-1) * np.linalg.norm(true))
    assert cosine.min() > MARGINS["cosine"], cosine


def test_omega_beats_its_worst_fixed_w(sf_12, tmp_path):
    c = short(omega.get_config(f"library={sf_12}"), 600)
    final = run(c, tmp_path / "omega")["final_eval"]["per_seed"]
    fixed = json.loads((tmp_path / "omega" / "fixed_w.json").read_text())
    worst = min(v["mean"] for v in fixed.values())
    assert min(final) > worst + MARGINS["omega"], (final, fixed)


# What each test's runs must beat their baseline by (module docstring).
# Measured with these seeds: Q-learning 2.18 and 2.74 against the random policy's -0.04;
# pi_[1,0] 3.27 and 3.31 on its task against 1.04; cosines 0.9991 and 0.9994; omega 3.17 and
# 3.43 against its worst fixed w's 0.27.
MARGINS = {"dqn": 1.0, "sf": 1.0, "cosine": 0.95, "omega": 1.5}


# -- SFs learned for a w against the exact solution (issue 22, item 5) -----------------------

SMALL_MAZE = ("_ 1", " X2", "3 G")
# Shape 1 is the only reward besides the goal's phi . w = 1: right twice to it, then down
# past shape 2 to the goal, 1.629 from the start (gamma 0.9); every other first move is
# worth at most 1.2, so the path is clear. (A w with near-equal strategies, such as
# (1, -0.5, 0.8), leaves seeds on the slightly worse one: no stated tolerance then holds for
# every seed.) Measured over 24 seeds (0-3, 10-13, ..., 50-53) after 3,000 episodes: every
# greedy path optimal, the worst errors 0.163 in the value and 0.19 in psi; after 1,000
# episodes some paths are not optimal; after 200 the errors are 0.9 and 1.2.
W_SMALL = (1.0, 0.0, 0.0)
CONVERGE_EPISODES = 3000
CONVERGE_TOLERANCE = 0.3


def test_sfs_learned_for_a_w_reach_the_exact_values_along_the_greedy_path():
    """The SF agent learns psi of one policy for w on a 3 x 3 Four-Room maze; along its
    greedy path from the start, every action is optimal and psi . w and psi are within
    the tolerance of the exact Q* and psi* (`envs/exact.py`)."""
    from sfagents.configs import mo_env
    from sfagents.envs import exact
    from sfagents.trainer import Trainer

    gamma, horizon = 0.9, 20
    c = mo_env.get_config("env=four_room,agent=sf")
    c.env.kwargs.maze = SMALL_MAZE
    c.env.episode_length = horizon
    c.env.w = W_SMALL
    c.sf.policies = (W_SMALL,)
    c.learner.discount = gamma
    c.num_seeds = 2
    c.train.num_episodes = CONVERGE_EPISODES
    c.train.eval_every_episodes = CONVERGE_EPISODES
    c.train.final_eval_episodes = 0
    s = config.validate(c)
    trainer = Trainer(s)
    state = trainer.init()
    for _ in range(s.num_evals):
        state, _ = trainer.chunk(state)
    params = jax.device_get(state.seeds.learner.params)["sf"]
    member = library.make_member(params, s.options.policies, s.hidden, s.env.num_actions)
    lib = library.create(member, s.env)

    env, w = s.env, np.asarray(W_SMALL, np.float32)
    table = exact.tabulate(env)
    # the agents bootstrap through the time limit: compare with the discounted infinite
    # horizon (200 backups: gamma^200 is 1e-9 of the largest return)
    truth = exact.solve(table, w, gamma, 200)
    states = env.enumerate_states()
    for seed in range(s.num_seeds):
        index = int(table.starts[0])
        for t in range(horizon):
            state_t = jax.tree.map(lambda x, i=index: x[i], states)
            obs = env.observe(state_t)
            psi = np.asarray(library.psi(lib, obs[None]))[seed, 0, 0]  # [A, D]
            a = int(np.argmax(psi @ w))
            q_true = np.asarray(truth.q[index])
            assert q_true[a] >= q_true.max() - 1e-6, (seed, t, "not greedy for w", q_true, a)
            assert abs(psi[a] @ w - truth.value[index]) <= CONVERGE_TOLERANCE, (seed, t, psi[a] @ w)
            np.testing.assert_allclose(psi[a], truth.psi[index], atol=CONVERGE_TOLERANCE)
            if table.terminated[index, a]:
                break
            index = int(table.next_index[index, a])
        else:
            raise AssertionError("the greedy path does not reach the goal")
