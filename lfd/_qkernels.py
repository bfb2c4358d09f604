"""Scalar quaternion kernels shared by the compiled code (numba, inlined at every call site).

One definition of the unit-quaternion product, logarithm and exponential (``w, x, y, z``
order, world-frame rotation vectors) for the compiled product of Gaussians
(:mod:`lfd.gaussians`), the pose LQT (:mod:`lfd.lqt`) and the 1 kHz execution loop
(:mod:`lfd.execution`). They follow :func:`lfd.manifolds.quat_mul`, :func:`~lfd.manifolds.quat_log`
(the shorter of ``q`` / ``-q``) and :func:`~lfd.manifolds.quat_exp`, which the tests compare them
with. Scalars in, tuples out: no allocation inside the loops.
"""

from __future__ import annotations

import math

import numba

__all__ = ["qmul", "qlog", "qexp"]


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
def qlog(w, x, y, z):  # pragma: no cover - compiled
    """Rotation vector of a unit quaternion, shorter of q/-q (as lfd.manifolds.quat_log)."""
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-6:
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
