"""Host-side results: statistics over seeds, JSONL metric rows, atomic JSON files, and
the optional TensorBoard copy of the rows."""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Sequence

import numpy as np

from sfagents import atomic


def mean_sem(values: Sequence[float]) -> dict:
    """Mean and standard error of the mean over seeds (sem 0 for one seed)."""
    x = np.asarray(values, np.float64)
    sem = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else 0.0
    return {"mean": float(x.mean()), "sem": sem, "n_seeds": int(x.size)}


def write_json(path: str, obj) -> None:
    """Writes JSON atomically."""
    with atomic.replace(path, ".json.tmp") as tmp, open(tmp, "w") as f:
        json.dump(obj, f, indent=2, sort_keys=True)
        f.write("\n")


def read_rows(path: str) -> list[dict]:
    """The complete rows of a JSONL file (a torn last line from a crash is dropped)."""
    if not os.path.exists(path):
        return []
    rows = []
    with open(path) as f:
        for line in f:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return rows


def write_rows(path: str, rows: Sequence[dict]) -> None:
    """Replaces a JSONL file atomically with `rows`."""
    with atomic.replace(path, ".jsonl.tmp") as tmp, open(tmp, "w") as f:
        for row in rows:
            f.write(json.dumps(row, sort_keys=True) + "\n")


def append_row(path: str, row: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(row, sort_keys=True) + "\n")


TENSORBOARD_DIR = "tensorboard"


class TensorBoard:
    """TensorBoard event files of a run's metric rows, in `workdir`/tensorboard
    (`train.tensorboard`; tensorboardX, the `sfagents[tensorboard]` extra).

    Each row is written at step `transitions` (per seed): a per-seed value [S, ...] as
    `<name>/seed_<s>` and its mean over the seeds as `<name>/mean` (trailing axes add
    `/<i>`), a shared scalar (`episodes`, `elapsed_s`) as `<name>`. The writer starts
    from `rows`, the rows metrics.jsonl holds, in place of any earlier files: after a
    resume the events are those rows, not the ones written past the checkpoint.
    """

    def __init__(self, workdir: str, rows: Sequence[dict]):
        from tensorboardX import SummaryWriter  # config.validate checked it is there

        logdir = os.path.join(workdir, TENSORBOARD_DIR)
        if os.path.isdir(logdir):
            shutil.rmtree(logdir)
        self._writer = SummaryWriter(logdir)
        for row in rows:
            self.write(row)

    def write(self, row: dict) -> None:
        step = int(row["transitions"])
        for name, value in sorted(row.items()):
            if name != "transitions":
                for tag, x in scalars(name, value):
                    self._writer.add_scalar(tag, x, step)
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()


def scalars(name: str, value) -> list[tuple[str, float]]:
    """(tag, number) pairs of one metric: a scalar is `name`; an array [S, ...] over seeds
    is `name/seed_<s>[/<i>...]` per seed and `name/mean[/<i>...]` over them."""
    x = np.asarray(value, np.float64)
    if x.ndim == 0:
        return [(name, float(x))]
    out = []
    for index in np.ndindex(*x.shape[1:]):
        suffix = "".join(f"/{i}" for i in index)
        column = x[(slice(None), *index)]
        out += [(f"{name}/seed_{s}{suffix}", float(v)) for s, v in enumerate(column)]
        out.append((f"{name}/mean{suffix}", float(column.mean())))
    return out
