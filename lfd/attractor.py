"""The attractor model of the demonstrations (paper Sec. V-A.1, eq. 5).

The paper assumes that during kinesthetic teaching the robot behaves like a *virtual*
mass-spring-damper pulled by an attractor pose ``y`` (Rozo et al. 2016)::

    xdd_t = K_p (y_t - x_t) - K_d xd_t + f_t                          (virtual dynamics)

and solves it for the attractor, which turns pose, velocity, acceleration and force of a
demonstration into one entity (eq. 5)::

    y_t = x_t + K_p^-1 (K_d xd_t + xdd_t - f_t)                       (paper eq. 5)

On the pose manifold R^3 x S^3 (paper Sec. V-A.3) the sum becomes the exponential map and the
difference the logarithmic map::

    y_t = Exp_{x_t}( K_p^-1 u_t ),   u_t = K_d xd_t + xdd_t - f_t,
    xdd_t = K_p Log_{x_t}(y_t) - K_d xd_t + f_t.

Conventions (the book's Implementation notes, "Conventions"; :mod:`lfd.manifolds`):

* ``x`` are poses ``[x, y, z, qw, qx, qy, qz]``; ``xd``, ``xdd`` and ``f`` are 6-vectors
  (linear, angular) in the **world frame**: twist ``(v, omega)`` in m/s and rad/s, its time
  derivative in m/s^2 and rad/s^2, and the wrench ``(force, torque)`` in N and Nm that the
  *environment exerts on the tool* (a wrist F/T sensor reading, tool gravity removed).
  Pushing down on a table, the table pushes up (``f_z > 0``) and the attractor lies *below*
  the surface: ``y = x - K_p^-1 f`` at rest.
* The angular tangent part is the full-angle world-frame rotation vector, so ``Exp_x(v)`` is
  ``(p + v_lin, exp(v_ang) * q)`` and the angular velocity ``omega`` satisfies
  ``q(t + dt) = exp(omega dt) * q(t)``.

Gains and units. The paper sets "400 and 40 times identity with appropriate dimensions"
(Sec. VI-B.1, "Skill Learning"): ``K_p = 400 I_6``, ``K_d = 40 I_6``. The virtual system has
**unit mass and unit inertia** (1 kg, 1 kg m^2, isotropic), not the robot's task-space inertia.
So

* translational block: 400 N/m and 40 Ns/m; natural frequency 20 rad/s, critically damped
  (``40 = 2 sqrt(400 * 1)``);
* rotational block: 400 Nm/rad and 40 Nms/rad acting on the world-frame rotation vector, also
  20 rad/s and critically damped. With an isotropic unit inertia the gyroscopic term
  ``omega x (I omega)`` of Euler's equation vanishes, so the rotation obeys the same double
  integrator ``d omega / dt = torque`` as the translation. 400 Nm/rad is stiffer than the
  Franka's default Cartesian rotational stiffness (300 Nm/rad in libfranka's examples, the upper
  bound of :class:`lfd.stiffness.StiffnessBounds`); here it only converts data into attractors,
  the stiffness used for execution is the optimised one of :mod:`lfd.stiffness` (eqs. 6-7).

During execution (Sec. V-B) the past "virtual attractor observations" are computed with the
execution gains: pass ``K_p`` per step, shape ``(T, 6, 6)``, e.g. the optimised stiffness of the
active component ``K[s]``, and the matching damping.

The Euclidean variant (``manifold=Euclidean(n)``, or :func:`attractor_euclidean`) is eq. 5
verbatim, for teaching and for the Euclidean ablation.
"""

from __future__ import annotations

import numpy as np

from lfd.manifolds import R3S3, Euclidean, Manifold

__all__ = [
    "KP_DEFAULT",
    "KD_DEFAULT",
    "default_gains",
    "control_input",
    "attractor",
    "attractor_euclidean",
    "virtual_acceleration",
    "simulate_virtual_system",
    "check_gain",
]

#: Default attractor stiffness of the paper (Sec. VI-B.1): N/m (translation) and Nm/rad (rotation).
KP_DEFAULT = 400.0
#: Default damping of the paper (Sec. VI-B.1): Ns/m and Nms/rad; critical for unit mass, K_p = 400.
KD_DEFAULT = 40.0


def default_gains(manifold: Manifold = R3S3) -> tuple[np.ndarray, np.ndarray]:
    """The paper's initial gains ``(K_p, K_d) = (400 I, 40 I)`` of size ``manifold.tdim``."""
    eye = np.eye(manifold.tdim)
    return KP_DEFAULT * eye, KD_DEFAULT * eye


def check_gain(
    K: np.ndarray | None,
    n_steps: int | None,
    tdim: int,
    name: str,
    *,
    definite: bool,
    default: float,
) -> np.ndarray:
    """Validate a gain: ``(tdim, tdim)`` or ``(n_steps, tdim, tdim)``, finite, symmetric.

    ``definite=True`` requires positive definiteness (a stiffness must be invertible for eq. 5),
    otherwise positive semi-definiteness (damping). ``None`` gives ``default * I``.
    """
    if K is None:
        return default * np.eye(tdim)
    K = np.asarray(K, dtype=float)
    ok_shape = K.shape == (tdim, tdim) or (
        K.ndim == 3 and K.shape[1:] == (tdim, tdim) and (n_steps is None or K.shape[0] == n_steps)
    )
    if not ok_shape:
        want = f"({tdim}, {tdim})" + (f" or ({n_steps}, {tdim}, {tdim})" if n_steps else "")
        raise ValueError(f"{name}: expected shape {want}, got {K.shape}")
    if not np.isfinite(K).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(K))[0])
        raise ValueError(f"{name}: NaN or infinite entry at index {idx}")
    asym = np.abs(K - np.swapaxes(K, -1, -2)).max(initial=0.0)
    scale = max(np.abs(K).max(initial=0.0), 1e-300)
    if asym > 1e-9 * scale:
        raise ValueError(f"{name}: not symmetric (max |K - K^T| = {asym:.3g})")
    ev = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, -1, -2)))  # (..., tdim), ascending
    lo = ev[..., 0]
    tol = 1e-12 * np.maximum(np.abs(ev[..., -1]), 1e-300)
    bad = lo <= tol if definite else lo < -tol
    if np.any(bad):
        where = f" at step {int(np.argwhere(np.atleast_1d(bad))[0][0])}" if K.ndim == 3 else ""
        kind = "positive definite" if definite else "positive semi-definite"
        val = float(np.atleast_1d(lo)[np.atleast_1d(bad)][0])
        raise ValueError(f"{name}{where}: not {kind} (smallest eigenvalue {val:.3g})")
    return K


def _matvec(K: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``K @ v`` for ``K`` (d, d) or (T, d, d) and ``v`` (T, d)."""
    return v @ K.T if K.ndim == 2 else np.einsum("tij,tj->ti", K, v)


def _solve(K: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``K^-1 v`` for ``K`` (d, d) or (T, d, d) and ``v`` (T, d)."""
    if K.ndim == 2:
        return np.linalg.solve(K, v.T).T
    return np.linalg.solve(K, v[..., None])[..., 0]


def _prepare(manifold, x, vectors, names, validate):
    """Promote single samples to batches of one and validate shapes and values."""
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    if single:
        x = x[None]
    if x.ndim != 2:
        raise ValueError(
            f"x: expected shape (T, {manifold.dim}) or ({manifold.dim},), got {x.shape}"
        )
    if validate:
        x = manifold.check(x, "x")
    T = x.shape[0]
    out = []
    for v, name in zip(vectors, names, strict=True):
        v = np.asarray(v, dtype=float)
        if single and v.ndim == 1:
            v = v[None]
        if v.shape != (T, manifold.tdim):
            raise ValueError(
                f"{name}: expected shape ({T}, {manifold.tdim}) to match x {x.shape}, got {v.shape}"
            )
        if validate:
            v = manifold.check_tangent(v, name)
        out.append(v)
    return x, out, single


def control_input(
    xd: np.ndarray,
    xdd: np.ndarray,
    f: np.ndarray,
    K_d: np.ndarray | None = None,
    *,
    validate: bool = True,
) -> np.ndarray:
    """``u_t = K_d xd_t + xdd_t - f_t``, the bracket of paper eqs. 5 and 6.

    ``xd``, ``xdd``, ``f``: (T, d) (or (d,)) twist, acceleration and external wrench in the world
    frame; ``K_d``: (d, d) or (T, d, d), default ``40 I``. Then ``y_t = Exp_{x_t}(K_p^-1 u_t)``
    (eq. 5) and the residual of eq. 6 is ``Log_{x_t}(mu_k) - K_k^-1 u_t``. In a static contact
    ``u_t = -f_t``; in free motion ``u_t`` is the force the virtual unit mass needs.
    """
    xd = np.asarray(xd, dtype=float)
    single = xd.ndim == 1
    xd2 = xd[None] if single else xd
    if xd2.ndim != 2:
        raise ValueError(f"xd: expected shape (T, d) or (d,), got {xd.shape}")
    T, d = xd2.shape
    vs = []
    for v, name in ((xd, "xd"), (xdd, "xdd"), (f, "f")):
        v = np.asarray(v, dtype=float)
        v = v[None] if single and v.ndim == 1 else v
        if v.shape != (T, d):
            raise ValueError(f"{name}: expected shape ({T}, {d}) to match xd, got {v.shape}")
        if validate and not np.isfinite(v).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(v))[0])
            raise ValueError(f"{name}: NaN or infinite value at index {idx}")
        vs.append(v)
    if validate or K_d is None:
        K_d = check_gain(K_d, T, d, "K_d", definite=False, default=KD_DEFAULT)
    u = _matvec(np.asarray(K_d, dtype=float), vs[0]) + vs[1] - vs[2]
    return u[0] if single else u


def attractor(
    x: np.ndarray,
    xd: np.ndarray,
    xdd: np.ndarray,
    f: np.ndarray,
    K_p: np.ndarray | None = None,
    K_d: np.ndarray | None = None,
    *,
    manifold: Manifold = R3S3,
    validate: bool = True,
) -> np.ndarray:
    """Attractor poses of a demonstration, paper eq. 5 on ``manifold``:
    ``y_t = Exp_{x_t}( K_p^-1 (K_d xd_t + xdd_t - f_t) )``.

    Parameters
    ----------
    x : (T, dim) or (dim,)
        Robot poses (R^3 x S^3: ``[x, y, z, qw, qx, qy, qz]``, unit quaternions).
    xd, xdd, f : (T, tdim) or (tdim,)
        World-frame twist, its derivative, and the wrench the environment exerts on the tool.
    K_p, K_d : (tdim, tdim) or (T, tdim, tdim), optional
        Stiffness (symmetric positive definite) and damping (symmetric PSD); default ``400 I`` and
        ``40 I`` (paper Sec. VI-B.1, unit-mass virtual system; see the module docstring for units).
    manifold : Manifold
        ``R3S3`` (default) or ``Euclidean(n)`` for the literal eq. 5.
    validate : bool
        Check shapes, NaN, unit quaternions and gains (set False only in tight loops on data
        already validated).

    Returns
    -------
    y : (T, dim) or (dim,)
        Attractor poses; on R^3 x S^3 the quaternions have the sign of ``x``'s
        (``y = exp(w) * q_x`` with ``|w| < pi`` for moderate offsets).
    """
    x, (xd, xdd, f), single = _prepare(manifold, x, (xd, xdd, f), ("xd", "xdd", "f"), validate)
    T, d = xd.shape
    if validate or K_p is None:
        K_p = check_gain(K_p, T, d, "K_p", definite=True, default=KP_DEFAULT)
    u = control_input(xd, xdd, f, K_d, validate=validate)
    y = manifold.exp(x, _solve(np.asarray(K_p, dtype=float), u))
    return y[0] if single else y


def attractor_euclidean(
    x: np.ndarray,
    xd: np.ndarray,
    xdd: np.ndarray,
    f: np.ndarray,
    K_p: np.ndarray | None = None,
    K_d: np.ndarray | None = None,
) -> np.ndarray:
    """Paper eq. 5 verbatim in R^n: ``y_t = x_t + K_p^-1 (K_d xd_t + xdd_t - f_t)``.

    ``x``, ``xd``, ``xdd``, ``f`` all (T, n) (or (n,)); gains (n, n) or (T, n, n).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2):
        raise ValueError(f"x: expected shape (T, n) or (n,), got {x.shape}")
    return attractor(x, xd, xdd, f, K_p, K_d, manifold=Euclidean(x.shape[-1]))


def virtual_acceleration(
    x: np.ndarray,
    xd: np.ndarray,
    y: np.ndarray,
    f: np.ndarray,
    K_p: np.ndarray | None = None,
    K_d: np.ndarray | None = None,
    *,
    manifold: Manifold = R3S3,
    validate: bool = True,
) -> np.ndarray:
    """The virtual mass-spring-damper behind eq. 5, solved for the acceleration:
    ``xdd_t = K_p Log_{x_t}(y_t) - K_d xd_t + f_t`` (unit mass and inertia).

    The inverse of :func:`attractor`: ``attractor(x, xd, virtual_acceleration(x, xd, y, f), f)``
    returns ``y``. Used to generate data that obey the model exactly (tests, teaching).
    """
    x, (xd, f), single = _prepare(manifold, x, (xd, f), ("xd", "f"), validate)
    y = np.asarray(y, dtype=float)
    y = y[None] if single and y.ndim == 1 else y
    if y.shape != x.shape:
        raise ValueError(f"y: expected shape {x.shape} to match x, got {y.shape}")
    if validate:
        y = manifold.check(y, "y")
    T, d = xd.shape
    if validate or K_p is None:
        K_p = check_gain(K_p, T, d, "K_p", definite=True, default=KP_DEFAULT)
    if validate or K_d is None:
        K_d = check_gain(K_d, T, d, "K_d", definite=False, default=KD_DEFAULT)
    K_p, K_d = np.asarray(K_p, dtype=float), np.asarray(K_d, dtype=float)
    a = _matvec(K_p, manifold.log(x, y)) - _matvec(K_d, xd) + f
    return a[0] if single else a


def simulate_virtual_system(
    x0: np.ndarray,
    y: np.ndarray,
    f: np.ndarray,
    K_p: np.ndarray | None = None,
    K_d: np.ndarray | None = None,
    *,
    dt: float,
    xd0: np.ndarray | None = None,
    substeps: int = 1,
    manifold: Manifold = R3S3,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate the virtual mass-spring-damper that eq. 5 assumes, pulled by attractors ``y``.

    ``xdd = K_p Log_x(y_t) - K_d xd + f_t`` (unit mass and inertia), by semi-implicit Euler on the
    manifold: ``xd <- xd + h xdd``, ``x <- Exp_x(h xd)``, ``h = dt / substeps``, with ``y``,
    ``f`` and the gains held over each sample interval. Data generated this way obey the model
    exactly: the stiffness optimiser is tested on such data, where the true ``K`` is known.

    Parameters
    ----------
    x0 : (dim,) or (B, dim)
        Initial poses of ``B`` independent runs (e.g. demonstrations).
    y : (T, dim) or (B, T, dim)
        Attractor per sample.
    f : (T, tdim) or (B, T, tdim)
        External wrench per sample (environment on tool).
    K_p, K_d : (tdim, tdim) or (T, tdim, tdim)
        Gains per sample (shared by the runs); default ``400 I``, ``40 I``.
    dt : float
        Sample period; ``substeps`` integration steps per sample.
    xd0 : like ``x0`` but ``tdim``; default zero.

    Returns
    -------
    x, xd, xdd : (..., T, dim), (..., T, tdim), (..., T, tdim)
        Pose and twist at each sample and the model's acceleration there, so that
        ``attractor(x[t], xd[t], xdd[t], f[t], K_p, K_d) == y[t]`` holds exactly.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number, got {dt}")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps}")
    x = manifold.check(np.array(x0, dtype=float), "x0")
    single = x.ndim == 1
    if single:
        x = x[None]
    B = x.shape[0]
    y = np.asarray(y, dtype=float)
    f = np.asarray(f, dtype=float)
    y = np.broadcast_to(y, (B,) + y.shape) if y.ndim == 2 else y
    f = np.broadcast_to(f, (B,) + f.shape) if f.ndim == 2 else f
    if y.ndim != 3 or y.shape[0] != B or y.shape[2] != manifold.dim:
        raise ValueError(f"y: expected shape (T, {manifold.dim}) or ({B}, T, {manifold.dim})")
    T = y.shape[1]
    if f.shape != (B, T, manifold.tdim):
        raise ValueError(f"f: expected shape ({T}, {manifold.tdim}) or ({B}, {T}, {manifold.tdim})")
    manifold.check(y, "y")
    manifold.check_tangent(f, "f")
    K_p = check_gain(K_p, T, manifold.tdim, "K_p", definite=True, default=KP_DEFAULT)
    K_d = check_gain(K_d, T, manifold.tdim, "K_d", definite=False, default=KD_DEFAULT)
    xd = np.zeros((B, manifold.tdim)) if xd0 is None else np.array(xd0, dtype=float)
    xd = xd[None] if xd.ndim == 1 else xd
    if xd.shape != (B, manifold.tdim):
        raise ValueError(f"xd0: expected shape ({manifold.tdim},) or ({B}, {manifold.tdim})")
    h = dt / substeps
    X = np.empty((B, T, manifold.dim))
    XD = np.empty((B, T, manifold.tdim))
    XDD = np.empty((B, T, manifold.tdim))
    for t in range(T):
        Kp = K_p if K_p.ndim == 2 else K_p[t]
        Kd = K_d if K_d.ndim == 2 else K_d[t]
        for i in range(int(substeps)):
            a = _matvec(Kp, manifold.log(x, y[:, t])) - _matvec(Kd, xd) + f[:, t]
            if i == 0:
                X[:, t], XD[:, t], XDD[:, t] = x, xd, a
            xd = xd + h * a
            x = manifold.exp(x, h * xd)
    if single:
        return X[0], XD[0], XDD[0]
    return X, XD, XDD
