"""Four-Room (MO-Gymnasium's four-room-v0, docs/environments.md): Q-learning on one task, or
the SFs of the three one-hot tasks saved as a library, then its GPI on the 33 test tasks
beside their exact optima (Alegre et al. 2022's setting: gamma 0.95, 200-step episodes).

  python -m launch.main --config=configs/four_room.py:agent=sf --workdir=runs/four_room_sf
  python -m launch.main --config=configs/four_room.py:agent=gpi --workdir=runs/four_room_gpi
  python -m launch.main --config=configs/four_room.py:agent=dqn --workdir=runs/four_room_dqn

Training scores GPI (agent sf) or the greedy policy (agent dqn) on env.w. agent=gpi is a
`gpi_eval` job over `library=PATH` (default runs/four_room_sf/library): one episode per
task and seed (the environment and GPI are deterministic), discounted by gamma.
"""

import ml_collections
import numpy as np

from configs import base

ONE_HOT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
# Alegre et al. 2022's test set: 30 task vectors drawn from Dirichlet(1, 1, 1) (here from
# numpy's generator with seed 0, to 4 decimals) and the three one-hot ones.
TEST_TASKS = (
    tuple(
        tuple(float(x) for x in np.round(row, 4))
        for row in np.random.default_rng(0).dirichlet((1.0, 1.0, 1.0), 30)
    )
    + ONE_HOT
)
AGENTS = ("sf", "dqn", "gpi")


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "configs/four_room.py", allowed=("agent", "library"))
    agent = pairs.get("agent", "sf")
    if agent not in AGENTS:
        raise ValueError(
            f"configs/four_room.py argument agent={agent!r} is invalid: allowed {list(AGENTS)}"
        )
    if agent == "gpi":
        c.job = "gpi_eval"
        c.gpi_eval.libraries = ("Pi_onehot=" + pairs.get("library", "runs/four_room_sf/library"),)
        c.gpi_eval.tasks = TEST_TASKS
        c.gpi_eval.discount = 0.95
        c.gpi_eval.num_episodes = 1
        return c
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
