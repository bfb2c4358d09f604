"""Manifolds for poses: R^n, unit quaternions S^3, and their products (R^3 x S^3).

Conventions (the book's Implementation notes, "Conventions"; written here once and tested in
``tests/test_manifolds.py``):

* Quaternions are ``(w, x, y, z)``, scalar first, as in MuJoCo. :func:`quat_from_xyzw` and
  :func:`quat_to_xyzw` convert at the boundary to Pinocchio / SciPy, which use ``(x, y, z, w)``.
* A pose is a 7-vector ``[x, y, z, qw, qx, qy, qz]``.
* Tangent vectors of R^3 x S^3 are 6-vectors ``(linear, angular)``. The angular part is the
  *full-angle* rotation vector in radians, expressed in the world frame::

      Log_x(y) = (p_y - p_x,  rotvec(q_y * q_x^-1))
      Exp_x(v) = (p_x + v_lin,  exp(v_ang) * q_x)

  so that a stiffness ``K`` is in N/m and Nm/rad and ``K @ Log_x(y)`` is a real wrench.
  ``q`` and ``-q`` are the same rotation: Log picks the shorter of the two, so ``|Log|`` is the
  rotation angle, in ``[0, pi]``. This is the bi-invariant metric of SO(3) (the great-circle
  distance on S^3 is half of it); Exp and Log are inverse for ``|v_ang| < pi`` (the injectivity
  radius).
* Parallel transport along the geodesic from ``x`` to ``y = Exp_x(u)`` of a world-frame angular
  tangent vector is the rotation by half of ``u`` (the bi-invariant Levi-Civita connection,
  Zeestraten 2017 in these coordinates). Linear parts are transported unchanged.

Every function is batched over leading dimensions: ``x`` of shape ``(..., dim)``, tangent vectors of
shape ``(..., tdim)``, with NumPy broadcasting between ``x`` and ``y``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

__all__ = [
    "Manifold",
    "Euclidean",
    "Sphere3",
    "Product",
    "R3S3",
    "quat_mul",
    "quat_conj",
    "quat_exp",
    "quat_log",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_from_xyzw",
    "quat_to_xyzw",
    "quat_canonical",
    "quat_right_matrix",
    "pose_mul",
    "pose_inv",
    "yaw_of",
    "rotvec_to_matrix",
    "slerp",
    "min_jerk",
    "tangent_diagonal",
    "check_unit_quaternion",
    "QUAT_TOL",
]

#: Largest allowed deviation of ``|q|`` from 1 before a quaternion is refused as non-unit.
QUAT_TOL = 1e-6


# ---------------------------------------------------------------------------------------------
# Quaternion algebra, (w, x, y, z), batched
# ---------------------------------------------------------------------------------------------
def quat_mul(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (rotate by ``q2`` first, then by ``q1``)."""
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    w1, x1, y1, z1 = q1[..., 0], q1[..., 1], q1[..., 2], q1[..., 3]
    w2, x2, y2, z2 = q2[..., 0], q2[..., 1], q2[..., 2], q2[..., 3]
    out = np.empty(np.broadcast_shapes(q1.shape, q2.shape))
    out[..., 0] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    out[..., 1] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    out[..., 2] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    out[..., 3] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    return out


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``; the inverse for unit quaternions."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """The representative of ``{q, -q}`` with ``w >= 0``."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_exp(w: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``w`` (full angle ``|w|`` about ``w/|w|``)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    half = 0.5 * theta
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    # sin(theta/2)/theta, with its Taylor series near 0
    k = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), k * w], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector of the unit quaternion ``q``, choosing the shorter of ``q`` and ``-q``.

    The result has norm in ``[0, pi]``.
    """
    q = quat_canonical(q)
    w = q[..., :1]
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    small = s < 1e-6
    safe_s = np.where(small, 1.0, s)
    # (the series branch is only taken where w ~ 1; 1.0 elsewhere avoids 2/0 at 180 degrees)
    safe_w = np.where(small, np.maximum(w, 1e-300), 1.0)
    # angle = 2 atan2(s, w); factor = angle / s, series 2/w (1 - s^2 / (3 w^2)) near s = 0
    k = np.where(
        small, 2.0 / safe_w * (1.0 - s**2 / (3.0 * safe_w**2)), 2.0 * np.arctan2(s, w) / safe_s
    )
    return k * v


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` of unit quaternions ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )  # fmt: skip
    return R.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (``w >= 0``) of rotation matrices ``(..., 3, 3)`` (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    Rf = R.reshape(-1, 3, 3)
    out = np.empty((Rf.shape[0], 4))
    tr = np.trace(Rf, axis1=1, axis2=2)
    diag = np.stack([Rf[:, 0, 0], Rf[:, 1, 1], Rf[:, 2, 2]], axis=1)
    choice = np.argmax(np.concatenate([tr[:, None], diag], axis=1), axis=1)
    for i in range(Rf.shape[0]):
        m = Rf[i]
        c = choice[i]
        if c == 0:
            s = 2.0 * np.sqrt(max(1.0 + tr[i], 1e-300))
            out[i] = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s]  # fmt: skip
        elif c == 1:
            s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 1e-300))
            out[i] = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s,
                      (m[0, 2] + m[2, 0]) / s]  # fmt: skip
        elif c == 2:
            s = 2.0 * np.sqrt(max(1.0 + m[1, 1] - m[0, 0] - m[2, 2], 1e-300))
            out[i] = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s,
                      (m[1, 2] + m[2, 1]) / s]  # fmt: skip
        else:
            s = 2.0 * np.sqrt(max(1.0 + m[2, 2] - m[0, 0] - m[1, 1], 1e-300))
            out[i] = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s,
                      (m[1, 2] + m[2, 1]) / s, 0.25 * s]  # fmt: skip
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return quat_canonical(out).reshape(shape + (4,))


def rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    return quat_to_matrix(quat_exp(w))


def _quat_array(q, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ValueError(f"{name}: expected quaternions of shape (..., 4), got {q.shape}")
    return q


def quat_from_xyzw(q: np.ndarray) -> np.ndarray:
    """Convert ``(x, y, z, w)`` (Pinocchio ``coeffs()``, SciPy) to lfd's ``(w, x, y, z)``."""
    q = _quat_array(q, "quat_from_xyzw")
    return np.concatenate([q[..., 3:4], q[..., :3]], axis=-1)


def quat_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Convert lfd's ``(w, x, y, z)`` to ``(x, y, z, w)`` (Pinocchio, SciPy)."""
    q = _quat_array(q, "quat_to_xyzw")
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def quat_right_matrix(q: np.ndarray) -> np.ndarray:
    """Matrices ``R(q)`` (..., 4, 4) with ``a * q = R(q) a`` (Hamilton product, (w, x, y, z)):
    right multiplication by ``q`` as a linear map of ``a``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([w, -x, -y, -z], axis=-1),
            np.stack([x, w, z, -y], axis=-1),
            np.stack([y, -z, w, x], axis=-1),
            np.stack([z, y, -x, w], axis=-1),
        ],
        axis=-2,
    )


# ---------------------------------------------------------------------------------------------
# Poses: 7-vectors [x, y, z, qw, qx, qy, qz] as rigid transforms
# ---------------------------------------------------------------------------------------------
def pose_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Composition ``a * b`` of two poses (``b`` expressed in ``a``'s frame)."""
    Ra = quat_to_matrix(a[3:])
    return np.concatenate([a[:3] + Ra @ b[:3], quat_mul(a[3:], b[3:])])


def pose_inv(a: np.ndarray) -> np.ndarray:
    """Inverse of a pose: ``pose_mul(pose_inv(a), a)`` is the identity."""
    Ra = quat_to_matrix(a[3:])
    return np.concatenate([-Ra.T @ a[:3], quat_conj(a[3:])])


def yaw_of(quat: np.ndarray) -> float:
    """Rotation angle about world z of the x axis of ``quat`` (for near-vertical frames)."""
    R = quat_to_matrix(np.asarray(quat, dtype=float))
    return math.atan2(R[1, 0], R[0, 0])


def tangent_diagonal(linear, angular) -> np.ndarray:
    """The 6-vector ``(l, l, l, a, a, a)`` of a diagonal gain on R^3 x S^3 tangent vectors
    (linear, angular): e.g. a stiffness in N/m and Nm/rad. ``linear`` and ``angular`` are
    scalars or 3-vectors (per axis); ``np.diag`` of the result is the 6x6 gain."""
    lin = np.broadcast_to(np.asarray(linear, dtype=float), (3,))
    ang = np.broadcast_to(np.asarray(angular, dtype=float), (3,))
    return np.concatenate([lin, ang])


# ---------------------------------------------------------------------------------------------
# Interpolation along geodesics
# ---------------------------------------------------------------------------------------------
def slerp(q0: np.ndarray, q1: np.ndarray, a) -> np.ndarray:
    """Geodesic interpolation ``exp(a Log(q1 q0^-1)) q0`` of unit quaternions (the shorter way).

    ``a`` is a scalar or an array broadcast against the leading dimensions of ``q0``, ``q1``
    (``a = 0`` gives ``q0``, ``a = 1`` gives ``q1`` up to sign); not renormalised.
    """
    a = np.asarray(a, dtype=float)[..., None]
    return quat_mul(quat_exp(a * quat_log(quat_mul(q1, quat_conj(q0)))), q0)


def min_jerk(s, derivatives: int = 0):
    """Minimum-jerk time scaling ``m(s) = 10 s^3 - 15 s^4 + 6 s^5`` of ``s`` clipped to [0, 1].

    The quintic with zero velocity and acceleration at both ends (Flash and Hogan 1985).
    ``derivatives = 1`` returns ``(m, m')``, ``derivatives = 2`` returns ``(m, m', m'')``,
    derivatives with respect to ``s`` (divide by the duration, or its square, for time).

    A Python (or NumPy) scalar is evaluated with Python's float arithmetic and returns floats,
    cheap enough for a 1 kHz loop; an array is evaluated by NumPy, element-wise. The two can
    differ in the last bit (NumPy's vectorised power is not the C library's ``pow``), so a
    caller keeps to one of them for reproducible numbers.
    """
    if derivatives not in (0, 1, 2):
        raise ValueError(f"min_jerk: derivatives must be 0, 1 or 2, got {derivatives!r}")
    if isinstance(s, (int, float, np.integer, np.floating)):
        s = min(max(float(s), 0.0), 1.0)
    else:
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    m = 10 * s**3 - 15 * s**4 + 6 * s**5
    if derivatives == 0:
        return m
    dm = 30 * s**2 - 60 * s**3 + 30 * s**4
    if derivatives == 1:
        return m, dm
    return m, dm, 60 * s - 180 * s**2 + 120 * s**3


def check_unit_quaternion(q: np.ndarray, name: str = "quaternion", tol: float = QUAT_TOL) -> None:
    """Raise ``ValueError`` naming the first offending row if ``q`` is not unit-norm or is NaN."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 4:
        raise ValueError(f"{name}: expected quaternions of shape (..., 4), got {q.shape}")
    bad_nan = ~np.isfinite(q).all(axis=-1)
    if bad_nan.any():
        idx = tuple(int(i) for i in np.argwhere(bad_nan)[0])
        raise ValueError(f"{name}: non-finite value at index {idx}")
    n = np.linalg.norm(q, axis=-1)
    bad = np.abs(n - 1.0) > tol
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name}: not a unit quaternion at index {idx} (|q| = {n[idx]:.9g}, "
            f"tolerance {tol:g}); "
            "normalise it first (quaternions are (w, x, y, z))"
        )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate 3-vectors ``v`` by unit quaternions ``q`` (batched, broadcast)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


# ---------------------------------------------------------------------------------------------
# Manifolds
# ---------------------------------------------------------------------------------------------
class Manifold(ABC):
    """A Riemannian manifold with points of size ``dim`` and tangent vectors of size ``tdim``.

    Subclasses implement ``exp``, ``log``, ``transport``, ``check`` and the action of a frame
    ``(b, A)`` on points (``to_world``/``to_local``) and on tangent vectors (``frame_tangent``).
    """

    dim: int
    tdim: int
    name: str = "manifold"

    # --- core maps -------------------------------------------------------------------------
    @abstractmethod
    def exp(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        ...

    @abstractmethod
    def log(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        ...

    @abstractmethod
    def transport(self, x: np.ndarray, y: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Parallel transport of ``v`` in T_x along the geodesic to T_y."""

    def transport_matrix(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The linear map of :meth:`transport` as a ``(..., tdim, tdim)`` matrix."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast_shapes(x.shape[:-1], y.shape[:-1])
        eye = np.broadcast_to(np.eye(self.tdim), shape + (self.tdim, self.tdim))
        # transport each basis vector: columns of the matrix
        cols = self.transport(x[..., None, :], y[..., None, :], np.swapaxes(eye, -1, -2))
        return np.swapaxes(cols, -1, -2)

    def dist(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Geodesic distance ``|Log_x(y)|``."""
        return np.linalg.norm(self.log(x, y), axis=-1)

    @abstractmethod
    def identity(self) -> np.ndarray:
        ...

    def check(self, x: np.ndarray, name: str = "points") -> np.ndarray:
        """Validate points (shape, finiteness, constraints); return them as a float array."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.dim:
            raise ValueError(
                f"{name}: expected points on {self.name} of shape (..., {self.dim}), got {x.shape}"
            )
        bad = ~np.isfinite(x).all(axis=-1)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"{name}: NaN or infinite value at index {idx}")
        return x

    def check_tangent(self, v: np.ndarray, name: str = "tangent vectors") -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if v.ndim == 0 or v.shape[-1] != self.tdim:
            raise ValueError(
                f"{name}: expected tangent vectors of {self.name} of shape (..., {self.tdim}), "
                f"got {v.shape}"
            )
        if not np.isfinite(v).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(v))[0])
            raise ValueError(f"{name}: NaN or infinite value at index {idx}")
        return v

    # --- frames (task parameters) -----------------------------------------------------------
    @abstractmethod
    def to_world(self, b: np.ndarray, A: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Map local points ``x`` of frame ``(b, A)`` to the world: ``A x + b`` on the manifold."""

    @abstractmethod
    def to_local(self, b: np.ndarray, A: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Map world points into frame ``(b, A)``: ``A^-1 (x - b)`` (paper Sec. III-A)."""

    @abstractmethod
    def frame_tangent(self, A: np.ndarray) -> np.ndarray:
        """Matrix mapping local tangent vectors (and covariances) of a frame to the world."""

    @abstractmethod
    def frame_from_pose(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frame ``(b, A)`` of a rigid pose ``[x, y, z, qw, qx, qy, qz]`` on this manifold."""

    def __repr__(self) -> str:
        return self.name

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Manifold) and self.name == other.name

    def __hash__(self) -> int:
        return hash(self.name)


class Euclidean(Manifold):
    """R^n with Exp/Log as addition/subtraction and identity transport.

    Frames act affinely, ``x_world = A x_local + b``, with any invertible ``A``. ``Euclidean(7)``
    holds poses as plain 7-vectors (quaternion as a 4-vector): the naive Euclidean treatment
    used as an ablation; there :meth:`frame_from_pose` gives ``A = blkdiag(R, L(q))``, where
    ``L(q)`` is the matrix of left quaternion multiplication, as in pbdlib.
    """

    def __init__(self, n: int):
        if int(n) < 1:
            raise ValueError(f"Euclidean dimension must be >= 1, got {n}")
        self.dim = self.tdim = int(n)
        self.name = f"R^{self.dim}"

    def exp(self, x, v):
        return np.asarray(x, dtype=float) + np.asarray(v, dtype=float)

    def log(self, x, y):
        return np.asarray(y, dtype=float) - np.asarray(x, dtype=float)

    def transport(self, x, y, v):
        v = np.asarray(v, dtype=float)
        shape = np.broadcast_shapes(np.shape(x)[:-1], np.shape(y)[:-1], v.shape[:-1])
        return np.broadcast_to(v, shape + (self.tdim,)).copy()

    def identity(self):
        return np.zeros(self.dim)

    def to_world(self, b, A, x):
        x = np.asarray(x, dtype=float)
        return x @ np.asarray(A, dtype=float).T + np.asarray(b, dtype=float)

    def to_local(self, b, A, x):
        x = np.asarray(x, dtype=float)
        A = np.asarray(A, dtype=float)
        # batched over any leading dimensions of x (a transpose is wrong beyond 2-D)
        return np.linalg.solve(A, (x - np.asarray(b, dtype=float))[..., None])[..., 0]

    def frame_tangent(self, A):
        return np.asarray(A, dtype=float)

    def frame_from_pose(self, pose):
        pose = np.asarray(pose, dtype=float)
        p, q = pose[:3], pose[3:7]
        R = quat_to_matrix(q)
        if self.dim == 3:
            return p.copy(), R
        if self.dim == 7:
            w, x, y, z = q
            L = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
            A = np.zeros((7, 7))
            A[:3, :3] = R
            A[3:, 3:] = L
            return np.concatenate([p, np.zeros(4)]), A
        raise ValueError(f"a pose frame is defined for R^3 and R^7 only, not {self.name}")


class Sphere3(Manifold):
    """Unit quaternions ``(w, x, y, z)`` as rotations, with world-frame rotation-vector tangents.

    ``Log_q(r) = rotvec(r * q^-1)``, shorter of ``r`` / ``-r``; ``Exp_q(w) = exp(w) * q``.
    Frames are rotations: ``b`` is ignored (may be ``None``), ``A`` a rotation matrix.
    """

    dim = 4
    tdim = 3
    name = "S^3"

    def exp(self, x, v):
        return quat_mul(quat_exp(v), x)

    def log(self, x, y):
        return quat_log(quat_mul(y, quat_conj(x)))

    def transport(self, x, y, v):
        u = self.log(x, y)
        half = quat_exp(0.5 * u)
        v = np.asarray(v, dtype=float)
        return _rotate(half, v)

    def transport_matrix(self, x, y):
        return rotvec_to_matrix(0.5 * self.log(x, y))

    def identity(self):
        return np.array([1.0, 0.0, 0.0, 0.0])

    def check(self, x, name="quaternions"):
        x = super().check(x, name)
        check_unit_quaternion(x, name)
        return x

    def to_world(self, b, A, x):
        qa = matrix_to_quat(A)
        return quat_mul(qa, x)

    def to_local(self, b, A, x):
        qa = matrix_to_quat(A)
        return quat_mul(quat_conj(qa), x)

    def frame_tangent(self, A):
        return np.asarray(A, dtype=float)

    def frame_from_pose(self, pose):
        pose = np.asarray(pose, dtype=float)
        return np.zeros(0), quat_to_matrix(pose[3:7])


class Product(Manifold):
    """Cartesian product of manifolds; points and tangent vectors are concatenated."""

    def __init__(self, parts: Sequence[Manifold]):
        parts = list(parts)
        if not parts:
            raise ValueError("a product manifold needs at least one factor")
        self.parts = parts
        self.dim = sum(p.dim for p in parts)
        self.tdim = sum(p.tdim for p in parts)
        self.name = " x ".join(p.name for p in parts)
        self._ps = np.cumsum([0] + [p.dim for p in parts])
        self._ts = np.cumsum([0] + [p.tdim for p in parts])

    def _split(self, x, tangent=False):
        s = self._ts if tangent else self._ps
        return [x[..., s[i] : s[i + 1]] for i in range(len(self.parts))]

    def exp(self, x, v):
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        xs, vs = self._split(x), self._split(v, True)
        return np.concatenate([m.exp(a, b) for m, a, b in zip(self.parts, xs, vs)], axis=-1)

    def log(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        xs, ys = self._split(x), self._split(y)
        return np.concatenate([m.log(a, b) for m, a, b in zip(self.parts, xs, ys)], axis=-1)

    def transport(self, x, y, v):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        v = np.asarray(v, dtype=float)
        xs, ys, vs = self._split(x), self._split(y), self._split(v, True)
        return np.concatenate(
            [m.transport(a, b, c) for m, a, b, c in zip(self.parts, xs, ys, vs)], axis=-1
        )

    def transport_matrix(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast_shapes(x.shape[:-1], y.shape[:-1])
        M = np.zeros(shape + (self.tdim, self.tdim))
        for i, (m, a, b) in enumerate(zip(self.parts, self._split(x), self._split(y))):
            s0, s1 = self._ts[i], self._ts[i + 1]
            M[..., s0:s1, s0:s1] = m.transport_matrix(a, b)
        return M

    def identity(self):
        return np.concatenate([m.identity() for m in self.parts])

    def check(self, x, name="points"):
        x = Manifold.check(self, x, name)
        for m, xi in zip(self.parts, self._split(x)):
            if isinstance(m, Sphere3):
                check_unit_quaternion(xi, f"{name} (orientation part)")
        return x

    # Frames: one rigid frame (b, A) acts on every factor (position on R^3, rotation on S^3).
    def _frame_parts(self, b, A):
        out = []
        for m in self.parts:
            if isinstance(m, Sphere3):
                out.append((None, A))
            else:
                out.append((b, A))
        return out

    def to_world(self, b, A, x):
        x = np.asarray(x, dtype=float)
        return np.concatenate(
            [
                m.to_world(bb, AA, xi)
                for m, (bb, AA), xi in zip(self.parts, self._frame_parts(b, A), self._split(x))
            ],
            axis=-1,
        )

    def to_local(self, b, A, x):
        x = np.asarray(x, dtype=float)
        return np.concatenate(
            [
                m.to_local(bb, AA, xi)
                for m, (bb, AA), xi in zip(self.parts, self._frame_parts(b, A), self._split(x))
            ],
            axis=-1,
        )

    def frame_tangent(self, A):
        A = np.asarray(A, dtype=float)
        M = np.zeros((self.tdim, self.tdim))
        for i, m in enumerate(self.parts):
            s0, s1 = self._ts[i], self._ts[i + 1]
            M[s0:s1, s0:s1] = m.frame_tangent(A)
        return M

    def frame_from_pose(self, pose):
        pose = np.asarray(pose, dtype=float)
        if self.name != "R^3 x S^3":
            raise ValueError(f"a pose frame is defined for R^3 x S^3, not {self.name}")
        return pose[:3].copy(), quat_to_matrix(pose[3:7])


#: The pose manifold R^3 x S^3: points ``[x, y, z, qw, qx, qy, qz]``, tangents ``(v, w)``.
R3S3 = Product([Euclidean(3), Sphere3()])
