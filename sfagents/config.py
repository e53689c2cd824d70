"""Validates a run's ConfigDict into frozen, typed settings, with one-line errors.

Every check names the field as it is written on the command line
(`config.actor.epsilon`), the value, and what is allowed. Errors are
`ConfigError` (a `ValueError`); the launcher prints them and exits with 2
before anything is written.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from typing import Any

import ml_collections

from sfagents import agents, envs, networks
from sfagents.checks import ConfigError, check, get_float, get_int
from sfagents.envs.base import Environment, EnvParams
from sfagents.learner import LearnerConfig


@dataclasses.dataclass(frozen=True)
class Settings:
    """A validated run. Derived counts are per seed; E envs x T steps per update."""

    agent: str
    seed: int
    num_seeds: int
    num_devices: int
    env_name: str
    env_kwargs: dict
    env: Environment
    eval_env: Environment
    w: tuple[float, ...]
    hidden: tuple[int, ...]
    torso: str
    options: Any  # the agent's own validated config section (its module's `validate`)
    num_envs: int
    epsilon: float
    epsilon_start: float
    epsilon_decay_transitions: int
    unroll_length: int
    discount: float
    learner: LearnerConfig
    num_episodes: int
    eval_every_episodes: int
    eval_episodes: int
    final_eval_episodes: int
    final_eval_unoptimised: bool
    tensorboard: bool
    seed_groups: int
    checkpoint_every_evals: int
    checkpoint_keep: int

    @property
    def env_params(self) -> EnvParams:
        """The environment's data: its default params with the task vector `w` (if any)."""
        return envs.task_params(self.env, self.w) if self.w else self.env.default_params()

    @property
    def updates_per_eval(self) -> int:
        """Learner steps between evaluation points."""
        ticks = self.eval_every_episodes * self.env.episode_length // self.num_envs
        return ticks // self.unroll_length

    @property
    def num_evals(self) -> int:
        return self.num_episodes // self.eval_every_episodes

    @property
    def transitions_per_eval(self) -> int:
        return self.eval_every_episodes * self.env.episode_length

    @property
    def total_transitions(self) -> int:
        """Per seed."""
        return self.num_episodes * self.env.episode_length


def _kwargs(c) -> dict:
    """`config.env.kwargs` as plain JSON data."""
    kwargs = c.env.kwargs
    kwargs = kwargs.to_dict() if hasattr(kwargs, "to_dict") else dict(kwargs or {})
    return json.loads(json.dumps(kwargs))


def environment(c) -> tuple[Environment, tuple[float, ...]]:
    """The environment `config.env` names, with its time limit, and the task vector w
    (`env.w`; empty: the environment's default)."""
    name, kwargs = c.env.name, _kwargs(c)
    check(
        "env.name", name, isinstance(name, str) and bool(name), "a built-in name or module:factory"
    )
    episode_length = get_int(c, "env.episode_length", 0)
    own = kwargs.get("episode_length")
    if episode_length and own is not None and own != episode_length:
        raise ConfigError(
            f"config.env.episode_length={episode_length} conflicts with "
            f"config.env.kwargs.episode_length={own!r}: give the time limit once (0, the "
            "default, takes the environment's own)"
        )
    try:
        env = envs.make(name, kwargs, field="config.env")
        if episode_length:  # 0: the environment's own time limit
            env = env.with_episode_length(episode_length)
    except ValueError as error:  # EnvError, or the time limit refused
        raise ConfigError(str(error)) from None
    w = c.env.w
    check("env.w", w, isinstance(w, tuple | list), "a tuple of numbers, e.g. (1.0, -1.0)")
    if len(w) == 0:
        return env, ()  # the environment's default (`Settings.env_params`)
    try:
        envs.check_w(env, w, field="config.env.w")
    except ValueError as error:
        raise ConfigError(str(error)) from None
    return env, tuple(float(x) for x in w)


def _own_episode_length(c, env: Environment) -> int:
    """The time limit the environment's factory gives (`env` has the config's)."""
    if not get_int(c, "env.episode_length", 0):
        return env.episode_length
    return envs.make(c.env.name, _kwargs(c), field="config.env").episode_length


def validate(c: ml_collections.ConfigDict) -> Settings:
    """Checks every field of `c` (the agent's own section by the agent's module) and returns
    the frozen `Settings`."""
    names = list(agents.REGISTRY)
    check("agent", c.agent, c.agent in agents.REGISTRY, f"one of {names}")
    seed = get_int(c, "seed", 0)
    num_seeds = get_int(c, "num_seeds", 1)
    num_devices = get_int(c, "num_devices", 0)
    env, w = environment(c)
    episode_length = env.episode_length
    # 0: the environment's own time limit (Scavenger's 50, protocol section 3, also where
    # the runs train on shorter episodes, as sf_library's 40)
    eval_length = get_int(c, "train.eval_episode_length", 0) or _own_episode_length(c, env)
    eval_env = env.with_episode_length(eval_length)
    torso = c.network.torso
    check("network.torso", torso, torso in networks.TORSOS, f"one of {list(networks.TORSOS)}")
    hidden = tuple(c.network.hidden)
    check(
        "network.hidden",
        c.network.hidden,
        len(hidden) > 0 and all(isinstance(h, int) and h > 0 for h in hidden),
        "a non-empty tuple of positive ints",
    )
    options = agents.REGISTRY[c.agent].validate(c, env)
    num_envs = get_int(c, "actor.num_envs", 1)
    epsilon = get_float(c, "actor.epsilon", 0.0, 1.0)
    unroll = get_int(c, "learner.unroll_length", 1)
    learner = LearnerConfig(
        learning_rate=get_float(c, "learner.learning_rate", 0.0, low_open=True),
        adam_b1=get_float(c, "learner.adam_b1", 0.0, 1.0),
        adam_b2=get_float(c, "learner.adam_b2", 0.0, 1.0),
        adam_eps=get_float(c, "learner.adam_eps", 0.0, low_open=True),
        replay_capacity=get_int(c, "learner.replay_capacity", 0),
        replay_batch_size=get_int(c, "learner.replay_batch_size", 1),
        replay_min_size=get_int(c, "learner.replay_min_size", 1),
        target_period=get_int(c, "learner.target_period", 0),
        replay_updates=get_int(c, "learner.replay_updates", 1),
        data_parallel=get_int(c, "learner.data_parallel", 1),
    )
    check(
        "learner.replay_updates",
        learner.replay_updates,
        learner.replay_updates == 1 or learner.replay_capacity > 0,
        "1 without replay (learner.replay_capacity=0); more only with a replay buffer",
    )
    batch = num_envs * unroll
    if learner.replay_capacity:
        check(
            "learner.replay_capacity",
            learner.replay_capacity,
            learner.replay_capacity % batch == 0,
            f"0 or a multiple of actor.num_envs * learner.unroll_length = {batch}",
        )
    trained = learner.replay_batch_size if learner.replay_capacity else batch
    what = (
        "learner.replay_batch_size"
        if learner.replay_capacity
        else "actor.num_envs * learner.unroll_length"
    )
    check(
        "learner.data_parallel",
        learner.data_parallel,
        learner.data_parallel >= 1 and trained % learner.data_parallel == 0,
        f"a divisor of the batch each update splits over it, {what} = {trained}",
    )
    discount = get_float(c, "learner.discount", 0.0, 1.0)
    num_episodes = get_int(c, "train.num_episodes", 1)
    every = get_int(c, "train.eval_every_episodes", 1)
    check(
        "train.eval_every_episodes",
        every,
        num_episodes % every == 0,
        f"a divisor of train.num_episodes={num_episodes}",
    )
    ticks = every * episode_length
    check(
        "train.eval_every_episodes",
        every,
        ticks % batch == 0,
        f"a value whose transitions ({every} x {episode_length}) are a multiple of "
        f"actor.num_envs * learner.unroll_length = {batch}",
    )
    return Settings(
        agent=c.agent,
        seed=seed,
        num_seeds=num_seeds,
        num_devices=num_devices,
        env_name=str(c.env.name),
        env_kwargs=_kwargs(c),
        env=env,
        eval_env=eval_env,
        w=w,
        hidden=hidden,
        torso=torso,
        options=options,
        num_envs=num_envs,
        epsilon=epsilon,
        epsilon_start=get_float(c, "actor.epsilon_start", 0.0, 1.0),
        epsilon_decay_transitions=get_int(c, "actor.epsilon_decay_transitions", 0),
        unroll_length=unroll,
        discount=discount,
        learner=learner,
        num_episodes=num_episodes,
        eval_every_episodes=every,
        eval_episodes=get_int(c, "train.eval_episodes", 1),
        final_eval_episodes=get_int(c, "train.final_eval_episodes", 0),
        final_eval_unoptimised=bool(c.train.final_eval_unoptimised),
        tensorboard=_tensorboard(c),
        seed_groups=get_int(c, "train.seed_groups", 1),
        checkpoint_every_evals=get_int(c, "checkpoint.every_evals", 1),
        checkpoint_keep=get_int(c, "checkpoint.keep", 1),
    )


def _tensorboard(c) -> bool:
    """`train.tensorboard`, refused in one line where tensorboardX is not installed or does
    not import (checked before anything is written)."""
    on = bool(c.train.tensorboard)
    if on and importlib.util.find_spec("tensorboardX") is None:
        raise ConfigError(
            "config.train.tensorboard=True needs tensorboardX: "
            "pip install 'sfagents[tensorboard]' (or tensorboardX)"
        )
    if on:
        try:
            import tensorboardX  # noqa: F401
        except Exception as error:  # noqa: BLE001 - any failure of a broken install
            text = " ".join(str(error).split())[:200]
            raise ConfigError(
                f"config.train.tensorboard=True: tensorboardX is installed but does not "
                f"import ({type(error).__name__}: {text}); reinstall it "
                "(pip install --force-reinstall tensorboardX) or set it False"
            ) from None
    return on
