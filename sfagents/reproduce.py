"""One command reproduces the paper's figures: the plan of runs, the scheduler, the report.

`plan(scale, figures)` lists the training runs the chosen figures need, each an
ordinary launcher job (`python -m launch.main --config=... --workdir=...`,
with its checkpoints and resume), with the runs it depends on. `run_jobs`
runs them as processes (forked from `launch.zygote`), up to `parallel` at a
time, skipping finished ones (their `results.json` exists) and resuming
unfinished ones. `collect` reads
the finished run directories into the figures' numbers and `write_report`
writes REPORT.md, results.json and the PNGs. Nothing here trains or
evaluates itself: every number comes from a run directory.

Which runs serve which figure (DIR/runs/<name>):
  5A: dqn_w3 (Q-learning), sf_12 (Pi12 trained together; its final evaluation
      is GPE + GPI with the true w3), regress_w (GPI with a w regressed online,
      evaluated after every training episode).
  5B: the first 30 episodes of regress_w (true phi), and phi_2, phi_3, phi_4
      (learned phi_tilde of dimension 2, 3, 4: the SFs and the regressed w over the
      models of phi_features, which trains the three on one stream of data, each as its
      phi_c would alone).
  6A, 6B: sf_12, sf_34 and sf_5, the disjoint sets of Fig. 6A each trained together
      (20,000 episodes each: 10,000 per policy in sf_12 and sf_34), and gpi_6a,
      gpi_6b, which evaluate them and the sets grown from their policies by adding
      libraries (SPEC section 4.5; `gpi_eval ... sets=cut`, policies cut out with
      `library.select`): Pi42513 is sf_34[pi_4] + sf_12[pi_2] + sf_5 + sf_12[pi_1]
      + sf_34[pi_3]. Three runs serve all eight sets; each ran SPEC's 20,000
      episodes, and every policy had at least its 10,000.
  7:  dqn_more_abundant, omega (over sf_12; it also writes the fixed-w lines).

Scales: `full` is SPEC section 2's budgets with 10 seeds, with three choices
written in `SCALES`: Fig. 6 evaluates 100 episodes per task and seed (1,000
per task over the 10 seeds, SPEC section 4.3), Fig. 5A's regressed w trains for
100 episodes (5,000 transitions; the paper's claim is about the first 800, and
in 400 episodes the curve measured flat from about the 150th transition on)
and Fig. 5B's curves stop at the 30 episodes the figure shows. At every scale the
runs whose final score the report does not read (sf_34 and sf_5, whose libraries Fig. 6
evaluates itself, and phi_2, phi_3, phi_4) skip their final evaluation
(`train.final_eval_episodes=0`: nothing compiled or run). `quick` cuts
budgets and seeds to what still shows each figure's result in minutes; `tiny`
is for tests (seconds a run, numbers meaningless).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import sys
import time

import numpy as np

from sfagents import atomic, figures, metrics

FIGURES = ("5a", "5b", "6a", "6b", "7")
FIG6_TRAINED = ("34", "5")  # Fig. 6's SF runs besides sf_12 (gpi_eval's `TRAINED` sets)
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class ReproduceError(Exception):
    """A bad argument, a run directory from another scale, or a job that failed (one line)."""


@dataclasses.dataclass(frozen=True)
class Budget:
    """What a scale changes (None: the experiment config's own value, SPEC section 2)."""

    seeds: int
    dqn_episodes: int | None  # Q-learning on w3, Fig. 5A (config: 20,000)
    sf_episodes: int | None  # each SF run (config: max(20,000, 10,000 per policy))
    fig7_episodes: int | None  # omega and Q-learning on "more abundant" (config: 20,000)
    regress_episodes: int  # the regressed w of Fig. 5A (its first 30 episodes are Fig. 5B's)
    regress_eval_episodes: int  # evaluation episodes after each training episode (5A and 5B)
    fig5b_episodes: int  # the learned features' regressed w (Fig. 5B shows 30 episodes)
    phi_iterations: int | None  # feature regression (config: 2,000, filling for 500)
    phi_sf_episodes: int | None  # SFs over phi_tilde (config: 20,000)
    gpi_episodes: int  # Fig. 6: per task and seed
    final_eval_episodes: int  # per seed, at the end of every training run
    eval_points: int | None = None  # evaluation points of a curve (None: the config's)
    # Runs side by side, each on 1 CPU device (compile-bound small runs: compilation is
    # single-threaded), or one at a time on every device (compute-bound: measured 1.25x faster
    # for two SF runs on 2 cores, which fight over the cores side by side).
    side_by_side: bool = True
    # XLA flags of the runs. `tiny` skips LLVM's optimisations: its runs are all compilation,
    # which that cuts by about a third (its floats then differ from an optimised build's in
    # the last bit, e.g. the initial weights; tiny's numbers mean nothing anyway). At
    # `quick` it saved 10% of the wall time but slowed the SF runs and is off.
    xla_flags: str = "--xla_backend_optimization_level=0"
    # Added for the jobs that train nothing (Fig. 6's GPI evaluations), whose programs are
    # one per set. At `quick` they compile for longer than they run and LLVM's optimisations
    # are skipped (the same returns); at `full` that saves nothing (one set of 5 policies on
    # the 20 tasks, 4 seeds x 250 episodes, about the full scale's work: 8.0-8.3 s optimised,
    # 8.4-10.0 s without).
    eval_xla_flags: str = ""
    # The final evaluations compiled unoptimised (`train.final_eval_unoptimised`): about 1 s
    # less compilation a run and 3x the run time, which pays where runs are short.
    final_eval_unoptimised: bool = True


SCALES = {
    "full": Budget(
        seeds=10,
        dqn_episodes=None,
        sf_episodes=None,
        fig7_episodes=None,
        regress_episodes=100,
        regress_eval_episodes=100,
        fig5b_episodes=30,
        phi_iterations=None,
        phi_sf_episodes=None,
        gpi_episodes=100,
        final_eval_episodes=1000,
        side_by_side=False,
        xla_flags="",
        final_eval_unoptimised=False,
    ),
    "quick": Budget(
        seeds=4,
        dqn_episodes=2000,
        sf_episodes=2500,
        fig7_episodes=4000,
        regress_episodes=30,
        regress_eval_episodes=20,
        fig5b_episodes=30,
        phi_iterations=400,
        phi_sf_episodes=2500,
        gpi_episodes=25,
        final_eval_episodes=200,
        eval_points=10,
        xla_flags="",
        eval_xla_flags="--xla_backend_optimization_level=0",
    ),
    "tiny": Budget(
        seeds=2,
        dqn_episodes=20,
        sf_episodes=20,
        fig7_episodes=20,
        regress_episodes=2,
        regress_eval_episodes=2,
        fig5b_episodes=2,
        phi_iterations=20,
        phi_sf_episodes=20,
        gpi_episodes=2,
        final_eval_episodes=4,
        eval_points=2,
    ),
}


@dataclasses.dataclass(frozen=True)
class Job:
    """One launcher run: DIR/runs/<name>, from `config` with `overrides`, after `needs`."""

    name: str
    config: str
    overrides: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()
    figures: tuple[str, ...] = ()
    xla_flags: str = ""  # XLA flags of this run (the scale's, `plan` sets them)

    def argv(self, runs: str) -> list[str]:
        """The launcher's arguments (the config file by absolute path)."""
        config = os.path.join(REPO, "configs", self.config)
        return [f"--config={config}", f"--workdir={os.path.join(runs, self.name)}"] + [
            f"--config.{o}" for o in self.overrides
        ]


def _final_eval(b: Budget, read: bool = True) -> list[str]:
    """The final evaluation of a run whose final score the report `read`s; the others skip it
    (nothing compiled or run: the libraries of Fig. 6 and of the learned features)."""
    episodes = b.final_eval_episodes if read else 0
    return [
        f"train.final_eval_episodes={episodes}",
        f"train.final_eval_unoptimised={b.final_eval_unoptimised}",
    ]


def _training(
    b: Budget, episodes: int | None, default_episodes: int, read_final: bool = True
) -> list[str]:
    """Seeds, budget and evaluation points of a training run at budget `b`."""
    out = [f"num_seeds={b.seeds}", *_final_eval(b, read_final)]
    total = episodes or default_episodes
    if episodes is not None:
        out.append(f"train.num_episodes={episodes}")
    if b.eval_points is not None:
        out += [
            f"train.eval_every_episodes={max(1, total // b.eval_points)}",
            "checkpoint.every_evals=5",
        ]
    return out


def plan(scale: str, figures_wanted=FIGURES, runs: str = "runs") -> list[Job]:
    """The jobs the figures need at `scale`, in an order that respects `needs`.

    `runs` is where the run directories go (libraries are named by path).
    """
    if scale not in SCALES:
        raise ReproduceError(f"--scale={scale!r} is invalid: allowed {list(SCALES)}")
    unknown = [f for f in figures_wanted if f not in FIGURES]
    if unknown or not figures_wanted:
        raise ReproduceError(
            f"--figures={','.join(figures_wanted)!r} is invalid: allowed a comma-separated "
            f"subset of {','.join(FIGURES)}"
        )
    b = SCALES[scale]
    lib12 = os.path.join(runs, "sf_12", "library")
    regress = [f"num_seeds={b.seeds}", *_final_eval(b)]
    features = [f"num_seeds={b.seeds}"]
    if b.phi_iterations is not None:
        features += [
            f"phi_learning.iterations={b.phi_iterations}",
            f"phi_learning.fill_iterations={max(1, b.phi_iterations // 4)}",
        ]
    phi = [  # their models come from phi_features (`model`), which they check against these
        *features,
        *_final_eval(b, read=False),
        f"phi_learning.regress_episodes={b.fig5b_episodes}",
        f"phi_learning.regress_eval_episodes={b.regress_eval_episodes}",
    ]
    model = lambda c: f"phi_learning.model={os.path.join(runs, 'phi_features', f'phi_{c}')}"  # noqa: E731
    if b.phi_sf_episodes is not None:
        phi.append(f"phi_learning.sf_episodes={b.phi_sf_episodes}")
    # sf_12's final score is Fig. 5A's GPI line; Fig. 6 evaluates the libraries itself.
    sf = lambda n, read: _training(b, b.sf_episodes, max(20_000, 10_000 * n), read)  # noqa: E731
    eval_flags = " ".join(f for f in (b.xla_flags, b.eval_xla_flags) if f)
    jobs = [
        Job("dqn_w3", "dqn_w3.py", tuple(_training(b, b.dqn_episodes, 20_000)), (), ("5a",)),
        Job(
            "sf_12",
            "sf_library.py:policies=12",
            tuple(sf(2, True)),
            (),
            ("5a", "6a", "6b", "7"),
        ),
        Job(
            "regress_w",
            f"regress_w.py:figure=5a,library={lib12}",
            tuple(
                regress
                + [
                    f"train.num_episodes={b.regress_episodes}",
                    f"train.eval_episodes={b.regress_eval_episodes}",
                    f"checkpoint.every_evals={max(1, b.regress_episodes // 4)}",
                ]
            ),
            ("sf_12",),
            ("5a", "5b"),
        ),
        Job("phi_features", "phi_features.py", tuple(features), (), ("5b",)),
        *[
            Job(
                f"phi_{c}",
                f"phi_learning.py:dim={c}",
                (*phi, model(c)),
                ("phi_features",),
                ("5b",),
            )
            for c in (2, 3, 4)
        ],
        *[
            Job(
                f"sf_{n}", f"sf_library.py:policies={n}", tuple(sf(len(n), False)), (), ("6a", "6b")
            )
            for n in FIG6_TRAINED
        ],
        *[
            Job(
                f"gpi_{f}",
                f"gpi_eval.py:figure={f},root={runs},sets=cut",
                (f"gpi_eval.num_episodes={b.gpi_episodes}",),
                ("sf_12", *(f"sf_{n}" for n in FIG6_TRAINED)),
                (f,),
                eval_flags,
            )
            for f in ("6a", "6b")
        ],
        Job(
            "dqn_more_abundant",
            "dqn_more_abundant.py",
            tuple(_training(b, b.fig7_episodes, 20_000)),
            (),
            ("7",),
        ),
        Job(
            "omega",
            f"omega.py:library={lib12}",
            tuple(_training(b, b.fig7_episodes, 20_000)),
            ("sf_12",),
            ("7",),
        ),
    ]
    wanted = {j.name for j in jobs if set(j.figures) & set(figures_wanted)}
    wanted |= {n for j in jobs if j.name in wanted for n in j.needs}
    return [
        j if j.xla_flags else dataclasses.replace(j, xla_flags=b.xla_flags)
        for j in jobs
        if j.name in wanted
    ]


# -- running --------------------------------------------------------------------------------


def finished(runs: str, job: Job) -> bool:
    return os.path.exists(os.path.join(runs, job.name, "results.json"))


# Runs side by side each get their own cores (`run_cores`) and keep their operations on one
# thread: otherwise XLA's CPU client spreads a run's matmuls over every core and the runs
# fight over all of them. The same numbers; at `quick` (two runs at a time, one device
# each) the two together took the reproduction from 199.7-216.8 s (the code before them)
# to 149.7-161.6 s, measured alternating (BENCHMARKS.md).
SIDE_BY_SIDE_XLA_FLAGS = "--xla_cpu_multi_thread_eigen=false"


def run_cores(cores: list[int], busy: set[int], parallel: int) -> tuple[int, ...]:
    """The cores a run starting now gets when `parallel` runs go side by side: an equal
    share of `cores` that no running run holds (`busy`). One run at a time, or more runs
    than cores: () (every core)."""
    share = len(cores) // parallel if parallel > 1 else 0
    free = [c for c in cores if c not in busy]
    return tuple(free[:share]) if share and len(free) >= share else ()


def job_flags(base: str, job: Job, parallel: int) -> str:
    """A job's XLA_FLAGS: `base` (the caller's), the job's own, and, when `parallel` runs go
    side by side, `SIDE_BY_SIDE_XLA_FLAGS`."""
    side = SIDE_BY_SIDE_XLA_FLAGS if parallel > 1 else ""
    return " ".join(f for f in (base, job.xla_flags, side) if f)


def run_jobs(
    jobs: list[Job],
    runs: str,
    logs: str,
    parallel: int = 1,
    devices: int = 1,
    echo=print,
) -> dict[str, dict]:
    """Runs the unfinished jobs, up to `parallel` at once, each after the jobs it needs.

    Each is `python -m launch.main ... --cpu_devices=devices` (XLA_FLAGS from
    `job_flags`, on the cores of `run_cores`), forked from a `launch.zygote` that has
    the libraries imported, its output in `logs/<name>.log`. A job that fails stops new
    starts; the running ones finish, then `ReproduceError` names the failed job and its
    log. Returns per job {"wall_s", "status": "ran" | "reused"}.
    """
    os.makedirs(logs, exist_ok=True)
    timings = {j.name: {"wall_s": 0.0, "status": "reused"} for j in jobs if finished(runs, j)}
    done = set(timings)
    pending = [j for j in jobs if j.name not in done]
    running: dict[str, tuple[object, float, tuple]] = {}
    failed: list[str] = []
    env = dict(os.environ, PYTHONPATH=REPO)
    from launch import zygote as zygote_lib

    zygote = zygote_lib.Zygote(REPO, env) if pending else None
    try:
        while pending or running:
            ready = [j for j in pending if all(n in done for n in j.needs)]
            while ready and len(running) < parallel and not failed:
                job = ready.pop(0)
                pending.remove(job)
                log = os.path.join(logs, f"{job.name}.log")
                argv = [*job.argv(runs), "--progress=false", f"--cpu_devices={devices}"]
                with open(log, "a") as f:
                    f.write(" ".join([sys.executable, "-m", "launch.main", *argv]) + "\n")
                flags = job_flags(env.get("XLA_FLAGS", ""), job, parallel)
                job_env = {**env, "XLA_FLAGS": flags} if flags else env
                busy = {c for _, _, cpus in running.values() for c in cpus}
                cpus = run_cores(sorted(os.sched_getaffinity(0)), busy, parallel)
                running[job.name] = (zygote.start(argv, job_env, log, cpus=cpus), time.time(), cpus)
                echo(f"started {job.name}")
            if failed and not running:
                break
            if not running and pending:  # nothing can start: a dependency is missing
                raise ReproduceError(
                    f"jobs {[j.name for j in pending]} need runs that are not in the plan"
                )
            time.sleep(0.1)
            for name, (proc, start, _) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[name]
                if proc.returncode != 0:
                    failed.append(f"{name} (exit {proc.returncode})")
                    continue
                timings[name] = {"wall_s": round(time.time() - start, 2), "status": "ran"}
                done.add(name)
                echo(f"finished {name} in {timings[name]['wall_s']:.1f} s")
    finally:
        for proc, _, _ in running.values():  # interrupted: let the runs checkpoint and stop
            proc.terminate()
        for proc, _, _ in running.values():
            proc.wait()
        if zygote is not None:
            zygote.close()
    if failed:
        name = failed[0].split(" ")[0]
        raise ReproduceError(
            f"job {failed[0]} failed: {_last_line(os.path.join(logs, name + '.log'))} "
            f"(log: {os.path.join(logs, name + '.log')}); rerun to resume"
        )
    return timings


def _last_line(path: str) -> str:
    with open(path) as f:
        lines = [line.strip() for line in f if line.strip()]
    return lines[-1] if lines else "no output"


# -- results --------------------------------------------------------------------------------


def _results(run_dir: str) -> dict:
    with open(os.path.join(run_dir, "results.json")) as f:
        return json.load(f)


def curve_points(run_dir: str, x: str, max_x: float | None = None) -> list[dict]:
    """A run's evaluation curve: per point {transitions, episodes, mean, sem, n_seeds}."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    return [
        {
            "transitions": r["transitions"],
            "episodes": r["episodes"],
            **metrics.mean_sem(r["eval_return"]),
        }
        for r in rows
        if max_x is None or r[x] <= max_x
    ]


def transitions_to_reach(run_dir: str, level: float) -> dict:
    """Per seed, the first evaluation point's transitions at which its return reaches `level`
    (a seed that never does counts as its last point); mean, sem, n_seeds, n_reached, and
    the seed-mean curve's first point at `level` (`figures.transitions_to_reach`)."""
    rows = metrics.read_rows(os.path.join(run_dir, "metrics.jsonl"))
    x = np.asarray([r["transitions"] for r in rows])
    values = np.asarray([r["eval_return"] for r in rows])  # [points, S]
    reached = values >= level
    first = np.where(reached.any(0), x[np.argmax(reached, 0)], x[-1])
    return {
        **metrics.mean_sem(first),
        "n_reached": int(reached.any(0).sum()),
        "seed_mean_curve": figures.transitions_to_reach(run_dir, level),
    }


def _final(run_dir: str) -> dict:
    f = _results(run_dir)["final_eval"]
    return {"mean": f["mean"], "sem": f["sem"], "n_seeds": f["n_seeds"]}


def collect(runs: str, figures_wanted=FIGURES) -> dict:
    """The figures' numbers from finished run directories (the keys of results.json)."""
    r = lambda name: os.path.join(runs, name)  # noqa: E731
    out = {}
    if "5a" in figures_wanted:
        gpi = _final(r("sf_12"))
        regressed = curve_points(r("regress_w"), "transitions")
        out["fig5a"] = {
            "dqn_final": _final(r("dqn_w3")),
            "gpi_true_w": gpi,
            "regressed_w_final": _final(r("regress_w")),
            "dqn_transitions_to_reach_gpi": transitions_to_reach(r("dqn_w3"), gpi["mean"]),
            "regressed_w_transitions_to_95pct_gpi": figures.transitions_to_reach(
                r("regress_w"), 0.95 * gpi["mean"]
            ),
            "dqn": curve_points(r("dqn_w3"), "transitions"),
            "regressed_w": regressed,
        }
    if "5b" in figures_wanted:
        runs5b = {"true_phi": r("regress_w")}
        runs5b |= {f"learned_phi_{c}": os.path.join(r(f"phi_{c}"), "regress_w") for c in (2, 3, 4)}
        out["fig5b"] = {name: curve_points(d, "episodes", 30) for name, d in runs5b.items()}
        out["fig5b"]["heldout_w3_mse"] = {
            f"learned_phi_{c}": _results(r(f"phi_{c}"))["phi_model"]["heldout_w3_mse"]
            for c in (2, 3, 4)
        }
    for fig in ("6a", "6b"):
        if fig in figures_wanted:
            res = _results(r(f"gpi_{fig}"))
            out[f"fig{fig}"] = {
                name: [
                    {"angle_deg": a, **t}
                    for a, t in zip(res["angles_deg"], s["tasks"], strict=True)
                ]
                for name, s in res["sets"].items()
            }
            out[f"fig{fig}"]["w3"] = {name: s["w3"] for name, s in res["sets"].items()}
    if "7" in figures_wanted:
        with open(os.path.join(r("omega"), "fixed_w.json")) as f:
            fixed = json.load(f)
        out["fig7"] = {
            "omega": {"final": _final(r("omega")), "curve": curve_points(r("omega"), "episodes")},
            "dqn": {
                "final": _final(r("dqn_more_abundant")),
                "curve": curve_points(r("dqn_more_abundant"), "episodes"),
            },
            "fixed_w": fixed,
        }
    return out


# -- the report -----------------------------------------------------------------------------


def _ms(x: dict | None, digits: int = 2) -> str:
    if x is None:
        return "n/a"
    return f"{x['mean']:.{digits}f} ± {x['sem']:.{digits}f}"


def _at(curve: list[dict], key: str, value: float) -> dict | None:
    """The curve's point nearest to `key == value`."""
    return min(curve, key=lambda p: abs(p[key] - value)) if curve else None


def draw(runs: str, out_dir: str, figures_wanted=FIGURES) -> list[str]:
    """The figures' PNGs in `out_dir`, drawn from the run directories."""
    r = lambda name: os.path.join(runs, name)  # noqa: E731
    paths = []
    if "5a" in figures_wanted:
        gpi = _final(r("sf_12"))
        paths.append(
            figures.fig5(
                {"GPE + GPI, regressed w": r("regress_w")},
                os.path.join(out_dir, "fig5a.png"),
                (gpi["mean"], gpi["sem"]),
                r("dqn_w3"),
                title="Fig. 5A: task w3 = [1, -1]",
                xscale="log",
            )
        )
    if "5b" in figures_wanted:
        runs5b = {"true phi": r("regress_w")}
        runs5b |= {
            f"learned phi, d={c}": os.path.join(r(f"phi_{c}"), "regress_w") for c in (2, 3, 4)
        }
        gpi = _final(r("sf_12"))
        paths.append(
            figures.fig5(
                runs5b,
                os.path.join(out_dir, "fig5b.png"),
                (gpi["mean"], gpi["sem"]) if gpi else None,
                x="episodes",
                max_x=30,
                title="Fig. 5B: regressed w, first 30 episodes",
            )
        )
    for fig in ("6a", "6b"):
        if fig in figures_wanted:
            target = os.path.join(out_dir, f"fig{fig}.png")
            with atomic.replace(target, ".png.tmp") as tmp:
                shutil.copyfile(os.path.join(r(f"gpi_{fig}"), f"fig{fig}.png"), tmp)
            paths.append(target)
    if "7" in figures_wanted:
        paths += figures.fig7(r("omega"), r("dqn_more_abundant"), out_dir)
    return paths


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("yes" if ok else "**no**")


def _above(a: dict, b: dict) -> str:
    """Whether a's mean is above b's, beyond one standard error of the difference."""
    gap, se = a["mean"] - b["mean"], math.hypot(a["sem"], b["sem"])
    if abs(gap) <= se:
        return f"**tied** ({gap:+.2f}, within one standard error, {se:.2f})"
    return _verdict(gap > 0) + f" ({gap:+.2f} ± {se:.2f})"


def report(results: dict, jobs: list[Job], timings: dict, scale: str, runs: str) -> str:
    """REPORT.md's text: per figure what ran, the measured numbers and the paper's claim."""
    b = SCALES[scale]
    lines = [
        "# Reproduction of Barreto et al. (PNAS 2020), generalized policy updates",
        "",
        f"Scale `{scale}`: {b.seeds} seeds per run"
        + (", SPEC section 2's budgets" if scale == "full" else ", reduced budgets")
        + f"; written by `python -m launch.reproduce --scale={scale}`. Means ± standard error "
        "over seeds; a seed's score is its mean over greedy 50-step episodes (SPEC section 3). "
        "Curves are the plain means of the evaluation returns (no EMA).",
        "",
        "| run | config | overrides | wall (s) |",
        "|---|---|---|---|",
    ]
    for j in jobs:
        t = timings.get(j.name, {})
        wall = f"{t['wall_s']:.1f}" if t.get("status") == "ran" else "reused"
        lines.append(f"| {j.name} | `{j.config}` | `{' '.join(j.overrides)}` | {wall} |")
    ran = sum(t["wall_s"] for t in timings.values() if t.get("status") == "ran")
    meta = results.get("meta", {})
    where = f" on {meta['cpu']} ({meta['cores']} cores)" if meta.get("cpu") else ""
    lines += [
        "",
        f"Sum of the job wall times: {ran:.1f} s{where} (side by side at some scales).",
        "",
    ]
    if "fig5a" in results:
        f = results["fig5a"]
        dqn, gpi, reg = f["dqn_final"], f["gpi_true_w"], f["regressed_w_final"]
        frac = gpi["mean"] / dqn["mean"] if dqn["mean"] > 0 else None
        reach = f["dqn_transitions_to_reach_gpi"]
        last = f["dqn"][-1]["transitions"] if f["dqn"] else 0
        hit = f["regressed_w_transitions_to_95pct_gpi"]
        lines += [
            "## Fig. 5A: task w3 = [1, -1]",
            "",
            f"Q-learning for {last:,} transitions (run `dqn_w3`); GPE + GPI over Pi12 = "
            "{pi_[1,0], pi_[0,1]} trained together (`sf_12`), with the true w3 and with a w "
            "regressed online from the reward (`regress_w`).",
            "",
            "| quantity | measured | paper (SPEC 4.1) | agrees |",
            "|---|---|---|---|",
            f"| Q-learning, final score | {_ms(dqn)} | | |",
            f"| GPE + GPI, true w3 (zero shot) | {_ms(gpi)} | | |",
            f"| zero shot / Q-learning final | {frac:.0%} | more than 70% | "
            f"{_verdict(frac > 0.7)} |"
            if frac is not None
            else "| zero shot / Q-learning final | n/a | more than 70% | n/a |",
            f"| transitions for Q-learning to reach the zero-shot level (per seed) | "
            f"{reach['mean']:,.0f} ± {reach['sem']:,.0f} ({reach['n_reached']} of "
            f"{reach['n_seeds']} seeds reach it) | about 60,000 | |",
            f"| the same, on the seed-mean curve | "
            f"{reach['seed_mean_curve'] if reach['seed_mean_curve'] is not None else 'never'} "
            "| about 60,000 | |",
            f"| GPE + GPI, regressed w, final score | {_ms(reg)} | the true-w level | "
            f"{_verdict(reg['mean'] >= 0.95 * gpi['mean'])} |",
            f"| transitions until the regressed w gives 95% of the true-w level | "
            f"{hit if hit is not None else 'never'} | about 800 | "
            f"{_verdict(hit is not None and hit <= 800)} |",
            "",
            "![Fig. 5A](fig5a.png)",
            "",
        ]
    if "fig5b" in results:
        f = results["fig5b"]
        names = ("true_phi", "learned_phi_2", "learned_phi_3", "learned_phi_4")
        lines += [
            "## Fig. 5B: the first 30 episodes, true and learned features",
            "",
            "GPE + GPI with w regressed online on w3's reward, evaluated after each training "
            "episode: with the true phi over Pi12 (the first 30 episodes of `regress_w`), and "
            "with phi_tilde of dimension 2, 3, 4 learned by multitask regression (the three "
            "on one stream of data, `phi_features`, each as it would learn alone), its SFs "
            "learned for eye(c) "
            "(`phi_2`, `phi_3`, `phi_4`). The paper shows the learned features reaching the "
            "true features' level within these episodes (SPEC 4.2 gives no number).",
            "",
            "| features | " + " | ".join(f"episode {e}" for e in (1, 2, 10, 30)) + " |",
            "|---|---|---|---|---|",
        ]
        for name in names:
            cells = []
            for e in (1, 2, 10, 30):
                p = [q for q in f[name] if q["episodes"] == e]
                cells.append(_ms(p[0]) if p else "n/a")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        mse = f["heldout_w3_mse"]
        lines += [
            "",
            "Reward-regression error of phi_tilde on the held-out w3 (mean squared error): "
            + ", ".join(f"c={n[-1]}: {mse[n]['mean']:.2g}" for n in mse)
            + ".",
            "",
            "![Fig. 5B](fig5b.png)",
            "",
        ]
    origin = {
        "6a": "Each set is trained together in one run (`sf_12`, `sf_34`, `sf_5`).",
        "6b": "Each set is grown by adding, in the order named, policies cut from the sets "
        "trained together: pi_1, pi_2 from `sf_12`, pi_3, pi_4 from `sf_34`, pi_5 from `sf_5`.",
    }
    for fig, title in (("6a", "disjoint sets"), ("6b", "growing sets")):
        key = f"fig{fig}"
        if key not in results:
            continue
        f = results[key]
        sets = [n for n in f if n != "w3"]
        angles = [p["angle_deg"] for p in f[sets[0]]]
        lines += [
            f"## Fig. {fig.upper()}: GPE + GPI on 19 tasks, {title}",
            "",
            "Zero-shot GPE + GPI of each set on the tasks at angles -90 to 180 degrees "
            f"(SPEC 4.3). {origin[fig]} Mean return per task:",
            "",
            "| set | w3 | " + " | ".join(f"{a}°" for a in angles) + " |",
            "|---|---|" + "---|" * len(angles),
        ]
        for name in sets:
            lines.append(
                f"| {name} | {_ms(f['w3'][name])} | "
                + " | ".join(f"{p['mean']:.2f}" for p in f[name])
                + " |"
            )
        mean_all = {n: float(np.mean([p["mean"] for p in f[n]])) for n in sets}
        lines += [
            "",
            "Mean over the 19 tasks: " + ", ".join(f"{n} {v:.2f}" for n, v in mean_all.items()),
        ]
        if fig == "6b":
            means = list(mean_all.values())
            grows = all(a <= b + 0.05 for a, b in zip(means, means[1:], strict=False))
            lines += [
                "",
                "Paper: generalization depends on the set, and a set that grows covers more of "
                f"the task space. Mean over tasks never drops as policies are added: "
                f"{_verdict(grows)}.",
            ]
        else:
            lines += [
                "",
                "Paper: generalization depends on the set; some sets come close to the best "
                "achievable return (about 5) across the whole task space.",
            ]
        lines += ["", f"![Fig. {fig.upper()}](fig{fig}.png)", ""]
    if "fig7" in results:
        f = results["fig7"]
        om, dq = f["omega"], f["dqn"]
        best_fixed = max(f["fixed_w"].values(), key=lambda v: v["mean"])
        n = om["curve"][-1]["episodes"] if om["curve"] else 0
        rows = []
        for e in (n // 8, n // 4, n // 2, n):
            po, pd = _at(om["curve"], "episodes", e), _at(dq["curve"], "episodes", e)
            if po and pd:
                rows.append(f"| {po['episodes']:,} | {_ms(po)} | {_ms(pd)} |")
        early = [
            (_at(om["curve"], "episodes", e)["mean"], _at(dq["curve"], "episodes", e)["mean"])
            for e in (n // 8, n // 4)
            if om["curve"] and dq["curve"]
        ]
        lines += [
            "## Fig. 7: the 'more abundant' task, preferences as actions",
            "",
            f"omega (Q-learning over the 8 preference vectors, executing GPI over Pi12 of "
            f"`sf_12`; run `omega`) against Q-learning over primitive actions "
            f"(`dqn_more_abundant`), {n:,} episodes each, and GPE + GPI with a fixed w.",
            "",
            "| episodes | omega | Q-learning |",
            "|---|---|---|",
            *rows,
            "",
            "| final score | measured |",
            "|---|---|",
            f"| omega | {_ms(om['final'])} |",
            f"| Q-learning | {_ms(dq['final'])} |",
            *[f"| GPI, fixed w = [{k}] | {_ms(v)} |" for k, v in f["fixed_w"].items()],
            "",
            "Paper (SPEC 4.4): omega learns faster than Q-learning and ends above both "
            "baselines. Faster (ahead at 1/8 and 1/4 of the budget): "
            f"{_verdict(all(o > d for o, d in early) if early else None)}; ends above "
            f"Q-learning: {_above(om['final'], dq['final'])}; above the best fixed w: "
            f"{_above(om['final'], best_fixed)}.",
            "",
            "![Fig. 7](fig7.png)",
            "",
        ]
    return "\n".join(lines)
