"""The successor-feature agent (protocol section 2): learns psi of a policy set given as a [P, D]
matrix of task vectors w_p.

At the start of every episode each environment draws a policy index p
uniformly and keeps it; actions are epsilon-greedy on psi_p(s, .) . w_p. The
update is for the active p only, with the control target
a' = argmax_a psi_p(s', a) . w_p and delta = phi + gamma psi_p(s', a') - psi_p(s, a);
loss = sum over the batch of 1/2 |delta|^2. Greedy evaluation acts by GPI
(paper Exp. 8) under a task vector `eval_w`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sfagents import gpi, learner, networks, successor_features
from sfagents.agents.dqn import discounts, epsilon_greedy
from sfagents.types import Agent, Inputs, Transition


def make(
    inputs: Inputs,
    policies,
    eval_w,
    num_actions: int = 4,
    hidden=(64, 128),
    gamma: float = 0.9,
    features=None,
    torso: str = "mlp",
) -> Agent:
    """Builds the SF agent for the policy set `policies` [P, D] (one row per w_p).

    The params are {"sf": the network's, "frozen": {"w": the policies' task vectors
    [P, D]}}: the task vectors are data, not constants of the program, so runs of
    different policy sets of one size share their compiled programs.

    Args:
      features: optional learned features (a `feature_learning.FeatureModel`
        with params [S_phi, ...]): the SFs are then of phi_tilde(s, a) instead
        of the environment's phi, held as params["frozen"]["phi"].
    """
    W = jnp.asarray(np.asarray(policies, np.float32))
    num_policies, num_features = W.shape
    eval_w = jnp.asarray(eval_w, jnp.float32)
    net = networks.SFNetwork(inputs, num_policies, num_actions, num_features, tuple(hidden), torso)
    if features is not None:
        phi_seeds = jax.tree.leaves(features.params)[0].shape[0]

    def init_params(key, index=0):
        frozen = {"w": W}
        if features is not None:
            frozen["phi"] = jax.tree.map(lambda x: x[index % phi_seeds], features.params)
        return {
            "sf": net.init(key, jnp.zeros(inputs.obs_shape, jnp.float32)),
            learner.FROZEN: frozen,
        }

    def sf_params(params):
        return params["sf"]

    def task_vectors(params):
        return jax.lax.stop_gradient(params[learner.FROZEN]["w"])

    def phi_of(params, batch):
        if features is None:
            return batch.phi_t
        phi = features(params[learner.FROZEN]["phi"], batch.obs_tm1, batch.action_tm1)
        return jax.lax.stop_gradient(phi)

    def draw(key, num_envs):
        return jax.random.randint(key, (num_envs,), 0, num_policies)

    def act(params, p, obs, key, epsilon):
        q = gpi.own_policy_values(net.apply(sf_params(params), obs), task_vectors(params), p)
        return epsilon_greedy(key, q, epsilon), p, p

    def act_greedy(params, p, obs):
        return gpi.gpi_action(net.apply(sf_params(params), obs), eval_w), p

    def loss(params, target_params, batch: Transition):
        p = batch.extra
        psi_tm1 = gpi.take_policy(net.apply(sf_params(params), batch.obs_tm1), p)
        psi_t = gpi.take_policy(net.apply(sf_params(target_params), batch.obs_t), p)
        delta = jax.vmap(successor_features.sf_control_td_error)(
            psi_tm1,
            batch.action_tm1,
            phi_of(params, batch),
            psi_t,
            task_vectors(params)[p],
            discounts(batch, gamma),
        )
        per_example = jax.vmap(successor_features.sf_loss)(delta)
        return jnp.sum(per_example), {"psi_mean": jnp.mean(psi_tm1)}

    return Agent(
        init_params=init_params,
        init_extra=draw,
        begin_episode=lambda key, p: draw(key, p.shape[0]),
        act=act,
        act_greedy=act_greedy,
        observe=lambda p, phi: p,
        loss=loss,
    )
