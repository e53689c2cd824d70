"""Paper Fig. 7's Q-learning over primitive actions on the "more abundant" task.

python -m launch.main --config=configs/dqn_more_abundant.py --workdir=runs/dqn_more_abundant
python -m launch.main --config=configs/dqn_more_abundant.py:quick --workdir=runs/dqn_ma_quick
"""

from configs import base


def get_config(arg: str | None = None):
    c, _ = base.make(arg, "configs/dqn_more_abundant.py")
    c.env.kwargs.task = "more_abundant"
    return c
