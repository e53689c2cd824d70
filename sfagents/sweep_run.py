"""Running a sweep's groups in turn, and its summary (summary.json, summary.md, summary.png).

Layout of a sweep directory DIR:

  DIR/<member>/       config.json, metrics.jsonl, results.json (as `launch.main` writes them)
  DIR/_groups/<id>/   checkpoints/ of the group's trainer (all its slots), members.json
  DIR/summary.*       final results per member

A finished member (its results.json exists) is not run again; a group resumes
from its latest checkpoint. Across processes, every process runs every group
(the mesh spans them) and process 0 alone writes files.
"""

from __future__ import annotations

import json
import os

import jax
import numpy as np

from sfagents import atomic, metrics, parallel, plots, train
from sfagents.sweep import Group, Member, group_slots
from sfagents.trainer import Trainer

GROUPS = "_groups"


def finished(workdir: str, member: Member) -> bool:
    return os.path.exists(os.path.join(workdir, member.name, "results.json"))


def run_group(workdir: str, group: Group, progress: bool = True) -> list[dict]:
    """Trains (or resumes) one group to the end over every device of every process."""
    num_devices = len(jax.devices())
    slots, starts = group_slots(group, num_devices)
    first = group.members[0].settings
    trainer = Trainer(first, mesh=parallel.global_mesh(len(slots.seed)), slots=slots)
    outputs = [
        train.Output(m.settings, os.path.join(workdir, m.name), start)
        for m, start in zip(group.members, starts, strict=True)
    ]
    group_dir = os.path.join(workdir, GROUPS, group.id)
    if jax.process_index() == 0:
        layout = [{"name": m.name, "start": s} for m, s in zip(group.members, starts, strict=True)]
        metrics.write_json(os.path.join(group_dir, "members.json"), layout)
    return train.run_outputs(trainer, outputs, os.path.join(group_dir, "checkpoints"), progress)


def summarize(workdir: str, all_members: list[Member]) -> list[dict]:
    """Writes DIR/summary.json, summary.md and summary.png from the members' results.json."""
    rows = []
    for m in all_members:
        with open(os.path.join(workdir, m.name, "results.json")) as f:
            results = json.load(f)
        rows.append(
            {
                "member": m.name,
                "overrides": m.overrides,
                "final_eval": {k: results["final_eval"][k] for k in ("mean", "sem", "n_seeds")},
                "transitions": results["transitions"],
                "wall_s": results["wall_s"],
            }
        )
    metrics.write_json(os.path.join(workdir, "summary.json"), {"members": rows})
    with atomic.replace(os.path.join(workdir, "summary.md"), ".md.tmp") as tmp, open(tmp, "w") as f:
        f.write(table_markdown(rows))
    plot(os.path.join(workdir, "summary.png"), rows)
    return rows


def table_markdown(rows: list[dict]) -> str:
    """One line per member: final_eval mean +- sem (n seeds) and the group's wall time."""
    lines = ["| member | final_eval (mean ± sem) | seeds | wall_s |", "| --- | --- | --- | --- |"]
    for r in rows:
        e = r["final_eval"]
        lines.append(
            f"| {r['member']} | {e['mean']:.3f} ± {e['sem']:.3f} | {e['n_seeds']} "
            f"| {r['wall_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def plot(path: str, rows: list[dict]) -> None:
    """Final evaluation return per member, mean with a bar of one standard error."""
    plt = plots._pyplot()
    fig, ax = plt.subplots(figsize=(6, 0.35 * len(rows) + 1.2))
    y = np.arange(len(rows))
    means = [r["final_eval"]["mean"] for r in rows]
    sems = [r["final_eval"]["sem"] for r in rows]
    ax.barh(y, means, xerr=sems, color="tab:blue", alpha=0.8, capsize=3)
    ax.set_yticks(y, [r["member"] for r in rows], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("final evaluation return (mean ± sem over seeds)")
    plots._save(fig, path)
    plt.close(fig)
