"""One random-policy Scavenger episode, saved as a PNG filmstrip; prints its return.

python -m launch.demo [--out=runs/demo/episode.png] [--seed=0]
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from absl import app, flags

from sfagents.envs import filmstrip, scavenger

_OUT = flags.DEFINE_string("out", "runs/demo/episode.png", "Where to write the filmstrip PNG.")
_SEED = flags.DEFINE_integer("seed", 0, "PRNG seed of the episode.")


def random_episode(key: jax.Array, params: scavenger.EnvParams):
    """Runs one episode under the uniform random policy; returns its states and rewards."""
    key_reset, key_actions, key_steps = jax.random.split(key, 3)
    _, state = scavenger.reset(key_reset, params)
    actions = jax.random.randint(key_actions, (params.episode_length,), 0, scavenger.NUM_ACTIONS)

    def body(state, inputs):
        k, a = inputs
        _, state, reward, _, _ = scavenger.step(k, state, a, params)
        return state, (state, reward)

    keys = jax.random.split(key_steps, params.episode_length)
    _, (states, rewards) = jax.lax.scan(body, state, (keys, actions))
    first = jax.tree.map(lambda x: x[None], state)
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), first, states), rewards


def main(argv):
    del argv
    params = scavenger.EnvParams()
    states, rewards = jax.jit(random_episode, static_argnums=1)(jax.random.key(_SEED.value), params)
    frames = [
        scavenger.render(jax.tree.map(lambda x, i=i: np.asarray(x[i]), states))
        for i in range(params.episode_length + 1)
    ]
    filmstrip.save_png(_OUT.value, filmstrip.filmstrip(frames))
    print(
        f"random policy on w={params.w}: return {float(rewards.sum()):+.1f} "
        f"({int((rewards != 0).sum())} pickups); filmstrip: {_OUT.value}"
    )


if __name__ == "__main__":
    app.run(main)
