"""Scavenger throughput: environment steps per second, observations included.

  cd /work/main && PYTHONPATH=. .venv/bin/python -m bench.env_throughput

Flags: --repeats=5 (timed calls per size, after a compile warm-up; the median
is reported with min/max), --sizes=1,64,1024,8192 (vmapped environments B),
--steps=0 (scan length per call; 0 picks a per-size default, about 1M env
steps a call, so that a call takes 0.3-2 s), --numpy_steps=50000 (steps per
timed numpy repeat), --check (first assert that the numpy baseline agrees with the JAX
env), --no_obs (add a column with the observation left unconsumed, which XLA
then removes as dead code: the cost of rendering it is the difference).

What is timed, per size B: one jitted call of a `lax.scan` over `steps`
iterations of [draw B random actions with jax.random, `wrappers.step` (vmapped
`scavenger.step`, auto-reset included: every 50th step resets all B envs)].
The carry holds the `VecState` (with the next observation) and a running sum
of `obs_tp1`, the next state's obs, the reward and phi, so that neither
observation can be dropped by XLA; the final state is returned too. Rate =
B * steps / wall time of the call (after `block_until_ready`); the table also
gives B * steps / CPU time of the process (all threads), which shows how many
cores XLA keeps busy and puts its thread pool and the single-threaded
baseline on the same footing (it is not immune to other jobs either).

The baseline is `bench.numpy_scavenger.NumpyScavenger` (same rules, plain
numpy), one environment stepped at a time in Python under a random policy
(actions pre-drawn in one block, which only helps the baseline), its
observation computed at every step and its reset at every episode end.
"""

from __future__ import annotations

import math
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from absl import app, flags

from bench import numpy_scavenger
from sfagents import runtime
from sfagents.envs import base, scavenger, wrappers

_REPEATS = flags.DEFINE_integer("repeats", 5, "Timed calls per size (after one warm-up call).")
_SIZES = flags.DEFINE_list("sizes", ["1", "64", "1024", "8192"], "Numbers of vmapped envs B.")
_STEPS = flags.DEFINE_integer("steps", 0, "Scan length per call; 0 = a per-size default.")
_NUMPY_STEPS = flags.DEFINE_integer("numpy_steps", 50_000, "Steps per timed numpy repeat.")
_CHECK = flags.DEFINE_bool("check", False, "Check the numpy baseline against the JAX env first.")
_NO_OBS = flags.DEFINE_bool("no_obs", False, "Also time a variant that ignores observations.")
_SEED = flags.DEFINE_integer("seed", 0, "PRNG seed.")


def default_steps(batch: int, episode_length: int) -> int:
    """Scan length for B envs: ~1M env steps a call, 100..60,000 scan steps, whole episodes.

    At the rates measured on the 2-core machine (0.18M/s at B=1, >1M/s from
    B=64 on) every call then takes 0.3-2 s (more when the machine is busy).
    """
    steps = min(60_000, max(100, math.ceil(1_000_000 / batch)))
    return math.ceil(steps / episode_length) * episode_length


def make_rollout(batch: int, steps: int, env: scavenger.Scavenger, with_obs: bool = True):
    """A jitted (key, VecState, acc, params) -> (key, VecState, acc) running `steps`
    random-policy steps of `env` (the params, w, are an argument)."""

    def rollout(key, state, acc, params):
        def body(carry, _):
            key, state, acc = carry
            key, key_action, key_step = jax.random.split(key, 3)
            action = jax.random.randint(key_action, (batch,), 0, env.num_actions)
            state, out = wrappers.step(key_step, state, action, env, params)
            acc = acc + jnp.sum(out.reward) + jnp.sum(out.phi)
            if with_obs:  # consume both observations so that XLA must compute them
                acc = acc + jnp.sum(out.obs_tp1) + jnp.sum(state.obs)
            return (key, state, acc), None

        (key, state, acc), _ = jax.lax.scan(body, (key, state, acc), None, length=steps)
        if with_obs:
            return key, state, acc
        # Return everything but the observation: XLA may drop its computation.
        return key, state._replace(obs=jnp.zeros((), jnp.float32)), acc

    return jax.jit(rollout, donate_argnums=(1,))


def time_jax(
    batch: int,
    steps: int,
    repeats: int,
    env: scavenger.Scavenger,
    params: base.EnvParams,
    seed: int,
    with_obs=True,
):
    """Env steps/s of `repeats` timed calls (after a compile + warm-up call)."""
    rollout = make_rollout(batch, steps, env, with_obs)
    key = jax.random.key(seed)
    key, key_reset = jax.random.split(key)
    state = wrappers.reset(key_reset, env, params, (batch,))
    acc = jnp.zeros((), jnp.float32)
    t0 = time.perf_counter()
    key, state, acc = jax.block_until_ready(rollout(key, state, acc, params))
    warmup = time.perf_counter() - t0
    rates, cpu_rates = [], []
    for _ in range(repeats):
        if not with_obs:  # the variant returned a placeholder obs; give it a real one back
            state = state._replace(obs=jnp.zeros((batch, *env.obs_shape), jnp.float32))
        t0, c0 = time.perf_counter(), time.process_time()
        key, state, acc = jax.block_until_ready(rollout(key, state, acc, params))
        rates.append(batch * steps / (time.perf_counter() - t0))
        cpu_rates.append(batch * steps / (time.process_time() - c0))
    assert np.isfinite(float(acc))
    return rates, cpu_rates, warmup


def time_numpy(
    steps: int, repeats: int, env: scavenger.Scavenger, params: base.EnvParams, seed: int
):
    """Env steps/s of the numpy baseline, one environment, random policy."""
    sim = numpy_scavenger.NumpyScavenger(env, params)
    rng = np.random.default_rng(seed)
    sim.reset(rng)
    rates, cpu_rates = [], []
    for _ in range(repeats + 1):  # the first is a warm-up
        actions = rng.integers(0, scavenger.NUM_ACTIONS, steps).tolist()
        total = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        for a in actions:
            obs, r, phi, done = sim.step(a)
            total += r
        rates.append(steps / (time.perf_counter() - t0))
        cpu_rates.append(steps / (time.process_time() - c0))
    return rates[1:], cpu_rates[1:]


def _fmt(rate: float) -> str:
    return f"{rate / 1e6:.3f}M" if rate >= 1e5 else f"{rate / 1e3:.1f}k"


def main(argv):
    del argv
    runtime.enable()  # as the launchers run: the unrolled threefry
    env = scavenger.Scavenger()  # reference protocol, linear task, 50-step episodes
    params = env.default_params()  # w3 = (1, -1)
    sizes = [int(s) for s in _SIZES.value]
    repeats = _REPEATS.value
    if _CHECK.value:
        numpy_scavenger.check()

    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {len(jax.devices())} device(s)")
    print(f"{os.cpu_count()} CPUs; load average at start {os.getloadavg()[0]:.2f} (1 min)")
    np_rates, np_cpu = time_numpy(_NUMPY_STEPS.value, repeats, env, params, _SEED.value)
    np_median = statistics.median(np_rates)
    print(
        f"numpy baseline (1 env, Python loop): median {_fmt(np_median)} steps/s "
        f"(min {_fmt(min(np_rates))}, max {_fmt(max(np_rates))}, {repeats} x "
        f"{_NUMPY_STEPS.value} steps; per CPU-second {_fmt(statistics.median(np_cpu))})",
        flush=True,
    )

    rows = []
    for batch in sizes:
        steps = _STEPS.value or default_steps(batch, env.episode_length)
        rates, cpu_rates, warmup = time_jax(batch, steps, repeats, env, params, _SEED.value)
        row = dict(batch=batch, steps=steps, rates=rates, cpu=statistics.median(cpu_rates))
        if _NO_OBS.value:
            row["no_obs"] = statistics.median(
                time_jax(batch, steps, repeats, env, params, _SEED.value, with_obs=False)[0]
            )
        rows.append(row)
        med = statistics.median(rates)
        print(
            f"B={batch}: {steps} scan steps/call, {batch * steps / med:.2f} s/call, "
            f"compile+first call {warmup:.2f} s, median {_fmt(med)} steps/s",
            flush=True,
        )

    header = (
        "| B | scan steps/call | steps/s (median) | min | max | speed-up vs numpy "
        "| steps per CPU-second (median) |"
    )
    rule = "|---:|---:|---:|---:|---:|---:|---:|"
    if _NO_OBS.value:
        header += " steps/s, obs unused (median) |"
        rule += "---:|"
    print()
    print(f"Environment steps per second, median of {repeats} repeats (observations included).")
    print()
    print(header)
    print(rule)
    for row in rows:
        med = statistics.median(row["rates"])
        line = (
            f"| {row['batch']} | {row['steps']} | {_fmt(med)} | {_fmt(min(row['rates']))} | "
            f"{_fmt(max(row['rates']))} | {med / np_median:.1f}x | {_fmt(row['cpu'])} |"
        )
        if _NO_OBS.value:
            line += f" {_fmt(row['no_obs'])} |"
        print(line)
    print(
        f"| numpy, 1 env | - | {_fmt(np_median)} | {_fmt(min(np_rates))} | "
        f"{_fmt(max(np_rates))} | 1x | {_fmt(statistics.median(np_cpu))} |"
    )
    print(f"\nload average at the end {os.getloadavg()[0]:.2f} (1 min)")
    by_batch = {row["batch"]: statistics.median(row["rates"]) for row in rows}
    if 1024 in by_batch:
        rate = by_batch[1024]
        print()
        print(
            f"Targets at B=1024: >= 2,000,000 steps/s: {'met' if rate >= 2e6 else 'MISSED'} "
            f"({rate:,.0f}); >= 10x numpy: {'met' if rate >= 10 * np_median else 'MISSED'} "
            f"({rate / np_median:.1f}x)"
        )


if __name__ == "__main__":
    app.run(main)
