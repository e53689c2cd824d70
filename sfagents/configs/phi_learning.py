"""Learned features (paper Fig. 5B): phi_tilde of dimension c by multitask regression, the SFs
of the policies eye(c) over phi_tilde, then w regressed on phi_tilde from the true reward.

  python -m launch.main --config=phi_learning:dim=2 --workdir=runs/phi_2
  python -m launch.main --config=phi_learning:dim=3,quick --workdir=runs/phi_3q

Three stages, each resumable, in the run directory: `phi_model/` (the feature
model and its held-out error on w3), `sf/` (an SF run over phi_tilde; its
`library/`), `regress_w/` (the Fig. 5B curve: 100 training episodes of one
environment, 100 evaluation episodes after each, online estimator).
"""

from sfagents.configs import base


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "phi_learning", allowed=("dim",))
    dim = pairs.get("dim", "2")
    if dim not in ("2", "3", "4"):
        raise ValueError(f"phi_learning argument dim={dim!r} is invalid: allowed 2, 3, 4")
    c.job = "phi_learning"
    c.phi_learning.heldout_tasks = base.CIRCLE_TASKS
    c.phi_learning.dim = int(dim)
    c.env.kwargs.task = "linear"
    c.env.w = (1.0, -1.0)
    if "quick" in (arg or "").split(","):
        c.phi_learning.iterations = 200
        c.phi_learning.fill_iterations = 60
        c.phi_learning.sf_episodes = 500
        c.phi_learning.regress_episodes = 10
        c.phi_learning.regress_eval_episodes = 20
    return c
