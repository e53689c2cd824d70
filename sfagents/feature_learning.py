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
from sfagents.envs import base, wrappers

# The paper's training tasks w1, w2, w5, w4 on Scavenger (w3 = [1, -1] is held out); the
# regression scales each to unit norm (`unit_tasks`).
PAPER_TASKS = ((1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (-1.0, 1.0))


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
    tasks: tuple = PAPER_TASKS  # the k training task vectors [k][D], any scale


def unit_tasks(tasks) -> np.ndarray:
    """The training tasks [k, D] as float32, each row scaled to unit L2 norm."""
    tasks = np.asarray(tasks, np.float32)
    return tasks / np.linalg.norm(tasks, axis=1, keepdims=True)


def model(dim: int, hidden, env: base.Environment) -> networks.MLP:
    """The MLP behind phi_tilde over `env`'s observations: obs [..., *obs_shape] ->
    [..., A * c] (pre-sigmoid), reading the inputs the environment declares."""
    return networks.MLP(env.inputs(), tuple(hidden), env.num_actions * dim)


def phi_tilde(
    net: networks.MLP, params, obs: jax.Array, action: jax.Array, dim: int, cut: bool = False
) -> jax.Array:
    """sigmoid(MLP(s)[a]): obs [B, *obs_shape] (or, with `cut`, the inputs the network reads,
    `net.inputs.flat(obs)` [B, n]), action int [B] -> features [B, c] in (0, 1), c = `dim`."""
    logits = net.apply(params, obs, cut).reshape(*action.shape, -1, dim)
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
    features = phi_tilde(net, params, obs, action, head.shape[0], cut)
    return jnp.mean((features @ head - targets) ** 2)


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
    """Kept transitions: obs [N, n] (the inputs the network reads of each observation,
    `Environment.inputs`, in the environment's `obs_dtype`), action int32 [N], phi float32
    [N, D], size []."""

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


def collect(key: jax.Array, env: base.Environment, num_episodes: int) -> tuple:
    """One iteration's data: `num_episodes` random-policy runs of `env.episode_length`
    steps (episodes that end sooner are reset), flattened to [T * E]."""
    key_reset, key_run = jax.random.split(key)
    params = env.default_params()  # the features do not depend on the task
    state = wrappers.reset(key_reset, env, params, (num_episodes,))
    # An environment with `observe(state)` has its observations drawn after the loop, all
    # at once, from the states the loop keeps (the loop's own are then unused, and XLA
    # drops them): the same observations, in one batched pass instead of one per step.
    observe = getattr(env, "observe", None)

    def one_step(state, key):
        key_action, key_env = jax.random.split(key)
        action = jax.random.randint(key_action, (num_episodes,), 0, env.num_actions)
        next_state, out = wrappers.step(
            key_env, state, action, env, params, auto_reset=not env.fixed_horizon
        )
        return next_state, (state.env if observe else state.obs, action, out.phi)

    _, (seen, action, phi) = jax.lax.scan(
        one_step, state, jax.random.split(key_run, env.episode_length)
    )
    obs = jax.vmap(jax.vmap(observe))(seen) if observe else seen
    flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
    return flat(obs), flat(action), flat(phi)


def add(buffer: Buffer, key: jax.Array, obs, action, phi, inputs) -> Buffer:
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


def train(key: jax.Array, settings: Settings, env: base.Environment):
    """The whole reference protocol for one seed, on data of `env` (its episodes last
    `settings.episode_length`): returns (params, head, losses [iterations]).

    jit- and vmap-able over keys (seeds).
    """
    return train_together(key, settings, (settings.dim,), env)[0]


def train_together(
    key: jax.Array, settings: Settings, dims: tuple[int, ...], env: base.Environment
) -> list[tuple]:
    """`train` for several feature dimensions c at once, on one stream of data: per c in
    `dims`, (params, head, losses), each what `train` gives for that c alone (the same keys:
    the same buffer, minibatches and initial draws), with the data collected once.

    jit- and vmap-able over keys (seeds).
    """
    s = settings
    env = env.with_episode_length(s.episode_length)
    inputs = env.inputs()
    nets = [model(dim, s.hidden, env) for dim in dims]
    tasks = jnp.asarray(unit_tasks(s.tasks))
    # At most twice the steps with a nonzero phi (`balanced_keep`); a run of episode_length
    # steps is one episode only at a fixed horizon (others reset and go on).
    bound = env.max_feature_steps if env.fixed_horizon else env.episode_length
    per_iteration = 2 * s.episodes_per_iteration * bound
    capacity = s.fill_iterations * per_iteration
    key_init, key_loop = jax.random.split(key)
    learners = [
        init_learner(net, key_init, env.obs_shape, dim, len(tasks), s.learning_rate)
        for net, dim in zip(nets, dims, strict=True)
    ]
    kept = jax.eval_shape(inputs.flat, jax.ShapeDtypeStruct(env.obs_shape, env.obs_dtype))
    buffer = Buffer(
        obs=jnp.zeros((capacity, *kept.shape), env.obs_dtype),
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


def heldout_regression_error(
    net, params, key: jax.Array, w, env: base.Environment, episodes: int = 100
):
    """How well phi_tilde explains a task it was not trained on: fresh balanced random-policy
    data, the least-squares fit of r = phi . w on phi_tilde (paper Exp. 9), and its mean
    squared error and fraction of unexplained variance on those transitions.

    w: [D], or [K, D] for K tasks fitted on the same data; then mse and unexplained are
    [K] and w_tilde [K, c].
    """
    from sfagents import task_inference

    key_data, key_keep = jax.random.split(key)
    obs, action, phi = collect(key_data, env, episodes)
    keep = balanced_keep(key_keep, jnp.any(phi != 0, axis=-1))
    dim = net.num_outputs // env.num_actions
    features = phi_tilde(net, params, obs, action, dim) * keep[:, None]
    n = jnp.sum(keep)

    def fit(w):
        r = (phi @ w) * keep
        stats = task_inference.accumulate(
            task_inference.init_statistics(features.shape[1]), features, r
        )
        w_tilde = task_inference.solve(stats)
        mse = jnp.sum((features @ w_tilde - r) ** 2) / n
        variance = jnp.sum(keep * (r - jnp.sum(r) / n) ** 2) / n
        return {"mse": mse, "unexplained": mse / variance, "w_tilde": w_tilde}

    w = jnp.asarray(w, jnp.float32)
    return fit(w) if w.ndim == 1 else jax.vmap(fit)(w)


# -- the learned feature model on disk ---------------------------------------------------


class FeatureModel(NamedTuple):
    """A trained phi_tilde: net (the MLP), params with a leading seeds axis [S, ...], dim c."""

    net: networks.MLP
    params: dict
    dim: int

    def __call__(self, params, obs, action):
        """phi_tilde for one seed's params: obs [B, ...], action [B] -> [B, c]."""
        return phi_tilde(self.net, params, obs, action, self.dim)


def save_model(
    path: str, params, dim: int, hidden, env: base.Environment, info: dict | None = None
) -> None:
    """Writes the phi_tilde parameters [S, ...] (orbax) and metadata.json under `path`,
    with the observation shape and action count of the environment it reads."""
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
        meta = {
            "dim": dim,
            "hidden": list(hidden),
            "num_seeds": num_seeds,
            "obs_shape": list(env.obs_shape),
            "num_actions": env.num_actions,
            **(info or {}),
        }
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


def load_model(path: str, env: base.Environment) -> FeatureModel:
    """Reads a model written by `save_model` for the observations and actions of `env`;
    ValueError naming the path if missing, corrupt or made for another environment."""
    import os

    import orbax.checkpoint as ocp

    meta = read_metadata(path)
    made_for = (meta.get("obs_shape"), meta.get("num_actions"))
    if made_for != (list(env.obs_shape), env.num_actions):
        raise ValueError(
            f"feature model {path!r} reads observations {made_for[0]} with {made_for[1]} "
            f"actions; allowed a model of this environment's {list(env.obs_shape)} and "
            f"{env.num_actions}"
        )
    try:
        net = model(meta["dim"], tuple(meta["hidden"]), env)
        shapes = jax.eval_shape(
            lambda: jax.vmap(net.init, in_axes=(0, None))(
                jax.random.split(jax.random.key(0), meta["num_seeds"]),
                jnp.zeros(env.obs_shape),
            )
        )
        checkpointer = ocp.StandardCheckpointer()
        params = checkpointer.restore(os.path.join(os.path.abspath(path), "params"), shapes)
        checkpointer.close()
    except Exception as error:  # noqa: BLE001 - any failure to read means a corrupt model
        raise ValueError(f"feature model {path!r} is corrupt: {type(error).__name__}") from None
    return FeatureModel(net=net, params=jax.tree.map(jnp.asarray, params), dim=meta["dim"])
