"""The Q-learning baseline of protocol section 2 (paper Fig. 5A and Fig. 7).

Online Q-learning with the reference network: epsilon-greedy acting, the
target r + gamma * max_a' Q(s', a') under stop-gradient (from the same network
unless the learner keeps a target network), loss = sum over the batch of
1/2 TD^2.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sfagents import networks
from sfagents.types import Agent, Inputs, Transition


def validate(c, env) -> tuple:
    """Q-learning has no section of its own."""
    return ()


def build(s) -> Agent:
    return make(s.env.inputs(), s.env.num_actions, hidden=s.hidden, gamma=s.discount, torso=s.torso)


def discounts(batch: Transition, gamma) -> jax.Array:
    """gamma_t [B]: gamma, or 0 where s_t is terminal (no bootstrap)."""
    return jnp.where(batch.terminated_t, 0.0, gamma).astype(jnp.float32)


def q_learning_td(q_tm1: jax.Array, a_tm1: jax.Array, r_t: jax.Array, gamma_t, q_t: jax.Array):
    """TD error of one transition: r_t + gamma_t * max_a q_t[a] - q_tm1[a_tm1].

    Args:
      q_tm1: float32 [A]; Q(s_{t-1}, .). a_tm1: int32 []. r_t: float32 [].
      gamma_t: the discount (0.9), 0 where s_t is terminal.
      q_t: float32 [A]; Q(s_t, .), treated as a constant.
    """
    target = r_t + gamma_t * jnp.max(jax.lax.stop_gradient(q_t))
    return target - q_tm1[a_tm1]


def epsilon_greedy(key: jax.Array, values: jax.Array, epsilon) -> jax.Array:
    """Greedy on `values` [E, A] (ties to the first index), uniform with probability epsilon."""
    key_explore, key_action = jax.random.split(key)
    num_envs, num_actions = values.shape
    greedy = jnp.argmax(values, axis=-1)
    random = jax.random.randint(key_action, (num_envs,), 0, num_actions)
    explore = jax.random.uniform(key_explore, (num_envs,)) < epsilon
    return jnp.where(explore, random, greedy).astype(jnp.int32)


def make(
    inputs: Inputs, num_actions: int = 4, hidden=(64, 128), gamma: float = 0.9, torso="mlp"
) -> Agent:
    """Builds the Q-learning agent for observations that `inputs` describes (the env's)."""
    net = networks.MLP(inputs, tuple(hidden), num_actions, torso)

    def init_params(key, index=0):
        return net.init(key, jnp.zeros(inputs.obs_shape, jnp.float32))

    def act(params, extra, obs, key, epsilon):
        return epsilon_greedy(key, net.apply(params, obs), epsilon), extra, ()

    def act_greedy(params, extra, obs):
        return jnp.argmax(net.apply(params, obs), axis=-1).astype(jnp.int32), extra

    def loss(params, target_params, batch: Transition):
        q_tm1 = net.apply(params, batch.obs_tm1)
        q_t = net.apply(target_params, batch.obs_t)
        td = jax.vmap(q_learning_td)(
            q_tm1, batch.action_tm1, batch.reward_t, discounts(batch, gamma), q_t
        )
        return 0.5 * jnp.sum(td**2), {"q_mean": jnp.mean(q_tm1)}

    return Agent(
        init_params=init_params,
        act=act,
        act_greedy=act_greedy,
        loss=loss,
    )
