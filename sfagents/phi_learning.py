"""The learned-features pipeline of paper Fig. 5B, as three resumable stages in one directory.

1. `phi_model/`: phi_tilde of dimension c, trained by multitask regression
   (`feature_learning.train`) on the tasks `phi_learning.train_tasks` for every seed, with
   its reward-regression error on the held-out task `phi_learning.heldout_w` (and on
   `phi_learning.heldout_tasks`, from the same data); or none,
   when `phi_learning.model` names a model trained elsewhere (a `phi_features` job's,
   `run_features`: several c trained together on one stream of data, each what its own
   job would train);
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

from sfagents import config as config_lib
from sfagents import feature_learning, metrics, parallel, runtime, train
from sfagents.envs import base


def model_path(c, workdir: str) -> str:
    """Where the job's phi_tilde is: `phi_learning.model` when given (a model trained
    elsewhere, e.g. by a `phi_features` job), else its own `phi_model/`."""
    return os.path.abspath(c.phi_learning.model or os.path.join(workdir, "phi_model"))


def stage_configs(c, workdir: str):
    """The configs of stages 2 and 3, derived from the job's config `c`."""
    dim = c.phi_learning.dim
    model = model_path(c, workdir)
    sf = copy.deepcopy(c)
    sf.unlock()
    sf.job, sf.agent = "train", "sf"
    sf.sf.policies = tuple(tuple(float(i == j) for j in range(dim)) for i in range(dim))
    sf.sf.features = model
    p = c.phi_learning
    sf.env.episode_length = p.sf_episode_length
    sf.train.num_episodes = p.sf_episodes
    points = p.sf_eval_points
    sf.train.eval_every_episodes = (
        p.sf_episodes // points if p.sf_episodes % points == 0 else (p.sf_episodes)
    )
    regress = copy.deepcopy(c)
    regress.unlock()
    regress.job, regress.agent = "train", "regress_w"
    regress.regress_w.library = os.path.join(workdir, "sf", "library")
    regress.regress_w.features = model
    regress.regress_w.estimator = "online"
    regress.learner.learning_rate = p.regress_learning_rate
    regress.actor.num_envs = p.regress_num_envs
    regress.learner.unroll_length = p.regress_unroll_length
    regress.train.num_episodes = c.phi_learning.regress_episodes
    regress.train.eval_every_episodes = 1
    regress.train.eval_episodes = c.phi_learning.regress_eval_episodes
    regress.checkpoint.every_evals = max(1, c.phi_learning.regress_episodes // 4)
    return sf, regress


def train_features(c, workdir: str) -> dict:
    """Stage 1: returns the metadata of the job's model, which it trains into `phi_model/`
    unless that exists or `phi_learning.model` names one. A named model must be the one the
    job's config describes (`model_settings`): its dimension, widths, seeds and iterations."""
    path = model_path(c, workdir)
    if c.phi_learning.model:
        field = f"config.phi_learning.model={c.phi_learning.model!r} is invalid"
        try:
            info = feature_learning.read_metadata(path)
        except ValueError as error:
            raise ValueError(f"{field}: {error}") from None
        for name, want in model_settings(c, c.phi_learning.dim).items():
            if info.get(name) != want:
                raise ValueError(
                    f"{field}: allowed a model with {name} {want} (it has {info.get(name)})"
                )
        return info
    return train_models(c, (c.phi_learning.dim,), [path])[0]


def model_settings(c, dim: int) -> dict:
    """What a feature model of dimension `dim` trained under config `c` records of its
    training (metadata.json), as JSON values."""
    p = c.phi_learning
    return {
        "dim": dim,
        "hidden": list(c.network.hidden),
        "seeds": list(range(c.seed, c.seed + c.num_seeds)),
        "iterations": p.iterations,
        "fill_iterations": p.fill_iterations,
        "train_tasks": [list(w) for w in p.train_tasks],
        **{name: p[name] for name in REGRESSION_FIELDS},
    }


# Config fields of the feature regression (`phi_learning.*`) -> `feature_learning.Settings`.
REGRESSION_FIELDS = {
    "learning_rate": "learning_rate",
    "batch_size": "batch_size",
    "steps_per_iteration": "steps_per_iteration",
    "data_episodes": "episodes_per_iteration",
    "data_episode_length": "episode_length",
    "min_size": "min_size",
}


def train_models(c, dims: tuple[int, ...], paths: list[str]) -> list[dict]:
    """The models of dimensions `dims`, trained together (`feature_learning.train_together`:
    one data stream, each model what it would be alone) for `c.num_seeds` seeds, each saved
    at its path with its held-out error on `phi_learning.heldout_w`; a path that already holds
    a model is kept. Returns each model's metadata."""
    done = [os.path.exists(os.path.join(p, "metadata.json")) for p in paths]
    todo = tuple(d for d, ok in zip(dims, done, strict=True) if not ok)
    if todo:
        s = feature_learning.Settings(
            hidden=tuple(c.network.hidden),
            iterations=c.phi_learning.iterations,
            fill_iterations=c.phi_learning.fill_iterations,
            tasks=tuple(tuple(float(x) for x in w) for w in c.phi_learning.train_tasks),
            **{field: c.phi_learning[name] for name, field in REGRESSION_FIELDS.items()},
        )
        env = config_lib.environment(c)[0].with_episode_length(s.episode_length)
        # Seeds sharded over the devices like a training run's (the regression is compute-bound).
        mesh = parallel.seed_mesh(c.num_seeds, c.num_devices)
        per_seed = parallel.per_seed(mesh)
        seeds = parallel.put(np.arange(c.seed, c.seed + c.num_seeds, dtype=np.uint32), per_seed)
        regress = jax.jit(
            jax.vmap(
                lambda seed: feature_learning.train_together(jax.random.key(seed), s, todo, env)
            ),
            out_shardings=per_seed,
        )
        w = tuple(c.phi_learning.heldout_w)
        tasks = (w, *(tuple(t) for t in c.phi_learning.heldout_tasks))
        heldout = [_heldout(feature_learning.model(dim, s.hidden, env), env, tasks) for dim in todo]
        shapes = jax.eval_shape(regress, seeds)  # with its out_shardings
        runtime.side_by_side(
            [(regress, (seeds,))]
            + [(h, (out[0], seeds)) for h, out in zip(heldout, shapes, strict=True)]
        )
        trained = regress(seeds)
        for dim, h, (params, _, losses) in zip(todo, heldout, trained, strict=True):
            errors = jax.tree.map(np.asarray, h(params, seeds))  # [S, K]: w, then the tasks
            info = {
                "final_train_loss": metrics.mean_sem(np.asarray(losses)[:, -1]),
                "heldout_w": list(w),
                "heldout_mse": metrics.mean_sem(errors["mse"][:, 0]),
                "heldout_unexplained": metrics.mean_sem(errors["unexplained"][:, 0]),
                "heldout_tasks": [list(t) for t in tasks[1:]],
                "heldout_tasks_unexplained": [
                    metrics.mean_sem(errors["unexplained"][:, k]) for k in range(1, len(tasks))
                ],
                **model_settings(c, dim),
            }
            path = paths[dims.index(dim)]
            feature_learning.save_model(path, params, dim, s.hidden, env, info)
    return [feature_learning.read_metadata(p) for p in paths]


def _heldout(net, env: base.Environment, tasks: tuple):
    """The held-out regression errors of a model on `tasks` [K][D], fitted on one set of
    data, per seed (seeds vmapped): [S, K]."""

    def heldout_error(params, seed):
        key = jax.random.fold_in(jax.random.key(seed), 1)
        return feature_learning.heldout_regression_error(net, params, key, tasks, env)

    return jax.jit(jax.vmap(heldout_error))


def run_features(c, workdir: str) -> dict:
    """The `phi_features` job: the models of `phi_learning.dims` trained together, as
    `workdir/phi_<c>/`; returns (and writes) its results.json, their metadata by c."""
    dims = tuple(c.phi_learning.dims)
    paths = [os.path.join(workdir, f"phi_{dim}") for dim in dims]
    results = {
        f"phi_{dim}": info for dim, info in zip(dims, train_models(c, dims, paths), strict=True)
    }
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    return results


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
        settings = config_lib.validate(stage)
        os.makedirs(stage_dir, exist_ok=True)
        metrics.write_json(
            os.path.join(stage_dir, "config.json"), json.loads(json.dumps(stage.to_dict()))
        )
        results[name] = train.run(settings, stage_dir, progress=progress)
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    return results
