"""Zero-shot GPE + GPI of saved SF libraries on w3 and the 19 test tasks (paper Fig. 5A's
horizontal line, Fig. 6A and 6B; protocol section 4.3), or on any tasks of any
environment, beside the exact optimum where it is known (`evaluate_tasks`).
"""

from __future__ import annotations

import os

import jax
import numpy as np

from sfagents import cgpi, library, metrics, plots, runtime

ANGLES_DEG = tuple(range(-90, 181, 15))  # 19 tasks
W3 = (1.0, -1.0)


def fig6_tasks(angles_deg=ANGLES_DEG) -> np.ndarray:
    """protocol section 4.3: u = [sin theta, cos theta], w = u / sum(max(u, 0)), clipped to +-1000.

    Returns float32 [19, 2]. Where no entry of u is positive the division gives
    +-inf (or a huge number from cos(90 deg) ~ 6e-17) and the clip keeps the
    direction: [-1000, 1] at -90 deg, [1, -1000] at 180 deg.
    """
    theta = np.deg2rad(np.asarray(angles_deg, np.float64))
    u = np.stack([np.sin(theta), np.cos(theta)], axis=-1)
    with np.errstate(divide="ignore"):
        w = u / np.maximum(u, 0.0).sum(axis=-1, keepdims=True)
    return np.clip(w, -1000.0, 1000.0).astype(np.float32)


def _key(seed: int, libraries: dict, name: str) -> jax.Array:
    """Set i's evaluation key (its constrained variant shares it: the same episodes)."""
    base = name.removesuffix(" CGPI") if name not in libraries else name
    return jax.random.fold_in(jax.random.key(seed), list(libraries).index(base))


def discounts(lib: library.Library) -> set:
    """The discounts a library's members were trained with, where they say (members saved
    before they recorded it do not)."""
    return {m.info["discount"] for m in lib.members if "discount" in m.info}


def load_set(spec: str) -> library.Library:
    """A policy set from `path` (one saved library) or `path+path+...` (a library grown by
    adding the members of the others, in order: protocol section 4.5)."""
    return library.load_grown(spec.split("+"))


def _variants(libraries: dict[str, str], constrained: cgpi.Settings | None) -> list:
    """(name, spec, library, constrained settings or None) per evaluation: each set by GPI
    and, with `constrained`, by constrained GPI too (named "<name> CGPI")."""
    out = []
    for name, spec in libraries.items():
        lib = load_set(spec)
        out.append((name, spec, lib, None))
        if constrained is not None:
            out.append((f"{name} CGPI", spec, lib, constrained))
    return out


def evaluate_sets(
    libraries: dict[str, str],
    num_episodes: int,
    seed: int,
    workdir: str,
    figure: str,
    constrained: cgpi.Settings | None = None,
) -> dict:
    """Evaluates each named library on w3 and the 19 tasks; writes results.json and a polar PNG.

    `libraries` maps a set's name to `load_set`'s spec. Returns per set: `w3`
    (mean, sem, n_seeds over seeds of the per-seed mean return), `tasks` (19
    such entries, in ANGLES_DEG order), `task_means`, and `seed_task_means` (each
    seed's mean over the 19 tasks [S]). With `constrained`, each set also by constrained
    GPI (`cgpi`), on the same episodes' keys.
    """
    tasks = np.concatenate([np.asarray([W3], np.float32), fig6_tasks()])
    results = {"angles_deg": list(ANGLES_DEG), "num_episodes": num_episodes, "sets": {}}
    variants = _variants(libraries, constrained)
    programs = [
        library.evaluation(lib, tasks, _key(seed, libraries, name), num_episodes, constrained=c)
        for name, _, lib, c in variants
    ]
    runtime.side_by_side(programs)  # one program per set (its members' shapes)
    for (name, path, lib, _), (run, args) in zip(variants, programs, strict=True):
        returns = np.asarray(run(*args))  # [S, K, N]
        per_seed = returns.mean(axis=-1)  # [S, K]
        entries = [metrics.mean_sem(per_seed[:, k]) for k in range(tasks.shape[0])]
        results["sets"][name] = {
            "library": "+".join(os.path.abspath(p) for p in path.split("+")),
            "policies": lib.policies.tolist(),
            "w3": entries[0],
            "tasks": entries[1:],
            "task_means": [e["mean"] for e in entries[1:]],
            "seed_task_means": per_seed[:, 1:].mean(axis=1).tolist(),
        }
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    plots.polar_returns(
        os.path.join(workdir, f"fig{figure}.png"),
        ANGLES_DEG,
        {name: r["task_means"] for name, r in results["sets"].items()},
        title=f"Fig. {figure}: GPE + GPI on 19 tasks ({num_episodes} episodes per task and seed)",
    )
    return results


def evaluate_tasks(
    libraries: dict[str, str],
    tasks,
    num_episodes: int,
    seed: int,
    workdir: str,
    discount: float = 1.0,
    constrained: cgpi.Settings | None = None,
) -> dict:
    """Zero-shot GPI of each named library on given tasks [K, D], returns discounted by
    `discount`; writes results.json.

    Where the environment is tabular (`envs.exact`), each task's optimal return (same
    discount, the same time limit) comes beside it, and each set's `of_optimal` is, over
    seeds, (mean over tasks of GPI's return) / (mean over tasks of the optimum).

    Returns: {"tasks": [K][D], "discount", "num_episodes", "optimal": [K] or None,
    "sets": {name: {"tasks": K (mean, sem, n_seeds) entries, "mean": (mean, sem) of each
    seed's mean over tasks, "of_optimal": the same as a fraction, when known}}}.
    """
    from sfagents.envs import exact

    given = [[float(x) for x in w] for w in tasks]  # written as given: no float32 rounding
    tasks = np.asarray(tasks, np.float32)
    variants = _variants(libraries, constrained)
    env = variants[0][2].env
    optimal = None
    if exact.is_tabular(env):
        table = exact.tabulate(env)
        optimal = exact.optimal_returns(env, tasks, discount, table)
    results = {
        "tasks": given,
        "discount": discount,
        "num_episodes": num_episodes,
        "optimal": None if optimal is None else optimal.tolist(),
        "sets": {},
    }
    programs = [
        library.evaluation(
            lib, tasks, _key(seed, libraries, name), num_episodes, discount=discount, constrained=c
        )
        for name, _, lib, c in variants
    ]
    runtime.side_by_side(programs)
    for (name, path, lib, _), (run, args) in zip(variants, programs, strict=True):
        per_seed = np.asarray(run(*args)).mean(axis=-1)  # [S, K]
        entry = {
            "library": "+".join(os.path.abspath(p) for p in path.split("+")),
            "policies": lib.policies.tolist(),
            "tasks": [metrics.mean_sem(per_seed[:, k]) for k in range(len(tasks))],
            "mean": metrics.mean_sem(per_seed.mean(axis=1)),
        }
        if optimal is not None:
            entry["of_optimal"] = metrics.mean_sem(per_seed.mean(axis=1) / optimal.mean())
        results["sets"][name] = entry
    metrics.write_json(os.path.join(workdir, "results.json"), results)
    return results
