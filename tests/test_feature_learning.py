"""Feature learning (paper Exp. 10; protocol section 2, "Feature learning").

phi_tilde(s, a) = sigmoid(MLP(s)[a]) is learned by regressing the rewards of four training
tasks jointly with a unit-column linear head. Expectations here are computed by hand or in
numpy, independently of the code under test; the key test is span recovery on a synthetic
problem with known features (principal angles between column spaces).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from spec_reference import nonzero_inputs

from sfagents import feature_learning as fl
from sfagents.envs.scavenger import Scavenger

ARENA, CHANNELS, A = 11, 4, 4
OBS_SHAPE = (ARENA, ARENA, CHANNELS)
AGENT_CHANNEL = 2  # channels [type 0, type 1, agent, wall]
SPEC_MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]])  # UP, DOWN, LEFT, RIGHT as (dx, dy)
# Small protocol used by the `train` tests (compiled once per module, shared by fixtures).
TINY = fl.Settings(dim=2, iterations=12, fill_iterations=8, min_size=200)
# The reference data stream (100-step episodes, 10 per iteration), shared to compile once.
DATA_ENV = Scavenger(episode_length=TINY.episode_length)
_collect = jax.jit(fl.collect, static_argnums=(1, 2))
TRAIN_TASKS = fl.unit_tasks(fl.PAPER_TASKS)
_add = functools.partial(fl.add, inputs=DATA_ENV.inputs())


def _np_sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.asarray(x, np.float64)))


def _random_obs(rng, n):
    return rng.integers(0, 2, (n, *OBS_SHAPE)).astype(np.float32)


def _max_principal_angle_deg(f, g) -> float:
    """Largest principal angle between the column spaces of f [N, p] and g [N, q]."""
    q1, _ = np.linalg.qr(np.asarray(f, np.float64))
    q2, _ = np.linalg.qr(np.asarray(g, np.float64))
    cosines = np.linalg.svd(q1.T @ q2, compute_uv=False)
    return float(np.degrees(np.arccos(np.clip(cosines.min(), -1.0, 1.0))))


def _tree_max_abs_diff(a, b) -> float:
    return max(
        float(np.abs(x - y).max())
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


# --------------------------------------------------------------------------
# 1. Training tasks.
# --------------------------------------------------------------------------


def test_train_tasks_are_the_four_paper_tasks_at_unit_norm():
    s = 1.0 / np.sqrt(2.0)
    expected = np.array([[1.0, 0.0], [0.0, 1.0], [s, s], [-s, s]])
    np.testing.assert_allclose(TRAIN_TASKS, expected, atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(TRAIN_TASKS, axis=1), 1.0, atol=1e-7)
    # w3 = [1, -1] is held out: no training task is [1, -1] at any positive scale (note that
    # w4 = [-1, 1] is its negative, so w3's reward is still linear in the training rewards)
    held_out = np.array([1.0, -1.0]) / np.sqrt(2.0)
    assert (TRAIN_TASKS @ held_out).max() < 1.0 - 1e-3


# --------------------------------------------------------------------------
# 2. phi_tilde.
# --------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_phi_tilde_is_sigmoid_of_the_mlp_row_of_the_action(dim):
    rng = np.random.default_rng(0)
    net = fl.model(dim, TINY.hidden, DATA_ENV)
    params = net.init(jax.random.key(dim), jnp.zeros(OBS_SHAPE))
    obs = _random_obs(rng, 16)
    action = rng.integers(0, A, 16).astype(np.int32)
    got = np.asarray(fl.phi_tilde(net, params, jnp.asarray(obs), jnp.asarray(action), dim))
    assert got.shape == (16, dim)
    assert (got > 0).all() and (got < 1).all()

    raw = np.asarray(net.apply(params, jnp.asarray(obs)))
    assert raw.shape == (16, A * dim)
    expected = _np_sigmoid(raw.reshape(16, A, dim)[np.arange(16), action])
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)

    jitted = jax.jit(lambda p, o, a: fl.phi_tilde(net, p, o, a, dim))(params, obs, action)
    np.testing.assert_allclose(jitted, expected, rtol=1e-5, atol=1e-6)
    vmapped = jax.vmap(lambda o, a: fl.phi_tilde(net, params, o, a, dim))(obs, action)
    assert vmapped.shape == (16, dim)
    np.testing.assert_allclose(vmapped, expected, rtol=1e-5, atol=1e-6)
    # and vmapped over parameter sets (seeds)
    params2 = net.init(jax.random.key(100), jnp.zeros(OBS_SHAPE))
    stacked = jax.tree.map(lambda x, y: jnp.stack([x, y]), params, params2)
    both = jax.vmap(lambda p: fl.phi_tilde(net, p, obs, action, dim))(stacked)
    np.testing.assert_allclose(both[0], expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(both[1], fl.phi_tilde(net, params2, obs, action, dim), atol=1e-6)


# --------------------------------------------------------------------------
# 3. normalize_columns.
# --------------------------------------------------------------------------


def test_normalize_columns_by_hand():
    head = jnp.array([[3.0, 0.0, 0.0, -1.0], [4.0, 2.0, 0.0, 1.0]])
    got = np.asarray(fl.normalize_columns(head))
    s = 1.0 / np.sqrt(2.0)
    expected = np.array([[0.6, 0.0, 0.0, -s], [0.8, 1.0, 0.0, s]])
    np.testing.assert_allclose(got, expected, atol=1e-6)
    assert np.isfinite(got).all()
    np.testing.assert_array_equal(got[:, 2], 0.0)  # a zero column stays zero
    norms = np.linalg.norm(got, axis=0)
    np.testing.assert_allclose(norms[[0, 1, 3]], 1.0, atol=1e-6)

    random = jax.random.normal(jax.random.key(0), (3, 5)) * 7.0
    np.testing.assert_allclose(np.linalg.norm(fl.normalize_columns(random), axis=0), 1.0, atol=1e-6)


# --------------------------------------------------------------------------
# 4. balanced_keep.
# --------------------------------------------------------------------------


def test_balanced_keep_keeps_every_pickup_and_as_many_uniform_no_pickups():
    rng = np.random.default_rng(0)
    picked = np.zeros(40, bool)
    picked[rng.choice(40, 5, replace=False)] = True
    n_pick, n_no = 5, 35
    num_keys = 4000
    keep = np.asarray(
        jax.jit(jax.vmap(fl.balanced_keep, in_axes=(0, None)))(
            jax.random.split(jax.random.key(0), num_keys), jnp.asarray(picked)
        )
    )
    assert keep.shape == (num_keys, 40) and keep.dtype == bool
    assert keep[:, picked].all()  # every pickup
    np.testing.assert_array_equal(keep[:, ~picked].sum(axis=1), n_pick)  # exactly as many

    # uniform: each no-pickup kept with probability 5/35 (std ~0.0055 over 4000 keys)
    freq = keep[:, ~picked].mean(axis=0)
    np.testing.assert_allclose(freq, n_pick / n_no, atol=0.03)
    # a uniform subset, not just uniform marginals: P(both of two given no-pickups) =
    # C(33, 3) / C(35, 5) = (5 * 4) / (35 * 34), for neighbours and for far pairs alike
    no = keep[:, ~picked]
    pair = n_pick * (n_pick - 1) / (n_no * (n_no - 1))
    adjacent = (no[:, :-1] & no[:, 1:]).mean()
    far = (no[:, : n_no // 2] & no[:, n_no // 2 : 2 * (n_no // 2)]).mean()
    np.testing.assert_allclose([adjacent, far], pair, atol=0.004)
    # different keys give different subsets
    assert len({tuple(row) for row in no[:100]}) > 90


def test_balanced_keep_edge_cases():
    key = jax.random.key(3)
    none = np.asarray(fl.balanced_keep(key, jnp.zeros(20, bool)))
    np.testing.assert_array_equal(none, False)  # no pickups: nothing kept

    few_no_pickups = np.ones(10, bool)
    few_no_pickups[[2, 7]] = False  # 8 pickups, 2 no-pickups: all kept
    np.testing.assert_array_equal(fl.balanced_keep(key, jnp.asarray(few_no_pickups)), True)
    np.testing.assert_array_equal(fl.balanced_keep(key, jnp.ones(6, bool)), True)

    equal = np.array([True, False] * 5)  # as many no-pickups as pickups: all kept
    np.testing.assert_array_equal(fl.balanced_keep(key, jnp.asarray(equal)), True)


# --------------------------------------------------------------------------
# 5. add.
# --------------------------------------------------------------------------


def _inputs(obs):
    """The entries of images [n, 11, 11, C] the buffer keeps (the network's inputs)."""
    return obs.reshape(len(obs), -1)[:, nonzero_inputs(CHANNELS)]


def _empty_buffer(capacity):
    return fl.Buffer(
        obs=jnp.zeros((capacity, len(nonzero_inputs(CHANNELS))), jnp.uint8),
        action=jnp.zeros((capacity,), jnp.int32),
        phi=jnp.zeros((capacity, 2), jnp.float32),
        size=jnp.zeros((), jnp.int32),
    )


def _batch(rng, n, picked):
    obs = _random_obs(rng, n)
    action = rng.integers(0, A, n).astype(np.int32)
    kinds = rng.integers(0, 2, n)
    phi = np.zeros((n, 2), np.float32)
    phi[np.flatnonzero(picked), kinds[picked]] = 1.0
    return obs, action, phi


def test_add_writes_the_kept_transitions_contiguously_in_order():
    rng = np.random.default_rng(1)
    capacity = 64
    add = jax.jit(_add)
    buffer = _empty_buffer(capacity)
    expected_obs, expected_action, expected_phi = [], [], []
    for i in range(3):
        picked = rng.random(20) < 0.3
        obs, action, phi = _batch(rng, 20, picked)
        key = jax.random.key(i)
        keep = np.asarray(fl.balanced_keep(key, jnp.asarray(picked)))
        assert keep.sum() == 2 * picked.sum()  # enough no-pickups at this rate
        buffer = add(buffer, key, obs, action, phi)
        expected_obs.append(_inputs(obs[keep]))
        expected_action.append(action[keep])
        expected_phi.append(phi[keep])
        n = sum(len(x) for x in expected_action)
        assert int(buffer.size) == n

    n = int(buffer.size)
    assert buffer.obs.dtype == jnp.uint8
    np.testing.assert_array_equal(buffer.obs[:n].astype(np.float32), np.concatenate(expected_obs))
    np.testing.assert_array_equal(buffer.action[:n], np.concatenate(expected_action))
    np.testing.assert_array_equal(buffer.phi[:n], np.concatenate(expected_phi))
    # nothing written past size
    np.testing.assert_array_equal(buffer.obs[n:], 0)
    np.testing.assert_array_equal(buffer.action[n:], 0)
    np.testing.assert_array_equal(buffer.phi[n:], 0)


def test_add_past_capacity_drops_the_extra_and_keeps_earlier_content():
    rng = np.random.default_rng(2)
    capacity = 6
    add = jax.jit(_add)
    all_picked = np.ones(4, bool)  # every transition has a pickup: all 4 kept
    first = _batch(rng, 4, all_picked)
    second = _batch(rng, 4, all_picked)
    third = _batch(rng, 4, all_picked)
    buffer = add(_empty_buffer(capacity), jax.random.key(0), *first)
    assert int(buffer.size) == 4
    buffer = add(buffer, jax.random.key(1), *second)
    assert int(buffer.size) == capacity  # 8 offered, capacity 6
    expected_obs = _inputs(np.concatenate([first[0], second[0][:2]]))
    expected_action = np.concatenate([first[1], second[1][:2]])
    expected_phi = np.concatenate([first[2], second[2][:2]])
    np.testing.assert_array_equal(buffer.obs.astype(np.float32), expected_obs)
    np.testing.assert_array_equal(buffer.action, expected_action)
    np.testing.assert_array_equal(buffer.phi, expected_phi)
    # a full buffer is left untouched
    full = add(buffer, jax.random.key(2), *third)
    assert int(full.size) == capacity
    for a, b in zip(jax.tree.leaves(full), jax.tree.leaves(buffer), strict=True):
        np.testing.assert_array_equal(a, b)


def test_add_with_no_pickups_adds_nothing():
    rng = np.random.default_rng(3)
    buffer = _empty_buffer(8)
    buffer = _add(buffer, jax.random.key(0), *_batch(rng, 5, np.zeros(5, bool)))
    assert int(buffer.size) == 0
    np.testing.assert_array_equal(buffer.obs, 0)


# --------------------------------------------------------------------------
# 6. multitask_step.
# --------------------------------------------------------------------------


def _synthetic(rng, n):
    """Random binary images and actions with known features phi_k(s, a) = obs[a + 1, 0, k]
    (row 0 is left out: the agent stands at [0, 0], where no object ever is)."""
    obs = _random_obs(rng, n)
    action = rng.integers(0, A, n).astype(np.int32)
    phi = obs[np.arange(n), action + 1, 0, :2]
    return obs, action, phi


def _regression_batch(rng, n):
    obs, action, phi = _synthetic(rng, n)
    return obs, action, phi @ TRAIN_TASKS.T


def test_multitask_step_loss_is_the_mean_squared_error_over_batch_and_tasks():
    rng = np.random.default_rng(4)
    net = fl.model(3, TINY.hidden, DATA_ENV)
    learner = fl.init_learner(net, jax.random.key(0), OBS_SHAPE, 3, 4, 3e-3)
    np.testing.assert_array_equal(learner.head, np.zeros((3, 4)))  # W starts at zero
    head = rng.standard_normal((3, 4)).astype(np.float32)
    learner = learner._replace(head=jnp.asarray(head))
    obs, action, targets = _regression_batch(rng, 32)

    raw = np.asarray(net.apply(learner.params, jnp.asarray(obs)), np.float64)
    features = _np_sigmoid(raw.reshape(32, A, 3)[np.arange(32), action])
    expected = np.mean([(features @ head[:, j] - targets[:, j]) ** 2 for j in range(4)])

    np.testing.assert_allclose(
        fl.regression_loss(net, learner.params, learner.head, obs, action, targets),
        expected,
        rtol=1e-5,
    )
    _, loss = fl.multitask_step(net, learner, obs, action, targets, 3e-3)
    np.testing.assert_allclose(loss, expected, rtol=1e-5)  # the loss before the step


def test_multitask_step_leaves_unit_columns_and_a_zero_column_zero():
    rng = np.random.default_rng(5)
    net = fl.model(2, TINY.hidden, DATA_ENV)
    learner = fl.init_learner(net, jax.random.key(1), OBS_SHAPE, 2, 4, 3e-3)
    obs, action, targets = _regression_batch(rng, 64)
    targets = targets.copy()
    targets[:, 2] = 0.0  # task 2 has no signal: its column gets no gradient from W = 0
    step = jax.jit(lambda lr, o, a, t: fl.multitask_step(net, lr, o, a, t, 3e-3))
    for _ in range(3):
        learner, loss = step(learner, obs, action, targets)
        head = np.asarray(learner.head)
        assert np.isfinite(head).all() and np.isfinite(loss)
        np.testing.assert_array_equal(head[:, 2], 0.0)
        np.testing.assert_allclose(np.linalg.norm(head[:, [0, 1, 3]], axis=0), 1.0, atol=1e-5)
    for leaf in jax.tree.leaves(learner.params):
        assert np.isfinite(np.asarray(leaf)).all()


def test_multitask_step_decreases_the_loss_on_a_fixed_batch():
    """128 samples of the learnable rule phi_k(s, a) = obs[a + 1, 0, k]; lr 1e-2 (3e-3 also gets
    there, after a longer plateau) for 600 steps."""
    rng = np.random.default_rng(6)
    net = fl.model(2, TINY.hidden, DATA_ENV)
    learner = fl.init_learner(net, jax.random.key(2), OBS_SHAPE, 2, 4, 1e-2)
    obs, action, targets = _regression_batch(rng, 128)

    @jax.jit
    def run(learner):
        def body(learner, _):
            return fl.multitask_step(net, learner, obs, action, targets, 1e-2)

        return jax.lax.scan(body, learner, None, length=600)

    learner, losses = run(learner)
    losses = np.asarray(losses)
    assert np.isfinite(losses).all()
    # at W = 0 the loss is the mean of r^2
    np.testing.assert_allclose(losses[0], np.mean(targets**2), rtol=1e-5)
    assert losses[0] > losses[1] > losses[100] > losses[300] > losses[-1]
    assert losses[-10:].mean() < 0.01 * losses[:10].mean()
    assert losses[-1] < 1e-3
    np.testing.assert_allclose(np.linalg.norm(learner.head, axis=0), 1.0, atol=1e-5)


# --------------------------------------------------------------------------
# 7. Span recovery on a synthetic problem with known features.
# --------------------------------------------------------------------------


def test_learned_features_span_the_true_features_on_held_out_data():
    """phi_true_k(s, a) = obs[a + 1, 0, k] (k in {0, 1}) on random binary 11 x 11 x 4 images,
    rewards r_j = phi_true . w_j of the four training tasks. After 3,000 multitask steps (batches of
    128, lr 3e-3) the column space of phi_tilde over 2,048 held-out samples is within 5
    degrees of phi_true's (observed ~0.5 degree); an untrained model's is ~88 degrees away.
    The held-out task w3 = [1, -1] is then regressed on phi_tilde almost exactly.
    """
    rng = np.random.default_rng(0)
    n_train, n_test, steps, lr = 16384, 2048, 3000, 3e-3
    obs, action, phi_true = _synthetic(rng, n_train + n_test)
    assert np.linalg.matrix_rank(phi_true[n_train:]) == 2
    rewards = phi_true @ TRAIN_TASKS.T
    test_obs, test_action, test_phi = obs[n_train:], action[n_train:], phi_true[n_train:]

    net = fl.model(2, TINY.hidden, DATA_ENV)
    learner = fl.init_learner(net, jax.random.key(0), OBS_SHAPE, 2, 4, lr)
    untrained = fl.phi_tilde(net, learner.params, test_obs, test_action, 2)
    untrained_angle = _max_principal_angle_deg(untrained, test_phi)

    train_obs, train_action = jnp.asarray(obs[:n_train]), jnp.asarray(action[:n_train])
    train_rewards = jnp.asarray(rewards[:n_train])

    @jax.jit
    def run(learner, key):
        def body(learner, key):
            idx = jax.random.randint(key, (128,), 0, n_train)
            return fl.multitask_step(
                net, learner, train_obs[idx], train_action[idx], train_rewards[idx], lr
            )

        return jax.lax.scan(body, learner, jax.random.split(key, steps))

    learner, losses = run(learner, jax.random.key(1))
    learned = np.asarray(fl.phi_tilde(net, learner.params, test_obs, test_action, 2))
    angle = _max_principal_angle_deg(learned, test_phi)

    assert untrained_angle > 45.0, untrained_angle
    assert angle < 5.0, angle
    assert float(np.mean(losses[-100:])) < 1e-3
    # held-out task: least squares of r3 = phi . [1, -1] on the learned features
    r3 = test_phi @ np.array([1.0, -1.0])
    fit = np.linalg.lstsq(learned.astype(np.float64), r3, rcond=None)[0]
    assert np.mean((learned @ fit - r3) ** 2) / np.var(r3) < 0.01


# --------------------------------------------------------------------------
# 8. collect.
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def collected():
    """One iteration's data of the reference protocol: 10 random-policy 100-step episodes."""
    data = _collect(jax.random.key(0), DATA_ENV, TINY.episodes_per_iteration)
    return tuple(np.asarray(x) for x in data)


def test_collect_returns_random_policy_transitions_consistent_with_the_environment(collected):
    env = DATA_ENV
    T, E = env.episode_length, TINY.episodes_per_iteration
    obs, action, phi = collected
    assert obs.shape == (T * E, *OBS_SHAPE)
    assert action.shape == (T * E,) and phi.shape == (T * E, 2)

    # phi is one-hot or zero
    assert set(np.unique(phi)) <= {0.0, 1.0}
    assert (phi.sum(axis=1) <= 1).all()
    assert phi.sum() > 0
    # observations: binary, agent channel one-hot at [0, 0]
    assert set(np.unique(obs)) <= {0.0, 1.0}
    agent = obs[..., AGENT_CHANNEL]
    np.testing.assert_array_equal(agent[:, 0, 0], 1.0)
    np.testing.assert_array_equal(agent.reshape(len(obs), -1).sum(axis=1), 1.0)
    # uniform random actions: each of the 4 with frequency 1/4 (std ~0.014 over 1,000)
    counts = np.bincount(action, minlength=A)
    assert counts.size == A
    np.testing.assert_allclose(counts / counts.sum(), 0.25, atol=0.06)

    # obs is the state acted on: a pickup of type k happens exactly when the target cell
    # (the egocentric (dx, dy) mod 11 of the action) holds an object of type k (walls hold none)
    target = SPEC_MOVES[action] % ARENA
    ahead = obs[np.arange(len(obs)), target[:, 0], target[:, 1], :2]
    np.testing.assert_array_equal(phi, ahead)

    # one episode per environment: it starts with all 10 objects, and each pickup removes one
    objects = obs[..., :2].sum(axis=(1, 2, 3)).reshape(T, E)
    phi_te = phi.sum(axis=1).reshape(T, E)
    np.testing.assert_array_equal(objects[0], env.num_objects)
    expected = env.num_objects - np.concatenate([np.zeros((1, E)), np.cumsum(phi_te, 0)[:-1]])
    np.testing.assert_array_equal(objects, expected)


@dataclasses.dataclass(frozen=True)
class _Unobserved(Scavenger):
    """Scavenger without `observe`: its data are the observations the steps return."""

    observe = None


def test_collect_without_observe_keeps_the_observations_the_steps_return(collected):
    """The two ways to the same data: observations drawn after the loop from the stored
    states (Scavenger has `observe`) or kept as the loop's steps return them (any env)."""
    env = _Unobserved(episode_length=DATA_ENV.episode_length)
    data = _collect(jax.random.key(0), env, TINY.episodes_per_iteration)
    for a, b in zip(collected, data, strict=True):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------
# 9. train (the whole protocol).
# --------------------------------------------------------------------------


@functools.cache
def _jitted_train():
    return jax.jit(fl.train, static_argnums=(1, 2))


def _jit_train():
    return lambda key, s: _jitted_train()(key, s, DATA_ENV)


@pytest.fixture(scope="module")
def tiny_runs():
    keys = jax.random.split(jax.random.key(11), 2)
    separate = [_jit_train()(k, TINY) for k in keys]
    vmapped = jax.jit(jax.vmap(fl.train, in_axes=(0, None, None)), static_argnums=(1, 2))(
        keys, TINY, DATA_ENV
    )
    return keys, separate, vmapped


def _expected_buffer_sizes(key, s: fl.Settings):
    """The buffer size after each iteration, replaying the protocol's data stream.

    Mirrors train's key derivation (key -> (init, loop); loop -> one key per iteration;
    each -> (collect, keep, train)), so that the gate can be checked iteration by iteration.
    """
    env = Scavenger(episode_length=s.episode_length)
    capacity = s.fill_iterations * 2 * s.episodes_per_iteration * env.num_objects
    collect = _collect
    keep = jax.jit(fl.balanced_keep)
    _, key_loop = jax.random.split(key)
    size, sizes = 0, []
    for i, k in enumerate(jax.random.split(key_loop, s.iterations)):
        key_collect, key_keep, _ = jax.random.split(k, 3)
        if i < s.fill_iterations:
            _, _, phi = collect(key_collect, env, s.episodes_per_iteration)
            picked = np.asarray(phi).any(axis=1)
            kept = np.asarray(keep(key_keep, jnp.asarray(picked)))
            assert kept.sum() == min(2 * picked.sum(), len(picked))
            size = min(size + int(kept.sum()), capacity)
        sizes.append(size)
    return np.array(sizes)


def test_train_losses_are_nan_until_the_buffer_holds_min_size(tiny_runs):
    keys, separate, _ = tiny_runs
    for key, (params, head, losses) in zip(keys, separate, strict=True):
        losses = np.asarray(losses)
        assert losses.shape == (TINY.iterations,)
        sizes = _expected_buffer_sizes(key, TINY)
        ready = sizes >= TINY.min_size
        assert not ready[0] and ready[-1]  # the gate is exercised both ways
        assert np.isnan(losses[~ready]).all()
        assert np.isfinite(losses[ready]).all()
        assert (losses[ready] > 0).all()
        # the head has unit columns (4 tasks, c = 2) and the parameters are finite
        head = np.asarray(head)
        assert head.shape == (TINY.dim, 4)
        np.testing.assert_allclose(np.linalg.norm(head, axis=0), 1.0, atol=1e-5)
        for leaf in jax.tree.leaves(params):
            assert np.isfinite(np.asarray(leaf)).all()


def test_train_never_ready_leaves_the_learner_untrained():
    s = TINY._replace(iterations=3, fill_iterations=2, min_size=10**6)  # above the capacity
    params, head, losses = _jit_train()(jax.random.key(5), s)
    assert np.isnan(np.asarray(losses)).all()
    np.testing.assert_array_equal(head, 0.0)  # W still at its zero initialisation
    fresh = fl.model(s.dim, TINY.hidden, DATA_ENV).init(jax.random.key(0), jnp.zeros(OBS_SHAPE))
    assert jax.tree.structure(params) == jax.tree.structure(fresh)


def test_train_two_keys_differ_and_vmap_equals_separate_calls(tiny_runs):
    keys, separate, (params_v, head_v, losses_v) = tiny_runs
    assert _tree_max_abs_diff(separate[0][0], separate[1][0]) > 1e-2
    for i, (params, head, losses) in enumerate(separate):
        row = jax.tree.map(lambda x, i=i: x[i], params_v)
        # Float rounding differs between the batched and unbatched programs, and Adam
        # amplifies it over long runs (~1e-1 in some weights after 40 iterations); over
        # 12 iterations the two agree to ~1e-6.
        assert _tree_max_abs_diff(row, params) < 1e-4
        np.testing.assert_allclose(head_v[i], head, atol=1e-4)
        np.testing.assert_allclose(losses_v[i], losses, rtol=1e-4)  # NaNs in the same places


def test_train_together_gives_each_dimension_what_train_gives_alone():
    """One data stream for c = 2 and 3 (what a phi_features job runs): each model, head and
    loss curve equals `train` of that c alone, bit for bit."""
    key, s = jax.random.key(3), TINY._replace(iterations=14, fill_iterations=8)
    together = jax.jit(fl.train_together, static_argnums=(1, 2, 3))(key, s, (2, 3), DATA_ENV)
    for dim, out in zip((2, 3), together, strict=True):
        alone = _jit_train()(key, s._replace(dim=dim))
        assert np.asarray(out[1]).shape == (dim, 4)
        for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(alone), strict=True):
            np.testing.assert_array_equal(a, b)
    assert np.isfinite(np.asarray(together[0][2])[-1])  # it trained


# --------------------------------------------------------------------------
# 10. heldout_regression_error.
# --------------------------------------------------------------------------


def _oracle_params(dim, scale=40.0):
    """Hand-built MLP weights with phi_tilde(s, a)[k] = sigmoid(scale * (ahead_k - 1/2)), where
    ahead_k is obs's type-k channel at the cell the action moves to: phi_tilde ~ phi to 2e-9.
    Features k >= 2 (if dim > 2) have logit 0: the constant 1/2."""
    net = fl.model(dim, TINY.hidden, DATA_ENV)
    params = net.init(jax.random.key(0), jnp.zeros(OBS_SHAPE))
    k0 = np.zeros((ARENA * ARENA * CHANNELS, 64), np.float32)
    k1 = np.zeros((64, 128), np.float32)
    k2 = np.zeros((128, A * dim), np.float32)
    b2 = np.zeros(A * dim, np.float32)
    for a in range(A):
        dx, dy = SPEC_MOVES[a] % ARENA
        for k in range(2):
            unit = 2 * a + k
            k0[(dx * ARENA + dy) * CHANNELS + k, unit] = 1.0  # flatten order [x, y, channel]
            k1[unit, unit] = 1.0
            k2[unit, a * dim + k] = scale
            b2[a * dim + k] = -scale / 2
    k0 = k0[nonzero_inputs(CHANNELS)]  # the rows of the inputs the network reads
    layers = params["params"]
    new = {
        "Dense_0": {"kernel": k0, "bias": np.zeros(64, np.float32)},
        "Dense_1": {"kernel": k1, "bias": np.zeros(128, np.float32)},
        "Dense_2": {"kernel": k2, "bias": b2},
    }
    assert set(layers) == set(new)
    return net, jax.tree.map(jnp.asarray, {"params": new})


HELDOUT_ENV = Scavenger(episode_length=50)


@functools.cache
def _heldout(dim):
    """heldout_regression_error under jit, for 40 episodes of 50 steps (compiled once per dim)."""
    net = fl.model(dim, TINY.hidden, DATA_ENV)
    run = jax.jit(lambda p, k, w: fl.heldout_regression_error(net, p, k, w, HELDOUT_ENV, 40))
    return lambda params, key, w: run(params, key, jnp.asarray(w, jnp.float32))


def test_oracle_params_reproduce_phi(collected):
    """Sanity check of the hand-built network against collected data."""
    obs, action, phi = collected
    net, params = _oracle_params(3)
    features = np.asarray(fl.phi_tilde(net, params, obs, action, 3))
    np.testing.assert_allclose(features[:, :2], phi, atol=1e-6)
    np.testing.assert_allclose(features[:, 2], 0.5, atol=1e-7)


@pytest.mark.parametrize("w", [(1.0, -1.0), (0.3, 2.0)])
def test_heldout_regression_error_is_zero_for_features_that_reproduce_phi(w):
    _, params = _oracle_params(3)
    out = _heldout(3)(params, jax.random.key(2), w)
    assert out["w_tilde"].shape == (3,)
    assert float(out["mse"]) < 1e-6
    assert 0.0 <= float(out["unexplained"]) < 1e-5
    # r = phi . w is exactly representable: w_tilde = [w, 0] (features linearly independent
    # over the kept transitions: pickups of both types and no-pickups)
    np.testing.assert_allclose(out["w_tilde"], [*w, 0.0], atol=1e-3)


def test_heldout_regression_error_of_a_constant_feature_is_the_variance():
    """phi_tilde = 1/2 everywhere (c = 1, all weights zero): the best fit is the mean reward,
    so the unexplained fraction is 1 (up to the tiny ridge)."""
    net = fl.model(1, TINY.hidden, DATA_ENV)
    params = jax.tree.map(jnp.zeros_like, net.init(jax.random.key(0), jnp.zeros(OBS_SHAPE)))
    out = _heldout(1)(params, jax.random.key(3), (1.0, -1.0))
    assert out["w_tilde"].shape == (1,)
    np.testing.assert_allclose(out["unexplained"], 1.0, atol=1e-3)
    assert float(out["mse"]) > 0.1  # rewards +-1 on half of the kept transitions


def test_heldout_regression_error_is_finite_for_collinear_features():
    """Three identical constant features (all weights zero, c = 3): rank-deficient, but the
    fit is still the mean reward (any w_tilde with sum / 2 = mean r), so the unexplained
    fraction is 1 and everything is finite."""
    _, oracle = _oracle_params(3)
    params = jax.tree.map(jnp.zeros_like, oracle)
    out = _heldout(3)(params, jax.random.key(3), (1.0, -1.0))
    assert np.isfinite(np.asarray(out["w_tilde"])).all()
    assert np.isfinite(float(out["mse"]))
    np.testing.assert_allclose(out["unexplained"], 1.0, atol=1e-3)


def test_heldout_regression_error_of_a_random_model_is_finite_and_in_range():
    params = fl.model(3, TINY.hidden, DATA_ENV).init(jax.random.key(4), jnp.zeros(OBS_SHAPE))
    out = _heldout(3)(params, jax.random.key(5), (1.0, -1.0))
    assert out["w_tilde"].shape == (3,)
    assert np.isfinite(float(out["mse"])) and np.isfinite(np.asarray(out["w_tilde"])).all()
    assert 0.0 <= float(out["unexplained"]) <= 1.5


def test_heldout_regression_error_of_several_tasks_fits_each_on_the_same_data():
    """w [K, D]: each task's fit is the one a call with that task alone gives (the same
    data, drawn from the same key), up to float32 rounding of the batched solve."""
    params = fl.model(3, TINY.hidden, DATA_ENV).init(jax.random.key(4), jnp.zeros(OBS_SHAPE))
    tasks = np.array([[1.0, -1.0], [0.6, 0.8], [-1.0, 0.0]], np.float32)
    both = _heldout(3)(params, jax.random.key(5), tasks)
    assert both["mse"].shape == both["unexplained"].shape == (3,)
    assert both["w_tilde"].shape == (3, 3)
    for k, w in enumerate(tasks):
        alone = _heldout(3)(params, jax.random.key(5), w)
        for name in ("mse", "unexplained", "w_tilde"):
            np.testing.assert_allclose(both[name][k], alone[name], rtol=1e-4, atol=1e-6)
    assert len({float(x) for x in both["unexplained"]}) == 3  # three different tasks
