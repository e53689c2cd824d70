"""Fruit Tree (sfagents/envs/fruit_tree.py) against MO-Gymnasium 1.3.3's `fruit-tree-v0`.

For each depth: a long run of uniformly random actions and a scripted run that reaches
every leaf by its own path, played through MO-Gymnasium and through the port (the helpers
of tests/test_mo_gymnasium.py), with every observation, reward vector, termination and
truncation equal step by step; a time limit shorter than the tree against gymnasium's
TimeLimit. The exact solver (`envs/exact.py`) on the port's own transitions finds
MO-Gymnasium's front: at a weight where one point of the front's convex hull is the
unique best, the solver's successor features are that point, and its optimal value at any
weight is the best of the front's. The constructor's errors are one line naming the field.
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfagents import envs, morl_metrics
from sfagents.envs import exact, fruit_tree
from sfagents.library_building import linear_support

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
ENV_ID = "fruit-tree-v0"
ENTRY_POINT = "sfagents.envs.fruit_tree:FruitTree"  # until it is a built-in name
GAMMA = 0.99  # morl-baselines' examples


def reference():
    """tests/test_mo_gymnasium.py (its play_reference, play_port and first_mismatch), or a
    skip where MO-Gymnasium is not installed; only the tests against it need it."""
    pytest.importorskip("mo_gymnasium")
    import test_mo_gymnasium

    return test_mo_gymnasium


def leaf_path(depth: int, leaf: int) -> list[int]:
    """The actions from the root to leaf `leaf`: its binary digits, most significant first."""
    return [(leaf >> (depth - 1 - i)) & 1 for i in range(depth)]


@pytest.mark.parametrize("depth", fruit_tree.DEPTHS)
def test_fruit_tree_equals_mo_gymnasium(depth):
    helpers = reference()
    from mo_gymnasium.envs.fruit_tree import fruit_tree as mo_fruit_tree

    env = fruit_tree.FruitTree(depth=depth)
    np.testing.assert_array_equal(env.fruits, np.array(mo_fruit_tree.FRUITS[str(depth)]))
    leaves = 2**depth
    random_actions = np.random.default_rng(depth).integers(0, 2, 150 * depth)
    scripted = [a for leaf in range(leaves) for a in leaf_path(depth, leaf)]
    for actions in (random_actions, scripted):
        trace = helpers.play_reference(ENV_ID, actions, depth=depth)
        message = helpers.first_mismatch(helpers.play_port(env, actions), trace)
        assert message is None, f"depth {depth}: {message}"
        assert trace["terminated"].sum() == len(actions) // depth  # a leaf every depth steps
        assert not trace["truncated"].any()  # MO-Gymnasium registers no time limit
    # the scripted run met every leaf once, in order, with its fruit
    np.testing.assert_array_equal(trace["step_obs"][trace["terminated"], 1], np.arange(leaves))
    np.testing.assert_array_equal(trace["phi"][trace["terminated"]], env.fruits.astype(np.float32))


def test_a_time_limit_equals_gymnasiums_time_limit():
    helpers = reference()
    actions = np.random.default_rng(0).integers(0, 2, 200)
    for episode_length in (1, 3, 9):  # shorter than the tree (truncated) and longer (never)
        env = fruit_tree.FruitTree(depth=5, episode_length=episode_length)
        trace = helpers.play_reference(ENV_ID, actions, depth=5, max_episode_steps=episode_length)
        message = helpers.first_mismatch(helpers.play_port(env, actions), trace)
        assert message is None, f"episode_length {episode_length}: {message}"
        assert trace["truncated"].any() == (episode_length < 5)


def witness(points: np.ndarray, i: int) -> tuple[np.ndarray, float]:
    """A weight w of the simplex where points[i] beats every other point by the most, and
    that margin (`morl_metrics.witness`)."""
    found = morl_metrics.witness(points, i)
    assert found is not None
    return found


@pytest.mark.parametrize("depth", fruit_tree.DEPTHS)
def test_the_exact_solver_finds_mo_gymnasiums_front(depth):
    reference()
    import mo_gymnasium

    env = fruit_tree.FruitTree(depth=depth)
    front = np.array(mo_gymnasium.make(ENV_ID, depth=depth).unwrapped.pareto_front(GAMMA))
    np.testing.assert_allclose(env.pareto_front(GAMMA), front, rtol=1e-12)
    hull = morl_metrics.convex_coverage_set(front)
    assert len(hull) == 2**depth  # every fruit is the unique best for some task
    table = exact.tabulate(env)
    found = []
    for i in hull:
        w, margin = witness(front, i)
        assert margin > 0.1  # far above float32's rounding of values below 10
        psi = exact.solve(table, w, GAMMA, env.episode_length).psi
        found.append(np.asarray(jnp.mean(psi[table.starts], axis=0)))
    # the solver's successor features at each hull point's weight are that point, so its
    # convex coverage set holds the whole hull, each point once
    np.testing.assert_allclose(np.array(found), front[hull], rtol=2e-6)
    # and holds nothing better: its optimal value of any task is the front's best
    ws = np.random.default_rng(depth).dirichlet(np.ones(6), 200)
    np.testing.assert_allclose(
        exact.optimal_returns(env, ws, GAMMA, table), morl_metrics.utilities(front, ws), rtol=2e-6
    )


def test_linear_support_asks_the_exact_solver_for_points_of_the_front():
    """OLS itself (`exact_ccs`) in its first calls, the extremes and the first corner: it
    enumerates the corners of every D of its values, too many to run to the end in 6-D."""
    reference()
    import mo_gymnasium

    env = fruit_tree.FruitTree(depth=5)
    front = np.array(mo_gymnasium.make(ENV_ID, depth=5).unwrapped.pareto_front(GAMMA))
    steps = linear_support.exact_ccs(env, GAMMA, max_iterations=7)
    assert len(steps) == 7
    for step in steps:
        best = front[np.argmax(front @ step.w)]
        np.testing.assert_allclose(step.v, best, rtol=2e-6)


def test_the_protocol_and_the_tabular_numbering():
    env = fruit_tree.FruitTree()
    assert (env.depth, env.episode_length) == (6, 6)
    assert fruit_tree.FruitTree(depth=7).episode_length == 7
    assert env.with_episode_length(3) == fruit_tree.FruitTree(episode_length=3)
    assert envs.make(ENTRY_POINT, env.spec()) == env  # a library's saved spec rebuilds it
    assert hash(env) == hash(fruit_tree.FruitTree(depth=6, episode_length=6))
    assert exact.is_tabular(env)
    states = env.enumerate_states()
    index = jax.vmap(env.state_index)(states)
    np.testing.assert_array_equal(index, np.arange(env.num_nodes))  # one number each
    np.testing.assert_array_equal(jax.vmap(env.state_index)(env.start_states()), [0])
    obs = np.asarray(jax.vmap(env.observe)(states))
    assert obs.shape == (env.num_nodes, *env.obs_shape)
    np.testing.assert_array_equal(obs.astype(env.obs_dtype).astype(np.float32), obs)
    # from every inner node the children are 2i + 1 and 2i + 2 in heap order; a leaf stays
    table = exact.tabulate(env)
    inner = np.arange(2**env.depth - 1)
    np.testing.assert_array_equal(table.next_index[inner], np.c_[2 * inner + 1, 2 * inner + 2])
    leaves = np.arange(2**env.depth - 1, env.num_nodes)
    np.testing.assert_array_equal(table.next_index[leaves], np.c_[leaves, leaves])
    assert not np.asarray(table.phi[leaves]).any() and np.asarray(table.terminated[leaves]).all()
    # a time limit short of the leaves reaches none: the front is the one zero return
    short = fruit_tree.FruitTree(depth=5, episode_length=4)
    np.testing.assert_array_equal(short.pareto_front(GAMMA), np.zeros((1, 6)))
    np.testing.assert_array_equal(exact.optimal_returns(short, np.eye(6), GAMMA), np.zeros(6))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"depth": 4}, "FruitTree.depth=4 is invalid: allowed 5, 6 or 7"),
        ({"depth": 8}, "FruitTree.depth=8 is invalid: allowed 5, 6 or 7"),
        ({"depth": True}, "FruitTree.depth=True is invalid: allowed 5, 6 or 7"),
        ({"depth": 6.0}, "FruitTree.depth=6.0 is invalid: allowed 5, 6 or 7"),
        ({"depth": "6"}, "FruitTree.depth='6' is invalid: allowed 5, 6 or 7"),
        ({"episode_length": 0}, "FruitTree.episode_length=0 is invalid: must be an int >= 1"),
        ({"episode_length": 2.5}, "FruitTree.episode_length=2.5 is invalid: must be an int"),
    ],
)
def test_a_bad_argument_is_one_line_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as raised:
        fruit_tree.FruitTree(**kwargs)
    assert str(raised.value).startswith(message)
    assert "\n" not in str(raised.value)
    field = next(iter(kwargs))
    with pytest.raises(envs.EnvError, match=f"^env.kwargs.{field}=.* is invalid"):
        envs.make(ENTRY_POINT, kwargs)
