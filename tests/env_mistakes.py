"""A small environment with one mistake at a time (`make(mistake=...)`), for the checks
`envs.make` runs when it builds an environment (`sfagents/envs/checks.py`)."""

import dataclasses

import jax.numpy as jnp

from sfagents.envs import Environment, TimeStep


@dataclasses.dataclass(frozen=True)
class Walk(Environment):
    """Walk right on a line of 4 cells; phi = (at the end, moved left)."""

    mistake: str = "none"
    episode_length: int = 5
    num_actions = 2
    num_features = 2

    @property
    def obs_shape(self):
        return (3,) if self.mistake == "obs_shape" else (4,)

    def reset(self, key, params):
        return jnp.zeros((4,), jnp.float32).at[0].set(1.0), (jnp.int32(0), jnp.int32(0))

    def step(self, key, state, action, params):
        x, t = state
        x = jnp.clip(x + 2 * action - 1, 0, 3)
        obs = jnp.zeros((4,), jnp.float32).at[x].set(1.0)
        phi = jnp.stack([x == 3, action == 0]).astype(jnp.float32)
        if self.mistake == "phi":
            phi = phi[:1]
        if self.mistake == "obs_changes":
            obs = obs[:2]
        if self.mistake == "state":
            t = t.astype(jnp.float32)
        reward = jnp.sum(phi)  # (not phi . w: the mistake below is caught by the checks)
        out = TimeStep(reward, phi, x == 3, t + 1 >= self.episode_length)
        if self.mistake == "gym":
            return obs, out.reward, out.terminated, out.truncated, {}
        return obs, (x, t + 1), out


class NotADataclass(Walk.__mro__[1]):
    episode_length = 5
    num_actions = 2
    num_features = 2
    obs_shape = (4,)

    def reset(self, key, params):
        return Walk().reset(key, params)

    def step(self, key, state, action, params):
        return Walk().step(key, state, action, params)


def make(mistake: str = "none"):
    if mistake == "class":
        return NotADataclass()
    if mistake == "raises":
        raise RuntimeError("the map file is missing")
    return Walk(mistake=mistake)
