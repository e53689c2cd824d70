"""The actor half of training: an agent's policy over E environments of any `Environment`.

For a fixed-horizon environment the episode clock is an explicit, unbatched argument
(`env_steps`, steps taken by each environment so far): every environment of a run shares
it, so the auto-reset stays a real branch even when seeds are vmapped. Other environments
reset, and start the agent's episode state, member by member where their episodes end.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from sfagents.envs import wrappers
from sfagents.envs.base import Environment, EnvParams
from sfagents.types import Agent, Params, PyTree, Transition


class ActorState(NamedTuple):
    """Attributes (per seed):
    env: `wrappers.VecState` of E environments.
    extra: the agent's per-env actor state (`Agent.init_extra`).
    """

    env: wrappers.VecState
    extra: PyTree


class RolloutStats(NamedTuple):
    """Attributes: episodes: int32 [], episodes completed; return_sum: float32 [], their returns."""

    episodes: jax.Array
    return_sum: jax.Array


def init(
    agent: Agent, env: Environment, env_params: EnvParams, num_envs: int, key: jax.Array
) -> ActorState:
    key_env, key_extra = jax.random.split(key)
    return ActorState(
        env=wrappers.reset(key_env, env, env_params, (num_envs,)),
        extra=agent.init_extra(key_extra, num_envs),
    )


def rollout(
    agent: Agent,
    env: Environment,
    env_params: EnvParams,
    params: Params,
    state: ActorState,
    key: jax.Array,
    env_steps: jax.Array,
    num_steps: int,
    epsilon: float,
) -> tuple[ActorState, Transition, RolloutStats]:
    """`num_steps` steps of every environment under the agent's exploring policy.

    Args:
      env_steps: int []; steps each environment had taken before this call
        (unbatched; a fixed-horizon environment's episodes end when it reaches a
        multiple of the length).

    Returns:
      The new state, the transitions [T, E] and statistics of the episodes
      that ended.
    """
    length = env.episode_length

    def one_step(carry, inputs):
        state, stats = carry
        key, t = inputs
        key_act, key_env, key_episode = jax.random.split(key, 3)
        action, extra, record = agent.act(params, state.extra, state.env.obs, key_act, epsilon)
        if env.fixed_horizon:
            episode_end = (t + 1) % length == 0
            vec, out = wrappers.step(key_env, state.env, action, env, env_params, episode_end)
            extra = agent.observe(extra, out.phi)
            extra = jax.lax.cond(
                episode_end,
                lambda e: agent.begin_episode(key_episode, e),
                lambda e: e,
                extra,
            )
        else:
            vec, out = wrappers.step(key_env, state.env, action, env, env_params)
            extra = agent.observe(extra, out.phi)
            extra = wrappers.where_done(out.done, agent.begin_episode(key_episode, extra), extra)
        transition = Transition(
            obs_tm1=state.env.obs,
            action_tm1=action,
            reward_t=out.reward,
            phi_t=out.phi,
            obs_t=out.obs_tp1,
            terminated_t=out.terminated,
            extra=record,
        )
        done = out.done.astype(jnp.float32)
        stats = RolloutStats(
            episodes=stats.episodes + jnp.sum(out.done, dtype=jnp.int32),
            return_sum=stats.return_sum + jnp.sum(done * out.episode_return),
        )
        return (ActorState(env=vec, extra=extra), stats), transition

    zero = RolloutStats(episodes=jnp.zeros((), jnp.int32), return_sum=jnp.zeros((), jnp.float32))
    steps = env_steps + jnp.arange(num_steps)
    (state, stats), transitions = jax.lax.scan(
        one_step, (state, zero), (jax.random.split(key, num_steps), steps)
    )
    return state, transitions, stats


def evaluate(
    policy: Callable,
    env: Environment,
    env_params: EnvParams,
    key: jax.Array,
    num_episodes: int,
    w: jax.Array | None = None,
    policy_state: PyTree = (),
    observe: Callable | None = None,
    discount: float = 1.0,
) -> jax.Array:
    """Episodes of a deterministic policy on fresh environments, all in parallel: one
    episode each, `env.episode_length` steps at most (rewards after a termination are not
    counted).

    Args:
      policy: (obs [E, *obs_shape], policy_state) -> (action [E], policy_state).
      w: optional [D]; the reward is then phi . w (a linear task chosen at run
        time) instead of the environment's. A matrix [D, K] scores K rewards at once
        (the identity: the discounted sum of phi itself, a value vector).
      policy_state: the policy's initial per-env state (e.g. an option held).
      observe: optional (policy_state, phi [E, D]) -> policy_state after each step.
      discount: gamma of the returns, sum_t gamma^t r_t; 1.0, the undiscounted return of
        protocol section 3, is the default.

    Returns:
      The return of each episode [num_episodes] ([num_episodes, K] for w [D, K]).
    """
    key_reset, key_run = jax.random.split(key)
    state = wrappers.reset(key_reset, env, env_params, (num_episodes,))

    def one_step(carry, key):
        state, policy_state, alive = carry
        action, policy_state = policy(state.obs, policy_state)
        vec, out = wrappers.step(key, state, action, env, env_params, auto_reset=False)
        if observe is not None:
            policy_state = observe(policy_state, out.phi)
        reward = out.reward if w is None else out.phi @ w
        if env.fixed_horizon:  # every episode runs the whole scan
            return (vec, policy_state, alive), reward
        # After its episode ended a member steps on from its last state, uncounted.
        counted = alive.reshape(alive.shape + (1,) * (reward.ndim - 1))
        return (vec, policy_state, alive & ~out.done), jnp.where(counted, reward, 0.0)

    keys = jax.random.split(key_run, env.episode_length)
    alive = jnp.ones((num_episodes,), bool)
    _, rewards = jax.lax.scan(one_step, (state, policy_state, alive), keys)
    if discount != 1.0:
        powers = discount ** jnp.arange(env.episode_length, dtype=jnp.float32)
        rewards = rewards * powers.reshape((-1,) + (1,) * (rewards.ndim - 1))
    return jnp.sum(rewards, axis=0)
