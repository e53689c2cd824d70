"""One job from a config file: `config.job` is train, gpi_eval, phi_learning, phi_features
or build_library.

  sfagents-train --config=dqn_w3[:quick] --workdir=DIR [--config.a.b=value ...]
  python -m launch.main ...    (the same, in a clone)

--config names a shipped config (sfagents/configs/) by name, or any config file by path.

Every kind of job (`jobs.JOBS`) follows the same rules. Running the same command on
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

import contextlib
import json
import os
import signal
import sys

from absl import app, flags, logging
from ml_collections import config_flags

from sfagents import configs, runtime
from sfagents.launch import quiet, stop_at_start
from sfagents.launch.jobs import JOBS, Job, fail

_CONFIG = config_flags.DEFINE_config_file("config", None, "Experiment config file[:arg].")
_WORKDIR = flags.DEFINE_string("workdir", None, "Run directory (created; resumed if it exists).")
_RESTART = flags.DEFINE_bool("restart", False, "Discard DIR's previous run and start over.")
flags.DEFINE_integer(
    "cpu_devices", None, "CPU devices for JAX (default: one per core).", lower_bound=1
)
_PROGRESS = flags.DEFINE_bool("progress", True, "Show a progress bar.")


quiet.install()  # orbax's leftovers beside a failed checkpoint's one line


def parse_flags(argv: list[str]) -> list[str]:
    """absl parsing, with every flag or config error reduced to one line and exit 2."""
    argv, env_flags = _env_flags(argv)
    # config_flags reads its overrides from sys.argv itself
    sys.argv[:] = [a for a in sys.argv if a not in env_flags]
    given = {limit for limit in _LIMITS if any(a.startswith(limit) for a in argv)}
    try:
        rest = flags.FLAGS(_config_by_name(argv))
        if _CONFIG.value is None:
            fail("--config is required: an experiment file, e.g. --config=dqn_w3:quick")
        _CONFIG.value.to_dict()  # loads the file and applies --config.* overrides
        _apply_env_flags(_CONFIG.value, env_flags, given)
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


_ENV_NAME, _ENV_KWARG = "--config.env.name=", "--config.env.kwargs."
_LIMITS = ("--config.env.episode_length", "--config.train.eval_episode_length")


def _env_flags(argv: list[str]) -> tuple[list[str], list[str]]:
    """argv without `--config.env.name=` and `--config.env.kwargs.<name>=` (in the order
    given), which `_apply_env_flags` applies once the config is loaded: the keyword
    arguments are the environment's own, not fields the config file declares."""
    rest, env = [], []
    for arg in argv:
        kwarg = arg.startswith(_ENV_KWARG) and "=" in arg
        (env if arg.startswith(_ENV_NAME) or kwarg else rest).append(arg)
    return rest, env


def _apply_env_flags(config, env_flags: list[str], given: set) -> None:
    """A new `env.name` starts `env.kwargs` empty and the time limits at 0 (the environment's
    own arguments and time limit; a limit in `given`, set on the command line, stays); each
    `--config.env.kwargs.<name>=value` then sets one of its factory's keyword arguments
    (a Python literal, else the text), refused in one line if the factory has no such
    argument."""
    import ast
    import inspect

    import ml_collections

    from sfagents import envs

    for arg in env_flags:
        if arg.startswith(_ENV_NAME):  # another environment: its own arguments and limits
            config.env.name = arg.removeprefix(_ENV_NAME)
            with config.unlocked():
                config.env.kwargs = ml_collections.ConfigDict()
            if _LIMITS[0] not in given:
                config.env.episode_length = 0
            if _LIMITS[1] not in given:
                config.train.eval_episode_length = 0
    kwargs = [a for a in env_flags if a.startswith(_ENV_KWARG)]
    if not kwargs:
        return
    try:
        factory = envs.resolve(config.env.name, "config.env.name")
    except ValueError as error:
        fail(str(error))
    try:
        parameters = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # no signature to read: the factory decides
        parameters = None
    if parameters is not None and any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
        parameters = None  # **kwargs: the factory decides
    names = [n for n, p in (parameters or {}).items() if p.kind is not p.VAR_POSITIONAL]
    for arg in kwargs:
        key, text = arg.removeprefix(_ENV_KWARG).split("=", 1)
        if parameters is not None and key not in names:
            fail(
                f"{arg}: {key!r} is not an argument of env.name={config.env.name!r}: "
                f"allowed {', '.join(names) or 'none'}"
            )
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        with config.unlocked():
            config.env.kwargs[key] = value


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


class _Signalled(Exception):
    def __init__(self, signum: int):
        super().__init__(f"signal {signum}")
        self.signum = signum


def _raise_signalled(signum, _frame):
    raise _Signalled(signum)


@contextlib.contextmanager
def raising_signals():
    """While a job runs, SIGINT and SIGTERM raise (KeyboardInterrupt, `_Signalled`), to be
    caught by `signal_of`; outside, the launcher's start-up handlers end the process at
    once (`stop_at_start`). Jobs that write as they go defer signals to safe points
    themselves (`train.deferred_signals`)."""
    handlers = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: _raise_signalled}
    previous = {}
    for sig, handler in handlers.items():
        if signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def signal_of(error: BaseException) -> int | None:
    """The signal that `error` comes from, looking through the exceptions it was raised
    from or during (a library may wrap the one a handler raised); None if none."""
    from sfagents import train

    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, KeyboardInterrupt):
            return int(signal.SIGINT)
        if isinstance(error, _Signalled | train.Stop):
            return error.signum
        error = error.__cause__ or error.__context__
    return None


def _stopped(signum: int) -> int:
    print(f"stopped by signal {signum}; rerun the same command to resume", file=sys.stderr)
    return 128 + signum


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


def check_workdir(workdir: str) -> None:
    """Exits 2 with one line if `workdir` cannot be a run directory: it is a file, it lies
    under a file, or the directory it would be made in cannot be written (permission, a
    read-only filesystem). Nothing is created."""
    if os.path.exists(workdir) and not os.path.isdir(workdir):
        fail(f"--workdir={workdir} is a file: allowed a directory (new, or a run's)")
    here = os.path.abspath(workdir)
    while not os.path.exists(here):
        here = os.path.dirname(here)
    if not os.path.isdir(here):
        fail(f"--workdir={workdir} lies under {here}, which is a file: allowed a directory")
    if not os.access(here, os.W_OK | os.X_OK):
        fail(
            f"--workdir={workdir}: {here} cannot be written (permission denied or a "
            "read-only filesystem)"
        )


def hold_lock(workdir: str) -> None:
    """Exits 2 with one line if another process holds the run directory (or it cannot be
    one, `check_workdir`); else holds it until this process exits (two launches on one
    directory would interleave its files)."""
    import fcntl

    check_workdir(workdir)
    path = lock_path(workdir)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    except OSError as error:
        fail(f"--workdir={workdir}: {error.strerror} ({path})")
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
        with raising_signals():
            results = job.run(config, workdir, checked, _PROGRESS.value)
    except train.RunError as error:
        fail(str(error))
    except OSError as error:  # a full disk, a directory made read-only under the run
        where = f" ({error.filename})" if error.filename else ""
        print(
            f"error: {workdir}: {error.strerror or error}{where}; what was written before "
            "is kept: mend it and rerun the same command to resume",
            file=sys.stderr,
        )
        return 1
    except BaseException as error:  # noqa: BLE001 - a signal, perhaps wrapped by a library
        signum = signal_of(error)
        if signum is None:
            raise
        return _stopped(signum)
    print(job.report(results, workdir))
    return 0


_ONLY_JOB = None  # the one kind of job a command runs (None: any)


def entry() -> None:
    """`sfagents-train`: any job (pyproject.toml's [project.scripts])."""
    stop_at_start()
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
