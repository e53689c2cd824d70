"""The library-building job (sfagents/library_building/): learned SFs as linear support's
oracle, per-seed policy sets, GPI's value vectors, the methods' choices, resume."""

import json
import os
import shutil

import jax
import ml_collections
import numpy as np
import pytest
from bandit import CCS, POINTS

from sfagents import config as config_lib
from sfagents import library, train
from sfagents.checks import ConfigError
from sfagents.configs import base
from sfagents.envs import deep_sea_treasure
from sfagents.library_building import builder, linear_support, methods


def bandit_config(method="sfols", num_seeds=2) -> ml_collections.ConfigDict:
    c = base.get_config()
    c.job = "build_library"
    c.agent = "sf"
    c.num_seeds = num_seeds
    c.env.name = "bandit:make_env"
    c.env.kwargs = ml_collections.ConfigDict()
    c.env.episode_length = 1
    c.env.w = ()
    c.actor.epsilon = 1.0  # uniform data: the greedy policy is what psi has learned
    c.learner.learning_rate = 1e-2
    c.network.hidden = (16,)
    c.train.num_episodes = c.train.eval_every_episodes = 2000
    c.train.eval_episode_length = 1
    c.train.final_eval_episodes = 0
    c.build.method = method
    c.build.max_policies = 12
    c.build.eval_divisions = 4
    return c


def comparable(results: dict) -> dict:
    """results.json without its clock readings."""
    out = json.loads(json.dumps(results))
    del out["wall_s"]
    for row in [*out["curves"], out["final"]]:
        del row["seconds"]
    return out


def assert_exact_calls(results: dict, exact: list) -> None:
    """Every seed asked exact OLS's w's on the bandit, in its order, and ended with the CCS."""
    for seed in results["per_seed"]:
        w, v = np.asarray(seed["w"]), np.asarray(seed["v"])
        np.testing.assert_allclose(w, [s.w for s in exact], atol=1e-6)
        # at a corner two arms tie: either is a right answer, so compare utilities
        np.testing.assert_allclose(np.sum(w * v, 1), [s.w @ s.v for s in exact], atol=1e-5)
        distinct = np.unique(np.round(v, 5), axis=0)
        np.testing.assert_allclose(distinct, np.unique(np.round(CCS, 5), axis=0), atol=1e-5)


def test_learned_sfols_asks_what_exact_ols_asks_and_resumes_to_the_same_numbers(tmp_path):
    """On the bandit the SF agent learns each w's best arm, so SFOLS must make exact OLS's
    calls, in its order (2k - 1 of them for k CCS points in two objectives), and end with
    the CCS. Its second half, rerun from the records and training runs left on disk, must
    give the same results."""
    exact = linear_support.ols(
        lambda w: POINTS[np.argmax(POINTS @ w)], 2, tolerance=1e-3, max_iterations=20
    )
    assert len(exact) == 2 * len(CCS) - 1
    config = bandit_config()
    workdir = str(tmp_path / "build")
    results = builder.run(config, workdir, builder.validate(config), progress=False)
    assert_exact_calls(results, exact)
    for seed in results["per_seed"]:
        assert seed["env_steps"] == len(exact) * 2000
    assert results["final"]["eum"]["mean"] == pytest.approx(
        np.mean(np.max(results["eval_weights"] @ CCS.T, axis=1)), abs=1e-5
    )
    lib = library.load(os.path.join(workdir, "library"))
    assert lib.policies.shape == (2, len(exact), 2)  # each seed's own w's, recorded
    np.testing.assert_allclose(lib.policies[0], [s.w for s in exact], atol=1e-6)

    iterations = os.path.join(workdir, "iterations")
    os.remove(os.path.join(iterations, "2", "record.json"))  # trained, not yet scored
    for k in range(3, len(exact)):
        shutil.rmtree(os.path.join(iterations, str(k)))  # not even trained
    os.remove(os.path.join(workdir, "results.json"))
    again = builder.run(config, workdir, builder.validate(config), progress=False)
    assert comparable(again) == comparable(results)


def per_seed_config(policies, num_seeds=2) -> ml_collections.ConfigDict:
    c = bandit_config(num_seeds=num_seeds)
    c.job = "train"
    c.sf.policies = policies
    c.train.num_episodes = c.train.eval_every_episodes = 200
    return c


def test_each_seed_of_a_per_seed_policy_set_trains_as_a_run_of_that_set_alone(tmp_path):
    """sf.policies [S][P][D]: seed s learns its own set; its networks equal those of seed s
    of a run that gives every seed that set."""
    sets = (((1.0, 0.0),), ((0.2, 0.8),))
    params = {}
    for name, policies in [("mixed", sets), ("first", sets[0]), ("second", sets[1])]:
        workdir = str(tmp_path / name)
        os.makedirs(workdir)
        c = per_seed_config(policies)
        with open(os.path.join(workdir, "config.json"), "w") as f:
            json.dump(c.to_dict(), f)
        train.run(config_lib.validate(c), workdir, progress=False)
        lib = library.load(os.path.join(workdir, "library"))
        params[name] = lib.members[0].params
        if name == "mixed":
            np.testing.assert_array_equal(lib.policies, np.asarray(sets, np.float32))
    for s, alone in enumerate(("first", "second")):
        jax.tree.map(
            lambda x, y, s=s: np.testing.assert_array_equal(x[s], y[s]),
            params["mixed"],
            params[alone],
        )


def test_per_seed_policy_sets_of_the_wrong_count_are_refused():
    with pytest.raises(ConfigError, match="config.sf.policies=.*num_seeds=3"):
        config_lib.validate(per_seed_config((((1.0, 0.0),), ((0.0, 1.0),)), num_seeds=3))


def random_library(env, num_seeds=2, policies=((1.0, 0.0), (0.0, 1.0), (0.5, 0.5))):
    member = library.make_member(None, policies, (8,), num_actions=env.num_actions)
    net = library.network(member, env)
    keys = jax.random.split(jax.random.key(3), num_seeds)
    params = jax.vmap(net.init, in_axes=(0, None))(keys, np.zeros(env.obs_shape, np.float32))
    return library.create(member._replace(params=params), env, env_name="deep_sea_treasure")


def test_gpi_value_vectors_score_each_task_as_its_returns_do():
    """w . (GPI's discounted sum of phi under w) is GPI's discounted return on w, and
    per-seed tasks [S, K, D] give each seed the returns of its own tasks."""
    env = deep_sea_treasure.DeepSeaTreasure(float_state=True)
    lib = random_library(env)
    tasks = np.array([[1.0, 0.0], [0.3, 0.7], [0.0, 1.0]], np.float32)
    key = jax.random.key(0)
    vectors = library.value_vectors(lib, tasks, key, num_episodes=1, discount=0.9)
    returns = library.evaluate(lib, tasks, key, num_episodes=1, discount=0.9)[..., 0]
    assert vectors.shape == (2, 3, 2)
    np.testing.assert_allclose(np.sum(vectors * tasks, -1), returns, rtol=1e-5, atol=1e-5)
    own = np.stack([tasks[::-1], tasks])  # seed 0 its tasks reversed
    mixed = library.value_vectors(lib, own, key, num_episodes=1, discount=0.9)
    np.testing.assert_allclose(mixed[0], vectors[0, ::-1], atol=1e-6)
    np.testing.assert_allclose(mixed[1], vectors[1], atol=1e-6)


def step(w, v):
    return linear_support.Step(np.asarray(w, float), np.asarray(v, float), np.inf)


def test_gpi_ls_priority_is_what_gpi_earns_beyond_the_library():
    steps = [step([1, 0], [3.0, 0.0]), step([0, 1], [0.0, 2.0])]
    corners = linear_support.new_corners(steps)
    np.testing.assert_allclose(corners, [[0.4, 0.6]])  # 3 a = 2 (1 - a)
    # GPI under the corner reaches (2, 2): 0.4 * 2 + 0.6 * 2 = 2 against V_S = 1.2
    gains = methods.gpi_priorities(corners, np.array([[2.0, 2.0]]), steps)
    np.testing.assert_allclose(gains, [2.0 - 1.2])
    assert linear_support.pick(corners, gains, tolerance=0.5)[1] == pytest.approx(0.8)
    assert linear_support.pick(corners, gains, tolerance=0.9) is None


def test_the_methods_ask_the_extremes_first_and_the_baselines_what_they_say():
    rng = lambda s: np.random.default_rng([0, s, 0])  # noqa: E731
    steps = [step([1, 0, 0], [1, 0, 0])]
    for method in ("sfols", "gpi_ls", "extremes"):
        candidates, gains = methods.propose(method, steps, 3, rng(0))
        np.testing.assert_array_equal(candidates, [[0, 1, 0]])
        assert gains[0] == np.inf
    all_asked = steps + [step([0, 1, 0], [0, 1, 0]), step([0, 0, 1], [0, 0, 1])]
    assert len(methods.propose("extremes", all_asked, 3, rng(0))[0]) == 0
    draws = [methods.propose("random", all_asked, 3, rng(s))[0][0] for s in (0, 0, 1)]
    np.testing.assert_array_equal(draws[0], draws[1])  # a seed's draw is its own, fixed
    assert not np.allclose(draws[0], draws[2])
    assert np.all(draws[2] >= 0) and np.sum(draws[2]) == pytest.approx(1.0)
    candidates, gains = methods.propose("gpi_ls", all_asked, 3, rng(0))
    # OLS's bounds, GPI-LS's fallback (its own priorities need GPI's values, the builder's
    # batch): the centre's optimistic value is 1 (every V* is 1 at the extremes) against 1/3
    np.testing.assert_allclose(gains[np.argmax(candidates[:, 0] == 1 / 3)], 2 / 3, atol=1e-9)
    # the unit vectors' planes meet at the centre and, two at a time, on the edges
    expected = [[1 / 3, 1 / 3, 1 / 3], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]
    np.testing.assert_allclose(sorted(candidates.tolist()), sorted(expected), atol=1e-9)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("method", "ols2", "config.build.method='ols2' is invalid: allowed one of"),
        ("ref_point", (0.0,), r"config.build.ref_point=\(0.0,\) is invalid: allowed 2 finite"),
        ("eval_weights", ((0.5, 0.6),), "config.build.eval_weights=.*on the simplex"),
        ("max_policies", 0, "config.build.max_policies=0 is invalid: allowed an int >= 1"),
    ],
)
def test_bad_build_settings_are_one_line_errors(field, value, message):
    c = bandit_config()
    c.build[field] = value
    with pytest.raises(ConfigError, match=message):
        builder.validate(c)


def test_gpi_ls_ends_with_the_ccs_in_no_more_calls_than_ols(tmp_path):
    """GPI over the bandit's policies already picks each w's best arm (every policy's psi
    of an arm is that arm's phi), so GPI-LS's corners are worth asking exactly where a
    better arm exists: it ends with the CCS, in at most OLS's calls."""
    config = bandit_config("gpi_ls")
    results = builder.run(config, str(tmp_path), builder.validate(config), progress=False)
    for seed in results["per_seed"]:
        distinct = np.unique(np.round(seed["v"], 5), axis=0)
        np.testing.assert_allclose(distinct, np.unique(np.round(CCS, 5), axis=0), atol=1e-5)
        assert len(seed["w"]) <= 2 * len(CCS) - 1
        assert all(p > 1e-3 for p in seed["priority"])


def test_sfols_over_signed_faces_covers_every_weight_of_those_faces():
    """With faces ((1, 1), (-1, 1)) (the weights with w_2 >= 0, on the L1 circle) and an exact
    oracle, SFOLS's calls end with a set that is optimal for every weight of both faces,
    including the points only a negative w_1 prefers; it asks no weight off the faces."""
    points = np.array([[1.0, 0.0], [0.6, 0.8], [0.0, 1.0], [-0.5, 0.95], [-1.0, 0.2], [0.3, -1]])
    faces = np.array([[1.0, 1.0], [-1.0, 1.0]])
    steps = []
    for _ in range(30):
        candidates, gains = methods.propose("sfols", steps, 2, None, faces)
        choice = linear_support.pick(candidates, gains, tolerance=1e-9)
        if choice is None:
            break
        w, gain = choice
        steps.append(linear_support.Step(w, points[np.argmax(points @ w)], gain))
    asked = np.asarray([s.w for s in steps])
    assert np.all(asked[:, 1] >= -1e-12) and np.allclose(np.abs(asked).sum(1), 1.0)
    a = np.linspace(-1, 1, 2001)
    ws = np.stack([a, 1 - np.abs(a)], axis=1)
    found = np.asarray([s.v for s in steps])
    np.testing.assert_allclose(np.max(ws @ found.T, 1), np.max(ws @ points.T, 1), atol=1e-9)
    assert {tuple(v) for v in found} == {(1, 0), (0.6, 0.8), (0, 1), (-0.5, 0.95), (-1, 0.2)}


@pytest.mark.parametrize("env", ["four_room", "deep_sea_treasure", "minecart", "scavenger"])
def test_every_build_library_config_validates(env):
    from sfagents.configs import build_library

    settings, build = builder.validate(build_library.get_config(f"env={env},method=gpi_ls"))
    assert build.method == "gpi_ls" and settings.options.policies[0][0][0] == 1.0
    if env == "scavenger":  # Fig. 6's 19 tasks, scored undiscounted, on three quadrants
        assert build.test_tasks.shape == (19, 2) and build.test_discount == 1.0
        assert build.faces.shape == (3, 2) and np.allclose(np.abs(build.eval_weights).sum(1), 1)
