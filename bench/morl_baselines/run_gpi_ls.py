"""Run morl-baselines' GPI-LS or GPI-PD on an MO-Gymnasium environment and record its fronts.

The morl-baselines side of the side-by-side benchmark (issue 23 item 4). Runs inside
bench/.venv-morl (made by setup.sh), never in sfagents' own environment:

    bench/.venv-morl/bin/python bench/morl_baselines/run_gpi_ls.py \
        --env deep-sea-treasure-v0 --total_steps 20000 --seeds 3 \
        --eval_every_steps 2000 --out runs/morl_baselines/dst.json

The algorithm is the library's own: `GPIPD` with `dyna=False, gpi_pd=False` (GPI-LS),
or, with `--algo gpi_pd`, `GPIPD` as its class and examples/gpi_pd_minecart.py run it
(Dyna with a learned model ensemble, GPI-prioritised replay); with `--impl jax`, the
library's JAX `GPILS`, both driven by their own `train(...)`
(linear support with `weight_selection_algo="gpi-ls"`). This script only adds a hook:
every `--eval_every_steps` environment steps it evaluates the GPI policy on each
evaluation weight with morl-baselines' `policy_evaluation_mo` (on an environment of its
own, so the training's random streams are untouched) and scores that front with
morl-baselines' `expected_utility` and `hypervolume`. Nothing goes to wandb.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from importlib.metadata import version
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")  # morl-baselines imports wandb; never log
os.environ.setdefault("WANDB_SILENT", "true")

import numpy as np  # noqa: E402

# Per-environment settings. gamma and ref_point are the ones sfagents' configs use
# (sfagents/configs/build_library.py); Minecart's hyperparameters are those of morl-baselines'
# examples/gpi_pd_minecart.py (with gpi_pd=False, i.e. per=False and dyna=False). For
# the other two there is no GPI-LS example, so the class defaults hold.
ENVS = {
    "deep-sea-treasure-v0": dict(gamma=0.99, ref_point=[0.0, -25.0], hp={}),
    "four-room-v0": dict(gamma=0.95, ref_point=[-1.0, -1.0, -1.0], hp={}),
    "minecart-v0": dict(
        gamma=0.98,
        ref_point=[0.0, 0.0, -200.0],
        hp=dict(
            learning_rate=3e-4,
            batch_size=128,
            net_arch=[256, 256, 256, 256],
            buffer_size=int(2e5),
            initial_epsilon=1.0,
            final_epsilon=0.05,
            epsilon_decay_steps=50000,
            learning_starts=100,
            target_net_update_freq=200,
            tau=1.0,
            max_grad_norm=None,
            num_nets=2,
        ),
    ),
}
# GPI-LS, not GPI-PD: no learned model and no GPI prioritisation; uniform replay, as in
# the Minecart example with gpi_pd=False and as the JAX GPILS defaults to.
COMMON_HP = dict(per=False, use_gpi=True)
TORCH_ONLY = ("tau", "max_grad_norm", "dyna", "gpi_pd", "device")
# GPI-PD: prioritised replay and the model's Dyna rollouts on; Minecart's model settings are
# the example's (the others keep the class defaults).
GPI_PD_HP = dict(per=True, use_gpi=True)
GPI_PD_MODEL = {
    "minecart-v0": dict(
        alpha_per=0.6,
        min_priority=0.01,
        dynamics_uncertainty_threshold=1.5,
        dynamics_net_arch=[256, 256, 256],
        dynamics_buffer_size=int(1e5),
        dynamics_rollout_batch_size=25000,
        dynamics_rollout_freq=250,
        dynamics_rollout_starts=5000,
        dynamics_rollout_len=1,
        real_ratio=0.5,
    )
}


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True, choices=sorted(ENVS))
    p.add_argument("--impl", default="torch", choices=["torch", "jax"])
    p.add_argument("--algo", default="gpi_ls", choices=["gpi_ls", "gpi_pd"])
    p.add_argument("--total_steps", type=int, required=True)
    p.add_argument("--seeds", type=int, default=1, help="run seeds 0..n-1, one after another")
    p.add_argument("--eval_every_steps", type=int, default=1000)
    p.add_argument("--weights_json", help="JSON file: list of evaluation weight vectors")
    p.add_argument(
        "--num_weights",
        type=int,
        default=100,
        help="without --weights_json: equally_spaced_weights(reward_dim, n) (library default 100)",
    )
    p.add_argument(
        "--eval_episodes",
        type=int,
        default=5,
        help="episodes averaged per weight for the recorded front (library default 5)",
    )
    p.add_argument("--gamma", type=float, help="default: the environment's entry in ENVS")
    p.add_argument("--ref_point", type=float, nargs="+")
    p.add_argument(
        "--timesteps_per_iter",
        type=int,
        default=10000,
        help="steps per linear-support iteration (library default 10000)",
    )
    p.add_argument(
        "--hp",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="override a constructor hyperparameter, e.g. --hp gradient_updates=1",
    )
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.add_argument("--out", required=True)
    return p.parse_args()


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def write_json_atomic(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str))
    os.replace(tmp, path)


def score(front, weights, ref_point) -> dict:
    """EUM and hypervolume of a front, by morl-baselines' own functions."""
    from morl_baselines.common.performance_indicators import expected_utility, hypervolume

    front = [np.asarray(v, dtype=np.float64) for v in front]
    weights = [np.asarray(w, dtype=np.float64) for w in weights]
    return dict(
        eum=float(expected_utility(front, weights_set=weights)),
        hypervolume=float(hypervolume(np.asarray(ref_point, dtype=np.float64), front)),
        # the library's "eval/Mean Utility - GPI": each weight's utility of its own policy
        mean_utility=float(np.mean([np.dot(w, v) for w, v in zip(weights, front, strict=True)])),
    )


def make_recording_class(base):
    """`base` with a hook after each update: at every `eval_every` steps, record the front."""

    class Recording(base):
        def train_iteration(self, *args, **kwargs):
            # Time between iterations is the library's linear support (choosing the next
            # weight and evaluating the GPI policy on the support's corner weights).
            self.rec["ls_seconds"] += time.perf_counter() - self.rec["last_exit"]
            try:
                return super().train_iteration(*args, **kwargs)
            finally:
                self.rec["last_exit"] = time.perf_counter()

        def update(self, weight):
            super().update(weight)
            if self.global_step % self.rec["every"] == 0:
                self.record()

        def record(self):
            from morl_baselines.common.evaluation import policy_evaluation_mo

            rec = self.rec
            seconds = time.perf_counter() - rec["t0"]
            t = time.perf_counter()
            front = [
                policy_evaluation_mo(
                    self, rec["env"], np.asarray(w, dtype=np.float32), rep=rec["episodes"]
                )[3].tolist()
                for w in rec["weights"]
            ]
            point = dict(
                env_steps=int(self.global_step),
                seconds=seconds,
                eval_seconds=rec["eval_seconds"],
                ls_seconds=rec["ls_seconds"],
                front=front,
            )
            point.update(score(front, rec["weights"], rec["ref_point"]))
            rec["eval_seconds"] += time.perf_counter() - t
            rec["points"].append(point)
            rec["on_point"]()

    return Recording


def uniform_replay_fix(base):
    """Work around a morl-baselines 1.3.0 bug in the torch GPIPD with `per=False`.

    Since 1.3.0 the uniform `ReplayBuffer.sample` also returns the sampled indices, but
    `GPIPD.update` still unpacks five values when PER is off (ValueError: too many values
    to unpack). Dropping the indices there restores the 1.2.0 behaviour; PER is untouched.
    """

    class Fixed(base):
        def _sample_batch_experiences(self):
            batch = super()._sample_batch_experiences()
            return batch if self.per else tuple(batch)[:5]

    return Fixed


ALGO_NAMES = {"gpi_ls": "GPI-LS", "gpi_pd": "GPI-PD"}


def _every_250(t):
    return 250


def run_seed(args, seed, cfg, weights, on_point) -> dict:
    import mo_gymnasium as mo_gym
    from morl_baselines.common.evaluation import seed_everything

    seed_everything(seed)
    env, eval_env, front_env = (mo_gym.make(args.env) for _ in range(3))
    env.reset(seed=seed)
    env.action_space.seed(seed)
    eval_env.reset(seed=seed + 10_000)
    front_env.reset(seed=seed + 20_000)

    if args.impl == "torch":
        from morl_baselines.multi_policy.gpi_pd.gpi_pd import GPIPD

        if args.algo == "gpi_pd":
            # the example's dynamics_train_freq=lambda t: 250 (a callable: not a JSON --hp)
            base = GPIPD
            extra = dict(dyna=True, gpi_pd=True, device="cpu", dynamics_train_freq=_every_250)
        else:
            base, extra = uniform_replay_fix(GPIPD), dict(dyna=False, gpi_pd=False, device="cpu")
    else:
        from morl_baselines.multi_policy.gpi_ls_jax.gpi_ls_jax import GPILS

        base, extra = GPILS, {}
    agent = make_recording_class(base)(
        env, gamma=cfg["gamma"], log=False, seed=seed, **cfg["hp"], **extra
    )
    points: list = []
    agent.rec = dict(
        every=args.eval_every_steps,
        env=front_env,
        episodes=args.eval_episodes,
        weights=weights,
        ref_point=cfg["ref_point"],
        points=points,
        eval_seconds=0.0,
        ls_seconds=0.0,
        on_point=lambda: on_point(points),
    )
    agent.rec["t0"] = agent.rec["last_exit"] = time.perf_counter()
    agent.train(
        total_timesteps=args.total_steps,
        eval_env=eval_env,
        ref_point=np.asarray(cfg["ref_point"]),
        timesteps_per_iter=args.timesteps_per_iter,
        weight_selection_algo="gpi-ls",
        checkpoints=False,
    )
    total = time.perf_counter() - agent.rec["t0"]
    agent.rec["ls_seconds"] += time.perf_counter() - agent.rec["last_exit"]
    return dict(
        seed=seed,
        config=agent.get_config(),
        points=points,
        total_seconds=total,
        eval_seconds=agent.rec["eval_seconds"],
        ls_seconds=agent.rec["ls_seconds"],
        final_env_steps=int(agent.global_step),
        stopped_early=int(agent.global_step)
        < (args.total_steps // args.timesteps_per_iter) * args.timesteps_per_iter,
    )


def main() -> None:
    args = parse_args()
    import torch

    torch.set_num_threads(args.threads)
    import mo_gymnasium as mo_gym
    from morl_baselines.common.weights import equally_spaced_weights

    env_cfg = ENVS[args.env]
    if args.algo == "gpi_pd":
        if args.impl != "torch":
            raise SystemExit("--algo gpi_pd is morl-baselines' torch GPIPD: use --impl torch")
        hp = {**env_cfg["hp"], **GPI_PD_MODEL.get(args.env, {}), **GPI_PD_HP}
    else:
        hp = {**env_cfg["hp"], **COMMON_HP}
    for item in args.hp:
        key, value = item.split("=", 1)
        hp[key] = json.loads(value)
    if args.impl == "jax":
        hp = {k: v for k, v in hp.items() if k not in TORCH_ONLY}
    cfg = dict(
        gamma=args.gamma if args.gamma is not None else env_cfg["gamma"],
        ref_point=args.ref_point or env_cfg["ref_point"],
        hp=hp,
    )
    reward_dim = mo_gym.make(args.env).unwrapped.reward_space.shape[0]
    if args.weights_json:
        weights = [list(map(float, w)) for w in json.loads(Path(args.weights_json).read_text())]
    else:
        weights = [w.tolist() for w in equally_spaced_weights(reward_dim, args.num_weights)]
    assert len(cfg["ref_point"]) == reward_dim and all(len(w) == reward_dim for w in weights)

    out = Path(args.out)
    result = dict(
        implementation=f"morl-baselines {ALGO_NAMES[args.algo]} ({args.impl})",
        env=args.env,
        gamma=cfg["gamma"],
        ref_point=cfg["ref_point"],
        weights=weights,
        total_steps=args.total_steps,
        eval_every_steps=args.eval_every_steps,
        eval_episodes=args.eval_episodes,
        timesteps_per_iter=args.timesteps_per_iter,
        hyperparameters=hp,
        versions={
            p: version(p)
            for p in ("morl-baselines", "torch", "mo-gymnasium", "gymnasium", "numpy")
            + (("jax", "flax") if args.impl == "jax" else ())
        },
        cpu=cpu_model(),
        torch_threads=args.threads,
        curves=[],
    )
    for seed in range(args.seeds):
        curve = dict(seed=seed, points=[])
        result["curves"].append(curve)

        def on_point(points, curve=curve):
            curve["points"] = points
            write_json_atomic(out, result)

        curve.update(run_seed(args, seed, cfg, weights, on_point))
        write_json_atomic(out, result)
        last = curve["points"][-1] if curve["points"] else {}
        print(
            f"seed {seed}: {curve['final_env_steps']} steps in {curve['total_seconds']:.1f} s, "
            f"EUM {last.get('eum')}, HV {last.get('hypervolume')}",
            flush=True,
        )


if __name__ == "__main__":
    main()
