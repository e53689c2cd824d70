"""One training run from a config file.

  python -m launch.main --config=configs/dqn_w3.py[:quick] --workdir=DIR [--config.a.b=value ...]

Running the same command on an existing DIR resumes from its latest
checkpoint; on a finished DIR it prints the results and exits 0. A config that
differs from DIR/config.json is refused (naming the fields) unless --restart
is given, which starts over. Bad input (an unknown field, a wrong type, an
out-of-range value) exits with status 2 and one line, and writes nothing.

JAX gets as many CPU devices as this machine has cores (so seeds shard over
them) unless XLA_FLAGS already sets a device count or --cpu_devices says
otherwise. Compiled programs are cached in ~/.cache/sfagents/jax
(JAX_COMPILATION_CACHE_DIR overrides it; set it empty to turn the cache off).
"""

from __future__ import annotations

import functools
import json
import os
import sys

from absl import app, flags, logging
from ml_collections import config_flags

from sfagents import runtime


def _cpu_devices(argv: list[str]) -> int:
    """--cpu_devices=N, else one device per core. Read before absl parses the flags: JAX
    fixes its device count when it starts, and the runtime must be on before then."""
    count = os.cpu_count() or 1
    for arg in argv:
        if arg.startswith("--cpu_devices="):
            value = arg.split("=", 1)[1]
            if value.isdigit() and int(value) >= 1:  # else absl reports it, in one line
                count = int(value)
    return count


runtime.enable(cpu_devices=_cpu_devices(sys.argv))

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
        rest = flags.FLAGS(argv)
        if _CONFIG.value is None:
            fail("--config is required: an experiment file, e.g. --config=configs/dqn_w3.py:quick")
        _CONFIG.value.to_dict()  # loads the file and applies --config.* overrides
    except SystemExit:
        raise
    except (KeyError, AttributeError) as error:  # an override of a field that does not exist
        fail(_unknown_field(argv, error))
    except Exception as error:  # noqa: BLE001 - flags, config files and overrides all land here
        fail(_one_line(error))
    return rest


def _unknown_field(argv: list[str], error: BaseException) -> str:
    name = str(error).strip("'\"").split('"')[0].split("'")[0]
    for arg in argv:
        if arg.startswith("--config.") and name in arg.split("=", 1)[0]:
            field = arg.split("=", 1)[0][2:]
            return f"{field} is not a field of the config (from {arg}); fields: configs/base.py"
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


def main(argv):
    del argv
    logging.set_verbosity(logging.WARNING)
    from sfagents import config as config_lib
    from sfagents import metrics, parallel, train

    config = _CONFIG.value
    workdir = _WORKDIR.value
    if not workdir:
        fail("--workdir is required: the run directory to create or resume")
    if config.job == "gpi_eval":
        return run_gpi_eval(config, workdir)
    if config.job in ("phi_learning", "phi_features"):
        return run_phi_learning(config, workdir)
    if config.job != "train":
        fail(
            f"config.job={config.job!r} is invalid: allowed 'train', 'gpi_eval', "
            "'phi_learning', 'phi_features'"
        )
    try:
        settings = config_lib.validate(config, tuple(train.AGENTS))
        mesh = parallel.seed_mesh(settings.num_seeds, settings.num_devices)
        train.check_seed_groups(settings.seed_groups, settings.num_seeds, mesh.size)
        train.AGENTS[settings.agent](settings)  # e.g. omega loads its SF library here
    except (config_lib.ConfigError, ValueError) as error:
        fail(str(error))
    data = resolved(config)
    config_path = os.path.join(workdir, "config.json")
    if os.path.exists(config_path) and not _RESTART.value:
        with open(config_path) as f:
            old = json.load(f)
        diff = config_diff(old, data)
        if diff:
            fail(
                f"{workdir} holds a run with a different config: {', '.join(diff)}; "
                "pass --restart to discard it and start over"
            )
        results_path = os.path.join(workdir, "results.json")
        if os.path.exists(results_path):
            with open(results_path) as f:
                print(f.read().strip())
            return 0
    if _RESTART.value:
        train.clear(workdir)
    os.makedirs(workdir, exist_ok=True)
    metrics.write_json(config_path, data)
    return run_job(lambda: train.run(settings, workdir, progress=_PROGRESS.value))


def run_job(job) -> int:
    """Runs a training job; prints its results (0), or reports a stop by signal (128 + signum)."""
    from sfagents import train

    try:
        results = job()
    except train.RunError as error:
        fail(str(error))
    except train.Stop as stop:
        print(f"stopped by signal {stop.signum}; rerun the same command to resume", file=sys.stderr)
        return 128 + stop.signum
    print(json.dumps(results, indent=2, sort_keys=True))
    return 0


def run_phi_learning(config, workdir: str) -> int:
    """The learned-features pipeline (configs/phi_learning.py): three resumable stages; or
    its first stage for several dimensions together (configs/phi_features.py)."""
    from sfagents import config as config_lib
    from sfagents import metrics, phi_learning, train

    if config.job == "phi_features":
        dims = tuple(config.phi_learning.dims)
        if not dims or len(set(dims)) != len(dims) or not all(_positive(d) for d in dims):
            fail(f"config.phi_learning.dims={dims!r} is invalid: allowed distinct ints >= 1")
        run = phi_learning.run_features
    else:
        dim = config.phi_learning.dim
        if not _positive(dim):
            fail(f"config.phi_learning.dim={dim!r} is invalid: allowed an int >= 1")
        if config.phi_learning.model:
            try:
                phi_learning.train_features(config, workdir)  # reads the model's dimension
            except ValueError as error:
                fail(str(error))
        try:
            for stage in phi_learning.stage_configs(config, workdir):
                if stage.agent == "sf":  # the regress_w stage needs files made by earlier stages
                    config_lib.validate(stage, tuple(train.AGENTS))
        except config_lib.ConfigError as error:
            fail(str(error))
        run = functools.partial(phi_learning.run, progress=_PROGRESS.value)
    config_path = os.path.join(workdir, "config.json")
    data = resolved(config)
    if os.path.exists(config_path) and not _RESTART.value:
        with open(config_path) as f:
            diff = config_diff(json.load(f), data)
        if diff:
            fail(
                f"{workdir} holds a run with a different config: {', '.join(diff)}; "
                "pass --restart to discard it and start over"
            )
    if _RESTART.value and os.path.isdir(workdir):
        import shutil

        shutil.rmtree(workdir)
    os.makedirs(workdir, exist_ok=True)
    metrics.write_json(config_path, data)
    return run_job(lambda: run(config, workdir))


def _positive(n) -> bool:
    return isinstance(n, int) and not isinstance(n, bool) and n >= 1


def run_gpi_eval(config, workdir: str) -> int:
    """Evaluates saved SF libraries (configs/gpi_eval.py); checks every library first."""
    from sfagents import gpi_eval, library, metrics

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
    os.makedirs(workdir, exist_ok=True)
    metrics.write_json(os.path.join(workdir, "config.json"), resolved(config))
    results = gpi_eval.evaluate_sets(
        libraries, episodes, config.seed, workdir, config.gpi_eval.figure
    )
    for name, r in results["sets"].items():
        w3 = r["w3"]
        print(
            f"{name}: w3 {w3['mean']:.3f} +- {w3['sem']:.3f} ({w3['n_seeds']} seeds); "
            f"19 tasks " + " ".join(f"{m:.2f}" for m in r["task_means"])
        )
    print(f"results: {os.path.join(workdir, 'results.json')}")
    return 0


if __name__ == "__main__":
    app.run(main, flags_parser=parse_flags)
