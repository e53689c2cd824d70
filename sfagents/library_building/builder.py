"""The library-building job (`config.job = "build_library"`): linear support whose oracle
is learned SFs (SFOLS), or GPI-LS's priority, or a baseline (`methods`).

Every seed builds its own library; the seeds move in lock step, one policy each per
iteration k:

  1. each seed chooses its next task vector w_s from its own calls so far (`methods`);
  2. one new policy per seed is trained for its w_s, all seeds together, by the learner
     (`oracles`: tabular SFs, an SF network's `train.run` in DIR/iterations/<k>, or one
     w-conditioned network per seed that learns on across iterations); with
     `reuse` each new policy starts from the seed's policy best for w_s
     (max_i w_s . v_i);
  3. the seed's library grows by that policy, and the oracle's answer for w_s is the
     value vector v_s of GPI's policy over it under w_s (as SFOLS's authors evaluate
     it): sum_t gamma^t phi_t of GPI's episodes (exact rollouts for tabular SFs, the mean
     over `value_episodes` greedy episodes for networks), unlike psi's estimate, which
     the TD errors bias;
  4. GPI over the library is scored: GPI's return at each test task's own w against that
     task's exact optimum (the per-task score) where the environment is tabular; the
     front (the value vector of GPI's policy under each evaluation weight), its expected
     utility (EUM) and hypervolume, and the maximum utility loss against the exact
     optima.

A seed whose method has nothing left to ask (no corner improves) is done: its slot in
later members holds a copy of its last new policy's network, so GPI over its library, and
its numbers, stay as they were, and it spends no more environment steps. The loop ends
when every seed is done or after `max_policies` iterations. Each iteration's record is
written last (DIR/iterations/<k>/record.json), so a stopped job resumes at the first
iteration without one, with the same numbers.
"""

from __future__ import annotations

import os
import time
from typing import NamedTuple

import jax
import numpy as np

from sfagents import config as config_lib
from sfagents import metrics, morl_metrics, train
from sfagents.checks import check, get_float, get_int
from sfagents.envs import exact
from sfagents.library_building import conditioned, linear_support, methods, oracles, tabular


class Build(NamedTuple):
    """`config.build`, validated; the weights as float64 arrays."""

    method: str
    max_policies: int
    min_policies: int  # iterations asked whatever the priority (learned answers mislead)
    tolerance: float
    eval_weights: np.ndarray  # [K, D]
    test_tasks: np.ndarray  # [T, D], T may be 0
    ref_point: np.ndarray  # [D]
    value_episodes: int
    exact_ccs: bool
    reuse: bool
    faces: np.ndarray | None  # [F, D] sign vectors; None: the simplex
    test_discount: float
    learner: str  # "network", "tabular" or "usfa" (`oracles`)
    tabular: tabular.Settings | None  # the tabular learner's, else None
    usfa: conditioned.Settings | None  # the w-conditioned learner's, else None


LEARNERS = ("auto", "network", "tabular", "usfa")


def validate(config) -> tuple[config_lib.Settings, Build]:
    """The settings of an iteration's training run, and `config.build`; `ConfigError`s
    (one line, the field named) for bad input."""
    c = config.build
    env, _ = config_lib.environment(config)
    d = env.num_features
    one_hots = [[[float(i == j) for j in range(d)]] for i in range(get_int(config, "num_seeds", 1))]
    settings = config_lib.validate(oracles.iteration_config(config, one_hots))
    check("build.method", c.method, c.method in methods.METHODS, f"one of {list(methods.METHODS)}")
    faces = _vectors(c.faces, "build.faces", d)
    check(
        "build.faces",
        c.faces,
        bool(np.all(np.abs(faces) == 1)) and len(np.unique(faces, axis=0)) == len(faces),
        f"() or distinct sign vectors of {d} entries, each +1 or -1",
    )
    weights = _vectors(c.eval_weights, "build.eval_weights", d, simplex=not len(faces))
    if len(weights) == 0:
        weights = morl_metrics.simplex_lattice(d, get_int(config, "build.eval_divisions", 1))
    ref = np.asarray(c.ref_point, np.float64) if isinstance(c.ref_point, tuple | list) else None
    check(
        "build.ref_point",
        c.ref_point,
        ref is not None and ref.shape == (d,) and bool(np.all(np.isfinite(ref))),
        f"{d} finite numbers: the hypervolume's reference point",
    )
    learner = c.learner
    check("build.learner", learner, learner in LEARNERS, f"one of {list(LEARNERS)}")
    if learner == "auto":
        learner = "tabular" if exact.is_tabular(settings.env) else "network"
    check(
        "build.learner",
        c.learner,
        learner != "tabular" or exact.is_tabular(settings.env),
        f"'network', 'usfa' or 'auto' for env {settings.env_name!r}, which is not tabular "
        "(the tabular learner needs enumerate_states, start_states, state_index and a "
        "deterministic step)",
    )
    return settings, Build(
        learner=learner,
        tabular=_tabular(config, settings) if learner == "tabular" else None,
        usfa=_usfa(config, settings) if learner == "usfa" else None,
        method=c.method,
        max_policies=get_int(config, "build.max_policies", 1),
        min_policies=get_int(config, "build.min_policies", 0),
        tolerance=get_float(config, "build.tolerance", 0.0),
        eval_weights=weights,
        test_tasks=_vectors(c.test_tasks, "build.test_tasks", d),
        ref_point=ref,
        value_episodes=get_int(config, "build.value_episodes", 1),
        exact_ccs=bool(c.exact_ccs),
        reuse=bool(c.reuse),
        faces=faces if len(faces) else None,
        test_discount=get_float(config, "build.test_discount", 0.0, 1.0)
        if c.test_discount
        else settings.discount,
    )


def _tabular(config, settings) -> tabular.Settings:
    t = config.build.tabular
    for name in ("share_buffer", "gpi_act", "gpi_bootstrap", "update_old"):
        value = t[name]
        check(f"build.tabular.{name}", value, isinstance(value, bool), "True or False")
    steps = settings.total_transitions
    decay = get_float(config, "build.tabular.epsilon_decay", 0.0, 1.0)
    return tabular.Settings(
        alpha=get_float(config, "build.tabular.alpha", 0.0, 1.0, low_open=True),
        num_envs=get_int(config, "build.tabular.num_envs", 1),
        replay=get_int(config, "build.tabular.replay", 0),
        capacity=get_int(config, "build.tabular.capacity", 1),
        share_buffer=t.share_buffer,
        gpi_act=t.gpi_act,
        gpi_bootstrap=t.gpi_bootstrap,
        update_old=t.update_old,
        steps=steps,
        epsilon=get_float(config, "build.tabular.epsilon", 0.0, 1.0),
        epsilon_start=get_float(config, "build.tabular.epsilon_start", 0.0, 1.0),
        epsilon_decay=int(decay * steps),
        gamma=settings.discount,
        horizon=settings.env.episode_length,
        psi_init=get_float(config, "build.tabular.psi_init"),
    )


def _usfa(config, settings) -> conditioned.Settings:
    u = config.build.usfa
    for name in ("share_buffer", "gpi_act", "gpi_targets", "resample_w"):
        check(f"build.usfa.{name}", u[name], isinstance(u[name], bool), "True or False")
    num_envs = get_int(config, "build.usfa.num_envs", 1)
    capacity = get_int(config, "build.usfa.capacity", 1)
    check(
        "build.usfa.capacity",
        capacity,
        capacity % num_envs == 0,
        f"a multiple of build.usfa.num_envs={num_envs}",
    )
    return conditioned.Settings(
        num_envs=num_envs,
        batch_size=get_int(config, "build.usfa.batch_size", 1),
        updates=get_int(config, "build.usfa.updates", 1),
        learning_rate=get_float(config, "build.usfa.learning_rate", 0.0, low_open=True),
        target_every=get_int(config, "build.usfa.target_every", 1),
        capacity=capacity,
        learning_starts=get_int(config, "build.usfa.learning_starts", 0),
        own_fraction=get_float(config, "build.usfa.own_fraction", 0.0, 1.0),
        share_buffer=u.share_buffer,
        gpi_act=u.gpi_act,
        gpi_targets=u.gpi_targets,
        resample_w=u.resample_w,
        steps=settings.total_transitions,
        epsilon=get_float(config, "build.usfa.epsilon", 0.0, 1.0),
        epsilon_start=get_float(config, "build.usfa.epsilon_start", 0.0, 1.0),
        epsilon_decay=get_int(config, "build.usfa.epsilon_decay", 0),
        gamma=settings.discount,
        hidden=tuple(settings.hidden),
        torso=settings.torso,
    )


def _vectors(value, field: str, d: int, simplex: bool = False) -> np.ndarray:
    where = "on the simplex (>= 0, summing to 1)" if simplex else "of finite numbers"
    ok = isinstance(value, tuple | list) and all(
        isinstance(w, tuple | list) and len(w) == d for w in value
    )
    rows = np.asarray(value, np.float64).reshape(-1, d) if ok else None
    ok = ok and bool(np.all(np.isfinite(rows)))
    if ok and simplex:
        ok = bool(np.all(rows >= 0) and np.allclose(rows.sum(axis=1), 1.0, atol=1e-6))
    check(field, value, ok, f"a tuple of task vectors of {d} numbers {where}")
    return rows


# -- the loop ------------------------------------------------------------------------------


class Seeds(NamedTuple):
    """Where every seed stands: its calls (`linear_support.Step`s), the iteration that
    trained each, and whether it is done."""

    steps: list
    sources: list
    done: np.ndarray


def run(config, workdir: str, checked, progress: bool = True) -> dict:
    """Builds (or resumes) every seed's library in `workdir`; writes what its learner keeps
    (`oracles`: the network learner's DIR/library, every seed's policies with their w's)
    and results.json."""
    settings, build = checked
    S = settings.num_seeds
    seeds = Seeds([[] for _ in range(S)], [[] for _ in range(S)], np.zeros(S, bool))
    optimal = _optima(settings, build)
    learners = {"tabular": oracles.Tabular, "usfa": oracles.Conditioned}
    learner = learners.get(build.learner, oracles.Network)(config, settings, build)
    records = []
    with train.deferred_signals() as stop:  # a signal stops the job where nothing is lost
        for k in range(build.max_policies):
            folder = os.path.join(workdir, "iterations", str(k))
            record_path = os.path.join(folder, "record.json")
            if os.path.exists(record_path):
                record = _read_record(folder)
            else:
                start = time.time()
                choice = _choose(config, build, seeds, learner, settings, k)
                if choice is None:
                    break
                ws, gains = choice
                os.makedirs(folder, exist_ok=True)
                trained = learner.train(k, folder, ws, seeds, progress)
                _stop_if(stop)  # iteration k is trained again on the resume
                record = {"iteration": k, "w": ws.tolist(), "priority": gains.tolist()}
                record.update(trained, active=(~seeds.done).tolist())
                record["train_seconds"] = time.time() - start
            learner.absorb(k, folder, record, seeds)
            if "v" not in record:  # a new iteration: scored, then recorded
                record.update(_score(settings, build, learner, record, optimal, k))
                record["seconds"] = time.time() - start
                metrics.write_json(record_path, record)
            _advance(seeds, record, k)
            records.append(record)
            _stop_if(stop)
    learner.save(workdir)
    results = _results(settings, build, seeds, records, optimal)
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    return results


def _stop_if(stop: list) -> None:
    if stop:
        raise train.Stop(stop[0])


def _choose(config, build: Build, seeds: Seeds, learner, settings, k: int):
    """Every seed's next w [S, D] and its priority [S] (-inf for a seed that is done,
    which trains its last w again, to no use); None when every seed is done. GPI-LS asks
    by GPI's gains and, where none is above the tolerance, by OLS's bounds."""
    S, D = settings.num_seeds, settings.env.num_features
    proposals = []
    rngs = [np.random.default_rng([config.seed, s, k]) for s in range(S)]
    for s in range(S):
        proposals.append(
            (np.zeros((0, D)), np.zeros(0))
            if seeds.done[s]
            else methods.propose(build.method, seeds.steps[s], D, rngs[s], build.faces)
        )
    corners = [len(c) and not np.isinf(g).any() for c, g in proposals]
    gpi = None
    if build.method == "gpi_ls" and any(corners):
        gpi = _gpi_priorities(settings, build, learner, seeds, proposals, corners, k)
    ws, gains = np.zeros((S, D)), np.full(S, -np.inf)
    # below min_policies a method asks its best candidate whatever its priority
    tolerance = -np.inf if k < build.min_policies else build.tolerance
    for s, (candidates, priorities) in enumerate(proposals):
        choice = None
        if gpi is not None and corners[s]:
            choice = linear_support.pick(candidates, gpi[s], tolerance)
        if choice is None:
            choice = linear_support.pick(candidates, priorities, tolerance)
        if choice is None and k < build.min_policies:  # nothing to ask: a random w
            random = methods.propose("random", seeds.steps[s], D, rngs[s], build.faces)
            choice = random[0][0], -np.inf
        if choice is None:
            seeds.done[s] = True
            ws[s] = seeds.steps[s][-1].w if seeds.steps[s] else np.eye(D)[0]
        else:
            ws[s], gains[s] = choice
    return None if seeds.done.all() else (ws, gains)


def _gpi_priorities(settings, build: Build, learner, seeds: Seeds, proposals, corners, k: int):
    """GPI-LS's priorities of every seed with corners to ask: GPI's value vectors at every
    seed's corners in one batch ([S, M, D], padded with the seed's first corner, or the
    uniform w); None for the other seeds."""
    D = settings.env.num_features
    most = max(len(c) for c, _ in proposals)
    width = 1 << max(0, most - 1).bit_length()  # a power of two: few shapes, few compiles
    tasks = np.full((settings.num_seeds, width, D), 1.0 / D)
    for s, (candidates, _) in enumerate(proposals):
        if len(candidates):
            tasks[s] = np.concatenate(
                [candidates, np.repeat(candidates[:1], width - len(candidates), 0)]
            )
    vectors = learner.value_vectors(tasks, _key(settings, k, "gpi_ls"), build.value_episodes)
    return [
        methods.gpi_priorities(c, vectors[s, : len(c)], seeds.steps[s]) if corners[s] else None
        for s, (c, _) in enumerate(proposals)
    ]


def _key(settings, k: int, what: str) -> jax.Array:
    salt = {"front": 1, "test": 2, "gpi_ls": 3}[what]
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(settings.seed), k), salt)


def _score(settings, build: Build, learner, record: dict, optimal: dict, k: int) -> dict:
    """The oracle's answers (the new policies' value vectors) and GPI over every seed's
    library: its front, EUM, hypervolume, and against the optima where they are known."""
    n = build.value_episodes
    # one batch per seed: its own new w (the oracle's answer), then every evaluation weight
    own = np.asarray(record["w"])[:, None]
    weights = np.broadcast_to(build.eval_weights, (len(own), *build.eval_weights.shape))
    tasks = np.concatenate([own, weights], axis=1)
    vectors = learner.value_vectors(tasks, _key(settings, k, "front"), n)
    v, front = vectors[:, 0], vectors[:, 1:]
    out = {
        "v": v.tolist(),
        "front": front.tolist(),
        "eum": [morl_metrics.expected_utility(f, build.eval_weights) for f in front],
        "hypervolume": [morl_metrics.hypervolume(f, build.ref_point) for f in front],
    }
    if "eval_weights" in optimal:
        out["max_utility_loss"] = [
            morl_metrics.max_utility_loss(f, build.eval_weights, optimal["eval_weights"])
            for f in front
        ]
    if len(build.test_tasks):
        key = _key(settings, k, "test")
        returns = learner.test_returns(build.test_tasks, key, n, build.test_discount)  # [S, T]
        out["test_return"] = returns.mean(axis=1).tolist()
        out["test_returns"] = returns.tolist()
        if "test_tasks" in optimal:
            best = optimal["test_tasks"]
            scores = morl_metrics.per_task_scores(returns, best)  # [S, T]
            out["of_optimal"] = scores.mean(axis=1).tolist()
            out["of_optimal_of_means"] = (returns.mean(axis=1) / np.mean(best)).tolist()
            out["test_scores"] = scores.tolist()
    return out


def _advance(seeds: Seeds, record: dict, k: int) -> None:
    """Adds the record's calls to the active seeds' steps."""
    for s, active in enumerate(record["active"]):
        if active:
            step = linear_support.Step(
                np.asarray(record["w"][s]), np.asarray(record["v"][s]), record["priority"][s]
            )
            seeds.steps[s].append(step)
            seeds.sources[s].append(k)
        else:
            seeds.done[s] = True


def _optima(settings, build: Build) -> dict:
    """Exact optimal returns of the evaluation weights and test tasks, and the exact convex
    coverage set if asked, where the environment is tabular; {} elsewhere."""
    env = settings.eval_env
    if not exact.is_tabular(env):
        return {}
    table = exact.tabulate(env)
    out = {"eval_weights": exact.optimal_returns(env, build.eval_weights, settings.discount, table)}
    if len(build.test_tasks):
        out["test_tasks"] = exact.optimal_returns(env, build.test_tasks, build.test_discount, table)
    if build.exact_ccs:
        calls = linear_support.exact_ccs(env, settings.discount)
        values = np.asarray([s.v for s in calls])
        out["ccs"] = values[morl_metrics.convex_coverage_set(values)]
    return out


def _results(settings, build: Build, seeds: Seeds, records: list, optimal: dict) -> dict:
    """results.json: per iteration, each metric's mean and sem over seeds beside the
    environment steps and seconds spent so far; each seed's calls; the exact CCS found."""
    per_iteration = settings.total_transitions
    steps = np.cumsum([np.asarray(r["active"]) * per_iteration for r in records], axis=0)
    seconds = np.cumsum([r["seconds"] for r in records])
    curves = []
    for k, r in enumerate(records):
        row = {"iteration": k, "env_steps": metrics.mean_sem(steps[k]), "seconds": seconds[k]}
        names = ("eum", "hypervolume", "max_utility_loss", "test_return", "of_optimal")
        for name in (*names, "of_optimal_of_means"):
            if name in r:
                row[name] = metrics.mean_sem(r[name])
        curves.append(row)
    out = {
        "method": build.method,
        "learner": build.learner,
        "num_seeds": settings.num_seeds,
        "transitions_per_policy": per_iteration,
        "discount": settings.discount,
        "eval_weights": build.eval_weights.tolist(),
        "ref_point": build.ref_point.tolist(),
        "curves": curves,
        "final": curves[-1],
        "per_seed": [
            {
                "w": [s.w.tolist() for s in calls],
                "v": [s.v.tolist() for s in calls],
                "priority": [s.priority for s in calls],
                "env_steps": int(steps[-1][i]),
            }
            for i, calls in enumerate(seeds.steps)
        ],
        "fronts": records[-1]["front"],
        "wall_s": float(seconds[-1]),
    }
    if "ccs" in optimal:
        ccs = optimal["ccs"]
        found = [_found(ccs, np.asarray(f)) for f in records[-1]["front"]]
        out["exact_ccs"] = {"points": ccs.tolist(), "found": metrics.mean_sem(found)}
    if "test_returns" in records[-1]:  # the last library on each test task
        returns = np.asarray(records[-1]["test_returns"])  # [S, T]
        scores = np.asarray(records[-1].get("test_scores", np.full_like(returns, np.nan)))
        out["test_tasks"] = []
        for t, w in enumerate(build.test_tasks):
            row = {"w": w.tolist(), "return": metrics.mean_sem(returns[:, t])}
            if "test_tasks" in optimal:
                row["optimal"] = float(optimal["test_tasks"][t])
                row["score"] = metrics.mean_sem(scores[:, t])
            out["test_tasks"].append(row)
    return out


def _found(ccs: np.ndarray, front: np.ndarray, atol: float = 1e-3) -> int:
    """How many points of the exact CCS [N, D] the front [K, D] holds (each within atol)."""
    gaps = np.abs(ccs[:, None, :] - front[None, :, :]).max(axis=-1)
    return int(np.sum(gaps.min(axis=1) <= atol))


def _read_record(folder: str) -> dict:
    """An iteration's record.json."""
    import json

    with open(os.path.join(folder, "record.json")) as f:
        return json.load(f)
