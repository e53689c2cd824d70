"""omega, preferences as actions (protocol sections 2 and 4.4, paper Fig. 7).

Expectations are computed independently: Q-values by a numpy forward pass of
the parameters, GPI by a numpy argmax-max, rewards by the "more abundant" rule
applied to the object counts read off the observations.
"""

import itertools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compiles import Compiles
from launcher import launch
from spec_reference import nonzero_inputs

from sfagents import actor, config, gpi, learner, networks, train
from sfagents.agents import dqn, omega
from sfagents.configs import omega as omega_config
from sfagents.envs import wrappers
from sfagents.envs.scavenger import Scavenger
from sfagents.runtime import programs
from sfagents.trainer import Trainer
from sfagents.types import Transition

ENV = Scavenger()
PARAMS = ENV.default_params()
INPUTS = ENV.inputs()
OBS_SHAPE = ENV.obs_shape
POLICIES = np.array([[1.0, 0.0], [0.0, 1.0]], np.float32)
LIB_HIDDEN = (64, 128)
LIB_SEEDS = 2
GAMMA = 0.9
SF_NET = networks.SFNetwork(INPUTS, 2, 4, 2, LIB_HIDDEN)


@pytest.fixture(scope="module")
def library_params():
    keys = jax.random.split(jax.random.key(123), LIB_SEEDS)
    return jax.vmap(SF_NET.init, in_axes=(0, None))(keys, jnp.zeros(OBS_SHAPE, jnp.float32))


def make_agent(library_params, hold_steps=1, until_pickup=False):
    return omega.make(
        INPUTS,
        library_params,
        POLICIES,
        LIB_HIDDEN,
        hold_steps=hold_steps,
        until_pickup=until_pickup,
    )


def observations(seed, n, env=ENV):
    return wrappers.reset(jax.random.key(seed), env, env.default_params(), (n,)).obs


def np_q(q_params, obs):
    """numpy forward pass of the Q-network: flatten(484) -> 64 -> ReLU -> 128 -> ReLU -> 8, with
    zero rows in the first kernel for the inputs it leaves out (always 0, see networks.py)."""
    p = jax.tree.map(np.asarray, q_params)["params"]
    x = np.asarray(obs, np.float64).reshape(*np.shape(obs)[:-3], -1)
    first = np.zeros((x.shape[-1], p["Dense_0"]["kernel"].shape[1]))
    first[nonzero_inputs(np.shape(obs)[-1])] = p["Dense_0"]["kernel"]
    for name, kernel in (("Dense_0", first), ("Dense_1", p["Dense_1"]["kernel"])):
        x = np.maximum(x @ kernel + p[name]["bias"], 0.0)
    return x @ p["Dense_2"]["kernel"] + p["Dense_2"]["bias"]


def np_gpi(psi, w):
    """argmax_a max_p sum_d psi[p, a, d] w[d] per env; psi [E, P, A, D], w [E, D]."""
    psi = np.asarray(psi, np.float64)
    q = (psi * np.asarray(w, np.float64)[:, None, None, :]).sum(-1)  # [E, P, A]
    return q.max(axis=1).argmax(axis=-1)


def fresh_random_choices(key, num_envs):
    """The draw of a fresh choice when epsilon = 1 (values are then irrelevant)."""
    return np.asarray(dqn.epsilon_greedy(key, jnp.zeros((num_envs, 8)), 1.0))


# -- 1. the action set and the network ------------------------------------------------------


def test_preferences_order_and_eight_q_outputs(library_params):
    expected = [[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 1], [1, -1], [1, 0], [1, 1]]
    np.testing.assert_array_equal(omega.PREFERENCES, expected)
    lexicographic = [list(w) for w in itertools.product((-1, 0, 1), repeat=2) if w != (0, 0)]
    assert lexicographic == expected
    assert omega.PREFERENCES.shape == (8, 2)
    three = omega.preferences(3)
    assert three.shape == (26, 3) and not np.any(np.all(three == 0, axis=1))
    assert len({tuple(w) for w in three}) == 26 and set(np.unique(three)) == {-1.0, 0.0, 1.0}

    nine = omega.preferences(2, with_zero=True)  # the paper's W: the same order, [0, 0] 5th
    np.testing.assert_array_equal(nine, expected[:4] + [[0, 0]] + expected[4:])

    agent = make_agent(library_params)
    params = agent.init_params(jax.random.key(0), 0)
    shapes = jax.tree.map(lambda x: x.shape, params["q"])["params"]
    assert shapes["Dense_0"]["kernel"] == (361, 64)  # the 484 inputs less the 123 always 0
    assert shapes["Dense_1"]["kernel"] == (64, 128)
    assert shapes["Dense_2"]["kernel"] == (128, 8) and shapes["Dense_2"]["bias"] == (8,)
    obs = observations(0, 3)
    q = networks.MLP(INPUTS, (64, 128), 8).apply(params["q"], obs)
    assert q.shape == (3, 8)
    np.testing.assert_allclose(q, np_q(params["q"], obs), rtol=1e-4, atol=1e-5)


# -- 2. the executor is GPI over the library ------------------------------------------------


def test_init_params_picks_library_seed_modulo(library_params):
    agent = make_agent(library_params)
    for index in range(4):
        frozen = agent.init_params(jax.random.key(index), index)[learner.FROZEN]
        want = jax.tree.map(lambda x, i=index: np.asarray(x)[i % LIB_SEEDS], library_params)
        for a, b in zip(jax.tree.leaves(frozen), jax.tree.leaves(want), strict=True):
            np.testing.assert_array_equal(a, b)
    # A traced index (the trainer vmaps init over the seeds) picks the same.
    traced = jax.vmap(agent.init_params)(jax.random.split(jax.random.key(0), 3), jnp.arange(3))
    for a, b in zip(
        jax.tree.leaves(traced[learner.FROZEN]), jax.tree.leaves(library_params), strict=True
    ):
        np.testing.assert_array_equal(a, np.asarray(b)[np.array([0, 1, 0])])


def test_act_executes_gpi_under_the_chosen_w(library_params):
    E = 32
    agent = make_agent(library_params)
    act = jax.jit(agent.act)
    obs = observations(7, E)
    chosen, actions_by_seed = set(), []
    for index in (0, 1):
        params = agent.init_params(jax.random.key(5), index)
        psi_params = jax.tree.map(lambda x, i=index: x[i], library_params)
        psi = np.asarray(SF_NET.apply(psi_params, obs))  # [E, P, A, D]
        seed_actions = []
        for t in range(3):
            state = agent.init_extra(jax.random.key(0), E)
            action, _, record = act(params, state, obs, jax.random.key(100 + t), 1.0)
            choice = np.asarray(record.choice)
            chosen.update(choice.tolist())
            w = omega.PREFERENCES[choice]
            np.testing.assert_array_equal(action, np_gpi(psi, w))
            np.testing.assert_array_equal(action, gpi.gpi_action(jnp.asarray(psi), jnp.asarray(w)))
            seed_actions.append(np.asarray(action))
        actions_by_seed.append(np.stack(seed_actions))
        # The test can tell the w's apart: GPI's action depends on w for some env.
        per_w = np.stack([np_gpi(psi, np.broadcast_to(w, (E, 2))) for w in omega.PREFERENCES])
        assert (per_w != per_w[:1]).any()
    assert len(chosen) >= 6  # epsilon = 1: random choices, most of the 8 seen
    # Library seeds 0 and 1 execute differently for the same choices somewhere.
    assert (actions_by_seed[0] != actions_by_seed[1]).any()


# -- 3. holding a chosen w for k steps ------------------------------------------------------


def drive(agent, params, num_steps, epsilon, E=4, phi_override=None, seed=0):
    """act / env step / observe for `num_steps`; returns the choices, ends and keys."""
    act = jax.jit(agent.act)
    observe = jax.jit(agent.observe)
    step = jax.jit(lambda k, s, a: wrappers.step(k, s, a, ENV, PARAMS, jnp.zeros((), bool)))
    env = wrappers.reset(jax.random.key(seed), ENV, PARAMS, (E,))
    state = agent.init_extra(jax.random.key(1), E)
    choices, ends, keys, obs_seen = [], [], [], []
    for t in range(num_steps):
        key = jax.random.fold_in(jax.random.key(seed + 1000), t)
        obs_seen.append(np.asarray(env.obs))
        action, state, record = act(params, state, env.obs, key, epsilon)
        env, out = step(jax.random.fold_in(key, 1), env, action)
        phi = out.phi if phi_override is None else phi_override
        state = observe(state, phi)
        choices.append(np.asarray(record.choice))
        ends.append(np.asarray(record.ends))
        keys.append(key)
    return np.stack(choices), np.stack(ends), keys, obs_seen


def test_hold_steps_three_holds_the_choice(library_params):
    E, k, steps = 4, 3, 11
    agent = make_agent(library_params, hold_steps=k)
    params = agent.init_params(jax.random.key(2), 0)
    # A pickup signal on every step must not end the hold when until_pickup is off.
    choices, ends, keys, _ = drive(agent, params, steps, 1.0, E, phi_override=jnp.ones((E, 2)))
    changed_at_boundary = False
    for t in range(steps):
        if t % k == 0:
            np.testing.assert_array_equal(choices[t], fresh_random_choices(keys[t], E))
            if t > 0:
                changed_at_boundary |= bool((choices[t] != choices[t - 1]).any())
        else:
            np.testing.assert_array_equal(choices[t], choices[t - 1])
        np.testing.assert_array_equal(ends[t], np.full(E, t % k == k - 1))
    assert changed_at_boundary


def test_hold_steps_one_chooses_afresh_every_step(library_params):
    E, steps = 4, 6
    agent = make_agent(library_params, hold_steps=1)
    params = agent.init_params(jax.random.key(3), 0)
    choices, ends, keys, _ = drive(agent, params, steps, 1.0, E)
    assert ends.all()
    for t in range(steps):
        np.testing.assert_array_equal(choices[t], fresh_random_choices(keys[t], E))
    assert (choices[1:] != choices[:-1]).any()
    # Greedy (epsilon 0): each step's choice is argmax_w Q(s, w) of that step's observation.
    choices, ends, _, obs_seen = drive(agent, params, steps, 0.0, E)
    assert ends.all()
    for t in range(steps):
        np.testing.assert_array_equal(choices[t], np_q(params["q"], obs_seen[t]).argmax(-1))


# -- 4. the option variant: until a pickup --------------------------------------------------


def test_until_pickup_a_pickup_the_held_w_rewards_ends_the_option_for_that_env_only(
    library_params,
):
    """Every env collects an object of type 1, phi = [0, 1]; the option ends where the held
    w rewards it (w . phi > 0): w = [1, 1] does, [1, -1] and [1, 0] do not, and a w of
    [0, 1] that collects nothing (phi = 0) goes on too."""
    W = omega.PREFERENCES.tolist()
    held = jnp.array([W.index([1, 1]), W.index([1, -1]), W.index([1, 0]), W.index([0, 1])])
    phi = jnp.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    for until_pickup in (True, False):
        agent = make_agent(library_params, hold_steps=50, until_pickup=until_pickup)
        state = omega.OptionState(choice=held, steps_left=jnp.full(4, 49, jnp.int32))
        state = agent.observe(state, phi)
        want = [0, 49, 49, 49] if until_pickup else [49, 49, 49, 49]
        np.testing.assert_array_equal(state.steps_left, want)
        np.testing.assert_array_equal(state.choice, held)


def test_until_pickup_a_w_without_a_positive_entry_is_held_for_one_step(library_params):
    """Fresh choices over 64 envs: each w with a positive entry is held for hold_steps,
    each other ([-1, -1], [-1, 0], [0, -1]) ends after its first step, and only with
    until_pickup; then those envs choose afresh while the others hold."""
    E = 64
    obs = observations(11, E)
    for until_pickup in (True, False):
        agent = make_agent(library_params, hold_steps=50, until_pickup=until_pickup)
        params = agent.init_params(jax.random.key(4), 0)
        act = jax.jit(agent.act)
        state = agent.init_extra(jax.random.key(0), E)
        _, state, record = act(params, state, obs, jax.random.key(20), 1.0)
        choice = np.asarray(record.choice)
        positive = (omega.PREFERENCES[choice] > 0).any(axis=1)
        assert positive.any() and not positive.all()  # both kinds drawn
        one_step = ~positive & until_pickup
        np.testing.assert_array_equal(state.steps_left, np.where(one_step, 0, 49))
        np.testing.assert_array_equal(record.ends, one_step)
        _, state, second = act(params, state, obs, jax.random.key(21), 1.0)
        fresh = fresh_random_choices(jax.random.key(21), E)
        np.testing.assert_array_equal(second.choice, np.where(one_step, fresh, choice))


def hand_batch(q_params):
    """Four transitions: (a pickup the held w rewards, ends False), (a pickup it does not
    reward, ends False), (phi != 0, ends True), (phi 0, ends True); the first two choose the
    argmin of Q(s', w) among the w of their kind, so U differs from max."""
    obs_tm1, obs_t = observations(31, 4), observations(32, 4)
    q_t = np_q(q_params, obs_t)
    W = omega.PREFERENCES
    rewards_type_0 = np.flatnonzero(W[:, 0] > 0)  # w . [1, 0] > 0
    ignores_type_1 = np.flatnonzero(W[:, 1] <= 0)  # w . [0, 1] <= 0
    choice = np.array(
        [
            rewards_type_0[q_t[0, rewards_type_0].argmin()],
            ignores_type_1[q_t[1, ignores_type_1].argmin()],
            2,
            5,
        ],
        np.int32,
    )
    assert (q_t.max(-1) - q_t[np.arange(4), choice] > 1e-3).all()
    phi = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.0]], np.float32)
    ends = np.array([False, False, True, True])
    batch = Transition(
        obs_tm1=obs_tm1,
        action_tm1=jnp.array([0, 1, 2, 3], jnp.int32),
        reward_t=jnp.array([1.0, 0.0, -1.0, 0.0]),
        phi_t=jnp.asarray(phi),
        obs_t=obs_t,
        terminated_t=jnp.zeros(4, bool),
        extra=omega.OptionRecord(choice=jnp.asarray(choice), ends=jnp.asarray(ends)),
    )
    return batch, choice, np_q(q_params, obs_tm1), q_t


def hand_loss(batch, choice, q_tm1, q_t, option_ends):
    rows = np.arange(len(choice))
    u = np.where(option_ends, q_t.max(-1), q_t[rows, choice])
    td = np.asarray(batch.reward_t) + GAMMA * u - q_tm1[rows, choice]
    return 0.5 * np.sum(td**2)


def test_until_pickup_loss_ends_the_option_on_a_pickup_the_held_w_rewards(library_params):
    for until_pickup in (True, False):
        agent = make_agent(library_params, hold_steps=50, until_pickup=until_pickup)
        params = agent.init_params(jax.random.key(6), 0)
        batch, choice, q_tm1, q_t = hand_batch(params["q"])
        option_ends = np.array([until_pickup, False, True, True])
        want = hand_loss(batch, choice, q_tm1, q_t, option_ends)
        flipped = option_ends.copy()
        flipped[:2] = ~flipped[:2]  # the batch tells U = Q(s', w) from max_w' Q(s', w')
        assert abs(want - hand_loss(batch, choice, q_tm1, q_t, flipped)) > 1e-3
        loss, aux = jax.jit(agent.loss)(params, params, batch)
        np.testing.assert_allclose(loss, want, rtol=1e-4)
        np.testing.assert_allclose(aux["q_mean"], q_tm1.mean(), rtol=1e-4, atol=1e-6)


# -- 5. hold_steps = 1 is plain Q-learning over the 8 choices -------------------------------


def rollout(agent, params, env, seed, E=8, T=50, epsilon=1.0):
    env_params = env.default_params()
    state = actor.init(agent, env, env_params, E, jax.random.key(seed))
    run = jax.jit(
        lambda p, s, k: actor.rollout(
            agent, env, env_params, p, s, k, jnp.zeros((), jnp.int32), T, epsilon
        )
    )
    return run(params, state, jax.random.key(seed + 1))[1]


def test_hold_one_loss_is_q_learning_over_choices(library_params):
    agent = make_agent(library_params, hold_steps=1)
    params = agent.init_params(jax.random.key(8), 1)
    env = Scavenger(task="more_abundant")
    transitions = rollout(agent, params, env, 40, E=4, T=20, epsilon=0.5)
    batch = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), transitions)
    assert np.asarray(batch.extra.ends).all()
    assert (np.asarray(batch.reward_t) != 0).any()
    choice = np.asarray(batch.extra.choice)
    q_tm1, q_t = np_q(params["q"], batch.obs_tm1), np_q(params["q"], batch.obs_t)
    rows = np.arange(choice.size)
    td = np.asarray(batch.reward_t) + 0.9 * q_t.max(-1) - q_tm1[rows, choice]
    loss, _ = jax.jit(agent.loss)(params, params, batch)
    np.testing.assert_allclose(loss, 0.5 * np.sum(td**2), rtol=1e-4)
    # With a separate target network (a second params tree) the bootstrap comes from it.
    target = agent.init_params(jax.random.key(9), 1)
    loss, _ = jax.jit(agent.loss)(params, target, batch)
    q_t = np_q(target["q"], batch.obs_t)
    td = np.asarray(batch.reward_t) + 0.9 * q_t.max(-1) - q_tm1[rows, choice]
    np.testing.assert_allclose(loss, 0.5 * np.sum(td**2), rtol=1e-4)


# -- 6. the "more abundant" reward as omega sees it -----------------------------------------


def test_rollout_rewards_follow_the_more_abundant_rule(library_params):
    agent = make_agent(library_params, hold_steps=1)
    params = agent.init_params(jax.random.key(10), 0)
    env = Scavenger(task="more_abundant")
    tr = jax.tree.map(np.asarray, rollout(agent, params, env, 50, E=16, T=100, epsilon=1.0))
    counts_before = tr.obs_tm1[..., :2].sum(axis=(-3, -2))  # [T, E, 2]: objects per type
    counts_after = tr.obs_t[..., :2].sum(axis=(-3, -2))
    np.testing.assert_array_equal(counts_after, counts_before - tr.phi_t)
    assert (tr.phi_t.sum(-1) <= 1).all()
    sign = np.where(counts_before >= counts_before[..., ::-1], 1.0, -1.0)
    expected = (tr.phi_t * sign).sum(-1)
    np.testing.assert_array_equal(tr.reward_t, expected)
    picked = tr.phi_t.sum(-1) > 0
    assert picked.sum() >= 10
    assert set(np.unique(tr.reward_t[picked])) == {-1.0, 1.0}
    linear = tr.phi_t @ np.asarray(PARAMS.w, np.float32)
    assert (tr.reward_t != linear).any()  # not phi . w for the (unused) linear w


# -- 7. the optimiser leaves the library alone ----------------------------------------------


@pytest.mark.parametrize("grad_into_frozen", [False, True])
def test_learner_update_leaves_frozen_params(library_params, grad_into_frozen):
    agent = make_agent(library_params, hold_steps=1)
    if grad_into_frozen:  # gradients reach the library: the optimiser must still drop them

        def loss(params, target, batch):
            value, aux = make_agent(library_params).loss(params, target, batch)
            extra = sum(jnp.sum(x) for x in jax.tree.leaves(params[learner.FROZEN]))
            return value + 1e-3 * extra, aux

        agent = agent._replace(loss=loss)
    cfg = learner.LearnerConfig()
    params = agent.init_params(jax.random.key(12), 0)
    env = Scavenger(task="more_abundant")
    batch = jax.tree.map(
        lambda x: x.reshape(-1, *x.shape[2:]), rollout(agent, params, env, 60, E=5, T=2)
    )
    example = jax.tree.map(lambda x: x[0], batch)
    state = learner.init(agent, cfg, jax.random.key(12), example, 0)
    update = jax.jit(lambda s, b, k: learner.update(agent, cfg, s, b, k))
    for i in range(3):
        state, metrics = update(state, batch, jax.random.key(i))
        assert np.isfinite(metrics["loss"])
    if grad_into_frozen:
        grads = jax.grad(lambda p: agent.loss(p, p, batch)[0])(state.params)
        assert any(np.abs(g).max() > 0 for g in jax.tree.leaves(grads[learner.FROZEN]))
    for a, b in zip(
        jax.tree.leaves(state.params[learner.FROZEN]),
        jax.tree.leaves(params[learner.FROZEN]),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    diffs = [
        np.abs(np.asarray(a) - np.asarray(b)).max()
        for a, b in zip(
            jax.tree.leaves(state.params["q"]), jax.tree.leaves(params["q"]), strict=True
        )
    ]
    assert max(diffs) > 0
    assert int(state.num_updates) == 3


# -- 8. end to end through the launcher -----------------------------------------------------

TINY = [
    "--config.num_seeds=2",
    "--config.train.eval_episodes=2",
    "--config.actor.num_envs=2",
    "--progress=false",
]


@pytest.fixture(scope="module")
def sf_library(tmp_path_factory):
    run = tmp_path_factory.mktemp("omega_e2e") / "sf_12"
    out = launch(
        "--config=sf_library:policies=12,quick",
        f"--workdir={run}",
        "--config.train.num_episodes=4",
        "--config.train.eval_every_episodes=2",
        *TINY,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert (run / "library" / "metadata.json").is_file()
    return run / "library"


def read_rows(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def all_finite(obj):
    if isinstance(obj, dict):
        return all(all_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(all_finite(v) for v in obj)
    if isinstance(obj, bool | str) or obj is None:
        return True
    return bool(np.isfinite(obj))


def test_omega_run_end_to_end(sf_library, tmp_path):
    """omega through the launcher, with the reference's variant that holds a w until a
    pickup it rewards (the default, one step a choice, runs in the tiny reproduction)."""
    run = tmp_path / "omega"
    out = launch(
        f"--config=omega:quick,library={sf_library},hold=until_pickup",
        f"--workdir={run}",
        "--config.train.num_episodes=4",
        "--config.train.eval_every_episodes=2",
        *TINY,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    config = json.loads((run / "config.json").read_text())
    assert config["agent"] == "omega" and config["env"]["kwargs"]["task"] == "more_abundant"
    assert config["omega"]["until_pickup"] is True and config["omega"]["hold_steps"] == 50
    results = json.loads((run / "results.json").read_text())
    assert all_finite(results)
    assert len(results["final_eval_return"]) == 2 and results["num_seeds"] == 2
    assert results["transitions"] == 4 * 50
    rows = read_rows(run / "metrics.jsonl")
    assert len(rows) == 2 and all(all_finite(r) for r in rows)
    assert [r["transitions"] for r in rows] == [100, 200]
    fixed = json.loads((run / "fixed_w.json").read_text())
    assert set(fixed) == {"1,1", "1,0", "1,-1"}
    for entry in fixed.values():
        assert set(entry) == {"mean", "sem", "n_seeds", "per_seed"}
        assert entry["n_seeds"] == len(entry["per_seed"]) == LIB_SEEDS and all_finite(entry)
        assert entry["mean"] == pytest.approx(np.mean(entry["per_seed"]))
        assert -10.0 <= entry["mean"] <= 10.0 and entry["sem"] >= 0.0


@pytest.mark.parametrize(
    ("vectors", "with_zero"), [(0, False), (8, False), (9, True), (7, None), (True, None)]
)
def test_omega_vectors_are_the_references_eight_or_the_papers_nine(vectors, with_zero):
    c = omega_config.get_config("quick")
    c.omega.vectors = vectors
    if with_zero is None:
        with pytest.raises(
            config.ConfigError, match=rf"omega.vectors={vectors!r} is invalid.*8.*9"
        ):
            omega.validate(c, Scavenger())
    else:
        assert omega.validate(c, Scavenger()).with_zero is with_zero


def test_omega_over_nine_vectors_has_nine_choices_and_the_zero_one_acts_by_gpi_on_zero(
    library_params,
):
    agent = omega.make(INPUTS, library_params, POLICIES, LIB_HIDDEN, with_zero=True)
    params = agent.init_params(jax.random.key(0), 0)
    assert params["q"]["params"]["Dense_2"]["kernel"].shape[-1] == 9
    state = omega.OptionState(choice=jnp.full(3, 4), steps_left=jnp.ones(3, jnp.int32))
    obs = observations(5, 3)
    action, _, record = agent.act(params, state, obs, jax.random.key(1), 0.0)
    np.testing.assert_array_equal(record.choice, 4)
    # w = 0 scores every action 0: GPI's argmax takes the first action
    np.testing.assert_array_equal(action, 0)


class _Precompiled(Exception):
    pass


def test_fixed_w_baselines_compile_with_the_run_and_not_after(sf_library, tmp_path, monkeypatch):
    """The baselines' program is among the run's precompiled ones (`train.run_outputs` hands
    it to `Trainer.precompile`), and the export then compiles nothing and writes them."""
    c = omega_config.get_config(f"quick,library={sf_library}")
    c.num_seeds, c.actor.num_envs, c.train.eval_episodes = 2, 2, 2
    s = config.validate(c)
    handed = []

    def precompile(self, extra=()):
        handed.extend(extra)
        raise _Precompiled

    monkeypatch.setattr(Trainer, "precompile", precompile)
    with pytest.raises(_Precompiled):
        train.run_outputs(
            Trainer(s), [train.Output(s, str(tmp_path))], str(tmp_path / "checkpoints")
        )
    assert len(handed) == 1 and handed[0][0].__name__ == "gpi_returns"
    # (It may compile nothing here: an earlier test in this process can have compiled the
    # same program, which JAX then finds in its caches.)
    programs.compile_side_by_side(handed)
    with Compiles() as after:
        omega.export(s, None, str(tmp_path))
    assert after.count == 0, after.names
    assert set(json.loads((tmp_path / "fixed_w.json").read_text())) == {"1,1", "1,0", "1,-1"}
