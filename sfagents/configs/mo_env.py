"""The MO-Gymnasium ports (docs/environments.md): Q-learning on one task, or the SFs of the
one-hot tasks saved as a library, then its zero-shot GPI on test tasks beside their exact
optima where the environment is tabular (the setting of Alegre et al. 2022: gamma 0.95).

  python -m launch.main --config=mo_env:env=four_room,agent=sf \
      --workdir=runs/four_room_sf
  python -m launch.main --config=mo_env:env=four_room,agent=gpi \
      --workdir=runs/four_room_gpi
  python -m launch.main --config=mo_env:env=four_room,agent=dqn \
      --workdir=runs/four_room_dqn

env: four_room, deep_sea_treasure, minecart, resource_gathering or fruit_tree. Training
scores GPI (agent sf; agent usfa, one universal SF network of the same tasks,
docs/usfa.md) or the greedy policy (agent dqn) on env.w. agent=gpi is a `gpi_eval` job
over `library=PATH` (default runs/<env>_sf/library) on the environment's test tasks,
returns discounted by gamma; one episode per task and seed where the environment and GPI
are deterministic."""

import ml_collections
import numpy as np

from sfagents.configs import base


def one_hot(d: int) -> tuple:
    return tuple(tuple(float(i == j) for j in range(d)) for i in range(d))


def dirichlet(d: int, n: int) -> tuple:
    """n task vectors from Dirichlet(1, ..., 1) (numpy's generator, seed 0), to 4 decimals."""
    draws = np.random.default_rng(0).dirichlet(np.ones(d), n)
    return tuple(tuple(float(x) for x in np.round(row, 4)) for row in draws)


def sfols_test_tasks() -> tuple:
    """Alegre et al. 2022's Four-Room test set, as their experiments/run_fourroom.py draws
    it: 30 Dirichlet(1, 1, 1) draws of numpy's generator seeded 42, then the one-hot tasks."""
    draws = np.random.default_rng(42).dirichlet(np.ones(3), 30)
    return tuple(tuple(float(x) for x in row) for row in draws) + one_hot(3)


def simplex(n: int) -> tuple:
    """n task vectors (a, 1 - a) equally spaced on the 2-simplex."""
    return tuple((round(float(a), 4), round(1.0 - float(a), 4)) for a in np.linspace(0, 1, n))


# Per environment: time limit, evaluation task w while training, training budget in
# episodes, test tasks, and GPI episodes per test task (1 where nothing is random).
SETTINGS = {
    # Alegre et al. 2022's test set: 30 Dirichlet(1, 1, 1) draws and the three one-hot tasks
    "four_room": dict(
        episode_length=200, w=(1.0, -1.0, 0.5), episodes=4_000,
        tasks=sfols_test_tasks(), test_episodes=1,
    ),
    # treasure against time: 11 weights on the simplex
    "deep_sea_treasure": dict(
        episode_length=100, w=(0.5, 0.5), episodes=4_000, tasks=simplex(11), test_episodes=1,
    ),
    # ore 0, ore 1 and fuel: 30 Dirichlet draws and the one-hot tasks (the ore is random)
    "minecart": dict(
        episode_length=1000, w=(0.4, 0.4, 0.2), episodes=1_000,
        tasks=dirichlet(3, 30) + one_hot(3), test_episodes=10,
    ),
    # a death, gold home, gem home: 30 Dirichlet draws and the one-hot tasks (random attacks)
    "resource_gathering": dict(
        episode_length=100, w=(0.4, 0.3, 0.3), episodes=4_000,
        tasks=dirichlet(3, 30) + one_hot(3), test_episodes=20,
    ),
    # six nutrients (depth 6; env.kwargs.depth 5 or 7): 30 Dirichlet draws and the one-hot
    # tasks; its time limit the tree's own (0: the depth), so another depth reaches leaves
    "fruit_tree": dict(
        episode_length=0, w=(round(1 / 6, 4),) * 6, episodes=4_000,
        tasks=dirichlet(6, 30) + one_hot(6), test_episodes=1,
    ),
}  # fmt: skip
AGENTS = ("sf", "usfa", "dqn", "gpi")
# A box holding every feature of every step (constrained GPI's least values): Four-Room's
# are 0 or 1; Deep Sea Treasure's a treasure (at most 124 on any of its maps) and -1;
# Minecart's ore brought home (at most the capacity, 1.5) and a fuel cost above -1;
# Resource Gathering's a death (-1) or a resource brought home (1); Fruit Tree's
# nutrients (MO-Gymnasium's reward space, [0, 10]).
PHI_BOUNDS = {
    "four_room": (0.0, 1.0),
    "deep_sea_treasure": (-1.0, 124.0),
    "minecart": (-1.0, 1.5),
    "resource_gathering": (-1.0, 1.0),
    "fruit_tree": (0.0, 10.0),
}


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "mo_env", allowed=("env", "agent", "library", "usfa"))
    env = pairs.get("env", "four_room")
    agent = pairs.get("agent", "sf")
    if env not in SETTINGS:
        raise ValueError(f"mo_env argument env={env!r} is invalid: allowed {list(SETTINGS)}")
    if agent not in AGENTS:
        raise ValueError(f"mo_env argument agent={agent!r} is invalid: allowed {list(AGENTS)}")
    s = SETTINGS[env]
    c.learner.discount = 0.95  # the SFs' gamma (constrained GPI's bounds use it too)
    c.gpi_eval.phi_bounds = PHI_BOUNDS[env]
    if agent == "gpi":
        c.job = "gpi_eval"
        c.gpi_eval.libraries = ("Pi_onehot=" + pairs.get("library", f"runs/{env}_sf/library"),)
        if "usfa" in pairs:  # usfa=PATH: a USFA library beside it
            c.gpi_eval.libraries += ("USFA=" + pairs["usfa"],)
        c.gpi_eval.tasks = s["tasks"]
        c.gpi_eval.discount = 0.95
        c.gpi_eval.num_episodes = s["test_episodes"]
        return c
    c.agent = agent
    c.env.name = env
    c.env.kwargs = ml_collections.ConfigDict()
    c.env.episode_length = s["episode_length"]
    c.env.w = s["w"]
    c.sf.policies = c.usfa.tasks = one_hot(len(s["w"]))
    c.train.num_episodes = s["episodes"]
    c.train.eval_every_episodes = s["episodes"] // 20
    c.train.eval_episode_length = s["episode_length"]
    c.train.final_eval_episodes = 100
    if "quick" in (arg or "").split(","):
        c.train.num_episodes = 200
        c.train.eval_every_episodes = 50
    return c
