"""A full-scale training chunk with `learner.adam` against optax.adam, alternating.

  python -m bench.adam --run=sf_12 --rounds=4     # or dqn_w3, phi_4 (needs --phi_model)
  python -m bench.adam --run=phi_4 --phi_model=DIR/runs/phi_features/phi_4

Builds the run's trainer twice in one process (10 seeds on 2 CPU devices, the
reproduction's layout), once with each Adam, compiles both, then times one
chunk of each in turn, `rounds` times: the two see the same machine at the
same minutes. Prints each chunk's seconds and the medians.
"""

from __future__ import annotations

import os
import statistics
import sys
import time

os.environ.setdefault("JAX_NUM_CPU_DEVICES", "2")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

_RUN = flags.DEFINE_enum("run", "sf_12", ["sf_12", "dqn_w3", "phi_4"], "Whose chunk.")
_ROUNDS = flags.DEFINE_integer("rounds", 4, "Timed chunks of each.")
_PHI_MODEL = flags.DEFINE_string("phi_model", None, "phi_4: a phi_features job's phi_4/.")


def settings(run: str):
    from sfagents import config
    from sfagents import phi_learning as stages
    from sfagents.configs import dqn_w3, phi_learning, sf_library

    if run == "sf_12":
        c = sf_library.get_config("policies=12")
    elif run == "dqn_w3":
        c = dqn_w3.get_config()
    else:
        if not _PHI_MODEL.value:
            raise app.UsageError("--run=phi_4 needs --phi_model (a phi_features job's phi_4/)")
        job = phi_learning.get_config("dim=4")
        job.num_seeds = 10
        job.phi_learning.model = _PHI_MODEL.value
        c, _ = stages.stage_configs(job, "/tmp/bench_adam")
    c.num_seeds = 10
    c.train.final_eval_episodes = 0
    return config.validate(c)


def main(argv):
    del argv
    from sfagents import runtime

    runtime.enable()  # as the launchers run: precompile side by side, unrolled threefry
    import jax
    import optax

    from sfagents import learner
    from sfagents.trainer import Trainer

    ours = learner.adam
    trainers = {}
    for name, adam in (("optax.adam", optax.adam), ("learner.adam", ours)):
        learner.adam = adam  # `learner.optimizer` reads it when the chunk is traced
        trainer = Trainer(settings(_RUN.value))
        start = time.time()
        trainer.precompile()
        state, row = trainer.chunk(trainer.init())
        jax.block_until_ready(row)
        print(f"{name}: first chunk (compilation included) {time.time() - start:.2f} s")
        trainers[name] = [trainer, state]
    learner.adam = ours
    times = {name: [] for name in trainers}
    for _ in range(_ROUNDS.value):
        for name, pair in trainers.items():
            start = time.time()
            pair[1], row = pair[0].chunk(pair[1])
            jax.block_until_ready(row)
            times[name].append(time.time() - start)
    for name, ts in times.items():
        print(f"{name}: {' '.join(f'{t:.3f}' for t in ts)} s, median {statistics.median(ts):.3f}")
    base, new = (statistics.median(times[n]) for n in trainers)
    print(f"learner.adam / optax.adam: {new / base:.3f}")


if __name__ == "__main__":
    app.run(main)
