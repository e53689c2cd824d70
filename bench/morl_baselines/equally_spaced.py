"""Write morl-baselines' `equally_spaced_weights(dim, n)`, the weights its EUM is over by
default, as a JSON list, for sfagents' `build_library:...,weights=FILE`.

Runs inside bench/.venv-morl (the weights come from pymoo's Riesz s-energy directions, a
dependency sfagents does not take):

    bench/.venv-morl/bin/python bench/morl_baselines/equally_spaced.py --dim 3 --n 100 \
        --out runs/goals/weights_3_100.json
"""

from __future__ import annotations

import argparse
import json

from morl_baselines.common.weights import equally_spaced_weights


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dim", type=int, required=True)
    p.add_argument("--n", type=int, default=100)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    weights = [[float(x) for x in w] for w in equally_spaced_weights(args.dim, args.n)]
    with open(args.out, "w") as f:
        json.dump(weights, f)
    print(f"{len(weights)} weights of {args.dim} -> {args.out}")


if __name__ == "__main__":
    main()
