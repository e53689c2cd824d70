"""Successor features, GPE and GPI against ground truth on small tabular MDPs.

The MDPs are built here from a fixed numpy seed: transitions P[s, a, s'],
features phi[s, a, s'] in R^D, gamma = 0.9. Ground truth is computed in
float64 numpy from the definitions, never from the code under test:

- SFs of a policy pi [S, A] by a linear solve over state-action pairs,
  psi = (I - gamma P_pi)^{-1} phi_bar, with phi_bar[s, a] = sum_s' P phi and
  P_pi[(s, a), (s', a')] = P[s, a, s'] pi[s', a'] (paper Exp. 6).
- Q^pi_w by a separate solve of the state-value Bellman equation with the
  reward r = phi . w, and optimal policies by value iteration.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfagents import gpi, networks, successor_features, task_inference
from sfagents.agents import sf
from sfagents.envs.scavenger import Scavenger
from sfagents.types import Transition

GAMMA = 0.9


# -- a small tabular MDP and its exact solutions (float64 numpy) ---------------------------


class MDP:
    """P [S, A, S'] (rows sum to one) and phi [S, A, S', D] from a fixed seed."""

    def __init__(self, seed: int, S: int = 6, A: int = 3, D: int = 2):
        rng = np.random.default_rng(seed)
        self.S, self.A, self.D = S, A, D
        self.P = rng.dirichlet(np.ones(S), size=(S, A))
        self.phi = rng.uniform(-1.0, 1.0, size=(S, A, S, D))
        self.rng = rng

    @property
    def phi_bar(self) -> np.ndarray:
        """E[phi | s, a]: [S, A, D]."""
        return np.einsum("sat,satd->sad", self.P, self.phi)

    def reward_bar(self, w) -> np.ndarray:
        """E[phi . w | s, a]: [S, A], the reward taken per transition and then averaged."""
        return np.einsum("sat,sat->sa", self.P, self.phi @ np.asarray(w, np.float64))

    def sfs(self, pi) -> np.ndarray:
        """psi^pi [S, A, D] by the linear solve over state-action pairs."""
        S, A = self.S, self.A
        P_pi = np.einsum("sat,tb->satb", self.P, pi).reshape(S * A, S * A)
        psi = np.linalg.solve(np.eye(S * A) - GAMMA * P_pi, self.phi_bar.reshape(S * A, -1))
        return psi.reshape(S, A, -1)

    def state_values(self, pi, w) -> np.ndarray:
        """V^pi_w [S] from the state-value Bellman equation V = r_pi + gamma P^pi V."""
        r = self.reward_bar(w)
        r_pi = np.sum(pi * r, axis=1)
        P_ss = np.einsum("sa,sat->st", pi, self.P)
        return np.linalg.solve(np.eye(self.S) - GAMMA * P_ss, r_pi)

    def q_values(self, pi, w) -> np.ndarray:
        """Q^pi_w [S, A] = r + gamma sum_s' P V^pi_w(s')."""
        return self.reward_bar(w) + GAMMA * self.P @ self.state_values(pi, w)

    def optimal_q(self, w) -> np.ndarray:
        """Q*_w [S, A] by value iteration to convergence."""
        r = self.reward_bar(w)
        q = np.zeros((self.S, self.A))
        for _ in range(10_000):
            q_new = r + GAMMA * self.P @ q.max(axis=1)
            if np.max(np.abs(q_new - q)) < 1e-13:
                return q_new
            q = q_new
        raise AssertionError("value iteration did not converge")

    def random_policy(self, deterministic: bool) -> np.ndarray:
        if deterministic:
            return one_hot(self.rng.integers(0, self.A, self.S), self.A)
        return self.rng.dirichlet(np.ones(self.A), size=self.S)


def one_hot(actions, num_actions) -> np.ndarray:
    return np.eye(num_actions)[np.asarray(actions)]


def f32(x):
    return jnp.asarray(np.asarray(x, np.float32))


# -- the linear-solve SFs themselves -------------------------------------------------------


def test_linear_solve_sfs_satisfy_the_sf_bellman_equation():
    """Sanity of the ground truth: psi = phi_bar + gamma E[psi(s', pi(s'))], and psi . w = Q."""
    mdp = MDP(0)
    pi = mdp.random_policy(deterministic=False)
    psi = mdp.sfs(pi)
    backup = mdp.phi_bar + GAMMA * np.einsum("sat,tb,tbd->sad", mdp.P, pi, psi)
    np.testing.assert_allclose(psi, backup, atol=1e-12)
    w = np.array([0.3, -1.2])
    np.testing.assert_allclose(psi @ w, mdp.q_values(pi, w), atol=1e-10)


# -- GPE, paper Exp. 7 -------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gpe_equals_direct_policy_evaluation(seed):
    mdp = MDP(seed, S=7, A=3, D=3)
    policies = [mdp.random_policy(deterministic=bool(i % 2)) for i in range(4)]
    psi = np.stack([mdp.sfs(pi) for pi in policies], axis=1)  # [S, P, A, D]
    tasks = mdp.rng.normal(size=(5, mdp.D))
    gpe = jax.jit(gpi.gpe)
    for w in tasks:
        expected = np.stack([mdp.q_values(pi, w) for pi in policies], axis=1)  # [S, P, A]
        q = gpe(f32(psi), f32(w))
        assert q.shape == (mdp.S, len(policies), mdp.A)
        np.testing.assert_allclose(q, expected, atol=1e-4)
        # One state's SFs [P, A, D] give that state's [P, A].
        np.testing.assert_allclose(gpi.gpe(f32(psi[2]), f32(w)), expected[2], atol=1e-4)
    # w with the leading state axis, a different task per state.
    w_per_state = tasks[np.arange(mdp.S) % len(tasks)]
    q = gpe(f32(psi), f32(w_per_state))
    assert q.shape == (mdp.S, len(policies), mdp.A)
    for s in range(mdp.S):
        expected = np.stack([mdp.q_values(pi, w_per_state[s])[s] for pi in policies])
        np.testing.assert_allclose(q[s], expected, atol=1e-4)
    # vmapped over tasks: [K, S, P, A].
    q_all = jax.vmap(gpi.gpe, in_axes=(None, 0))(f32(psi), f32(tasks))
    assert q_all.shape == (len(tasks), mdp.S, len(policies), mdp.A)
    np.testing.assert_allclose(q_all[3], gpe(f32(psi), f32(tasks[3])), rtol=1e-6, atol=1e-6)


# -- GPI, paper Exp. 5 ---------------------------------------------------------------------


def _check_gpi_improves(mdp: MDP, policies, w) -> np.ndarray:
    """GPI over `policies` on task w: its exact value is >= every constituent's at every state.

    Returns the GPI policy's state values.
    """
    psi = np.stack([mdp.sfs(pi) for pi in policies], axis=1)  # [S, P, A, D]
    q = psi @ w  # [S, P, A]
    expected_actions = np.argmax(np.max(q, axis=1), axis=1)
    actions = np.asarray(gpi.gpi_action(f32(psi), f32(w)))
    np.testing.assert_array_equal(actions, expected_actions)
    v_gpi = mdp.state_values(one_hot(actions, mdp.A), w)
    for pi in policies:
        v_p = mdp.state_values(pi, w)
        assert np.all(v_gpi >= v_p - 1e-6), (v_gpi, v_p)
    return v_gpi


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_gpi_value_is_at_least_every_constituent_random_policies(seed):
    mdp = MDP(seed, S=8, A=3, D=2)
    for num_policies in (1, 2, 5):
        policies = [mdp.random_policy(deterministic=bool(i % 2)) for i in range(num_policies)]
        for w in mdp.rng.normal(size=(3, mdp.D)):
            _check_gpi_improves(mdp, policies, w)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_gpi_value_is_at_least_every_constituent_optimal_for_other_tasks(seed):
    """The paper's setting: each pi_p is optimal for its own task w_p, GPI on a new w."""
    mdp = MDP(seed, S=7, A=3, D=3)
    train_tasks = mdp.rng.normal(size=(4, mdp.D))
    policies = [one_hot(np.argmax(mdp.optimal_q(w_p), axis=1), mdp.A) for w_p in train_tasks]
    for w in mdp.rng.normal(size=(4, mdp.D)):
        _check_gpi_improves(mdp, policies, w)
    # A constituent optimal for w itself makes GPI optimal (GPI is sandwiched between them).
    w = mdp.rng.normal(size=mdp.D)
    q_star = mdp.optimal_q(w)
    v_gpi = _check_gpi_improves(mdp, [*policies, one_hot(np.argmax(q_star, axis=1), mdp.A)], w)
    np.testing.assert_allclose(v_gpi, q_star.max(axis=1), atol=1e-6)


def test_gpi_strictly_improves_on_its_constituents_somewhere():
    """Not a tautology: there are cases where GPI beats every constituent at some state."""
    mdp = MDP(7, S=8, A=3, D=2)
    found = False
    for _ in range(20):
        policies = [mdp.random_policy(deterministic=True) for _ in range(3)]
        w = mdp.rng.normal(size=mdp.D)
        v_gpi = _check_gpi_improves(mdp, policies, w)
        best = np.max([mdp.state_values(pi, w) for pi in policies], axis=0)
        found |= bool(np.any(v_gpi > best + 1e-3))
    assert found


# -- gpi_action: argmax_a max_p, first action on ties ---------------------------------------


def _numpy_gpi(psi, w):
    q = np.einsum("...pad,...d->...pa", psi, w)
    return np.argmax(np.max(q, axis=-2), axis=-1)


@pytest.mark.parametrize("num_policies", [1, 2, 5, 20])
@pytest.mark.parametrize("num_features", [1, 2, 4])
@pytest.mark.parametrize("values", ["continuous", "integer"])
def test_gpi_action_matches_numpy_under_jit_and_vmap(num_policies, num_features, values):
    rng = np.random.default_rng(num_policies * 10 + num_features)
    B, A = 64, 4
    shape = (B, num_policies, A, num_features)
    if values == "continuous":
        psi = rng.normal(size=shape)
        w = rng.normal(size=num_features)
        W = rng.normal(size=(B, num_features))
    else:  # small integers: exact ties in float32, resolved to the first action
        psi = rng.integers(-2, 3, size=shape).astype(np.float64)
        w = rng.integers(1, 3, size=num_features) * rng.choice([-1, 1], num_features)
        W = rng.integers(-1, 2, size=(B, num_features))
        gpi_q = np.max(psi @ w, axis=-2)
        ties = np.sum(gpi_q == gpi_q.max(axis=-1, keepdims=True), axis=-1) > 1
        assert ties.any()  # the tie rule is exercised
    expected = _numpy_gpi(psi, w)
    action = jax.jit(gpi.gpi_action)(f32(psi), f32(w))
    assert action.dtype == jnp.int32 and action.shape == (B,)
    np.testing.assert_array_equal(action, expected)
    # One state at a time under vmap, with a task per example.
    batched = jax.jit(jax.vmap(gpi.gpi_action))(f32(psi), f32(W))
    np.testing.assert_array_equal(batched, _numpy_gpi(psi, W))
    # The same through the [..., D] broadcasting form.
    np.testing.assert_array_equal(gpi.gpi_action(f32(psi), f32(W)), _numpy_gpi(psi, W))


@pytest.mark.parametrize(
    "q, expected",
    [
        # max over p: [3, 1, 3, 3] -> the first maximising action.
        ([[0, 1, 3, 3], [3, 0, 0, 0]], 0),
        # max over p: [1, 5, 5, 5]; the tie spans policies and actions.
        ([[1, 2, 5, 0], [0, 5, 1, 5]], 1),
        # the same action maximal under both policies.
        ([[0, 0, 4, 1], [1, 2, 4, 0]], 2),
        ([[2, 2, 2, 2]], 0),
        ([[-1, -3, -1, -2], [-5, -5, -5, -1]], 0),
        ([[0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 1]], 3),
    ],
)
def test_gpi_action_ties_go_to_the_first_action(q, expected):
    q = np.asarray(q, np.float64)
    # psi[p, a] = (q, 3): with w = (1, 0) the values are exactly q.
    psi = np.stack([q, np.full_like(q, 3.0)], axis=-1)
    w = np.array([1.0, 0.0])
    assert int(jax.jit(gpi.gpi_action)(f32(psi), f32(w))) == expected
    np.testing.assert_array_equal(gpi.gpi_values(f32(psi), f32(w)), q.max(axis=0))


# -- own_policy_values / take_policy ---------------------------------------------------------


def test_take_policy_and_own_policy_values_pick_the_right_row():
    rng = np.random.default_rng(0)
    B, P, A, D = 6, 3, 4, 2
    psi = rng.normal(size=(B, P, A, D))
    W = rng.normal(size=(P, D))
    p = np.array([0, 2, 1, 2, 0, 1])
    taken = jax.jit(gpi.take_policy)(f32(psi), jnp.asarray(p))
    np.testing.assert_array_equal(taken, f32(psi[np.arange(B), p]))
    values = jax.jit(gpi.own_policy_values)(f32(psi), f32(W), jnp.asarray(p))
    expected = np.stack([psi[b, p[b]] @ W[p[b]] for b in range(B)])
    np.testing.assert_allclose(values, expected, rtol=1e-5, atol=1e-6)
    # Unbatched: psi [P, A, D], p a scalar.
    for q in range(P):
        np.testing.assert_array_equal(gpi.take_policy(f32(psi[1]), jnp.asarray(q)), f32(psi[1, q]))
        np.testing.assert_allclose(
            gpi.own_policy_values(f32(psi[1]), f32(W), jnp.asarray(q)),
            psi[1, q] @ W[q],
            rtol=1e-5,
            atol=1e-6,
        )
    # Two leading axes, and under vmap.
    p2 = p.reshape(2, 3)
    taken2 = gpi.take_policy(f32(psi.reshape(2, 3, P, A, D)), jnp.asarray(p2))
    np.testing.assert_array_equal(taken2.reshape(B, A, D), taken)
    vmapped = jax.vmap(gpi.own_policy_values, in_axes=(0, None, 0))(
        f32(psi), f32(W), jnp.asarray(p)
    )
    np.testing.assert_allclose(vmapped, values, rtol=1e-6, atol=1e-6)


# -- SF TD errors ----------------------------------------------------------------------------

PSI_TM1 = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
PSI_T = [[0.0, 1.0], [2.0, 2.0], [-1.0, 3.0]]
PHI = [0.5, -1.0]


@pytest.mark.parametrize(
    "a_tm1, a_t, expected",
    [
        # target = phi + 0.9 psi_t[2] = (0.5 - 0.9, -1 + 2.7); minus psi_tm1[1] = (3, 4).
        (1, 2, [0.5 - 0.9 - 3.0, -1.0 + 2.7 - 4.0]),
        (0, 1, [0.5 + 1.8 - 1.0, -1.0 + 1.8 - 2.0]),
        (2, 0, [0.5 + 0.0 - 5.0, -1.0 + 0.9 - 6.0]),
    ],
)
def test_sf_td_error_hand_computed(a_tm1, a_t, expected):
    delta = jax.jit(successor_features.sf_td_error)(
        jnp.array(PSI_TM1), a_tm1, jnp.array(PHI), jnp.array(PSI_T), a_t, GAMMA
    )
    np.testing.assert_allclose(delta, expected, rtol=1e-6, atol=1e-6)
    loss = successor_features.sf_loss(delta)
    np.testing.assert_allclose(loss, 0.5 * np.sum(np.square(expected)), rtol=1e-6)


@pytest.mark.parametrize(
    "psi_t, w, a_t",
    [
        (PSI_T, [1.0, 0.0], 1),  # psi_t . w = [0, 2, -1]
        (PSI_T, [0.0, 1.0], 2),  # [1, 2, 3]
        (PSI_T, [1.0, -1.0], 1),  # [-1, 0, -4]
        (PSI_T, [-1.0, 0.5], 2),  # [0.5, -1, 2.5]
        ([[1.0, 1.0], [2.0, 0.0], [0.0, 0.0]], [1.0, 1.0], 0),  # tie [2, 2, 0] -> first
        ([[0.0, 0.0], [1.0, 3.0], [3.0, 1.0]], [1.0, 1.0], 1),  # tie [0, 4, 4] -> first
    ],
)
def test_sf_control_td_error_hand_computed(psi_t, w, a_t):
    psi_t = np.asarray(psi_t)
    assert a_t == int(np.argmax(psi_t @ np.asarray(w)))  # the table: the first maximiser
    a_tm1 = 1
    expected = np.asarray(PHI) + GAMMA * psi_t[a_t] - np.asarray(PSI_TM1)[a_tm1]
    delta = jax.jit(successor_features.sf_control_td_error)(
        jnp.array(PSI_TM1), a_tm1, jnp.array(PHI), f32(psi_t), jnp.array(w), GAMMA
    )
    np.testing.assert_allclose(delta, expected, rtol=1e-6, atol=1e-6)


def test_sf_td_errors_vmap_and_stop_gradient_through_the_target():
    rng = np.random.default_rng(1)
    B, A, D = 5, 4, 3
    psi_tm1, psi_t = rng.normal(size=(2, B, A, D))
    phi = rng.normal(size=(B, D))
    a_tm1 = np.array([0, 3, 1, 2, 1])
    a_t = np.array([2, 2, 0, 3, 1])
    w = rng.normal(size=(B, D))
    args = (f32(psi_tm1), jnp.asarray(a_tm1), f32(phi), f32(psi_t))
    delta = jax.jit(jax.vmap(successor_features.sf_td_error, in_axes=(0, 0, 0, 0, 0, None)))(
        *args, jnp.asarray(a_t), GAMMA
    )
    rows = np.arange(B)
    expected = phi + GAMMA * psi_t[rows, a_t] - psi_tm1[rows, a_tm1]
    np.testing.assert_allclose(delta, expected, rtol=1e-5, atol=1e-6)
    control = jax.jit(
        jax.vmap(successor_features.sf_control_td_error, in_axes=(0, 0, 0, 0, 0, None))
    )(*args, f32(w), GAMMA)
    a_greedy = np.argmax(np.einsum("bad,bd->ba", psi_t, w), axis=1)
    expected = phi + GAMMA * psi_t[rows, a_greedy] - psi_tm1[rows, a_tm1]
    np.testing.assert_allclose(control, expected, rtol=1e-5, atol=1e-6)

    def total(fn, last):
        return lambda p_tm1, p_t: jnp.sum(
            fn(p_tm1, a_tm1[0], f32(phi[0]), p_t, last, GAMMA) * jnp.arange(1.0, D + 1)
        )

    for fn, last in [
        (successor_features.sf_td_error, a_t[0]),
        (successor_features.sf_control_td_error, f32(w[0])),
    ]:
        g_tm1, g_t = jax.grad(total(fn, last), argnums=(0, 1))(f32(psi_tm1[0]), f32(psi_t[0]))
        np.testing.assert_array_equal(g_t, 0.0)
        expected_g = np.zeros((A, D))
        expected_g[a_tm1[0]] = -np.arange(1.0, D + 1)
        np.testing.assert_array_equal(g_tm1, expected_g)


# -- tabular SF learning converges to the linear solve ---------------------------------------


def _greedy_gap(q):
    top2 = np.sort(q, axis=1)[:, -2:]
    return np.min(top2[:, 1] - top2[:, 0])


def test_expected_sf_control_updates_converge_to_the_optimal_policys_sfs():
    mdp = MDP(3, S=6, A=3, D=2)
    w = np.array([1.0, -0.5])
    q_star = mdp.optimal_q(w)
    assert _greedy_gap(q_star) > 1e-2  # the optimal policy has no ties
    pi_star = one_hot(np.argmax(q_star, axis=1), mdp.A)
    psi_star = mdp.sfs(pi_star)

    S, A = mdp.S, mdp.A
    P, phi, wj = f32(mdp.P), f32(mdp.phi), f32(w)
    # delta(s, a, s') for every transition, then averaged with P[s, a, s'].
    per_next = jax.vmap(
        successor_features.sf_control_td_error, in_axes=(None, None, 0, 0, None, None)
    )
    per_action = jax.vmap(per_next, in_axes=(None, 0, 0, None, None, None))
    per_state = jax.vmap(per_action, in_axes=(0, None, 0, None, None, None))

    def update(psi, _):
        delta = per_state(psi, jnp.arange(A), phi, psi, wj, GAMMA)  # [S, A, S', D]
        return psi + 0.7 * jnp.einsum("sat,satd->sad", P, delta), None

    psi, _ = jax.jit(lambda psi: jax.lax.scan(update, psi, None, length=600))(
        jnp.zeros((S, A, mdp.D))
    )
    np.testing.assert_allclose(psi, psi_star, atol=1e-4)
    np.testing.assert_array_equal(np.argmax(np.asarray(psi) @ w, axis=1), np.argmax(q_star, 1))


def test_sampled_sf_td_policy_evaluation_approaches_the_linear_solve():
    """Sampled transitions for every (s, a) per step, a' ~ pi(s'), step size 10 / (k + 10).

    The iterates' noise shrinks as 1/sqrt(k): after 20,000 steps the error is
    about 0.03 (0.02-0.04 over keys) against psi's scale of 0.87; the
    tolerance is 0.06, i.e. 7% of the scale.
    """
    mdp = MDP(8, S=6, A=3, D=2)
    pi = mdp.random_policy(deterministic=False)
    psi_pi = mdp.sfs(pi)
    S, A, D = mdp.S, mdp.A, mdp.D
    log_P, log_pi, phi = f32(np.log(mdp.P)), f32(np.log(pi)), f32(mdp.phi)
    states, actions = jnp.meshgrid(jnp.arange(S), jnp.arange(A), indexing="ij")
    td = jax.vmap(
        jax.vmap(successor_features.sf_td_error, in_axes=(0, 0, 0, 0, 0, None)),
        in_axes=(0, 0, 0, 0, 0, None),
    )
    num_steps = 20_000

    def step(psi, inputs):
        k, key = inputs
        key_s, key_a = jax.random.split(key)
        s_next = jax.random.categorical(key_s, log_P)  # [S, A]
        a_next = jax.random.categorical(key_a, log_pi[s_next])  # [S, A]
        delta = td(psi[states], actions, phi[states, actions, s_next], psi[s_next], a_next, GAMMA)
        alpha = 10.0 / (k + 10.0)
        return psi + alpha * delta, None

    inputs = (
        jnp.arange(num_steps, dtype=jnp.float32),
        jax.random.split(jax.random.key(0), num_steps),
    )
    psi, _ = jax.jit(lambda psi: jax.lax.scan(step, psi, inputs))(jnp.zeros((S, A, D)))
    error = np.max(np.abs(np.asarray(psi) - psi_pi))
    scale = np.max(np.abs(psi_pi))
    assert scale > 0.5
    assert error < 0.06, (error, scale)


# -- the SF agent's loss -------------------------------------------------------------------


def test_sf_agent_loss_equals_independent_sum_of_half_squared_td_errors():
    inputs, hidden = Scavenger().inputs(), (8, 16)
    obs_shape = inputs.obs_shape
    W = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]], np.float32)
    agent = sf.make(inputs, W, eval_w=[1.0, 1.0], num_actions=4, hidden=hidden, gamma=GAMMA)
    params = agent.init_params(jax.random.key(0))
    target_params = agent.init_params(jax.random.key(1))
    net = networks.SFNetwork(inputs, 3, 4, 2, hidden)
    # The agent's parameters are the network's, and the task vectors as data.
    assert jax.tree.structure(params["sf"]) == jax.tree.structure(
        net.init(jax.random.key(0), jnp.zeros(obs_shape))
    )
    np.testing.assert_array_equal(params["frozen"]["w"], W)

    rng = np.random.default_rng(0)
    B = 9
    p = np.array([0, 1, 2, 2, 1, 0, 1, 2, 0])
    batch = Transition(
        obs_tm1=f32(rng.uniform(size=(B, *obs_shape))),
        action_tm1=jnp.asarray(rng.integers(0, 4, B), jnp.int32),
        reward_t=f32(rng.normal(size=B)),
        phi_t=f32(rng.integers(-1, 2, size=(B, 2))),
        obs_t=f32(rng.uniform(size=(B, *obs_shape))),
        terminated_t=jnp.arange(B) == 4,
        extra=jnp.asarray(p, jnp.int32),
    )
    psi_tm1 = np.asarray(net.apply(params["sf"], batch.obs_tm1), np.float64)  # [B, P, A, D]
    psi_t = np.asarray(net.apply(target_params["sf"], batch.obs_t), np.float64)
    phi, a = np.asarray(batch.phi_t, np.float64), np.asarray(batch.action_tm1)

    def reference(p):
        total, bootstrap = 0.0, []
        for i in range(B):
            a_next = int(np.argmax(psi_t[i, p[i]] @ W[p[i]]))
            bootstrap.append(a_next)
            gamma = 0.0 if i == 4 else GAMMA  # s_t of example 4 is terminal: no bootstrap
            delta = phi[i] + gamma * psi_t[i, p[i], a_next] - psi_tm1[i, p[i], a[i]]
            total += 0.5 * np.sum(delta**2)
        return total, bootstrap

    expected, bootstrap = reference(p)
    loss, metrics = jax.jit(agent.loss)(params, target_params, batch)
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    np.testing.assert_allclose(
        metrics["psi_mean"], np.mean(psi_tm1[np.arange(B), p]), rtol=1e-5, atol=1e-7
    )
    # The test discriminates: another policy's rows (or its a') give a different loss.
    assert len(set(bootstrap)) > 1
    assert abs(reference((p + 1) % 3)[0] - expected) > 1e-3 * expected
    # The target network receives no gradient.
    g_target = jax.grad(lambda tp: agent.loss(params, tp, batch)[0])(target_params)
    for leaf in jax.tree.leaves(g_target):
        np.testing.assert_array_equal(leaf, 0.0)


def test_sf_agent_draws_its_policy_once_per_episode_and_keeps_it():
    """Over three 10-step episodes of 16 environments, each environment's policy index is
    constant within an episode, and the indices drawn at the episode starts are fresh
    (uniform over the 3 policies: every one is drawn, and most environments change)."""
    from sfagents import actor

    env = Scavenger(episode_length=10)
    inputs = env.inputs()
    W = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]], np.float32)
    agent = sf.make(inputs, W, eval_w=[1.0, 1.0], num_actions=4, hidden=(8, 16), gamma=GAMMA)
    params = agent.init_params(jax.random.key(0))
    E, T = 16, 30
    state = actor.init(agent, env, env.default_params(), E, jax.random.key(1))
    run = jax.jit(
        lambda p, s, k: actor.rollout(
            agent, env, env.default_params(), p, s, k, jnp.zeros((), jnp.int32), T, 0.1
        )
    )
    policy = np.asarray(run(params, state, jax.random.key(2))[1].extra)  # [T, E]
    assert policy.shape == (T, E)
    episodes = policy.reshape(3, 10, E)
    np.testing.assert_array_equal(episodes, np.broadcast_to(episodes[:, :1], episodes.shape))
    starts = episodes[:, 0]  # [3, E]
    assert set(np.unique(starts)) == {0, 1, 2}
    assert (starts[1:] != starts[:-1]).mean() > 0.4  # 2/3 expected for fresh draws


# -- shapes asserted with chex, and the functions under chex's variants ----------------------


class ChexVariants(chex.TestCase):
    """The per-example math under jit and without it (`chex.variants`): the same numbers,
    and a wrong shape is refused at trace time, naming the assertion."""

    @chex.variants(with_jit=True, without_jit=True)
    def test_sf_td_errors(self):
        td = self.variant(successor_features.sf_td_error)
        delta = td(f32(PSI_TM1), 1, f32(PHI), f32(PSI_T), 2, GAMMA)
        np.testing.assert_allclose(delta, [0.5 - 0.9 - 3.0, -1.0 + 2.7 - 4.0], rtol=1e-6)
        control = self.variant(successor_features.sf_control_td_error)
        np.testing.assert_allclose(
            control(f32(PSI_TM1), 1, f32(PHI), f32(PSI_T), f32([0.0, 1.0]), GAMMA), delta
        )
        with pytest.raises(AssertionError, match="assert_shape"):
            td(f32(PSI_TM1), 1, f32([0.5, -1.0, 2.0]), f32(PSI_T), 2, GAMMA)  # phi [3], D = 2
        with pytest.raises(AssertionError, match="assert_rank"):
            td(f32(PSI_TM1), jnp.array([1]), f32(PHI), f32(PSI_T), 2, GAMMA)  # a_tm1 [1]

    @chex.variants(with_jit=True, without_jit=True)
    def test_gpe_and_gpi(self):
        psi = f32(np.arange(2 * 3 * 2).reshape(2, 3, 2))  # [P, A, D]
        w = f32([1.0, -1.0])
        q = self.variant(gpi.gpe)(psi, w)
        np.testing.assert_allclose(q, np.einsum("pad,d->pa", np.asarray(psi), np.asarray(w)))
        batched = self.variant(gpi.gpe)(jnp.stack([psi, 2 * psi]), jnp.stack([w, -w]))
        np.testing.assert_allclose(batched[1], -2 * q)
        assert int(self.variant(gpi.gpi_action)(psi, f32([0.0, 1.0]))) == 2
        with pytest.raises(AssertionError, match="assert_axis_dimension"):
            self.variant(gpi.gpe)(psi, f32([1.0, 0.0, 0.0]))
        with pytest.raises(AssertionError, match="assert_rank"):
            self.variant(gpi.gpe)(psi[0], w)  # [A, D]: no policy axis

    @chex.variants(with_jit=True, without_jit=True)
    def test_task_inference_batches(self):
        phi, r = f32([[1.0, 0.0], [0.0, 2.0]]), f32([1.0, 4.0])
        loss = self.variant(task_inference.regression_loss)(f32([1.0, 2.0]), phi, r)
        assert float(loss) == 0.0
        stats = self.variant(task_inference.accumulate)(task_inference.init_statistics(2), phi, r)
        np.testing.assert_allclose(task_inference.solve(stats), [1.0, 2.0], rtol=1e-4)
        with pytest.raises(AssertionError, match="assert_shape"):
            self.variant(task_inference.regression_loss)(f32([1.0, 2.0]), phi, f32([1.0]))
