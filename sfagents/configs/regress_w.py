"""Task inference: GPE + GPI with a regressed w on w3 (paper Fig. 5A's curve and Fig. 5B).

The SFs of Pi12 (a library from sfagents/configs/sf_library.py:policies=12) are fixed;
w_hat is regressed on (phi, r) from transitions of GPI under a fresh random w
at every step, one estimator step per 10 transitions of one environment.

  python -m launch.main --config=regress_w:figure=5a --workdir=runs/regress_w_5a
  python -m launch.main --config=regress_w:figure=5b,estimator=closed_form \\
      --workdir=runs/regress_w_5b_cf

figure=5a: 4,000 training episodes, 20 evaluation episodes after each;
figure=5b: 100 training episodes, 100 evaluation episodes after each.
estimator=online (Adam, lr 3e-2, w_hat ~ N(0, 0.1^2)) or closed_form (ridge).
library=PATH overrides runs/sf_12/library.
"""

from sfagents.configs import base


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "regress_w", allowed=("figure", "estimator", "library"))
    figure = pairs.get("figure", "5a")
    if figure not in ("5a", "5b"):
        raise ValueError(f"regress_w argument figure={figure!r} is invalid: allowed '5a' or '5b'")
    c.agent = "regress_w"
    c.env.kwargs.task = "linear"
    c.env.w = (1.0, -1.0)
    c.regress_w.library = pairs.get("library", "runs/sf_12/library")
    c.regress_w.estimator = pairs.get("estimator", "online")
    c.learner.learning_rate = 3e-2
    c.actor.num_envs = 1  # one environment, one estimator step per 10 of its transitions
    c.learner.unroll_length = 10
    c.train.eval_every_episodes = 1
    c.train.num_episodes = 4000 if figure == "5a" else 100
    c.train.eval_episodes = 20 if figure == "5a" else 100
    c.checkpoint.every_evals = 500 if figure == "5a" else 25
    if "quick" in (arg or "").split(","):
        c.train.num_episodes = 20
        c.checkpoint.every_evals = 10
    return c
