"""GPI evaluation throughput: greedy GPI episodes over a library of P policies (protocol 4.3).

  python -m bench.gpi_throughput --repeats=3

For P in {2, 5, 20}: a library with random SF parameters (10 seeds) is
evaluated with `library.evaluate` on the 19 test tasks, N episodes each; the
rate is environment steps (seeds x tasks x episodes x 50) per second, median
over repeats after a compile warm-up. The SF network grows with P (its heads
are P x 4 wide), so the rate measures GPE + GPI at that size.
"""

from __future__ import annotations

import statistics
import time

from absl import app, flags

_REPEATS = flags.DEFINE_integer("repeats", 3, "Timed repeats (median reported).")
_EPISODES = flags.DEFINE_integer("episodes", 100, "Episodes per task and seed.")
_SEEDS = flags.DEFINE_integer("seeds", 10, "Seeds of the library.")


def main(argv):
    del argv
    from sfagents import runtime

    runtime.enable()  # as the launchers run
    import jax
    import jax.numpy as jnp

    from sfagents import gpi_eval, library, networks
    from sfagents.envs.scavenger import Scavenger

    env = Scavenger()
    tasks = gpi_eval.fig6_tasks()
    print(
        f"| P | steps/s (median) | min | max |  ({_SEEDS.value} seeds x 19 tasks x "
        f"{_EPISODES.value} episodes x 50 steps per call)"
    )
    print("|---|---|---|---|")
    for num_policies in (2, 5, 20):
        hidden = (64, 128)
        net = networks.SFNetwork(
            env.inputs(), num_policies, env.num_actions, env.num_features, hidden
        )
        keys = jax.random.split(jax.random.key(num_policies), _SEEDS.value)
        params = jax.vmap(net.init, in_axes=(0, None))(keys, jnp.zeros(env.obs_shape))
        policies = jax.random.uniform(
            jax.random.key(0), (num_policies, env.num_features), minval=-1, maxval=1
        )
        member = library.make_member(params, policies, hidden, num_actions=env.num_actions)
        lib = library.create(member, env)
        steps = _SEEDS.value * len(tasks) * _EPISODES.value * env.episode_length
        library.evaluate(lib, tasks, jax.random.key(0), _EPISODES.value)  # compile
        times = []
        for i in range(_REPEATS.value):
            start = time.perf_counter()
            library.evaluate(lib, tasks, jax.random.key(i + 1), _EPISODES.value)
            times.append(time.perf_counter() - start)
        med = statistics.median(times)
        print(
            f"| {num_policies} | {steps / med:,.0f} | {steps / max(times):,.0f} | "
            f"{steps / min(times):,.0f} |"
        )


if __name__ == "__main__":
    app.run(main)
