"""Training throughput: (a) the reference protocol end to end, (b) learner FLOP/s on a wide
configuration against the machine's fp32 matmul peak, (c) 10 seeds on 1 device against 2.

  python -m bench.train_throughput --part=a --repeats=3   # whole 10-seed 10^6-transition run
  python -m bench.train_throughput --part=b --repeats=5
  python -m bench.train_throughput --part=c --repeats=5

Each measurement that needs a device count runs in its own subprocess (JAX reads
the device count once, at start-up). Timings are medians over repeats, after a
compile warm-up; (a) times the launcher itself, compile and evaluations included.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from absl import app, flags

_PART = flags.DEFINE_enum("part", "c", ["a", "b", "c", "sf", "worker"], "What to measure.")
_AGENT_CONFIG = flags.DEFINE_string("agent_config", "dqn_w3", "worker chunk: dqn_w3 or sf_12.")
_REPEATS = flags.DEFINE_integer("repeats", 3, "Timed repeats (median reported).")
_DEVICES = flags.DEFINE_integer("devices", 2, "worker: CPU devices.")
_WHAT = flags.DEFINE_string("what", "chunk", "worker: chunk | learner | matmul.")
_BATCH = flags.DEFINE_integer("batch", 1024, "worker learner: transitions per update.")
_SEEDS = flags.DEFINE_integer("seeds", 10, "worker: seeds.")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _worker_env(devices: int) -> dict:
    env = dict(os.environ)
    env["JAX_NUM_CPU_DEVICES"] = str(devices)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _spawn(devices: int, what: str, **kw) -> dict:
    args = [
        sys.executable,
        "-m",
        "bench.train_throughput",
        "--part=worker",
        f"--what={what}",
        f"--devices={devices}",
        f"--repeats={_REPEATS.value}",
    ]
    args += [f"--{k}={v}" for k, v in kw.items()]
    out = subprocess.run(args, cwd=ROOT, env=_worker_env(devices), capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def _median_time(fn, repeats: int) -> tuple[float, float, float]:
    fn()  # compile and warm up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times), max(times)


def worker() -> dict:
    from sfagents import runtime

    runtime.enable()  # as the launchers run
    import jax

    from sfagents import config, learner, parallel
    from sfagents.configs import dqn_w3, sf_library
    from sfagents.trainer import Trainer

    if _WHAT.value == "matmul":  # fp32 matmul peak: one large square product
        n = 2048
        a = jax.random.normal(jax.random.key(0), (n, n))
        f = jax.jit(lambda a: (a @ a) @ a)
        med, lo, hi = _median_time(lambda: f(a).block_until_ready(), _REPEATS.value)
        return {"gflops": 4 * n**3 / med / 1e9, "min_s": lo, "max_s": hi}

    if _AGENT_CONFIG.value == "sf_12":
        c = sf_library.get_config("policies=12")
    else:
        c = dqn_w3.get_config()
    c.num_seeds = _SEEDS.value
    s = config.validate(c)
    mesh = parallel.seed_mesh(s.num_seeds, _DEVICES.value)
    trainer = Trainer(s, mesh=mesh)
    state = trainer.init()
    if _WHAT.value == "chunk":  # the reference protocol's train step, 10^4 transitions per seed
        holder = [state]

        def chunk():
            holder[0], row = trainer.chunk(holder[0])
            jax.block_until_ready(row)

        med, lo, hi = _median_time(chunk, _REPEATS.value)
        transitions = s.transitions_per_eval * s.num_seeds
        return {"transitions_per_s": transitions / med, "min_s": lo, "max_s": hi}

    # learner: scanned updates on a fixed batch of `batch` transitions per seed.
    batch_size = _BATCH.value
    transitions = jax.jit(
        jax.vmap(lambda k: _random_batch(k, batch_size, s.env.obs_shape, s.env.num_types))
    )(jax.random.split(jax.random.key(0), s.num_seeds))
    updates = 20

    def run(learner_state, batch):
        def body(ls, k):
            ls, m = learner.update(trainer.agent, s.learner, ls, batch, k)
            return ls, m["loss"]

        return jax.lax.scan(body, learner_state, jax.random.split(jax.random.key(1), updates))

    f = jax.jit(jax.vmap(run))
    # XLA counts a loop body once, so the FLOPs come from one unscanned update of all seeds.
    single = jax.jit(
        jax.vmap(
            lambda ls, b: learner.update(trainer.agent, s.learner, ls, b, jax.random.key(0))[0]
        )
    )
    cost = single.lower(state.seeds.learner, transitions).compile().cost_analysis()
    flops = (cost[0] if isinstance(cost, list) else cost)["flops"] * updates
    med, lo, hi = _median_time(
        lambda: jax.block_until_ready(f(state.seeds.learner, transitions)), _REPEATS.value
    )
    return {
        "gflops": flops / med / 1e9,
        "flops_per_update": flops / updates / s.num_seeds,
        "updates_per_s": updates * s.num_seeds / med,
        "min_s": lo,
        "max_s": hi,
    }


def _random_batch(key, size, obs_shape, num_types):
    import jax
    import jax.numpy as jnp

    from sfagents.types import Transition

    k1, k2, k3 = jax.random.split(key, 3)
    obs = (jax.random.uniform(k1, (size, *obs_shape)) < 0.07).astype(jnp.float32)
    return Transition(
        obs_tm1=obs,
        action_tm1=jax.random.randint(k2, (size,), 0, 4),
        reward_t=jax.random.randint(k3, (size,), -1, 2).astype(jnp.float32),
        phi_t=jnp.zeros((size, num_types)),
        obs_t=jnp.roll(obs, 1, axis=0),
    )


def part_a() -> None:
    walls = []
    for _ in range(_REPEATS.value):
        with tempfile.TemporaryDirectory() as workdir:
            start = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "launch.main",
                    "--config=dqn_w3",
                    f"--workdir={workdir}",
                    "--progress=false",
                ],
                cwd=ROOT,
                env=_worker_env(os.cpu_count() or 1),
                check=True,
                capture_output=True,
            )
            walls.append(time.perf_counter() - start)
            with open(os.path.join(workdir, "results.json")) as f:
                results = json.load(f)
    med = statistics.median(walls)
    print(
        f"(a) dqn_w3, 10 seeds x 10^6 transitions, evaluations included: median {med:.1f} s "
        f"(min {min(walls):.1f}, max {max(walls):.1f}); {10 * 10**6 / med:,.0f} transitions/s; "
        f"final eval return {results['final']}"
    )


def part_b() -> None:
    peak = _spawn(2, "matmul")
    rows = []
    for devices, seeds in ((1, 1), (2, 2)):
        r = _spawn(devices, "learner", batch=_BATCH.value, seeds=seeds)
        rows.append((devices, seeds, r))
    print(f"(b) fp32 matmul peak (2048^3, both cores): {peak['gflops']:.1f} GFLOP/s")
    print("| devices | seeds | batch | learner GFLOP/s | fraction of peak | updates/s |")
    print("|---|---|---|---|---|---|")
    for devices, seeds, r in rows:
        print(
            f"| {devices} | {seeds} | {_BATCH.value} | {r['gflops']:.1f} | "
            f"{r['gflops'] / peak['gflops']:.0%} | {r['updates_per_s']:,.0f} |"
        )


def part_c() -> None:
    one = _spawn(1, "chunk", seeds=10)
    two = _spawn(2, "chunk", seeds=10)
    print("(c) reference protocol train step, 10 seeds (median transitions/s, all seeds):")
    print(
        f"  1 device: {one['transitions_per_s']:,.0f}   2 devices: {two['transitions_per_s']:,.0f}"
        f"   speed-up {two['transitions_per_s'] / one['transitions_per_s']:.2f}x"
    )


def part_sf() -> None:
    """SF training (Pi12, 10 seeds, reference protocol) beside Q-learning, same machine."""
    for name in ("sf_12", "dqn_w3"):
        r = _spawn(2, "chunk", seeds=10, agent_config=name)
        print(
            f"  {name}, 10 seeds, 2 devices: {r['transitions_per_s']:,.0f} transitions/s "
            f"(min-max chunk {r['min_s']:.2f}-{r['max_s']:.2f} s)"
        )


def main(argv):
    del argv
    if _PART.value == "worker":
        print(json.dumps(worker()))
    else:
        {"a": part_a, "b": part_b, "c": part_c, "sf": part_sf}[_PART.value]()


if __name__ == "__main__":
    app.run(main)
