"""GPI-LS's learner (Alegre et al., AAMAS 2023): per seed, one network psi(s, a, z) for
every policy vector z (`networks.USFANetwork`), learned across the whole build on the
weight support M = {w_0, ..., w_k}, the task vectors linear support has asked so far,
from one replay buffer that keeps every transition of the build.

Iteration k adds w_k to M and runs `steps` environment steps per seed (E environments
together). Per step of the E:

  acting (`gpi_act`):  a = argmax_a max_{z in M} psi(s, a, z) . w, epsilon-greedy, where
                       w is w_k, or with `resample_w` a w drawn from M at each episode's
                       end (morl-baselines' GPI-LS acts so); without `gpi_act`,
                       argmax_a psi(s, a, w) . w;
  data:                (s, a, phi, s', terminated) into the seed's buffer, kept across
                       iterations (`share_buffer`; without it the buffer is emptied at
                       each iteration's start);
  learning:            `updates` Adam steps, each on B transitions drawn from the buffer,
                       each paired with a z: w_k for the first `own_fraction` of them, a
                       z drawn uniformly from M for the rest (so every older policy keeps
                       learning from all the data); the loss is the batch mean of
                       1/2 |delta|^2 with

      delta = phi + gamma (1 - term) psi'(s', a', z') - psi(s, a, z),
      (a', z') = argmax_{a, z'' in M} psi'(s', a, z'') . z   (`gpi_targets`: GPI's target,
                 GPI-PD's), or a' = argmax_a psi'(s', a, z) . z and z' = z (Q-learning),

  psi' the target network, a copy of psi every `target_every` updates. Learning starts
  once a seed has taken `learning_starts` steps in the build.

epsilon falls linearly from epsilon_start to epsilon over the build's first
`epsilon_decay` environment steps per seed. GPI over a seed's library is GPI over M with
this one network (`member`: a "usfa" member whose candidates are M). The time limit
truncates episodes without ending them: the target bootstraps through it.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sfagents import gpi, library, networks, replay
from sfagents.agents.dqn import epsilon_greedy
from sfagents.envs import wrappers
from sfagents.envs.base import Environment, EnvParams


class Settings(NamedTuple):
    """`config.build.usfa` and the shared fields it reads, validated (`builder.validate`).

    Attributes:
      num_envs: E, environments stepped together per seed.
      batch_size: B, transitions per update.
      updates: Adam steps per step of the E environments.
      learning_rate: Adam's.
      target_every: updates between copies of psi into the target network.
      capacity: the buffer's size per seed (a ring; a multiple of E).
      learning_starts: environment steps per seed before the first update.
      own_fraction: the share of each batch paired with the new w_k.
      share_buffer, gpi_act, gpi_targets, resample_w: the switches of the module docstring.
      steps: environment steps per seed per iteration (all E environments together).
      epsilon, epsilon_start, epsilon_decay: the exploration schedule (module docstring).
      gamma: the discount of the targets.
      hidden, torso: the network's (`networks.USFANetwork`).
    """

    num_envs: int
    batch_size: int
    updates: int
    learning_rate: float
    target_every: int
    capacity: int
    learning_starts: int
    own_fraction: float
    share_buffer: bool
    gpi_act: bool
    gpi_targets: bool
    resample_w: bool
    steps: int
    epsilon: float
    epsilon_start: float
    epsilon_decay: int
    gamma: float
    hidden: tuple
    torso: str = "mlp"


class State(NamedTuple):
    """Every seed's learner (leading axis S).

    Attributes:
      params, target: the network's and the target network's parameters.
      opt: Adam's state.
      buffer: `replay.ReplayState` of {obs, action, phi, next_obs, terminated}.
      env: `wrappers.VecState` of the E environments, carried across iterations.
      acting: int32 [S, E]; the slot of M each environment acts for.
      w: float32 [S, P, D]; the support, slot p holding iteration p's w.
      steps: int32 [S]; environment steps taken in the build.
      updates: int32 [S]; Adam steps taken in the build.
      key: [S] PRNG keys.
    """

    params: dict
    target: dict
    opt: optax.OptState
    buffer: replay.ReplayState
    env: wrappers.VecState
    acting: jax.Array
    w: jax.Array
    steps: jax.Array
    updates: jax.Array
    key: jax.Array


def network(env: Environment, s: Settings) -> networks.USFANetwork:
    return networks.USFANetwork(
        env.inputs(), env.num_actions, env.num_features, tuple(s.hidden), s.torso
    )


def _optimizer(s: Settings) -> optax.GradientTransformation:
    return optax.adam(s.learning_rate)


def init(
    env: Environment, env_params: EnvParams, s: Settings, num_seeds: int, slots: int, key
) -> State:
    """Fresh networks, empty buffers and fresh episodes for `num_seeds` seeds of `slots`
    policies each."""
    net, d = network(env, s), env.num_features
    obs = jnp.zeros(env.obs_shape, jnp.float32)
    example = {
        "obs": jnp.zeros(env.obs_shape, env.obs_dtype),
        "action": jnp.zeros((), jnp.int32),
        "phi": jnp.zeros((d,), jnp.float32),
        "next_obs": jnp.zeros(env.obs_shape, env.obs_dtype),
        "terminated": jnp.zeros((), bool),
    }

    def one_seed(key):
        k_net, k_env, k_run = jax.random.split(key, 3)
        params = net.init(k_net, obs, jnp.zeros((1, d), jnp.float32))
        return State(
            params=params,
            target=params,
            opt=_optimizer(s).init(params),
            buffer=replay.init(example, s.capacity),
            env=wrappers.reset(k_env, env, env_params, (s.num_envs,)),
            acting=jnp.zeros((s.num_envs,), jnp.int32),
            w=jnp.zeros((slots, d), jnp.float32),
            steps=jnp.zeros((), jnp.int32),
            updates=jnp.zeros((), jnp.int32),
            key=k_run,
        )

    state = jax.vmap(one_seed)(jax.random.split(key, num_seeds))
    return state._replace(target=jax.tree.map(jnp.copy, state.target))  # donated apart


def support_q(psi: jax.Array, w: jax.Array, count) -> jax.Array:
    """GPI's action values over the support's first `count` slots: psi [..., P, A, D]
    (the SFs of each slot's z), w [..., D] -> max_{p < count} psi_p . w: [..., A]."""
    q = jnp.einsum("...pad,...d->...pa", psi, w)
    inside = (jnp.arange(psi.shape[-3]) < count)[:, None]
    return jnp.max(jnp.where(inside, q, -jnp.inf), axis=-2)


def pair_slots(key, batch_size: int, own: int, k, count) -> jax.Array:
    """The slot of M each of a batch's transitions learns for [B]: k for the first `own`,
    uniform over the first `count` for the rest."""
    return jax.random.randint(key, (batch_size,), 0, count).at[:own].set(k)


def td_error(net, params, target, batch: dict, z, w, count, s: Settings) -> jax.Array:
    """delta [B, D] of the module docstring for the transitions `batch` (each [B, ...])
    paired with the policy vectors z [B, D], over the support w [P, D] (first `count`)."""
    rows = jnp.arange(z.shape[0])
    psi = net.apply(params, batch["obs"].astype(jnp.float32), z[:, None])[:, 0]  # [B, A, D]
    psi_sa = psi[rows, batch["action"]]
    next_obs = batch["next_obs"].astype(jnp.float32)
    if s.gpi_targets:
        psi_next = net.apply(target, next_obs, w)  # [B, P, A, D]
        q = jnp.einsum("bpad,bd->bpa", psi_next, z)
        q = jnp.where((jnp.arange(w.shape[0]) < count)[None, :, None], q, -jnp.inf)
        best = jnp.argmax(q.reshape(q.shape[0], -1), axis=1)  # over (z'', a) pairs
        slot, action = best // q.shape[2], best % q.shape[2]
        bootstrap = psi_next[rows, slot, action]
    else:
        psi_next = net.apply(target, next_obs, z[:, None])[:, 0]  # [B, A, D]
        action = jnp.argmax(jnp.einsum("bad,bd->ba", psi_next, z), axis=1)
        bootstrap = psi_next[rows, action]
    keep = s.gamma * (1.0 - batch["terminated"].astype(jnp.float32))
    y = batch["phi"] + keep[:, None] * jax.lax.stop_gradient(bootstrap)
    return y - psi_sa


def _iteration(state: State, k, active, env, env_params, s: Settings, num_steps: int):
    """Iteration k for one seed (its w_k already in slot k): `num_steps` steps of the E
    environments, each followed by `s.updates` updates; a seed that is not `active`
    keeps its state."""
    net, opt = network(env, s), _optimizer(s)
    count = k + 1
    E, B = s.num_envs, s.batch_size
    own = int(round(s.own_fraction * B))
    w = state.w
    buffer = state.buffer
    if not s.share_buffer:
        buffer = buffer._replace(position=jnp.int32(0), size=jnp.int32(0))

    def loss(params, target, batch, z):
        delta = td_error(net, params, target, batch, z, w, count, s)
        return 0.5 * jnp.mean(jnp.sum(delta**2, axis=-1))

    def update(carry, key, buffer):
        params, target, opt_state, updates = carry
        k_batch, k_z = jax.random.split(key)
        batch = replay.sample(buffer, k_batch, B)
        slot = pair_slots(k_z, B, own, k, count)
        grads = jax.grad(loss)(params, target, batch, w[slot])
        step, opt_state = opt.update(grads, opt_state, params)
        params = optax.apply_updates(params, step)
        updates = updates + 1
        copy = updates % s.target_every == 0
        target = jax.tree.map(lambda t, p: jnp.where(copy, p, t), target, params)
        return (params, target, opt_state, updates), None

    def body(carry, key):
        params, target, opt_state, buffer, vec, acting, steps, updates = carry
        k_act, k_env, k_draw, k_learn = jax.random.split(key, 4)
        w_act = w[acting]  # [E, D]
        if s.gpi_act:
            q = support_q(net.apply(params, vec.obs, w), w_act, count)  # [E, A]
        else:
            q = jnp.einsum("ead,ed->ea", net.apply(params, vec.obs, w_act[:, None])[:, 0], w_act)
        span = max(s.epsilon_decay, 1)
        frac = jnp.minimum(steps, span) / span if s.epsilon_decay else 1.0
        epsilon = s.epsilon_start + (s.epsilon - s.epsilon_start) * frac
        action = epsilon_greedy(k_act, q, epsilon)
        vec_next, out = wrappers.step(k_env, vec, action, env, env_params)
        buffer = replay.add(
            buffer,
            {
                "obs": vec.obs,
                "action": action,
                "phi": out.phi,
                "next_obs": out.obs_tp1,
                "terminated": out.terminated,
            },
        )
        if s.resample_w:
            acting = jnp.where(out.done, jax.random.randint(k_draw, (E,), 0, count), acting)
        steps = steps + E
        learned, _ = jax.lax.scan(
            functools.partial(update, buffer=buffer),
            (params, target, opt_state, updates),
            jax.random.split(k_learn, s.updates),
        )
        learn = steps >= s.learning_starts
        old = (params, target, opt_state, updates)
        params, target, opt_state, updates = jax.tree.map(
            lambda new, before: jnp.where(learn, new, before), learned, old
        )
        return (params, target, opt_state, buffer, vec_next, acting, steps, updates), None

    key, k_run = jax.random.split(state.key)
    acting = jnp.full((E,), k, jnp.int32)
    carry = (state.params, state.target, state.opt, buffer, state.env, acting)
    carry = (*carry, state.steps, state.updates)
    carry, _ = jax.lax.scan(body, carry, jax.random.split(k_run, num_steps))
    params, target, opt_state, buffer, vec, acting, steps, updates = carry
    new = (params, target, opt_state, buffer, vec, acting, steps, updates)
    old = (state.params, state.target, state.opt, state.buffer, state.env, state.acting)
    old = (*old, state.steps, state.updates)
    kept = jax.tree.map(lambda a, b: jnp.where(active, a, b), new, old)
    params, target, opt_state, buffer, vec, acting, steps, updates = kept
    return State(params, target, opt_state, buffer, vec, acting, w, steps, updates, key)


@functools.partial(jax.jit, static_argnames=("env", "s", "num_steps"), donate_argnums=(0,))
def _train(state: State, k, w_new, active, env, env_params, s: Settings, num_steps: int):
    state = state._replace(w=state.w.at[:, k].set(w_new))
    return jax.vmap(lambda st, a: _iteration(st, k, a, env, env_params, s, num_steps))(
        state, active
    )


def train(state: State, k: int, w_new, active, env, env_params, s: Settings) -> State:
    """Iteration k for every seed: slot k of M takes w_new [S, D], then every `active` [S]
    seed learns for `s.steps` environment steps (a seed that is not active only fills
    its slot)."""
    return _train(
        state,
        jnp.int32(k),
        jnp.asarray(w_new, jnp.float32),
        jnp.asarray(active, bool),
        env,
        env_params,
        s,
        max(1, s.steps // s.num_envs),
    )


def member(state: State, count: int, s: Settings, num_actions: int) -> library.Member:
    """The seeds' networks as one "usfa" library member whose GPI runs over M: the first
    `count` slots, the rest filled with the last (a repeated candidate never changes a
    max, and every count is then one evaluation program)."""
    w = np.array(state.w)
    w[:, count:] = w[:, count - 1 : count]
    params = jax.tree.map(np.asarray, state.params)
    spec = gpi.CandidateSpec(("tasks",))
    return library.usfa_member(params, w, s.hidden, spec, num_actions, s.torso, learner="usfa")


def fingerprint(state: State) -> list:
    """Each seed's sum of |params| [S]: what a resume that retrains an iteration checks."""
    leaves = [np.abs(np.asarray(x, np.float64)) for x in jax.tree.leaves(state.params)]
    return np.sum([x.reshape(len(x), -1).sum(1) for x in leaves], axis=0).tolist()
