"""Where actor and learner meet: one jitted, scanned chunk per evaluation point, and the loop.

A chunk (the "Anakin" shape), per seed and vmapped over the seeds axis:
`updates_per_eval` times { actor.rollout of T steps of E envs -> learner.update
on the E x T transitions }, then greedy evaluation on fresh environments. The
Python loop around chunks logs a metric row per chunk, checkpoints every
`checkpoint_every_evals` chunks, and resumes from the latest checkpoint.
Determinism: a chunk is a pure function of the state, so a resumed run
repeats an uninterrupted one exactly.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import tqdm

from sfagents import actor, checkpointing, feature_learning, learner, library, metrics, parallel
from sfagents.agents import dqn, omega, regress_w, sf
from sfagents.config import Settings
from sfagents.types import Agent, PyTree

EMA_DECAY = 0.995  # SPEC section 3: the reference's smoothing of evaluation returns


def single_network(path: str, field: str, num_features: int) -> library.Member:
    """The one SF network of the library at `path` (agents built on a library use one)."""
    lib = library.load(path)
    if len(lib.members) != 1 or lib.num_features != num_features:
        raise library.LibraryError(
            f"config.{field}={path!r} is invalid: allowed a library of one SF network over "
            f"{num_features} features (it has {len(lib.members)} members over "
            f"{lib.num_features})"
        )
    return lib.members[0]


def make_omega(s: Settings) -> Agent:
    """omega over the SF library at `s.omega_library`."""
    member = single_network(s.omega_library, "omega.library", s.env.num_types)
    return omega.make(
        s.env.obs_shape,
        member.params,
        member.policies,
        member.info["hidden"],
        hold_steps=s.omega_hold_steps,
        until_pickup=s.omega_until_pickup,
        hidden=s.hidden,
        gamma=s.discount,
    )


def make_sf(s: Settings) -> Agent:
    """SFs of the true phi, or of a learned phi_tilde (`sf.features`). GPI is evaluated on
    env.w when it has the features' dimension, else on the first policy's w."""
    features = feature_learning.load_model(s.sf_features) if s.sf_features else None
    eval_w = s.env.w if len(s.env.w) == len(s.policies[0]) else s.policies[0]
    return sf.make(
        s.env.obs_shape, s.policies, eval_w, hidden=s.hidden, gamma=s.discount, features=features
    )


def make_regress_w(s: Settings) -> Agent:
    """Task inference over the SF library at `s.regress_w_library`, on the true phi or on a
    learned phi_tilde (`regress_w.features`, the model the library's SFs were learned on)."""
    model = feature_learning.load_model(s.regress_w_features) if s.regress_w_features else None
    dim = model.dim if model else s.env.num_types
    member = single_network(s.regress_w_library, "regress_w.library", dim)
    return regress_w.make(
        s.env.obs_shape,
        member.params,
        member.policies,
        member.info["hidden"],
        estimator=s.regress_w_estimator,
        features=model,
        feature_params=model.params if model else None,
    )


# Agent name -> constructor from settings. One explicit table; no importlib.
AGENTS: dict[str, Callable[[Settings], Agent]] = {
    "dqn": lambda s: dqn.make(s.env.obs_shape, hidden=s.hidden, gamma=s.discount),
    "omega": make_omega,
    "regress_w": make_regress_w,
    "sf": lambda s: make_sf(s),
}


class SeedState(NamedTuple):
    """One seed's training state (a leading [S] axis when batched).

    Attributes:
      learner: `learner.LearnerState`.
      actor: `actor.ActorState` of E environments.
      key: PRNG key [].
      ema: float32 []; the 0.995 EMA of evaluation returns.
    """

    learner: learner.LearnerState
    actor: actor.ActorState
    key: jax.Array
    ema: jax.Array


class TrainState(NamedTuple):
    """Attributes:
    seeds: `SeedState` with leading [S], sharded over the seeds axis.
    env_steps: int32 []; steps taken by each environment (the shared clock).
    num_evals: int32 []; evaluation points (chunks) done.
    """

    seeds: SeedState
    env_steps: jax.Array
    num_evals: jax.Array


def ema_update(ema: jax.Array, returns: jax.Array, decay: float = EMA_DECAY) -> jax.Array:
    """ema <- decay * ema + (1 - decay) * R for each evaluation return R [N], in order."""
    weights = (1.0 - decay) * decay ** jnp.arange(returns.shape[0] - 1, -1, -1)
    return decay ** returns.shape[0] * ema + jnp.sum(weights * returns)


class Trainer:
    """The jitted pieces of a run, built once from its settings."""

    def __init__(self, settings: Settings, mesh=None):
        self.settings = s = settings
        self.agent = AGENTS[s.agent](s)
        self.mesh = mesh or parallel.seed_mesh(s.num_seeds, s.num_devices)
        self.num_traces = 0
        self._chunk = jax.jit(self._chunk_fn, donate_argnums=0)

    # -- state -----------------------------------------------------------------------------
    def _init_seed(self, seed: jax.Array, index: jax.Array) -> SeedState:
        s, agent = self.settings, self.agent
        key_learner, key_actor, key_run = jax.random.split(jax.random.key(seed), 3)
        actor_state = actor.init(agent, s.env, s.num_envs, key_actor)
        example = jax.eval_shape(
            lambda: actor.rollout(
                agent,
                s.env,
                agent.init_params(key_learner, index),
                actor_state,
                key_run,
                jnp.zeros((), jnp.int32),
                1,
                s.epsilon,
            )[1]
        )
        example = jax.tree.map(lambda x: jnp.zeros(x.shape[2:], x.dtype), example)
        return SeedState(
            learner=learner.init(agent, s.learner, key_learner, example, index),
            actor=actor_state,
            key=key_run,
            ema=jnp.zeros((), jnp.float32),
        )

    def init(self) -> TrainState:
        """The initial state, placed on the mesh (seeds sharded, clock replicated)."""
        s = self.settings
        seeds = jnp.arange(s.seed, s.seed + s.num_seeds, dtype=jnp.uint32)
        state = TrainState(
            seeds=jax.jit(jax.vmap(self._init_seed))(seeds, jnp.arange(s.num_seeds)),
            env_steps=jnp.zeros((), jnp.int32),
            num_evals=jnp.zeros((), jnp.int32),
        )
        return jax.device_put(state, self.shardings(state))

    def shardings(self, state: TrainState) -> PyTree:
        per_seed = parallel.per_seed(self.mesh)
        rep = parallel.replicated(self.mesh)
        return TrainState(
            seeds=jax.tree.map(lambda _: per_seed, state.seeds), env_steps=rep, num_evals=rep
        )

    # -- the chunk -------------------------------------------------------------------------
    def _seed_chunk(self, seed: SeedState, env_steps: jax.Array):
        s, agent = self.settings, self.agent
        T, E, U = s.unroll_length, s.num_envs, s.updates_per_eval
        key, key_train, key_eval = jax.random.split(seed.key, 3)

        def iteration(carry, inputs):
            learner_state, actor_state = carry
            k, t = inputs
            key_roll, key_update = jax.random.split(k)
            actor_state, transitions, stats = actor.rollout(
                agent, s.env, learner_state.params, actor_state, key_roll, t, T, s.epsilon
            )
            batch = jax.tree.map(lambda x: x.reshape(T * E, *x.shape[2:]), transitions)
            learner_state, m = learner.update(agent, s.learner, learner_state, batch, key_update)
            return (learner_state, actor_state), (m, stats)

        clock = env_steps + T * jnp.arange(U, dtype=jnp.int32)
        (learner_state, actor_state), (learned, stats) = jax.lax.scan(
            iteration, (seed.learner, seed.actor), (jax.random.split(key_train, U), clock)
        )
        returns = self._evaluate(learner_state.params, key_eval, s.eval_episodes)
        ema = ema_update(seed.ema, returns)
        episodes = jnp.sum(stats.episodes)
        row = {
            **{name: jnp.mean(values) for name, values in learned.items()},  # loss and the agent's
            "eval_return": jnp.mean(returns),
            "eval_return_ema": ema,
            "train_return": jnp.sum(stats.return_sum) / jnp.maximum(episodes, 1),
        }
        return SeedState(learner=learner_state, actor=actor_state, key=key, ema=ema), row

    def _evaluate(self, params, key: jax.Array, num_episodes: int) -> jax.Array:
        """Greedy episodes of one seed's agent on fresh environments: returns [num_episodes]."""
        agent = self.agent
        key_eval, key_extra = jax.random.split(key)
        return actor.evaluate(
            lambda obs, extra: agent.act_greedy(params, extra, obs),
            self.settings.eval_env,
            key_eval,
            num_episodes,
            policy_state=agent.init_extra(key_extra, num_episodes),
            observe=agent.observe,
        )

    def final_evaluation(self, state: TrainState) -> np.ndarray:
        """`final_eval_episodes` greedy episodes per seed with the final parameters: [S, N].

        Keyed by the run's seed alone, so a resumed run scores exactly the same.
        """
        s = self.settings
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(s.seed + 10**6), i))(
            jnp.arange(s.num_seeds)
        )
        fn = jax.jit(jax.vmap(lambda p, k: self._evaluate(p, k, s.final_eval_episodes)))
        return np.asarray(fn(state.seeds.learner.params, keys))

    def _chunk_fn(self, state: TrainState):
        self.num_traces += 1  # runs at trace time only: counts compilations
        seeds, row = jax.vmap(self._seed_chunk, in_axes=(0, None))(state.seeds, state.env_steps)
        s = self.settings
        ticks = s.unroll_length * s.updates_per_eval
        return TrainState(seeds, state.env_steps + ticks, state.num_evals + 1), row

    def chunk(self, state: TrainState) -> tuple[TrainState, dict]:
        """One evaluation interval of training for every seed; donates `state`."""
        return self._chunk(state)


# -- the run -------------------------------------------------------------------------------


class RunError(Exception):
    """A run directory whose files disagree with each other (reported in one line)."""


class Stop(Exception):
    """Raised after a checkpoint when SIGINT or SIGTERM asked the run to stop."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by signal {signum}")
        self.signum = signum


def run(settings: Settings, workdir: str, progress: bool = True) -> dict:
    """Trains (or resumes) the run in `workdir` to the end; returns and writes results.json.

    `workdir` must already hold the run's `config.json` (the launcher writes it).
    """
    s = settings
    start = time.time()
    trainer = Trainer(s)
    ckpt = checkpointing.Checkpointer(os.path.join(workdir, "checkpoints"), keep=s.checkpoint_keep)
    rows_path = os.path.join(workdir, "metrics.jsonl")
    state = trainer.init()
    restored = ckpt.restore_latest(state)
    if restored is not None:
        _, state = restored
    done_evals = int(state.num_evals)
    rows = metrics.read_rows(rows_path)[:done_evals]
    if len(rows) != done_evals:
        raise RunError(
            f"{rows_path} holds {len(rows)} complete rows but the checkpoint is at evaluation "
            f"{done_evals}; delete the run directory or pass --restart"
        )
    metrics.write_rows(rows_path, rows)
    elapsed0 = rows[-1]["elapsed_s"] if rows else 0.0

    stop: list[int] = []
    handlers = {sig: signal.signal(sig, lambda n, _f: stop.append(n)) for sig in _STOP_SIGNALS}
    bar = tqdm.tqdm(
        total=s.total_transitions * s.num_seeds,
        initial=done_evals * s.transitions_per_eval * s.num_seeds,
        unit="tr",
        unit_scale=True,
        disable=not progress,
        desc="transitions (all seeds)",
    )
    try:
        for evals in range(done_evals + 1, s.num_evals + 1):
            state, row = trainer.chunk(state)
            row = {k: np.asarray(v).tolist() for k, v in jax.device_get(row).items()}
            row.update(
                transitions=evals * s.transitions_per_eval,
                episodes=evals * s.eval_every_episodes,
                elapsed_s=elapsed0 + time.time() - start,
            )
            metrics.append_row(rows_path, row)
            bar.update(s.transitions_per_eval * s.num_seeds)
            if evals % s.checkpoint_every_evals == 0 or evals == s.num_evals or stop:
                ckpt.save(evals, state)
            if stop:
                raise Stop(stop[0])
    finally:
        bar.close()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        ckpt.close()
    rows = metrics.read_rows(rows_path)
    final = rows[-1]
    final_returns = trainer.final_evaluation(state).mean(axis=-1)  # per seed
    results = {
        "final_eval": {
            **metrics.mean_sem(final_returns),
            "per_seed": final_returns.tolist(),
            "episodes_per_seed": s.final_eval_episodes,
        },
        "final_eval_return": final["eval_return"],
        "final_eval_return_ema": final["eval_return_ema"],
        "final": metrics.mean_sem(final["eval_return"]),
        "transitions": final["transitions"],
        "episodes": final["episodes"],
        "num_seeds": s.num_seeds,
        "wall_s": final["elapsed_s"],
    }
    export = EXPORTS.get(s.agent)
    if export is not None:
        export(s, state, workdir)
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    return results


def export_sf_library(s: Settings, state: TrainState, workdir: str) -> None:
    """Saves a finished SF run's networks as `workdir/library` (SPEC section 4.5)."""
    params = jax.device_get(state.seeds.learner.params)
    member = library.make_member(
        params["sf"] if s.sf_features else params,
        s.policies,
        s.hidden,
        budget={"episodes": s.num_episodes, "episode_length": s.env.episode_length},
        seeds=list(range(s.seed, s.seed + s.num_seeds)),
        source=os.path.abspath(workdir),
    )
    feature = f"phi_tilde:{os.path.abspath(s.sf_features)}" if s.sf_features else "phi"
    library.save(os.path.join(workdir, "library"), library.create(member, s.env, feature))


FIXED_W = ((1.0, 1.0), (1.0, 0.0), (1.0, -1.0))  # Fig. 7's GPI baselines


def export_fixed_w(s: Settings, state: TrainState, workdir: str) -> None:
    """An omega run's baselines: GPI with each fixed w of FIXED_W on the run's task, scored
    by the task's reward (100 episodes per library seed), as `workdir/fixed_w.json`."""
    lib = library.load(s.omega_library)
    key = jax.random.fold_in(jax.random.key(s.seed), 7)
    returns = library.evaluate(lib, FIXED_W, key, 100, env=s.eval_env, env_reward=True)
    per_seed = returns.mean(axis=-1)  # [S_lib, K]
    out = {
        ",".join(f"{x:g}" for x in w): metrics.mean_sem(per_seed[:, k])
        for k, w in enumerate(FIXED_W)
    }
    metrics.write_json(os.path.join(workdir, "fixed_w.json"), out)


# Agent name -> what a finished run leaves behind besides results.json.
EXPORTS = {"sf": export_sf_library, "omega": export_fixed_w}


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def clear(workdir: str) -> None:
    """Removes a run's outputs (for an explicit restart)."""
    for name in ("checkpoints", "metrics.jsonl", "results.json", "config.json"):
        path = os.path.join(workdir, name)
        if os.path.isdir(path):
            shutil.rmtree(path)
        elif os.path.exists(path):
            os.unlink(path)
