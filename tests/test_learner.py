"""The learner's Adam (`learner.adam`) against a hand-computed first step and optax.adam."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sfagents import learner


def test_first_step_is_minus_lr_times_the_gradients_sign():
    """At t = 1, m = 0.1 g and v = 0.001 g^2, so the update is -lr g / (|g| + eps), up to
    float32's 1 - 0.999 (1.3e-5 off: a 6.4e-6 relative error, optax.adam's too)."""
    g = jnp.array([2.0, -0.5, 0.0, 1e-3])
    opt = learner.adam(0.1)
    updates, _ = opt.update(g, opt.init(g))
    np.testing.assert_allclose(updates, -0.1 * g / (jnp.abs(g) + 1e-8), rtol=1e-5)
    assert updates[2] == 0.0  # a parameter without gradient does not move


@pytest.mark.parametrize("learning_rate,eps", [(3e-4, 1e-8), (3e-2, 1e-3)])
def test_moments_are_optaxs_and_the_steps_agree_to_float_precision(learning_rate, eps):
    """Over 60 steps of gradients that vanish every third step: count, m and v equal
    optax.adam's bit for bit, and the updates its to a few float32 ulps."""
    key = jax.random.key(0)
    params = {"kernel": jax.random.normal(key, (40, 8)), "bias": jnp.zeros(8)}
    ours, ref = learner.adam(learning_rate, eps=eps), optax.adam(learning_rate, eps=eps)
    s_ours, s_ref = ours.init(params), ref.init(params)
    assert jax.tree.structure(s_ours) == jax.tree.structure(s_ref)  # checkpoints' tree
    for i in range(60):
        scale = 10.0 ** (i % 7 - 3) * (i % 3 != 0)
        grads = jax.tree.map(
            lambda x, i=i, scale=scale: (
                scale * jax.random.normal(jax.random.fold_in(key, i), x.shape)
            ),
            params,
        )
        u_ours, s_ours = ours.update(grads, s_ours, params)
        u_ref, s_ref = ref.update(grads, s_ref, params)
        for a, b in zip(jax.tree.leaves(s_ours), jax.tree.leaves(s_ref), strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(jax.tree.leaves(u_ours), jax.tree.leaves(u_ref), strict=True):
            np.testing.assert_allclose(a, b, rtol=2e-6, atol=1e-12)


def test_the_optimizer_leaves_frozen_params_alone():
    params = {"net": jnp.ones(3), learner.FROZEN: {"w": jnp.ones(2)}}
    opt = learner.optimizer(learner.LearnerConfig(learning_rate=0.5))
    grads = jax.tree.map(jnp.ones_like, params)
    updates, _ = opt.update(grads, opt.init(params), params)
    np.testing.assert_allclose(updates["net"], -0.5, rtol=1e-5)
    np.testing.assert_array_equal(updates[learner.FROZEN]["w"], 0.0)
