"""The run loop around a `Trainer`'s chunks (`sfagents.trainer`).

It logs a metric row per chunk, checkpoints every `checkpoint_every_evals` chunks,
resumes from the latest checkpoint, stops cleanly on SIGINT or SIGTERM, and ends with the
final evaluation and results.json. A chunk is a pure function of the state, so a resumed
run repeats an uninterrupted one exactly.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np
import tqdm

from sfagents import agents, checkpointing, metrics, parallel
from sfagents.config import Settings
from sfagents.envs.base import is_host
from sfagents.trainer import Trainer, TrainState

# -- the run -------------------------------------------------------------------------------


class RunError(Exception):
    """A run directory whose files disagree with each other (reported in one line)."""


class Stop(Exception):
    """Raised after a checkpoint when SIGINT or SIGTERM asked the run to stop."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by signal {signum}")
        self.signum = signum


@contextlib.contextmanager
def deferred_signals():
    """SIGINT and SIGTERM only recorded while inside: yields the list they are appended to,
    which the caller checks where stopping loses nothing (the old handlers come back on
    exit)."""
    stop: list[int] = []
    handlers = {sig: signal.signal(sig, lambda n, _f: stop.append(n)) for sig in _STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


class Output(NamedTuple):
    """A run directory fed by a contiguous block of a trainer's slots.

    Attributes:
      settings: the run's own settings (its seed and num_seeds among them).
      workdir: its directory (the launchers write its `config.json` there first).
      start: its first slot in the trainer.
    """

    settings: Settings
    workdir: str
    start: int = 0

    @property
    def slots(self) -> slice:
        return slice(self.start, self.start + self.settings.num_seeds)


def run(settings: Settings, workdir: str, progress: bool = True) -> dict:
    """Trains (or resumes) the run in `workdir` to the end; returns and writes results.json.

    The launcher writes the run's `config.json` into `workdir` first; nothing here reads it.
    """
    checkpoints = os.path.join(workdir, "checkpoints")
    return run_outputs(Trainer(settings), [Output(settings, workdir)], checkpoints, progress)[0]


def run_outputs(
    trainer: Trainer, outputs: list[Output], checkpoint_dir: str, progress: bool = True
) -> list[dict]:
    """Trains (or resumes) every slot of `trainer` to the end, writing each output's rows,
    results.json and exports; returns the outputs' results.

    One checkpoint in `checkpoint_dir` holds every slot. When the trainer's mesh spans
    processes, every process runs this (checkpoints are collective) and process 0 alone
    writes the outputs' files, from rows gathered to it.
    """
    s = trainer.settings
    start = time.time()
    writer = jax.process_index() == 0
    ckpt = checkpointing.Checkpointer(checkpoint_dir, keep=s.checkpoint_keep)
    trainer.precompile(_export_programs(outputs))
    state = trainer.init()
    restored = ckpt.restore_latest(state)
    if restored is not None:
        state = _fresh_host_episodes(s, restored[1], state)
    done_evals = int(state.num_evals)
    # Every output's rows are cut back to the checkpoint; the clock resumes from the first's.
    elapsed = [_resume_rows(out.workdir, done_evals, writer) for out in outputs]
    elapsed0 = elapsed[0]
    boards = _tensorboards(outputs) if writer else {}

    with deferred_signals() as stop:
        bar = tqdm.tqdm(
            total=s.total_transitions * trainer.num_slots,
            initial=done_evals * s.transitions_per_eval * trainer.num_slots,
            unit="tr",
            unit_scale=True,
            disable=not (progress and writer),
            desc="transitions (all seeds)",
        )
        try:
            for evals in range(done_evals + 1, s.num_evals + 1):
                state, row = trainer.chunk(state)
                row = parallel.to_host(row)
                shared = {
                    "transitions": evals * s.transitions_per_eval,
                    "episodes": evals * s.eval_every_episodes,
                    "elapsed_s": elapsed0 + time.time() - start,
                }
                for i, out in enumerate(outputs if writer else ()):
                    own = {**{k: v[out.slots].tolist() for k, v in row.items()}, **shared}
                    metrics.append_row(os.path.join(out.workdir, "metrics.jsonl"), own)
                    if i in boards:
                        boards[i].write(own)
                bar.set_postfix_str(f"eval return {np.mean(row['eval_return']):.3g}", refresh=False)
                bar.update(s.transitions_per_eval * trainer.num_slots)
                stopping = parallel.any_process(bool(stop))  # processes stop at the same chunk
                if evals % s.checkpoint_every_evals == 0 or evals == s.num_evals or stopping:
                    ckpt.save(evals, state)
                if stopping:
                    raise Stop(stop[0] if stop else int(signal.SIGTERM))
        finally:
            bar.close()
            for board in boards.values():
                board.close()
            ckpt.close()
    final_returns = (  # per slot
        trainer.final_evaluation(state).mean(axis=-1) if s.final_eval_episodes > 0 else None
    )
    params = parallel.to_host(state.seeds.learner.params) if _exports(outputs) else None
    all_results = []
    for out in outputs:
        results = _results(out, None if final_returns is None else final_returns[out.slots])
        export = getattr(_module(out.settings), "export", None)
        if writer and export is not None:
            export(out.settings, jax.tree.map(lambda x, o=out: x[o.slots], params), out.workdir)
        if writer:
            metrics.write_json(os.path.join(out.workdir, "results.json"), results)
        all_results.append(results)
    return all_results


def _resume_rows(workdir: str, done_evals: int, writer: bool) -> float:
    """Cuts `workdir`'s metric rows back to the checkpoint's; returns the last row's
    elapsed_s (0 at the start). Rows beyond the checkpoint were written after it."""
    rows_path = os.path.join(workdir, "metrics.jsonl")
    rows = metrics.read_rows(rows_path)[:done_evals]
    if len(rows) != done_evals:
        raise RunError(
            f"{rows_path} holds {len(rows)} complete rows but the checkpoint is at evaluation "
            f"{done_evals}; delete the run directory or pass --restart"
        )
    if writer:
        metrics.write_rows(rows_path, rows)
    return rows[-1]["elapsed_s"] if rows else 0.0


def _tensorboards(outputs: list[Output]) -> dict[int, metrics.TensorBoard]:
    """The outputs' TensorBoard writers (`train.tensorboard`), by output, each holding the
    rows metrics.jsonl holds (cut back to the checkpoint on a resume)."""
    return {
        i: metrics.TensorBoard(
            out.workdir, metrics.read_rows(os.path.join(out.workdir, "metrics.jsonl"))
        )
        for i, out in enumerate(outputs)
        if out.settings.tensorboard
    }


def _module(s: Settings):
    return agents.REGISTRY[s.agent]


def _exports(outputs: list[Output]) -> bool:
    return any(hasattr(_module(out.settings), "export") for out in outputs)


def _fresh_host_episodes(s: Settings, restored: TrainState, fresh: TrainState) -> TrainState:
    """The restored state; for a bridged environment (`envs/host.py`), whose episodes are
    host state that no checkpoint holds, with the fresh state's new episodes in place of
    the actor's (the resumed run then differs from an uninterrupted one; docs/environments.md)."""
    if not is_host(s.env):
        return restored
    actor = restored.seeds.actor._replace(env=fresh.seeds.actor.env)
    return restored._replace(seeds=restored.seeds._replace(actor=actor))


def _export_programs(outputs: list[Output]) -> list[tuple[Callable, tuple]]:
    """Each output's agent's `export_programs` (module `sfagents.agents`)."""
    return [
        program
        for out in outputs
        for program in getattr(_module(out.settings), "export_programs", lambda _: [])(out.settings)
    ]


def _results(out: Output, final_returns: np.ndarray | None) -> dict:
    """results.json of one output from its metric rows and its final returns [num_seeds]
    (None without a final evaluation: `final_eval` is then null)."""
    s = out.settings
    final = metrics.read_rows(os.path.join(out.workdir, "metrics.jsonl"))[-1]
    return {
        "final_eval": None
        if final_returns is None
        else {
            **metrics.mean_sem(final_returns),
            "per_seed": final_returns.tolist(),
            "episodes_per_seed": s.final_eval_episodes,
        },
        "final_eval_return": final["eval_return"],
        "final_eval_return_ema": final["eval_return_ema"],
        "final": metrics.mean_sem(final["eval_return"]),
        "transitions": final["transitions"],
        "episodes": final["episodes"],
        "num_seeds": s.num_seeds,
        "wall_s": final["elapsed_s"],
    }


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def clear(workdir: str) -> None:
    """Removes a run's outputs (for an explicit restart)."""
    for name in (
        "checkpoints",
        "metrics.jsonl",
        metrics.TENSORBOARD_DIR,
        "results.json",
        "config.json",
    ):
        path = os.path.join(workdir, name)
        if os.path.isdir(path):
            shutil.rmtree(path)
        elif os.path.exists(path):
            os.unlink(path)
