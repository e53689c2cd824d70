"""A policy library built by linear support with learned SFs (issue 23; docs/library_building.md).

  python -m launch.main --config=build_library:env=deep_sea_treasure,method=sfols \
      --workdir=runs/build_dst_sfols

env: four_room, deep_sea_treasure, minecart, resource_gathering, fruit_tree or scavenger;
method: sfols, gpi_ls, random or extremes; learner: auto (tabular SFs where the environment
is tabular: Four-Room, Deep Sea Treasure, Fruit Tree; else SF networks), network, tabular
or usfa (one w-conditioned network per seed, GPI-LS's learner);
weights=FILE: the evaluation weights, a JSON list of task vectors (default: the lattice).
Every iteration trains one new SF policy per seed for the w its method asks (train.* is
that policy's budget) and scores GPI over the library so far: EUM over the evaluation
weights, hypervolume above the reference point, and, where the environment is tabular,
the maximum utility loss and the test tasks' return against the exact optima.

  four_room          SFOLS's protocol (Alegre et al. 2022): gamma 0.95, GPI on the 33 test
                     tasks as a fraction of their exact optima.
  deep_sea_treasure  gamma 0.99 and the reference point (0, -25) of morl-baselines'
                     example; the learned front against the exact convex coverage set.
  minecart           gamma 0.98, the reference point (0, 0, -200) and the budget of
                     morl-baselines' GPI-PD example (15 policies of 10,000 steps, every
                     one asked: build.min_policies), GPI-LS's learner (learner=usfa); the
                     test tasks SFOLS's Four-Room set, per-task returns (no exact optimum).
  scavenger          Fig. 6's protocol: GPI's undiscounted return on the 19 test tasks;
                     linear support on the three quadrants of their circle (`build.faces`),
                     each policy 10,000 episodes, as Fig. 6A's sets spend per policy.
"""

import json

import ml_collections
import numpy as np

from sfagents.configs import base, mo_env

# Deep Sea Treasure's test tasks: 20 weights between the evaluation lattice's points.
DST_TASKS = tuple(((i + 0.5) / 20, 1 - (i + 0.5) / 20) for i in range(20))
SETTINGS = {
    "four_room": dict(
        gamma=0.95, ref_point=(-1.0, -1.0, -1.0), test_tasks=mo_env.SETTINGS["four_room"]["tasks"],
        episodes=2000, max_policies=12, value_episodes=1, exact_ccs=False,
        tabular_episodes=5000, tabular_policies=16,
    ),
    "deep_sea_treasure": dict(
        gamma=0.99, ref_point=(0.0, -25.0), test_tasks=DST_TASKS, episodes=200, max_policies=12,
        value_episodes=1, exact_ccs=True, tabular_episodes=200, tabular_policies=24,
    ),
    # morl-baselines' GPI-PD example: 15 iterations of 10,000 steps, GPI-LS's learner
    "minecart": dict(
        gamma=0.98, ref_point=(0.0, 0.0, -200.0), test_tasks=mo_env.sfols_test_tasks(),
        episodes=10, max_policies=15, min_policies=15, value_episodes=5, exact_ccs=False,
        eval_divisions=5, learner="usfa", usfa=dict(updates=4),
    ),
    # random attacks: not tabular; gamma 0.99, where its front is richest
    "resource_gathering": dict(
        gamma=0.99, ref_point=(-1.0, -1.0, -1.0),
        test_tasks=mo_env.SETTINGS["resource_gathering"]["tasks"], episodes=1000,
        max_policies=8, value_episodes=20, exact_ccs=False,
    ),
    # morl-baselines' gamma 0.99; every return >= 0 (the origin as reference point); OLS's
    # corner enumeration cannot reach the 64-point CCS in 6-D (exact_ccs off; every fruit
    # is on the CCS: env.pareto_front); the tabular learner 12 policies of 2,000 episodes
    "fruit_tree": dict(
        gamma=0.99, ref_point=(0.0,) * 6, test_tasks=mo_env.SETTINGS["fruit_tree"]["tasks"],
        episodes=2000, max_policies=12, value_episodes=1, exact_ccs=False, eval_divisions=4,
        tabular_episodes=2000, tabular_policies=12,
    ),
}  # fmt: skip
# Scavenger under Fig. 6's protocol: the 19 test tasks, undiscounted 50-step returns, each
# policy the budget Fig. 6A's sets spend per policy (10,000 episodes); linear support on
# the three quadrants of the tasks' circle (u = (sin theta, cos theta), theta in -90..180).
SCAVENGER = dict(
    gamma=0.9, ref_point=(-1.0, -1.0), episodes=10_000, max_policies=6, value_episodes=100,
    faces=((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0)),
)  # fmt: skip


def _fig6_weights():
    """Fig. 6's 19 directions on the L1 circle: the weights EUM is taken over."""
    from sfagents import gpi_eval

    u = gpi_eval.fig6_tasks()
    return tuple(tuple(round(float(x), 6) for x in w / np.abs(w).sum()) for w in u)


def _scavenger(c, pairs):
    from sfagents import gpi_eval

    s = SCAVENGER
    c.job = "build_library"
    c.agent = "sf"
    c.env.w = ()
    c.train.num_episodes = c.train.eval_every_episodes = s["episodes"]
    c.train.final_eval_episodes = 0
    c.build.method = pairs.get("method", "sfols")
    c.build.learner = pairs.get("learner", "auto")
    c.build.max_policies = s["max_policies"]
    c.build.faces = s["faces"]
    c.build.eval_weights = _fig6_weights()
    c.build.test_tasks = tuple(tuple(float(x) for x in w) for w in gpi_eval.fig6_tasks())
    c.build.test_discount = 1.0
    c.build.ref_point = s["ref_point"]
    c.build.value_episodes = s["value_episodes"]
    return c


def read_weights(path: str) -> tuple:
    """The task vectors of a JSON file (a list of lists of numbers); ValueError in one line,
    naming `weights=`, for a missing, unreadable or malformed file."""
    where = f"build_library argument weights={path!r} is invalid"
    try:
        with open(path) as f:
            data = json.load(f)
    except OSError as error:
        raise ValueError(f"{where}: {error.strerror}") from None
    except ValueError as error:  # json.JSONDecodeError, UnicodeDecodeError
        raise ValueError(f"{where}: not JSON ({error})") from None
    rows = data if isinstance(data, list) and data else None
    ok = rows is not None and all(
        isinstance(w, list) and w and all(isinstance(x, int | float) for x in w) for w in rows
    )
    if not ok:
        raise ValueError(f"{where}: allowed a JSON list of task vectors (lists of numbers)")
    return tuple(tuple(float(x) for x in w) for w in rows)


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "build_library", allowed=("env", "method", "weights", "learner"))
    env = pairs.get("env", "deep_sea_treasure")
    if env not in (*SETTINGS, "scavenger"):
        raise ValueError(
            f"build_library argument env={env!r} is invalid: allowed {[*SETTINGS, 'scavenger']}"
        )
    if env == "scavenger":
        c = _scavenger(c, pairs)
        if "quick" in (arg or "").split(","):
            c.train.num_episodes = c.train.eval_every_episodes = 40
            c.build.max_policies = 3
            c.build.value_episodes = 4
        return c
    s = SETTINGS[env]
    c.job = "build_library"
    c.agent = "sf"
    c.env.name = env
    c.env.kwargs = ml_collections.ConfigDict(s.get("kwargs", {}))
    c.env.episode_length = mo_env.SETTINGS[env]["episode_length"]
    c.env.w = ()
    c.learner.discount = s["gamma"]
    c.train.num_episodes = s["episodes"]
    c.train.eval_every_episodes = s["episodes"]  # one point per policy: the library is scored
    c.train.eval_episode_length = c.env.episode_length
    c.train.final_eval_episodes = 0
    c.checkpoint.every_evals = 1
    c.build.method = pairs.get("method", "sfols")
    c.build.max_policies = s["max_policies"]
    c.build.learner = pairs.get("learner", s.get("learner", "auto"))
    c.build.min_policies = s.get("min_policies", 0)
    c.build.usfa.update(s.get("usfa", {}))
    if "tabular_episodes" in s and c.build.learner != "network":  # the tabular learner's budget
        c.train.num_episodes = c.train.eval_every_episodes = s["tabular_episodes"]
        c.build.max_policies = s["tabular_policies"]
    c.build.test_tasks = s["test_tasks"]
    c.build.ref_point = s["ref_point"]
    c.build.value_episodes = s["value_episodes"]
    c.build.exact_ccs = s["exact_ccs"]
    c.build.eval_divisions = s.get("eval_divisions", 10)
    if "weights" in pairs:  # a JSON list of evaluation weights, e.g. another tool's
        c.build.eval_weights = read_weights(pairs["weights"])
    if "quick" in (arg or "").split(","):
        c.train.num_episodes = c.train.eval_every_episodes = 40
        c.build.max_policies = 4
    return c
