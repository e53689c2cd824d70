"""Write MO-Gymnasium's approximate convex coverage set of Minecart, the optimum its
examples score against (`Minecart.convex_coverage_set`), as a JSON list of value vectors.

Runs inside bench/.venv-morl (MO-Gymnasium is never a dependency of sfagents):

    bench/.venv-morl/bin/python bench/morl_baselines/minecart_ccs.py --gamma 0.98 \
        --out runs/goals/minecart_ccs.json

MO-Gymnasium builds it from straight runs to each mine and back (its `pareto_front`):
an approximation, so a learned policy may score above it on some task.
"""

from __future__ import annotations

import argparse
import json
from importlib.metadata import version

import mo_gymnasium as mo_gym
import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    env = mo_gym.make("minecart-v0").unwrapped
    ccs = np.asarray(env.convex_coverage_set(gamma=args.gamma), np.float64)
    with open(args.out, "w") as f:
        json.dump(
            {"gamma": args.gamma, "ccs": ccs.tolist(), "mo-gymnasium": version("mo-gymnasium")}, f
        )
    print(f"{len(ccs)} vectors -> {args.out}")


if __name__ == "__main__":
    main()
