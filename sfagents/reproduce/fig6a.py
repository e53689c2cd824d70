"""Fig. 6A: GPE + GPI of the disjoint sets Pi12, Pi34 and Pi5 on 19 tasks.

Runs: sf_12, sf_34 and sf_5 (each set trained together) and gpi_6a, which evaluates
them; fig6.py has what this figure shares with Fig. 6B.
"""

from __future__ import annotations

from sfagents.reproduce import fig6
from sfagents.reproduce.plan import Budget, Job


def jobs(b: Budget, runs: str) -> list[Job]:
    return fig6.jobs(b, runs, "6a")


def collect(runs: str) -> dict:
    return fig6.collect(runs, "6a")


def draw(runs: str, out_dir: str) -> list[str]:
    return fig6.draw(runs, out_dir, "6a")


def _claim(means: dict[str, float], f: dict) -> str:
    return (
        "Paper: generalization depends on the set; some sets come close to the best "
        "achievable return (about 5) across the whole task space."
    )


def section(f: dict) -> list[str]:
    origin = "Each set is trained together in one run (`sf_12`, `sf_34`, `sf_5`)."
    return fig6.section(f, "6a", "disjoint sets", origin, _claim)
