"""Plain-numpy Scavenger, one environment stepped at a time in Python: the throughput baseline.

The same rules as `sfagents.envs.scavenger` under the reference protocol
(protocol section 1): 11 x 11 arena with the wall cross at x = 0 and y = 0, moves
wrapping modulo 11 and blocked by walls, 10 objects of iid uniform type, no
respawn, the linear task r = phi . w, the egocentric float32 [11, 11, D + 2]
observation, fixed-length episodes and a reset as soon as one ends. It is
written the way a careful numpy user would write a single environment
(precomputed index tables, in-place updates, no per-step allocation beyond
the observation), so the speed-up measured against it is not flattered by a
slow baseline.

`check()` verifies that it agrees with the JAX environment on hand-built
states and on two full episodes started from JAX resets.
"""

from __future__ import annotations

import numpy as np

from sfagents.envs.base import EnvParams
from sfagents.envs.scavenger import ARENA, FREE_CELLS, MOVES, NUM_ACTIONS, WALL, Scavenger

# ROLL[x, y] is the int [11, 11] table of flat cells drawn at each egocentric
# position when the agent is at (x, y): ROLL[x, y][i, j] = ((x + i) % 11) * 11 + (y + j) % 11.
_AR = np.arange(ARENA)
ROLL = (
    ((_AR[:, None, None, None] + _AR[None, None, :, None]) % ARENA) * ARENA
    + (_AR[None, :, None, None] + _AR[None, None, None, :]) % ARENA
).astype(np.intp)
_MOVES = [tuple(int(v) for v in m) for m in MOVES]


class NumpyScavenger:
    """One Scavenger environment (reference protocol, linear task) with auto-reset.

    State: `grid` int8 [11, 11] (0 empty, 1 + k an object of type k), the agent
    `(x, y)`, `counts` int32 [D] and the clock `t`; `obs` is the observation to
    act on (after an episode ends, the first one of the next episode).
    """

    def __init__(
        self,
        env: Scavenger | None = None,
        params: EnvParams | None = None,
        auto_reset: bool = True,
    ):
        env = Scavenger() if env is None else env
        params = env.default_params() if params is None else params
        if env.respawn or env.task != "linear":
            raise ValueError("the numpy baseline implements the reference protocol only")
        self.env = env
        self.auto_reset = auto_reset
        self.num_types = env.num_types
        self.w = np.asarray(params.w, np.float32)
        if self.w.shape != (env.num_types,):
            raise ValueError(f"w of shape {self.w.shape}: the env has {env.num_types} types")
        self.wall_code = env.num_types + 2
        # Codes drawn in channels [type 0..D-1, agent, wall]; the agent code never
        # occurs in the grid, its channel is set at [0, 0] directly.
        self.channel_codes = np.arange(1, env.num_channels + 1, dtype=np.int8)
        self.rng = np.random.default_rng(0)
        self.grid = np.zeros((ARENA, ARENA), np.int8)
        self.codes = np.zeros(ARENA * ARENA, np.int8)  # grid with walls as `wall_code`, flat
        self.counts = np.zeros(env.num_types, np.int32)
        self.x = self.y = 1
        self.t = 0
        self.obs = self.observe()

    # -- state ------------------------------------------------------------------------------------
    def set_state(self, grid, agent, counts, t) -> np.ndarray:
        """Loads a state (e.g. a JAX `State` through np.asarray); returns its observation."""
        self.grid = np.array(grid, np.int8).reshape(ARENA, ARENA)
        self.codes = np.where(WALL, self.wall_code, self.grid).astype(np.int8).ravel()
        self.x, self.y = int(agent[0]), int(agent[1])
        self.counts = np.array(counts, np.int32)
        self.t = int(t)
        self.obs = self.observe()
        return self.obs

    def reset(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Objects placed one by one on uniform free cells, then the agent; returns the obs."""
        if rng is not None:
            self.rng = rng
        n = self.env.num_objects
        # n + 1 distinct walkable cells in random order: the same law as placing
        # them one at a time uniformly among the cells still free.
        cells = self.rng.choice(FREE_CELLS, n + 1, replace=False)
        types = self.rng.integers(0, self.num_types, n)
        grid = np.zeros(ARENA * ARENA, np.int8)
        grid[cells[:n]] = types + 1
        self.grid = grid.reshape(ARENA, ARENA)
        self.codes = np.where(WALL.ravel(), self.wall_code, grid).astype(np.int8)
        self.x, self.y = divmod(int(cells[n]), ARENA)
        self.counts = np.bincount(types, minlength=self.num_types).astype(np.int32)
        self.t = 0
        self.obs = self.observe()
        return self.obs

    def observe(self) -> np.ndarray:
        """float32 [11, 11, D + 2]: position p drawn at (p - agent) mod 11; the agent at [0, 0]."""
        rolled = self.codes[ROLL[self.x, self.y]]
        obs = (rolled[..., None] == self.channel_codes).astype(np.float32)
        obs[0, 0, self.num_types] = 1.0
        return obs

    # -- dynamics ---------------------------------------------------------------------------------
    def step(self, action: int) -> tuple[np.ndarray, float, np.ndarray, bool]:
        """One step; on the episode's last step the env resets itself afterwards.

        Returns:
          obs: float32 [11, 11, D + 2] after the move (on `done`, the episode's
          last one, the bootstrap target; `self.obs` then holds the next
          episode's first); reward: float; phi: float32 [D]; done: bool.
        """
        dx, dy = _MOVES[action]
        x, y = (self.x + dx) % ARENA, (self.y + dy) % ARENA
        if not WALL[x, y]:
            self.x, self.y = x, y
        flat = self.x * ARENA + self.y
        phi = np.zeros(self.num_types, np.float32)
        kind = int(self.codes[flat]) - 1
        if 0 <= kind < self.num_types:  # an object (walls are never reached)
            phi[kind] = 1.0
            self.codes[flat] = 0
            self.grid[self.x, self.y] = 0
            self.counts[kind] -= 1
        r = float(np.dot(phi, self.w))
        self.t += 1
        done = self.t >= self.env.episode_length
        obs = self.observe()
        if done and self.auto_reset:
            self.reset()
        else:
            self.obs = obs
        return obs, r, phi, done


# -- agreement with the JAX environment -----------------------------------------------------------
def _hand_built_cases():
    """(grid, agent, counts, t, action, expected agent) cases covering walls, wrap and pickups."""
    cases = []

    def grid_with(objects):
        g = np.zeros((ARENA, ARENA), np.int8)
        for (x, y), k in objects.items():
            g[x, y] = k + 1
        return g

    objs = {(5, 6): 0, (4, 5): 1, (6, 5): 1, (1, 2): 0, (10, 9): 1, (9, 10): 0, (3, 3): 1}
    g = grid_with(objs)
    counts = np.bincount([k for k in objs.values()], minlength=2).astype(np.int32)
    cases += [
        (g, (5, 5), counts, 0, 0, (5, 6)),  # UP onto a type-0 object
        (g, (5, 5), counts, 7, 1, (5, 4)),  # DOWN onto an empty cell
        (g, (5, 5), counts, 3, 2, (4, 5)),  # LEFT onto a type-1 object
        (g, (5, 5), counts, 48, 3, (6, 5)),  # RIGHT onto a type-1 object
        (g, (1, 1), counts, 0, 1, (1, 1)),  # DOWN into the y = 0 wall: stays
        (g, (1, 1), counts, 0, 2, (1, 1)),  # LEFT into the x = 0 wall: stays
        (g, (1, 1), counts, 0, 0, (1, 2)),  # UP from the corner onto an object
        (g, (10, 10), counts, 0, 0, (10, 10)),  # UP wraps to y = 0, a wall: stays
        (g, (10, 10), counts, 0, 3, (10, 10)),  # RIGHT wraps to x = 0, a wall: stays
        (g, (10, 10), counts, 0, 1, (10, 9)),  # DOWN onto an object in the far corner
        (g, (10, 10), counts, 49, 2, (9, 10)),  # LEFT onto an object, last step (done)
        (g, (3, 4), counts, 49, 1, (3, 3)),  # last step with a pickup
        (np.zeros((ARENA, ARENA), np.int8), (7, 2), np.zeros(2, np.int32), 12, 3, (8, 2)),
    ]
    return cases


def check(num_episodes: int = 2, seed: int = 0, verbose: bool = True) -> None:
    """Asserts that NumpyScavenger and sfagents.envs.scavenger agree; takes about a second.

    Hand-built states: for each (state, action) both environments must give the
    same next agent position, grid, counts, reward, phi, done and observation.
    Then `num_episodes` full episodes from JAX resets under the same random
    actions, state by state; and the numpy reset's invariants.
    """
    import jax

    from sfagents.envs import scavenger, task_params

    jstep = jax.jit(scavenger.step, static_argnames="env")
    jobserve = jax.jit(scavenger.observe, static_argnames="env")
    jreset = jax.jit(scavenger.reset, static_argnames="env")
    key = jax.random.key(seed)
    scav = scavenger.Scavenger()  # reference protocol, linear task

    def compare(sim, params, grid, agent, counts, t, action, expect_agent=None, where=""):
        state = scavenger.State(
            grid=jax.numpy.asarray(grid, jax.numpy.int8),
            agent=jax.numpy.asarray(agent, jax.numpy.int32),
            counts=jax.numpy.asarray(counts, jax.numpy.int32),
            t=jax.numpy.asarray(t, jax.numpy.int32),
        )
        obs0 = sim.set_state(grid, agent, counts, t)
        np.testing.assert_array_equal(obs0, np.asarray(jobserve(state, scav)), f"obs0 {where}")
        j_obs, j_state, j_ts = jstep(key, state, np.int32(action), scav, params)
        j_r, j_phi, j_done = j_ts.reward, j_ts.phi, j_ts.truncated
        assert not bool(j_ts.terminated), where
        n_obs, n_r, n_phi, n_done = sim.step(action)
        n_agent = (sim.x, sim.y)
        j_agent = tuple(int(v) for v in np.asarray(j_state.agent))
        if expect_agent is not None:
            assert j_agent == tuple(expect_agent), f"JAX agent {j_agent} != {expect_agent} {where}"
        assert n_agent == j_agent, f"agent {n_agent} != {j_agent} {where}"
        np.testing.assert_array_equal(sim.grid, np.asarray(j_state.grid), f"grid {where}")
        np.testing.assert_array_equal(sim.counts, np.asarray(j_state.counts), f"counts {where}")
        assert sim.t == int(j_state.t), where
        assert n_r == float(j_r), f"reward {n_r} != {float(j_r)} {where}"
        np.testing.assert_array_equal(n_phi, np.asarray(j_phi), f"phi {where}")
        assert n_done == bool(j_done), f"done {n_done} != {bool(j_done)} {where}"
        np.testing.assert_array_equal(n_obs, np.asarray(j_obs), f"obs {where}")
        assert n_obs.dtype == np.float32 and n_obs.shape == scav.obs_shape
        return j_state

    num_checked = 0
    for params in (scav.default_params(), task_params(scav, (0.25, -1.5))):
        sim = NumpyScavenger(scav, params, auto_reset=False)  # keep the state to compare it
        w = np.asarray(params.w).tolist()
        for i, (g, agent, counts, t, a, expect) in enumerate(_hand_built_cases()):
            compare(sim, params, g, agent, counts, t, a, expect, where=f"case {i} w={w}")
            num_checked += 1

    # Full episodes from JAX resets, same actions, compared after every step.
    params = scav.default_params()
    sim = NumpyScavenger(scav, params, auto_reset=False)
    rng = np.random.default_rng(seed)
    for ep in range(num_episodes):
        _, state = jreset(jax.random.fold_in(key, ep), scav)
        for t in range(scav.episode_length):
            a = int(rng.integers(NUM_ACTIONS))
            s = jax.tree.map(np.asarray, state)
            state = compare(sim, params, s.grid, s.agent, s.counts, s.t, a, where=f"ep {ep} t {t}")
            num_checked += 1
        assert int(state.t) == scav.episode_length

    # Auto-reset: the last step returns the episode's own last obs, then a fresh episode.
    sim = NumpyScavenger(scav, params)
    sim.reset(np.random.default_rng(seed))
    for t in range(scav.episode_length):
        obs, _, _, done = sim.step(int(rng.integers(NUM_ACTIONS)))
        assert done == (t == scav.episode_length - 1)
    assert sim.t == 0 and sim.obs is not obs and sim.obs.sum() == scav.num_objects + 1 + 21
    # The numpy reset: 10 objects on distinct walkable cells, the agent on another.
    for _ in range(20):
        sim.reset()
        assert (sim.grid > 0).sum() == scav.num_objects and not (sim.grid[WALL] > 0).any()
        assert not WALL[sim.x, sim.y] and sim.grid[sim.x, sim.y] == 0
        np.testing.assert_array_equal(sim.counts, np.bincount(sim.grid[sim.grid > 0] - 1, None, 2))
        assert sim.obs[0, 0, scav.num_types] == 1 and sim.obs.sum() == 10 + 1 + 21
    if verbose:
        print(f"numpy baseline agrees with the JAX env on {num_checked} transitions")


if __name__ == "__main__":
    check()
