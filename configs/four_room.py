"""Four-Room (MO-Gymnasium's four-room-v0, docs/environments.md): Q-learning on one task, or
the SFs of the three one-hot tasks saved as a library for GPI (Alegre et al. 2022's setting:
gamma 0.95, 200-step episodes).

  python -m launch.main --config=configs/four_room.py:agent=sf --workdir=runs/four_room_sf
  python -m launch.main --config=configs/four_room.py:agent=dqn --workdir=runs/four_room_dqn
  python -m launch.main --config=configs/four_room.py:agent=sf,quick --workdir=runs/fr_q

Training scores GPI (agent sf) or the greedy policy (agent dqn) on env.w; the library's
GPI on the 33 test tasks is a `gpi_eval` job.
"""

import ml_collections

from configs import base

ONE_HOT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "configs/four_room.py", allowed=("agent",))
    agent = pairs.get("agent", "sf")
    if agent not in ("sf", "dqn"):
        raise ValueError(
            f"configs/four_room.py argument agent={agent!r} is invalid: allowed sf, dqn"
        )
    c.agent = agent
    c.env.name = "four_room"
    c.env.kwargs = ml_collections.ConfigDict()
    c.env.episode_length = 200
    c.env.w = (1.0, -1.0, 0.5)
    c.sf.policies = ONE_HOT
    c.learner.discount = 0.95
    c.train.num_episodes = 4_000
    c.train.eval_every_episodes = 200
    c.train.eval_episode_length = 200
    c.train.final_eval_episodes = 100
    if "quick" in (arg or "").split(","):
        c.train.num_episodes = 200
        c.train.eval_every_episodes = 50
    return c
