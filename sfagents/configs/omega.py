"""Preferences as actions (paper Fig. 7): omega over the 8 preference vectors, executing GPI
with the SF library of Pi12 on the "more abundant" task; 20,000 episodes of 50 steps.

  python -m launch.main --config=sf_library:policies=12 --workdir=runs/sf_12
  python -m launch.main --config=omega --workdir=runs/omega
  python -m launch.main --config=omega:hold=until_pickup --workdir=runs/omega_pickup

`library=PATH` picks another library (default runs/sf_12/library); `hold=K`
holds each chosen w for K steps, `hold=until_pickup` until it collects an
object that w rewards (w . phi > 0; at most 50 steps, and one step for a w that rewards
no type). `--config.omega.vectors=9` adds the paper's [0, 0] to the eight. The run
also evaluates GPI with the fixed w in {[1, 1], [1, 0], [1, -1]} on the same task
(`fixed_w.json`).
"""

from sfagents.configs import base


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "omega", allowed=("library", "hold"))
    c.agent = "omega"
    c.env.kwargs.task = "more_abundant"
    c.omega.library = pairs.get("library", "runs/sf_12/library")
    hold = pairs.get("hold", "1")
    if hold == "until_pickup":
        c.omega.until_pickup = True
        c.omega.hold_steps = 50
    elif hold.isdigit() and int(hold) >= 1:
        c.omega.hold_steps = int(hold)
    else:
        raise ValueError(
            f"omega argument hold={hold!r} is invalid: allowed a positive int or 'until_pickup'"
        )
    return c
