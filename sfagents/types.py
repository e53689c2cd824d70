"""Shared NamedTuples: transitions and the agent interface.

Axis letters in shapes: B batch, T time, E envs, S seeds, P policies,
A actions, D features, C observation channels.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax

Params = Any
PyTree = Any


class Transition(NamedTuple):
    """One environment step, (s_{t-1}, a_{t-1}, r_t, phi_t, s_t); batches add leading axes.

    Attributes:
      obs_tm1: float32 [*obs_shape]; the observation acted on.
      action_tm1: int32 []; the primitive action taken.
      reward_t: float32 []; the task's reward.
      phi_t: float32 [D]; the features (cumulants) of the step.
      obs_t: float32 [*obs_shape]; the next observation (the episode's own last
        one on a time limit: agents bootstrap through truncation).
      terminated_t: bool []; s_t is terminal: the agents' targets do not bootstrap.
      extra: agent-specific data recorded when acting (e.g. the SF agent's
        policy index p); `()` when there is none.
    """

    obs_tm1: jax.Array
    action_tm1: jax.Array
    reward_t: jax.Array
    phi_t: jax.Array
    obs_t: jax.Array
    terminated_t: jax.Array
    extra: PyTree = ()


class Inputs(NamedTuple):
    """What a network's torso reads from an observation (an environment declares it).

    Attributes:
      obs_shape: the shape of one observation.
      keep: None to read every entry, or obs [..., *obs_shape] -> [..., n]: the entries
        that can be nonzero, picked out (no arithmetic), e.g. Scavenger's 361 of 484.
        The first layer's kernel is drawn for every entry (fan-in prod(obs_shape)) and
        cut with the same function, so it computes what the full layer would.
    """

    obs_shape: tuple
    keep: Callable | None = None

    def flat(self, obs: jax.Array) -> jax.Array:
        """obs [..., *obs_shape] -> the kept entries [..., n]."""
        if self.keep is not None:
            return self.keep(obs)
        return obs.reshape(*obs.shape[: obs.ndim - len(self.obs_shape)], -1)

    @property
    def size(self) -> int:
        """n, the entries read from one observation."""
        one = jax.ShapeDtypeStruct(tuple(self.obs_shape), jax.numpy.float32)
        return math.prod(jax.eval_shape(self.flat, one).shape)

    def batch_shape(self, obs: jax.Array) -> tuple:
        """The leading axes of obs [..., *obs_shape]."""
        return obs.shape[: obs.ndim - len(self.obs_shape)]


class Agent(NamedTuple):
    """An agent as a NamedTuple of pure functions: the extension point of training.

    Attributes:
      init_params: (key, index) -> params; index is the seed's position in
        the run (0..S-1), for agents that load per-seed parameters.
      init_extra: (key, num_envs) -> actor-side state per env (e.g. the SF
        agent's policy index); default `()`, none.
      begin_episode: (key, extra) -> extra; called when new episodes start
        (default: unchanged).
      act: (params, extra, obs [E, *obs_shape], key, epsilon) -> (action [E],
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
