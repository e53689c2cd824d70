"""gymnax's CartPole-v1 through the adapter, for tests/test_custom_env.py: phi = (1 for
every step the pole is up, the cart's distance from the centre), so w = (1, 0) is
CartPole's own reward."""

import gymnax
import jax.numpy as jnp

from sfagents.envs import gymnax_adapter


def phi(obs, state, action, next_state):
    return jnp.stack([jnp.float32(1.0), jnp.abs(next_state.x)])


def make(episode_length: int = 500):
    env, _ = gymnax.make("CartPole-v1")
    return gymnax_adapter.from_gymnax(env, phi, num_features=2, episode_length=episode_length)
