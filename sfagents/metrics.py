"""Host-side results: statistics over seeds, JSONL metric rows, atomic JSON files."""

from __future__ import annotations

import json
import math
import os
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
