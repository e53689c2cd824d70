"""The learned-features pipeline of paper Fig. 5B, as three resumable stages in one directory.

1. `phi_model/`: phi_tilde of dimension c, trained by multitask regression
   (`feature_learning.train`) for every seed, with its reward-regression
   error on the held-out task w3;
2. `sf/`: an SF run (agent "sf") of the policies eye(c) over phi_tilde, 40-step
   episodes; it leaves `sf/library/` (its evaluation curve is GPI on the first
   policy's w, scored on the task's reward: a sanity signal, not a result);
3. `regress_w/`: a regress_w run (online estimator) over that library and
   phi_tilde, on the true reward of w3: Fig. 5B's curve.
Stages 2 and 3 are ordinary training runs (checkpoints, resume, results.json).
"""

from __future__ import annotations

import copy
import json
import os

import jax
import numpy as np

from sfagents import compilation, feature_learning, metrics, parallel, train
from sfagents import config as config_lib
from sfagents.envs.scavenger import EnvParams


def stage_configs(c, workdir: str):
    """The configs of stages 2 and 3, derived from the job's config `c`."""
    dim = c.phi_learning.dim
    model = os.path.abspath(os.path.join(workdir, "phi_model"))
    sf = copy.deepcopy(c)
    sf.unlock()
    sf.job, sf.agent = "train", "sf"
    sf.sf.policies = tuple(tuple(float(i == j) for j in range(dim)) for i in range(dim))
    sf.sf.features = model
    sf.env.episode_length = 40
    sf.train.num_episodes = c.phi_learning.sf_episodes
    episodes = c.phi_learning.sf_episodes
    sf.train.eval_every_episodes = episodes // 20 if episodes % 20 == 0 else episodes
    regress = copy.deepcopy(c)
    regress.unlock()
    regress.job, regress.agent = "train", "regress_w"
    regress.regress_w.library = os.path.join(workdir, "sf", "library")
    regress.regress_w.features = model
    regress.regress_w.estimator = "online"
    regress.learner.learning_rate = 3e-2
    regress.actor.num_envs, regress.learner.unroll_length = 1, 10
    regress.train.num_episodes = c.phi_learning.regress_episodes
    regress.train.eval_every_episodes = 1
    regress.train.eval_episodes = c.phi_learning.regress_eval_episodes
    regress.checkpoint.every_evals = max(1, c.phi_learning.regress_episodes // 4)
    return sf, regress


def train_features(c, workdir: str) -> dict:
    """Stage 1 (skipped when `phi_model/` exists): returns its metadata."""
    path = os.path.join(workdir, "phi_model")
    if os.path.exists(os.path.join(path, "metadata.json")):
        with open(os.path.join(path, "metadata.json")) as f:
            return json.load(f)
    s = feature_learning.Settings(
        dim=c.phi_learning.dim,
        hidden=tuple(c.network.hidden),
        iterations=c.phi_learning.iterations,
        fill_iterations=c.phi_learning.fill_iterations,
    )
    # Seeds sharded over the devices like a training run's (the regression is compute-bound).
    mesh = parallel.seed_mesh(c.num_seeds, c.num_devices)
    per_seed = parallel.per_seed(mesh)
    seeds = parallel.put(np.arange(c.seed, c.seed + c.num_seeds, dtype=np.uint32), per_seed)
    regress = jax.jit(
        jax.vmap(lambda seed: feature_learning.train(jax.random.key(seed), s)),
        out_shardings=per_seed,
    )
    net = feature_learning.model(s.dim, s.hidden)
    env = EnvParams(episode_length=s.episode_length)
    heldout = jax.jit(
        jax.vmap(
            lambda p, seed: feature_learning.heldout_regression_error(
                net, p, jax.random.fold_in(jax.random.key(seed), 1), (1.0, -1.0), env
            )
        )
    )
    params_shape = jax.eval_shape(regress, seeds)[0]  # with its out_shardings
    compilation.side_by_side([(regress, (seeds,)), (heldout, (params_shape, seeds))])
    params, head, losses = regress(seeds)
    errors = heldout(params, seeds)
    final_loss = np.asarray(losses)[:, -1]
    info = {
        "final_train_loss": metrics.mean_sem(final_loss),
        "heldout_w3_mse": metrics.mean_sem(np.asarray(errors["mse"])),
        "heldout_w3_unexplained": metrics.mean_sem(np.asarray(errors["unexplained"])),
        "seeds": list(range(c.seed, c.seed + c.num_seeds)),
    }
    feature_learning.save_model(path, params, s.dim, s.hidden, info)
    return {"dim": s.dim, **info}


def run(c, workdir: str, progress: bool = True) -> dict:
    """All three stages; returns (and writes) the job's results.json."""
    features = train_features(c, workdir)
    results = {"phi_model": features}
    for name, stage in zip(("sf", "regress_w"), stage_configs(c, workdir), strict=True):
        stage_dir = os.path.join(workdir, name)
        done = os.path.join(stage_dir, "results.json")
        if os.path.exists(done):
            with open(done) as f:
                results[name] = json.load(f)
            continue
        settings = config_lib.validate(stage, tuple(train.AGENTS))
        os.makedirs(stage_dir, exist_ok=True)
        metrics.write_json(
            os.path.join(stage_dir, "config.json"), json.loads(json.dumps(stage.to_dict()))
        )
        results[name] = train.run(settings, stage_dir, progress=progress)
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    return results
