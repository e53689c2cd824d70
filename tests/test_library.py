"""The SF library (protocol section 4.5): save, load, grow, evaluate, and its error messages.

Members are built from random `networks.SFNetwork` parameters (two seeds,
vmapped init) with small torsos; expected SFs come from the network's own
`apply`, seed by seed, never from `library.psi`.
"""

from __future__ import annotations

import json
import os
import shutil
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compiles import Compiles

from sfagents import library, networks
from sfagents.envs.scavenger import Scavenger
from sfagents.library import LibraryError
from sfagents.runtime.programs import compile_side_by_side

HIDDEN = (8, 16)
NUM_ACTIONS = 4
INPUTS = Scavenger().inputs()
OBS_SHAPE = INPUTS.obs_shape  # (11, 11, 4)


def make_params(key, num_policies, num_features=2, num_seeds=2):
    net = networks.SFNetwork(INPUTS, num_policies, NUM_ACTIONS, num_features, HIDDEN)
    keys = jax.random.split(key, num_seeds)
    return jax.vmap(net.init, in_axes=(0, None))(keys, jnp.zeros(OBS_SHAPE))


def make_member(seed, policies, num_seeds=2, **info):
    policies = np.asarray(policies, np.float32)
    params = make_params(jax.random.key(seed), *policies.shape, num_seeds=num_seeds)
    return library.make_member(params, policies, HIDDEN, num_actions=NUM_ACTIONS, **info)


def tiny_library(env=None, feature="phi"):
    member = make_member(0, [[1, 0], [0, 1]], budget=[20, 40], seeds=[0, 1], source="runs/a")
    return library.create(member, env or Scavenger(), feature=feature)


def member_psi(member, obs):
    """The member's network output seed by seed: [S, B, P, A, D]."""
    P, D = member.policies.shape
    net = networks.SFNetwork(INPUTS, P, NUM_ACTIONS, D, HIDDEN)
    seeds = jax.tree.leaves(member.params)[0].shape[0]
    return np.stack(
        [net.apply(jax.tree.map(lambda x, s=s: x[s], member.params), obs) for s in range(seeds)]
    )


def random_obs(seed, batch=5):
    return jnp.asarray(np.random.default_rng(seed).uniform(size=(batch, *OBS_SHAPE)), jnp.float32)


def assert_same_library(loaded, expected):
    assert loaded.feature == expected.feature
    assert loaded.env == expected.env
    assert loaded.num_seeds == expected.num_seeds
    assert len(loaded.members) == len(expected.members)
    np.testing.assert_array_equal(loaded.policies, expected.policies)
    assert loaded.policies.dtype == np.float32
    for got, want in zip(loaded.members, expected.members, strict=True):
        np.testing.assert_array_equal(got.policies, want.policies)
        assert got.info == want.info
        assert jax.tree.structure(got.params) == jax.tree.structure(want.params)
        for a, b in zip(jax.tree.leaves(got.params), jax.tree.leaves(want.params), strict=True):
            assert a.shape == b.shape and a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)


# -- save / load ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "env, feature",
    [
        (Scavenger(), "phi"),
        (Scavenger(episode_length=40, num_objects=7, respawn=True), "phi_tilde"),
    ],
)
def test_save_load_round_trip(tmp_path, env, feature):
    lib = tiny_library(env, feature)
    assert lib.num_seeds == 2 and lib.num_features == 2
    library.save(str(tmp_path / "lib"), lib)
    loaded = library.load(str(tmp_path / "lib"))
    assert_same_library(loaded, lib)
    assert loaded.members[0].info == {
        "hidden": list(HIDDEN),
        "torso": "mlp",
        "num_actions": NUM_ACTIONS,
        "budget": [20, 40],
        "seeds": [0, 1],
        "source": "runs/a",
    }
    obs = random_obs(0)
    np.testing.assert_array_equal(library.psi(loaded, obs), library.psi(lib, obs))


def test_a_version_1_library_loads_with_scavenger_and_50_step_evaluation(tmp_path):
    """Libraries saved before the environment protocol kept Scavenger's fields (and a static
    w) under "env", the training episode length among them; they evaluate on 50 steps."""
    root = str(tmp_path / "lib")
    lib = tiny_library(Scavenger(episode_length=50, num_objects=7))
    library.save(root, lib)

    def to_v1(meta):
        meta["version"] = 1
        meta["env"] = {
            "episode_length": 40,
            "num_objects": 7,
            "num_types": 2,
            "respawn": False,
            "task": "linear",
            "w": [1.0, -1.0],
        }

    _edit_metadata(os.path.join(root, "metadata.json"), to_v1)
    loaded = library.load(root)
    assert loaded.env == Scavenger(episode_length=50, num_objects=7)
    assert loaded.env_name == "scavenger"
    assert_same_library(loaded, lib)


# -- add -----------------------------------------------------------------------------------


def test_add_grows_the_policy_axis_and_round_trips(tmp_path):
    lib = tiny_library()
    second = make_member(1, [[1, 1]], budget=[10, 40], seeds=[0, 1], source="runs/b")
    grown = library.add(lib, second)
    assert len(lib.members) == 1  # the original is unchanged
    assert len(grown.members) == 2 and grown.num_seeds == 2
    np.testing.assert_array_equal(grown.policies, [[1, 0], [0, 1], [1, 1]])

    obs = random_obs(1)
    psi = np.asarray(library.psi(grown, obs))
    assert psi.shape == (2, obs.shape[0], 3, NUM_ACTIONS, 2)  # [S, B, P, A, D]
    expected = np.concatenate([member_psi(m, obs) for m in (lib.members[0], second)], axis=-3)
    np.testing.assert_allclose(psi, expected, rtol=1e-6, atol=1e-6)
    # The two seeds are different networks.
    assert not np.allclose(psi[0], psi[1])

    # Adding a library is the same as adding its members.
    grown_by_library = library.add(lib, library.create(second, lib.env))
    np.testing.assert_array_equal(library.psi(grown_by_library, obs), psi)

    library.save(str(tmp_path / "grown"), grown)
    loaded = library.load(str(tmp_path / "grown"))
    assert_same_library(loaded, grown)
    np.testing.assert_array_equal(library.psi(loaded, obs), psi)


# -- select ----------------------------------------------------------------------------


def test_select_keeps_the_chosen_policies_sfs_in_order_and_round_trips(tmp_path):
    grown = library.add(tiny_library(), make_member(1, [[1, 1]], budget=[10, 40]))
    obs = random_obs(2)
    full = np.asarray(library.psi(grown, obs))  # [S, B, 3, A, D]: pi_1, pi_2 (one net), pi_3
    for picks in ([1], [2, 0], [0, 1, 2], [1, 2]):
        cut = library.select(grown, picks)
        np.testing.assert_array_equal(cut.policies, grown.policies[picks])
        np.testing.assert_allclose(library.psi(cut, obs), full[:, :, picks], rtol=1e-6, atol=1e-6)
    # Consecutive picks from one network stay one member; the original is unchanged.
    assert len(library.select(grown, [0, 1]).members) == 1
    assert len(library.select(grown, [1, 2, 0]).members) == 3
    assert grown.members[0].policies.shape == (2, 2)
    library.save(str(tmp_path / "cut"), library.select(grown, [1]))
    loaded = library.load(str(tmp_path / "cut"))
    np.testing.assert_allclose(library.psi(loaded, obs), full[:, :, [1]], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("picks", [[3], [-1], [], [0, 0]])
def test_select_rejects_bad_indices(picks):
    with pytest.raises(LibraryError, match=r"policy indices .* allowed distinct values in 0\.\.1"):
        library.select(tiny_library(), picks)


def test_load_grown_takes_paths_with_policy_picks(tmp_path):
    library.save(str(tmp_path / "a"), tiny_library())
    library.save(str(tmp_path / "b"), library.create(make_member(1, [[1, 1]]), Scavenger()))
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    grown = library.load_grown([f"{b}", f"{a}[1]", f"{a}[0]"])
    np.testing.assert_array_equal(grown.policies, [[1, 1], [0, 1], [1, 0]])
    obs = random_obs(3)
    full = np.asarray(library.psi(library.load_grown([b, a]), obs))
    np.testing.assert_allclose(library.psi(grown, obs), full[:, :, [0, 2, 1]], rtol=1e-6, atol=1e-6)
    with pytest.raises(LibraryError, match=r"\[x\]' is invalid: allowed path or path\[i,j"):
        library.load_grown([f"{a}[x]"])
    with pytest.raises(LibraryError, match=r"\[5\]': policy indices \[5\] are invalid"):
        library.load_grown([f"{a}[5]"])


@pytest.mark.parametrize(
    "policies, num_seeds, match",
    [
        ([[1, 0, 0]], 2, "3 features"),
        ([[1, 0, 0], [0, 0, 1]], 2, "3 features"),
        ([[1, 1]], 3, "3 seeds"),
        ([[1, 1]], 1, "1 seeds"),
    ],
)
def test_add_rejects_a_member_of_another_shape(policies, num_seeds, match):
    lib = tiny_library()
    other = make_member(2, policies, num_seeds=num_seeds)
    with pytest.raises(LibraryError, match=match):
        library.add(lib, other)
    with pytest.raises(LibraryError, match=match):
        library.add(lib, library.create(other, lib.env))


def test_add_rejects_a_library_over_other_features():
    lib = tiny_library()
    other = library.create(make_member(3, [[1, 1]]), lib.env, feature="phi_tilde")
    with pytest.raises(LibraryError, match="feature"):
        library.add(lib, other)


# -- evaluate ------------------------------------------------------------------------------


def test_evaluate_shape_and_gpi_over_duplicates_is_unchanged():
    lib = library.add(tiny_library(), make_member(1, [[1, 1]]))
    tasks = [[1.0, -1.0], [1.0, 0.0], [-1.0, 1.0]]
    key = jax.random.key(7)
    returns = library.evaluate(lib, tasks, key, num_episodes=4)
    assert returns.shape == (2, 3, 4)  # [S, K, N]
    assert np.all(np.isfinite(returns))
    # Rewards are phi . w with one-hot pickups and entries of w in {-1, 0, 1}.
    np.testing.assert_array_equal(returns, np.round(returns))
    # GPI's max over a policy set and its copy is the max over the set.
    doubled = library.add(lib, lib)
    assert doubled.policies.shape == (6, 2)
    np.testing.assert_array_equal(library.evaluate(doubled, tasks, key, num_episodes=4), returns)


def test_libraries_of_the_same_shapes_share_one_evaluation_program():
    """Fig. 6A's Pi12 and Pi34: one compilation for both, each scored on its own networks."""
    a = tiny_library()
    b = library.create(make_member(3, [[1, 1], [-1, 1]]), Scavenger())
    tasks, key = [[1.0, -1.0], [0.0, 1.0]], jax.random.key(5)
    programs = [library.evaluation(lib, tasks, key, num_episodes=6) for lib in (a, b)]
    assert programs[0][0] is programs[1][0]
    with Compiles() as compiled:
        compile_side_by_side(programs)
    assert compiled.count == 1
    returns_a, returns_b = (np.asarray(run(*args)) for run, args in programs)
    assert not np.array_equal(returns_a, returns_b)  # the networks are data, not constants
    # So are the tasks: other tasks run the same program, compiled once, to other returns.
    run, args = library.evaluation(a, [[1.0, 0.0], [0.0, 1.0]], key, num_episodes=6)
    assert run is programs[0][0]
    with Compiles() as compiled:
        other_returns = np.asarray(run(*args))
    assert compiled.count == 0
    assert not np.array_equal(other_returns, returns_a)


@pytest.mark.parametrize("tasks", [[1.0, 0.0, 0.0], [1.0], [[1.0, 0.0, 1.0]], [[[1.0, 0.0]]]])
def test_evaluate_rejects_a_task_of_the_wrong_length(tasks):
    with pytest.raises(LibraryError, match="length 2"):
        library.evaluate(tiny_library(), tasks, jax.random.key(0), num_episodes=1)


def test_check_tasks_accepts_one_w_or_a_matrix():
    lib = tiny_library()
    assert library.check_tasks(lib, [1.0, -1.0]).shape == (1, 2)
    assert library.check_tasks(lib, np.eye(2)).shape == (2, 2)


# -- load errors and atomic saves -------------------------------------------------------------


def test_load_missing_library_says_not_found(tmp_path):
    with pytest.raises(LibraryError, match="not found"):
        library.load(str(tmp_path / "nowhere"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(LibraryError, match="not found"):
        library.load(str(tmp_path / "empty"))


def _largest_file(directory):
    files = [os.path.join(r, f) for r, _, names in os.walk(directory) for f in names]
    return max(files, key=os.path.getsize)


def _truncate(path):
    with open(path, "rb") as f:
        data = f.read()
    with open(path, "wb") as f:
        f.write(data[: len(data) // 2])


def _garbage(path):
    with open(path, "wb") as f:
        f.write(b"\x00not a checkpoint\xff" * 16)


def _edit_metadata(path, edit):
    with open(path) as f:
        meta = json.load(f)
    edit(meta)
    with open(path, "w") as f:
        json.dump(meta, f)


CORRUPTIONS = {
    "truncated metadata.json": lambda root: _truncate(os.path.join(root, "metadata.json")),
    "garbage metadata.json": lambda root: _garbage(os.path.join(root, "metadata.json")),
    "metadata without members": lambda root: _edit_metadata(
        os.path.join(root, "metadata.json"), lambda m: m.pop("members")
    ),
    "metadata with a bad env": lambda root: _edit_metadata(
        os.path.join(root, "metadata.json"), lambda m: m["env"]["kwargs"].update(task="bogus")
    ),
    "metadata with an unknown env": lambda root: _edit_metadata(
        os.path.join(root, "metadata.json"), lambda m: m["env"].update(name="no_such_env")
    ),
    "garbage over the member's array data": lambda root: _garbage(
        _largest_file(os.path.join(root, "members", "0"))
    ),
    "truncated member array data": lambda root: _truncate(
        _largest_file(os.path.join(root, "members", "0"))
    ),
    "garbage over the member's _METADATA": lambda root: _garbage(
        os.path.join(root, "members", "0", "_METADATA")
    ),
    "member directory deleted": lambda root: shutil.rmtree(os.path.join(root, "members", "0")),
}


@pytest.mark.parametrize("corruption", list(CORRUPTIONS))
def test_load_corrupt_library_says_corrupt(tmp_path, corruption):
    root = str(tmp_path / "lib")
    library.save(root, tiny_library())
    CORRUPTIONS[corruption](root)
    with pytest.raises(LibraryError, match="corrupt"):
        library.load(root)


@pytest.mark.parametrize(
    "field, value",
    [
        ("num_seeds", 3),  # the checkpoint holds 2 seeds
        ("policies", [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]),  # the network has P = 2
        ("hidden", [8, 32]),  # the torso is (8, 16)
    ],
)
def test_load_metadata_disagreeing_with_the_checkpoint_says_corrupt(tmp_path, field, value):
    root = str(tmp_path / "lib")
    library.save(root, tiny_library())

    def edit(meta):
        if field == "num_seeds":
            meta["num_seeds"] = value
        else:
            meta["members"][0][field] = value

    _edit_metadata(os.path.join(root, "metadata.json"), edit)
    with pytest.raises(LibraryError, match="corrupt"):
        library.load(root)


def test_save_over_an_existing_library_replaces_it_and_leaves_no_temporaries(tmp_path):
    root = str(tmp_path / "lib")
    small = tiny_library()
    library.save(root, small)
    grown = library.add(small, make_member(1, [[1, 1]]))
    library.save(root, grown)
    assert sorted(os.listdir(tmp_path)) == ["lib"]
    assert_same_library(library.load(root), grown)
    # Replacing with a smaller library leaves none of the bigger one's members behind.
    library.save(root, small)
    assert sorted(os.listdir(tmp_path)) == ["lib"]
    assert sorted(os.listdir(os.path.join(root, "members"))) == ["0"]
    assert_same_library(library.load(root), small)


def test_a_failed_save_keeps_the_old_library_and_cleans_up(tmp_path, monkeypatch):
    root = str(tmp_path / "lib")
    small = tiny_library()
    library.save(root, small)

    def failing_dump(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(library, "json", types.SimpleNamespace(dump=failing_dump, load=json.load))
    with pytest.raises(OSError, match="disk full"):
        library.save(root, library.add(small, make_member(1, [[1, 1]])))
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["lib"]
    assert_same_library(library.load(root), small)
    # A first save that fails leaves nothing at all.
    monkeypatch.setattr(library, "json", types.SimpleNamespace(dump=failing_dump, load=json.load))
    with pytest.raises(OSError):
        library.save(str(tmp_path / "other"), small)
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["lib"]


def test_agents_refuse_a_library_of_other_features_or_another_seed_count(tmp_path):
    """regress_w over a learned phi_tilde needs the SFs of that phi_tilde, one seed of them
    per seed of the model; omega, which has no feature model, needs SFs of the true phi.
    Each refusal is one line naming the field."""
    from sfagents import agents, config, feature_learning
    from sfagents.configs import omega as omega_config
    from sfagents.configs import regress_w as regress_config

    net = feature_learning.model(2, HIDDEN, Scavenger())
    keys = jax.random.split(jax.random.key(0), 2)
    phi_params = jax.vmap(net.init, in_axes=(0, None))(keys, jnp.zeros(OBS_SHAPE))
    model = str(tmp_path / "phi")
    feature_learning.save_model(model, phi_params, 2, HIDDEN, Scavenger())
    over_model = library.feature_name(model)
    libraries = {}
    for name, feature, seeds in [
        ("true", "phi", 2),
        ("three", over_model, 3),
        ("ok", over_model, 2),
    ]:
        member = make_member(0, [[1, 0], [0, 1]], num_seeds=seeds)
        libraries[name] = str(tmp_path / name)
        library.save(libraries[name], library.create(member, Scavenger(), feature=feature))

    def build(c):
        return agents.build(config.validate(c))

    c = regress_config.get_config("figure=5b")
    c.regress_w.features = model
    for name, words in [("true", "the SFs of phi_tilde:"), ("three", "2 seeds, one per seed")]:
        c.regress_w.library = libraries[name]
        with pytest.raises(LibraryError, match=f"config.regress_w.library=.*{words}") as error:
            build(c)
        assert "\n" not in str(error.value)
    c.regress_w.library = libraries["ok"]
    assert build(c).fit is None  # the online estimator, over the model's SFs
    o = omega_config.get_config(f"library={libraries['ok']}")
    with pytest.raises(LibraryError, match="config.omega.library=.*the SFs of phi \\(it has"):
        build(o)


def test_gpi_eval_writes_the_task_vectors_as_given(tmp_path):
    """results.json holds the tasks as the user wrote them, not their float32 roundings
    (0.2 is 0.20000000298023224 in float32)."""
    from sfagents import gpi_eval

    root = str(tmp_path / "lib")
    library.save(root, tiny_library(Scavenger(episode_length=5)))
    results = gpi_eval.evaluate_tasks({"A": root}, [(0.2, 0.8)], 1, 0, str(tmp_path / "eval"))
    assert results["tasks"] == [[0.2, 0.8]]
    with open(tmp_path / "eval" / "results.json") as f:
        assert json.load(f)["tasks"] == [[0.2, 0.8]]
