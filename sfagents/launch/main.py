"""One job from a config file: `config.job` is train, gpi_eval, phi_learning, phi_features
or build_library.

  sfagents-train --config=dqn_w3[:quick] --workdir=DIR [--config.a.b=value ...]
  python -m launch.main ...    (the same, in a clone)

--config names a shipped config (sfagents/configs/) by name, or any config file by path.

Every kind of job (`JOBS`) follows the same rules. Running the same command on
an existing DIR resumes it (a training run from its latest checkpoint); on a
finished DIR it prints the results and exits 0. A config that differs from
DIR/config.json is refused (naming the fields) unless --restart is given,
which starts over. Bad input (an unknown field, a wrong type, an out-of-range
value) exits with status 2 and one line, and writes nothing.

The launcher turns on `sfagents.runtime` (compile-time changes that keep every
number). JAX gets as many CPU devices as this machine has cores (so seeds shard
over them) unless XLA_FLAGS or JAX_NUM_CPU_DEVICES already sets a device count
or --cpu_devices says otherwise. Compiled programs are cached in
~/.cache/sfagents/jax (JAX_COMPILATION_CACHE_DIR overrides it; set it empty to
turn the cache off).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from collections.abc import Callable
from typing import NamedTuple

from absl import app, flags, logging
from ml_collections import config_flags

from sfagents import configs, runtime

_CONFIG = config_flags.DEFINE_config_file("config", None, "Experiment config file[:arg].")
_WORKDIR = flags.DEFINE_string("workdir", None, "Run directory (created; resumed if it exists).")
_RESTART = flags.DEFINE_bool("restart", False, "Discard DIR's previous run and start over.")
flags.DEFINE_integer(
    "cpu_devices", None, "CPU devices for JAX (default: one per core).", lower_bound=1
)
_PROGRESS = flags.DEFINE_bool("progress", True, "Show a progress bar.")


def fail(message: str) -> None:
    """One line on stderr, exit status 2."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def parse_flags(argv: list[str]) -> list[str]:
    """absl parsing, with every flag or config error reduced to one line and exit 2."""
    try:
        rest = flags.FLAGS(_config_by_name(argv))
        if _CONFIG.value is None:
            fail("--config is required: an experiment file, e.g. --config=dqn_w3:quick")
        _CONFIG.value.to_dict()  # loads the file and applies --config.* overrides
    except SystemExit:
        raise
    except (KeyError, AttributeError) as error:  # an override of a field that does not exist
        fail(_unknown_field(argv, error))
    except Exception as error:  # noqa: BLE001 - flags, config files and overrides all land here
        fail(_one_line(error))
    # Here, not at import: a command line that fails above exits without loading JAX. Before
    # any job code: JAX fixes its device count when it starts its backend.
    runtime.enable(cpu_devices=flags.FLAGS.cpu_devices or os.cpu_count() or 1)
    return rest


def _config_by_name(argv: list[str]) -> list[str]:
    """argv with `--config`'s value resolved (a shipped config's name becomes its path)."""
    out = list(argv)
    for i, arg in enumerate(out):
        if arg.startswith("--config="):
            out[i] = "--config=" + configs.resolve(arg.removeprefix("--config="))
        elif arg == "--config" and i + 1 < len(out):
            out[i + 1] = configs.resolve(out[i + 1])
    return out


def _unknown_field(argv: list[str], error: BaseException) -> str:
    name = str(error).strip("'\"").split('"')[0].split("'")[0]
    for arg in argv:
        if arg.startswith("--config.") and name in arg.split("=", 1)[0]:
            field = arg.split("=", 1)[0][2:]
            return (
                f"{field} is not a field of the config (from {arg}); "
                "fields: sfagents/configs/base.py"
            )
    return _one_line(error)


def _one_line(error: BaseException) -> str:
    """The innermost cause's message on one line (config file errors wrap the real one)."""
    while error.__cause__ is not None:
        error = error.__cause__
    lines = [line.strip() for line in str(error).strip().splitlines() if line.strip()]
    if any(line.startswith("Traceback") for line in lines):  # an error raised in the file
        head = lines[0].split(": Error whilst", 1)[0]
        return f"{head}: {lines[-1]}"
    return " ".join(lines[:3]) if lines else type(error).__name__


def config_diff(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted names of the fields whose values differ between two config dicts."""
    names = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            names += config_diff(a, b, f"{prefix}{key}.")
        elif a != b:
            names.append(f"{prefix}{key} ({a!r} -> {b!r})")
    return names


def resolved(config) -> dict:
    """The config as plain JSON data (tuples become lists)."""
    return json.loads(json.dumps(config.to_dict()))


def refuse_changed(workdir: str, data: dict, discard: str = "it") -> None:
    """Exits 2 with one line naming the fields (old -> new) where DIR/config.json differs
    from `data`; nothing where DIR holds no config.json."""
    path = os.path.join(workdir, "config.json")
    if not os.path.exists(path):
        return
    with open(path) as f:
        diff = config_diff(json.load(f), data)
    if diff:
        fail(
            f"{workdir} holds a run with a different config: {', '.join(diff)}; "
            f"pass --restart to discard {discard} and start over"
        )


def _report_json(results: dict, workdir: str) -> str:
    del workdir
    return json.dumps(results, indent=2, sort_keys=True)


class Job(NamedTuple):
    """A kind of job (`config.job`). `validate(config, workdir)` checks all its input
    before anything is written, ends bad input with `fail`, and returns what `run` needs;
    `run(config, workdir, checked)` does the job (resuming what it can) and returns its
    results, the contents of DIR/results.json; `clear(workdir)` removes a previous run's
    outputs (--restart); `report(results, workdir)` is what the command prints of them."""

    validate: Callable
    run: Callable[..., dict]
    clear: Callable[[str], None]
    report: Callable[[dict, str], str] = _report_json


def main(argv):
    """Every kind of job: its checks, then one config diff, finished-run and --restart rule."""
    del argv
    logging.set_verbosity(logging.WARNING)
    from sfagents import metrics

    config = _CONFIG.value
    workdir = _WORKDIR.value
    if not workdir:
        fail("--workdir is required: the run directory to create or resume")
    if _ONLY_JOB and config.job != _ONLY_JOB:
        fail(
            f"config.job={config.job!r} is invalid for sfagents-{_ONLY_JOB.replace('_', '-')}: "
            f"allowed {_ONLY_JOB!r} (sfagents-train runs every kind of job)"
        )
    job = JOBS.get(config.job)
    if job is None:
        fail(f"config.job={config.job!r} is invalid: allowed {', '.join(map(repr, JOBS))}")
    checked = job.validate(config, workdir)
    hold_lock(workdir)
    data = resolved(config)
    config_path = os.path.join(workdir, "config.json")
    if os.path.exists(config_path) and not _RESTART.value:
        refuse_changed(workdir, data)
        results_path = os.path.join(workdir, "results.json")
        if os.path.exists(results_path):  # finished: its results, nothing run again
            with open(results_path) as f:
                print(job.report(json.load(f), workdir))
            return 0
    if _RESTART.value:
        job.clear(workdir)
    os.makedirs(workdir, exist_ok=True)
    metrics.write_json(config_path, data)
    return run_job(job, config, workdir, checked)


_LOCKS = []  # the open lock files of this process's runs: held until it exits


def lock_path(workdir: str) -> str:
    """The lock file of a run directory: hidden beside it, so that --restart, which removes
    the directory, leaves the lock in place."""
    workdir = os.path.realpath(workdir)  # one lock for every path to the directory
    return os.path.join(os.path.dirname(workdir), f".{os.path.basename(workdir)}.lock")


def hold_lock(workdir: str) -> None:
    """Exits 2 with one line if another process holds the run directory; else holds it
    until this process exits (two launches on one directory would interleave its files)."""
    import fcntl

    path = lock_path(workdir)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        fail(f"{workdir} is in use by another run (it holds {path}); wait for it or stop it")
    _LOCKS.append(fd)


def run_job(job: Job, config, workdir: str, checked) -> int:
    """Runs a job; prints its results (0), or reports a stop by signal (128 + signum)."""
    from sfagents import train

    try:
        results = job.run(config, workdir, checked)
    except train.RunError as error:
        fail(str(error))
    except train.Stop as stop:
        print(f"stopped by signal {stop.signum}; rerun the same command to resume", file=sys.stderr)
        return 128 + stop.signum
    print(job.report(results, workdir))
    return 0


def _remove(workdir: str) -> None:
    if os.path.isdir(workdir):
        shutil.rmtree(workdir)


# -- train: one agent's training run -----------------------------------------------------------


def validate_train(config, workdir: str):
    del workdir
    from sfagents import agents, parallel
    from sfagents import config as config_lib
    from sfagents.trainer import check_seed_groups

    try:
        settings = config_lib.validate(config)
        mesh = parallel.seed_mesh(
            settings.num_seeds, settings.num_devices, settings.learner.data_parallel
        )
        check_seed_groups(settings.seed_groups, settings.num_seeds, parallel.seed_devices(mesh))
        agents.build(settings)  # e.g. omega loads its SF library here
    except (config_lib.ConfigError, ValueError) as error:
        fail(str(error))
    return settings


def run_train(config, workdir: str, settings) -> dict:
    del config
    from sfagents import train

    return train.run(settings, workdir, progress=_PROGRESS.value)


def clear_train(workdir: str) -> None:
    from sfagents import train

    train.clear(workdir)


# -- phi_learning, phi_features: the learned-features pipeline ---------------------------------


def validate_phi_learning(config, workdir: str) -> None:
    """sfagents/configs/phi_learning.py: three resumable stages."""
    from sfagents import config as config_lib
    from sfagents import phi_learning

    dim = config.phi_learning.dim
    if not _positive(dim):
        fail(f"config.phi_learning.dim={dim!r} is invalid: allowed an int >= 1")
    _validate_regression_tasks(config)
    if config.phi_learning.model:
        try:
            phi_learning.train_features(config, workdir)  # reads the model's dimension
        except ValueError as error:
            fail(str(error))
    try:
        for stage in phi_learning.stage_configs(config, workdir):
            if stage.agent == "sf":  # the regress_w stage needs files made by earlier stages
                config_lib.validate(stage)
    except config_lib.ConfigError as error:
        fail(str(error))


def run_phi_learning(config, workdir: str, checked) -> dict:
    del checked
    from sfagents import phi_learning

    return phi_learning.run(config, workdir, progress=_PROGRESS.value)


def validate_phi_features(config, workdir: str) -> None:
    """The phi_features config: the pipeline's first stage for several dimensions together."""
    del workdir
    dims = tuple(config.phi_learning.dims)
    if not dims or len(set(dims)) != len(dims) or not all(_positive(d) for d in dims):
        fail(f"config.phi_learning.dims={dims!r} is invalid: allowed distinct ints >= 1")
    _validate_regression_tasks(config)


def _validate_regression_tasks(config) -> None:
    """The environment, and stage 1's training and held-out tasks: vectors of its D."""
    from sfagents import config as config_lib
    from sfagents import envs

    try:
        env = config_lib.environment(config)[0]
        tasks = config.phi_learning.train_tasks
        if not isinstance(tasks, tuple | list) or not tasks:
            raise ValueError(
                f"config.phi_learning.train_tasks={tasks!r} is invalid: allowed a non-empty "
                f"tuple of task vectors of {env.num_features} numbers"
            )
        for w in tasks:
            if not envs.check_w(env, w, "config.phi_learning.train_tasks").any():
                raise ValueError(
                    f"config.phi_learning.train_tasks={tasks!r} is invalid: allowed nonzero "
                    "vectors (each is scaled to unit norm)"
                )
        envs.check_w(env, config.phi_learning.heldout_w, "config.phi_learning.heldout_w")
        extra = config.phi_learning.heldout_tasks
        if not isinstance(extra, tuple | list):
            raise ValueError(
                f"config.phi_learning.heldout_tasks={extra!r} is invalid: allowed a tuple of "
                f"task vectors of {env.num_features} numbers"
            )
        for w in extra:
            envs.check_w(env, w, "config.phi_learning.heldout_tasks")
    except ValueError as error:  # ConfigError too
        fail(str(error))


def run_phi_features(config, workdir: str, checked) -> dict:
    del checked
    from sfagents import phi_learning

    return phi_learning.run_features(config, workdir)


def _positive(n) -> bool:
    return isinstance(n, int) and not isinstance(n, bool) and n >= 1


# -- gpi_eval: saved SF libraries evaluated ----------------------------------------------------


def validate_gpi_eval(config, workdir: str) -> dict[str, str]:
    """sfagents/configs/gpi_eval.py: checks every library first; returns them by name."""
    del workdir
    from sfagents import envs, gpi_eval, library

    libraries = {}
    for entry in config.gpi_eval.libraries:
        name, sep, path = entry.partition("=")
        if not sep or not name or not path:
            fail(
                f"config.gpi_eval.libraries entry {entry!r} is invalid: allowed name=path "
                "or name=path+path+..."
            )
        libraries[name] = path
        try:
            gpi_eval.load_set(path)
        except library.LibraryError as error:
            fail(f"config.gpi_eval.libraries {name}: {error}")
    episodes = config.gpi_eval.num_episodes
    if not isinstance(episodes, int) or episodes < 1:
        fail(f"config.gpi_eval.num_episodes={episodes!r} is invalid: allowed an int >= 1")
    discount = config.gpi_eval.discount
    if isinstance(discount, bool) or not isinstance(discount, int | float) or not 0 < discount <= 1:
        fail(f"config.gpi_eval.discount={discount!r} is invalid: allowed a number in (0, 1]")
    bounds = config.gpi_eval.phi_bounds
    numbers = isinstance(bounds, tuple | list) and len(bounds) == 2
    numbers = numbers and all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in bounds
    )
    if not isinstance(config.gpi_eval.constrained, bool) or not (
        numbers and bounds[0] <= bounds[1]
    ):
        fail(
            f"config.gpi_eval.constrained={config.gpi_eval.constrained!r}, phi_bounds={bounds!r} "
            "are invalid: allowed a bool and (low, high) with low <= high, the box every "
            "feature lies in"
        )
    if config.gpi_eval.constrained:
        gamma = config.learner.discount
        for name, path in libraries.items():
            if name.endswith(" CGPI"):
                fail(
                    f"config.gpi_eval.libraries name {name!r} is invalid with "
                    "gpi_eval.constrained: ' CGPI' names each set's constrained evaluation"
                )
            trained = gpi_eval.discounts(gpi_eval.load_set(path)) - {gamma}
            if trained:
                fail(
                    f"config.learner.discount={gamma!r} is invalid for constrained GPI over "
                    f"{name}: its SFs were trained with discount {sorted(trained)}, which "
                    "the bounds' least values must use"
                )
    env = gpi_eval.load_set(next(iter(libraries.values()))).env
    for k, w in enumerate(config.gpi_eval.tasks):
        try:
            envs.check_w(env, w, f"config.gpi_eval.tasks[{k}]")
        except ValueError as error:
            fail(str(error))
    return libraries


def run_gpi_eval(config, workdir: str, libraries: dict[str, str]) -> dict:
    from sfagents import cgpi, gpi_eval

    c = config.gpi_eval
    constrained = None
    if c.constrained:
        low, high = c.phi_bounds
        constrained = cgpi.Settings(float(low), float(high), float(config.learner.discount))
    if not c.tasks:
        return gpi_eval.evaluate_sets(
            libraries, c.num_episodes, config.seed, workdir, c.figure, constrained
        )
    return gpi_eval.evaluate_tasks(
        libraries, c.tasks, c.num_episodes, config.seed, workdir, c.discount, constrained
    )


def report_gpi_eval(results: dict, workdir: str) -> str:
    """A line per set (w3, then the 19 tasks' means; or the tasks' mean and its fraction
    of the optimum) and where the results are."""
    lines = []
    for name, r in results["sets"].items():
        if "w3" in r:
            lines.append(
                f"{name}: w3 {r['w3']['mean']:.3f} +- {r['w3']['sem']:.3f} ({r['w3']['n_seeds']} "
                "seeds); 19 tasks " + " ".join(f"{m:.2f}" for m in r["task_means"])
            )
            continue
        line = f"{name}: mean over {len(r['tasks'])} tasks {r['mean']['mean']:.4f}"
        if "of_optimal" in r:
            line += f", {r['of_optimal']['mean']:.4f} +- {r['of_optimal']['sem']:.4f} of optimal"
        lines.append(line)
    return "\n".join([*lines, f"results: {os.path.join(workdir, 'results.json')}"])


# -- build_library: a policy library chosen by linear support ---------------------------------


def validate_build(config, workdir: str):
    del workdir
    from sfagents import config as config_lib
    from sfagents.library_building import builder

    try:
        return builder.validate(config)
    except config_lib.ConfigError as error:
        fail(str(error))


def run_build(config, workdir: str, checked) -> dict:
    from sfagents.library_building import builder

    return builder.run(config, workdir, checked, progress=_PROGRESS.value)


def report_build(results: dict, workdir: str) -> str:
    f = results["final"]
    line = (
        f"{results['method']}: {f['iteration'] + 1} policies, "
        f"{f['env_steps']['mean']:.0f} env steps per seed, EUM {f['eum']['mean']:.4f} "
        f"+- {f['eum']['sem']:.4f}, hypervolume {f['hypervolume']['mean']:.4g}"
    )
    if "of_optimal" in f:
        line += f", test tasks {f['of_optimal']['mean']:.4f} of optimal"
    return f"{line}\nresults: {os.path.join(workdir, 'results.json')}"


JOBS = {
    "train": Job(validate_train, run_train, clear_train),
    "gpi_eval": Job(validate_gpi_eval, run_gpi_eval, _remove, report_gpi_eval),
    "phi_learning": Job(validate_phi_learning, run_phi_learning, _remove),
    "phi_features": Job(validate_phi_features, run_phi_features, _remove),
    "build_library": Job(validate_build, run_build, _remove, report_build),
}


_ONLY_JOB = None  # the one kind of job a command runs (None: any)


def entry() -> None:
    """`sfagents-train`: any job (pyproject.toml's [project.scripts])."""
    app.run(main, flags_parser=parse_flags)


def gpi_eval_entry() -> None:
    """`sfagents-gpi-eval`: GPI evaluation jobs only, `--config=gpi_eval` by default."""
    global _ONLY_JOB
    _ONLY_JOB = "gpi_eval"
    if not any(a == "--config" or a.startswith("--config=") for a in sys.argv[1:]):
        sys.argv.insert(1, "--config=gpi_eval")
    entry()


if __name__ == "__main__":
    entry()
