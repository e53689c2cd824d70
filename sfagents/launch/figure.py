"""Redraws a paper figure from finished run directories (no training).

  python -m launch.figure --figure=7 --omega=runs/omega --dqn=runs/dqn_more_abundant --out=runs
  python -m launch.figure --figure=5a --run=online=runs/regress_w_5a_online \\
      --run=closed_form=runs/regress_w_5a_closed_form --gpi=runs/fig5a --dqn=runs/dqn_w3 --out=runs
  python -m launch.figure --figure=5b --run=true_phi=runs/regress_w_5b_online \\
      --run=learned_phi_2=runs/phi_2/regress_w --gpi=runs/fig5a --out=runs

Each figure is drawn twice: raw means (fig<N>.png) and the 0.995 EMA (fig<N>_ema.png).
"""

from __future__ import annotations

import os
import sys

from absl import app, flags

_FIGURE = flags.DEFINE_enum("figure", "7", ["5a", "5b", "7"], "Which figure.")
_OMEGA = flags.DEFINE_string("omega", None, "Fig. 7: the omega run directory.")
_DQN = flags.DEFINE_string("dqn", None, "The Q-learning run directory (optional).")
_RUNS = flags.DEFINE_multi_string("run", [], "Fig. 5: name=run_dir of a regressed-w run.")
_GPI = flags.DEFINE_string("gpi", None, "Fig. 5: a gpi_eval directory (the true-w3 line).")
_OUT = flags.DEFINE_string("out", ".", "Directory for the PNGs.")


def draw() -> list[str]:
    from sfagents import figures

    if _FIGURE.value == "7":
        if not _OMEGA.value:
            raise ValueError("--omega is required for figure 7: an omega run directory")
        return figures.fig7(_OMEGA.value, _DQN.value, _OUT.value)
    runs = dict(entry.split("=", 1) for entry in _RUNS.value)
    if not runs:
        raise ValueError("--run=name=dir is required for figure 5 (at least one)")
    true_w = figures.gpi_true_w(_GPI.value) if _GPI.value else None
    paths = []
    for key, suffix in (("eval_return", ""), ("eval_return_ema", "_ema")):
        five_b = _FIGURE.value == "5b"
        paths.append(
            figures.fig5(
                runs,
                os.path.join(_OUT.value, f"fig{_FIGURE.value}{suffix}.png"),
                true_w,
                None if five_b else _DQN.value,
                x="episodes" if five_b else "transitions",
                key=key,
                max_x=30 if five_b else None,
                title=f"Fig. {_FIGURE.value}: task w3 = [1, -1]" + (" (EMA)" if suffix else ""),
            )
        )
    return paths


def main(argv):
    del argv
    try:
        paths = draw()
    except (FileNotFoundError, KeyError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print("\n".join(paths))
    return 0


def entry() -> None:
    """The installed command (pyproject.toml's [project.scripts])."""
    app.run(main)


if __name__ == "__main__":
    entry()
