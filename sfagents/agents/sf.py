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

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents import feature_learning, gpi, learner, library, networks, successor_features
from sfagents.agents.dqn import discounts, epsilon_greedy
from sfagents.checks import check, finite
from sfagents.types import Agent, Inputs, PyTree, Transition


class Options(NamedTuple):
    """`config.sf`: policies, the task vectors w_p of the set [P][D] (or [S][P][D]: each
    seed's own set, as linear support builds them); features, "" for the environment's
    phi or a learned phi_tilde model's directory; init, "" for fresh networks or an SF
    library of one network with these policies' shape and a seed each, whose weights
    every seed starts from (linear support starts a new policy from the library's best)."""

    policies: tuple
    features: str
    init: str = ""


def validate(c, env) -> Options:
    """`config.sf`, checked against the environment's feature dimension."""
    policies, features = c.sf.policies, str(c.sf.features)
    sets = policies if _per_seed(policies) else [policies]
    ok = all(isinstance(s, tuple | list) and len(s) > 0 for s in sets)
    ok = ok and all(isinstance(w, tuple | list) for s in sets for w in s)
    ok = ok and len({len(s) for s in sets}) == 1 and len(sets) in (1, c.num_seeds)
    dim = (len(sets[0][0]) if features else env.num_features) if ok else 0
    check(
        "sf.policies",
        policies,
        ok and dim > 0 and all(len(w) == dim for s in sets for w in s) and finite(policies),
        "a non-empty tuple of task vectors of finite numbers, of one length (or one such "
        "tuple per seed, "
        f"num_seeds={c.num_seeds}): the environment's num_features={env.num_features} for "
        "the true phi, the learned dimension with sf.features",
    )
    as_floats = lambda s: tuple(tuple(float(x) for x in w) for w in s)  # noqa: E731
    init = str(c.sf.init)
    if _per_seed(policies):
        return Options(tuple(as_floats(s) for s in policies), features, init)
    return Options(as_floats(policies), features, init)


def _per_seed(policies) -> bool:
    """[S][P][D] rather than [P][D]."""
    first = policies[0] if isinstance(policies, tuple | list) and policies else None
    return isinstance(first, tuple | list) and bool(first) and isinstance(first[0], tuple | list)


def build(s) -> Agent:
    """The agent of a run's settings: SFs of the true phi, or of a learned phi_tilde
    (`sf.features`). GPI is evaluated on env.w when it has the features' dimension, else
    on the first policy's w."""
    o = s.options
    features = feature_learning.load_model(o.features, s.env) if o.features else None
    init = None
    if o.init:
        shape = np.shape(o.policies)[-2:]
        init = library.single_network(o.init, "sf.init", shape[1], seeds=s.num_seeds)
        if (
            library.is_usfa(init)
            or init.policies.shape[-2] != shape[0]
            or init.info["hidden"] != list(s.hidden)
        ):
            raise library.LibraryError(
                f"config.sf.init={o.init!r} is invalid: allowed a library of an SF network of "
                f"{shape[0]} policies with network.hidden={list(s.hidden)} (it has "
                f"{init.policies.shape[-2]} with {init.info['hidden']})"
            )
        init = init.params
    w = s.w or tuple(np.asarray(s.env_params.w).tolist())
    first = np.asarray(o.policies).reshape(-1, np.shape(o.policies)[-1])[0]
    eval_w = w if len(w) == len(first) else tuple(first)
    return make(
        s.env.inputs(),
        o.policies,
        eval_w,
        num_actions=s.env.num_actions,
        hidden=s.hidden,
        gamma=s.discount,
        features=features,
        torso=s.torso,
        init=init,
    )


def export(s, params: PyTree, workdir: str) -> None:
    """Saves a finished run's networks (host params with a leading [S]) as
    `workdir/library` (protocol section 4.5)."""
    o = s.options
    member = library.make_member(
        params["sf"], o.policies, s.hidden, num_actions=s.env.num_actions, torso=s.torso
    )
    library.save_run(s, workdir, member, library.feature_name(o.features))


def make(
    inputs: Inputs,
    policies,
    eval_w,
    num_actions: int = 4,
    hidden=(64, 128),
    gamma: float = 0.9,
    features=None,
    torso: str = "mlp",
    init=None,
) -> Agent:
    """Builds the SF agent for the policy set `policies` [P, D] (one row per w_p), or
    [S, P, D]: seed s (its index in the run) learns the set policies[s].

    The params are {"sf": the network's, "frozen": {"w": the policies' task vectors
    [P, D]}}: the task vectors are data, not constants of the program, so runs of
    different policy sets of one size share their compiled programs.

    Args:
      features: optional learned features (a `feature_learning.FeatureModel`
        with params [S_phi, ...]): the SFs are then of phi_tilde(s, a) instead
        of the environment's phi, held as params["frozen"]["phi"].
      init: optional SF network params [S, ...]: seed s starts from init[s] (its index
        in the run) instead of fresh weights.
    """
    W = jnp.asarray(np.asarray(policies, np.float32))
    num_policies, num_features = W.shape[-2:]
    eval_w = jnp.asarray(eval_w, jnp.float32)
    net = networks.SFNetwork(inputs, num_policies, num_actions, num_features, tuple(hidden), torso)
    if features is not None:
        phi_seeds = jax.tree.leaves(features.params)[0].shape[0]

    def init_params(key, index=0):
        frozen = {"w": W if W.ndim == 2 else W[index]}
        if features is not None:
            frozen["phi"] = jax.tree.map(lambda x: x[index % phi_seeds], features.params)
        fresh = init is None
        return {
            "sf": net.init(key, jnp.zeros(inputs.obs_shape, jnp.float32))
            if fresh
            else jax.tree.map(lambda x: jnp.asarray(x)[index], init),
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
