"""USFA's training throughput (issue 24, item 5), in one process with 2 CPU devices.

  python -m bench.usfa_throughput --part=library --repeats=5
  python -m bench.usfa_throughput --part=split --repeats=5 --batches=256,1024,4096,16384

library: transitions per second of Scavenger training under Fig. 6's Pi12 protocol, 10
seeds sharded over the 2 devices: the SF library of w1, w2 (one network of 2 policies)
against a USFA of the same tasks (Z = 5 z's per episode, sigma 0.1), and against the
USFA with Z = 1. Each is a `Trainer.chunk` of 500 episodes per seed, median of the timed
calls after a compiling one.

split: one seed's learner batch split over 2 devices (`learner.data_parallel=2`,
`num_devices=1`) against the whole batch on 1 device: the USFA with replay, B sampled
transitions per update (`learner.replay_batch_size`), one seed; learner updates per second
(each with its environment step: 10 transitions of the actor).
"""

from __future__ import annotations

import os

os.environ["JAX_NUM_CPU_DEVICES"] = "2"

import statistics  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
from absl import app, flags  # noqa: E402

from sfagents import config, trainer  # noqa: E402
from sfagents.configs import sf_library  # noqa: E402

_PART = flags.DEFINE_enum("part", "library", ["library", "split"], "What to measure.")
_REPEATS = flags.DEFINE_integer("repeats", 5, "Timed chunks (median reported).")
_BATCHES = flags.DEFINE_list("batches", ["256", "1024", "4096", "16384"], "split: batch sizes.")


def _time_chunks(c, repeats: int) -> list[float]:
    t = trainer.Trainer(config.validate(c))
    state = t.init()
    state, row = t.chunk(state)  # compiles
    jax.block_until_ready(row)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        state, row = t.chunk(state)
        jax.block_until_ready(row)
        times.append(time.perf_counter() - start)
    return times


def _library(repeats: int) -> None:
    print("| agent | transitions/s (median) | min | max | against SF |")
    print("|---|---:|---:|---:|---:|")
    base = None
    for name, arg in (
        ("SF library, 2 policies", "policies=12"),
        ("USFA, Z = 5", "policies=12,agent=usfa,z=gaussian"),
        ("USFA, Z = 1", "policies=12,agent=usfa,z=tasks"),
    ):
        c = sf_library.get_config(arg)
        c.train.eval_every_episodes = 500
        c.train.eval_episodes = 1
        per_chunk = 500 * c.env.episode_length * c.num_seeds
        rates = sorted(per_chunk / t for t in _time_chunks(c, repeats))
        median = statistics.median(rates)
        base = base or median
        print(
            f"| {name} | {median / 1e3:.1f}k | {rates[0] / 1e3:.1f}k | {rates[-1] / 1e3:.1f}k "
            f"| {median / base:.2f}x |"
        )


def _split(repeats: int, batches: list[int]) -> None:
    print("| B | 1 device: updates/s | split over 2: updates/s | ratio |")
    print("|---:|---:|---:|---:|")
    for B in batches:
        rates = {}
        for data in (1, 2):
            c = sf_library.get_config("policies=12,agent=usfa,z=gaussian")
            c.num_seeds, c.num_devices, c.learner.data_parallel = 1, 1, data
            c.learner.replay_capacity, c.learner.replay_min_size = 20_000, 100
            c.learner.replay_batch_size = B
            c.train.eval_every_episodes, c.train.eval_episodes = 20, 1
            updates = 20 * c.env.episode_length // (c.actor.num_envs * c.learner.unroll_length)
            rates[data] = statistics.median(updates / t for t in _time_chunks(c, repeats))
        print(f"| {B} | {rates[1]:.0f} | {rates[2]:.0f} | {rates[2] / rates[1]:.2f}x |")


def main(argv):
    del argv
    print(f"{jax.device_count()} devices, {os.cpu_count()} cores")
    if _PART.value == "library":
        _library(_REPEATS.value)
    else:
        _split(_REPEATS.value, [int(b) for b in _BATCHES.value])


if __name__ == "__main__":
    app.run(main)
