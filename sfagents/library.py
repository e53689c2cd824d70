"""The SF library (protocol section 4.5): successor features saved once, reloaded, evaluated on new
tasks with GPE and GPI, and grown with the SFs of newly learned policies.

On disk a library is a directory holding `metadata.json` and one orbax
checkpoint per member under `members/<i>/`. A member is one trained SF network:
its parameters (leading axis: the seeds of the run that trained it), the task
vectors w_p of its policies [P_i, D] and the network's shape. The library's psi
concatenates its members' along the policy axis, so GPI runs over the union.

A member of kind "usfa" (`usfa_member`, docs/usfa.md) is one universal SF network
psi(s, a, z) instead: its `policies` are its training tasks, and for a task w GPI runs
over its candidates C(w) (`gpi.candidates`); `Source` is how every evaluation reads
either kind.

Metadata keys: `version`, `num_features`, `feature` (the feature definition,
e.g. "phi": the environment's true features), `env` (the evaluation environment: its
`name` and `kwargs`, as `sfagents.envs.make` takes them, and its `episode_length`), `num_seeds`,
and per member `policies`, `hidden`, `torso`, `num_actions`, `budget` (episodes and episode
length), `seeds` and `source` (the run directory); a USFA's `kind`, `candidates`,
`eval_samples` and `sigma` too. Version 1 libraries (Scavenger's fields under `env`)
still load.
"""

from __future__ import annotations

import functools
import itertools
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from sfagents import actor, cgpi, checkpointing, envs, gpi, networks
from sfagents.envs.base import Environment, EnvParams

VERSION = 2


class LibraryError(ValueError):
    """A library that is missing, corrupt, or used with a task of the wrong dimension."""


class Member(NamedTuple):
    """One SF network: params [S, ...], policies float32 [P, D] (or [S, P, D] where each
    seed has its own task vectors, as in a library built by linear support), and its
    description."""

    params: Any
    policies: np.ndarray
    info: dict


class Library(NamedTuple):
    """Attributes: members: tuple of `Member`; feature: str; env: the `Environment` its
    policies are evaluated in; num_seeds: int; env_name: the name `envs.make` builds it by."""

    members: tuple
    feature: str
    env: Environment
    num_seeds: int
    env_name: str = "scavenger"
    env_kwargs: dict | None = None  # None: the environment's own fields (`Environment.spec`)

    @property
    def policies(self) -> np.ndarray:
        """[P, D]: every policy's task vector, in psi's order ([S, P, D] where a member's
        seeds have their own)."""
        own = [m.policies for m in self.members]
        if all(p.ndim == 2 for p in own):
            return np.concatenate(own)
        shape = lambda p: (self.num_seeds, *p.shape[-2:])  # noqa: E731
        return np.concatenate([np.broadcast_to(p, shape(p)) for p in own], axis=1)

    @property
    def num_features(self) -> int:
        return int(self.members[0].policies.shape[-1])


def network(member: Member, env: Environment):
    """The network of `member`, reading `env`'s observations: an `SFNetwork`, or a
    `USFANetwork` for a member of kind "usfa"."""
    return source(member, env).net


class Source(NamedTuple):
    """How GPI reads one member's network (hashable: evaluation programs are cached on it).

    Attributes:
      net: the member's `SFNetwork` or `USFANetwork`.
      spec: None for an SF network (its policies are fixed); for a USFA, the candidates
        `gpi.CandidateSpec` its GPI runs over for a task w.
    """

    net: Any
    spec: gpi.CandidateSpec | None = None

    @staticmethod
    def of(inputs, num_features, num_policies, num_actions, hidden, torso="mlp", spec=None):
        if spec is None:
            net = networks.SFNetwork(
                inputs, num_policies, num_actions, num_features, tuple(hidden), torso
            )
        else:
            net = networks.USFANetwork(inputs, num_actions, num_features, tuple(hidden), torso)
        return Source(net, spec)

    def psi(self, params, policies: jax.Array, obs: jax.Array, w: jax.Array) -> jax.Array:
        """The SFs GPI runs over for the task w [..., D]: [..., P, A, D] of an SF
        network's policies, or [..., C, A, D] of a USFA's candidates C(w)
        (`gpi.candidates` over its training tasks `policies` [M, D])."""
        if self.spec is None:
            return self.net.apply(params, obs)
        return self.net.apply(params, obs, gpi.candidates(self.spec, w, policies))

    def own(self, params, policies: jax.Array, obs: jax.Array) -> jax.Array:
        """psi_i [..., n, A, D] of a USFA's training tasks w_i (`policies` [n, D]): its
        source tasks in constrained GPI (an SF network's are its `psi`)."""
        return self.net.apply(params, obs, policies)


def source(member: Member, env: Environment) -> Source:
    """The `Source` of `member`, reading `env`'s observations."""
    P, D = member.policies.shape[-2:]
    info = member.info
    spec = None
    if is_usfa(member):
        spec = gpi.CandidateSpec(tuple(info["candidates"]), info["eval_samples"], info["sigma"])
    return Source.of(
        env.inputs(), D, P, info["num_actions"], info["hidden"], info.get("torso", "mlp"), spec
    )


def is_usfa(member: Member) -> bool:
    """Whether `member` is a universal SF network (its policies a continuum)."""
    return member.info.get("kind", "sf") == "usfa"


def usfa_member(params, tasks, hidden, spec: gpi.CandidateSpec, num_actions=4, torso="mlp", **info):
    """A member of kind "usfa": a `USFANetwork` trained on `tasks` [M, D] (its policies in
    the library's metadata), GPI over the candidates `spec` says."""
    return make_member(
        params,
        tasks,
        hidden,
        num_actions,
        torso,
        kind="usfa",
        candidates=list(spec.include),
        eval_samples=spec.samples,
        sigma=spec.sigma,
        **info,
    )


def make_member(params, policies, hidden, num_actions=4, torso="mlp", **info) -> Member:
    return Member(
        params=params,
        policies=np.asarray(policies, np.float32),
        info={"hidden": list(hidden), "torso": torso, "num_actions": num_actions, **info},
    )


def save_run(s, workdir: str, member: Member, feature: str = "phi") -> None:
    """A finished training run's library, `workdir/library`: `member` (params with a
    leading [S]) and what the run's settings `s` record with it: its budget, the discount
    its SFs were trained with, its seeds and its directory."""
    member = member._replace(
        info={
            **member.info,
            "budget": {"episodes": s.num_episodes, "episode_length": s.env.episode_length},
            "discount": s.discount,
            "seeds": list(range(s.seed, s.seed + s.num_seeds)),
            "source": os.path.abspath(workdir),
        }
    )
    lib = create(member, s.eval_env, feature, s.env_name, s.env_kwargs)
    save(os.path.join(workdir, "library"), lib)


def create(
    member: Member,
    env: Environment,
    feature: str = "phi",
    env_name: str = "scavenger",
    env_kwargs: dict | None = None,
) -> Library:
    """A library of one member, evaluated in `env`, which `envs.make(env_name, env_kwargs)`
    rebuilds when it is loaded."""
    num_seeds = jax.tree.leaves(member.params)[0].shape[0]
    return Library(
        members=(member,),
        feature=feature,
        env=env,
        num_seeds=num_seeds,
        env_name=env_name,
        env_kwargs=env_kwargs,
    )


def add(library: Library, other: Library | Member) -> Library:
    """The library grown with the SFs of newly trained policies (another library or member)."""
    members = other.members if isinstance(other, Library) else (other,)
    for m in members:
        if m.policies.shape[-1] != library.num_features:
            raise LibraryError(
                f"add: member with {m.policies.shape[-1]} features; the library has "
                f"{library.num_features}"
            )
        if m.info["num_actions"] != library.members[0].info["num_actions"]:
            raise LibraryError(
                f"add: member with {m.info['num_actions']} actions; the library has "
                f"{library.members[0].info['num_actions']}"
            )
        seeds = jax.tree.leaves(m.params)[0].shape[0]
        if seeds != library.num_seeds:
            raise LibraryError(
                f"add: member with {seeds} seeds; the library has {library.num_seeds}"
            )
    if isinstance(other, Library) and other.feature != library.feature:
        raise LibraryError(f"add: feature {other.feature!r} differs from {library.feature!r}")
    return library._replace(members=library.members + tuple(members))


def psi(library: Library, obs: jax.Array, w=None) -> jax.Array:
    """The SFs GPI runs over for every seed: obs [..., *obs_shape] -> [S, ..., P, A, D]
    (a USFA member's P the candidates C(w) for the task w [D], which it then needs)."""
    if w is None and any(is_usfa(m) for m in library.members):
        raise LibraryError("psi: a library with a USFA member needs the task w")
    w = jnp.zeros(library.num_features) if w is None else jnp.asarray(w, jnp.float32)
    outs = []
    for m in library.members:
        src = source(m, library.env)
        one = lambda p, z, src=src: src.psi(p, z, obs, w)  # noqa: E731
        outs.append(jax.vmap(one)(m.params, _per_seed(m.policies, library.num_seeds)))
    return jnp.concatenate(outs, axis=-3)


def check_tasks(library: Library, tasks, per_seed: bool = False) -> jnp.ndarray:
    """tasks as float32 [K, D] (one w [D] is [1, D]); with `per_seed`, [S, K, D] is allowed
    too: each seed's own tasks."""
    tasks = np.asarray(tasks, np.float32)
    if tasks.ndim == 1:
        tasks = tasks[None]
    seeds_ok = per_seed and tasks.ndim == 3 and tasks.shape[0] == library.num_seeds
    if not (tasks.ndim == 2 or seeds_ok) or tasks.shape[-1] != library.num_features:
        also = f" or [{library.num_seeds}, K, D], per seed" if per_seed else ""
        raise LibraryError(
            f"tasks of shape {tuple(np.shape(tasks))} are invalid: each w must have length "
            f"{library.num_features} (the library's feature dimension): [K, D]{also}"
        )
    return jnp.asarray(tasks)


def evaluate(
    library: Library,
    tasks,
    key: jax.Array,
    num_episodes: int,
    env: Environment | None = None,
    env_reward: bool = False,
    env_params: EnvParams | None = None,
    discount: float = 1.0,
    constrained: cgpi.Settings | None = None,
) -> np.ndarray:
    """Greedy GPI episodes for each task w (reward phi . w), for every seed.

    Args:
      tasks: [K, D] (or one w [D]), or [S, K, D]: each seed's own.
      num_episodes: episodes per task and seed.
      env: the environment (default: the library's evaluation environment).
      env_reward: score with the environment's own reward (e.g. "more
        abundant") instead of phi . w: GPI with a fixed w on another task.
      env_params: the environment's data (default: its default params).
      discount: gamma of the returns (1.0: undiscounted, `actor.evaluate`).
      constrained: act by constrained GPI (`sfagents.cgpi`), the library's policies (a
        USFA's training tasks) the source tasks, with these settings; None: plain GPI.

    Returns:
      returns: float [S, K, num_episodes].
    """
    run, args = evaluation(
        library, tasks, key, num_episodes, env, env_reward, env_params, discount, False, constrained
    )
    return np.asarray(run(*args))


def value_vectors(
    library: Library, tasks, key: jax.Array, num_episodes: int, discount: float
) -> np.ndarray:
    """The value vectors of GPI's policy for each task w (it acts on psi . w): the mean over
    episodes of sum_t gamma^t phi_t, float [S, K, D] for tasks [K, D] or [S, K, D]."""
    run, args = evaluation(library, tasks, key, num_episodes, discount=discount, vector=True)
    return np.asarray(run(*args)).mean(axis=2)


def evaluation(
    library: Library,
    tasks,
    key: jax.Array,
    num_episodes: int,
    env: Environment | None = None,
    env_reward: bool = False,
    env_params: EnvParams | None = None,
    discount: float = 1.0,
    vector: bool = False,
    constrained: cgpi.Settings | None = None,
) -> tuple[Callable, tuple]:
    """`evaluate`'s program and its arguments, uncalled: `run(*args)` is its returns (so
    several can compile side by side first, `runtime.side_by_side`). The tasks and
    the environment's params are arguments: another task runs the same program. With
    `vector` the returns are of phi itself, [S, K, num_episodes, D]."""
    tasks = check_tasks(library, tasks, per_seed=True)
    if tasks.ndim == 2:
        tasks = jnp.broadcast_to(tasks, (library.num_seeds, *tasks.shape))
    env = env or library.env
    env_params = env.default_params() if env_params is None else env_params
    srcs = tuple(source(m, library.env) for m in library.members)
    policies = _per_seed(library.policies, library.num_seeds)
    bounds = None
    if constrained is not None:
        pairs = list(zip(policies, np.asarray(tasks), strict=True))
        same = lambda p, t: (p.tobytes(), t.tobytes())  # noqa: E731
        solved = {}  # seeds with the same sources and tasks share one enumeration
        for p, t in pairs:
            if same(p, t) not in solved:
                solved[same(p, t)] = cgpi.padded_coefficients(p, t)
        each = [solved[same(p, t)] for p, t in pairs]
        alpha, valid = zip(*each, strict=True)
        V = max(a.shape[1] for a in alpha)
        pad = lambda a: np.pad(a, [(0, 0), (0, V - a.shape[1])] + [(0, 0)] * (a.ndim - 2))  # noqa: E731
        least = np.stack([cgpi.least_values(p, constrained) for p in policies])
        bounds = (np.stack([pad(a) for a in alpha]), np.stack([pad(v) for v in valid]), least)
    run = _evaluation_program(srcs, env, num_episodes, env_reward, float(discount), vector)
    params = [(m.params, _per_seed(m.policies, library.num_seeds)) for m in library.members]
    keys = jax.random.split(key, library.num_seeds)
    return run, (params, keys, tasks, env_params, bounds)


def _per_seed(policies: np.ndarray, num_seeds: int) -> np.ndarray:
    """Task vectors [P, D] or [S, P, D] as [S, P, D]."""
    return np.broadcast_to(policies, (num_seeds, *policies.shape[-2:]))


@functools.lru_cache(maxsize=64)
def _evaluation_program(srcs, env, num_episodes, env_reward, discount, vector=False):
    """`evaluation`'s jitted program, one per network layout and evaluation: libraries of
    the same shapes (Fig. 6A's Pi12 and Pi34) share it, and so its compilation. `bounds`
    None is plain GPI; else (alpha [S, K, V, n], valid [S, K, V], least [S, n]) of
    constrained GPI."""

    def one_seed(members, key, tasks, bounds, env_params):
        sources = jnp.concatenate([z for _, z in members], axis=0)  # [n, D]

        def gpi_return(w, key, bound):
            def policy(obs, _):
                out = [src.psi(p, z, obs, w) for (p, z), src in zip(members, srcs, strict=True)]
                q = gpi.gpi_values(jnp.concatenate(out, axis=-3), w)
                if bound is not None:
                    alpha, valid, least = bound
                    own = [  # an SF network's own SFs are the ones GPI runs over
                        o if src.spec is None else src.own(p, z, obs)
                        for o, (p, z), src in zip(out, members, srcs, strict=True)
                    ]
                    own = jnp.concatenate(own, axis=-3)  # [E, n, A, D]
                    q_sources = jnp.einsum("...nad,nd->...na", own, sources)
                    lower = cgpi.lower_bound(gpi.gpe(own, w))
                    upper = cgpi.upper_bound(alpha, valid, q_sources, least)
                    q = cgpi.constrained_values(q, lower, upper)
                return jnp.argmax(q, axis=-1).astype(jnp.int32), ()

            w_reward = jnp.eye(w.shape[0]) if vector else None if env_reward else w
            return actor.evaluate(
                policy, env, env_params, key, num_episodes, w=w_reward, discount=discount
            )

        # The tasks share the seed's parameters: one batch of K x N episodes (plain matmuls).
        keys = jax.random.split(key, tasks.shape[0])
        if bounds is None:
            return jax.vmap(lambda w, k: gpi_return(w, k, None))(tasks, keys)
        alpha, valid, least = bounds
        return jax.vmap(lambda w, k, a, v: gpi_return(w, k, (a, v, least)))(
            tasks, keys, alpha, valid
        )

    def gpi_returns(params, keys, tasks, env_params, bounds):
        # Seeds one after another (their parameters differ; a vmap would batch the matmuls).
        return jax.lax.map(lambda a: one_seed(*a, env_params), (params, keys, tasks, bounds))

    return jax.jit(gpi_returns)


def select(library: Library, indices) -> Library:
    """The library cut to the policies at `indices` (positions in `library.policies`, in
    order): each member keeps its chosen policies' output columns of the last layer and
    drops the others'. psi of a kept policy is unchanged, since every policy's SFs are
    their own columns of the torsos' last Dense layer."""
    if any(is_usfa(m) for m in library.members):
        raise LibraryError("select: a library with a USFA member has no policies to cut")
    indices = [int(i) for i in indices]
    total = library.policies.shape[-2]
    bad = [i for i in indices if not 0 <= i < total]
    if bad or not indices or len(set(indices)) != len(indices):
        raise LibraryError(
            f"policy indices {indices} are invalid: allowed distinct values in 0..{total - 1}"
        )
    starts = np.cumsum([0] + [m.policies.shape[-2] for m in library.members])
    owner = lambda i: int(np.searchsorted(starts, i, side="right") - 1)  # noqa: E731
    # One member per maximal run of consecutive picks from one member.
    members = [
        _keep_policies(library.members[k], [i - starts[k] for i in run])
        for k, run in itertools.groupby(indices, key=owner)
    ]
    return library._replace(members=tuple(members))


def _keep_policies(member: Member, local: list[int]) -> Member:
    """`member` with its network's outputs cut to the policies `local` (in that order)."""
    A = member.info["num_actions"]
    columns = np.concatenate([np.arange(p * A, (p + 1) * A) for p in local])
    last = f"Dense_{len(member.info['hidden'])}"  # the torsos' output layer (networks.MLP)
    params = jax.tree.map(lambda x: x, member.params)  # a copy of the nested dicts
    for torso in params["params"].values():
        torso[last] = {
            "kernel": torso[last]["kernel"][..., columns],
            "bias": torso[last]["bias"][..., columns],
        }
    return member._replace(params=params, policies=member.policies[..., np.asarray(local), :])


def feature_name(model: str = "") -> str:
    """A library's `feature`: "phi" (the environment's), or "phi_tilde:<absolute path>" of
    the learned feature model its SFs are of."""
    return f"phi_tilde:{os.path.abspath(model)}" if model else "phi"


def single_network(
    path: str, field: str, num_features: int, feature: str = "phi", seeds: int | None = None
) -> Member:
    """The one SF network of the library at `path` (agents built on a library use one),
    whose SFs are of `feature` (`feature_name`) and, if `seeds` is given, that many seeds."""
    lib = load(path)
    invalid = f"config.{field}={path!r} is invalid: allowed a library of"
    if len(lib.members) != 1 or lib.num_features != num_features:
        raise LibraryError(
            f"{invalid} one SF network over {num_features} features (it has "
            f"{len(lib.members)} members over {lib.num_features})"
        )
    if lib.feature != feature:
        raise LibraryError(f"{invalid} the SFs of {feature} (it has those of {lib.feature})")
    member = lib.members[0]
    have = jax.tree.leaves(member.params)[0].shape[0]
    if seeds is not None and have != seeds:
        raise LibraryError(
            f"{invalid} {seeds} seeds, one per seed of the feature model (it has {have})"
        )
    return member


def load_grown(specs) -> Library:
    """The library of specs[0] grown with the members of specs[1:] (`add`). A spec is a
    library's path, or `path[i,j,...]` for the policies at those positions (`select`)."""
    libs = [_load_spec(spec) for spec in specs]
    grown = libs[0]
    for lib in libs[1:]:
        grown = add(grown, lib)
    return grown


def _load_spec(spec: str) -> Library:
    if not spec.endswith("]"):
        return load(spec)
    path, _, picks = spec[:-1].partition("[")
    try:
        indices = [int(i) for i in picks.split(",")]
    except ValueError:
        raise LibraryError(
            f"library {spec!r} is invalid: allowed path or path[i,j,...] with integer indices"
        ) from None
    try:
        return select(load(path), indices)
    except LibraryError as error:
        raise LibraryError(f"library {spec!r}: {error}") from None


# -- disk ----------------------------------------------------------------------------------


def save(path: str, library: Library) -> None:
    """Writes the library to `path` via a temporary directory and renames.

    A new library appears whole or not at all. Replacing an existing one takes
    two renames (old aside, new in); a crash between them leaves the old
    library at `path + ".old"`.
    """
    path = os.path.abspath(path)
    parent = os.path.dirname(path)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".library-", dir=parent)
    try:
        checkpointer = ocp.StandardCheckpointer()
        for i, m in enumerate(library.members):
            checkpointer.save(os.path.join(tmp, "members", str(i)), jax.device_get(m.params))
        checkpointer.wait_until_finished()
        checkpointer.close()
        meta = {
            "version": VERSION,
            "feature": library.feature,
            "num_features": library.num_features,
            "num_seeds": library.num_seeds,
            "env": _env_meta(library),
            "members": [{"policies": m.policies.tolist(), **m.info} for m in library.members],
        }
        with open(os.path.join(tmp, "metadata.json"), "w") as f:
            json.dump(meta, f, indent=2)
        if os.path.exists(path):
            old = path + ".old"
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _check_like(params, shapes, what: str) -> None:
    """The restored parameters must have the structure and shapes the metadata describes."""
    got = jax.tree.structure(params)
    want = jax.tree.structure(shapes)
    if got != want:
        raise ValueError(f"{what} parameters do not match metadata.json's network")
    for x, ref in zip(jax.tree.leaves(params), jax.tree.leaves(shapes), strict=True):
        if tuple(np.shape(x)) != tuple(ref.shape) or np.asarray(x).dtype != ref.dtype:
            raise ValueError(
                f"{what} parameter of shape {tuple(np.shape(x))} where metadata.json implies "
                f"{tuple(ref.shape)}"
            )


def _init(member: Member, env: Environment, num_seeds: int):
    """Fresh parameters [S, ...] of `member`'s network (their shapes are what load reads)."""
    net = network(member, env)
    args = (jnp.zeros(env.obs_shape),)
    if is_usfa(member):
        args += (jnp.zeros((1, member.policies.shape[-1])),)
    keys = jax.random.split(jax.random.key(0), num_seeds)
    return jax.vmap(lambda k: net.init(k, *args))(keys)


def load(path: str) -> Library:
    """Reads a library written by `save`; a clear `LibraryError` if missing or corrupt."""
    meta_path = os.path.join(path, "metadata.json")
    if not os.path.isfile(meta_path):
        raise LibraryError(
            f"library {path!r} not found: no metadata.json (written by library.save)"
        )
    try:
        with open(meta_path) as f:
            meta = json.load(f)
        env_name, env_kwargs, env = _environment(meta)
        if not meta["members"]:
            raise ValueError("metadata.json lists no members")
        members = []
        checkpointer = ocp.StandardCheckpointer()
        for i, info in enumerate(meta["members"]):
            info = dict(info)
            policies = np.asarray(info.pop("policies"), np.float32)
            member = make_member(None, policies, **info)
            shapes = jax.eval_shape(lambda m=member: _init(m, env, meta["num_seeds"]))
            params = checkpointer.restore(
                os.path.join(os.path.abspath(path), "members", str(i)), shapes
            )
            _check_like(params, shapes, f"member {i}")
            members.append(member._replace(params=params))
        checkpointer.close()
    except LibraryError:
        raise
    except Exception as error:  # noqa: BLE001 - any failure to read means a corrupt library
        raise LibraryError(
            f"library {path!r} is corrupt: {type(error).__name__}: {checkpointing.brief(error)}"
        ) from None
    return Library(
        members=tuple(members),
        feature=meta["feature"],
        env=env,
        num_seeds=meta["num_seeds"],
        env_name=env_name,
        env_kwargs=env_kwargs,
    )


def _env_meta(library: Library) -> dict:
    kwargs = library.env_kwargs
    if kwargs is None:
        kwargs = {k: v for k, v in library.env.spec().items() if k != "episode_length"}
    return {
        "name": library.env_name,
        "kwargs": kwargs,
        "episode_length": library.env.episode_length,
    }


def _environment(meta: dict) -> tuple[str, dict | None, Environment]:
    """The evaluation environment metadata.json describes (either version)."""
    if meta.get("version", 1) == 1:  # Scavenger's fields, a static w, 50-step evaluation
        fields = {k: v for k, v in meta["env"].items() if k not in ("w", "episode_length")}
        return "scavenger", fields, envs.make("scavenger", fields).with_episode_length(50)
    env = meta["env"]
    made = envs.make(env["name"], env["kwargs"]).with_episode_length(env["episode_length"])
    return env["name"], env["kwargs"], made
