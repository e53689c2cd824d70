"""The JAX ports against MO-Gymnasium itself (the pinned version named in each port).

Each check plays one action sequence through MO-Gymnasium's registered environment (with
its TimeLimit) and through the port, both resetting when an episode ends, and compares
every observation (after each reset and each step), reward vector (phi), termination and
truncation exactly. A mismatch names the step and the field. The sequences: thousands of
uniformly random actions, and scripted episodes that walk into every wall kind, reach
each shape, treasure and goal by a shortest path, and run into the time limit.
"""

import collections
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
mo_gymnasium = pytest.importorskip("mo_gymnasium")
pytestmark = pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")

from sfagents import envs  # noqa: E402
from sfagents.envs import deep_sea_treasure, four_room, minecart  # noqa: E402

RANDOM_STEPS = 4000


def play_reference(env_id: str, actions, **kwargs) -> dict:
    """MO-Gymnasium's trace of `actions`: obs [N+1] (the first reset's, then after each
    step, or the next reset's where the episode ended), phi, terminated, truncated [N]."""
    env = mo_gymnasium.make(env_id, **kwargs)
    obs, _ = env.reset(seed=0)
    trace = collections.defaultdict(list)
    trace["obs"].append(obs)
    for action in actions:
        obs, phi, terminated, truncated, _ = env.step(int(action))
        trace["step_obs"].append(obs)
        trace["phi"].append(phi)
        trace["terminated"].append(terminated)
        trace["truncated"].append(truncated)
        if terminated or truncated:
            obs, _ = env.reset()
        trace["obs"].append(obs)
    return {k: np.asarray(v) for k, v in trace.items()}


def step_keys(n: int) -> jax.Array:
    """The keys `play_port` steps with: one per step."""
    return jax.random.split(jax.random.key(0), n)


def play_port(env, actions, compiler_options=None, keys=None) -> dict:
    """The port's trace of `actions`, in one jitted scan (fields of `play_reference`), step
    t with keys[t] (default `step_keys`), compiled with `compiler_options` (None: the
    suite's build, conftest.py). Resets use one fixed key: every port's is deterministic."""
    params = env.default_params()
    key = jax.random.key(1)
    keys = step_keys(len(actions)) if keys is None else keys

    def body(state, inputs):
        action, step_key = inputs
        obs, state, ts = env.step(step_key, state, action, params)
        fresh_obs, fresh = env.reset(key, params)
        done = ts.terminated | ts.truncated
        state = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, state)
        next_obs = jnp.where(done, fresh_obs, obs)
        return state, (next_obs, obs, ts.phi, ts.terminated, ts.truncated)

    @functools.partial(jax.jit, compiler_options=compiler_options)
    def run(actions, keys):
        obs, state = env.reset(key, params)
        _, trace = jax.lax.scan(body, state, (actions, keys))
        obs_t, step_obs, phi, terminated, truncated = trace
        return dict(
            obs=jnp.concatenate([obs[None], obs_t]),
            step_obs=step_obs,
            phi=phi,
            terminated=terminated,
            truncated=truncated,
        )

    return jax.tree.map(np.asarray, run(jnp.asarray(actions, jnp.int32), keys))


def first_mismatch(ours: dict, reference: dict, atol: dict | None = None) -> str | None:
    """'step i: field ours != reference' for the earliest difference, or None; fields in
    `atol` may differ by that much."""
    worst = None
    for field, want in reference.items():
        got = ours[field]
        if got.shape != want.shape:
            return f"{field}: shape {got.shape} != {want.shape}"
        tolerance = (atol or {}).get(field)
        differs = got != want if tolerance is None else np.abs(got - want) > tolerance
        wrong = np.flatnonzero(np.any(differs.reshape(len(got), -1), axis=1))
        if wrong.size:
            # obs[i] follows step i - 1 (obs[0]: the first reset); the others are by step
            i = wrong[0]
            step = i - 1 if field == "obs" else i
            where = "the first reset" if step < 0 else f"step {step}"
            if worst is None or step < worst[0]:
                worst = (step, f"{where}: {field} {got[i]} != {want[i]}")
    return None if worst is None else worst[1]


def assert_conforms(env, env_id, actions, **kwargs):
    message = first_mismatch(play_port(env, actions), play_reference(env_id, actions, **kwargs))
    assert message is None, f"{env_id} {kwargs}: {message}"


def shortest_path(free, moves, start, goal) -> list[int]:
    """Actions of a shortest path from `start` to `goal` through cells where free [H, W]."""
    previous = {tuple(start): None}
    queue = collections.deque([tuple(start)])
    while queue:
        cell = queue.popleft()
        if cell == tuple(goal):
            break
        for action, (dr, dc) in enumerate(moves):
            nxt = (cell[0] + int(dr), cell[1] + int(dc))
            inside = 0 <= nxt[0] < free.shape[0] and 0 <= nxt[1] < free.shape[1]
            if inside and (free[nxt] or nxt == tuple(goal)) and nxt not in previous:
                previous[nxt] = (cell, action)
                queue.append(nxt)
    path, cell = [], tuple(goal)
    while previous[cell] is not None:
        cell, action = previous[cell]
        path.append(action)
    return path[::-1]


def test_four_room_equals_mo_gymnasium_on_random_actions():
    actions = np.random.default_rng(1).integers(0, 4, RANDOM_STEPS)
    assert_conforms(envs.make("four_room"), "four-room-v0", actions)


def test_four_room_equals_mo_gymnasium_on_walls_shapes_goal_and_time_limit():
    env = four_room.FourRoom()
    tables = env.layout
    start, goal = tables.starts[0], tables.goal
    free = ~tables.wall
    free[tuple(goal)] = False  # paths end at the goal, never pass it
    actions = []
    # every shape by a shortest path from the start, then on to the goal (each an episode);
    # a shortest path to the goal may pass over shapes too
    shapes = np.argwhere(tables.shape_id >= 0)
    for cell in shapes:
        detour = shortest_path(free, four_room.MOVES, start, cell)
        actions += detour + shortest_path(free, four_room.MOVES, cell, goal)
    # off the grid (left and down at the start) and into walls, then the 200-step limit,
    # then an episode that walks back over a collected shape before the goal
    actions += [0, 3] * 100
    to_first = shortest_path(free, four_room.MOVES, start, shapes[0])
    actions += to_first + [3, 1] * 3 + shortest_path(free, four_room.MOVES, shapes[0], goal)
    bumps = [2, 2, 2, 2, 2, 2]  # along row 12 from the start into the wall at column 6
    actions += bumps + shortest_path(free, four_room.MOVES, (12, 5), goal)
    reference = play_reference("four-room-v0", actions)
    assert reference["terminated"].sum() == len(shapes) + 2  # each scripted goal ended one
    assert reference["truncated"].sum() == 1
    message = first_mismatch(play_port(env, actions), reference)
    assert message is None, message


@pytest.mark.parametrize(
    "kwargs", [{}, {"map": "concave"}, {"map": "mirrored"}, {"float_state": True}]
)
def test_deep_sea_treasure_equals_mo_gymnasium(kwargs):
    from mo_gymnasium.envs.deep_sea_treasure import deep_sea_treasure as reference

    env = envs.make("deep_sea_treasure", kwargs)
    ref_kwargs = {}
    if "map" in kwargs:
        maps = {"concave": reference.CONCAVE_MAP, "mirrored": reference.MIRRORED_MAP}
        ref_kwargs["dst_map"] = maps[kwargs["map"]]
    if kwargs.get("float_state"):
        ref_kwargs["float_state"] = True
    np.testing.assert_array_equal(env.sea, reference.DeepSeaTreasure(**ref_kwargs).sea_map)
    rng = np.random.default_rng(2)
    # random steps biased downwards and rightwards reach treasures; uniform ones the limit
    random_actions = np.concatenate(
        [rng.choice(4, RANDOM_STEPS, p=[0.1, 0.4, 0.1, 0.4]), rng.integers(0, 4, RANDOM_STEPS // 4)]
    )
    water = env.sea == 0
    start = deep_sea_treasure.STARTS[env.map]
    treasures = np.argwhere(~water & (env.sea != deep_sea_treasure.FLOOR))
    scripted = []
    for cell in treasures:  # up into the surface, right and back, a shortest path to it
        scripted += [0, 3, 2] + shortest_path(water, deep_sea_treasure.MOVES, start, cell)
    scripted += [0] * 100  # the time limit at the surface
    for actions in (random_actions, scripted):
        reference_trace = play_reference("deep-sea-treasure-v0", actions, **ref_kwargs)
        message = first_mismatch(play_port(env, actions), reference_trace)
        assert message is None, f"{kwargs}: {message}"
    assert reference_trace["terminated"].sum() == len(treasures)
    assert reference_trace["truncated"].sum() == 1
    np.testing.assert_array_equal(
        np.sort(reference_trace["phi"][reference_trace["terminated"], 0]),
        np.sort(env.sea[treasures[:, 0], treasures[:, 1]].astype(np.float32)),
    )


def test_deep_sea_treasure_front_is_mo_gymnasium_front():
    from mo_gymnasium.envs.deep_sea_treasure import deep_sea_treasure as reference

    maps = [("convex", reference.DEFAULT_MAP), ("concave", reference.CONCAVE_MAP)]
    for name, sea in maps + [("mirrored", reference.MIRRORED_MAP)]:
        for gamma in (1.0, 0.99, 0.9):
            np.testing.assert_allclose(
                deep_sea_treasure.DeepSeaTreasure(map=name).pareto_front(gamma),
                np.array(reference.DeepSeaTreasure(dst_map=sea).pareto_front(gamma)),
                rtol=1e-12,
            )


def test_a_mismatch_names_the_step_and_the_field():
    actions = [3, 3, 1]  # right, right, down: open water
    reference = play_reference("deep-sea-treasure-v0", actions)
    ours = play_port(envs.make("deep_sea_treasure"), actions)
    assert first_mismatch(ours, reference) is None
    wrong_phi = jax.tree.map(np.copy, ours)
    wrong_phi["phi"][2, 1] = -2.0
    assert first_mismatch(wrong_phi, reference) == "step 2: phi [ 0. -2.] != [ 0. -1.]"
    wrong_obs = jax.tree.map(np.copy, ours)
    wrong_obs["obs"][3, 0] += 1  # the observation after step 2
    assert first_mismatch(wrong_obs, reference) == "step 2: obs [2. 2.] != [1 2]"


# Minecart step by step: the port's float64 mode computes what MO-Gymnasium computes, with
# its sines and cosines from the C library (the port's tables); the traces agree bit for
# bit on the machines of BENCHMARKS.md. The tolerance admits one float32 ulp (6e-8
# relative, values <= 1.5) in the observations and ore, should a compiler fuse a
# multiply and an add; a real divergence is far larger.
MINECART_ATOL = {"obs": 2e-7, "step_obs": 2e-7, "phi": 2e-7}


def minecart_reference(actions, z=None, seed=0, **kwargs):
    """`play_reference` of minecart-v0; with z [N, 4, 2], mining draws the port's
    normals (the k-th mining of step t yields max(0, mean + std z[t, k]))."""
    from mo_gymnasium.envs.minecart import minecart as reference

    if z is None:
        np.random.seed(seed)  # scipy's draws come from numpy's global generator
        return play_reference("minecart-v0", actions, **kwargs)
    cursor = {"t": -1, "k": 0}

    def mine(self):
        row = z[cursor["t"], cursor["k"]]
        cursor["k"] += 1
        pairs = zip(self.distributions, row, strict=True)
        return [max(0.0, d.mean() + d.std() * float(x)) for d, x in pairs]

    def count(actions):
        for action in actions:
            cursor["t"], cursor["k"] = cursor["t"] + 1, 0
            yield action

    original = reference.Mine.mine
    reference.Mine.mine = mine
    try:
        return play_reference("minecart-v0", count(actions), **kwargs)
    finally:
        reference.Mine.mine = original


def minecart_controller(rng, epsilon: float, laps: int = 60):
    """Actions that drive MO-Gymnasium's cart to a random mine, mine until full or a few
    times, and drive home, `laps` times, with a uniformly random action at rate epsilon.
    Closed loop on the reference's own state (deterministic draws: the means)."""
    from mo_gymnasium.envs.minecart import minecart as reference

    env = mo_gymnasium.make("minecart-v0")
    cart = env.unwrapped.cart
    env.reset(seed=0)
    actions, target, mined = [], rng.integers(5), 0
    original = reference.Mine.mine
    reference.Mine.mine = lambda self: [max(0.0, d.mean()) for d in self.distributions]
    try:
        while laps:
            mine = np.array(minecart.MINES[target][:2])
            goal = mine if mined < 3 and cart.content.sum() < 1.4 else np.zeros(2)
            offset = goal - cart.pos
            turn = (np.degrees(np.arctan2(offset[1], offset[0])) - cart.angle + 180) % 360 - 180
            if rng.random() < epsilon:
                action = int(rng.integers(6))
            elif goal is mine and np.linalg.norm(offset) < 0.1:
                action = minecart.BRAKE if cart.speed > 0 else minecart.MINE
                mined += action == minecart.MINE
            elif abs(turn) > 20:
                action = minecart.RIGHT if turn > 0 else minecart.LEFT
            else:
                action = minecart.ACCELERATE if cart.speed < 0.02 else minecart.NONE
            actions.append(action)
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
                laps, target, mined = laps - 1, rng.integers(5), 0
    finally:
        reference.Mine.mine = original
    return actions


# XLA's default build (LLVM -O3, the fusion emitters), which conftest.py's -O0 replaces.
# The controller's laps, the slide and the random actions below agree in it too; where
# they cannot is in docs/environments.md (a cart pinned in a corner, its speed 1e-17).
DEFAULT_BUILD = {"xla_backend_optimization_level": 3, "xla_cpu_use_fusion_emitters": True}


@pytest.mark.parametrize("incremental, build", [(True, None), (False, None), (True, DEFAULT_BUILD)])
def test_minecart_equals_mo_gymnasium_given_the_same_draws(incremental, build):
    rng = np.random.default_rng(3)
    actions = minecart_controller(rng, epsilon=0.1)
    actions += [minecart.RIGHT] + [minecart.ACCELERATE] * 3 + [minecart.NONE] * 60  # a slide
    actions += list(rng.integers(0, 6, 1000))
    actions += [minecart.BRAKE] + [minecart.LEFT] * 1000  # turning on the spot: the time limit
    inner = mo_gymnasium.make("minecart-v0").unwrapped
    assert inner.capacity == minecart.Minecart().capacity
    assert [(*m.pos, *((d.mean(), d.std()) for d in m.distributions)) for m in inner.mines] == [
        (x, y, *ores) for x, y, *ores in minecart.MINES
    ]
    with jax.enable_x64(True):
        kwargs = {"precision": "float64", "incremental_frame_skip": incremental}
        env = envs.make("minecart", kwargs)
        z = np.asarray(jax.vmap(env.draws)(step_keys(len(actions))))
        ours = play_port(env, actions, build)
    assert z.dtype == np.float64
    reference = minecart_reference(actions, z, incremental_frame_skip=incremental)
    message = first_mismatch(ours, reference, MINECART_ATOL)
    assert message is None, message
    returned = reference["terminated"] & (reference["phi"][:, :2].sum(axis=1) > 0)
    assert returned.sum() >= (40 if incremental else 5)  # laps (or some) brought ore home
    assert reference["truncated"].sum() >= 1
    np.testing.assert_allclose(np.unique(reference["phi"][:, 2]), [-0.22, -0.12, -0.02], atol=1e-7)


def port_returns(env, actions, keys) -> np.ndarray:
    """The port's undiscounted ore [len(keys), K] of `actions` played once per key."""
    params = env.default_params()

    def episode(key):
        _, state = env.reset(key, params)

        def body(state, inputs):
            action, k = inputs
            _, state, ts = env.step(k, state, action, params)
            return state, ts.phi[:-1]

        inputs = (jnp.asarray(actions), jax.random.split(key, len(actions)))
        return jax.lax.scan(body, state, inputs)[1].sum(axis=0)

    return np.asarray(jax.jit(jax.vmap(episode))(keys))


def test_minecart_ore_is_mo_gymnasiums_in_distribution():
    """Ore brought home by a fixed action sequence (to one mine, mining, home), from the
    port (float32, its own keys) and from MO-Gymnasium (its own scipy draws): per mine and
    ore, a two-sample Kolmogorov-Smirnov test at level 1e-4 and means within 4 standard
    errors. The motion does not depend on the draws, so only the yields differ; a correct
    port fails one of the 8 checks with probability below 7e-4, whatever the seeds."""
    scipy_stats = pytest.importorskip("scipy.stats")
    env = envs.make("minecart")
    episodes = 400
    for target in (0, 2):  # ore 0 mostly; both ores, filling the cart (scaling)
        lap = one_lap(target)
        reference = minecart_reference(lap * episodes, seed=target)
        want = reference["phi"][reference["terminated"], :2]
        assert len(want) == episodes  # every lap came home, as it did with the means
        got = port_returns(env, lap, jax.random.split(jax.random.key(target), 4 * episodes))
        for ore in range(2):
            result = scipy_stats.ks_2samp(got[:, ore], want[:, ore])
            assert result.pvalue > 1e-4, (target, ore, result)
            error = np.sqrt(want[:, ore].var() / len(want) + got[:, ore].var() / len(got))
            assert abs(got[:, ore].mean() - want[:, ore].mean()) < 4 * error


def one_lap(target: int) -> list[int]:
    """The controller's actions of one lap to mine `target` and home (deterministic)."""

    class Fixed:
        def integers(self, n):
            return target

        def random(self):
            return 1.0

    return minecart_controller(Fixed(), epsilon=0.0, laps=1)
