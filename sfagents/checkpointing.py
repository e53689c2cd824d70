"""Full-state checkpoints with orbax: save, restore the latest good one, keep the last few.

A state is saved as a nested dict of its leaves under the names of its tree
(`seeds/learner/params/torso/Dense_0/kernel`, `seeds/learner/opt_state/0/mu/...`), with
PRNG keys stored as raw key data, through orbax's standard handler, so any orbax or
TensorStore reader shows what each array is. Restoring reads the arrays back by name into
the structure of a freshly initialised state, so NamedTuples and empty nodes round-trip
exactly. A checkpoint of the format before names (its arrays `leaf_00000`,
`leaf_00001`, ... in the state's leaf order) restores too, by that order; the next save
writes names. A latest checkpoint that fails to restore (half-written, corrupt) is
skipped with a warning in favour of the one before it.
"""

from __future__ import annotations

import logging
import os
import re

import jax
import numpy as np
import orbax.checkpoint as ocp

from sfagents.types import PyTree

_OLD_PREFIX = "leaf_"  # the format before names: leaf_00000, leaf_00001, ...


def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _name(entry) -> str:
    """One step of a tree path as a name: a dict key, an attribute or a sequence index."""
    for field in ("key", "name", "idx"):
        if hasattr(entry, field):
            return str(getattr(entry, field))
    return str(entry)


def _named_leaves(tree: PyTree) -> list[tuple[tuple[str, ...], object]]:
    return [
        (tuple(_name(e) for e in path) or ("value",), x)
        for path, x in jax.tree_util.tree_flatten_with_path(tree)[0]
    ]


def to_saveable(state: PyTree) -> dict:
    """`state` as a nested dict keyed by its tree's names, PRNG keys as key data."""
    saveable: dict = {}
    for names, x in _named_leaves(state):
        node = saveable
        for name in names[:-1]:
            node = node.setdefault(name, {})
        node[names[-1]] = jax.random.key_data(x) if _is_key(x) else x
    return saveable


def from_saveable(saved: dict, like: PyTree) -> PyTree:
    """The state shaped like `like` from `to_saveable`'s dict (or the old format's)."""
    leaves = _named_leaves(like)
    if _is_old(saved):
        arrays = [saved[f"{_OLD_PREFIX}{i:05d}"] for i in range(len(leaves))]
    else:
        arrays = []
        for names, _ in leaves:
            node = saved
            for name in names:
                node = node[name]
            arrays.append(node)
    restored = [
        jax.random.wrap_key_data(x, impl=jax.random.key_impl(ref)) if _is_key(ref) else x
        for x, (_, ref) in zip(arrays, leaves, strict=True)
    ]
    return jax.tree.unflatten(jax.tree.structure(like), restored)


def _is_old(tree) -> bool:
    return bool(tree) and all(str(k).startswith(_OLD_PREFIX) for k in tree)


def _abstract(like: PyTree, old: bool) -> dict:
    """The restore target: `like`'s arrays as shapes, dtypes and shardings, keyed as saved."""

    def spec(x):
        if _is_key(x):
            x = jax.random.key_data(x)
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding)

    if old:
        return {f"{_OLD_PREFIX}{i:05d}": spec(x) for i, x in enumerate(jax.tree.leaves(like))}
    return jax.tree.map(spec, to_saveable(like))


def brief(error: BaseException, limit: int = 300) -> str:
    """`error`'s first line without the TensorStore spec and details orbax appends (a
    thousand characters of JSON), at most `limit` characters."""
    lines = str(error).strip().splitlines()
    text = re.sub(r" ?\[tensorstore_spec=.*", "", lines[0] if lines else "")
    text = re.sub(r" ?See full TensorStore details:.*", "", text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _os_error(error: Exception, directory: str) -> Exception:
    """`error` as the OSError it wraps (orbax and TensorStore report a full disk or a
    read-only directory as ValueError(... [os_error_code='28'])); else `error` itself."""
    if isinstance(error, OSError):
        return error
    found = re.search(r"os_error_code='(\d+)'", str(error))
    if found is None:
        return error
    code = int(found.group(1))
    return OSError(code, os.strerror(code), directory)


class Checkpointer:
    """Orbax `CheckpointManager` over `directory`, keeping the last `keep` steps."""

    def __init__(self, directory: str, keep: int = 3):
        self.directory = os.path.abspath(directory)
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True)
        self._manager = ocp.CheckpointManager(
            self.directory, options=options, item_handlers=ocp.StandardCheckpointHandler()
        )

    def save(self, step: int, state: PyTree) -> None:
        """Saves `state` under `step` and waits until it is on disk.

        A step already on disk is replaced: after a fall-back from a corrupt
        newest checkpoint, training reaches that step again and rewrites it.
        """
        try:
            if step in self.steps():
                self._manager.delete(step)
            self._manager.save(step, args=ocp.args.StandardSave(to_saveable(state)), force=True)
            self._manager.wait_until_finished()
        except Exception as error:  # noqa: BLE001 - orbax wraps the filesystem's error
            raise _os_error(error, self.directory) from None

    def steps(self) -> list[int]:
        self._manager.reload()
        return sorted(self._manager.all_steps())

    def restore_latest(self, like: PyTree) -> tuple[int, PyTree] | None:
        """The newest checkpoint that restores, shaped and sharded like `like`; None if none."""
        for step in reversed(self.steps()):
            try:
                old = _is_old(self._manager.item_metadata(step).tree)
                target = _abstract(like, old)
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
                    brief(error),
                )
        return None

    def close(self) -> None:
        self._manager.close()


def _check_shapes(state: PyTree, like: PyTree) -> None:
    for x, ref in zip(jax.tree.leaves(state), jax.tree.leaves(like), strict=True):
        if np.shape(x) != np.shape(ref):
            raise ValueError(f"leaf of shape {np.shape(x)} where {np.shape(ref)} was expected")
