"""Zero-shot GPE + GPI of SF libraries on w3 and the 19 tasks (Fig. 5A's line, Fig. 6A/6B).

Trains nothing: it loads the libraries that `sfagents/configs/sf_library.py` runs saved
(`<root>/sf_<set>/library`), evaluates each with 1000 episodes per task, and
writes results.json and the polar plot fig<figure>.png.

  python -m launch.main --config=gpi_eval:figure=6a,root=runs --workdir=runs/fig6a
  python -m launch.main --config=gpi_eval:figure=6b,root=runs --workdir=runs/fig6b

figure=6a: Pi12, Pi34, Pi5 (disjoint sets); figure=6b: Pi4, Pi42, Pi425, Pi4251,
Pi42513 (growing sets); figure=5a: Pi12 only. `:quick` evaluates 100 episodes.

sets=trained (the default) takes each set from its own run, `<root>/sf_<set>`,
whose one network learned all the set's policies together. sets=grown builds
each set by adding single-policy libraries, `<root>/sf_<i>` for each policy i
in the set's order (protocol section 4.5: a library grown with newly learned
policies). sets=cut is grown too, from the three disjoint sets of Fig. 6A as
each was trained (`<root>/sf_12`, `sf_34`, `sf_5`): policy i is cut from the
one that holds it (`<root>/sf_34/library[1]` is pi_4; `library.select`), so
Fig. 6A's sets are the sets trained together and Fig. 6B's are sums of their
policies. `launch.reproduce` uses it: three runs serve all eight sets.

  python -m launch.main --config=gpi_eval:figure=6b,root=runs,sets=grown \\
      --workdir=runs/fig6b_grown
"""

from sfagents.configs import base

FIGURES = {
    "5a": ("12",),
    "6a": ("12", "34", "5"),
    "6b": ("4", "42", "425", "4251", "42513"),
}

SETS = ("trained", "grown", "cut")
TRAINED = ("12", "34", "5")  # sets=cut: the runs policies are cut from (Fig. 6A's sets)


def set_spec(root: str, policies: str, sets: str) -> str:
    """`gpi_eval.load_set`'s spec of the set of `policies` (digits, in order) under `sets`.

    The policies picked from one library are one part, at its first policy's place, so its
    network runs once a step: Pi4251 cut from the trained sets is sf_34[1] + sf_12[1,0] +
    sf_5. GPI's action does not depend on the order of the policies (the max over them
    comes first, protocol section 2).
    """
    if sets == "trained":
        return f"{root}/sf_{policies}/library"

    def source(p: str) -> tuple[str, int | None]:  # (library, policy index in it or None)
        if sets == "cut":
            trained = next(t for t in TRAINED if p in t)
            return f"{root}/sf_{trained}/library", trained.index(p) if len(trained) > 1 else None
        return f"{root}/sf_{p}/library", None

    parts: dict[str, list[int | None]] = {}  # library -> its picks, libraries in first use
    for path, pick in map(source, policies):
        parts.setdefault(path, []).append(pick)
    parts = [
        path if picks == [None] else f"{path}[{','.join(map(str, picks))}]"
        for path, picks in parts.items()
    ]
    return "+".join(parts)


def get_config(arg: str | None = None):
    c, pairs = base.make(arg, "gpi_eval", allowed=("figure", "root", "sets"))
    figure = pairs.get("figure", "6a")
    if figure not in FIGURES:
        raise ValueError(f"gpi_eval argument figure={figure!r} is invalid: allowed {list(FIGURES)}")
    root = pairs.get("root", "runs")
    sets = pairs.get("sets", "trained")
    if sets not in SETS:
        raise ValueError(f"gpi_eval argument sets={sets!r} is invalid: allowed {list(SETS)}")
    c.job = "gpi_eval"
    c.gpi_eval.figure = figure
    c.gpi_eval.libraries = tuple(f"Pi{s}=" + set_spec(root, s, sets) for s in FIGURES[figure])
    if "quick" in (arg or "").split(","):
        c.gpi_eval.num_episodes = 100
    return c
