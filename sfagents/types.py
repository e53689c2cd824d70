"""Shared NamedTuples: transitions and the agent interface.

Axis letters in shapes: B batch, T time, E envs, S seeds, P policies,
A actions, D features, C observation channels.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax

Params = Any
PyTree = Any


class Transition(NamedTuple):
    """One environment step, (s_{t-1}, a_{t-1}, r_t, phi_t, s_t); batches add leading axes.

    Attributes:
      obs_tm1: float32 [11, 11, C]; the observation acted on.
      action_tm1: int32 []; the primitive action taken.
      reward_t: float32 []; the task's reward.
      phi_t: float32 [D]; the features (cumulants) of the step.
      obs_t: float32 [11, 11, C]; the next observation (the episode's own last
        one on a time limit: agents bootstrap through truncation).
      extra: agent-specific data recorded when acting (e.g. the SF agent's
        policy index p); `()` when there is none.
    """

    obs_tm1: jax.Array
    action_tm1: jax.Array
    reward_t: jax.Array
    phi_t: jax.Array
    obs_t: jax.Array
    extra: PyTree = ()


class Agent(NamedTuple):
    """An agent as a NamedTuple of pure functions: the extension point of training.

    Attributes:
      init_params: (key, index) -> params; index is the seed's position in
        the run (0..S-1), for agents that load per-seed parameters.
      init_extra: (key, num_envs) -> actor-side state per env (e.g. the SF
        agent's policy index); default `()`, none.
      begin_episode: (key, extra) -> extra; called when new episodes start
        (default: unchanged).
      act: (params, extra, obs [E, 11, 11, C], key, epsilon) -> (action [E],
        extra, record): the primitive actions, the updated actor state, and
        what goes in `Transition.extra`.
      act_greedy: (params, extra, obs) -> (action [E], extra); the evaluation
        policy (greedy Q for Q-learning, GPI for successor features).
      observe: (extra, phi [E, D]) -> extra; called after every environment
        step (e.g. to end an option on a pickup; default: unchanged).
      loss: (params, target_params, batch: Transition [B]) -> (loss [],
        metrics dict of scalars). Minimised by the learner with optax; a
        top-level "frozen" entry of the params (e.g. a loaded SF library) is
        left unchanged.
      fit: optional (params, batch) -> params; an estimator that is not
        gradient-trained (e.g. closed-form least squares) updates its params
        with it, and the learner then skips the optimiser.
    """

    init_params: Callable[..., Params]
    act: Callable[..., tuple[jax.Array, PyTree, PyTree]]
    act_greedy: Callable[..., tuple[jax.Array, PyTree]]
    loss: Callable[..., tuple[jax.Array, dict]]
    init_extra: Callable[..., PyTree] = lambda key, num_envs: ()  # stateless actors
    begin_episode: Callable[..., PyTree] = lambda key, extra: extra
    observe: Callable[..., PyTree] = lambda extra, phi: extra
    fit: Callable[..., Params] | None = None
