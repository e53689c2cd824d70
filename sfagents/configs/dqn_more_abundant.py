"""Paper Fig. 7's Q-learning over primitive actions on the "more abundant" task.

python -m launch.main --config=dqn_more_abundant --workdir=runs/dqn_more_abundant
python -m launch.main --config=dqn_more_abundant:quick --workdir=runs/dqn_ma_quick
"""

from sfagents.configs import base


def get_config(arg: str | None = None):
    c, _ = base.make(arg, "dqn_more_abundant")
    c.env.kwargs.task = "more_abundant"
    return c
