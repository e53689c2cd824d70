"""Zero-shot GPE + GPI of SF libraries on w3 and the 19 tasks (Fig. 5A's line, Fig. 6A/6B).

Trains nothing: it loads the libraries that `configs/sf_library.py` runs saved
(`<root>/sf_<set>/library`), evaluates each with 1000 episodes per task, and
writes results.json and the polar plot fig<figure>.png.

  python -m launch.main --config=configs/gpi_eval.py:figure=6a,root=runs --workdir=runs/fig6a
  python -m launch.main --config=configs/gpi_eval.py:figure=6b,root=runs --workdir=runs/fig6b

figure=6a: Pi12, Pi34, Pi5 (disjoint sets); figure=6b: Pi4, Pi42, Pi425, Pi4251,
Pi42513 (growing sets); figure=5a: Pi12 only. `:quick` evaluates 100 episodes.

sets=trained (the default) takes each set from its own run, `<root>/sf_<set>`,
whose one network learned all the set's policies together. sets=grown builds
each set by adding single-policy libraries, `<root>/sf_<i>` for each policy i
in the set's order (SPEC section 4.5: a library grown with newly learned
policies); `launch.reproduce` uses it for Fig. 6, so five single-policy runs
serve all eight sets.

  python -m launch.main --config=configs/gpi_eval.py:figure=6b,root=runs,sets=grown \\
      --workdir=runs/fig6b_grown
"""

from configs import base

FIGURES = {
    "5a": ("12",),
    "6a": ("12", "34", "5"),
    "6b": ("4", "42", "425", "4251", "42513"),
}


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "configs/gpi_eval.py", allowed=("figure", "root", "sets"))
    figure = pairs.get("figure", "6a")
    if figure not in FIGURES:
        raise ValueError(
            f"configs/gpi_eval.py argument figure={figure!r} is invalid: allowed {list(FIGURES)}"
        )
    root = pairs.get("root", "runs")
    sets = pairs.get("sets", "trained")
    if sets not in ("trained", "grown"):
        raise ValueError(
            f"configs/gpi_eval.py argument sets={sets!r} is invalid: allowed 'trained' or 'grown'"
        )
    c.job = "gpi_eval"
    c.gpi_eval.figure = figure
    c.gpi_eval.libraries = tuple(
        f"Pi{s}=" + "+".join(f"{root}/sf_{p}/library" for p in (s if sets == "grown" else [s]))
        for s in FIGURES[figure]
    )
    if "quick" in (arg or "").split(","):
        c.gpi_eval.num_episodes = 100
    return c
