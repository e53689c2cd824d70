"""Redraws a paper figure from finished run directories (no training).

python -m launch.figure --figure=7 --omega=runs/omega --dqn=runs/dqn_more_abundant --out=runs
"""

from __future__ import annotations

import sys

from absl import app, flags

_FIGURE = flags.DEFINE_enum("figure", "7", ["7"], "Which figure.")
_OMEGA = flags.DEFINE_string("omega", None, "Fig. 7: the omega run directory.")
_DQN = flags.DEFINE_string("dqn", None, "Fig. 7: the Q-learning run directory (optional).")
_OUT = flags.DEFINE_string("out", ".", "Directory for the PNGs.")


def main(argv):
    del argv
    from sfagents import figures

    if not _OMEGA.value:
        print("error: --omega is required: an omega run directory", file=sys.stderr)
        return 2
    try:
        paths = figures.fig7(_OMEGA.value, _DQN.value, _OUT.value)
    except (FileNotFoundError, KeyError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print("\n".join(paths))
    return 0


if __name__ == "__main__":
    app.run(main)
