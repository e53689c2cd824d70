"""Full-state checkpoints with orbax: save, restore the latest good one, keep the last few.

A state is flattened to a dict of its leaves (`leaf_00000`, ...) before saving,
with PRNG keys stored as raw key data; restoring unflattens into the structure
of a freshly initialised state, so NamedTuples and empty nodes round-trip
exactly. A latest checkpoint that fails to restore (half-written, corrupt) is
skipped with a warning in favour of the one before it.
"""

from __future__ import annotations

import logging
import os

import jax
import numpy as np
import orbax.checkpoint as ocp

from sfagents.types import PyTree


def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def to_saveable(state: PyTree) -> dict:
    leaves = jax.tree.leaves(state)
    return {
        f"leaf_{i:05d}": jax.random.key_data(x) if _is_key(x) else x for i, x in enumerate(leaves)
    }


def from_saveable(saved: dict, like: PyTree) -> PyTree:
    leaves, treedef = jax.tree.flatten(like)
    restored = []
    for i, ref in enumerate(leaves):
        x = saved[f"leaf_{i:05d}"]
        if _is_key(ref):
            x = jax.random.wrap_key_data(x, impl=jax.random.key_impl(ref))
        restored.append(x)
    return jax.tree.unflatten(treedef, restored)


def _abstract(like: PyTree) -> dict:
    def spec(x):
        if _is_key(x):
            x = jax.random.key_data(x)
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding)

    return {k: spec(v) for k, v in to_saveable(like).items()} if like is not None else None


class Checkpointer:
    """Orbax `CheckpointManager` over `directory`, keeping the last `keep` steps."""

    def __init__(self, directory: str, keep: int = 3):
        self.directory = os.path.abspath(directory)
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True)
        self._manager = ocp.CheckpointManager(self.directory, options=options)

    def save(self, step: int, state: PyTree) -> None:
        """Saves `state` under `step` and waits until it is on disk.

        A step already on disk is replaced: after a fall-back from a corrupt
        newest checkpoint, training reaches that step again and rewrites it.
        """
        if step in self.steps():
            self._manager.delete(step)
        self._manager.save(step, args=ocp.args.StandardSave(to_saveable(state)), force=True)
        self._manager.wait_until_finished()

    def steps(self) -> list[int]:
        self._manager.reload()
        return sorted(self._manager.all_steps())

    def restore_latest(self, like: PyTree) -> tuple[int, PyTree] | None:
        """The newest checkpoint that restores, shaped and sharded like `like`; None if none."""
        target = _abstract(like)
        for step in reversed(self.steps()):
            try:
                saved = self._manager.restore(step, args=ocp.args.StandardRestore(target))
                state = from_saveable(saved, like)
                _check_shapes(state, like)
                return step, state
            except Exception as error:  # noqa: BLE001 - any failure means "try the previous one"
                logging.warning(
                    "checkpoint %d in %s does not restore (%s: %s); trying the previous one",
                    step,
                    self.directory,
                    type(error).__name__,
                    str(error).splitlines()[0] if str(error) else "",
                )
        return None

    def close(self) -> None:
        self._manager.close()


def _check_shapes(state: PyTree, like: PyTree) -> None:
    for x, ref in zip(jax.tree.leaves(state), jax.tree.leaves(like), strict=True):
        if np.shape(x) != np.shape(ref):
            raise ValueError(f"leaf of shape {np.shape(x)} where {np.shape(ref)} was expected")
