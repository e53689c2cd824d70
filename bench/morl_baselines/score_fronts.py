"""Score another implementation's fronts with morl-baselines' own metric functions.

So that both sides of the side-by-side benchmark (issue 23 item 4) are scored by the same
code. Runs inside bench/.venv-morl:

    bench/.venv-morl/bin/python bench/morl_baselines/score_fronts.py IN.json OUT.json

IN.json holds
    {"weights": [[...], ...], "ref_point": [...],
     "curves": [{"seed": int, "points": [{"env_steps": int, "seconds": float,
                                          "front": [[...], ...]}, ...]}, ...]}
where each front has one value vector per weight, in the order of "weights". OUT.json is
the same structure (every other key kept) with "eum", "hypervolume" and "mean_utility"
added to each point, computed exactly as run_gpi_ls.py scores morl-baselines' own fronts:
EUM = morl_baselines.common.performance_indicators.expected_utility(front, weights),
hypervolume = ...performance_indicators.hypervolume(ref_point, front), and mean_utility
= the mean over weights of w . front[i] (the library's "Mean Utility - GPI").
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")

from run_gpi_ls import score, write_json_atomic  # noqa: E402  (same folder)


def score_file(data: dict) -> dict:
    """Add the metrics to every point of `data` (in place) and return it."""
    weights, ref_point = data["weights"], data["ref_point"]
    for curve in data["curves"]:
        for point in curve["points"]:
            front = point["front"]
            if len(front) != len(weights):
                raise ValueError(
                    f"seed {curve.get('seed')} step {point.get('env_steps')}: "
                    f"{len(front)} value vectors for {len(weights)} weights"
                )
            point.update(score(front, weights, ref_point))
    from importlib.metadata import version

    data["scored_by"] = f"morl-baselines {version('morl-baselines')} performance_indicators"
    return data


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("inp", help="fronts JSON of another implementation")
    p.add_argument("out", help="where to write the scored JSON")
    args = p.parse_args()
    data = score_file(json.loads(Path(args.inp).read_text()))
    write_json_atomic(Path(args.out), data)
    for curve in data["curves"]:
        last = curve["points"][-1] if curve["points"] else {}
        print(
            f"seed {curve.get('seed')}: {len(curve['points'])} points, last EUM {last.get('eum')}, "
            f"HV {last.get('hypervolume')}"
        )


if __name__ == "__main__":
    main()
