"""Maximum causal entropy inverse RL on the patrol MDP, batch and online.

**Model.** The expert is soft-optimal for a linear reward ``r = theta . phi(s, a)``
(Ziebart 2010; discounted form: Bloem & Bambos 2014): ``Q(s, a) = r(s, a) + gamma E[V(s')]``,
``V(s) = log sum_a exp Q(s, a)`` and ``pi(a | s) = exp(Q(s, a) - V(s))``. MCE IRL picks the
``theta`` that maximises the causal likelihood of the demonstrated actions, which is the
dual of matching feature expectations under maximum causal entropy.

**Why the likelihood of pairs.** The observer's data are fragments: a recogniser gives
state-action pairs while the patroller is in view and recognised, nothing in between, and
some pairs are wrong. The objective ``sum_(s,a) n(s, a) log pi(a | s) - l2/2 |theta|^2``
needs only the counts ``n(s, a)`` of observed pairs: missing frames simply contribute
nothing (an unseen state is not "a state the expert avoids", which feature matching from
start states would assume), and a wrong pair costs one term, not a broken trajectory.
For complete trajectories from the start distribution it equals the classic MCE objective.
Its gradient is exact: ``dQ(s, a)/dtheta`` are the discounted successor features
``psi(s, a)`` under ``pi``, so ``grad = sum n(s, a) (psi(s, a) - E_pi psi(s, .)) - l2 theta``,
computed with one adjoint linear solve per evaluation; BFGS does the rest (SciPy's
L-BFGS-B calls the multi-threaded BLAS on every step, which on a shared 2-core machine
cost more than the objective itself; BFGS's 96 x 96 updates do not).

**Online** (:class:`OnlineIRL`): the learner of the paper (Arora & Doshi 2019, incremental
IRL) updates its reward as trajectories arrive. It keeps only the sufficient statistics
(the counts) and, after each new batch of pairs, runs a bounded number of BFGS
iterations warm-started at the previous weights; after the last batch it has the batch
solution (up to the iteration budget).

Why not ``imitation``'s MCE IRL: it is finite-horizon MCE on a gymnasium ``seals``
tabular env with a torch reward net, matching the occupancy of full trajectories from an
initial state distribution (so occluded stretches read as "not visited"), has no online
mode, and would add gymnasium and stable-baselines3 for ~200 lines of numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
import scipy.sparse
import scipy.sparse.linalg

from sanet.lfo.features import Features
from sanet.lfo.mdp import PatrolMDP


@dataclass(frozen=True)
class IRLConfig:
    """Discount, prior and solver budget of MCE IRL.

    ``l2`` is the precision of a Gaussian prior on the weights (MAP estimate); with few
    pairs it keeps unobserved lanes near zero reward. ``max_iter`` bounds the BFGS
    iterations of a batch fit; ``online_iter`` those of each online update.
    """

    discount: float = 0.9
    l2: float = 0.5
    max_iter: int = 200
    online_iter: int = 25
    gtol: float = 1e-5
    vi_tol: float = 1e-6
    vi_max_iter: int = 5000

    def __post_init__(self) -> None:
        if not 0.0 < self.discount < 1.0:
            raise ValueError(f"IRLConfig.discount must be in (0, 1), got {self.discount}")
        if self.l2 < 0:
            raise ValueError(f"IRLConfig.l2 must be >= 0, got {self.l2}")
        if self.max_iter < 1 or self.online_iter < 1 or self.vi_max_iter < 1:
            raise ValueError("IRLConfig iteration budgets must be >= 1")
        if self.gtol <= 0 or self.vi_tol <= 0:
            raise ValueError("IRLConfig tolerances must be positive")


def soft_values(
    mdp: PatrolMDP,
    reward: np.ndarray,
    discount: float,
    tol: float = 1e-8,
    max_iter: int = 5000,
    v0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Soft value iteration: ``(Q (S, A), V (S,), pi (S, A))`` of reward ``(S, A)``."""
    v = np.zeros(mdp.num_states) if v0 is None else np.array(v0, dtype=np.float64)
    stop = tol * (1.0 - discount)
    for _ in range(max_iter):
        q = reward + discount * mdp.expected_next(v)
        m = q.max(1)
        q -= m[:, None]
        np.exp(q, out=q)
        v_new = m + np.log(q.sum(1))
        delta = np.abs(v_new - v).max()
        v = v_new
        if delta < stop:
            break
    q = reward + discount * mdp.expected_next(v)
    pi = np.exp(q - v[:, None])
    pi /= pi.sum(1, keepdims=True)
    return q, v, pi


def soft_policy(
    mdp: PatrolMDP, features: Features, theta: np.ndarray, discount: float
) -> np.ndarray:
    """The soft-optimal policy ``(S, A)`` of weights ``theta``."""
    return soft_values(mdp, features.reward(theta), discount)[2]


def pair_counts(mdp: PatrolMDP, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """``(S, A)`` counts of state-action pairs (pairs with an invalid state or action are
    skipped: missing frames)."""
    s = np.asarray(states, dtype=np.int64).reshape(-1)
    a = np.asarray(actions, dtype=np.int64).reshape(-1)
    if s.shape != a.shape:
        raise ValueError(f"states and actions differ in length ({len(s)} vs {len(a)})")
    ok = (s >= 0) & (s < mdp.num_states) & (a >= 0) & (a < mdp.num_actions)
    n = np.zeros((mdp.num_states, mdp.num_actions))
    np.add.at(n, (s[ok], a[ok]), 1.0)
    return n


class _Objective:
    """Negative log-posterior and its gradient for fixed counts (V is warm-started)."""

    def __init__(self, mdp: PatrolMDP, features: Features, counts: np.ndarray, cfg: IRLConfig):
        self.mdp, self.f, self.n, self.cfg = mdp, features, counts, cfg
        self.v: np.ndarray | None = None
        self.n_s = counts.sum(1)
        self.phi_sum = np.einsum("sa,sad->d", counts, features.phi)
        # w = gamma * sum_(s,a) n(s, a) P(. | s, a): how often each state follows an observed pair
        S, g = mdp.num_states, cfg.discount
        self.w = np.zeros(S)
        for b in range(mdp.num_actions):
            np.add.at(self.w, mdp.successor[:, b], g * (counts @ mdp.outcome[:, b]))

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        mdp, cfg = self.mdp, self.cfg
        q, v, pi = soft_values(
            mdp, self.f.reward(theta), cfg.discount, cfg.vi_tol, cfg.vi_max_iter, self.v
        )
        self.v = v
        ll = float(np.sum(self.n * (q - v[:, None])))
        # P_pi(s, s') (sparse: <= A successors per state; tiny entries dropped, they would
        # only slow the solve with denormals) and phi_pi(s) under the current policy
        S, B = mdp.num_states, mdp.num_actions
        mix = pi @ mdp.outcome  # (S, B): probability that the executed action is b
        mix = np.where(mix < 1e-12, 0.0, mix)
        rows = np.repeat(np.arange(S), B)
        p_pi = scipy.sparse.csc_matrix((mix.ravel(), (rows, mdp.successor.ravel())), shape=(S, S))
        phi_pi = np.einsum("sa,sad->sd", pi, self.f.phi)
        # grad = phi_sum + (w - n_s)^T (I - gamma P_pi)^-1 phi_pi  (adjoint solve, one RHS)
        a = (scipy.sparse.identity(S, format="csc") - cfg.discount * p_pi).T.tocsc()
        y = scipy.sparse.linalg.spsolve(a, self.w - self.n_s)
        grad = self.phi_sum + y @ phi_pi - cfg.l2 * theta
        value = ll - 0.5 * cfg.l2 * float(theta @ theta)
        return -value, -grad


@dataclass
class IRLResult:
    """Learnt weights, the soft-optimal policy and how the fit went."""

    theta: np.ndarray
    policy: np.ndarray  # (S, A)
    log_likelihood: float  # of the counts, without the prior
    iterations: int
    num_pairs: int
    info: dict = field(default_factory=dict)


def fit_irl(
    mdp: PatrolMDP,
    features: Features,
    counts: np.ndarray,
    cfg: IRLConfig | None = None,
    theta0: np.ndarray | None = None,
    max_iter: int | None = None,
) -> IRLResult:
    """MAP weights of MCE IRL for observed pair ``counts`` ``(S, A)`` (see module docstring)."""
    cfg = cfg or IRLConfig()
    counts = np.asarray(counts, dtype=np.float64)
    if counts.shape != (mdp.num_states, mdp.num_actions):
        raise ValueError(
            f"counts must be (S, A) = {(mdp.num_states, mdp.num_actions)}, got {counts.shape}"
        )
    if np.any(counts < 0):
        raise ValueError("pair counts must be non-negative")
    theta0 = np.zeros(features.dim) if theta0 is None else np.asarray(theta0, dtype=np.float64)
    obj = _Objective(mdp, features, counts, cfg)
    if counts.sum() == 0:  # nothing observed: the prior's mode
        theta, iterations = np.zeros(features.dim), 0
    else:
        res = scipy.optimize.minimize(
            obj,
            theta0,
            jac=True,
            method="BFGS",
            options={"maxiter": max_iter or cfg.max_iter, "gtol": cfg.gtol},
        )
        theta, iterations = res.x, int(res.nit)
    q, v, pi = soft_values(
        mdp, features.reward(theta), cfg.discount, cfg.vi_tol, cfg.vi_max_iter, obj.v
    )
    ll = float(np.sum(counts * (q - v[:, None])))
    return IRLResult(theta, pi, ll, iterations, int(counts.sum()))


class OnlineIRL:
    """Incremental MCE IRL: :meth:`update` with each new trajectory (see module docstring)."""

    def __init__(self, mdp: PatrolMDP, features: Features, cfg: IRLConfig | None = None):
        self.mdp, self.features, self.cfg = mdp, features, cfg or IRLConfig()
        self.counts = np.zeros((mdp.num_states, mdp.num_actions))
        self.theta = np.zeros(features.dim)
        self.policy = soft_policy(mdp, features, self.theta, self.cfg.discount)
        self.updates = 0
        self.history: list[dict] = []

    def update(self, states: np.ndarray, actions: np.ndarray) -> IRLResult:
        """Add the pairs of one trajectory (or any batch) and refine the reward."""
        new = pair_counts(self.mdp, states, actions)
        self.counts += new
        r = fit_irl(
            self.mdp, self.features, self.counts, self.cfg, self.theta, self.cfg.online_iter
        )
        self.theta, self.policy = r.theta, r.policy
        self.updates += 1
        self.history.append(
            {"pairs": r.num_pairs, "log_likelihood": r.log_likelihood, "iterations": r.iterations}
        )
        return r


def policy_agreement(policy: np.ndarray, expert: dict[int, int]) -> float:
    """Fraction of the expert's states where the policy's most likely action is the expert's."""
    if not expert:
        return float("nan")
    s = np.fromiter(expert.keys(), dtype=np.int64)
    a = np.fromiter(expert.values(), dtype=np.int64)
    return float(np.mean(policy[s].argmax(1) == a))
