"""A sweep: the product of `--sweep` axes over a config, batched, sharded, resumable.

  sfagents-sweep --config=dqn_w3:quick --workdir=DIR \\
      --sweep='learner.learning_rate=[1e-4,3e-4,1e-3]' --sweep='seed=range(10)'
  python -m launch.sweep ...   (the same, in a clone)

Each member (one value per axis) gets DIR/<member>/ with the files of a
`launch.main` run; members that differ only in the seed, the learning rate or
epsilon train together as one program over every device (see
`sfagents.sweep`); DIR/summary.{json,md,png} hold the final results. Rerunning
the command resumes; a finished sweep prints its summary. Bad axes, an
unknown field or a bad value: one line, exit 2, nothing written. A member
whose DIR/<member>/config.json differs is refused unless --restart. The sweep
holds the run-directory lock of DIR and of every DIR/<member>/ (process 0, which
writes): a second sweep, a --restart or a run on any of them beside it is
refused (exit 2) before it touches anything.

Across processes (and machines), run the same command in each with
`--coordinator_address=HOST:PORT --num_processes=N --process_id=I` (or the
environment variables of `sfagents.distributed`, or under SLURM). Process 0
writes every file; the directory must be shared. If a process dies, the
others stop within --peer_timeout seconds with exit status 3; rerun the
command in every process to resume from the last checkpoint.
"""

from __future__ import annotations

import os
import shutil
import sys

from absl import app, flags, logging

from sfagents.launch import main as launch_main  # its flags (--config, --workdir, ...) and set-up
from sfagents.launch.jobs import fail
from sfagents.launch.main import refuse_changed, resolved

_SWEEP = flags.DEFINE_multi_string("sweep", [], "An axis: field=[v1,v2,...] or field=range(a,b).")
_COORDINATOR = flags.DEFINE_string("coordinator_address", None, "host:port of process 0.")
_NUM_PROCESSES = flags.DEFINE_integer("num_processes", None, "Processes in the sweep.")
_PROCESS_ID = flags.DEFINE_integer("process_id", None, "This process's id, 0..N-1.")
_PEER_TIMEOUT = flags.DEFINE_float(
    "peer_timeout", 60.0, "Seconds without a peer's heartbeat before the others stop."
)


def main(argv):
    del argv
    logging.set_verbosity(logging.WARNING)
    from sfagents import agents, distributed, metrics, sweep, sweep_run
    from sfagents import config as config_lib

    workdir = launch_main._WORKDIR.value
    if not workdir:
        fail("--workdir is required: the sweep directory to create or resume")
    config = launch_main._CONFIG.value
    if config.job != "train":
        fail(f"config.job={config.job!r} is invalid for a sweep: allowed 'train'")
    if not _PEER_TIMEOUT.value > 0:
        fail(f"--peer_timeout={_PEER_TIMEOUT.value} is invalid: allowed a number > 0")
    try:
        cluster = distributed.resolve(_COORDINATOR.value, _NUM_PROCESSES.value, _PROCESS_ID.value)
        axes = sweep.parse_axes(_SWEEP.value)
        members = sweep.members(config, axes)
    except (sweep.SweepError, config_lib.ConfigError, distributed.DistributedError) as error:
        fail(str(error))
    for m in members:  # a sweep group's mesh spreads every member's seeds over every device
        if m.settings.learner.data_parallel != 1:
            fail(
                f"config.learner.data_parallel={m.settings.learner.data_parallel!r} is "
                f"invalid for a sweep (member {m.name}): allowed 1"
            )
    writer = cluster is None or cluster.process_id == 0
    if writer:  # the sweep's directory and every member's, as `launch.main` holds a run's
        for path in [workdir, *(os.path.join(workdir, m.name) for m in members)]:
            launch_main.hold_lock(path)
    watchdog = distributed.initialize(cluster, _PEER_TIMEOUT.value) if cluster else None
    try:
        for group in sweep.groups(members):  # e.g. omega loads its SF library here
            agents.build(group.members[0].settings)
    except ValueError as error:
        fail(str(error))
    if not launch_main._RESTART.value:
        for m in members:
            refuse_changed(os.path.join(workdir, m.name), resolved(m.config), "the sweep")
    if launch_main._RESTART.value and writer:
        clear(workdir, members)
    if watchdog:  # nobody reads the directory before process 0 has cleared and written it
        distributed.barrier("prepared", _PEER_TIMEOUT.value)
    if writer:
        for m in members:
            metrics.write_json(os.path.join(workdir, m.name, "config.json"), resolved(m.config))
    # Finished members are not run again; the rest group as they did before a stop, so
    # each group finds its own checkpoint.
    groups = sweep.groups([m for m in members if not sweep_run.finished(workdir, m)])
    try:
        code = run(workdir, members, groups, writer)
    except Exception as error:  # noqa: BLE001 - a collective with a dead peer, at worst
        if watchdog is None:
            raise
        distributed.lost(
            f"process {cluster.process_id}: {type(error).__name__}: "
            f"{launch_main._one_line(error)}; a peer process may have died. Rerun the same "
            "command on every process to resume from the last checkpoint"
        )
    if watchdog:
        distributed.barrier("done", _PEER_TIMEOUT.value)
        watchdog.stop()
    return code


def clear(workdir: str, members) -> None:
    """Removes the sweep's checkpoints and its members' outputs (for --restart)."""
    from sfagents import sweep_run, train

    shutil.rmtree(os.path.join(workdir, sweep_run.GROUPS), ignore_errors=True)
    for m in members:
        train.clear(os.path.join(workdir, m.name))


def run(workdir: str, members, groups, writer: bool) -> int:
    """Trains the groups in turn, then writes and prints the summary."""
    from sfagents import sweep_run, train

    for number, group in enumerate(groups):
        if writer:
            print(
                f"group {number + 1}/{len(groups)} ({group.id}): {len(group.members)} members",
                file=sys.stderr,
            )
        try:
            with launch_main.raising_signals():
                sweep_run.run_group(workdir, group, progress=launch_main._PROGRESS.value and writer)
        except train.RunError as error:
            fail(str(error))
        except BaseException as error:  # noqa: BLE001 - a signal, perhaps wrapped by a library
            signum = launch_main.signal_of(error)
            if signum is None:
                raise
            return launch_main._stopped(signum)
    if writer:
        rows = sweep_run.summarize(workdir, members)
        print(sweep_run.table_markdown(rows), end="")
        print(f"summary: {os.path.join(workdir, 'summary.md')}")
    return 0


def entry() -> None:
    """The installed command (pyproject.toml's [project.scripts])."""
    launch_main.stop_at_start()
    app.run(main, flags_parser=launch_main.parse_flags)


if __name__ == "__main__":
    entry()
