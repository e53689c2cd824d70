"""Successor features of a policy set (paper Fig. 5A's zero-shot line, Fig. 6A and 6B).

The argument names the set by the indices of its task vectors (protocol section
4.3): w1 = [1, 0], w2 = [0, 1], w3 = [1, -1], w4 = [-1, 1], w5 = [1, 1], in the
order named; e.g. `policies=12` is Pi12 = {pi_[1,0], pi_[0,1]} and
`policies=42513` the largest growing set of Fig. 6B.

  python -m launch.main --config=sf_library:policies=12 --workdir=runs/sf_12
  python -m launch.main --config=sf_library:policies=12,quick --workdir=runs/sf_12q

Budget (protocol section 2): 40-step episodes, 10,000 per policy and at least
20,000 per set. The run's `library/` directory is the saved SF library;
evaluation during training is GPI over the set on env.w = w3.

agent=usfa trains one universal SF network on the set's tasks instead, with the same
budget (docs/usfa.md); z picks its policy vectors per episode (`Z_DISTRIBUTIONS`):
tasks (the training tasks alone), gaussian (Borsa et al.'s N(w_i, 0.1^2 I), 5 a
episode, the first w_i itself) or wide (the same with sigma 0.5).

  python -m launch.main --config=sf_library:policies=12,agent=usfa,z=wide \
      --workdir=runs/usfa_12_wide
"""

from sfagents.configs import base

TASKS = {
    "1": (1.0, 0.0),
    "2": (0.0, 1.0),
    "3": (1.0, -1.0),
    "4": (-1.0, 1.0),
    "5": (1.0, 1.0),
}
SETS = ("12", "34", "5", "4", "42", "425", "4251", "42513")
# agent=usfa: z=<name> -> (usfa.num_z, usfa.sigma)
Z_DISTRIBUTIONS = {"tasks": (1, 0.0), "gaussian": (5, 0.1), "wide": (5, 0.5)}


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "sf_library", allowed=("policies", "agent", "z"))
    name = pairs.get("policies", "12")
    if not name or any(ch not in TASKS for ch in name) or len(set(name)) != len(name):
        raise ValueError(
            f"sf_library argument policies={name!r} is invalid: allowed digits 1-5 "
            f"without repeats, e.g. one of {list(SETS)}"
        )
    agent, z = pairs.get("agent", "sf"), pairs.get("z", "gaussian")
    if agent not in ("sf", "usfa") or z not in Z_DISTRIBUTIONS:
        raise ValueError(
            f"sf_library arguments agent={agent!r}, z={z!r} are invalid: allowed "
            f"agent sf or usfa, z one of {list(Z_DISTRIBUTIONS)}"
        )
    c.agent = agent
    c.sf.policies = c.usfa.tasks = tuple(TASKS[ch] for ch in name)
    c.usfa.num_z, c.usfa.sigma = Z_DISTRIBUTIONS[z]
    c.env.episode_length = 40
    c.env.w = TASKS["3"]
    c.train.num_episodes = max(20_000, 10_000 * len(name))
    c.train.eval_every_episodes = 500
    if "quick" in (arg or "").split(","):
        c.train.num_episodes = 500
        c.train.eval_every_episodes = 125
    return c
