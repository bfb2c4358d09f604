"""Finite-horizon linear quadratic tracking (LQT) of a Gaussian sequence (paper Sec. V-B).

Given the most likely component sequence ``s*`` (paper eq. 2, :mod:`lfd.viterbi`) and, in the
online phase, the prepended transition component ``k_y`` (paper Sec. V-B "Online Retrieval",
label ``eq:prepend``, numbered 9 in our LaTeX source), the reference (attractor)
trajectory ``y*, y*', y*''`` is the optimal tracking of the Gaussians ``N(mu_t, Q_t^-1)`` of that
sequence by a chain of integrators (paper Sec. V-B, "Initial synthesis"; Bemporad 2002).

Euclidean problem (:func:`lqt`)
-------------------------------
State ``x_t = [y_t, y_t', (y_t'')]`` of ``order`` stacked ``D``-vectors, control ``u_t`` the next
derivative (acceleration for ``order=2``, jerk for ``order=3``), held constant over each step of
length ``dt``. The dynamics are the *exact* discretisation (zero-order hold) of the chain
``d^n y / dt^n = u``, identical for every axis::

    x_{t+1} = A x_t + B u_t,   A = A1 (x) I_D,  B = B1 (x) I_D,
    A1[i, j] = dt^(j-i) / (j-i)!  (j >= i),   B1[i] = dt^(n-i) / (n-i)!

(order 2: ``y+ = y + dt y' + dt^2/2 u``, ``y'+ = y' + dt u``). The cost over ``t = 0..T-1``::

    J = sum_t (y_t - mu_t)^T Q_t (y_t - mu_t) + [y_t'^T W_t y_t']  +  r sum_{t<T-1} |u_t|^2

tracks the means with the precisions ``Q_t`` (position only; the optional ``vel_prec`` ``W_t``
pulls the velocity towards zero, e.g. to arrive at rest) from the given initial state.

The solution is the backward Riccati recursion for the value function
``V_t(x) = x^T P_t x - 2 p_t^T x + const``, starting from ``P_{T-1} = Q_{T-1}``,
``p_{T-1} = Q_{T-1} xbar_{T-1}`` (``xbar`` the target state ``[mu, 0, ..]``)::

    S_t = r I + B^T P_{t+1} B                        (= L_t L_t^T, Cholesky)
    K_t = S_t^-1 B^T P_{t+1} A,   k_t = S_t^-1 B^T p_{t+1}
    P_t = Q_t + A^T (P_{t+1} - P_{t+1} B S_t^-1 B^T P_{t+1}) A
    p_t = Q_t xbar_t + A^T (p_{t+1} - P_{t+1} B S_t^-1 B^T p_{t+1})

and the forward roll-out ``u_t = -K_t x_t + k_t``, ``x_{t+1} = A x_t + B u_t`` (the same
solution as one least-squares problem over the whole horizon, :func:`lfd.reference.lqt_batch`,
which the tests compare it with). It costs
``O(T (nD)^2 D)``. ``P_t`` and ``K_t`` depend on the precisions only, not on the means or the
initial state: :func:`lqt_gains` computes them once, :meth:`LQTGains.track` then solves for any
means and start in ``O(T n D^2)``, and :meth:`LQTGains.tail` gives the gains of the problem that
starts ``k`` steps later (re-planning on a receding start with the same horizon end).

Implementation: the Kronecker structure of ``A`` and ``B`` is used throughout (products with them
are sums of ``D``-blocks, never dense ``N x N`` products), ``P B S^-1 B^T P = V^T V`` with ``V =
L^-1 B^T P`` (``S = L L^T``), and the gains ``K_t``, ``S_t^-1`` are stored so that the target pass
and the roll-out are plain matrix-vector products; the recursion runs under numba,
with kernels specialised for the pose problem (``D = 6``; each specialisation costs a one-off
compilation). When every precision is diagonal the axes are exactly independent
problems, solved by a per-axis kernel (``O(T n^2 D)``); block-diagonal precisions (e.g.
translation and rotation uncorrelated) keep their zero blocks exactly in the coupled recursion.

Covariances or precisions: every function takes the Gaussians' weights either as
``covariances=`` (``Sigma_t``; inverted here, ``Q_t = Sigma_t^-1`` with :func:`numpy.linalg.inv`,
so the result equals the one for ``precisions=np.linalg.inv(Sigma)`` bit for bit) or as
``precisions=`` (``Q_t``, the matrices of the cost, PSD: a zero precision is a step without
tracking), exactly one of the two. ``precisions`` is also the second positional parameter.

Defaults: ``x0 = mu_0``, ``v0 = 0`` (and ``a0 = 0``). ``r`` (:func:`default_r`) is ``10^(4 - 3n)``
(``1e-2`` for order 2, ``1e-5`` for order 3) for data in metres: a target with 1 cm standard
deviation (``Q = 1e4 m^-2``) is then tracked with the closed-loop bandwidth ``(Q/r)^(1/2n) =
31.6 rad/s`` (the LQR poles of an ``n``-integrator chain lie on a Butterworth circle of that
radius). Because both sums of ``J`` have one term per step, the trade-off, hence the
trajectory, does not depend on ``dt`` (it converges to the continuous-time LQT as ``dt -> 0``):
the same ``r`` serves the 100 Hz demonstrations and the 1 kHz re-planning. For orientations
(rad) the same ``r`` gives a lower bandwidth for the usual, smaller precisions (``sigma = 0.05
rad``: 13 rad/s).

Units: ``r`` weighs squared controls against squared tracking errors, so its right value depends
on the unit of ``mu``. The Euclidean functions take ``scale``, the data's units per metre (1 for
metres, the default; 1000 for millimetres): the default ``r`` becomes ``default_r(order) /
scale^2``, which gives the same trajectory, in the data's units, as the problem in metres (the
precisions of data in mm are ``1e-6`` times those in m). An explicit ``r`` is used as given.
:func:`lqt_pose` mixes metres and radians under one ``r`` and has no ``scale``: give it metres.

Outputs for ``t = 0..T-1``: ``pos``, ``vel``, ``acc`` and ``control`` (``u_t``; zero at
``t = T-1``, where no later state is tracked). For ``order=2``, ``acc = control`` is the constant
acceleration over ``[t dt, (t+1) dt)``, exactly consistent with ``pos`` and ``vel``.

Poses (:func:`lqt_pose`), valid for large rotations
---------------------------------------------------
Poses ``x = [p, q]`` on R^3 x S^3 with world-frame tangent vectors (:mod:`lfd.manifolds`):
``Log_x(y) = (p_y - p_x, rotvec(q_y q_x^-1))``, ``Exp_x(v) = (p_x + v_lin, exp(v_ang) q_x)``. The
velocity and acceleration are world-frame twists (linear, angular). The cost is
``sum_t Log_{x_t}(mu_t)^T Q_t Log_{x_t}(mu_t) + r |u_t|^2`` (``Log_mu(x) = -Log_x(mu)`` exactly in
these coordinates, so ``Q_t`` is the precision of the Gaussian at ``mu_t``).

It is solved by iterating the Euclidean LQT around a nominal trajectory ``xbar`` (initially the
targets, starting at ``x0``; quaternion signs made continuous):

1. *Lift* the nominal into one Euclidean chart by accumulating its steps,
   ``Z_0 = (p_0, 0)``, ``Z_{t+1} = Z_t + Log_{xbar_t}(xbar_{t+1})`` (the angle is *unwrapped*:
   a rotation of 3 pi stays 3 pi), and each target into the tangent space of the nominal at its
   time, ``zhat_t = Z_t + Log_{xbar_t}(mu_t)``.
2. Solve the Euclidean LQT for the targets ``zhat`` from the state ``(Z_0, v0, a0)``: ``z``.
3. *Retract*: ``xbar_t <- Exp_{xbar_t}(z_t - Z_t)`` and lift again; stop when the new chart
   and lifted targets reproduce ``z`` and the previous targets to ``tol`` (the trajectory is then
   its own solution: another iteration would change it by ``O(tol)``).

Step 2 identifies the tangent spaces of consecutive nominal points (exact for translations and
for rotations about a fixed axis, first order in ``dt |omega|`` otherwise), and the error
``Log_{x}(mu)`` is linearised with a unit Jacobian (first order in the tracking error). The fixed
point is the trajectory whose own unwrapped chart ``Z`` is the Euclidean LQT solution for its own
lifted targets; the Riccati gains depend only on ``Q_t`` and are computed once, so an iteration
costs one :meth:`LQTGains.track`. For rotations about a fixed axis (and for pure translations)
the first solve is already the exact 1-D (3-D) Euclidean solution of the unwrapped angle
(positions) and the loop stops after it; in general convergence is linear, faster the smaller
``|omega|`` times the tracking time constant and the tracking errors (a warm start ``init``
from the previous plan saves most of the solves). Targets are assumed
to move by less than pi between consecutive steps and to stay within pi of the trajectory
(``Log`` takes the shorter way).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from lfd._qkernels import qexp as _qexp
from lfd._qkernels import qlog as _qlog
from lfd._qkernels import qmul as _qmul
from lfd.manifolds import QUAT_TOL, check_unit_quaternion, quat_canonical

__all__ = [
    "LQTResult",
    "LQTPoseResult",
    "LQTGains",
    "LQTConvergenceWarning",
    "lqt",
    "lqt_gains",
    "lqt_pose",
    "default_r",
    "integrator_chain",
    "SUPPORTED_ORDERS",
]

SUPPORTED_ORDERS = (2, 3)

# Fused multiply-add (and x/y -> x*(1/y)) in the Riccati and tracking kernels: faster, as
# accurate. No 'nnan'/'ninf'/'reassoc': the factorisation checks must see NaN, and the order of
# the sums stays the one written.
_KERNEL_FASTMATH = {"contract", "arcp", "nsz"}


class LQTConvergenceWarning(RuntimeWarning):
    """:func:`lqt_pose` stopped at ``max_iter`` before reaching ``tol``."""


class LQTResult(NamedTuple):
    """Euclidean LQT solution, arrays of shape (T, D)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    control: np.ndarray


class LQTPoseResult(NamedTuple):
    """Pose LQT solution: ``pose`` (T, 7) ``[x, y, z, qw, qx, qy, qz]``; ``vel``, ``acc``,
    ``control`` (T, 6) world-frame (linear, angular); the number of LQT solves (iterations) and
    whether the drift fell below ``tol`` (see :func:`lqt_pose`)."""

    pose: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    control: np.ndarray
    iterations: int
    converged: bool


# ---------------------------------------------------------------------------------------------
# Model
# ---------------------------------------------------------------------------------------------
def default_r(order: int, scale: float = 1.0) -> float:
    """Default control weight ``r = 10^(4 - 3 order) / scale^2``: bandwidth 31.6 rad/s at
    ``Q = 1e4 m^-2``; ``scale`` is the data's units per metre (1: metres; module docstring)."""
    _check_order(order)
    return 10.0 ** (4 - 3 * order) / _check_scale(scale) ** 2


def integrator_chain(order: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis ``(A1, B1)`` of the exact zero-order-hold discretisation of ``d^n y/dt^n = u``."""
    n = _check_order(order)
    dt = _check_dt(dt)
    A1 = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            A1[i, j] = dt ** (j - i) / math.factorial(j - i)
    B1 = np.array([dt ** (n - i) / math.factorial(n - i) for i in range(n)])
    return A1, B1


# ---------------------------------------------------------------------------------------------
# Compiled kernels. The *_impl functions are inlined into thin wrappers, some of which fix (n, D)
# as constants so that LLVM fully unrolls the small loops (much faster at D = 6).
# ---------------------------------------------------------------------------------------------
@numba.njit(inline="always")
def _riccati_impl(Qp, Qv, A1, B1, r, n, D):  # pragma: no cover - compiled
    """Backward Riccati recursion. Returns ``K (T, D, N)``, ``Sinv (T, D, D)`` and a status.

    The state is flattened as ``x[j D + b]`` (derivative ``j`` of axis ``b``), ``N = n D``.
    ``K_t`` is the feedback ``u_t = -K_t x_t + k_t`` and ``Sinv_t = S_t^-1 = (r I + B^T
    P_{t+1} B)^-1``. With ``S = L L^T`` and ``V = L^-1 B^T P`` (``D x N``): ``P B S^-1 B^T P =
    V^T V`` and ``K = L^-T V A``. Row ``T-1`` is unused. Status 0 = ok, else ``t + 1`` of a
    failed factorisation. Every inner loop runs over a contiguous row of length ``N`` or ``D``.
    """
    T = Qp.shape[0]
    N = n * D
    P = np.zeros((N, N))
    W = np.empty((N, N))
    PBt = np.empty((D, N))
    V = np.empty((D, N))
    VA = np.empty((D, N))
    L = np.zeros((D, D))
    Li = np.zeros((D, D))
    Ks = np.zeros((T, D, N))
    Ss = np.zeros((T, D, D))
    for a in range(D):
        for b in range(D):
            P[a, b] = Qp[T - 1, a, b]
            P[D + a, D + b] = Qv[T - 1, a, b]
    # (inner loops use 1-D row views: much faster code from numba than 2-D indexing)
    for t in range(T - 2, -1, -1):
        # PBt = (P B)^T = B^T P  (D x N), using P = P^T:  PBt[b, :] = sum_j B1[j] P[j D + b, :]
        for b in range(D):
            out = PBt[b]
            for col in range(N):
                out[col] = 0.0
            for j in range(n):
                f = B1[j]
                src = P[j * D + b]
                for col in range(N):
                    out[col] += f * src[col]
        # S = r I + B^T P B;  Cholesky S = L L^T, Li = L^-1
        for a in range(D):
            for b in range(a + 1):
                v = 0.0
                for i in range(n):
                    v += B1[i] * PBt[b, i * D + a]
                if a == b:
                    v += r
                for c in range(b):
                    v -= L[a, c] * L[b, c]
                if a == b:
                    if not v > 0.0:
                        return Ks, Ss, t + 1
                    L[a, a] = math.sqrt(v)
                    Li[a, a] = 1.0 / L[a, a]
                else:
                    L[a, b] = v * Li[b, b]
        for c in range(D):
            for a in range(c + 1, D):
                v = 0.0
                for e in range(c, a):
                    v -= L[a, e] * Li[e, c]
                Li[a, c] = v * Li[a, a]
        # Sinv = Li^T Li
        Si = Ss[t]
        for a in range(D):
            for b in range(a, D):
                v = 0.0
                for c in range(b, D):
                    v += Li[c, a] * Li[c, b]
                Si[a, b] = v
                Si[b, a] = v
        # V = Li B^T P  (D x N)
        for c in range(D):
            out = V[c]
            for col in range(N):
                out[col] = 0.0
            for e in range(c + 1):
                f = Li[c, e]
                src = PBt[e]
                for col in range(N):
                    out[col] += f * src[col]
        # VA = V A: column block j of VA = sum_{l <= j} A1[l, j] (column block l of V)
        for c in range(D):
            src = V[c]
            out = VA[c]
            for j in range(n):
                for b in range(D):
                    v = 0.0
                    for l in range(j + 1):
                        v += A1[l, j] * src[l * D + b]
                    out[j * D + b] = v
        # K = Li^T V A
        K = Ks[t]
        for a in range(D):
            out = K[a]
            for col in range(N):
                out[col] = 0.0
            for c in range(a, D):
                f = Li[c, a]
                src = VA[c]
                for col in range(N):
                    out[col] += f * src[col]
        # Z = P - V^T V, in place in P (upper triangle, then mirrored)
        for c in range(D):
            vc = V[c]
            for row in range(N):
                f = vc[row]
                out = P[row]
                for col in range(row, N):
                    out[col] -= f * vc[col]
        for row in range(1, N):
            out = P[row]
            for col in range(row):
                out[col] = P[col, row]
        # W = Z A  (column blocks), then P = A^T W + Q  (row blocks)
        for row in range(N):
            src = P[row]
            out = W[row]
            for j in range(n):
                for b in range(D):
                    v = 0.0
                    for l in range(j + 1):
                        v += A1[l, j] * src[l * D + b]
                    out[j * D + b] = v
        for i in range(n):
            for a in range(D):
                out = P[i * D + a]
                for col in range(N):
                    out[col] = 0.0
                for k in range(i + 1):
                    f = A1[k, i]
                    src = W[k * D + a]
                    for col in range(N):
                        out[col] += f * src[col]
        for a in range(D):
            for b in range(D):
                P[a, b] += Qp[t, a, b]
                P[D + a, D + b] += Qv[t, a, b]
    return Ks, Ss, 0


@numba.njit(inline="always")
def _track_impl(Ks, Ss, Qp, mu, A1, B1, x0, n, D):  # pragma: no cover - compiled
    """Target recursion and forward roll-out: ``X (T, N)`` (flattened state), ``U (T, D)``.

    ``k_t = S_t^-1 B^T p_{t+1}``, ``p_t = Q_t mu_t + A^T p_{t+1} - K_t^T B^T p_{t+1}`` (the
    target state is ``[mu_t, 0, ..]``), then ``u_t = k_t - K_t x_t``, ``x_{t+1} = A x_t + B u_t``.
    """
    T = Qp.shape[0]
    N = n * D
    p = np.zeros(N)
    pn = np.empty(N)
    Bp = np.empty(D)
    kf = np.zeros((T, D))
    for a in range(D):
        v = 0.0
        for b in range(D):
            v += Qp[T - 1, a, b] * mu[T - 1, b]
        p[a] = v
    for t in range(T - 2, -1, -1):
        K = Ks[t]
        Si = Ss[t]
        for a in range(D):
            v = 0.0
            for i in range(n):
                v += B1[i] * p[i * D + a]
            Bp[a] = v
        for a in range(D):
            v = 0.0
            for b in range(D):
                v += Si[a, b] * Bp[b]
            kf[t, a] = v
        # pn = A^T p - K^T Bp
        for i in range(n):
            for b in range(D):
                v = 0.0
                for k in range(i + 1):
                    v += A1[k, i] * p[k * D + b]
                pn[i * D + b] = v
        for a in range(D):
            f = Bp[a]
            for col in range(N):
                pn[col] -= f * K[a, col]
        for a in range(D):
            v = 0.0
            for b in range(D):
                v += Qp[t, a, b] * mu[t, b]
            pn[a] += v
        for col in range(N):
            p[col] = pn[col]
    X = np.empty((T, N))
    U = np.zeros((T, D))
    for col in range(N):
        X[0, col] = x0[col]
    for t in range(T - 1):
        K = Ks[t]
        for a in range(D):
            v = kf[t, a]
            for col in range(N):
                v -= K[a, col] * X[t, col]
            U[t, a] = v
        for i in range(n):
            for a in range(D):
                v = B1[i] * U[t, a]
                for j in range(i, n):
                    v += A1[i, j] * X[t, j * D + a]
                X[t + 1, i * D + a] = v
    return X, U


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _riccati_any(Qp, Qv, A1, B1, r):  # pragma: no cover - compiled
    return _riccati_impl(Qp, Qv, A1, B1, r, A1.shape[0], Qp.shape[1])


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _track_any(Ks, Ss, Qp, mu, A1, B1, x0):  # pragma: no cover - compiled
    return _track_impl(Ks, Ss, Qp, mu, A1, B1, x0, A1.shape[0], Qp.shape[1])


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _riccati_2_6(Qp, Qv, A1, B1, r):  # pragma: no cover - compiled
    return _riccati_impl(Qp, Qv, A1, B1, r, 2, 6)


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _track_2_6(Ks, Ss, Qp, mu, A1, B1, x0):  # pragma: no cover - compiled
    return _track_impl(Ks, Ss, Qp, mu, A1, B1, x0, 2, 6)


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _riccati_3_6(Qp, Qv, A1, B1, r):  # pragma: no cover - compiled
    return _riccati_impl(Qp, Qv, A1, B1, r, 3, 6)


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _track_3_6(Ks, Ss, Qp, mu, A1, B1, x0):  # pragma: no cover - compiled
    return _track_impl(Ks, Ss, Qp, mu, A1, B1, x0, 3, 6)


@numba.njit(cache=True, nogil=True, fastmath=_KERNEL_FASTMATH)
def _riccati_diag(Qp, Qv, A1, B1, r):  # pragma: no cover - compiled
    """The recursion of :func:`_riccati_impl` when every precision is diagonal: ``D``
    independent one-axis problems (``n x n`` each, the axis loop innermost), returned in the
    same ``K (T, D, N)``, ``Sinv (T, D, D)`` layout (block-diagonal)."""
    T, D, _ = Qp.shape
    n = A1.shape[0]
    N = n * D
    P = np.zeros((n, n, D))
    Z = np.empty((n, n, D))
    PB = np.empty((n, D))
    Si = np.empty(D)
    Ks = np.zeros((T, D, N))
    Ss = np.zeros((T, D, D))
    for a in range(D):
        P[0, 0, a] = Qp[T - 1, a, a]
        P[1, 1, a] = Qv[T - 1, a, a]
    for t in range(T - 2, -1, -1):
        for i in range(n):
            for a in range(D):
                PB[i, a] = 0.0
            for j in range(n):
                f = B1[j]
                for a in range(D):
                    PB[i, a] += f * P[i, j, a]
        for a in range(D):
            v = r
            for i in range(n):
                v += B1[i] * PB[i, a]
            if not v > 0.0:
                return Ks, Ss, t + 1
            Si[a] = 1.0 / v
            Ss[t, a, a] = Si[a]
        # K_j = S^-1 sum_{l <= j} A1[l, j] (B^T P)_l ;  Z = P - PB PB^T S^-1
        for j in range(n):
            for a in range(D):
                v = 0.0
                for l in range(j + 1):
                    v += A1[l, j] * PB[l, a]
                Ks[t, a, j * D + a] = v * Si[a]
        for i in range(n):
            for j in range(n):
                for a in range(D):
                    Z[i, j, a] = P[i, j, a] - PB[i, a] * PB[j, a] * Si[a]
        for i in range(n):
            for j in range(n):
                for a in range(D):
                    P[i, j, a] = 0.0
                for k in range(i + 1):
                    for l in range(j + 1):
                        f = A1[k, i] * A1[l, j]
                        for a in range(D):
                            P[i, j, a] += f * Z[k, l, a]
        for a in range(D):
            P[0, 0, a] += Qp[t, a, a]
            P[1, 1, a] += Qv[t, a, a]
    return Ks, Ss, 0


_KERNELS = {
    (2, 6): (_riccati_2_6, _track_2_6),
    (3, 6): (_riccati_3_6, _track_3_6),
}


def _kernels(n, D):
    return _KERNELS.get((n, D), (_riccati_any, _track_any))


@numba.njit(cache=True)
def _scan_prec(Q, rtol, coupled):  # pragma: no cover - compiled
    """Validate precisions ``Q (T, D, D)`` in one pass; OR their non-zero pattern into ``coupled``.

    Returns ``(t, code)`` of the first bad matrix: code 1 non-finite, 2 not symmetric (beyond
    ``rtol`` times its largest entry), 3 not PSD (Cholesky of ``Q_t + eps I`` fails, ``eps = rtol
    * max(1, max_a Q_aa)``); ``(-1, 0)`` if all are fine. A matrix equal to its predecessor (the
    usual case: one precision per segment of ``s*``) is not factorised again.
    """
    T, D, _ = Q.shape
    L = np.zeros((D, D))
    for t in range(T):
        if t > 0:
            same = True
            for a in range(D):
                for b in range(D):
                    if Q[t, a, b] != Q[t - 1, a, b]:
                        same = False
            if same:
                continue
        scale = 0.0
        for a in range(D):
            for b in range(D):
                v = Q[t, a, b]
                if not math.isfinite(v):
                    return t, 1
                if v != 0.0:
                    coupled[a, b] = True
                scale = max(scale, abs(v))
        for a in range(D):
            for b in range(a):
                if abs(Q[t, a, b] - Q[t, b, a]) > rtol * scale:
                    return t, 2
        eps = rtol * max(1.0, scale)
        for a in range(D):
            for b in range(a + 1):
                v = Q[t, a, b]
                if a == b:
                    v += eps
                for c in range(b):
                    v -= L[a, c] * L[b, c]
                if a == b:
                    if not v > 0.0:
                        return t, 3
                    L[a, a] = math.sqrt(v)
                else:
                    L[a, b] = v / L[b, b]
    return -1, 0


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------
def _check_order(order):
    if isinstance(order, bool) or order not in SUPPORTED_ORDERS:
        raise ValueError(
            f"order must be one of {SUPPORTED_ORDERS} (2: control = acceleration, 3: jerk), "
            f"got {order!r}"
        )
    return int(order)


def _check_dt(dt):
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}") from None
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    return dt


def _check_scale(scale):
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise ValueError(
            f"scale must be a positive number (data units per metre), got {scale!r}"
        ) from None
    if not (scale > 0.0 and math.isfinite(scale)):
        raise ValueError(f"scale must be positive and finite (data units per metre), got {scale!r}")
    return scale


def _check_r(r, order, scale=1.0):
    if r is None:
        return default_r(order, scale)
    try:
        r = float(r)
    except (TypeError, ValueError):
        raise ValueError(f"r must be a positive number, got {r!r}") from None
    if not (r > 0.0 and math.isfinite(r)):
        raise ValueError(f"r (control weight) must be positive and finite, got {r!r}")
    return r


def _finite(name, x, shape=None):
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a float array ({exc})") from None
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name}: NaN or infinite value at index {idx}")
    return a


def _precisions(covariances, precisions, where):
    """The precisions from exactly one of ``covariances`` (inverted) and ``precisions``."""
    if (covariances is None) == (precisions is None):
        both = "both" if covariances is not None else "neither"
        raise ValueError(
            f"{where}: give exactly one of covariances= (Sigma_t) and precisions= (Q_t = "
            f"Sigma_t^-1), got {both}"
        )
    if precisions is not None:
        return precisions
    C = _finite("covariances", covariances)
    if C.ndim != 3 or C.shape[1] != C.shape[2]:
        raise ValueError(f"covariances: expected shape (T, D, D), got {C.shape}")
    try:
        return np.linalg.inv(C)
    except np.linalg.LinAlgError:
        bad = next(t for t in range(len(C)) if np.linalg.matrix_rank(C[t]) < C.shape[1])
        raise ValueError(f"covariances[{bad}] is singular (not invertible)") from None


def _check_prec(name, prec, T, D, coupled):
    """Validated ``(T, D, D)`` float array of PSD matrices; ORs their pattern into ``coupled``."""
    try:
        Q = np.ascontiguousarray(prec, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a float array ({exc})") from None
    if Q.shape != (T, D, D):
        raise ValueError(
            f"{name}: expected shape ({T}, {D}, {D}) (one matrix per step), got {Q.shape}"
        )
    t, code = _scan_prec(Q, 1e-9, coupled)
    if code == 1:
        raise ValueError(f"{name}[{t}] has a NaN or infinite entry")
    if code == 2:
        raise ValueError(f"{name}[{t}] is not symmetric")
    if code == 3:
        ev = np.linalg.eigvalsh(0.5 * (Q[t] + Q[t].T)).min()
        raise ValueError(
            f"{name}[{t}] is not positive semi-definite (smallest eigenvalue {ev:.3g})"
        )
    return Q


# ---------------------------------------------------------------------------------------------
# Euclidean LQT
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LQTGains:
    """Riccati gains of an LQT problem (they depend on the precisions, ``dt``, ``order``, ``r``).

    Build with :func:`lqt_gains`; :meth:`track` solves for means and an initial state. ``K``
    (T, D, N), ``N = n D``, is the feedback ``u_t = -K_t x_t + k_t`` on the flattened state
    (``K[t, a, j D + b]``: gain of ``u_t[a]`` on derivative ``j`` of axis ``b``), ``Sinv``
    (T, D, D) ``= (r I + B^T P_{t+1} B)^-1``, and ``Qp`` the position precisions used by the
    target recursion. Row ``T-1`` of ``K`` and ``Sinv`` is unused. ``diagonal`` tells whether
    the per-axis kernel was used.
    """

    order: int
    dt: float
    r: float
    T: int
    D: int
    A1: np.ndarray
    B1: np.ndarray
    K: np.ndarray
    Sinv: np.ndarray
    Qp: np.ndarray
    diagonal: bool

    def tail(self, start: int) -> LQTGains:
        """Gains of the same problem restricted to steps ``start..T-1`` (exact: the backward
        recursion from ``T-1`` to ``start`` does not see the earlier precisions)."""
        if isinstance(start, bool) or not isinstance(start, (int, np.integer)):
            raise ValueError(f"start must be an integer, got {start!r}")
        if not 0 <= start < self.T:
            raise ValueError(f"start must be in 0..{self.T - 1}, got {start}")
        s = int(start)
        return LQTGains(
            self.order,
            self.dt,
            self.r,
            self.T - s,
            self.D,
            self.A1,
            self.B1,
            self.K[s:],
            self.Sinv[s:],
            self.Qp[s:],
            self.diagonal,
        )

    def track(self, mu, *, x0=None, v0=None, a0=None) -> LQTResult:
        """Optimal trajectory for the means ``mu`` (T, D) from ``x0``, ``v0`` (``a0``)."""
        mu = _finite("mu", mu)
        if mu.shape != (self.T, self.D):
            raise ValueError(f"mu: expected shape ({self.T}, {self.D}), got {mu.shape}")
        X0 = self._initial_state(mu, x0, v0, a0)
        return self._track_state(mu, X0)

    def _initial_state(self, mu, x0, v0, a0):
        n, D = self.order, self.D
        X0 = np.zeros((n, D))
        X0[0] = mu[0] if x0 is None else _finite("x0", x0, (D,))
        if v0 is not None:
            X0[1] = _finite("v0", v0, (D,))
        if a0 is not None:
            if n < 3:
                raise ValueError("a0 (initial acceleration) is a state only for order=3")
            X0[2] = _finite("a0", a0, (D,))
        return X0

    def _track_state(self, mu, X0) -> LQTResult:
        """Solve for means ``mu`` (T, D) from the initial state ``X0`` (n, D)."""
        n, T, D = self.order, self.T, self.D
        track = _kernels(n, D)[1]
        Xf, U = track(
            self.K, self.Sinv, self.Qp, np.ascontiguousarray(mu), self.A1, self.B1, X0.ravel()
        )
        X = Xf.reshape(T, n, D)
        acc = U if n == 2 else X[:, 2]
        return LQTResult(X[:, 0], X[:, 1], acc, U)


def lqt_gains(
    precisions=None,
    dt: float | None = None,
    *,
    covariances=None,
    order: int = 2,
    r: float | None = None,
    scale: float = 1.0,
    vel_prec=None,
) -> LQTGains:
    """Riccati gains for the precisions ``Q_t`` (T, D, D), given as ``precisions`` or as
    ``covariances`` (exactly one; see :func:`lqt`, whose other parameters these are)."""
    if dt is None:
        raise ValueError("lqt_gains: dt (the step in seconds) is required")
    n = _check_order(order)
    dt = _check_dt(dt)
    r = _check_r(r, n, scale)
    P = np.asarray(_precisions(covariances, precisions, "lqt_gains"))
    if P.ndim != 3 or P.shape[1] != P.shape[2] or P.shape[0] < 1 or P.shape[1] < 1:
        raise ValueError(f"precisions: expected shape (T, D, D) with T, D >= 1, got {P.shape}")
    T, D = P.shape[0], P.shape[1]
    coupled = np.zeros((D, D), dtype=np.bool_)
    Qp = _check_prec("precisions", P, T, D, coupled)
    if vel_prec is None:
        Qv = np.zeros((T, D, D))
    else:
        Qv = _check_prec("vel_prec", vel_prec, T, D, coupled)
    A1, B1 = integrator_chain(n, dt)
    diagonal = not (coupled & ~np.eye(D, dtype=bool)).any()
    riccati = _riccati_diag if diagonal else _kernels(n, D)[0]
    K, Si, status = riccati(Qp, Qv, A1, B1, r)
    if status:
        raise ValueError(
            f"Riccati recursion failed at step {status - 1} (S = r I + B^T P B not positive "
            f"definite): r = {r:g} is too small for the scale of the precisions"
        )
    return LQTGains(n, dt, r, T, D, A1, B1, K, Si, Qp, diagonal)


def lqt(
    mu,
    precisions=None,
    dt: float | None = None,
    *,
    covariances=None,
    order: int = 2,
    r: float | None = None,
    scale: float = 1.0,
    x0=None,
    v0=None,
    a0=None,
    vel_prec=None,
) -> LQTResult:
    """Track the Gaussians ``N(mu_t, Sigma_t)`` with a chain of ``order`` integrators.

    ``lqt(mu, dt=dt, covariances=Sigma)`` or ``lqt(mu, Q, dt)`` (``Q = Sigma^-1``).

    Parameters
    ----------
    mu : (T, D) target means.
    precisions : (T, D, D) symmetric positive semi-definite precisions ``Q_t`` of the
        positions (the weights of the cost); or give
    covariances : (T, D, D) covariances ``Sigma_t`` instead (inverted here); exactly one of
        the two.
    dt : step in seconds (> 0), required.
    order : 2 (state ``[y, y']``, control ``y''``) or 3 (state ``[y, y', y'']``, control jerk).
    r : control weight, ``R = r I``; default :func:`default_r` ``(order, scale)``.
    scale : units of ``mu`` per metre (1: metres, 1000: millimetres); it only sets the default
        ``r`` so that the trajectory does not depend on the unit (module docstring).
    x0, v0, a0 : (D,) initial position (default ``mu[0]``), velocity (default 0), acceleration
        (order 3 only; default 0).
    vel_prec : optional (T, D, D) PSD weight ``W_t`` of ``y_t'^T W_t y_t'`` (velocity towards 0).

    Returns
    -------
    :class:`LQTResult` with ``pos``, ``vel``, ``acc``, ``control`` of shape (T, D).
    """
    mu_arr = _finite("mu", mu)
    if mu_arr.ndim != 2 or mu_arr.shape[0] < 1 or mu_arr.shape[1] < 1:
        raise ValueError(f"mu: expected shape (T, D) with T, D >= 1, got {mu_arr.shape}")
    if dt is None:
        raise ValueError("lqt: dt (the step in seconds) is required")
    T, D = mu_arr.shape
    name = "precisions" if covariances is None else "covariances"
    given = precisions if covariances is None else covariances
    if given is not None and np.shape(given) != (T, D, D):
        raise ValueError(
            f"{name}: expected shape ({T}, {D}, {D}) to match mu, got {np.shape(given)}"
        )
    P = np.asarray(_precisions(covariances, precisions, "lqt"), dtype=float)
    gains = lqt_gains(P, dt, order=order, r=r, scale=scale, vel_prec=vel_prec)
    return gains.track(mu_arr, x0=x0, v0=v0, a0=a0)


# ---------------------------------------------------------------------------------------------
# Poses on R^3 x S^3
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _pose_log(x, y):  # pragma: no cover - compiled
    """Batched ``Log_x(y)`` of R^3 x S^3, (T, 7) x (T, 7) -> (T, 6) (tested vs lfd.manifolds)."""
    T = x.shape[0]
    out = np.empty((T, 6))
    for t in range(T):
        for a in range(3):
            out[t, a] = y[t, a] - x[t, a]
        q = _qmul(y[t, 3], y[t, 4], y[t, 5], y[t, 6], x[t, 3], -x[t, 4], -x[t, 5], -x[t, 6])
        out[t, 3], out[t, 4], out[t, 5] = _qlog(q[0], q[1], q[2], q[3])
    return out


@numba.njit(cache=True)
def _pose_exp(x, v):  # pragma: no cover - compiled
    """Batched ``Exp_x(v)`` of R^3 x S^3 (renormalised quaternion)."""
    T = x.shape[0]
    out = np.empty((T, 7))
    for t in range(T):
        for a in range(3):
            out[t, a] = x[t, a] + v[t, a]
        e = _qexp(v[t, 3], v[t, 4], v[t, 5])
        q = _qmul(e[0], e[1], e[2], e[3], x[t, 3], x[t, 4], x[t, 5], x[t, 6])
        nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for a in range(4):
            out[t, 3 + a] = q[a] / nq
    return out


@numba.njit(cache=True)
def _lift(xbar, mu):  # pragma: no cover - compiled
    """Step 1: unwrapped chart ``Z`` of the nominal and lifted targets ``zhat``."""
    T = xbar.shape[0]
    Z = np.empty((T, 6))
    zhat = np.empty((T, 6))
    for a in range(3):
        Z[0, a] = xbar[0, a]
        Z[0, 3 + a] = 0.0
    for t in range(1, T):
        for a in range(3):
            Z[t, a] = xbar[t, a]
        q = _qmul(
            xbar[t, 3],
            xbar[t, 4],
            xbar[t, 5],
            xbar[t, 6],
            xbar[t - 1, 3],
            -xbar[t - 1, 4],
            -xbar[t - 1, 5],
            -xbar[t - 1, 6],
        )
        w = _qlog(q[0], q[1], q[2], q[3])
        Z[t, 3] = Z[t - 1, 3] + w[0]
        Z[t, 4] = Z[t - 1, 4] + w[1]
        Z[t, 5] = Z[t - 1, 5] + w[2]
    for t in range(T):
        for a in range(3):
            zhat[t, a] = mu[t, a]
        q = _qmul(
            mu[t, 3],
            mu[t, 4],
            mu[t, 5],
            mu[t, 6],
            xbar[t, 3],
            -xbar[t, 4],
            -xbar[t, 5],
            -xbar[t, 6],
        )
        w = _qlog(q[0], q[1], q[2], q[3])
        zhat[t, 3] = Z[t, 3] + w[0]
        zhat[t, 4] = Z[t, 4] + w[1]
        zhat[t, 5] = Z[t, 5] + w[2]
    return Z, zhat


@numba.njit(cache=True)
def _retract_lift(xbar, z, Z, zhat, mu):  # pragma: no cover - compiled
    """Step 3 then step 1: ``xbar <- Exp_xbar(z - Z)`` in place, then re-lift it (``Z``, ``zhat``
    overwritten). Returns ``(max |z - Z_old|, drift)`` with ``drift = max(|Z_new - z|, |zhat_new -
    zhat_old|)``: how far the retracted trajectory is from being its own LQT solution."""
    T = xbar.shape[0]
    corr = 0.0
    for t in range(T):
        for a in range(3):
            e = z[t, a] - Z[t, a]
            corr = max(corr, abs(e))
            xbar[t, a] += e
        ex = z[t, 3] - Z[t, 3]
        ey = z[t, 4] - Z[t, 4]
        ez = z[t, 5] - Z[t, 5]
        corr = max(corr, abs(ex), abs(ey), abs(ez))
        e = _qexp(ex, ey, ez)
        q = _qmul(e[0], e[1], e[2], e[3], xbar[t, 3], xbar[t, 4], xbar[t, 5], xbar[t, 6])
        nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for a in range(4):
            xbar[t, 3 + a] = q[a] / nq
    Zn, zn = _lift(xbar, mu)
    drift = 0.0
    for t in range(T):
        for a in range(6):
            drift = max(drift, abs(Zn[t, a] - z[t, a]), abs(zn[t, a] - zhat[t, a]))
            Z[t, a] = Zn[t, a]
            zhat[t, a] = zn[t, a]
    return corr, drift


@numba.njit(cache=True)
def _continuous_signs(q, ref):  # pragma: no cover - compiled
    """Copy of quaternions ``q`` (T, 4) with signs flipped so that consecutive ones (and the
    first one with ``ref``) have a non-negative dot product."""
    T = q.shape[0]
    out = np.empty((T, 4))
    prev0, prev1, prev2, prev3 = ref[0], ref[1], ref[2], ref[3]
    for t in range(T):
        d = prev0 * q[t, 0] + prev1 * q[t, 1] + prev2 * q[t, 2] + prev3 * q[t, 3]
        s = -1.0 if d < 0.0 else 1.0
        for a in range(4):
            out[t, a] = s * q[t, a]
        prev0, prev1, prev2, prev3 = out[t, 0], out[t, 1], out[t, 2], out[t, 3]
    return out


@numba.njit(cache=True)
def _normalised_poses(x, tol):  # pragma: no cover - compiled
    """Copy of poses ``x (T, 7)`` with unit quaternions; index of the first row that is not
    finite or whose ``| |q| - 1 | > tol`` (-1 if none)."""
    T = x.shape[0]
    out = np.empty((T, 7))
    for t in range(T):
        for a in range(7):
            if not math.isfinite(x[t, a]):
                return out, t
            out[t, a] = x[t, a]
        nq = math.sqrt(x[t, 3] ** 2 + x[t, 4] ** 2 + x[t, 5] ** 2 + x[t, 6] ** 2)
        if abs(nq - 1.0) > tol:
            return out, t
        for a in range(3, 7):
            out[t, a] /= nq
    return out, -1


def _check_poses(name, x, T=None, *, one=False):
    """Validated, normalised copy of poses: shape (7,) if ``one``, else (T, 7) (any T >= 1 if
    ``T`` is None). Errors name the problem like :func:`lfd.manifolds.check_unit_quaternion`."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a float array ({exc})") from None
    if one:
        ok, want = a.shape == (7,), "(7,)"
    else:
        ok = a.ndim == 2 and a.shape[1] == 7 and a.shape[0] >= 1 and (T is None or a.shape[0] == T)
        want = f"({'T' if T is None else T}, 7)"
    if not ok:
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    a2 = np.ascontiguousarray(a.reshape(-1, 7))
    out, bad = _normalised_poses(a2, QUAT_TOL)
    if bad >= 0:
        if not np.isfinite(a2[bad]).all():
            raise ValueError(f"{name}: NaN or infinite value at index {bad}")
        check_unit_quaternion(a2[:, 3:], f"{name} (quaternion part, (w, x, y, z))", QUAT_TOL)
    return out[0] if one else out


def lqt_pose(
    mu_pose,
    precisions=None,
    dt: float | None = None,
    *,
    covariances=None,
    order: int = 2,
    r: float | None = None,
    x0=None,
    v0=None,
    a0=None,
    vel_prec=None,
    gains: LQTGains | None = None,
    init=None,
    tol: float = 1e-8,
    max_iter: int = 50,
) -> LQTPoseResult:
    """LQT of a sequence of Gaussians on R^3 x S^3, valid for large rotations (module docstring).

    Parameters
    ----------
    mu_pose : (T, 7) target poses ``[x, y, z, qw, qx, qy, qz]`` (unit quaternions; the sign of
        each is irrelevant).
    precisions : (T, 6, 6) PSD precisions in the world-frame tangent space (linear, angular);
    covariances : (T, 6, 6) covariances instead (inverted here). Exactly one of the two, or
        neither when ``gains`` is given.
    dt, order, r, vel_prec : as in :func:`lqt` (``vel_prec`` weights the world twist); ``dt``
        is required. Positions in metres, rotations in radians (one ``r`` for both: no
        ``scale``, module docstring).
    x0 : (7,) initial pose (default ``mu_pose[0]`` with ``qw >= 0``); v0 : (6,) initial world
        twist (default 0); a0 : (6,) initial world acceleration (order 3 only).
    gains : precomputed :func:`lqt_gains` for ``prec`` (``D = 6``), to skip the Riccati pass;
        ``dt`` and ``order`` must then match it (``r`` and ``vel_prec`` are the gains' own).
    init : (T, 7) initial nominal trajectory (default: the targets), e.g. the previous plan.
    tol : convergence threshold (m and rad) on the *drift*: after retracting, the re-lifted chart
        and targets differ from the last LQT solution and targets by less than ``tol``, i.e. the
        trajectory reproduces itself and a further iteration would change it by ``O(tol)``.
    max_iter : iteration limit (number of LQT solves); reaching it issues an
        :class:`LQTConvergenceWarning`.

    Returns
    -------
    :class:`LQTPoseResult`; ``pose`` quaternions are sign-continuous, starting at ``x0``'s sign.
    """
    mu_arr = _check_poses("mu_pose", mu_pose)  # a normalised copy
    T = mu_arr.shape[0]
    if not (isinstance(tol, (int, float)) and tol > 0 and math.isfinite(tol)):
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if dt is None:
        raise ValueError("lqt_pose: dt (the step in seconds) is required")
    if gains is None:
        if precisions is None and covariances is None:
            raise ValueError("lqt_pose: give covariances= or precisions= (or precomputed gains=)")
        name = "precisions" if covariances is None else "covariances"
        given = precisions if covariances is None else covariances
        if np.shape(given) != (T, 6, 6):
            raise ValueError(
                f"{name}: expected shape ({T}, 6, 6) to match mu_pose, got {np.shape(given)}"
            )
        P = np.asarray(_precisions(covariances, precisions, "lqt_pose"), dtype=float)
        gains = lqt_gains(P, dt, order=order, r=r, vel_prec=vel_prec)
    else:
        if not isinstance(gains, LQTGains):
            raise ValueError(f"gains must be an LQTGains from lqt_gains, got {type(gains)}")
        if gains.T != T or gains.D != 6:
            raise ValueError(
                f"gains are for T = {gains.T}, D = {gains.D}; mu_pose needs T = {T}, D = 6"
            )
        if precisions is not None or covariances is not None or vel_prec is not None or (
            r is not None
        ):
            raise ValueError(
                "lqt_pose: give either precisions/covariances (with r, vel_prec) or gains, not both"
            )
        if _check_dt(dt) != gains.dt or _check_order(order) != gains.order:
            raise ValueError(
                f"gains were computed for dt = {gains.dt:g}, order = {gains.order}; got dt = "
                f"{dt!r}, order = {order!r}"
            )

    if x0 is None:
        x0_arr = mu_arr[0].copy()
        x0_arr[3:] = quat_canonical(x0_arr[3:])
    else:
        x0_arr = _check_poses("x0", x0, one=True)
    xbar = mu_arr.copy() if init is None else _check_poses("init", init, T)
    xbar[0] = x0_arr
    xbar[:, 3:] = _continuous_signs(np.ascontiguousarray(xbar[:, 3:]), x0_arr[3:])

    X0 = np.zeros((gains.order, 6))
    X0[0, :3] = x0_arr[:3]  # the chart Z starts at (p_0, 0): z_0 = Z_0 always
    if v0 is not None:
        X0[1] = _finite("v0", v0, (6,))
    if a0 is not None:
        if gains.order < 3:
            raise ValueError("a0 (initial acceleration) is a state only for order=3")
        X0[2] = _finite("a0", a0, (6,))

    converged = False
    it = 0
    Z, zhat = _lift(xbar, mu_arr)
    while it < max_iter:
        it += 1
        res = gains._track_state(zhat, X0)  # step 2
        corr, drift = _retract_lift(xbar, np.ascontiguousarray(res.pos), Z, zhat, mu_arr)
        if not (math.isfinite(corr) and math.isfinite(drift)):
            raise ValueError("lqt_pose diverged (non-finite correction)")
        if drift < tol:
            converged = True
            break
    if not converged:
        warnings.warn(
            f"lqt_pose: no convergence after {max_iter} iterations (last drift {drift:.3g} >= "
            f"tol = {tol:g}); the rotation tracking errors are probably large",
            LQTConvergenceWarning,
            stacklevel=2,
        )
    return LQTPoseResult(xbar, res.vel, res.acc, res.control, it, converged)
