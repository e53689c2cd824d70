"""Learned features of several dimensions trained together (paper Fig. 5B's phi_tilde for
c = 2, 3, 4), for `sfagents/configs/phi_learning.py`'s `phi_learning.model`:

  python -m launch.main --config=phi_features --workdir=runs/phi_features
  python -m launch.main --config=phi_learning:dim=3 --workdir=runs/phi_3 \
      --config.phi_learning.model=runs/phi_features/phi_3

It writes DIR/phi_<c>/ for every c, each the model (and held-out error on w3) that a
`phi_learning` job of that c would train itself, bit for bit: the models learn from one
stream of data, collected once (`feature_learning.train_together`).
"""

from sfagents.configs import base


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "phi_features", allowed=("dims",))
    c.job = "phi_features"
    c.phi_learning.heldout_tasks = base.CIRCLE_TASKS
    dims = pairs.get("dims", "234")
    if not dims or any(d not in "234" for d in dims) or len(set(dims)) != len(dims):
        raise ValueError(
            f"phi_features argument dims={dims!r} is invalid: allowed distinct "
            "digits of 2, 3, 4 (e.g. 234)"
        )
    c.phi_learning.dims = tuple(int(d) for d in dims)
    if "quick" in (arg or "").split(","):
        c.phi_learning.iterations = 200
        c.phi_learning.fill_iterations = 60
    return c
