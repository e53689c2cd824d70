"""sfagents.checkpointing: the state under its tree's names, read back by name; the format
before names (a committed checkpoint) still restores."""

import pathlib
import shutil

import jax
import numpy as np
import orbax.checkpoint as ocp
from checkpoint_state import State, state

from sfagents import checkpointing

OLD = pathlib.Path(__file__).parent / "data" / "leaf_format_checkpoint"


def _assert_equal(got, want):
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        if checkpointing._is_key(y):
            assert jax.random.key_impl(x) == jax.random.key_impl(y)
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        assert np.asarray(x).dtype == np.asarray(y).dtype


def test_a_checkpoint_holds_the_state_under_its_names_and_restores_by_them(tmp_path):
    saved = state()
    ckpt = checkpointing.Checkpointer(str(tmp_path / "ckpt"), keep=2)
    ckpt.save(3, saved)
    step, restored = ckpt.restore_latest(state(1.0))  # other values, same structure
    ckpt.close()
    assert step == 3 and isinstance(restored, State)
    _assert_equal(restored, saved)

    # Plain orbax, knowing nothing of sfagents, reads the arrays by their names.
    plain = ocp.CheckpointManager(str(tmp_path / "ckpt")).restore(3)
    torso = saved.seeds.params["params"]["torso"]
    np.testing.assert_array_equal(
        plain["seeds"]["params"]["params"]["torso"]["Dense_0"]["kernel"], torso["Dense_0"]["kernel"]
    )
    mu = plain["seeds"]["opt_state"]["0"]["mu"]["params"]["head"]["kernel"]
    np.testing.assert_array_equal(mu, saved.seeds.opt_state[0].mu["params"]["head"]["kernel"])
    np.testing.assert_array_equal(plain["seeds"]["key"], jax.random.key_data(saved.seeds.key))
    assert int(plain["num_evals"]) == 5 and set(plain) == {"seeds", "num_evals"}


def test_a_checkpoint_from_before_names_restores_by_leaf_order_and_is_saved_with_names(tmp_path):
    """tests/data/leaf_format_checkpoint was written by the format before names (its arrays
    leaf_00000, ...) from `checkpoint_state.state()`."""
    directory = tmp_path / "ckpt"
    shutil.copytree(OLD, directory)
    ckpt = checkpointing.Checkpointer(str(directory), keep=2)
    assert ckpt._manager.item_metadata(5).tree.keys() >= {"leaf_00000", "leaf_00001"}
    step, restored = ckpt.restore_latest(state(1.0))
    assert step == 5
    _assert_equal(restored, state())
    ckpt.save(6, restored)
    assert "seeds" in ckpt._manager.item_metadata(6).tree
    step, again = ckpt.restore_latest(state(1.0))
    ckpt.close()
    assert step == 6
    _assert_equal(again, state())
