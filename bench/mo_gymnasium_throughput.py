"""The JAX ports of MO-Gymnasium's environments against MO-Gymnasium, steps per second.

  python -m bench.mo_gymnasium_throughput   # --envs=four_room,deep_sea_treasure,minecart,...

Per environment, in one run: the port under a uniform random policy at B = 1, 64 and 1024
vmapped environments (`bench.env_throughput.time_jax`: one jitted `lax.scan` of
`wrappers.step` with auto-reset; observation, reward and phi summed so that XLA keeps
them; median of --repeats calls after a warm-up), and the baselines: MO-Gymnasium's
registered environment (with its TimeLimit) stepped one at a time in a Python loop, and
its `MOSyncVectorEnv` of --vector environments, both with pre-drawn random actions and
resets at episode ends. Ratios are against the single Python-loop environment.

The bridge (`mo_gymnasium:<env-id>`, sfagents/envs/host.py) is timed the same way as the
ports, at B = 1 and 64 (the jitted scan calling out to the host pool each step), about
--loop_steps steps a call; its overhead is its time per step less the Python loop's.
"""

from __future__ import annotations

import itertools
import os
import statistics
import time

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import jax  # noqa: E402
import mo_gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402
from mo_gymnasium.wrappers.vector import MOSyncVectorEnv  # noqa: E402

from bench.env_throughput import _REPEATS, _SIZES, _fmt, default_steps, time_jax  # noqa: E402
from sfagents import envs, runtime  # noqa: E402
from sfagents.envs import host  # noqa: E402

IDS = {
    "four_room": "four-room-v0",
    "deep_sea_treasure": "deep-sea-treasure-v0",
    "minecart": "minecart-v0",
    "resource_gathering": "resource-gathering-v0",
    "fruit_tree": "fruit-tree-v0",
}
GOALS = {"four_room": 1000, "deep_sea_treasure": 1000, "minecart": 200}  # at B = 1024

# --sizes and --repeats are bench.env_throughput's flags, here with B = 1, 64, 1024
flags.FLAGS.set_default("sizes", ["1", "64", "1024"])
_ENVS = flags.DEFINE_list("envs", list(IDS), "Environments to time.")
_LOOP_STEPS = flags.DEFINE_integer("loop_steps", 20_000, "Steps per timed Python-loop repeat.")
_VECTOR = flags.DEFINE_integer("vector", 64, "Environments in MO-Gymnasium's vector env.")
_BRIDGE = flags.DEFINE_list("bridge_sizes", ["1", "64"], "Batch sizes of the bridge ([] none).")
_WORKERS = flags.DEFINE_list("bridge_workers", ["0"], "The bridge's worker processes to time.")


def time_loop(env_id: str, steps: int, repeats: int) -> list[float]:
    """Steps/s of one MO-Gymnasium environment stepped from Python (a warm-up repeat first)."""
    env = mo_gymnasium.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rates = []
    for _ in range(repeats + 1):
        actions = rng.integers(0, env.action_space.n, steps).tolist()
        t0 = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - t0))
    return rates[1:]


def time_vector(env_id: str, num_envs: int, steps: int, repeats: int) -> list[float]:
    """Steps/s of MO-Gymnasium's synchronous vector env (it resets members itself)."""
    vector = MOSyncVectorEnv([lambda: mo_gymnasium.make(env_id) for _ in range(num_envs)])
    vector.reset(seed=0)
    rng = np.random.default_rng(0)
    calls = max(1, steps // num_envs)
    rates = []
    for _ in range(repeats + 1):
        actions = rng.integers(0, vector.single_action_space.n, (calls, num_envs))
        t0 = time.perf_counter()
        for action in actions:
            vector.step(action)
        rates.append(calls * num_envs / (time.perf_counter() - t0))
    return rates[1:]


def main(argv):
    del argv
    runtime.enable()  # as the launchers run
    repeats = _REPEATS.value
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; mo-gymnasium 1.3.3")
    print(f"{os.cpu_count()} CPUs; load average at start {os.getloadavg()[0]:.2f} (1 min)")
    lines = [
        "| environment | stepped by | steps/s (median) | x one MO-Gymnasium env | goal |",
        "|---|---:|---:|---:|---|",
    ]
    for name in _ENVS.value:
        env = envs.make(name)
        params = env.default_params()
        loop = statistics.median(time_loop(IDS[name], _LOOP_STEPS.value, repeats))
        vector = statistics.median(
            time_vector(IDS[name], _VECTOR.value, _LOOP_STEPS.value, repeats)
        )
        print(f"{name}: MO-Gymnasium loop {_fmt(loop)}/s, vector x{_VECTOR.value} {_fmt(vector)}/s")
        lines.append(f"| {name} | MO-Gymnasium, 1 env, Python loop | {_fmt(loop)} | 1x | |")
        lines.append(
            f"| {name} | MO-Gymnasium, MOSyncVectorEnv x{_VECTOR.value} | {_fmt(vector)} | "
            f"{vector / loop:.2f}x | |"
        )
        for workers, batch in itertools.product(map(int, _WORKERS.value), map(int, _BRIDGE.value)):
            # the port's time limit (Fruit Tree's registration has none, the bridge needs one)
            limit = {"episode_length": env.episode_length}
            bridged = envs.make(host.PREFIX + IDS[name], {"workers": workers, **limit})
            length = env.episode_length
            steps = max(1, _LOOP_STEPS.value // batch // length) * length
            rate = statistics.median(time_jax(batch, steps, repeats, bridged, params, seed=0)[0])
            overhead = 1e6 / rate - 1e6 / loop
            label = f"bridge, B={batch}" + (f", {workers} workers" if workers else "")
            print(f"  {label}: {_fmt(rate)}/s, {overhead:+.1f} us a step", flush=True)
            lines.append(
                f"| {name} | {label} | {_fmt(rate)} | {rate / loop:.2f}x | "
                f"overhead {overhead:+.1f} us a step |"
            )
        for batch in (int(s) for s in _SIZES.value):
            steps = default_steps(batch, env.episode_length)
            rates, _, warmup = time_jax(batch, steps, repeats, env, params, seed=0)
            rate = statistics.median(rates)
            print(f"  B={batch}: {_fmt(rate)}/s (compile + first call {warmup:.1f} s)", flush=True)
            goal = ""
            if batch == 1024 and name in GOALS:  # the goals of issue 22's three
                ok = rate >= GOALS[name] * loop
                goal = f">= {GOALS[name]}x: {'met' if ok else 'MISSED'}"
            lines.append(
                f"| {name} | port, B={batch} | {_fmt(rate)} | {rate / loop:.0f}x | {goal} |"
            )
    print()
    print("\n".join(lines))
    print(f"\nload average at the end {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    app.run(main)
