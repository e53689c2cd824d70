"""The exact solver against hand-computed values, Deep Sea Treasure's known front, and the
environments' own rollouts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfagents.envs import deep_sea_treasure, exact, four_room, scavenger

GAMMA = 0.9
LINE = ("_1G",)  # start, a shape of type 0, the goal: right, right ends it


@pytest.mark.parametrize(
    "w, episode_length, value, psi",
    [
        ([1, 0, 0], 200, 1 + GAMMA, [1 + GAMMA, GAMMA, GAMMA]),  # the shape, then the goal
        ([-1, 0, 0], 200, 0.0, [0, 0, 0]),  # both cost: stay (bump the edge) forever
        ([-1, 0, 2], 200, 0.0, [0, 0, 0]),  # -1 + 0.9 * 1 < 0: stay
        ([-1, 0, 3], 200, -1 + 2 * GAMMA, [1 + GAMMA, GAMMA, GAMMA]),  # -1 + 0.9 * 2 > 0
        ([1, 0, 0], 1, 1.0, [1, 0, 0]),  # one step: the shape only
        ([0, 1, 1], 1, 0.0, [0, 0, 0]),  # one step cannot reach the goal
    ],
)
def test_hand_computed_values_on_a_line(w, episode_length, value, psi):
    env = four_room.FourRoom(maze=LINE, episode_length=episode_length)
    table = exact.tabulate(env)
    solution = exact.solve(table, w, GAMMA, env.episode_length)
    start = table.starts[0]
    np.testing.assert_allclose(solution.value[start], value, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(solution.psi[start], psi, rtol=1e-6, atol=1e-7)
    assert exact.optimal_return(env, w, GAMMA) == pytest.approx(value, abs=1e-6)


def dst_weights():
    return [np.array([a, 1 - a]) for a in np.linspace(0, 1, 21)]


@pytest.mark.parametrize("name", ["convex", "concave", "mirrored"])
def test_deep_sea_treasure_optimum_is_the_best_of_its_front(name):
    env = deep_sea_treasure.DeepSeaTreasure(map=name)
    table = exact.tabulate(env)
    for gamma in (1.0, 0.95):
        batched = exact.optimal_returns(env, dst_weights(), gamma, table)  # all w at once
        for w, together in zip(dst_weights(), batched, strict=True):
            # the policies: each front point, or never reaching a treasure in 100 steps
            never = np.array([0.0, -sum(gamma**i for i in range(env.episode_length))])
            best = max(np.max(env.pareto_front(gamma) @ w), never @ w)
            solution = exact.solve(table, w, gamma, env.episode_length)
            start = table.starts[0]
            # float32: returns of terms up to 124 summed over at most 100 steps (eps 6e-8)
            tol = dict(rtol=1e-5, atol=2e-4, err_msg=f"w={w}, gamma={gamma}")
            np.testing.assert_allclose(solution.value[start], best, **tol)
            np.testing.assert_allclose(solution.psi[start] @ w, best, **tol)
            np.testing.assert_allclose(together, best, **tol)


def test_a_rewarded_clock_delays_the_best_treasure_to_the_last_step():
    # w . phi = +0.2 per step: bump the surface until the 23.7 treasure can be reached on
    # step 100 exactly (it is 19 steps away), a policy off the front
    env = deep_sea_treasure.DeepSeaTreasure()
    value = exact.optimal_return(env, [1.0, -0.2], gamma=1.0)
    assert value == pytest.approx(23.7 + 0.2 * 100, abs=2e-4)  # float32 sums of 100 steps


def rollout_return(env, first_actions, gamma):
    """The discounted return vector of `first_actions` played from reset until the episode
    ends, and the steps played."""
    params = env.default_params()
    key = jax.random.key(0)
    _, state = env.reset(key, params)
    psi = np.zeros(env.num_features)
    for t, action in enumerate(first_actions):
        _, state, ts = env.step(key, state, jnp.int32(action), params)
        psi += gamma**t * np.asarray(ts.phi)
        if ts.terminated or ts.truncated:
            break
    return psi, t + 1


def test_the_greedy_policy_of_deep_sea_treasure_earns_the_optimum_in_the_environment():
    env = deep_sea_treasure.DeepSeaTreasure()
    table = exact.tabulate(env)
    w, gamma = np.array([0.6, 0.4]), 0.95
    # the optimal policy of a terminating task: act greedily on Q_h for the steps left
    state, actions = int(table.starts[0]), []
    for steps_left in range(env.episode_length, 0, -1):
        action = int(jnp.argmax(exact.solve(table, w, gamma, steps_left).q[state]))
        actions.append(action)
        if table.terminated[state, action]:
            break
        state = int(table.next_index[state, action])
    returns, steps = rollout_return(env, actions, gamma)
    assert steps == len(actions)
    solution = exact.solve(table, w, gamma, env.episode_length)
    # float32 psi against a float64 sum of ~20 steps: a few ulps
    np.testing.assert_allclose(returns, solution.psi[table.starts[0]], rtol=1e-5)
    assert returns[0] > 0  # it found a treasure


def test_four_room_optimum_bounds_a_scripted_path_and_matches_its_psi():
    # 60 steps (the path takes 24): the backups over the full table dominate the test's time
    env = four_room.FourRoom(episode_length=60)
    table = exact.tabulate(env)
    assert table.next_index.shape == (13 * 13 * 2**12, 4)
    w = np.array([1.0, -1.0, 0.5])
    solution = exact.solve(table, w, 0.95, env.episode_length)
    start = int(table.starts[0])
    # up, through the gap at (6, 3), along row 3 and up the right column to the goal
    path = [1] * 5 + [2] * 3 + [1] * 4 + [2] * 9 + [1] * 3
    scripted, steps = rollout_return(env, path + [1] * 10, 0.95)
    assert steps == len(path)  # it ended there, at the goal
    assert solution.value[start] >= scripted @ w - 1e-6
    np.testing.assert_allclose(solution.psi[start] @ w, solution.value[start], rtol=1e-5)


def test_a_stochastic_environment_is_refused():
    with pytest.raises(ValueError, match="not tabular"):
        exact.tabulate(scavenger.Scavenger())


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_evaluate_discounts_an_episode_as_the_front_does(gamma):
    # right along the surface to column 9, then down to the 23.7 treasure: 19 steps, the
    # last point of the convex front
    from sfagents import actor

    env = deep_sea_treasure.DeepSeaTreasure()

    def policy(obs, state):
        return jnp.where(obs[:, 1] < 9, 3, 1), state

    for w in ([1.0, 0.0], [0.0, 1.0], [0.5, 0.5]):
        returns = actor.evaluate(
            policy, env, env.default_params(), jax.random.key(0), 3, w=jnp.asarray(w),
            discount=gamma,
        )  # fmt: skip
        want = env.pareto_front(gamma)[-1] @ np.asarray(w)
        np.testing.assert_allclose(returns, want, rtol=1e-5)


def test_four_room_numbers_every_state_once():
    env = four_room.FourRoom()
    states = env.enumerate_states()
    index = jax.jit(jax.vmap(env.state_index))(states)
    np.testing.assert_array_equal(index, np.arange(len(index)))
    # the flags' bits: shape k collected alone is bit k
    one = four_room.State(cell=jnp.array([12, 0]), collected=jnp.arange(12) == 5, t=jnp.int32(0))
    assert int(env.state_index(one)) == (12 * 13 + 0) * 2**12 + 2**5
