"""The networks' first layer leaves out the inputs that are 0 in every observation: checked
against protocol section 2's network written layer for layer on all 484 inputs."""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from spec_reference import nonzero_inputs

from sfagents import learner, networks
from sfagents.envs import scavenger
from sfagents.types import Inputs

ENV = scavenger.Scavenger()
INPUTS = ENV.inputs()


class Reference(nn.Module):
    """flatten(484) -> Dense 64 -> ReLU -> Dense 128 -> ReLU -> Dense: protocol section 2."""

    num_outputs: int

    @nn.compact
    def __call__(self, obs):
        x = obs.reshape(*obs.shape[:-3], -1)
        for width in (64, 128):
            x = nn.relu(nn.Dense(width, kernel_init=networks.fan_in_truncated_normal)(x))
        return nn.Dense(self.num_outputs, kernel_init=networks.fan_in_truncated_normal)(x)


def observations(key, n):
    return jax.vmap(scavenger.reset, in_axes=(0, None))(jax.random.split(key, n), ENV)[0]


def test_mlp_trains_like_the_reference_on_all_484_inputs():
    """Same initial weights on the kept rows; after 30 Adam steps on a regression the kept rows,
    the other layers and the outputs agree, and the reference's left-out rows have not moved."""
    ours, ref = networks.MLP(INPUTS, (64, 128), 8), Reference(8)
    obs0 = jnp.zeros(ENV.obs_shape)
    p_ours, p_ref = ours.init(jax.random.key(3), obs0), ref.init(jax.random.key(3), obs0)
    rows = nonzero_inputs(ENV.num_channels)
    left_out = np.setdiff1d(np.arange(484), rows)
    k0 = np.asarray(p_ref["params"]["Dense_0"]["kernel"])
    assert p_ours["params"]["Dense_0"]["kernel"].shape == (361, 64) and len(left_out) == 123
    np.testing.assert_array_equal(p_ours["params"]["Dense_0"]["kernel"], k0[rows])

    opt = learner.adam(3e-3)

    def train(net, params, key):
        state = opt.init(params)

        def step(carry, key):
            params, state = carry
            key_obs, key_y = jax.random.split(key)
            obs = observations(key_obs, 32)
            y = jax.random.normal(key_y, (32, 8))
            grads = jax.grad(lambda p: jnp.sum((net.apply(p, obs) - y) ** 2))(params)
            updates, state = opt.update(grads, state, params)
            return (optax.apply_updates(params, updates), state), None

        return jax.lax.scan(step, (params, state), jax.random.split(key, 30))[0][0]

    t_ours, t_ref = train(ours, p_ours, jax.random.key(9)), train(ref, p_ref, jax.random.key(9))
    k_ref = np.asarray(t_ref["params"]["Dense_0"]["kernel"])
    np.testing.assert_array_equal(k_ref[left_out], k0[left_out])
    assert not np.allclose(k_ref[rows], k0[rows])  # the kept rows did train
    np.testing.assert_allclose(t_ours["params"]["Dense_0"]["kernel"], k_ref[rows], atol=2e-6)
    for name in ("Dense_1", "Dense_2"):
        for leaf in ("kernel", "bias"):
            np.testing.assert_allclose(
                t_ours["params"][name][leaf], t_ref["params"][name][leaf], atol=2e-6
            )
    obs = observations(jax.random.key(11), 64)
    np.testing.assert_allclose(ours.apply(t_ours, obs), ref.apply(t_ref, obs), atol=1e-5)


def test_mlp_refuses_an_observation_of_another_shape():
    with pytest.raises(ValueError, match=r"observation shape \(2, 10, 11, 4\) does not end in"):
        networks.MLP(INPUTS, (64,), 4).init(jax.random.key(0), jnp.zeros((2, 10, 11, 4)))


@pytest.mark.parametrize("obs_shape", [(7,), (3, 5), (6, 6, 2)])
def test_mlp_reads_any_observation_shape_as_the_plain_flattened_network(obs_shape):
    """Without a declared cut, the torso is the reference's layers over every entry, for
    observations of any rank and any leading batch axes."""
    net = networks.MLP(Inputs(obs_shape), (16, 8), 3)
    obs = jax.random.normal(jax.random.key(2), (4, 2, *obs_shape))
    params = net.init(jax.random.key(1), obs[0, 0])
    out = net.apply(params, obs)
    assert out.shape == (4, 2, 3)
    flat = obs.reshape(4, 2, -1)
    dense = [params["params"][f"Dense_{i}"] for i in range(3)]
    x = flat
    for layer in dense[:-1]:
        x = jax.nn.relu(x @ layer["kernel"] + layer["bias"])
    np.testing.assert_allclose(out, x @ dense[-1]["kernel"] + dense[-1]["bias"], rtol=1e-6)
    assert dense[0]["kernel"].shape == (np.prod(obs_shape), 16)


def test_conv_torso_runs_on_images_and_refuses_flat_observations():
    net = networks.MLP(INPUTS, (32,), 4, torso="conv")
    obs = observations(jax.random.key(3), 5)
    params = net.init(jax.random.key(0), obs[0])
    assert net.apply(params, obs).shape == (5, 4)
    assert params["params"]["Conv_0"]["kernel"].shape == (3, 3, 4, 16)
    sf = networks.SFNetwork(INPUTS, 3, 4, 2, (32,), torso="conv")
    assert sf.apply(sf.init(jax.random.key(0), obs[0]), obs).shape == (5, 3, 4, 2)
    with pytest.raises(ValueError, match="torso 'conv' needs image observations"):
        flat = networks.MLP(Inputs((7,)), (8,), 2, torso="conv")
        flat.init(jax.random.key(0), jnp.zeros((7,)))


def test_mlp_on_cut_inputs_equals_the_mlp_on_the_image():
    """The feature regression's buffer holds the cut inputs (`cut=True`): the same outputs
    as the image's, and the same parameters made from either."""
    net = networks.MLP(INPUTS, (64, 128), 8)
    image = jax.random.bernoulli(jax.random.key(1), 0.2, (6, 11, 11, 4)).astype(jnp.float32)
    params = net.init(jax.random.key(0), image)
    inputs = image.reshape(6, -1)[:, nonzero_inputs(4)]
    np.testing.assert_array_equal(net.apply(params, inputs, True), net.apply(params, image))
    made = net.init(jax.random.key(0), inputs, True)
    for a, b in zip(jax.tree.leaves(made), jax.tree.leaves(params), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="360 cut inputs where the inputs declare 361"):
        net.init(jax.random.key(0), inputs[:, 1:], True)
