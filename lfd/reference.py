"""Plain-numpy twins of the compiled kernels, written to read like the equations.

Each function here solves the same problem as a fast kernel of the library, by the most direct
method there is (stack everything and solve; enumerate every case), in a few lines of numpy, so
that the tests can compare the kernels against them and a reader can check the kernels'
definitions against the paper. They are slow on purpose: use the kernels for work.

* :func:`lqt_batch`: LQT as one least-squares problem over the whole horizon (the stacked
  matrices ``x = S_x x_0 + S_u u``), twin of :func:`lfd.lqt.lqt` (its Riccati recursion).
* :func:`hsmm_sequence_scores`, :func:`hsmm_viterbi_brute_force`: every component sequence of a
  small HSMM scored from the definition, with missing observations (paper eq. 2), twin of
  :func:`lfd.viterbi.hsmm_viterbi`; :func:`hsmm_viterbi_literal` is the recursion of eq. 2 as
  printed, ``O(T K^2 D)``, for horizons too long to enumerate.
* :func:`chain_posteriors_brute_force`: the posteriors of the left-to-right chain that
  :meth:`lfd.tphsmm.TPHSMM.fit`'s E-step computes by forward-backward, from every path.
* :func:`impedance_force`: the Cartesian impedance law of paper eq. 3 (eq. 8 with the learned
  attractor) on R^3 x S^3, twin of the controller of the simulation.

Conventions as in :mod:`lfd.manifolds`: poses ``[x, y, z, qw, qx, qy, qz]``, world-frame
tangent vectors ``Log_x(y) = (p_y - p_x, rotvec(q_y q_x^-1))``, twists ``(linear, angular)``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = [
    "integrator_chain",
    "lqt_batch",
    "duration_log_probs",
    "hsmm_sequence_scores",
    "hsmm_viterbi_brute_force",
    "hsmm_viterbi_literal",
    "chain_posteriors_brute_force",
    "pose_error",
    "impedance_force",
]


# ---------------------------------------------------------------------------------------------
# LQT (Sec. V-B): the whole horizon at once
# ---------------------------------------------------------------------------------------------
def integrator_chain(order: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``A1[i, j] = dt^(j-i) / (j-i)!`` (``j >= i``), ``B1[i] = dt^(n-i) / (n-i)!``: the exact
    discretisation of ``d^n y / dt^n = u`` with ``u`` held over each step, for one axis."""
    n = order
    A1 = np.array([[dt ** (j - i) / math.factorial(j - i) if j >= i else 0.0 for j in range(n)]
                   for i in range(n)])  # fmt: skip
    B1 = np.array([dt ** (n - i) / math.factorial(n - i) for i in range(n)])
    return A1, B1


def _sqrtm_psd(M: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(M)
    return (U * np.sqrt(np.clip(w, 0, None))) @ U.T


def lqt_batch(mu, Q, dt, order, r, x0, Qv=None) -> tuple[np.ndarray, np.ndarray]:
    """Minimise ``sum_t |y_t - mu_t|^2_{Q_t} + |y_t'|^2_{Qv_t} + r sum_{t<T-1} |u_t|^2``.

    ``mu`` (T, D), ``Q`` (and ``Qv``) (T, D, D) PSD, ``x0`` the initial state ``[y, y', (y'')]``
    flattened (order * D,). The states of all steps are stacked, ``x = S_x x_0 + S_u u`` with
    ``S_x = [I; A; A^2; ..]`` and ``S_u[t, s] = A^(t-1-s) B`` (``s < t``), and the cost is one
    linear least-squares problem in ``u``, solved by QR/SVD (not by the normal equations, whose
    condition number is the square of this one's). Returns the states ``X`` (T, order, D) and
    the controls ``U`` (T, D) (``U[T-1] = 0``).
    """
    mu = np.asarray(mu, dtype=float)
    T, D = mu.shape
    n = order
    N = n * D
    A1, B1 = integrator_chain(n, dt)
    A = np.kron(A1, np.eye(D))
    B = np.kron(B1[:, None], np.eye(D))
    powers = [np.eye(N)]
    for _ in range(T):
        powers.append(A @ powers[-1])
    Sx = np.vstack(powers[:T])
    Su = np.zeros((T * N, max(T - 1, 0) * D))
    for t in range(1, T):
        for s in range(t):
            Su[t * N : (t + 1) * N, s * D : (s + 1) * D] = powers[t - 1 - s] @ B
    rows, rhs = [], []
    for t in range(T):
        pos = np.zeros((D, T * N))  # selects y_t from the stacked states
        pos[:, t * N : t * N + D] = np.eye(D)
        W = _sqrtm_psd(Q[t])
        rows.append(W @ pos @ Su)
        rhs.append(W @ (mu[t] - pos @ Sx @ x0))
        if Qv is not None:
            vel = np.zeros((D, T * N))  # selects y_t'
            vel[:, t * N + D : t * N + 2 * D] = np.eye(D)
            Wv = _sqrtm_psd(Qv[t])
            rows.append(Wv @ vel @ Su)
            rhs.append(-Wv @ (vel @ Sx @ x0))
    if T > 1:
        rows.append(np.sqrt(r) * np.eye((T - 1) * D))
        rhs.append(np.zeros((T - 1) * D))
        u = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    else:
        u = np.zeros(0)
    X = (Sx @ x0 + Su @ u).reshape(T, n, D)
    U = np.zeros((T, D))
    U[: T - 1] = u.reshape(T - 1, D)
    return X, U


# ---------------------------------------------------------------------------------------------
# HSMM segmentation (eq. 2): every sequence, from the definition
# ---------------------------------------------------------------------------------------------
def duration_log_probs(mu, sd, D) -> tuple[np.ndarray, np.ndarray]:
    """``log p_k(d)`` and the log survival ``log S_k(d) = log sum_{d' >= d} p_k(d')`` (K, D),
    column ``d - 1`` for duration ``d``: ``N(d | mu_k, sd_k)`` at ``d = 1..D``, normalised."""
    mu, sd = np.asarray(mu, dtype=float), np.asarray(sd, dtype=float)
    d = np.arange(1, D + 1)
    lp = -0.5 * ((d[None, :] - mu[:, None]) / sd[:, None]) ** 2
    lp = lp - np.logaddexp.reduce(lp, axis=1, keepdims=True)
    ls = np.logaddexp.accumulate(lp[:, ::-1], axis=1)[:, ::-1]
    return lp, np.minimum(ls, 0.0)


def hsmm_sequence_scores(log_pi, log_trans, mu, sd, log_obs, T, final=None, D=None,
                         censored=False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """All ``K^T`` component sequences of length ``T`` and their scores ``log P``.

    A sequence is a segmentation ``(k_1, d_1) .. (k_n, d_n)`` (its runs; no self-transitions),
    scored as in :mod:`lfd.viterbi`::

        log P = log pi_{k_1} + sum_i log p_{k_i}(d_i) + sum_{i>=2} log a_{k_{i-1} k_i}
                + sum_l log b~_{s_l}(xi_l)

    with ``log b~ = log_obs`` on the observed steps ``1..t``, ``final`` on step ``T`` (if
    given) and 0 elsewhere (missing observations); a run longer than ``D`` (default
    ``min(T, ceil(max(mu + 4 sd)))``) is impossible; the last run is weighted by the survival
    instead if ``censored``. Returns ``S`` (K^T, T) in ``itertools.product`` order and ``score``.
    """
    K = len(log_pi)
    if D is None:
        D = int(min(T, max(1, math.ceil(np.max(np.asarray(mu) + 4.0 * np.asarray(sd))))))
    lp, ls = duration_log_probs(mu, sd, D)
    B = np.zeros((T, K))
    B[: len(log_obs)] = log_obs
    if final is not None:
        B[T - 1] = final
    S = np.array(list(itertools.product(range(K), repeat=T)), dtype=int).reshape(-1, T)
    score = np.asarray(log_pi)[S[:, 0]] + B[np.arange(T)[None, :], S].sum(axis=1)

    def duration(table, k, length):
        return np.where(length <= D, table[k, np.minimum(length, D) - 1], -np.inf)

    run = np.ones(len(S), dtype=int)
    for t in range(1, T):
        prev, cur = S[:, t - 1], S[:, t]
        change = prev != cur
        score = score + np.where(change, duration(lp, prev, run) + log_trans[prev, cur], 0.0)
        run = np.where(change, 1, run + 1)
    return S, score + duration(ls if censored else lp, S[:, T - 1], run)


def hsmm_viterbi_brute_force(log_pi, log_trans, mu, sd, log_obs, T, final=None, D=None,
                             censored=False) -> tuple[np.ndarray, float]:  # fmt: skip
    """The best of all sequences (:func:`hsmm_sequence_scores`): ``(s*, log P(s*))``; the
    first in ``itertools.product`` order among ties."""
    S, score = hsmm_sequence_scores(log_pi, log_trans, mu, sd, log_obs, T, final, D, censored)
    best = int(np.argmax(score))
    return S[best], float(score[best])


def hsmm_viterbi_literal(log_pi, log_trans, mu, sd, B, D) -> float:
    """``max_k delta_T(k)`` by the recursion of eq. 2 as printed, ``O(T K^2 D)``::

        delta_t(k) = max_d max_h delta_{t-d}(h) a_hk p_k(d) prod_{l=t-d+1..t} b~_k(xi_l)

    with ``delta_0 -> pi_k`` for the first segment, in log space. ``B`` (T, K) holds ``log b~``
    of every step (0 where unobserved); the diagonal of ``log_trans`` is ignored.
    """
    T, K = B.shape
    lp, _ = duration_log_probs(mu, sd, D)
    ltr = np.array(log_trans, dtype=float)
    np.fill_diagonal(ltr, -np.inf)
    delta = np.full((T + 1, K), -np.inf)
    for t in range(1, T + 1):
        for k in range(K):
            cands = []
            for d in range(1, min(D, t) + 1):
                prev = log_pi[k] if d == t else np.max(delta[t - d] + ltr[:, k])
                cands.append(prev + lp[k, d - 1] + B[t - d : t, k].sum())
            delta[t, k] = max(cands)
    return float(delta[T].max())


def chain_posteriors_brute_force(logb, log_stay, log_adv, D) -> tuple[np.ndarray, float,
                                                                      np.ndarray]:  # fmt: skip
    """Posteriors of the left-to-right chain 0 -> 1 -> .. -> K-1 from every path.

    ``logb`` (T, K) log emissions; each component lasts ``D`` steps, then every extra step has
    log-probability ``log_stay[k]``, and leaving ``log_adv[k]``. Every split of ``T`` into K
    durations ``>= D`` is one path. Returns the posteriors ``P(s_t = k | xi)`` (T, K),
    ``log Z`` and the expected extra steps per component (K,).
    """
    T, K = logb.shape
    lps, seqs, extras = [], [], []
    for durs in itertools.product(range(D, T + 1), repeat=K):
        if sum(durs) != T:
            continue
        seq = np.repeat(np.arange(K), durs)
        lp = logb[np.arange(T), seq].sum() + sum((d - D) * log_stay[k] for k, d in enumerate(durs))
        lps.append(lp + log_adv[: K - 1].sum())
        seqs.append(seq)
        extras.append(np.array(durs) - D)
    lps = np.array(lps)
    logz = np.logaddexp.reduce(lps)
    post = np.zeros((T, K))
    stays = np.zeros(K)
    for lp, seq, ex in zip(lps, seqs, extras, strict=True):
        post[np.arange(T), seq] += np.exp(lp - logz)
        stays += np.exp(lp - logz) * ex
    return post, float(logz), stays


# ---------------------------------------------------------------------------------------------
# The impedance law (eq. 3, eq. 8) on R^3 x S^3
# ---------------------------------------------------------------------------------------------
def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions."""
    w1, v1, w2, v2 = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def pose_error(x: np.ndarray, x_d: np.ndarray) -> np.ndarray:
    """``x_d - x`` on R^3 x S^3: ``Log_x(x_d) = (p_d - p, rotvec(q_d q^-1))`` (6,), the
    rotation vector of the shorter of ``+-q_d q^-1`` (world frame, full angle in ``[0, pi]``)."""
    x, x_d = np.asarray(x, dtype=float), np.asarray(x_d, dtype=float)
    q = x[3:] / np.linalg.norm(x[3:])
    qd = x_d[3:] / np.linalg.norm(x_d[3:])
    dq = _qmul(qd, q * np.array([1.0, -1.0, -1.0, -1.0]))  # q_d q^-1
    if dq[0] < 0:
        dq = -dq  # the shorter way round
    s = np.linalg.norm(dq[1:])
    rotvec = 2.0 * math.atan2(s, dq[0]) / s * dq[1:] if s > 0 else 2.0 * dq[1:]
    return np.concatenate([x_d[:3] - x[:3], rotvec])


def impedance_force(x, x_dot, x_d, xd_dot, xd_ddot, K, D, Lambda=None, Omega=None) -> np.ndarray:
    """The task-space force of the Cartesian impedance controller, paper eq. 3 (eq. 8)::

        F = K (x_d - x) + D (xd_dot - x_dot) + Lambda xd_ddot + Omega

    ``x``, ``x_d`` (7,) poses, ``x_d - x`` = :func:`pose_error`; ``x_dot``, ``xd_dot``,
    ``xd_ddot`` (6,) world-frame twists and accelerations; ``K``, ``D`` (6, 6) stiffness and
    damping (N/m, Nm/rad; N s/m, Nm s/rad); ``Lambda`` (6, 6) the task-space inertia and
    ``Omega`` (6,) the task-space Coriolis/centrifugal terms (both omitted: zero). Returns F
    (6,): force (N) and torque (Nm), world frame.
    """
    e = pose_error(x, x_d)
    F = np.asarray(K, float) @ e + np.asarray(D, float) @ (np.asarray(xd_dot) - np.asarray(x_dot))
    if Lambda is not None:
        F = F + np.asarray(Lambda, float) @ np.asarray(xd_ddot, float)
    if Omega is not None:
        F = F + np.asarray(Omega, float)
    return F
