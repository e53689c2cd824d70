"""Paper Fig. 5A's Q-learning: 20,000 episodes of 50 steps (10^6 transitions) on w3 = [1, -1].

python -m launch.main --config=dqn_w3 --workdir=runs/dqn_w3
python -m launch.main --config=dqn_w3:quick --workdir=runs/dqn_w3_quick
"""

from sfagents.configs import base


def get_config(arg: str | None = None):
    c, _ = base.make(arg, "dqn_w3")
    c.env.kwargs.task = "linear"
    c.env.w = (1.0, -1.0)
    return c
