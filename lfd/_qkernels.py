"""Scalar quaternion kernels shared by the compiled code (numba, inlined at every call site).

One definition of the unit-quaternion product, logarithm and exponential (``w, x, y, z``
order, world-frame rotation vectors) for the compiled product of Gaussians
(:mod:`lfd.gaussians`), the pose LQT (:mod:`lfd.lqt`) and the 1 kHz execution loop
(:mod:`lfd.execution`). They follow :func:`lfd.manifolds.quat_mul`, :func:`~lfd.manifolds.quat_log`
(the shorter of ``q`` / ``-q``) and :func:`~lfd.manifolds.quat_exp`, which the tests compare them
with. Scalars in, tuples out: no allocation inside the loops. Also the compiled Shepperd
conversion of a rotation matrix to a quaternion (:func:`mat2quat`, writing into a given array)
of the 1 kHz impedance controller and the simulated robot's pose readout, and the one damping
rule of every controller (:func:`modal_damping`: modal critical damping w.r.t. the task inertia),
which the impedance controller (:mod:`lfd.sim.impedance`) commands and the executor
(:mod:`lfd.execution`) models; it lives here, in the core, so that both use one definition without
an upward import.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["qmul", "qlog", "qexp", "pose_log", "pose_exp", "mat2quat", "modal_damping"]


@numba.njit(inline="always")
def qmul(a0, a1, a2, a3, b0, b1, b2, b3):  # pragma: no cover - compiled
    """Hamilton product ``a * b``."""
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@numba.njit(inline="always")
def qlog(w, x, y, z, small=1e-6):  # pragma: no cover - compiled
    """Rotation vector of a unit quaternion, shorter of q/-q (as lfd.manifolds.quat_log).

    Below ``|v| = small`` the factor ``2 atan2(|v|, w) / |v|`` is its series
    ``(2 / w)(1 - |v|^2 / 3 w^2)``; both are exact to double precision there, so ``small`` only
    decides which rounding a caller gets (the plant and the executor keep the cut-offs their
    stored results were computed with: below ``1e-9`` the series is exactly ``2 / w``).
    """
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < small:
        ww = max(w, 1e-300)
        k = 2.0 / ww * (1.0 - s * s / (3.0 * ww * ww))
    else:
        k = 2.0 * math.atan2(s, w) / s
    return k * x, k * y, k * z


@numba.njit(inline="always")
def qexp(x, y, z):  # pragma: no cover - compiled
    """Unit quaternion of a rotation vector (as lfd.manifolds.quat_exp)."""
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-4:
        k = 0.5 - th * th / 48.0
    else:
        k = math.sin(0.5 * th) / th
    return math.cos(0.5 * th), k * x, k * y, k * z


@numba.njit(inline="always")
def pose_log(x, y, out):  # pragma: no cover - compiled
    """``out[:6] = Log_x(y)`` on R^3 x S^3 (as lfd.manifolds.R3S3.log: ``y - x`` and the
    rotation vector of ``q_y q_x^-1``) for 7-vectors ``x``, ``y``."""
    out[0] = y[0] - x[0]
    out[1] = y[1] - x[1]
    out[2] = y[2] - x[2]
    q = qmul(y[3], y[4], y[5], y[6], x[3], -x[4], -x[5], -x[6])
    r = qlog(q[0], q[1], q[2], q[3])
    out[3] = r[0]
    out[4] = r[1]
    out[5] = r[2]


@numba.njit(inline="always")
def pose_exp(x, v, out):  # pragma: no cover - compiled
    """``out[:7] = Exp_x(v)`` on R^3 x S^3 (as lfd.manifolds.R3S3.exp: ``x + v`` and
    ``exp(v_rot) q_x``, not renormalised)."""
    out[0] = x[0] + v[0]
    out[1] = x[1] + v[1]
    out[2] = x[2] + v[2]
    e = qexp(v[3], v[4], v[5])
    q = qmul(e[0], e[1], e[2], e[3], x[3], x[4], x[5], x[6])
    out[3] = q[0]
    out[4] = q[1]
    out[5] = q[2]
    out[6] = q[3]


@numba.njit(cache=True)
def mat2quat(R, out):  # pragma: no cover - compiled
    """Rotation (top-left 3x3 of ``R``) -> unit quaternion (w, x, y, z) in ``out`` (4),
    Shepperd's method: the largest of the trace and the diagonal picks the branch, so the
    square root is of a number >= 1. Not canonicalised (``w`` may be negative, unlike
    :func:`lfd.manifolds.matrix_to_quat`, whose branch choice also differs at ties)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        out[0] = 0.25 * s
        out[1] = (R[2, 1] - R[1, 2]) / s
        out[2] = (R[0, 2] - R[2, 0]) / s
        out[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        out[0] = (R[2, 1] - R[1, 2]) / s
        out[1] = 0.25 * s
        out[2] = (R[0, 1] + R[1, 0]) / s
        out[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        out[0] = (R[0, 2] - R[2, 0]) / s
        out[1] = (R[0, 1] + R[1, 0]) / s
        out[2] = 0.25 * s
        out[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        out[0] = (R[1, 0] - R[0, 1]) / s
        out[1] = (R[0, 2] + R[2, 0]) / s
        out[2] = (R[1, 2] + R[2, 1]) / s
        out[3] = 0.25 * s
    n = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for i in range(4):
        out[i] /= n


@numba.njit(cache=True)
def modal_damping(K, Lam, zeta, D):  # pragma: no cover - compiled
    """``D = zeta 2 Lambda^1/2 (Lambda^-1/2 K Lambda^-1/2)^1/2 Lambda^1/2`` into ``D`` (n, n);
    returns the smallest eigenvalue ``w`` of ``K V = Lambda V diag(w)`` (K is positive definite
    iff it is > 0, Lambda being so).

    With the generalised eigenvectors ``V`` (``V^T Lambda V = I``): ``D = 2 zeta Lambda V
    diag(sqrt w) V^T Lambda``, so every mode of ``Lambda e'' + D e' + K e`` has damping ratio
    ``zeta`` (critical for 1; negative ``w`` get no damping). By Cholesky: ``Lambda = L L^T``,
    ``A = L^-1 K L^-T = U w U^T``, ``Lambda V = L U``. ``Lam`` is symmetrised first (the
    controller's is symmetric only to round-off).
    """
    L = np.linalg.cholesky(0.5 * (Lam + Lam.T))
    Li = np.linalg.inv(L)
    A = Li @ K @ Li.T
    w, U = np.linalg.eigh(0.5 * (A + A.T))
    LV = L @ U
    n = K.shape[0]
    for j in range(n):
        r = math.sqrt(w[j]) if w[j] > 0.0 else 0.0
        for i in range(n):
            LV[i, j] *= math.sqrt(2.0 * zeta * r) if zeta > 0.0 else 0.0
    P = LV @ LV.T
    for i in range(n):
        for j in range(n):
            D[i, j] = 0.5 * (P[i, j] + P[j, i])
    return w[0]
