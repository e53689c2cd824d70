"""The learners that answer linear support's calls (`build.learner`): each trains one new
policy per seed for the w its seed asks, and evaluates GPI over every seed's library.

  network  an SF network per iteration, an ordinary `train.run` of the SF agent in
           DIR/iterations/<k> (checkpointed and resumed as any run), its networks kept as
           one member of an SF library (DIR/library, which `gpi_eval` reads); GPI
           evaluated by episodes.
  tabular  psi as tables over the state index of a tabular environment, learned with one
           replay buffer per seed shared by every iteration, GPI acting and GPI targets
           (`tabular`); GPI evaluated exactly, by one rollout per start state. The tables
           are not written (Four-Room's are 33 MB per policy and seed): a resumed job
           retrains its recorded iterations from their seeds, seconds each, and checks
           each against its record.
  usfa     one w-conditioned network psi(s, a, z) per seed, learned across the build on
           the support M of the w's asked so far from one shared buffer, GPI acting and
           GPI targets (`conditioned`), GPI-LS's learner; GPI evaluated by episodes. Its
           buffers are not written: a resume retrains, as the tabular learner's does.

All: `train(k, folder, ws, seeds)` trains iteration k (`seeds`: every seed's calls
before it, and which seeds are done) and returns what its record keeps besides; `absorb`
takes iteration k's record (on a resume, one an earlier process wrote); `value_vectors`
and `test_returns` evaluate GPI over the libraries so far; `save` writes what the learner
keeps.
"""

from __future__ import annotations

import copy
import os

import jax
import ml_collections
import numpy as np

from sfagents import config as config_lib
from sfagents import library, metrics
from sfagents.envs import exact
from sfagents.library_building import conditioned, linear_support, tabular


def iteration_config(config, policies, init: str = "") -> ml_collections.ConfigDict:
    """The SF training run of one iteration: `config` with the per-seed policy sets
    `policies` [S][P][D], its networks fresh or started from the library `init`."""
    c = copy.deepcopy(config)
    c.job = "train"
    c.agent = "sf"
    c.sf.policies = tuple(tuple(tuple(float(x) for x in w) for w in s) for s in policies)
    c.sf.init = init
    return c


def sources(seeds, ws: np.ndarray, reuse: bool, k: int) -> np.ndarray:
    """The iteration each seed's new policy starts from [S]: its library's best for its
    new w (max_i w . v_i, SFOLS's reuse), its last policy where the seed is done (it
    only holds a copy), or k itself: fresh."""
    out = np.full(len(ws), k)
    for s, w in enumerate(ws):
        if seeds.done[s] and seeds.sources[s]:
            out[s] = seeds.sources[s][-1]
        elif reuse and seeds.steps[s]:
            best = int(np.argmax(linear_support.library_value_each(w, seeds.steps[s])))
            out[s] = seeds.sources[s][best]
    return out


class Network:
    """SF networks trained by `train.run` (module docstring)."""

    def __init__(self, config, settings, build):
        self.config, self.settings, self.build = config, settings, build
        self.grown = None

    def train(self, k: int, folder: str, ws: np.ndarray, seeds, progress: bool) -> dict:
        from sfagents import train

        init = ""
        if self.build.reuse and k:
            init = self._init_library(folder, sources(seeds, ws, True, k), ws)
        run_config = iteration_config(self.config, [[w] for w in ws], init)
        metrics.write_json(os.path.join(folder, "config.json"), run_config.to_dict())
        if not os.path.exists(os.path.join(folder, "results.json")):
            train.run(config_lib.validate(run_config), folder, progress=progress)
        return {}

    def absorb(self, k: int, folder: str, record: dict, seeds) -> None:
        member = self._member(folder, seeds)
        self.grown = member if self.grown is None else library.add(self.grown, member.members[0])

    def value_vectors(self, tasks, key, num_episodes: int) -> np.ndarray:
        grown = self._padded()
        return library.value_vectors(grown, tasks, key, num_episodes, self.settings.discount)

    def test_returns(self, tasks, key, num_episodes: int, discount: float) -> np.ndarray:
        grown = self._padded()
        return library.evaluate(grown, tasks, key, num_episodes, discount=discount).mean(axis=2)

    def save(self, workdir: str) -> None:
        if self.grown is not None:  # rebuilt from the iterations on a resume, so written once
            library.save(os.path.join(workdir, "library"), self.grown)

    def _init_library(self, folder: str, start: np.ndarray, ws: np.ndarray) -> str:
        """Writes FOLDER/init, where each seed's network is that of iteration start[s],
        and returns its path."""
        rows = [self.grown.members[i].params for i in start]
        params = jax.tree.map(lambda *xs: np.stack([x[s] for s, x in enumerate(xs)]), *rows)
        member = self.grown.members[0]
        first = self.grown._replace(members=(member._replace(params=params, policies=ws[:, None]),))
        path = os.path.join(folder, "init")
        library.save(path, first)
        return path

    def _member(self, folder: str, seeds) -> library.Library:
        """The iteration's trained networks as a one-member library, where a done seed's
        slot holds its last new policy (params and w) instead."""
        lib = library.load(os.path.join(folder, "library"))
        member = lib.members[0]
        params, policies = member.params, np.array(member.policies)
        for s in np.flatnonzero(seeds.done):
            if seeds.sources[s]:
                old = self.grown.members[seeds.sources[s][-1]]
                params = jax.tree.map(lambda x, y, s=s: _set_row(x, s, y[s]), params, old.params)
                policies[s] = old.policies[s]
        return lib._replace(members=(member._replace(params=params, policies=policies),))

    def _padded(self):
        """The library with its last member repeated up to `max_policies` members: GPI over
        it acts and scores exactly as over the library (a repeated policy never changes a
        max), and every iteration's evaluation is then the same program, compiled once."""
        grown = self.grown
        extra = self.build.max_policies - len(grown.members)
        return grown._replace(members=grown.members + (grown.members[-1],) * max(0, extra))


def _set_row(x, s: int, row) -> np.ndarray:
    out = np.array(x)
    out[s] = row
    return out


class _Retrained:
    """What the learners whose state is not written share (module docstring): a resumed
    job's recorded iterations are retrained when first needed, each checked against its
    record (`_check`)."""

    def absorb(self, k: int, folder: str, record: dict, seeds) -> None:
        if self.count <= k:  # recorded by an earlier process: retrained when first needed
            ws = np.asarray(record["w"])
            self.pending.append((k, ws, self._inputs(seeds, ws, k), ~seeds.done, folder, record))

    def _inputs(self, seeds, ws, k: int):
        """What iteration k trains from besides its w's (None)."""

    def _catch_up(self) -> None:
        while self.pending:
            k, ws, inputs, active, folder, record = self.pending.pop(0)
            self._train(k, ws, inputs, active)
            got, recorded = self._check(ws, active, record)
            if not np.allclose(got[active], recorded[active], rtol=1e-5, atol=1e-5):
                raise RuntimeError(
                    f"{folder}: retraining iteration {k} on resume gave {got.tolist()}, not "
                    f"the recorded {recorded.tolist()}: the config, the seed, the device "
                    "count or the machine changed; resume with --restart"
                )


class Tabular(_Retrained):
    """Tabular SFs (module docstring; `tabular`)."""

    def __init__(self, config, settings, build):
        self.settings, self.build = settings, build
        self.table = exact.tabulate(settings.env)
        self.learner = build.tabular
        key = jax.random.fold_in(jax.random.key(settings.seed), 7)
        self.state = tabular.init(
            self.table, settings.num_seeds, build.max_policies, self.learner.capacity, key
        )
        self.count = 0  # slots trained
        self.pending = []  # recorded iterations not yet retrained (a resume)

    def train(self, k: int, folder: str, ws: np.ndarray, seeds, progress: bool) -> dict:
        self._catch_up()
        self._train(k, ws, self._inputs(seeds, ws, k), ~seeds.done)
        return {}

    def value_vectors(self, tasks, key, num_episodes: int) -> np.ndarray:
        self._catch_up()
        return self._values(tasks, self.settings.discount)

    def test_returns(self, tasks, key, num_episodes: int, discount: float) -> np.ndarray:
        self._catch_up()
        tasks = np.broadcast_to(tasks, (self.settings.num_seeds, *np.shape(tasks)))
        return np.sum(self._values(tasks, discount) * tasks, axis=-1)

    def save(self, workdir: str) -> None:
        """Nothing: the tables are retrained on a resume (module docstring)."""

    def _values(self, tasks, gamma: float) -> np.ndarray:
        horizon = self.settings.env.episode_length
        return tabular.gpi_value_vectors(self.state, self.count, tasks, self.table, gamma, horizon)

    def _inputs(self, seeds, ws, k: int) -> np.ndarray:
        return sources(seeds, ws, self.build.reuse, k)

    def _train(self, k: int, ws, source, active) -> None:
        self.state = tabular.train(self.state, k, ws, source, active, self.table, self.learner)
        jax.block_until_ready(self.state.psi)  # the iteration's train_seconds are its own
        self.count = k + 1

    def _check(self, ws, active, record: dict):
        """The value vector of GPI under every seed's own w, and what was recorded."""
        v = self._values(np.asarray(ws)[:, None], self.settings.discount)[:, 0]
        return v, np.asarray(record["v"])


class Conditioned(_Retrained):
    """One w-conditioned SF network per seed, learned across the build (`conditioned`);
    GPI evaluated by episodes, as the network learner's. The buffers are not written
    (Minecart's 200,000 transitions per seed): a resume retrains the recorded iterations
    and checks each seed's parameters (`conditioned.fingerprint`) against the record;
    the networks are saved as DIR/library, one "usfa" member whose GPI runs over M."""

    def __init__(self, config, settings, build):
        self.settings, self.build = settings, build
        self.learner = build.usfa
        key = jax.random.fold_in(jax.random.key(settings.seed), 8)
        self.state = conditioned.init(
            settings.env,
            settings.env.default_params(),
            self.learner,
            settings.num_seeds,
            build.max_policies,
            key,
        )
        self.count = 0
        self.pending = []

    def train(self, k: int, folder: str, ws: np.ndarray, seeds, progress: bool) -> dict:
        self._catch_up()
        self._train(k, ws, None, ~seeds.done)
        return {"fingerprint": conditioned.fingerprint(self.state)}

    def value_vectors(self, tasks, key, num_episodes: int) -> np.ndarray:
        self._catch_up()
        return library.value_vectors(
            self._library(), tasks, key, num_episodes, self.settings.discount
        )

    def test_returns(self, tasks, key, num_episodes: int, discount: float) -> np.ndarray:
        self._catch_up()
        returns = library.evaluate(self._library(), tasks, key, num_episodes, discount=discount)
        return returns.mean(axis=2)

    def save(self, workdir: str) -> None:
        self._catch_up()
        if self.count:
            library.save(os.path.join(workdir, "library"), self._library())

    def _library(self) -> library.Library:
        s = self.settings
        member = conditioned.member(self.state, self.count, self.learner, s.env.num_actions)
        return library.create(member, s.eval_env, "phi", s.env_name, s.env_kwargs)

    def _train(self, k: int, ws, inputs, active) -> None:
        env = self.settings.env
        self.state = conditioned.train(
            self.state, k, ws, active, env, env.default_params(), self.learner
        )
        jax.block_until_ready(self.state.params)
        self.count = k + 1

    def _check(self, ws, active, record: dict):
        return np.asarray(conditioned.fingerprint(self.state)), np.asarray(record["fingerprint"])
