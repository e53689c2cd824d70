"""The plan: what each scale spends, and which runs the chosen figures need.

A `Job` is one ordinary launcher run, `python -m sfagents.launch.main --config=... --workdir=...`
in DIR/runs/<name>, with its checkpoints and resume. Each figure module lists the jobs
it needs (`jobs(budget, runs)`); `plan` gathers those of the chosen figures, one job per
name, and orders them so that every job comes after the jobs it needs.

Scales: `full` is protocol section 2's budgets with 10 seeds, with three choices written in
`SCALES`: Fig. 6 evaluates 100 episodes per task and seed (1,000 per task over the 10
seeds, protocol section 4.3), Fig. 5A's regressed w trains for 100 episodes and Fig. 5B's
curves stop at the 30 episodes the figure shows (their modules say why). At every scale
the runs whose final score the report does not read skip their final evaluation
(`train.final_eval_episodes=0`: nothing compiled or run). `quick` cuts budgets and
seeds to what still shows each figure's result in minutes; `tiny` is for tests (seconds
a run, numbers meaningless).
"""

from __future__ import annotations

import dataclasses
import os

from sfagents import configs

# The directory that holds the sfagents package (a clone's root, or site-packages): the
# jobs' PYTHONPATH, so that they run this sfagents.
SOURCE_DIR = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class ReproduceError(Exception):
    """A bad argument, a run directory from another scale, or a job that failed (one line)."""


@dataclasses.dataclass(frozen=True)
class Budget:
    """What a scale changes (None: the experiment config's own value, protocol section 2)."""

    seeds: int
    dqn_episodes: int | None  # Q-learning on w3, Fig. 5A (config: 20,000)
    sf_episodes: int | None  # each SF run (config: max(20,000, 10,000 per policy))
    fig7_episodes: int | None  # omega and Q-learning on "more abundant" (config: 20,000)
    regress_episodes: int  # the regressed w of Fig. 5A (its first 30 episodes are Fig. 5B's)
    regress_eval_episodes: int  # evaluation episodes after each training episode (5A and 5B)
    fig5b_episodes: int  # the learned features' regressed w (Fig. 5B shows 30 episodes)
    phi_iterations: int | None  # feature regression (config: 2,000, filling for 500)
    phi_sf_episodes: int | None  # SFs over phi_tilde (config: 20,000)
    phi_dims: tuple[int, ...]  # Fig. 5B: the dimensions of the learned features
    gpi_episodes: int  # Fig. 6: per task and seed
    final_eval_episodes: int  # per seed, at the end of every training run
    eval_points: int | None = None  # evaluation points of a curve (None: the config's)
    # each training run of the MO-Gymnasium environments (mo.py; None: sfagents/configs/mo_env.py's
    # 4,000 episodes on Four-Room and Deep Sea Treasure, 1,000 on Minecart)
    mo_episodes: int | None = None
    # library_building.py: each new policy's episodes and the most policies of a library
    # (None: sfagents/configs/build_library.py's, per environment)
    library_episodes: int | None = None
    library_policies: int | None = None
    # Runs side by side, each on 1 CPU device, suit small runs, which are compile-bound
    # (compilation is single-threaded, so each run keeps one core busy). Large runs are
    # compute-bound: side by side they fight over the cores, so they go one at a time on
    # every device.
    side_by_side: bool = True
    # XLA flags of the runs. `tiny` skips LLVM's optimisations: its runs are almost all
    # compilation, which that shortens (its floats then differ from an optimised build's
    # in the last bit, e.g. the initial weights; tiny's numbers mean nothing anyway). At
    # `quick` and `full` the runs are long enough that the optimised code pays (BENCHMARKS.md).
    xla_flags: str = "--xla_backend_optimization_level=0"
    # Added for the jobs that train nothing (Fig. 6's GPI evaluations), which compile one
    # program per set. At `quick` they compile for longer than they run, so LLVM's
    # optimisations are skipped (the same returns); at `full` they run long enough that
    # skipping them saves nothing, so the flags stay empty.
    eval_xla_flags: str = ""
    # The final evaluations compiled unoptimised (`train.final_eval_unoptimised`): less
    # compilation for a slower evaluation, which pays where runs are short.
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
        phi_dims=(2, 3, 4),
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
        phi_dims=(2, 3, 4),
        gpi_episodes=25,
        final_eval_episodes=200,
        eval_points=10,
        mo_episodes=400,
        library_episodes=400,
        library_policies=6,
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
        phi_dims=(2,),
        gpi_episodes=2,
        final_eval_episodes=4,
        eval_points=2,
        mo_episodes=4,
        library_episodes=4,
        library_policies=2,
    ),
}


@dataclasses.dataclass(frozen=True)
class Job:
    """One launcher run: DIR/runs/<name>, from `config` with `overrides`, after `needs`."""

    name: str
    config: str
    overrides: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()
    figures: tuple[str, ...] = ()  # the planned figures that need it (`plan` sets them)
    xla_flags: str = ""  # XLA flags of this run (empty: the scale's, which `plan` sets)

    def argv(self, runs: str) -> list[str]:
        """The launcher's arguments (the config file by absolute path)."""
        file, sep, arg = self.config.partition(":")
        config = configs.path(file.removesuffix(".py")) + sep + arg
        return [f"--config={config}", f"--workdir={os.path.join(runs, self.name)}"] + [
            f"--config.{o}" for o in self.overrides
        ]


# -- building blocks of the figures' jobs ---------------------------------------------------


def final_eval(b: Budget, read: bool = True) -> list[str]:
    """The final evaluation of a run whose final score the report `read`s; the others skip
    it (nothing compiled or run)."""
    episodes = b.final_eval_episodes if read else 0
    return [
        f"train.final_eval_episodes={episodes}",
        f"train.final_eval_unoptimised={b.final_eval_unoptimised}",
    ]


def training(
    b: Budget, episodes: int | None, default_episodes: int, read_final: bool = True
) -> list[str]:
    """Seeds, budget and evaluation points of a training run at budget `b` (`episodes`:
    the scale's budget, None for the config's `default_episodes`)."""
    out = [f"num_seeds={b.seeds}", *final_eval(b, read_final)]
    total = episodes or default_episodes
    if episodes is not None:
        out.append(f"train.num_episodes={episodes}")
    if b.eval_points is not None:
        out += [
            f"train.eval_every_episodes={max(1, total // b.eval_points)}",
            "checkpoint.every_evals=5",
        ]
    return out


def sf_library(b: Budget, policies: str, read_final: bool) -> Job:
    """`sf_<policies>`: the SFs of a set of policies trained together (e.g. "12": pi_1 and
    pi_2), max(20,000, 10,000 per policy) episodes unless the scale cuts them. `read_final`:
    whether the report reads its final score."""
    episodes = max(20_000, 10_000 * len(policies))
    return Job(
        f"sf_{policies}",
        f"sf_library.py:policies={policies}",
        tuple(training(b, b.sf_episodes, episodes, read_final)),
    )


def sf_12(b: Budget) -> Job:
    """Pi12 = {pi_[1,0], pi_[0,1]} trained together, the library of Figs. 5, 6 and 7; its
    final score (GPE + GPI with the true w3) is Fig. 5A's zero-shot line."""
    return sf_library(b, "12", read_final=True)


def library(runs: str, job: str = "sf_12") -> str:
    """The policy library that the SF run `job` writes."""
    return os.path.join(runs, job, "library")


# -- the plan -------------------------------------------------------------------------------


def chosen(figures_wanted=None) -> dict:
    """The registry's entries for `figures_wanted`, in its order. None, or the name "all"
    among them, stands for every figure that is not opt-in (`OPT_IN`)."""
    from sfagents.reproduce import FIGURES  # here: the figure modules import this one

    default = tuple(n for n, m in FIGURES.items() if not getattr(m, "OPT_IN", False))
    figures_wanted = ("all",) if figures_wanted is None else tuple(figures_wanted)
    if "all" in figures_wanted:
        figures_wanted = (*default, *(f for f in figures_wanted if f != "all"))
    unknown = [f for f in figures_wanted if f not in FIGURES]
    if unknown or not figures_wanted:
        raise ReproduceError(
            f"--figures={','.join(figures_wanted)!r} is invalid: allowed a comma-separated "
            f"subset of {','.join(FIGURES)}, or all (every one but the opt-in "
            f"{','.join(n for n in FIGURES if n not in default)})"
        )
    return {name: module for name, module in FIGURES.items() if name in figures_wanted}


def plan(scale: str, figures_wanted=None, runs: str = "runs") -> list[Job]:
    """The jobs the figures need at `scale` (None: every figure), in an order that
    respects `needs`: each figure's jobs in its own order, the figures in the registry's.

    `runs` is where the run directories go (libraries are named by path). Two figures may
    list the same job (sf_12 serves four); they must agree on it.
    """
    if scale not in SCALES:
        raise ReproduceError(f"--scale={scale!r} is invalid: allowed {list(SCALES)}")
    figures = chosen(figures_wanted)
    b = SCALES[scale]
    jobs: dict[str, Job] = {}
    for figure, module in figures.items():
        own = module.jobs(b, runs)
        listed = {j.name for j in own}
        missing = sorted({n for j in own for n in j.needs} - listed)
        if missing:
            raise ValueError(f"figure {figure}'s jobs need {missing}, which it does not list")
        for job in own:
            job = job if job.xla_flags else dataclasses.replace(job, xla_flags=b.xla_flags)
            earlier = jobs.get(job.name)
            if earlier is None:
                jobs[job.name] = dataclasses.replace(job, figures=(figure,))
            elif dataclasses.replace(earlier, figures=()) != dataclasses.replace(job, figures=()):
                raise ValueError(
                    f"figures {', '.join(earlier.figures)} and {figure} define job "
                    f"{job.name} differently: {earlier} and {job}"
                )
            else:
                jobs[job.name] = dataclasses.replace(earlier, figures=(*earlier.figures, figure))
    ordered: list[Job] = []
    while jobs:  # the first job whose needs are all placed, again and again
        placed = {j.name for j in ordered}
        ready = [j for j in jobs.values() if set(j.needs) <= placed]
        if not ready:
            raise ValueError(f"jobs {list(jobs)} need each other")
        ordered.append(jobs.pop(ready[0].name))
    return ordered
