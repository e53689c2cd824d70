"""The Resource Gathering port against MO-Gymnasium 1.3.3's `resource-gathering-v0`.

Step by step: MO-Gymnasium's environment (with its TimeLimit) plays episodes with its
generator replaced by the port's draws (the u of each step, `ResourceGathering.draws`), and
the port plays the same actions with the keys those draws came from; every observation,
phi, termination and truncation must be equal. In distribution: each side with its own
randomness, the attack rate on enemy cells. The known front: MO-Gymnasium's
`pareto_front(gamma)` against exact expected returns of scripted paths and exact optimal
values, both computed from the port's transitions and the attack probability.
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
mo_gymnasium = pytest.importorskip("mo_gymnasium")
pytestmark = pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")

import test_mo_gymnasium  # noqa: E402

from sfagents import envs  # noqa: E402
from sfagents.envs import resource_gathering as rg  # noqa: E402

ENV_ID = "resource-gathering-v0"
LETTERS = "UDLR"  # the actions 0..3


def path(letters: str) -> list[int]:
    return [LETTERS.index(x) for x in letters]


# Scripted episodes from home (4, 2), each ending at home unless an enemy kills the agent
# (or, the last, at the time limit). The gold is at (0, 2), the gem at (1, 4), the enemies
# at (1, 2) and (0, 3).
PATHS = {
    "gem": "RRUUU" + "DDDLL",  # 10 steps, no enemy
    "gold": "LUUUUR" + "LDDDDR",  # 12 steps, no enemy
    "gold_through_e1_twice": "UUUU" + "DDDD",  # 8 steps
    "gold_through_e1_once": "LUUUUR" + "DDDD",  # 10 steps, E1 on the way back
    "both_through_both": "RRUUU" + "ULL" + "DDDD",  # 12 steps: gem, E2, gold, E1
    "both_through_e2": "RRUUU" + "ULL" + "LDDDDR",  # 14 steps: gem, E2, gold
    "both_safe": "LUUUUR" + "LDDRRRU" + "DDDLL",  # 18 steps, no enemy
    # every border bumped (bottom, left, top, right, bottom), E2 crossed, both resources
    "borders": "LL" + "DL" + "UUUU" + "U" + "RRRR" + "R" + "DDDD" + "D" + "LL",
    "stay_home": "D",  # off the map at home: home again, the episode ends with phi = 0
    "camp_on_e2": "RRUUUUL" + "U" * 93,  # standing on E2, a draw a step: death or the limit
    "time_limit": "LLUUUU" + "UL" * 50,  # wandering in the corner (0, 0) to the limit
}


class Draws:
    """A stand-in for MO-Gymnasium's generator: `random()` returns the port's u of the
    current step (`cursor["t"]`), and records the steps at which it was asked."""

    def __init__(self, u):
        self.u = u
        self.cursor = {"t": -1}
        self.asked = []

    def random(self):
        t = self.cursor["t"]
        self.asked.append(t)
        return float(self.u[t])


def play_reference(scripts, u=None, seed=0):
    """MO-Gymnasium's trace of `scripts` (lists of actions): each script plays until its
    actions run out or its episode ends (then the rest is skipped and the environment
    resets); the next script goes on from there. With u [N], the attacks of step t draw
    u[t]; without, MO-Gymnasium's own generator seeded `seed`.

    Returns (trace, actions played, steps at which MO-Gymnasium drew); the trace's obs
    [N+1] holds the first reset's, then each step's or the next reset's where the episode
    ended (step_obs: each step's own), with phi [N, 3], terminated and truncated [N]."""
    env = mo_gymnasium.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    draws = None
    if u is not None:
        draws = Draws(u)
        env.unwrapped.np_random = draws
    trace = {k: [] for k in ("obs", "step_obs", "phi", "terminated", "truncated")}
    trace["obs"].append(obs)
    played = []
    for script in scripts:
        for action in script:
            if draws is not None:
                draws.cursor["t"] = len(played)
            played.append(action)
            obs, phi, terminated, truncated, _ = env.step(action)
            for field, value in zip(
                ("step_obs", "phi", "terminated", "truncated"),
                (obs, phi, terminated, truncated),
                strict=True,
            ):
                trace[field].append(value)
            if terminated or truncated:
                obs, _ = env.reset()
            trace["obs"].append(obs)
            if terminated or truncated:
                break
    trace = {k: np.asarray(v) for k, v in trace.items()}
    return trace, played, (np.asarray(draws.asked, int) if draws else None)


def step_keys(n: int) -> jax.Array:
    return jax.random.split(jax.random.key(0), n)


def play_port(env, actions, keys) -> dict:
    """The port's trace of `actions` (fields of `play_reference`), step t with keys[t]."""
    return test_mo_gymnasium.play_port(env, actions, keys=keys)


def first_mismatch(ours: dict, reference: dict) -> str | None:
    """'step i: field ours != reference' for the earliest difference, or None."""
    worst = None
    for field, want in reference.items():
        got = ours[field]
        if got.shape != want.shape:
            return f"{field}: shape {got.shape} != {want.shape}"
        wrong = np.flatnonzero(np.any((got != want).reshape(len(got), -1), axis=1))
        if wrong.size:
            i = wrong[0]
            step = i - 1 if field == "obs" else i  # obs[i] follows step i - 1
            if worst is None or step < worst[0]:
                worst = (step, f"step {step}: {field} {got[i]} != {want[i]}")
    return None if worst is None else worst[1]


def on_enemy(step_obs) -> np.ndarray:
    """bool [N]: the step ended on an enemy cell."""
    cells = np.asarray(step_obs)[:, None, :2]
    return (cells == rg.ENEMIES[None]).all(-1).any(-1)


def assert_conforms(scripts, n_keys):
    """Plays `scripts` through MO-Gymnasium given the port's draws, then the port; returns
    the reference trace."""
    env = rg.ResourceGathering()
    keys = step_keys(n_keys)
    u = np.asarray(jax.vmap(env.draws)(keys))
    assert u.dtype == np.float32
    reference, actions, asked = play_reference(scripts, u)
    assert len(actions) <= n_keys
    message = first_mismatch(play_port(env, actions, keys[: len(actions)]), reference)
    assert message is None, message
    # MO-Gymnasium draws exactly on the steps that end on an enemy, once each
    np.testing.assert_array_equal(asked, np.flatnonzero(on_enemy(reference["step_obs"])))
    return reference


def test_equals_mo_gymnasium_on_random_actions():
    actions = np.random.default_rng(1).integers(0, 4, 4000)
    reference = assert_conforms([[int(a)] for a in actions], 4000)
    killed = reference["phi"][:, 0] == -1
    assert killed.sum() >= 10 and (reference["phi"][:, 1:] == 1).any(axis=0).all()


def test_equals_mo_gymnasium_on_scripted_paths_and_enemies():
    repeats = 25  # the risky paths die at both enemies, and survive too
    scripts = [path(letters) for letters in PATHS.values() for _ in range(repeats)]
    reference = assert_conforms(scripts, 12_000)
    ends = reference["terminated"] | reference["truncated"]
    assert ends.sum() == len(scripts)  # every script ended its own episode
    assert reference["truncated"].sum() >= repeats  # the time-limit path (and camping)
    killed = reference["phi"][:, 0] == -1
    cells = {tuple(c) for c in reference["step_obs"][killed, :2]}
    assert cells == {tuple(c) for c in rg.ENEMIES}  # deaths at both enemies
    both = reference["terminated"] & (reference["phi"][:, 1:] == 1).all(axis=1)
    assert both.sum() >= 3 * repeats  # the safe path and the borders, and survivors
    assert (ends & (reference["phi"] == 0).all(axis=1)).sum() >= repeats  # staying home


def test_attack_rate_is_mo_gymnasiums_in_distribution():
    """The 8-step path through E1 to the gold and back, played to its end or a death:
    attacks per step on an enemy, MO-Gymnasium's own generator against the port's keys.
    Each step on an enemy is an independent draw, so the rate is a binomial proportion
    with standard error sqrt(0.09 / steps): about 0.0034 for MO-Gymnasium's ~7,600 steps,
    0.0015 for the port's ~38,000. The tolerance, 4.5 standard errors (of each rate from
    0.1 and of their difference), fails a correct port with probability below 1e-5 per
    check; a port attacking at 0.12 instead of 0.1 is 13 of its standard errors off."""
    env = rg.ResourceGathering()
    lap = path(PATHS["gold_through_e1_twice"])
    reference, _, _ = play_reference([lap] * 4000, seed=3)
    ref_visits = on_enemy(reference["step_obs"]).sum()
    ref_attacks = (reference["phi"][:, 0] == -1).sum()

    params = env.default_params()

    def episode(key):
        def body(carry, inputs):
            state, alive = carry
            action, k = inputs
            obs, state, ts = env.step(k, state, action, params)
            visit = alive & (state.cell[None] == jnp.asarray(rg.ENEMIES)).all(-1).any()
            attack = alive & (ts.phi[0] == -1)
            return (state, alive & ~ts.terminated), (visit, attack)

        state = env.reset(key, params)[1]
        inputs = (jnp.asarray(lap), jax.random.split(key, len(lap)))
        _, (visit, attack) = jax.lax.scan(body, (state, jnp.bool_(True)), inputs)
        return visit.sum(), attack.sum()

    visits, attacks = jax.jit(jax.vmap(episode))(jax.random.split(jax.random.key(5), 20_000))
    port_visits, port_attacks = int(visits.sum()), int(attacks.sum())
    p_ref, p_port = ref_attacks / ref_visits, port_attacks / port_visits
    se_ref = np.sqrt(0.09 / ref_visits)
    se_port = np.sqrt(0.09 / port_visits)
    assert abs(p_ref - 0.1) < 4.5 * se_ref, (p_ref, ref_visits)
    assert abs(p_port - 0.1) < 4.5 * se_port, (p_port, port_visits)
    assert abs(p_port - p_ref) < 4.5 * np.hypot(se_ref, se_port), (p_port, p_ref)


# The known front. MO-Gymnasium's `pareto_front(gamma)` is a hand computation: six paths'
# expected returns, the non-dominated ones kept. Two independent computations from the
# port's own transitions (which the tests above hold to MO-Gymnasium's) and the attack
# probability: (1) the exact expected return of each scripted path, branching on every
# attack, so each front point must be one path's; (2) exact optimal values V*(w) by value
# iteration over all 100 states (cell, gold, gem) for the 100-step episode, which is the
# support function of the convex coverage set, so max over the paths of w . return must
# equal V*(w) for every w: nothing better than the scripted paths exists. The second shows
# MO-Gymnasium's list incomplete: the 18-step path that meets no enemy ("both_safe") is
# optimal for many w at gamma 0.99 (and dominates a point of the list), and is missing.
GAMMAS = (0.9, 0.99, 1.0)


def expected_phi(env, letters: str) -> np.ndarray:
    """float64 [n, 3]: the expected phi of each step n of playing `letters` from home until
    home, death or its end, branching on every attack (its probability the env's)."""
    params = env.default_params()
    step = jax.jit(env.step_given)
    state = env.reset(jax.random.key(0), params)[1]
    alive, rows = 1.0, []
    p = env.attack_probability
    for action in path(letters):
        _, _, attacked = step(jnp.float32(0.0), state, action, params)  # u = 0: attacked
        _, state, spared = step(jnp.float32(1.0), state, action, params)  # u = 1: spared
        outcomes = ((p, attacked), (1 - p, spared))
        rows.append(alive * sum(q * np.asarray(ts.phi, np.float64) for q, ts in outcomes))
        alive *= sum(q * (1 - float(ts.terminated)) for q, ts in outcomes)
        if spared.terminated:
            break
    return np.array(rows)


def discounted(rows: np.ndarray, gamma: float) -> np.ndarray:
    """[3]: sum over steps n = 1, 2, ... of gamma^(n-1) rows[n-1]."""
    return gamma ** np.arange(len(rows)) @ rows


def optimal_values(env, ws: np.ndarray, gamma: float) -> np.ndarray:
    """float64 [K]: V*(w) at home over the episode of `episode_length` steps for each task
    of ws [K, 3], by value iteration on the transitions `step_given` gives at u = 0 (an
    enemy attacks) and u = 1 (none does), weighted by the attack probability."""
    params = env.default_params()

    def outcome(state, action, u):
        _, nxt, ts = env.step_given(u, state, action, params)
        return env.state_index(nxt), ts.phi, ts.terminated

    table = jax.vmap(jax.vmap(jax.vmap(outcome, (None, None, 0)), (None, 0, None)), (0, None, None))
    states = env.enumerate_states()
    nxt, phi, term = map(np.asarray, jax.jit(table)(states, jnp.arange(4), jnp.array([0.0, 1.0])))
    np.testing.assert_array_equal(jax.vmap(env.state_index)(states), np.arange(len(nxt)))
    p = env.attack_probability
    prob = np.array([p, 1 - p])[None, None, :, None]  # [S, A, outcome, K]
    reward = phi.astype(np.float64) @ ws.T  # [S, A, 2, K]
    keep = (gamma * (1.0 - term))[..., None]
    value = np.zeros((len(nxt), len(ws)))
    for _ in range(env.episode_length):
        value = np.max(np.sum(prob * (reward + keep * value[nxt]), axis=2), axis=1)
    (start,) = np.asarray(jax.vmap(env.state_index)(env.start_states()))
    return value[start]


def test_front_points_are_scripted_paths_and_the_paths_are_optimal():
    env = rg.ResourceGathering()
    reference = mo_gymnasium.make(ENV_ID).unwrapped
    rng = np.random.default_rng(0)
    # tasks on the simplex (the death's entry weighs its -1), its corners and edges
    ws = np.concatenate([rng.dirichlet(np.ones(3), 200), np.eye(3), [[0, 0.5, 0.5]]])
    rows = {name: expected_phi(env, letters) for name, letters in PATHS.items()}
    for gamma in GAMMAS:
        returns = {name: discounted(r, gamma) for name, r in rows.items()}
        front = np.asarray(reference.pareto_front(gamma), np.float64)
        for point in front:  # each a scripted path's exact expected return
            gaps = [np.abs(point - r).max() for r in returns.values()]
            assert min(gaps) < 1e-12, (gamma, point, returns)
        best = np.max(ws @ np.array(list(returns.values())).T, axis=1)
        optimal = optimal_values(env, ws, gamma)
        np.testing.assert_allclose(optimal, best, atol=1e-6, err_msg=f"gamma={gamma}")
        # MO-Gymnasium's front misses the safe path of both resources where it is optimal
        front_best = np.max(ws @ front.T, axis=1)
        missing = optimal - front_best > 1e-6
        if gamma == 0.9:
            assert not missing.any()  # there its front holds the convex coverage set
        else:
            assert missing.mean() > 0.3, (gamma, missing.mean())
            safe = ws[missing] @ returns["both_safe"]
            np.testing.assert_allclose(optimal[missing], safe, atol=1e-6)
            dominated = np.all(returns["both_safe"] >= front, axis=1)
            assert dominated.sum() == (1 if gamma == 0.99 else len(front)), (gamma, front)
    np.testing.assert_allclose(discounted(rows["both_safe"], 1.0), [0, 1, 1])  # gamma 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"episode_length": 0}, "ResourceGathering.episode_length=0 is invalid: must be an int"),
        ({"episode_length": 2.5}, "ResourceGathering.episode_length=2.5 is invalid"),
        ({"attack_probability": 1.5}, "ResourceGathering.attack_probability=1.5 is invalid"),
        ({"attack_probability": -0.1}, "attack_probability=-0.1 is invalid: must be a number"),
        ({"attack_probability": "0.1"}, "ResourceGathering.attack_probability='0.1' is invalid"),
        ({"attack_probability": True}, "ResourceGathering.attack_probability=True is invalid"),
        ({"attack_probability": float("nan")}, "ResourceGathering.attack_probability=nan"),
    ],
)
def test_a_bad_argument_is_one_line_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as raised:
        rg.ResourceGathering(**kwargs)
    assert message in str(raised.value)
    assert "\n" not in str(raised.value)
    # through `envs.make` (an entry point until it is a built-in): anchored on the config
    field = next(iter(kwargs))
    with pytest.raises(envs.EnvError) as raised:
        envs.make("sfagents.envs.resource_gathering:ResourceGathering", kwargs)
    assert str(raised.value).startswith(f"env.kwargs.{field}=")
    assert "\n" not in str(raised.value)


def test_declares_the_protocol():
    env = envs.make("sfagents.envs.resource_gathering:ResourceGathering")
    assert env == rg.ResourceGathering() and env.episode_length == 100  # MO-Gymnasium's limit
    spec = mo_gymnasium.make(ENV_ID).spec
    assert spec.max_episode_steps == env.episode_length
    inner = mo_gymnasium.make(ENV_ID).unwrapped
    assert inner.observation_space.shape == env.obs_shape
    assert inner.action_space.n == env.num_actions and inner.reward_dim == env.num_features
    letters = {"R1": "G", "R2": "D", "E1": "E", "E2": "E", "H": "H", " ": " "}
    assert ["".join(letters[x] for x in row) for row in inner.map] == list(rg.MAP)
    np.testing.assert_array_equal(inner.initial_pos, rg.HOME)
    assert envs.make("sfagents.envs.resource_gathering:ResourceGathering", env.spec()) == env
    assert env.with_episode_length(7).episode_length == 7
    hash(env)
    # batched, jitted: float32 observations that the uint8 buffers hold exactly
    keys = jax.random.split(jax.random.key(0), 64)
    params = env.default_params()
    obs, state = jax.vmap(env.reset, (0, None))(keys, params)
    actions = jnp.arange(64) % env.num_actions
    obs, _, ts = jax.jit(jax.vmap(env.step, (0, 0, 0, None)))(keys, state, actions, params)
    assert obs.shape == (64, *env.obs_shape) and obs.dtype == ts.phi.dtype == jnp.float32
    assert ts.phi.shape == (64, env.num_features) and ts.reward.dtype == jnp.float32
    np.testing.assert_array_equal(obs, np.asarray(obs).astype(env.obs_dtype))
