"""Q-learning math against hand-computed cases, under jit and vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfagents import learner, replay
from sfagents.agents import dqn
from sfagents.envs.scavenger import Scavenger
from sfagents.types import Transition

INPUTS = Scavenger().inputs()


@pytest.mark.parametrize(
    "q_tm1, a, r, q_t, expected",
    [
        ([1.0, 2.0, 3.0, 4.0], 2, 1.0, [0.0, 5.0, 1.0, 2.0], 1.0 + 0.9 * 5.0 - 3.0),
        ([0.0, 0.0, 0.0, 0.0], 0, -1.0, [-2.0, -3.0, -1.0, -4.0], -1.0 + 0.9 * -1.0),
        ([0.5, 0.5, 0.5, 0.5], 3, 0.0, [0.0, 0.0, 0.0, 0.0], -0.5),
    ],
)
def test_td_error_hand_computed(q_tm1, a, r, q_t, expected):
    td = jax.jit(dqn.q_learning_td)(jnp.array(q_tm1), a, r, 0.9, jnp.array(q_t))
    np.testing.assert_allclose(td, expected, rtol=1e-6)
    # A terminal s_t (discount 0) does not bootstrap: the target is r alone.
    td = jax.jit(dqn.q_learning_td)(jnp.array(q_tm1), a, r, 0.0, jnp.array(q_t))
    np.testing.assert_allclose(td, r - q_tm1[a], rtol=1e-6)


def test_td_error_vmaps_and_stops_gradient_through_target():
    q_tm1 = jnp.array([[1.0, 2.0], [0.0, 1.0]])
    q_t = jnp.array([[3.0, 0.0], [1.0, 2.0]])
    td = jax.vmap(dqn.q_learning_td)(
        q_tm1, jnp.array([1, 0]), jnp.array([0.0, 1.0]), jnp.array([0.5, 0.5]), q_t
    )
    np.testing.assert_allclose(td, [0.5 * 3.0 - 2.0, 1.0 + 0.5 * 2.0 - 0.0])
    grad_target = jax.grad(lambda qt: dqn.q_learning_td(q_tm1[0], 1, 0.0, 0.9, qt))(q_t[0])
    np.testing.assert_array_equal(grad_target, 0.0)


def test_epsilon_greedy_ties_go_to_first_index_and_epsilon_one_is_uniform():
    values = jnp.array([[1.0, 3.0, 3.0, 0.0]] * 4000)
    greedy = dqn.epsilon_greedy(jax.random.key(0), values, 0.0)
    np.testing.assert_array_equal(greedy, 1)
    uniform = np.asarray(dqn.epsilon_greedy(jax.random.key(1), values, 1.0))
    counts = np.bincount(uniform, minlength=4) / uniform.size
    np.testing.assert_allclose(counts, 0.25, atol=0.03)


def _batch(key, size=10):
    k1, k2, k3, k4 = jax.random.split(key, 4)
    obs = (jax.random.uniform(k1, (size, 11, 11, 4)) < 0.1).astype(jnp.float32)
    return Transition(
        obs_tm1=obs,
        action_tm1=jax.random.randint(k2, (size,), 0, 4),
        reward_t=jax.random.choice(k3, jnp.array([-1.0, 0.0, 1.0]), (size,)),
        phi_t=jnp.zeros((size, 2)),
        obs_t=(jax.random.uniform(k4, (size, 11, 11, 4)) < 0.1).astype(jnp.float32),
        terminated_t=jnp.arange(size) % 3 == 0,
    )


def test_loss_is_half_sum_of_squared_td_errors():
    agent = dqn.make(INPUTS)
    params = agent.init_params(jax.random.key(0))
    batch = _batch(jax.random.key(1))
    net = dqn.networks.MLP(INPUTS, num_outputs=4)
    q_tm1, q_t = net.apply(params, batch.obs_tm1), net.apply(params, batch.obs_t)
    gamma_t = np.where(batch.terminated_t, 0.0, 0.9)  # terminal s_t: no bootstrap
    td = batch.reward_t + gamma_t * q_t.max(-1) - q_tm1[jnp.arange(10), batch.action_tm1]
    loss, _ = agent.loss(params, params, batch)
    np.testing.assert_allclose(loss, 0.5 * np.sum(np.square(td)), rtol=1e-5)


def test_learner_step_reduces_loss_on_a_fixed_batch():
    agent = dqn.make(INPUTS)
    cfg = learner.LearnerConfig(learning_rate=1e-3)
    batch = _batch(jax.random.key(2))
    example = jax.tree.map(lambda x: x[0], batch)
    state = learner.init(agent, cfg, jax.random.key(0), example)
    step = jax.jit(lambda s, k: learner.update(agent, cfg, s, batch, k))
    first = None
    for i in range(50):
        state, m = step(state, jax.random.key(i))
        first = m["loss"] if first is None else first
    assert state.num_updates == 50
    assert m["loss"] < 0.5 * first


def _tree_equal(a, b):
    pairs = zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    return all(bool(jnp.array_equal(x, y)) for x, y in pairs)


def test_target_network_is_copied_every_period_and_replay_waits_for_min_size():
    agent = dqn.make(INPUTS)
    cfg = learner.LearnerConfig(
        learning_rate=1e-3,
        target_period=3,
        replay_capacity=40,
        replay_batch_size=8,
        replay_min_size=20,
    )
    batch = _batch(jax.random.key(3))
    state = learner.init(agent, cfg, jax.random.key(0), jax.tree.map(lambda x: x[0], batch))
    step = jax.jit(lambda s, k: learner.update(agent, cfg, s, batch, k))
    params0 = state.params
    state, _ = step(state, jax.random.key(0))  # 10 stored < 20: no update
    assert state.num_updates == 0 and int(state.replay.size) == 10
    assert _tree_equal(state.params, params0)
    for i in range(1, 4):  # updates 1, 2, 3: the copy happens at 3
        state, _ = step(state, jax.random.key(i))
        assert _tree_equal(state.target_params, state.params) == (int(state.num_updates) == 3)
    assert int(state.replay.size) == 40 and int(state.replay.position) == 0


def test_replay_updates_take_that_many_sampled_steps_per_fresh_batch():
    """replay_updates=3: one call stores the batch once and takes three steps, each on its
    own sample, the same as three steps of a learner that stores nothing new in between."""
    agent = dqn.make(INPUTS)
    base = dict(learning_rate=1e-3, replay_capacity=40, replay_batch_size=8, replay_min_size=10)
    batch = _batch(jax.random.key(3))
    example = jax.tree.map(lambda x: x[0], batch)
    three = learner.LearnerConfig(**base, replay_updates=3)
    state = learner.init(agent, three, jax.random.key(0), example)
    after, metrics = jax.jit(lambda s, k: learner.update(agent, three, s, batch, k))(
        state, jax.random.key(5)
    )
    assert int(after.num_updates) == 3 and int(after.replay.size) == 10
    assert metrics["loss"].shape == ()
    one = learner.LearnerConfig(**base)

    @jax.jit
    def manual_steps(state):
        state = state._replace(replay=replay.add(state.replay, batch))
        for key in jax.random.split(jax.random.key(5), 3):
            state, _ = learner._step(agent, one, state, replay.sample(state.replay, key, 8))
        return state

    manual = manual_steps(state)
    # equal up to float32 rounding: a scan of three steps against three unrolled ones
    jax.tree.map(
        lambda x, y: np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7),
        after.params,
        manual.params,
    )
    assert not _tree_equal(after.params, state.params)


def test_replay_updates_without_replay_are_refused():
    from sfagents import config as config_lib
    from sfagents.checks import ConfigError
    from sfagents.configs import base

    c = base.get_config()
    c.learner.replay_updates = 4
    with pytest.raises(ConfigError, match="config.learner.replay_updates=4 is invalid"):
        config_lib.validate(c)
