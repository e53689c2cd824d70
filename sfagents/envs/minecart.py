"""Minecart: a cart that mines two ores and pays for fuel (Abels et al. 2019), as
MO-Gymnasium's `minecart-v0` has it, in JAX; the environment of GPI-LS's headline results.

The authority is MO-Gymnasium 1.3.3, `mo_gymnasium/envs/minecart/minecart.py` with its
`mine_config.json`; `tests/test_mo_gymnasium.py` checks this port against that version:
the physics, mining and fuel step by step given the same ore draws, the draws in
distribution.

The cart lives in the unit square with its base at the corner (0, 0). Five mines hold the
two ores; each mining action at a mine yields max(0, N(mean_k, std_k)) of ore k, scaled
down to what the cart (capacity 1.5) still holds. Actions: 0 mine, 1 turn left (-10
degrees), 2 turn right (+10), 3 accelerate (+0.0075), 4 brake (to a stop), 5 nothing. Each
action is repeated for `frame_skip` = 4 frames (with `incremental_frame_skip`: the action
and one move per frame; without: once, a turn or acceleration 4 times as large, or four
minings each with its own draw, then four moves). A cart
that hits a border at an angle slides along it and turns 10 degrees. The episode ends
(terminated) when the cart, having left the base, comes back within 0.15 of it: then
phi holds the ore it brought; phi's last entry is the fuel of every step (-0.02, -0.12
when accelerating, -0.22 when mining). The time limit is 1000 steps.

Observation: float32 [7] = (x, y, speed, sin angle, cos angle, ore_0 / capacity,
ore_1 / capacity).

Precision: MO-Gymnasium moves the cart in float64, and its rules test floats for equality
(a cart slides along a border only when a coordinate is exactly 0 or 1), so a float32
trajectory that ends 1e-8 short of a border in float64 clips onto it in float32 and
slides: the two part ways at such moments, a few times in a thousand steps. The default
`precision="float32"` is what training runs (its statistics agree with MO-Gymnasium's:
the tests); `precision="float64"`, under `jax.enable_x64(True)`, computes as MO-Gymnasium
does, and agrees with it step by step (the tests). Observations and phi are float32 either
way.

The draws: each step draws `draws(key)` = standard normals [frame_skip, ore kinds] (a
step mines at most frame_skip times), the k-th mining of the step using row k, so a test
can give MO-Gymnasium the same ones.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs import base

MINE, LEFT, RIGHT, ACCELERATE, BRAKE, NONE = range(6)
EPS_SPEED = 0.001  # below it the cart stands still
ROTATION = 10.0  # degrees per turn
ACCELERATION = 0.0075
MAX_SPEED = 1.0
MINE_RADIUS = 0.14
BASE_RADIUS = 0.15
FUEL_IDLE, FUEL_ACCELERATE, FUEL_MINE = -0.005, -0.025, -0.05  # per frame
START_ANGLE = 45.0

# The cart faces multiples of 5 degrees (45 plus turns of 10), and turns after slides leave
# the angle unwrapped, within a turn or two of [0, 360). Its sines and cosines come from
# these tables, computed by the C library with MO-Gymnasium's expressions (a * pi / 180
# for the motion, radians(a) for the observation), so float64 motion is MO-Gymnasium's to
# the bit and no trigonometry runs in the program.
ANGLES = np.arange(-720, 721, 5)
MOTION_COS = np.array([math.cos(a * math.pi / 180) for a in ANGLES])
MOTION_SIN = np.array([math.sin(a * math.pi / 180) for a in ANGLES])
OBS_COS = np.array([math.cos(math.radians(a)) for a in ANGLES])
OBS_SIN = np.array([math.sin(math.radians(a)) for a in ANGLES])


def _lookup(table: np.ndarray, angle: jax.Array) -> jax.Array:
    """table's entry for `angle` (a multiple of 5 degrees in [-720, 720]), in its dtype."""
    index = jnp.clip(jnp.round((angle - ANGLES[0]) / 5).astype(jnp.int32), 0, len(ANGLES) - 1)
    return jnp.asarray(table, angle.dtype)[index]


# (x, y, (mean, std) of ore 0, (mean, std) of ore 1) of each mine: mine_config.json.
MINES = (
    (0.16, 0.84, (0.2, 0.05), (0.0, 0.05)),
    (0.5, 0.84, (0.15, 0.05), (0.1, 0.05)),
    (0.84, 0.84, (0.2, 0.05), (0.2, 0.05)),
    (0.84, 0.5, (0.1, 0.05), (0.15, 0.05)),
    (0.84, 0.16, (0.0, 0.05), (0.2, 0.05)),
)


class State(NamedTuple):
    """Attributes (floats in the environment's `dtype`): position [2]; speed []; angle []
    in degrees (not wrapped after a slide, as in MO-Gymnasium); content [K] ore carried;
    departed: bool [] the cart has left the base; t: int32 [] steps taken."""

    position: jax.Array
    speed: jax.Array
    angle: jax.Array
    content: jax.Array
    departed: jax.Array
    t: jax.Array


@dataclasses.dataclass(frozen=True)
class Minecart(base.Environment):
    """Attributes: episode_length (1000); frame_skip (4); incremental_frame_skip (True);
    capacity (1.5); mines: (x, y, (mean, std) per ore) per mine (`MINES`); precision:
    "float32" or "float64" (module docstring)."""

    episode_length: int = 1000
    frame_skip: int = 4
    incremental_frame_skip: bool = True
    capacity: float = 1.5
    mines: tuple = MINES
    precision: str = "float32"

    num_actions = 6
    obs_shape = (7,)

    def __post_init__(self):
        fail = functools.partial(base.fail, "Minecart")
        for field in ("episode_length", "frame_skip"):
            base.check_count("Minecart", field, getattr(self, field))
        if not isinstance(self.incremental_frame_skip, bool):
            fail("incremental_frame_skip", self.incremental_frame_skip, "must be true or false")
        if isinstance(self.capacity, bool) or not self.capacity > 0:
            fail("capacity", self.capacity, "must be a number > 0")
        mines = tuple(
            (float(m[0]), float(m[1]), *((float(a), float(b)) for a, b in m[2:]))
            for m in self.mines
        )
        if not mines or len({len(m) for m in mines}) != 1 or len(mines[0]) < 3:
            fail("mines", self.mines, "allowed one (x, y, (mean, std), ...) per mine, ores alike")
        object.__setattr__(self, "mines", mines)
        if self.precision not in ("float32", "float64"):
            fail("precision", self.precision, "allowed 'float32' or 'float64'")
        if self.precision == "float64" and not jax.config.jax_enable_x64:
            fail("precision", self.precision, "float64 needs JAX's 64-bit mode (jax.enable_x64)")

    @property
    def dtype(self):
        """The dtype of the cart's state and of the mining arithmetic."""
        return jnp.dtype(self.precision)

    @property
    def num_ores(self) -> int:
        return len(self.mines[0]) - 2

    @property
    def num_features(self) -> int:
        return self.num_ores + 1

    def _tables(self):
        """Mine positions [M, 2], ore means [M, K] and stds [M, K], in `dtype`."""
        position = np.array([m[:2] for m in self.mines])
        mean = np.array([[d[0] for d in m[2:]] for m in self.mines])
        std = np.array([[d[1] for d in m[2:]] for m in self.mines])
        return tuple(jnp.asarray(a, self.dtype) for a in (position, mean, std))

    def observe(self, state: State) -> jax.Array:
        return jnp.concatenate(
            [
                state.position,
                state.speed[None],
                _lookup(OBS_SIN, state.angle)[None],
                _lookup(OBS_COS, state.angle)[None],
                state.content / self.capacity,
            ]
        ).astype(jnp.float32)

    def reset(self, key: jax.Array, params: base.EnvParams) -> tuple[jax.Array, State]:
        """At the base, still, facing 45 degrees, empty."""
        state = State(
            position=jnp.zeros((2,), self.dtype),
            speed=jnp.zeros((), self.dtype),
            angle=jnp.asarray(START_ANGLE, self.dtype),
            content=jnp.zeros((self.num_ores,), self.dtype),
            departed=jnp.zeros((), bool),
            t=jnp.zeros((), jnp.int32),
        )
        return self.observe(state), state

    def draws(self, key: jax.Array) -> jax.Array:
        """[frame_skip, K] in `dtype`: the standard normals one step may mine with."""
        return jax.random.normal(key, (self.frame_skip, self.num_ores), self.dtype)

    def step(self, key, state: State, action, params: base.EnvParams):
        """One action, repeated over `frame_skip` frames (module docstring).

        Returns: obs float32 [7]; the new `State`; `TimeStep` with phi = (ore_0, ore_1,
        fuel) float32 [3] and reward phi . w.
        """
        z = self.draws(key)
        frames, per_frame = (
            (self.frame_skip, 1) if self.incremental_frame_skip else (1, self.frame_skip)
        )
        fuel = jnp.float32(FUEL_IDLE * self.frame_skip)
        fuel = fuel + jnp.where(action == ACCELERATE, FUEL_ACCELERATE * self.frame_skip, 0.0)
        fuel = fuel + jnp.where(action == MINE, FUEL_MINE * self.frame_skip, 0.0)

        def frame(_, carry):
            state, ore, used, ended, stopped = carry
            acted, used_acted = self._act(state, action, per_frame, z, used)
            moved = acted
            for _ in range(per_frame):
                moved = _move(moved)
            home = jnp.linalg.norm(moved.position) < BASE_RADIUS
            arrive = home & moved.departed
            ore_after = ore + jnp.where(arrive, moved.content.astype(jnp.float32), 0.0)
            moved = moved._replace(
                content=jnp.where(arrive, 0.0, moved.content), departed=moved.departed | ~home
            )
            # a whole frame, unless the episode ended on an earlier one: then MO-Gymnasium
            # applies the action once more and stops
            whole = ~stopped & ~ended
            state = jax.tree.map(
                lambda m, a, s: jnp.where(whole, m, jnp.where(stopped, s, a)), moved, acted, state
            )
            ore = jnp.where(whole, ore_after, ore)
            used = jnp.where(stopped, used, used_acted)
            return state, ore, used, ended | (whole & arrive), stopped | ended

        zeros = jnp.zeros((self.num_ores,), jnp.float32)
        carry = (state, zeros, jnp.int32(0), jnp.zeros((), bool), jnp.zeros((), bool))
        state, ore, _, ended, _ = jax.lax.fori_loop(0, frames, frame, carry)
        state = state._replace(t=state.t + 1)
        phi = jnp.concatenate([ore, fuel[None]])
        out = base.TimeStep(
            reward=phi @ params.w,
            phi=phi,
            terminated=ended,
            truncated=state.t >= self.episode_length,
        )
        return self.observe(state), state, out

    def _act(self, state: State, action, repeats: int, z, used):
        """The action's own effect in one frame (`repeats` times its size without
        incremental frame skip); mining draws row `used` of z. Returns (state, used)."""
        angle = state.angle + jnp.where(action == LEFT, -ROTATION * repeats, 0.0)
        angle = angle + jnp.where(action == RIGHT, ROTATION * repeats, 0.0)
        angle = jnp.where((action == LEFT) | (action == RIGHT), jnp.mod(angle, 360.0), angle)
        speed = jnp.where(
            action == ACCELERATE,
            jnp.clip(state.speed + ACCELERATION * repeats, 0.0, MAX_SPEED),
            state.speed,
        )
        speed = jnp.where(action == BRAKE, jnp.clip(speed - 1.0 * repeats, 0.0, MAX_SPEED), speed)
        content = state.content
        for _ in range(repeats):
            content, used = self._mine(state.position, state.speed, content, action, z, used)
        return state._replace(angle=angle, speed=speed, content=content), used

    def _mine(self, position, speed, content, action, z, used):
        """One mining attempt: at the nearest mine, if within reach and standing still."""
        mine_position, mean, std = self._tables()
        distance = jnp.linalg.norm(mine_position - position, axis=1)
        nearest = jnp.argmin(distance)
        draws = (action == MINE) & (speed < EPS_SPEED) & (distance[nearest] <= MINE_RADIUS)
        mined = jnp.maximum(0.0, mean[nearest] + std[nearest] * z[used])
        free = self.capacity - jnp.sum(content)
        total = jnp.sum(mined)
        mined = jnp.where(total > free, mined * (free / total), mined)
        content = jnp.where(draws, content + mined, content)
        return content, used + draws.astype(jnp.int32)


def _move(state: State) -> State:
    """One frame of motion: slide along a border it hits at an angle, clip to the square."""
    vx = state.speed * _lookup(MOTION_COS, state.angle)
    vy = state.speed * _lookup(MOTION_SIN, state.angle)
    x, y = state.position
    turn = jnp.zeros((), state.speed.dtype)
    along_y = (y != 0) & (y != 1) & (jnp.abs(vy) > EPS_SPEED)
    turn = turn + jnp.where(along_y & (x == 1) & (vx > 0), jnp.copysign(ROTATION, vy), 0.0)
    turn = turn - jnp.where(along_y & (x == 0) & (vx < 0), jnp.copysign(ROTATION, vy), 0.0)
    along_x = (x != 0) & (x != 1) & (jnp.abs(vx) > EPS_SPEED)
    turn = turn - jnp.where(along_x & (y == 1) & (vy > 0), jnp.copysign(ROTATION, vx), 0.0)
    turn = turn + jnp.where(along_x & (y == 0) & (vy < 0), jnp.copysign(ROTATION, vx), 0.0)
    position = jnp.clip(state.position + jnp.stack([vx, vy]), 0.0, 1.0)
    moving = state.speed >= EPS_SPEED
    return state._replace(
        position=jnp.where(moving, position, state.position),
        speed=jnp.where(moving, jnp.linalg.norm(state.position - position), state.speed),
        angle=jnp.where(moving, state.angle + turn, state.angle),
    )
