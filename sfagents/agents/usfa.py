"""Universal successor features approximators (Borsa et al. 2019): one network psi(s, a, z)
for every policy vector z, trained on z's drawn around the training tasks.

Each environment draws, at the start of every episode, a training task w_i (uniformly from
`usfa.tasks`) and Z policy vectors: z_0 = w_i and z_j = w_i + sigma * eps_j with eps_j ~
N(0, I), so z_1..z_{Z-1} ~ N(w_i, sigma^2 I). `usfa.sigma` is thus a standard deviation.
Borsa et al.'s D_z = N(w, 0.1 I), read as a covariance, is sigma = sqrt(0.1) ~ 0.316 here;
the default sigma = 0.1 (variance 0.01, the value Kim et al.'s code uses) is narrower.
It acts epsilon-greedily by GPI over them on its task, argmax_a max_j psi(s, a, z_j) . w_i,
and the transition keeps the z's.
Every z is learned from every transition, off-policy, with its own control target:
a' = argmax_a psi(s', a, z) . z and delta = phi + gamma psi(s', a', z) - psi(s, a, z);
loss = sum over the batch of the mean over z of 1/2 |delta|^2 (so Z = 1 is the SF
agent's loss for one policy).

Greedy evaluation on a task w acts by GPI over the candidates C(w) (`gpi.candidates`:
w itself, the training tasks, and samples around w, as `usfa.candidates` says). A finished
run saves its network as an SF library member of kind "usfa" (`library.usfa_member`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents import gpi, learner, library, networks, successor_features
from sfagents.agents.dqn import discounts, epsilon_greedy
from sfagents.checks import check, finite, get_float, get_int
from sfagents.types import Agent, Inputs, PyTree, Transition


class Options(NamedTuple):
    """`config.usfa`: tasks, the training tasks [M][D]; num_z, Z, the policy vectors each
    episode learns (z_0 = its task); sigma, the standard deviation of the others around it
    (z = w_i + sigma * eps, eps ~ N(0, I)); candidates, what GPI runs over at evaluation
    (`gpi.CANDIDATES`); eval_samples, how many z's around the evaluated w it adds with
    "samples"."""

    tasks: tuple
    num_z: int
    sigma: float
    candidates: tuple
    eval_samples: int


def validate(c, env) -> Options:
    tasks = c.usfa.tasks
    ok = isinstance(tasks, tuple | list) and len(tasks) > 0
    ok = ok and all(isinstance(w, tuple | list) and len(w) == env.num_features for w in tasks)
    check(
        "usfa.tasks",
        tasks,
        ok and finite(tasks),
        f"a non-empty tuple of task vectors of finite numbers, each of the environment's "
        "num_features="
        f"{env.num_features}",
    )
    candidates = c.usfa.candidates
    check(
        "usfa.candidates",
        candidates,
        isinstance(candidates, tuple | list)
        and len(candidates) > 0
        and all(x in gpi.CANDIDATES for x in candidates)
        and len(set(candidates)) == len(candidates),
        f"a non-empty tuple of distinct names from {list(gpi.CANDIDATES)}",
    )
    samples = get_int(c, "usfa.eval_samples", 0)
    check(
        "usfa.eval_samples",
        samples,
        samples > 0 or tuple(candidates) != ("samples",),
        "an int >= 1 when usfa.candidates is ('samples',) alone",
    )
    return Options(
        tuple(tuple(float(x) for x in w) for w in tasks),
        get_int(c, "usfa.num_z", 1),
        get_float(c, "usfa.sigma", low=0.0),
        tuple(candidates),
        samples,
    )


def candidate_spec(o: Options) -> gpi.CandidateSpec:
    return gpi.CandidateSpec(o.candidates, o.eval_samples, o.sigma)


def build(s) -> Agent:
    """The agent of a run's settings; GPI is evaluated on env.w."""
    o = s.options
    w = s.w or tuple(np.asarray(s.env_params.w).tolist())
    return make(
        s.env.inputs(),
        o.tasks,
        w,
        num_actions=s.env.num_actions,
        hidden=s.hidden,
        gamma=s.discount,
        torso=s.torso,
        num_z=o.num_z,
        sigma=o.sigma,
        spec=candidate_spec(o),
    )


def export(s, params: PyTree, workdir: str) -> None:
    """Saves a finished run's network (host params with a leading [S]) as `workdir/library`,
    a library of one member of kind "usfa"."""
    o = s.options
    member = library.usfa_member(
        params["usfa"], o.tasks, s.hidden, candidate_spec(o), s.env.num_actions, s.torso
    )
    library.save_run(s, workdir, member)


class Episode(NamedTuple):
    """Per environment: task int32 [E], the training task's index; z float32 [E, Z, D]."""

    task: jax.Array
    z: jax.Array


def make(
    inputs: Inputs,
    tasks,
    eval_w,
    num_actions: int = 4,
    hidden=(64, 128),
    gamma: float = 0.9,
    torso: str = "mlp",
    num_z: int = 1,
    sigma: float = 0.0,
    spec: gpi.CandidateSpec | None = None,
) -> Agent:
    """Builds the USFA agent for the training tasks `tasks` [M, D].

    The params are {"usfa": the network's, "frozen": {"w": tasks [M, D]}}: the tasks are
    data, so runs on other tasks of one shape share their compiled programs.
    """
    spec = spec or gpi.CandidateSpec()
    W = jnp.asarray(np.asarray(tasks, np.float32))
    num_tasks, num_features = W.shape
    eval_w = jnp.asarray(eval_w, jnp.float32)
    net = networks.USFANetwork(inputs, num_actions, num_features, tuple(hidden), torso)

    def init_params(key, index=0):
        z = jnp.zeros((1, num_features), jnp.float32)
        return {
            "usfa": net.init(key, jnp.zeros(inputs.obs_shape, jnp.float32), z),
            learner.FROZEN: {"w": W},
        }

    def task_vectors(params):
        return jax.lax.stop_gradient(params[learner.FROZEN]["w"])

    def draw(key, num_envs):
        key_task, key_z = jax.random.split(key)
        task = jax.random.randint(key_task, (num_envs,), 0, num_tasks)
        noise = sigma * jax.random.normal(key_z, (num_envs, num_z, num_features))
        return task, noise.at[:, 0].set(0.0)

    def init_extra(key, num_envs):
        task, offset = draw(key, num_envs)
        return Episode(task, offset)

    def act(params, extra: Episode, obs, key, epsilon):
        w = task_vectors(params)[extra.task]  # [E, D]
        z = w[:, None, :] + extra.z  # extra.z holds the offsets from w until acting
        q = gpi.gpi_values(net.apply(params["usfa"], obs, z), w)
        return epsilon_greedy(key, q, epsilon), extra, z

    def act_greedy(params, extra, obs):
        z = gpi.candidates(spec, eval_w, task_vectors(params))
        return gpi.gpi_action(net.apply(params["usfa"], obs, z), eval_w), extra

    def loss(params, target_params, batch: Transition):
        z = batch.extra  # [B, Z, D]
        psi_tm1 = net.apply(params["usfa"], batch.obs_tm1, z)  # [B, Z, A, D]
        psi_t = net.apply(target_params["usfa"], batch.obs_t, z)
        per_z = jax.vmap(
            successor_features.sf_control_td_error, in_axes=(0, None, None, 0, 0, None)
        )
        delta = jax.vmap(per_z)(
            psi_tm1, batch.action_tm1, batch.phi_t, psi_t, z, discounts(batch, gamma)
        )  # [B, Z, D]
        per_example = jnp.mean(jax.vmap(jax.vmap(successor_features.sf_loss))(delta), axis=1)
        return jnp.sum(per_example), {"psi_mean": jnp.mean(psi_tm1)}

    return Agent(
        init_params=init_params,
        init_extra=init_extra,
        begin_episode=lambda key, e: init_extra(key, e.task.shape[0]),
        act=act,
        act_greedy=act_greedy,
        loss=loss,
    )
