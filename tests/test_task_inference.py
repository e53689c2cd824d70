"""Task inference (paper Exp. 9, p = 2): both estimators against exact answers."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sfagents import learner
from sfagents import task_inference as ti


def _data(key, n, d, w):
    phi = jax.random.normal(key, (n, d))
    return phi, phi @ jnp.asarray(w, jnp.float32)


@pytest.mark.parametrize("w", [(1.0, -1.0), (0.3, 2.0, -0.5)])
def test_closed_form_recovers_w_from_noiseless_data_and_equals_lstsq(w):
    phi, r = _data(jax.random.key(0), 200, len(w), w)
    stats = ti.init_statistics(len(w))
    for chunk in range(0, 200, 10):  # online: ten transitions at a time
        stats = jax.jit(ti.accumulate)(stats, phi[chunk : chunk + 10], r[chunk : chunk + 10])
    w_hat = ti.solve(stats)
    np.testing.assert_allclose(w_hat, w, atol=1e-5)
    lstsq = np.linalg.lstsq(np.asarray(phi, np.float64), np.asarray(r, np.float64), rcond=None)[0]
    np.testing.assert_allclose(w_hat, lstsq, atol=1e-5)


def test_closed_form_equals_lstsq_on_noisy_one_hot_data():
    rng = np.random.default_rng(1)
    kinds = rng.integers(-1, 2, 500)  # -1: no pickup, else the type collected
    phi = np.stack([kinds == 0, kinds == 1], axis=1).astype(np.float32)
    r = phi @ np.array([1.0, -1.0]) + 0.1 * rng.standard_normal(500)
    w_hat = ti.solve(ti.accumulate(ti.init_statistics(2), jnp.asarray(phi), jnp.asarray(r)))
    expected = np.linalg.lstsq(phi.astype(np.float64), r, rcond=None)[0]
    np.testing.assert_allclose(w_hat, expected, atol=1e-4)


def test_degenerate_data_gives_a_finite_estimate():
    stats = ti.init_statistics(2)
    np.testing.assert_array_equal(ti.solve(stats), [0.0, 0.0])  # nothing seen yet
    zeros = jnp.zeros((10, 2))
    np.testing.assert_array_equal(ti.solve(ti.accumulate(stats, zeros, jnp.zeros(10))), 0.0)
    only_type_0 = jnp.tile(jnp.array([[1.0, 0.0]]), (10, 1))  # rank-deficient
    w_hat = ti.solve(ti.accumulate(stats, only_type_0, jnp.ones(10)))
    assert np.isfinite(w_hat).all()
    np.testing.assert_allclose(w_hat, [1.0, 0.0], atol=1e-5)
    # the online estimator's loss and gradient are finite on the same data
    grad = jax.grad(ti.regression_loss)(jnp.array([0.1, -0.1]), zeros, jnp.zeros(10))
    np.testing.assert_array_equal(grad, 0.0)


def test_online_estimator_recovers_w_within_tolerance():
    """Adam (lr 3e-2) on batches of 10, as in protocol section 2: within 0.02 after 1,000 steps."""
    w_true = jnp.array([1.0, -1.0])
    w = ti.init_online(jax.random.key(0), 2)
    assert np.abs(np.asarray(w)).max() < 0.5  # N(0, 0.1^2)
    opt = learner.adam(3e-2)

    def step(carry, key):
        w, state = carry
        phi, r = _data(key, 10, 2, w_true)
        grads = jax.grad(ti.regression_loss)(w, phi, r)
        updates, state = opt.update(grads, state, w)
        return (optax.apply_updates(w, updates), state), None

    (w, _), _ = jax.lax.scan(step, (w, opt.init(w)), jax.random.split(jax.random.key(1), 1000))
    np.testing.assert_allclose(w, w_true, atol=0.02)


def test_init_online_is_normal_with_stddev_one_tenth():
    w = jax.vmap(lambda k: ti.init_online(k, 2))(jax.random.split(jax.random.key(0), 5000))
    np.testing.assert_allclose(np.std(np.asarray(w)), 0.1, rtol=0.05)
    np.testing.assert_allclose(np.mean(np.asarray(w)), 0.0, atol=0.01)


def test_estimators_vmap_over_seeds():
    phi, r = _data(jax.random.key(3), 40, 2, (0.5, 2.0))
    stats = jax.vmap(lambda _: ti.init_statistics(2))(jnp.arange(3))
    stats = jax.vmap(ti.accumulate, in_axes=(0, None, None))(stats, phi, r)
    np.testing.assert_allclose(jax.vmap(ti.solve)(stats), [[0.5, 2.0]] * 3, atol=1e-5)


def _regress_agent(estimator, behaviour="gpi_random_w"):
    from sfagents import networks
    from sfagents.agents import regress_w
    from sfagents.envs.scavenger import Scavenger

    inputs = Scavenger().inputs()
    net = networks.SFNetwork(inputs, 2, 4, 2)
    keys = jax.random.split(jax.random.key(0), 2)
    params = jax.vmap(net.init, in_axes=(0, None))(keys, jnp.zeros((11, 11, 4)))
    agent = regress_w.make(inputs, params, [[1, 0], [0, 1]], (64, 128), estimator, behaviour)
    return agent, net, params


def _batch(n=10):
    from sfagents.envs import wrappers
    from sfagents.envs.scavenger import Scavenger
    from sfagents.types import Transition

    env = Scavenger()
    obs = wrappers.reset(jax.random.key(5), env, env.default_params(), (n,)).obs
    phi = jax.nn.one_hot(jnp.arange(n) % 3, 2)  # type 0, type 1, nothing, ...
    r = phi @ jnp.array([1.0, -1.0])
    return Transition(obs, jnp.zeros(n, jnp.int32), r, phi, obs, jnp.zeros(n, bool))


def test_regress_w_agent_closed_form_fits_and_acts_by_gpi_with_its_estimate():
    from sfagents import gpi, learner

    agent, net, lib_params = _regress_agent("closed_form")
    cfg = learner.LearnerConfig(learning_rate=3e-2)
    batch = _batch()
    state = learner.init(agent, cfg, jax.random.key(1), jax.tree.map(lambda x: x[0], batch), 1)
    state, metrics = jax.jit(lambda s: learner.update(agent, cfg, s, batch, jax.random.key(2)))(
        state
    )
    np.testing.assert_allclose([metrics["w_hat_0"], metrics["w_hat_1"]], [1.0, -1.0], atol=1e-5)
    psi_params = jax.tree.map(lambda x: x[1], lib_params)  # seed index 1
    psi = net.apply(psi_params, batch.obs_tm1)
    action, _ = agent.act_greedy(state.params, (), batch.obs_tm1)
    np.testing.assert_array_equal(action, gpi.gpi_action(psi, jnp.array([1.0, -1.0])))
    for a, b in zip(
        jax.tree.leaves(state.params["frozen"]["psi"]), jax.tree.leaves(psi_params), strict=True
    ):
        np.testing.assert_array_equal(a, b)


def test_regress_w_agent_behaviour_is_gpi_under_a_fresh_uniform_w_per_env():
    from sfagents import gpi

    agent, net, lib_params = _regress_agent("online")
    params = agent.init_params(jax.random.key(1), 0)
    obs = _batch(64).obs_tm1
    key = jax.random.key(9)
    action, _, _ = agent.act(params, (), obs, key, 0.1)
    w = jax.random.uniform(key, (64, 2), minval=-1.0, maxval=1.0)
    psi = net.apply(jax.tree.map(lambda x: x[0], lib_params), obs)
    np.testing.assert_array_equal(action, gpi.gpi_action(psi, w))


def test_regress_w_agent_random_behaviour_draws_uniform_primitive_actions():
    """`behaviour="random"` (the paper's data): the action is uniform over the four,
    whatever the SFs say, and the estimate is learned and evaluated as before."""
    agent, _, _ = _regress_agent("closed_form", "random")
    params = agent.init_params(jax.random.key(1), 0)
    obs = _batch(4000).obs_tm1
    key = jax.random.key(9)
    action, _, _ = jax.jit(agent.act)(params, (), obs, key, 0.1)
    np.testing.assert_array_equal(action, jax.random.randint(key, (4000,), 0, 4))
    counts = np.bincount(np.asarray(action), minlength=4) / 4000  # std ~0.007
    np.testing.assert_allclose(counts, 0.25, atol=0.03)
    with pytest.raises(ValueError, match="behaviour='gpi' is invalid"):
        _regress_agent("online", "gpi")
