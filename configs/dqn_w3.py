"""Paper Fig. 5A's Q-learning: 20,000 episodes of 50 steps (10^6 transitions) on w3 = [1, -1].

python -m launch.main --config=configs/dqn_w3.py --workdir=runs/dqn_w3
python -m launch.main --config=configs/dqn_w3.py:quick --workdir=runs/dqn_w3_quick
"""

from configs import base


def get_config(arg: str | None = None):
    c, _ = base.make(arg, "configs/dqn_w3.py")
    c.env.kwargs.task = "linear"
    c.env.w = (1.0, -1.0)
    return c
