"""Learning the features: multitask regression of rewards on phi_tilde (paper Exp. 10; protocol
section 2, "Feature learning").

phi_tilde(s, a) = sigmoid(MLP(s)[a]) in (0, 1)^c, with the MLP's output
reshaped to [A, c]. Rewards of k training tasks are regressed jointly,
r_j ~ phi_tilde(s, a) . W[:, j], with a linear head W [c, k] that starts at
zero; after every Adam step (lr 3e-3, minibatches of 128 drawn with
replacement, mean squared error) each column of W is rescaled to unit norm.
W is discarded afterwards: only phi_tilde is kept.

Data (the reference protocol): a uniform random policy, 100-step episodes, 10
episodes per iteration; every transition with a pickup is kept, and as many
no-pickup transitions drawn at random. The buffer is filled during the first
`fill_iterations` (500) iterations; training starts once 1,000 transitions
are stored, `steps_per_iteration` (10) Adam steps per iteration, for
`iterations` (2,000) in all.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sfagents import learner as learner_lib
from sfagents import networks
from sfagents.envs import wrappers
from sfagents.envs.scavenger import Scavenger

# The data of the paper's protocol: Scavenger, as a random policy sees it. Another
# environment may stand in if, like Scavenger, it has `observe(state)` and `num_objects`
# (the most features one episode can collect).
DEFAULT_INPUTS = Scavenger().inputs()
NUM_ACTIONS = Scavenger.num_actions

# The training tasks w1, w2, w5, w4 of the paper, each scaled to unit norm (w3 is held out).
TRAIN_TASKS = np.array([[1, 0], [0, 1], [1, 1], [-1, 1]], np.float32)
TRAIN_TASKS = TRAIN_TASKS / np.linalg.norm(TRAIN_TASKS, axis=1, keepdims=True)


class Settings(NamedTuple):
    dim: int = 2  # c, the learned feature dimension
    hidden: tuple = (64, 128)
    learning_rate: float = 3e-3
    batch_size: int = 128
    iterations: int = 2000
    fill_iterations: int = 500
    episodes_per_iteration: int = 10
    episode_length: int = 100
    min_size: int = 1000
    steps_per_iteration: int = 10


def model(dim: int, hidden=(64, 128), inputs=DEFAULT_INPUTS) -> networks.MLP:
    """The MLP behind phi_tilde: obs [..., *obs_shape] -> [..., A * c] (pre-sigmoid)."""
    return networks.MLP(inputs, tuple(hidden), NUM_ACTIONS * dim)


def phi_tilde(
    net: networks.MLP, params, obs: jax.Array, action: jax.Array, cut: bool = False
) -> jax.Array:
    """sigmoid(MLP(s)[a]): obs [B, 11, 11, C] (or, with `cut`, its inputs the network reads,
    `net.inputs.flat(obs)` [B, n]), action int [B] -> features [B, c] in (0, 1)."""
    logits = net.apply(params, obs, cut).reshape(*action.shape, NUM_ACTIONS, -1)
    chosen = jnp.take_along_axis(logits, action[..., None, None], axis=-2)[..., 0, :]
    return jax.nn.sigmoid(chosen)


def normalize_columns(head: jax.Array, eps: float = 1e-12) -> jax.Array:
    """Each column of W [c, k] rescaled to unit L2 norm (a zero column stays zero)."""
    norm = jnp.linalg.norm(head, axis=0, keepdims=True)
    return head / jnp.maximum(norm, eps)


class Learner(NamedTuple):
    """Attributes: params (the MLP's), head W [c, k], opt_state (Adam over both)."""

    params: dict
    head: jax.Array
    opt_state: optax.OptState


def init_learner(net, key, obs_shape, dim: int, num_tasks: int, learning_rate: float) -> Learner:
    params = net.init(key, jnp.zeros(obs_shape))
    head = jnp.zeros((dim, num_tasks))
    return Learner(params, head, learner_lib.adam(learning_rate).init((params, head)))


def regression_loss(net, params, head, obs, action, targets, cut: bool = False) -> jax.Array:
    """Mean over batch and tasks of (phi_tilde(s, a) . W[:, j] - r_j)^2; targets [B, k]."""
    return jnp.mean((phi_tilde(net, params, obs, action, cut) @ head - targets) ** 2)


def multitask_step(
    net, learner: Learner, obs, action, targets, learning_rate: float, cut: bool = False
) -> tuple:
    """One Adam step on (params, W), then W's columns back to unit norm. Returns (learner, loss)."""
    opt = learner_lib.adam(learning_rate)
    loss, grads = jax.value_and_grad(
        lambda pw: regression_loss(net, pw[0], pw[1], obs, action, targets, cut)
    )((learner.params, learner.head))
    updates, opt_state = opt.update(grads, learner.opt_state, (learner.params, learner.head))
    params, head = optax.apply_updates((learner.params, learner.head), updates)
    return Learner(params, normalize_columns(head), opt_state), loss


class Buffer(NamedTuple):
    """Kept transitions: obs uint8 [N, n] (the inputs the network reads of each image,
    `Environment.inputs`), action int32 [N], phi float32 [N, D], size []."""

    obs: jax.Array
    action: jax.Array
    phi: jax.Array
    size: jax.Array


def balanced_keep(key: jax.Array, picked: jax.Array) -> jax.Array:
    """Every pickup, and as many no-pickup transitions chosen uniformly: bool [B]."""
    n_picked = jnp.sum(picked)
    scores = jnp.where(picked, jnp.inf, jax.random.uniform(key, picked.shape))
    rank = jnp.argsort(jnp.argsort(scores))  # 0 for the smallest score
    return picked | (rank < n_picked)


def collect(key: jax.Array, env: Scavenger, num_episodes: int) -> tuple:
    """One iteration's data: `num_episodes` random-policy episodes, flattened to [T * E]."""
    key_reset, key_run = jax.random.split(key)
    params = env.default_params()  # the features do not depend on the task
    state = wrappers.reset(key_reset, env, params, (num_episodes,))

    def one_step(state, key):
        key_action, key_env = jax.random.split(key)
        action = jax.random.randint(key_action, (num_episodes,), 0, env.num_actions)
        next_state, out = wrappers.step(key_env, state, action, env, params, auto_reset=False)
        return next_state, (state.env, action, out.phi)

    # The images are drawn after the loop, all at once, from the states the loop keeps (the
    # loop's own image is then unused, and XLA drops it): the same images, in one batched
    # pass instead of one small pass per step.
    _, (states, action, phi) = jax.lax.scan(
        one_step, state, jax.random.split(key_run, env.episode_length)
    )
    obs = jax.vmap(jax.vmap(env.observe))(states)
    flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
    return flat(obs), flat(action), flat(phi)


def add(buffer: Buffer, key: jax.Array, obs, action, phi, inputs=DEFAULT_INPUTS) -> Buffer:
    """Appends the balanced subset of a batch (kept ones in order; the rest dropped)."""
    keep = balanced_keep(key, jnp.any(phi != 0, axis=-1))
    capacity = buffer.action.shape[0]
    slot = buffer.size + jnp.cumsum(keep) - 1
    slot = jnp.where(keep & (slot < capacity), slot, capacity)  # out of range: dropped
    write = lambda buf, x: buf.at[slot].set(x.astype(buf.dtype), mode="drop")  # noqa: E731
    return Buffer(
        obs=write(buffer.obs, inputs.flat(obs)),
        action=write(buffer.action, action),
        phi=write(buffer.phi, phi),
        size=jnp.minimum(buffer.size + jnp.sum(keep), capacity),
    )


def train(key: jax.Array, settings: Settings, env: Scavenger | None = None):
    """The whole reference protocol for one seed: returns (params, head, losses [iterations]).

    jit- and vmap-able over keys (seeds).
    """
    return train_together(key, settings, (settings.dim,), env)[0]


def train_together(
    key: jax.Array, settings: Settings, dims: tuple[int, ...], env: Scavenger | None = None
) -> list[tuple]:
    """`train` for several feature dimensions c at once, on one stream of data: per c in
    `dims`, (params, head, losses), each what `train` gives for that c alone (the same keys:
    the same buffer, minibatches and initial draws), with the data collected once.

    jit- and vmap-able over keys (seeds).
    """
    s = settings
    env = env or Scavenger(episode_length=s.episode_length)
    inputs = env.inputs()
    nets = [model(dim, s.hidden, inputs) for dim in dims]
    tasks = jnp.asarray(TRAIN_TASKS)
    per_iteration = 2 * s.episodes_per_iteration * env.num_objects  # at most 2 x pickups
    capacity = s.fill_iterations * per_iteration
    key_init, key_loop = jax.random.split(key)
    learners = [
        init_learner(net, key_init, env.obs_shape, dim, len(tasks), s.learning_rate)
        for net, dim in zip(nets, dims, strict=True)
    ]
    kept = jax.eval_shape(inputs.flat, jax.ShapeDtypeStruct(env.obs_shape, jnp.uint8))
    buffer = Buffer(
        obs=jnp.zeros((capacity, *kept.shape), jnp.uint8),
        action=jnp.zeros((capacity,), jnp.int32),
        phi=jnp.zeros((capacity, env.num_features), jnp.float32),
        size=jnp.zeros((), jnp.int32),
    )

    def iteration(carry, key, fill: bool):
        learners, buffer = carry
        key_collect, key_keep, key_train = jax.random.split(key, 3)
        if fill:
            data = collect(key_collect, env, s.episodes_per_iteration)
            buffer = add(buffer, key_keep, *data, inputs=inputs)

        def train_step(net, learner, key):
            idx = jax.random.randint(key, (s.batch_size,), 0, jnp.maximum(buffer.size, 1))
            obs = buffer.obs[idx].astype(jnp.float32)
            targets = buffer.phi[idx] @ tasks.T
            return multitask_step(
                net, learner, obs, buffer.action[idx], targets, s.learning_rate, cut=True
            )

        ready = buffer.size >= s.min_size
        keys = jax.random.split(key_train, s.steps_per_iteration)
        out, losses = [], []
        for net, learner in zip(nets, learners, strict=True):
            trained, loss = jax.lax.scan(lambda x, k, net=net: train_step(net, x, k), learner, keys)
            out.append(jax.tree.map(lambda a, b: jnp.where(ready, a, b), trained, learner))
            losses.append(jnp.where(ready, jnp.mean(loss), jnp.nan))
        return (out, buffer), losses

    keys = jax.random.split(key_loop, s.iterations)
    fill = min(s.fill_iterations, s.iterations)
    carry, filling = jax.lax.scan(
        lambda c, k: iteration(c, k, True), (learners, buffer), keys[:fill]
    )
    (learners, _), rest = jax.lax.scan(lambda c, k: iteration(c, k, False), carry, keys[fill:])
    return [
        (learner.params, learner.head, jnp.concatenate([a, b]))
        for learner, a, b in zip(learners, filling, rest, strict=True)
    ]


def heldout_regression_error(net, params, key: jax.Array, w, env: Scavenger, episodes: int = 100):
    """How well phi_tilde explains a task it was not trained on: fresh balanced random-policy
    data, the least-squares fit of r = phi . w on phi_tilde (paper Exp. 9), and its mean
    squared error and fraction of unexplained variance on those transitions."""
    from sfagents import task_inference

    key_data, key_keep = jax.random.split(key)
    obs, action, phi = collect(key_data, env, episodes)
    keep = balanced_keep(key_keep, jnp.any(phi != 0, axis=-1))
    features = phi_tilde(net, params, obs, action) * keep[:, None]
    r = (phi @ jnp.asarray(w, jnp.float32)) * keep
    stats = task_inference.accumulate(
        task_inference.init_statistics(features.shape[1]), features, r
    )
    w_tilde = task_inference.solve(stats)
    n = jnp.sum(keep)
    mse = jnp.sum((features @ w_tilde - r) ** 2) / n
    variance = jnp.sum(keep * (r - jnp.sum(r) / n) ** 2) / n
    return {"mse": mse, "unexplained": mse / variance, "w_tilde": w_tilde}


# -- the learned feature model on disk ---------------------------------------------------


class FeatureModel(NamedTuple):
    """A trained phi_tilde: net (the MLP), params with a leading seeds axis [S, ...], dim c."""

    net: networks.MLP
    params: dict
    dim: int

    def __call__(self, params, obs, action):
        """phi_tilde for one seed's params: obs [B, ...], action [B] -> [B, c]."""
        return phi_tilde(self.net, params, obs, action)


def save_model(path: str, params, dim: int, hidden, info: dict | None = None) -> None:
    """Writes the phi_tilde parameters [S, ...] (orbax) and metadata.json under `path`."""
    import json
    import os
    import shutil
    import tempfile

    import orbax.checkpoint as ocp

    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".phi_model-", dir=os.path.dirname(path))
    try:
        checkpointer = ocp.StandardCheckpointer()
        checkpointer.save(os.path.join(tmp, "params"), jax.device_get(params))
        checkpointer.wait_until_finished()
        checkpointer.close()
        num_seeds = jax.tree.leaves(params)[0].shape[0]
        meta = {"dim": dim, "hidden": list(hidden), "num_seeds": num_seeds, **(info or {})}
        with open(os.path.join(tmp, "metadata.json"), "w") as f:
            json.dump(meta, f, indent=2)
        shutil.rmtree(path, ignore_errors=True)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def read_metadata(path: str) -> dict:
    """A saved model's metadata.json (dim, hidden, num_seeds and the training's numbers);
    ValueError naming the path if missing or unreadable."""
    import json
    import os

    meta_path = os.path.join(path, "metadata.json")
    if not os.path.isfile(meta_path):
        raise ValueError(f"feature model {path!r} not found: no metadata.json (save_model)")
    try:
        with open(meta_path) as f:
            return json.load(f)
    except (OSError, ValueError) as error:
        raise ValueError(f"feature model {path!r} is corrupt: {type(error).__name__}") from None


def load_model(path: str) -> FeatureModel:
    """Reads a model written by `save_model`; ValueError naming the path if missing or corrupt."""
    import os

    import orbax.checkpoint as ocp

    meta = read_metadata(path)
    try:
        net = model(meta["dim"], tuple(meta["hidden"]))
        shapes = jax.eval_shape(
            lambda: jax.vmap(net.init, in_axes=(0, None))(
                jax.random.split(jax.random.key(0), meta["num_seeds"]),
                jnp.zeros(DEFAULT_INPUTS.obs_shape),
            )
        )
        checkpointer = ocp.StandardCheckpointer()
        params = checkpointer.restore(os.path.join(os.path.abspath(path), "params"), shapes)
        checkpointer.close()
    except Exception as error:  # noqa: BLE001 - any failure to read means a corrupt model
        raise ValueError(f"feature model {path!r} is corrupt: {type(error).__name__}") from None
    return FeatureModel(net=net, params=jax.tree.map(jnp.asarray, params), dim=meta["dim"])
