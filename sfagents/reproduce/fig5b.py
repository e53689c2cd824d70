"""Fig. 5B: the first 30 episodes of a w regressed online, with true and learned features.

Runs (DIR/runs/<name>):
  regress_w             the true phi: the first 30 episodes of Fig. 5A's run (over sf_12).
  phi_features          learns phi_tilde of dimension 2, 3 and 4 by multitask regression,
                        the three on one stream of data, each as its phi_c would alone
                        (`tiny`: dimension 2 only, the same jobs in less time).
  phi_2, phi_3, phi_4   each takes its model from phi_features, learns the SFs over it
                        and regresses w on w3's reward for the 30 episodes the figure
                        shows (`fig5b_episodes`). Their final scores are not read, so
                        they skip the final evaluation.
"""

from __future__ import annotations

import json
import os

import numpy as np

from sfagents import figures
from sfagents.reproduce.common import curve_points, final_score, fmt, read_results
from sfagents.reproduce.fig5a import regress_w
from sfagents.reproduce.plan import Budget, Job, final_eval, sf_12

EPISODES = (1, 2, 10, 30)  # the report's columns


def jobs(b: Budget, runs: str) -> list[Job]:
    features = [f"num_seeds={b.seeds}"]
    if b.phi_iterations is not None:
        features += [
            f"phi_learning.iterations={b.phi_iterations}",
            f"phi_learning.fill_iterations={max(1, b.phi_iterations // 4)}",
        ]
    phi = [  # their models come from phi_features, which they check against these
        *features,
        *final_eval(b, read=False),
        f"phi_learning.regress_episodes={b.fig5b_episodes}",
        f"phi_learning.regress_eval_episodes={b.regress_eval_episodes}",
    ]
    if b.phi_sf_episodes is not None:
        phi.append(f"phi_learning.sf_episodes={b.phi_sf_episodes}")
    model = lambda c: f"phi_learning.model={os.path.join(runs, 'phi_features', f'phi_{c}')}"
    dims = "".join(map(str, b.phi_dims))
    return [
        sf_12(b),
        regress_w(b, runs),
        Job("phi_features", f"phi_features.py:dims={dims}", tuple(features)),
        *[
            Job(f"phi_{c}", f"phi_learning.py:dim={c}", (*phi, model(c)), ("phi_features",))
            for c in b.phi_dims
        ],
    ]


def learned_dims(runs: str) -> tuple[int, ...]:
    """The dimensions the plan's phi_features run learned (its config's)."""
    with open(os.path.join(runs, "phi_features", "config.json")) as f:
        return tuple(json.load(f)["phi_learning"]["dims"])


def _curves(runs: str, label) -> dict[str, str]:
    """The runs of the figure's curves, by `label(c)` (None: the true phi)."""
    out = {label(None): os.path.join(runs, "regress_w")}
    out |= {label(c): os.path.join(runs, f"phi_{c}", "regress_w") for c in learned_dims(runs)}
    return out


def collect(runs: str) -> dict:
    label = lambda c: "true_phi" if c is None else f"learned_phi_{c}"
    out = {name: curve_points(d, "episodes", 30) for name, d in _curves(runs, label).items()}
    models = {
        f"learned_phi_{c}": read_results(os.path.join(runs, f"phi_{c}"))["phi_model"]
        for c in learned_dims(runs)
    }
    out["heldout_w3_mse"] = {name: m["heldout_mse"] for name, m in models.items()}
    # The 19 directions of Fig. 6's tasks: the fraction of each one's reward variance that
    # phi_tilde leaves unexplained, its worst and its median over the tasks (seed means).
    out["heldout_circle_unexplained"] = {
        name: {
            "max": max(t["mean"] for t in m["heldout_tasks_unexplained"]),
            "median": float(np.median([t["mean"] for t in m["heldout_tasks_unexplained"]])),
            "n_tasks": len(m["heldout_tasks_unexplained"]),
        }
        for name, m in models.items()
        if m.get("heldout_tasks_unexplained")
    }
    return out


def draw(runs: str, out_dir: str) -> list[str]:
    label = lambda c: "true phi" if c is None else f"learned phi, d={c}"
    gpi = final_score(os.path.join(runs, "sf_12"))
    path = figures.fig5(
        _curves(runs, label),
        os.path.join(out_dir, "fig5b.png"),
        (gpi["mean"], gpi["sem"]),
        x="episodes",
        max_x=30,
        title="Fig. 5B: regressed w, first 30 episodes",
    )
    return [path]


def section(f: dict) -> list[str]:
    learned = list(f["heldout_w3_mse"])  # learned_phi_<c>
    dims = [name.removeprefix("learned_phi_") for name in learned]
    lines = [
        "## Fig. 5B: the first 30 episodes, true and learned features",
        "",
        "GPE + GPI with w regressed online on w3's reward, evaluated after each training "
        "episode: with the true phi over Pi12 (the first 30 episodes of `regress_w`), and "
        f"with phi_tilde of dimension {', '.join(dims)} learned by multitask regression "
        "(together on one stream of data, `phi_features`, each as it would learn alone), "
        f"its SFs learned for eye(c) ({', '.join(f'`phi_{c}`' for c in dims)}). The paper "
        "shows the learned features reaching the "
        "true features' level within these episodes (protocol 4.2 gives no number).",
        "",
        "| features | " + " | ".join(f"episode {e}" for e in EPISODES) + " |",
        "|---|---|---|---|---|",
    ]
    for name in ("true_phi", *learned):
        cells = []
        for e in EPISODES:
            p = [q for q in f[name] if q["episodes"] == e]
            cells.append(fmt(p[0]) if p else "n/a")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    mse, circle = f["heldout_w3_mse"], f.get("heldout_circle_unexplained", {})
    return lines + [
        "",
        "Reward-regression error of phi_tilde on the held-out w3 (mean squared error): "
        + ", ".join(f"c={n[-1]}: {mse[n]['mean']:.2g}" for n in mse)
        + ". On tasks in the 19 directions of Fig. 6's, the fraction of the reward's "
        "variance left unexplained, worst and median over the tasks: "
        + (
            ", ".join(f"c={n[-1]}: {v['max']:.2g} and {v['median']:.2g}" for n, v in circle.items())
            or "n/a"
        )
        + ". What this does and does not show: w3 = [1, -1] is -1 x w4, a training task, "
        "and the four training tasks span every task of these two features, so a small "
        "error on any of them says that phi_tilde fits the training rewards well (their "
        "span holds every linear task), not that it generalises beyond them; a task "
        "outside that span would need features with more than two true dimensions.",
        "",
        "![Fig. 5B](fig5b.png)",
        "",
    ]
