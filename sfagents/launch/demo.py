"""One random-policy Scavenger episode, saved as a PNG filmstrip; prints its return.

python -m launch.demo [--out=runs/demo/episode.png] [--seed=0]
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from absl import app, flags

from sfagents.envs import base, filmstrip, scavenger

_OUT = flags.DEFINE_string("out", "runs/demo/episode.png", "Where to write the filmstrip PNG.")
_SEED = flags.DEFINE_integer("seed", 0, "PRNG seed of the episode.")


def random_episode(key: jax.Array, env: scavenger.Scavenger, params: base.EnvParams):
    """Runs one episode under the uniform random policy; returns its states and rewards."""
    key_reset, key_actions, key_steps = jax.random.split(key, 3)
    _, state = scavenger.reset(key_reset, env)
    actions = jax.random.randint(key_actions, (env.episode_length,), 0, env.num_actions)

    def body(state, inputs):
        k, a = inputs
        _, state, ts = scavenger.step(k, state, a, env, params)
        return state, (state, ts.reward)

    keys = jax.random.split(key_steps, env.episode_length)
    _, (states, rewards) = jax.lax.scan(body, state, (keys, actions))
    first = jax.tree.map(lambda x: x[None], state)
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), first, states), rewards


def main(argv):
    del argv
    env = scavenger.Scavenger()
    params = env.default_params()
    states, rewards = jax.jit(random_episode, static_argnums=1)(
        jax.random.key(_SEED.value), env, params
    )
    frames = [
        scavenger.render(jax.tree.map(lambda x, i=i: np.asarray(x[i]), states))
        for i in range(env.episode_length + 1)
    ]
    filmstrip.save_png(_OUT.value, filmstrip.filmstrip(frames))
    print(
        f"random policy on w={np.asarray(params.w).tolist()}: return {float(rewards.sum()):+.1f} "
        f"({int((rewards != 0).sum())} pickups); filmstrip: {_OUT.value}"
    )


def entry() -> None:
    """The installed command (pyproject.toml's [project.scripts])."""
    app.run(main)


if __name__ == "__main__":
    entry()
