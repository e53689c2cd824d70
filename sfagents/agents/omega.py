"""Preferences as actions (paper Fig. 7; protocol sections 2 and 4.4): a Q-learner omega whose
actions are preference vectors w, executed by GPI over a loaded SF library.

omega has the baseline's network and hyperparameters with 8 outputs, one per
w in W = {-1, 0, 1}^2 without [0, 0], in the order of `PREFERENCES`. The
chosen w drives GPI, a = argmax_a max_p psi_p(s, a) . w (paper Exp. 8), for
`hold_steps` primitive steps (1, the reference), or, with `until_pickup`,
until an object is collected (at most `hold_steps` steps).

Learning is intra-option Q-learning on every primitive step: the target is
r + gamma * U(s', w) with U = Q(s', w) while the option w goes on and
max_w' Q(s', w') where it ends. With `hold_steps = 1` every option ends after
one step and this is plain Q-learning over the 8 choices. The library's
parameters sit in the params under "frozen", so the optimiser leaves them.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents import gpi, learner, networks
from sfagents.agents.dqn import discounts, epsilon_greedy
from sfagents.types import Agent, Inputs, Transition

PREFERENCES = np.array(
    [[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 1], [1, -1], [1, 0], [1, 1]], np.float32
)


class OptionState(NamedTuple):
    """Per environment: choice int32 [E], the held w's index; steps_left int32 [E]."""

    choice: jax.Array
    steps_left: jax.Array


class OptionRecord(NamedTuple):
    """What a transition keeps: choice int32 [], and ends bool [], whether the option ended."""

    choice: jax.Array
    ends: jax.Array


def make(
    inputs: Inputs,
    library_params,
    library_policies,
    library_hidden,
    hold_steps: int = 1,
    until_pickup: bool = False,
    hidden=(64, 128),
    gamma: float = 0.9,
    num_actions: int = 4,
    library_torso: str = "mlp",
    torso: str = "mlp",
) -> Agent:
    """Builds omega over one SF network (params with a leading seeds axis [S_lib, ...]).

    Seed s of the run executes with the library's seed s mod S_lib.
    """
    W = jnp.asarray(PREFERENCES)
    policies = np.asarray(library_policies, np.float32)
    sf_net = networks.SFNetwork(
        inputs,
        policies.shape[0],
        num_actions,
        policies.shape[1],
        tuple(library_hidden),
        library_torso,
    )
    q_net = networks.MLP(inputs, tuple(hidden), len(PREFERENCES), torso)
    library_params = jax.tree.map(jnp.asarray, library_params)
    library_seeds = jax.tree.leaves(library_params)[0].shape[0]

    def init_params(key, index=0):
        psi = jax.tree.map(lambda x: x[index % library_seeds], library_params)
        return {"q": q_net.init(key, jnp.zeros(inputs.obs_shape, jnp.float32)), learner.FROZEN: psi}

    def init_extra(key, num_envs):
        zeros = jnp.zeros((num_envs,), jnp.int32)
        return OptionState(choice=zeros, steps_left=zeros)

    def execute(params, choice, obs):
        """GPI under the held w: the primitive actions [E]."""
        return gpi.gpi_action(sf_net.apply(params[learner.FROZEN], obs), W[choice])

    def act(params, state, obs, key, epsilon):
        fresh = epsilon_greedy(key, q_net.apply(params["q"], obs), epsilon)
        new = state.steps_left <= 0
        choice = jnp.where(new, fresh, state.choice)
        steps_left = jnp.where(new, hold_steps, state.steps_left) - 1
        state = OptionState(choice=choice, steps_left=steps_left)
        return execute(params, choice, obs), state, OptionRecord(choice, steps_left <= 0)

    def observe(state, phi):
        if not until_pickup:
            return state
        collected = jnp.any(phi != 0, axis=-1)
        return state._replace(steps_left=jnp.where(collected, 0, state.steps_left))

    def act_greedy(params, state, obs):
        action, state, _ = act(params, state, obs, jax.random.key(0), 0.0)
        return action, state

    def loss(params, target_params, batch: Transition):
        record = batch.extra
        ends = record.ends
        if until_pickup:
            ends = ends | jnp.any(batch.phi_t != 0, axis=-1)
        q_tm1 = q_net.apply(params["q"], batch.obs_tm1)
        q_t = jax.lax.stop_gradient(q_net.apply(target_params["q"], batch.obs_t))
        u_t = jnp.where(
            ends, q_t.max(-1), jnp.take_along_axis(q_t, record.choice[:, None], 1)[:, 0]
        )
        td = (
            batch.reward_t
            + discounts(batch, gamma) * u_t
            - jnp.take_along_axis(q_tm1, record.choice[:, None], 1)[:, 0]
        )
        return 0.5 * jnp.sum(td**2), {"q_mean": jnp.mean(q_tm1)}

    return Agent(
        init_params=init_params,
        init_extra=init_extra,
        begin_episode=lambda key, state: init_extra(key, state.choice.shape[0]),
        act=act,
        act_greedy=act_greedy,
        observe=observe,
        loss=loss,
    )
