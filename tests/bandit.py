"""A one-step bandit with vector rewards: action a ends the episode with phi = POINTS[a], so
the value vector of the policy that always takes a is POINTS[a] (at any discount), and
the convex coverage set is the points on the upper-right hull. Used by the library-building
tests as a problem whose exact answer is known and which the SF agent learns in seconds."""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfagents.envs import Environment, TimeStep

# Three points on the convex hull (the CCS) and two that no w prefers.
POINTS = np.array([[1.0, 0.0], [0.6, 0.8], [0.0, 1.0], [0.4, 0.4], [0.5, 0.55]], np.float32)
CCS = POINTS[:3]


class State(NamedTuple):
    t: jax.Array  # int32 []


@dataclasses.dataclass(frozen=True)
class Bandit(Environment):
    episode_length: int = 1

    num_actions = len(POINTS)
    num_features = 2
    obs_shape = (1,)
    step_uses_key = False

    def reset(self, key, params):
        return jnp.ones((1,), jnp.float32), State(jnp.int32(0))

    def step(self, key, state, action, params):
        phi = jnp.asarray(POINTS)[action]
        out = TimeStep(
            reward=phi @ params.w,
            phi=phi,
            terminated=jnp.bool_(True),
            truncated=state.t + 1 >= self.episode_length,
        )
        return jnp.ones((1,), jnp.float32), State(state.t + 1), out


def make_env():
    return Bandit()
