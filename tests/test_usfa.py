"""USFA (sfagents/agents/usfa.py): its TD fixed point is each z's exact SFs, it acts by GPI
over its z's, and a trained USFA is an SF library member that GPI and constrained GPI read."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from tabular import optimal_policy, psi, random_mdp

from sfagents import cgpi, config, gpi, learner, library, metrics, networks, parallel, train
from sfagents.agents import omega, regress_w, usfa
from sfagents.configs import base
from sfagents.types import Inputs, Transition

Z = ((1.0, -0.5), (0.2, 1.0))  # two policy vectors, learned from the same transitions


def test_the_loss_fixed_point_is_each_z_s_exact_successor_features():
    N, A = 5, 2
    mdp = random_mdp(3, N=N, A=A, gamma=0.5, deterministic=True)
    agent = usfa.make(
        Inputs((N,)),
        [(1.0, 0.0), (0.0, 1.0)],
        (1.0, 0.0),
        num_actions=A,
        hidden=(32, 32),
        gamma=mdp.gamma,
        num_z=2,
    )
    s, a = np.meshgrid(np.arange(N), np.arange(A), indexing="ij")
    s, a = s.ravel(), a.ravel()
    eye = np.eye(N, dtype=np.float32)
    batch = Transition(
        obs_tm1=jnp.asarray(eye[s]),
        action_tm1=jnp.asarray(a, jnp.int32),
        reward_t=jnp.zeros(len(s)),
        phi_t=jnp.asarray(mdp.phi[s, a], jnp.float32),
        obs_t=jnp.asarray(eye[mdp.P[s, a].argmax(-1)]),
        terminated_t=jnp.zeros(len(s), bool),
        extra=jnp.broadcast_to(jnp.asarray(Z), (len(s), *np.shape(Z))),
    )
    params = agent.init_params(jax.random.key(0))
    opt = optax.adam(optax.cosine_decay_schedule(3e-3, 6000))

    def step(carry, _):
        params, state = carry
        # the target is the current network: the fixed point of the TD update
        grads = jax.grad(lambda p: agent.loss(p, params, batch)[0])(params)
        updates, state = opt.update(grads, state)
        return (optax.apply_updates(params, updates), state), None

    (params, _), _ = jax.lax.scan(step, (params, opt.init(params)), None, 6000)
    net = networks.USFANetwork(Inputs((N,)), A, 2, (32, 32))
    got = np.asarray(net.apply(params["usfa"], jnp.asarray(eye), jnp.asarray(Z)))  # [N, Z, A, D]
    for j, z in enumerate(Z):
        exact = psi(mdp, optimal_policy(mdp, z))  # [N, A, D]
        np.testing.assert_allclose(got[:, j], exact, atol=0.03)
    # and the two policies differ, so one network holds two different fixed points
    assert np.any(optimal_policy(mdp, Z[0]) != optimal_policy(mdp, Z[1]))


def test_acting_is_gpi_over_the_episode_s_z_and_records_them():
    inputs = Inputs((3,))
    agent = usfa.make(
        inputs, [(1.0, 0.0), (0.0, 1.0)], (1.0, 1.0), num_actions=4, num_z=3, sigma=0.5
    )
    params = agent.init_params(jax.random.key(1))
    extra = agent.init_extra(jax.random.key(2), 64)
    W = np.asarray([(1.0, 0.0), (0.0, 1.0)])
    assert np.all(np.asarray(extra.z[:, 0]) == 0.0)  # z_0 is the task itself
    assert set(np.asarray(extra.task).tolist()) == {0, 1}
    obs = jax.random.normal(jax.random.key(3), (64, 3))
    action, _, z = agent.act(params, extra, obs, jax.random.key(4), 0.0)
    np.testing.assert_allclose(z[:, 0], W[np.asarray(extra.task)])
    net = networks.USFANetwork(inputs, 4, 2)
    q = np.einsum("ezad,ed->eza", net.apply(params["usfa"], obs, z), W[np.asarray(extra.task)])
    np.testing.assert_array_equal(action, q.max(axis=1).argmax(axis=-1))
    fresh = agent.begin_episode(jax.random.key(5), extra)
    assert not np.allclose(fresh.z, extra.z)
    # evaluation: GPI on eval_w over C(w) = {w} and the training tasks
    greedy, _ = agent.act_greedy(params, (), obs)
    C = gpi.candidates(gpi.CandidateSpec(), jnp.asarray((1.0, 1.0)), jnp.asarray(W))
    np.testing.assert_allclose(C, [(1.0, 1.0), (1.0, 0.0), (0.0, 1.0)])
    np.testing.assert_array_equal(
        greedy, gpi.gpi_action(net.apply(params["usfa"], obs, C), jnp.asarray((1.0, 1.0)))
    )


def test_a_trained_usfa_is_a_library_member_gpi_and_constrained_gpi_read(tmp_path):
    c = base.get_config()
    c.agent, c.num_seeds, c.env.episode_length = "usfa", 2, 5
    c.train.num_episodes = c.train.eval_every_episodes = 40
    c.train.eval_episodes, c.train.final_eval_episodes = 2, 0
    c.learner.replay_capacity, c.learner.replay_min_size = 100, 20  # the z's go through replay
    metrics.write_json(str(tmp_path / "config.json"), json.loads(json.dumps(c.to_dict())))
    train.run(config.validate(c), str(tmp_path), progress=False)
    lib = library.load(str(tmp_path / "library"))
    (member,) = lib.members
    assert library.is_usfa(member) and member.policies.tolist() == [[1, 0], [0, 1]]
    obs, _ = lib.env.reset(jax.random.key(0), lib.env.default_params())
    w = jnp.asarray((0.5, -1.0))
    got = library.psi(lib, obs, w)  # [S, C, A, D]
    C = gpi.candidates(gpi.CandidateSpec(), w, jnp.asarray(member.policies))
    net = library.network(member, lib.env)
    for seed in range(2):
        params = jax.tree.map(lambda x, seed=seed: x[seed], member.params)
        np.testing.assert_allclose(got[seed], net.apply(params, obs, C), rtol=1e-6)
    tasks = [(1.0, -1.0), (-0.5, 1.0)]  # one negative coefficient each over w1, w2
    key = jax.random.key(7)
    plain = library.evaluate(lib, tasks, key, 20)
    # U = alpha_+ Q*_+ + |alpha_-| 1e6 / (1 - gamma) with features anywhere in +-1e6: too
    # loose to bind, and L is one of GPI's candidates: constrained GPI is GPI
    loose = cgpi.Settings(-1e6, 1e6, 0.9)
    np.testing.assert_array_equal(library.evaluate(lib, tasks, key, 20, constrained=loose), plain)
    tight = library.evaluate(lib, tasks, key, 20, constrained=cgpi.Settings(0.0, 1.0, 0.9))
    assert tight.shape == plain.shape and np.all(np.isfinite(tight))
    assert lib.members[0].info["budget"]["episodes"] == 40
    # task inference acts by GPI over the USFA's candidates for its estimate of w
    agent = regress_w.make(
        lib.env.inputs(),
        member.params,
        member.policies,
        member.info["hidden"],
        library_source=library.source(member, lib.env),
    )
    params = agent.init_params(jax.random.key(3), index=1)
    w_hat = params["w"]
    action, _ = agent.act_greedy(params, (), obs[None])
    want = gpi.gpi_action(library.psi(lib, obs[None], w_hat)[1], w_hat)
    np.testing.assert_array_equal(action, want)
    # constrained GPI needs the discount the SFs were trained with (recorded on export)
    from sfagents import gpi_eval
    from sfagents.launch import jobs

    assert gpi_eval.discounts(lib) == {0.9}
    g = base.get_config()
    g.job, g.gpi_eval.constrained = "gpi_eval", True
    g.gpi_eval.libraries = (f"U={tmp_path / 'library'}",)
    g.learner.discount = 0.95
    with pytest.raises(SystemExit):
        jobs.validate_gpi_eval(g, str(tmp_path / "eval"))
    g.learner.discount = 0.9
    assert jobs.validate_gpi_eval(g, str(tmp_path / "eval")) == {"U": str(tmp_path / "library")}
    # and omega executes its chosen w by GPI over the candidates C(w)
    agent = omega.make(
        lib.env.inputs(),
        member.params,
        member.policies,
        member.info["hidden"],
        library_source=library.source(member, lib.env),
    )
    params = agent.init_params(jax.random.key(4), index=0)
    state = omega.OptionState(choice=jnp.full(1, 2), steps_left=jnp.ones(1, jnp.int32))
    action, _, _ = agent.act(params, state, obs[None], jax.random.key(5), 0.0)
    w = jnp.asarray(omega.PREFERENCES[2])
    want = gpi.gpi_action(library.psi(lib, obs[None], w)[0], w)
    np.testing.assert_array_equal(action, want)
    try:
        library.select(lib, [0])
    except library.LibraryError as error:
        assert "USFA" in str(error)
    else:
        raise AssertionError("select cut a USFA")


def test_one_seed_s_batch_split_over_two_devices_updates_as_the_whole_batch():
    agent = usfa.make(Inputs((6,)), [(1.0, 0.0), (0.0, 1.0)], (1.0, 0.0), num_z=3, sigma=0.3)
    # eps = 1: Adam's step is then close to linear in the gradient, so float rounding in the
    # gradient (the split sums it in another order) stays rounding in the parameters
    cfg = learner.LearnerConfig(learning_rate=1e-2, adam_eps=1.0)
    S, B = 2, 512
    keys = jax.random.split(jax.random.key(0), 6)
    batch = Transition(
        obs_tm1=jax.random.normal(keys[0], (S, B, 6)),
        action_tm1=jax.random.randint(keys[1], (S, B), 0, 4),
        reward_t=jnp.zeros((S, B)),
        phi_t=jax.random.uniform(keys[2], (S, B, 2)),
        obs_t=jax.random.normal(keys[3], (S, B, 6)),
        terminated_t=jax.random.uniform(keys[4], (S, B)) < 0.1,
        extra=jax.random.normal(keys[5], (S, B, 3, 2)),
    )
    state = jax.vmap(lambda k: learner.init(agent, cfg, k, None))(jax.random.split(keys[0], S))
    out = {}
    for data in (1, 2):
        mesh = parallel.seed_mesh(S, 1, data)
        split = parallel.batch_splitter(mesh)
        spmd = parallel.SEEDS if split else None
        step = jax.jit(
            jax.vmap(
                lambda st, b, split=split: learner.update(agent, cfg, st, b, keys[0], split),
                spmd_axis_name=spmd,
            )
        )
        placed = jax.device_put((state, batch), parallel.per_seed(mesh))
        text = step.lower(*placed).compile().as_text()
        assert (" all-reduce(" in text or " all-reduce-start(" in text) == (data == 2)
        out[data] = jax.device_get(step(*placed))
    (whole, m1), (split_state, m2) = out[1], out[2]
    np.testing.assert_allclose(m2["loss"], m1["loss"], rtol=1e-5)
    for a, b in zip(
        jax.tree.leaves(whole.params), jax.tree.leaves(split_state.params), strict=True
    ):
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-7)
    assert not all(
        np.array_equal(a, b)
        for a, b in zip(jax.tree.leaves(whole.params), jax.tree.leaves(state.params), strict=True)
    )
