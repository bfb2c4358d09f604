"""Cartesian impedance controller on R^3 x S^3: paper eq. 3 (and eq. 8 at execution time).

The paper's controller (Le et al. 2021, eq. 3; eq. 8 with the learned attractor y*):

    F = K (x_d - x) + D (xd_dot - x_dot) + Lambda(q) xd_ddot + Omega(q, qdot)

with ``F`` the control input projected to task space, ``K`` the stiffness (``K^rho``), ``D`` the
damping (``K^nu``), ``Lambda(q)`` the task-space inertia and ``Omega`` the task-space internal
dynamics. We implement it as follows (all task-space quantities at the TCP, world frame):

- ``x_d - x`` is the logarithmic map of the pose manifold (paper Sec. V-A.3): the position
  difference, and the full-angle rotation vector of ``q_d * q^-1`` (world frame, the shorter of
  ``q_d q^-1`` and ``-q_d q^-1``), see :func:`orientation_error`. ``K`` is then in N/m and Nm/rad.
- ``x_dot = J(q) qdot`` (6,), world-frame linear velocity of the TCP and world angular velocity.
- ``Lambda = (J M^-1 J^T + lambda_reg I)^-1``; ``lambda_reg`` (default 1e-6, relative to entries of
  order 1 /kg) only matters next to a singularity, where it bounds ``Lambda``.
- ``Omega = Jbar^T C(q, qdot) qdot - Lambda Jdot qdot`` with ``Jbar = M^-1 J^T Lambda`` the
  dynamically consistent generalised inverse (Khatib 1987): the task-space Coriolis/centrifugal
  force. ``Jdot qdot`` is the frame's classical acceleration at zero joint acceleration.
- joint torques:

      tau = J^T F + N^T tau_0 + N^T C qdot + g(q),     N^T = I - J^T Jbar^T,
      tau_0 = K_0 (q_0 - q) - D_0 qdot                 (null-space posture, joint space)

  ``N^T`` is the dynamically consistent null-space projector, so the posture torque does not
  disturb the task-space behaviour; ``J^T Jbar^T C qdot + N^T C qdot = C qdot`` is the full
  Coriolis compensation. With exact model and no contact, the closed loop is
  ``Lambda e_ddot + D e_dot + K e = -f_ext`` (mass-spring-damper with the robot's own inertia).
- **Damping: one rule for every method.** If ``D`` is not given (every evaluation method: ours,
  the paper's, pose, replay, manual, the oracle), ``D = zeta 2 Lambda^1/2 (Lambda^-1/2 K
  Lambda^-1/2)^1/2 Lambda^1/2`` with ``zeta = damping_ratio`` (default 1): modal critical
  damping of ``Lambda e'' + D e' + K e`` w.r.t. the controller model's own ``Lambda(q)``
  (:func:`lfd._qkernels.modal_damping`, the kernel the executor's observation model uses too).
  The paper's ``D = 40`` for ``K = 400`` (Sec. VI-B, "Skill Learning") is ``2 sqrtm(K)``
  (:func:`critical_damping`), critical for a UNIT mass; the Panda's task inertia is not unit (at
  ``Q_HOME`` with armature ``Lambda_xx`` is about 12 kg, ``Lambda_zz`` 6 kg, rotational
  0.05-0.6 kg m^2), so that rule under-damps translation (a replayed motion overshoots into a
  contact and succeeds by impact) and over-damps rotation. With one rule, a comparison of
  methods compares what they command (poses, stiffness), not their dampings.

  Refresh: ``D`` is recomputed when ``K`` changes (with the ``Lambda`` of the latest control
  step, or at the null-space posture before the first step) and, at constant ``K``, every
  ``damping_refresh`` seconds (default 10 ms, the model's sample rate, at which the skill
  executor used to refresh it) after a control step, with that step's ``Lambda`` (the compiled
  step itself stays free of allocation); the first step after
  :meth:`~CartesianImpedanceController.reset` refreshes it too. ``set_stiffness`` with
  an unchanged ``K`` (equal entries) returns at once, so a method that repeats its ``K`` every
  step pays nothing for it. An explicit ``D`` (symmetric PSD) overrides the rule until the next
  ``K`` without ``D``.
- Torque limits: ``tau`` is the total command (gravity included), saturated at
  :data:`lfd.sim.robot.TORQUE_LIMITS`. The torque-rate limit (:data:`TORQUE_RATE_LIMIT`,
  1000 Nm/s, i.e. 1 Nm per 1 ms step) acts on ``tau - g(q)``, like libfranka's ``limitRate``
  on the user torque (the Franka adds gravity compensation itself).
- Teaching mode (kinesthetic demonstrations): ``tau = g(q) - d_teach qdot``, gravity
  compensation plus optional viscous joint damping, so an external wrench moves the robot.

``J``, ``M``, ``Lambda``, ``Omega`` and ``g`` come from the controller's Pinocchio model
(:class:`lfd.sim.robot.PinocchioPanda`), never from MuJoCo: a real Franka has a model, not the
world. The numeric kernel is compiled with numba (``cache=True``); with Pinocchio's
``computeAllTerms`` one control step costs a few microseconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
import pinocchio as pin

from lfd._qkernels import mat2quat, modal_damping, qlog
from lfd.manifolds import tangent_diagonal
from lfd.sim.robot import (
    Q_HOME,
    TORQUE_LIMITS,
    TORQUE_RATE_LIMIT,
    JointFriction,
    PinocchioPanda,
    check_pose,
    check_vec,
)

__all__ = [
    "DEFAULT_NULLSPACE_STIFFNESS",
    "DEFAULT_ROTATIONAL_STIFFNESS",
    "DEFAULT_STIFFNESS",
    "DEFAULT_STIFFNESS_DIAGONAL",
    "DEFAULT_TRANSLATIONAL_STIFFNESS",
    "CartesianImpedanceController",
    "DAMPING_REFRESH",
    "critical_damping",
    "orientation_error",
    "stiffness_matrix",
]

DEFAULT_TRANSLATIONAL_STIFFNESS = 400.0
"""Paper Sec. VI-B ("Skill Learning"): initial stiffness 400 (N/m here), damping 40."""
DEFAULT_ROTATIONAL_STIFFNESS = 40.0
"""Rotational stiffness [Nm/rad]. The paper gives 400 "with appropriate dimensions"; 400 Nm/rad
would be far stiffer than the translational part at the fingertips (lever ~0.1 m), so we use a
tenth: 1 deg of error gives 0.7 Nm."""
DEFAULT_STIFFNESS_DIAGONAL = tangent_diagonal(DEFAULT_TRANSLATIONAL_STIFFNESS,
                                              DEFAULT_ROTATIONAL_STIFFNESS)
"""Default stiffness as a 6-vector: (400, 400, 400 N/m, 40, 40, 40 Nm/rad)."""
DEFAULT_STIFFNESS_DIAGONAL.setflags(write=False)
DEFAULT_STIFFNESS = np.diag(DEFAULT_STIFFNESS_DIAGONAL)
"""Default 6x6 stiffness: diag(400, 400, 400 N/m, 40, 40, 40 Nm/rad)."""
DEFAULT_STIFFNESS.setflags(write=False)
DAMPING_REFRESH = 0.01
"""Period [s] at which the damping rule re-reads ``Lambda(q)`` at constant stiffness: the skill
model's 10 ms sample (the task inertia changes with the arm's configuration, slowly)."""
DEFAULT_NULLSPACE_STIFFNESS = 10.0
"""Joint-space posture stiffness [Nm/rad] of the null-space task (damping 2 sqrt(k))."""


# --------------------------------------------------------------------------------------------
# Input validation and helpers
# --------------------------------------------------------------------------------------------


def _mat6(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape == (6,):
        a = np.diag(a)
    if a.shape != (6, 6):
        raise ValueError(f"{name} must be a 6x6 matrix or a 6-vector (diagonal), got {a.shape}")
    out = np.empty((6, 6))
    # compiled: this runs at every gain change of the 1 kHz loop (the force blend: every step)
    err = _symmetrized(np.ascontiguousarray(a), out)
    if err == 1:
        raise ValueError(f"{name} contains NaN or inf")
    if err == 2:
        raise ValueError(f"{name} must be symmetric")
    return out


@numba.njit(cache=True)
def _symmetrized(a, out):  # pragma: no cover - numba
    """``out = (a + a^T) / 2``; 1 if ``a`` is not finite, 2 if not symmetric to
    ``|a - a^T| <= 1e-9 max(1, max|a|) + 1e-9 |a^T|`` (as ``np.allclose``), else 0."""
    amax = 1.0
    for i in range(6):
        for j in range(6):
            v = a[i, j]
            if not math.isfinite(v):
                return 1
            if abs(v) > amax:
                amax = abs(v)
    for i in range(6):
        for j in range(6):
            if abs(a[i, j] - a[j, i]) > 1e-9 * amax + 1e-9 * abs(a[j, i]):
                return 2
            out[i, j] = 0.5 * (a[i, j] + a[j, i])
    return 0


@numba.njit(cache=True)
def _same(a, b):  # pragma: no cover - numba
    """Whether the flat arrays ``a`` and ``b`` (same size) are equal entry by entry."""
    for i in range(a.size):
        if a[i] != b[i]:
            return False
    return True


def _check_spd(K: np.ndarray, name: str) -> None:
    try:
        np.linalg.cholesky(K)
    except np.linalg.LinAlgError:
        ev = np.linalg.eigvalsh(K)
        raise ValueError(f"{name} must be symmetric positive definite; eigenvalues {ev}") from None


def _check_psd(D: np.ndarray, name: str) -> None:
    ev = np.linalg.eigvalsh(D)
    if ev.min() < -1e-9 * max(1.0, float(np.abs(ev).max())):
        raise ValueError(f"{name} must be symmetric positive semi-definite; eigenvalues {ev}")


def stiffness_matrix(
    translational: float | Sequence[float], rotational: float | Sequence[float]
) -> np.ndarray:
    """6x6 diagonal stiffness ``diag(kt, kt, kt, kr, kr, kr)`` [N/m, Nm/rad].

    ``translational`` and ``rotational`` are scalars or 3-vectors.
    """
    return np.diag(tangent_diagonal(translational, rotational))


def critical_damping(K: np.ndarray) -> np.ndarray:
    """``D = 2 sqrtm(K)``: critical damping of a unit mass (paper: K = 400 I -> D = 40 I).

    Not the controller's rule (module docstring, "Damping": modal critical damping w.r.t. the
    arm's task inertia); kept to state the paper's numbers. ``K`` (6x6, or a 6-vector diagonal)
    must be symmetric positive semi-definite.
    """
    K = _mat6(K, "K")
    w, V = np.linalg.eigh(K)
    if w.min() < -1e-9 * max(1.0, float(np.abs(w).max())):
        raise ValueError(f"K must be positive semi-definite; eigenvalues {w}")
    return 2.0 * (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def orientation_error(q_d: Sequence[float], q: Sequence[float]) -> np.ndarray:
    """Full-angle rotation vector ``Log(q_d * q^-1)`` (world frame, rad); quaternions (w, x, y, z).

    The shorter of ``q_d q^-1`` and its negative is used, so the angle is in [0, pi].
    """
    qd = check_vec(q_d, 4, "q_d")
    qq = check_vec(q, 4, "q")
    for a, nm in ((qd, "q_d"), (qq, "q")):
        if abs(np.linalg.norm(a) - 1.0) > 1e-6:
            raise ValueError(f"{nm} = {a} is not a unit quaternion")
    out = np.empty(3)
    _quat_err(qd / np.linalg.norm(qd), qq / np.linalg.norm(qq), out)
    return out


# --------------------------------------------------------------------------------------------
# numba kernels (pure numerics, no allocation)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _quat_err(qd, q, out):  # pragma: no cover - numba
    """out = Log(qd * conj(q)) as a full-angle rotation vector (shorter way)."""
    wd, xd, yd, zd = qd[0], qd[1], qd[2], qd[3]
    w, x, y, z = q[0], q[1], q[2], q[3]
    ew = wd * w + xd * x + yd * y + zd * z
    ex = -wd * x + w * xd - yd * z + zd * y
    ey = -wd * y + w * yd - zd * x + xd * z
    ez = -wd * z + w * zd - xd * y + yd * x
    out[0], out[1], out[2] = qlog(ew, ex, ey, ez, 1e-12)


@numba.njit(cache=True)
def _limit_torque(tau_user, grav, limits, state, out):  # pragma: no cover - numba
    """Rate-limit ``tau_user`` against ``state`` (previous user torque), add gravity, saturate.

    limits = [tau_max (7), dtau_max]; writes the total torque to out[:7], updates state.
    Returns True if all outputs are finite.
    """
    dmax = limits[7]
    ok = True
    for i in range(7):
        du = tau_user[i] - state[i]
        if du > dmax:
            du = dmax
        elif du < -dmax:
            du = -dmax
        t = state[i] + du + grav[i]
        lim = limits[i]
        if t > lim:
            t = lim
        elif t < -lim:
            t = -lim
        out[i] = t
        state[i] = t - grav[i]
        if not math.isfinite(t):
            ok = False
    return ok


@numba.njit(cache=True)
def _impedance_kernel(
    J, Mu, nle, grav, jdqd, H, q, qd, target, K, D, nullspace, limits, params, state, out, work
):  # pragma: no cover - numba
    """One step of the eq. 3 controller. See the module docstring for the equations.

    J (6,7) world-aligned TCP Jacobian; Mu (7,7) mass matrix, upper triangle valid; nle (7)
    C qd + g; grav (7) g; jdqd (6) Jdot qd; H (4,4) homogeneous TCP pose; q, qd (7).
    target = [p_d (3), quat_d wxyz (4), v_d (6), a_d (6)]; K, D (6,6);
    nullspace = [q_0 (7), K_0 diag (7), D_0 diag (7)]; limits = [tau_max (7), dtau_max];
    params = [coriolis (0/1), lambda_reg]; state (7) previous user torque (in/out);
    out = [tau (7), F (6), e (6), xdot (6)]; work: scratch (>= 200).
    Returns True if the torque is finite.
    """
    coriolis = params[0] != 0.0
    reg = params[1]
    L = work[0:49].reshape((7, 7))
    X = work[49:91].reshape((7, 6))
    A = work[91:127].reshape((6, 6))
    Lam = work[127:163].reshape((6, 6))
    quat = work[163:167]
    u = work[167:173]
    fvec = work[173:179]
    tau = work[179:186]
    tmp7 = work[186:193]
    y6 = work[193:199]
    F = out[7:13]
    e = out[13:19]
    xdot = out[19:25]

    # Pose error (log map) and twist error.
    mat2quat(H, quat)
    for i in range(3):
        e[i] = target[i] - H[i, 3]
    _quat_err(target[3:7], quat, e[3:6])
    for i in range(6):
        s = 0.0
        for j in range(7):
            s += J[i, j] * qd[j]
        xdot[i] = s

    # Cholesky of M (lower L, M = L L^T), M[i, j] = Mu[min, max].
    for i in range(7):
        for j in range(i + 1):
            s = Mu[j, i]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
        for j in range(i + 1, 7):
            L[i, j] = 0.0
    # X = M^-1 J^T (7x6).
    for c in range(6):
        for i in range(7):
            s = J[c, i]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(6, -1, -1):
            s = X[i, c]
            for k in range(i + 1, 7):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    # A = J M^-1 J^T + reg I; Lambda = A^-1 by Cholesky (A overwritten by its factor).
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(7):
                s += J[i, k] * X[k, j]
            A[i, j] = s
        A[i, i] += reg
    for i in range(6):
        for j in range(i + 1):
            s = 0.5 * (A[i, j] + A[j, i]) if i != j else A[i, i]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            if i == j:
                A[i, i] = math.sqrt(s)
            else:
                A[i, j] = s / A[j, j]
    for c in range(6):
        for i in range(6):
            s = 1.0 if i == c else 0.0
            for k in range(i):
                s -= A[i, k] * Lam[k, c]
            Lam[i, c] = s / A[i, i]
        for i in range(5, -1, -1):
            s = Lam[i, c]
            for k in range(i + 1, 6):
                s -= A[k, i] * Lam[k, c]
            Lam[i, c] = s / A[i, i]

    # u = a_d - Jdot qd (with Omega) or a_d (without). fvec = K e + D (v_d - xdot) + Lambda u.
    for i in range(6):
        u[i] = target[13 + i] - (jdqd[i] if coriolis else 0.0)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += K[i, j] * e[j] + D[i, j] * (target[7 + j] - xdot[j]) + Lam[i, j] * u[j]
        fvec[i] = s
    # tau = J^T fvec
    for j in range(7):
        s = 0.0
        for i in range(6):
            s += J[i, j] * fvec[i]
        tau[j] = s
    # Null-space posture torque tau_0, projected by N^T = I - J^T Lambda J M^-1
    # = I - J^T Lambda X^T.
    for j in range(7):
        tmp7[j] = nullspace[7 + j] * (nullspace[j] - q[j]) - nullspace[14 + j] * qd[j]
    for i in range(6):  # y6 = X^T tau_0 (= J M^-1 tau_0)
        s = 0.0
        for j in range(7):
            s += X[j, i] * tmp7[j]
        y6[i] = s
    for i in range(6):  # u = Lambda y6 (= Jbar^T tau_0)
        s = 0.0
        for j in range(6):
            s += Lam[i, j] * y6[j]
        u[i] = s
    for j in range(7):
        s = tmp7[j]
        for i in range(6):
            s -= J[i, j] * u[i]
        tau[j] += s
    # Coriolis: J^T (Jbar^T C qd) from Omega plus its null-space part N^T C qd sum to C qd.
    if coriolis:
        for j in range(7):
            tau[j] += nle[j] - grav[j]
    # Report the paper's F = K e + D edot + Lambda a_d + Omega,
    # Omega = Jbar^T C qd - Lambda Jdot qd.
    if coriolis:
        for j in range(7):
            tmp7[j] = nle[j] - grav[j]
        for i in range(6):
            s = 0.0
            for j in range(7):
                s += X[j, i] * tmp7[j]
            y6[i] = s
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += Lam[i, j] * y6[j]
            F[i] = fvec[i] + s
    else:
        for i in range(6):
            F[i] = fvec[i]
    return _limit_torque(tau, grav, limits, state, out)


# --------------------------------------------------------------------------------------------
# Controller
# --------------------------------------------------------------------------------------------


class CartesianImpedanceController:
    """Cartesian impedance controller of paper eq. 3 / eq. 8 on R^3 x S^3 (see module docstring).

    Parameters
    ----------
    kinematics:
        The controller's model of the robot (Pinocchio); J, M, Lambda, Omega and g come from it.
    dt:
        Control period [s] (1 kHz: 1e-3), used by the torque-rate limit.
    K, D:
        Initial stiffness (6x6 SPD, N/m and Nm/rad; default :data:`DEFAULT_STIFFNESS`) and
        damping (6x6 symmetric PSD; default: the damping rule of the module docstring, modal
        critical damping w.r.t. this model's ``Lambda(q)``).
    damping_ratio, damping_refresh:
        ``zeta`` of the damping rule (1: critical) and the period [s] at which it re-reads
        ``Lambda`` at constant ``K`` (default :data:`DAMPING_REFRESH`).
    q_null, nullspace_stiffness, nullspace_damping:
        Posture of the null-space task (default :data:`lfd.sim.robot.Q_HOME`), its joint
        stiffness [Nm/rad] (scalar or 7) and damping [Nm s/rad] (default ``2 sqrt(stiffness)``).
    coriolis:
        Include ``Omega`` (task-space Coriolis and ``-Lambda Jdot qdot``) and the null-space
        Coriolis compensation; ``False`` drops both (``F = K e + D edot + Lambda xd_ddot``).
    torque_limits, torque_rate_limit:
        Saturation [Nm] (7) and rate limit [Nm/s] (Franka: 87/12 Nm, 1000 Nm/s).
    lambda_reg:
        Regulariser of ``Lambda^-1 = J M^-1 J^T + lambda_reg I`` (singularity robustness).
    friction:
        The controller's model of the joint friction (:class:`lfd.sim.robot.JointFriction`) or
        ``None`` (default: none). Its torque ``tau_f(qdot)`` is fed forward like gravity (added
        after the rate limit, before the saturation): ``tau = ... + g(q) + tau_f(qdot)``. Not in
        teaching mode.

    The target is held until the next :meth:`set_target`; :meth:`torque` is called once per
    control period with the measured joint state.
    """

    def __init__(
        self,
        kinematics: PinocchioPanda,
        dt: float = 1e-3,
        *,
        K: np.ndarray | Sequence[float] = DEFAULT_STIFFNESS,
        D: np.ndarray | Sequence[float] | None = None,
        q_null: Sequence[float] | np.ndarray = Q_HOME,
        nullspace_stiffness: float | Sequence[float] = DEFAULT_NULLSPACE_STIFFNESS,
        nullspace_damping: float | Sequence[float] | None = None,
        coriolis: bool = True,
        torque_limits: Sequence[float] | np.ndarray = TORQUE_LIMITS,
        torque_rate_limit: float = TORQUE_RATE_LIMIT,
        lambda_reg: float = 1e-6,
        damping_ratio: float = 1.0,
        damping_refresh: float = DAMPING_REFRESH,
        friction: JointFriction | None = None,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        limits = check_vec(torque_limits, 7, "torque_limits")
        if np.any(limits <= 0):
            raise ValueError("torque_limits must be positive")
        if not (np.isfinite(torque_rate_limit) and torque_rate_limit > 0):
            raise ValueError(f"torque_rate_limit must be positive, got {torque_rate_limit}")
        if not (np.isfinite(lambda_reg) and lambda_reg >= 0):
            raise ValueError(f"lambda_reg must be >= 0, got {lambda_reg}")
        if not (np.isfinite(damping_ratio) and damping_ratio >= 0):
            raise ValueError(f"damping_ratio must be >= 0, got {damping_ratio}")
        if not (np.isfinite(damping_refresh) and damping_refresh > 0):
            raise ValueError(f"damping_refresh must be positive, got {damping_refresh}")
        self.kin = kinematics
        self.friction = friction
        self._g_f = np.zeros(7)  # g + tau_f and nle + tau_f (with a friction model)
        self._nle_f = np.zeros(7)
        self.model = kinematics.model
        self.data = self.model.createData()
        self.frame = kinematics.tcp_frame
        self.dt = float(dt)
        self._limits = np.concatenate([limits, [torque_rate_limit * dt]])
        self._params = np.array([1.0 if coriolis else 0.0, float(lambda_reg)])
        self._zeta = float(damping_ratio)
        #: control steps between two refreshes of the damping rule at constant K
        self._refresh_steps = max(1, int(round(damping_refresh / dt)))
        self._since_refresh = 0
        self._auto_damping = False  # D follows the damping rule (no explicit D)
        self._lam_valid = False  # the kernel's Lambda (work[127:163]) is of a control step
        self._state = np.zeros(7)
        self._out = np.zeros(25)
        self._work = np.zeros(200)
        self._target = np.zeros(19)
        self._target[3] = 1.0
        self._K = np.zeros((6, 6))
        self._D = np.zeros((6, 6))
        self._K_src: np.ndarray | None = None
        self._null = np.zeros(21)
        self._null[:7] = check_vec(q_null, 7, "q_null")
        self._teach = False
        self._teach_damping = np.zeros(7)
        self._user = np.zeros(7)
        self._zeros7 = np.zeros(7)
        self.set_nullspace(q_null, nullspace_stiffness, nullspace_damping)
        self.set_stiffness(K, D)
        self._has_target = False

    # -- configuration --------------------------------------------------------------------

    def set_stiffness(self, K, D=None) -> None:
        """Set stiffness ``K`` (6x6 SPD, or 6-vector diagonal) and damping ``D``.

        ``D`` (symmetric PSD) defaults to the damping rule (module docstring: modal critical
        damping w.r.t. ``Lambda`` of the latest control step, refreshed every
        ``damping_refresh``). Without ``D``, an unchanged ``K`` (equal entries) is a no-op.
        """
        Kin = np.asarray(K, dtype=float)
        src = self._K_src
        if (
            D is None
            and src is not None
            and Kin.shape == src.shape
            and _same(Kin.ravel(), src.ravel())
        ):
            return  # unchanged: no check, no damping computation
        Km = _mat6(Kin, "K")
        if D is None:
            # the damping rule; its generalised eigenvalues check that K is positive definite
            if modal_damping(Km, self._inertia(), self._zeta, self._D) <= 0.0:
                _check_spd(Km, "K")  # raises, naming K's eigenvalues
                raise ValueError("K must be symmetric positive definite")
            # D is of the latest step's Lambda: refreshed N steps after it (after the first step
            # if there was none)
            self._since_refresh = 0 if self._lam_valid else self._refresh_steps - 1
        else:
            _check_spd(Km, "K")
            Dm = _mat6(D, "D")
            _check_psd(Dm, "D")
            self._D[:] = Dm
        self._K[:] = Km
        self._auto_damping = D is None
        self._K_src = Kin.copy() if D is None else None

    def _inertia(self) -> np.ndarray:
        """``Lambda`` of the latest control step (the kernel's), or at the null-space posture
        before the first step (where the arm is started)."""
        if not self._lam_valid:
            q = self._null[:7].copy()
            J = self.kin.jacobian(q)
            A = J @ np.linalg.solve(self.kin.mass_matrix(q), J.T) + self._params[1] * np.eye(6)
            Lam = np.linalg.inv(A)
            return 0.5 * (Lam + Lam.T)
        return self._work[127:163].reshape(6, 6)

    def set_target(self, pose, twist=None, accel=None, K=None, D=None) -> None:
        """Desired TCP pose ``x_d`` (7: x, y, z, qw, qx, qy, qz), twist ``xd_dot`` and
        acceleration ``xd_ddot`` (6, world frame, linear then angular; default 0), and optionally
        new ``K`` / ``D`` (see :meth:`set_stiffness`; ``D`` alone keeps ``K``)."""
        p = check_pose(pose, "pose")
        v = np.zeros(6) if twist is None else check_vec(twist, 6, "twist")
        a = np.zeros(6) if accel is None else check_vec(accel, 6, "accel")
        if K is not None:
            self.set_stiffness(K, D)
        elif D is not None:
            Dm = _mat6(D, "D")
            _check_psd(Dm, "D")
            self._D[:] = Dm
            self._K_src = None
            self._auto_damping = False
        self._target[:7] = p
        self._target[7:13] = v
        self._target[13:19] = a
        self._has_target = True

    def set_nullspace(self, q_null=None, stiffness=None, damping=None) -> None:
        """Null-space posture ``q_0`` (7), stiffness ``K_0`` [Nm/rad] and damping ``D_0``
        [Nm s/rad] (scalars or 7-vectors; damping defaults to ``2 sqrt(K_0)``)."""
        if q_null is not None:
            self._null[:7] = check_vec(q_null, 7, "q_null")
        if stiffness is not None:
            k = np.broadcast_to(np.asarray(stiffness, dtype=float), (7,))
            if not np.all(np.isfinite(k)) or np.any(k < 0):
                raise ValueError(f"nullspace stiffness must be >= 0, got {stiffness}")
            self._null[7:14] = k
            if damping is None:
                self._null[14:21] = 2.0 * np.sqrt(k)
        if damping is not None:
            d = np.broadcast_to(np.asarray(damping, dtype=float), (7,))
            if not np.all(np.isfinite(d)) or np.any(d < 0):
                raise ValueError(f"nullspace damping must be >= 0, got {damping}")
            self._null[14:21] = d

    def set_teaching(self, enabled: bool, damping: float | Sequence[float] = 0.0) -> None:
        """Teaching mode on/off: ``tau = g(q) - damping * qdot`` (kinesthetic guidance).

        Leaving teaching mode does not move the target: call :meth:`set_target` (e.g. with the
        current pose, see :meth:`lfd.sim.world.World.hold`) before the next impedance step.
        """
        d = np.broadcast_to(np.asarray(damping, dtype=float), (7,))
        if not np.all(np.isfinite(d)) or np.any(d < 0):
            raise ValueError(f"teaching damping must be >= 0, got {damping}")
        self._teach = bool(enabled)
        self._teach_damping[:] = d
        if not enabled:
            self._has_target = False

    def reset(self) -> None:
        """Forget the torque-rate limiter state and the target (call after a simulation reset);
        the damping rule re-reads ``Lambda`` at the next step (the configuration jumped)."""
        self._state[:] = 0.0
        self._has_target = False
        self._since_refresh = self._refresh_steps - 1

    # -- state --------------------------------------------------------------------------

    @property
    def teaching(self) -> bool:
        return self._teach

    @property
    def K(self) -> np.ndarray:
        return self._K.copy()

    @property
    def D(self) -> np.ndarray:
        return self._D.copy()

    @property
    def target_pose(self) -> np.ndarray:
        return self._target[:7].copy()

    @property
    def task_force(self) -> np.ndarray:
        """The paper's ``F`` (eq. 3) of the last impedance step, world frame (6,)."""
        return self._out[7:13].copy()

    @property
    def pose_error(self) -> np.ndarray:
        """``Log_x(x_d)`` of the last impedance step (6,: m and rad, world frame)."""
        return self._out[13:19].copy()

    @property
    def last_torque(self) -> np.ndarray:
        return self._out[:7].copy()

    # -- the control law ----------------------------------------------------------------

    def torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joint torques (7,) for the measured ``q``, ``qd`` (no copy: a view of an internal
        buffer, valid until the next call). Raises ``RuntimeError`` on a non-finite result."""
        model, data = self.model, self.data
        if self._teach:
            g = pin.computeGeneralizedGravity(model, data, q)
            np.multiply(self._teach_damping, qd, out=self._user)
            np.negative(self._user, out=self._user)
            ok = _limit_torque(self._user, g, self._limits, self._state, self._out)
        else:
            if not self._has_target:
                raise RuntimeError("no impedance target: call set_target() first")
            pin.computeAllTerms(model, data, q, qd)
            fid = self.frame
            pin.updateFramePlacement(model, data, fid)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            jdqd = pin.getFrameClassicalAcceleration(
                model, data, fid, pin.LOCAL_WORLD_ALIGNED
            ).vector
            nle, grav = data.nle, data.g
            if self.friction is not None:
                # fed forward with gravity: nle - g (the Coriolis terms) is unchanged
                tf = self.friction(qd)
                np.add(grav, tf, out=self._g_f)
                np.add(nle, tf, out=self._nle_f)
                nle, grav = self._nle_f, self._g_f
            ok = _impedance_kernel(
                J,
                data.M,
                nle,
                grav,
                jdqd,
                data.oMf[fid].homogeneous,
                q,
                qd,
                self._target,
                self._K,
                self._D,
                self._null,
                self._limits,
                self._params,
                self._state,
                self._out,
                self._work,
            )
            self._lam_valid = True
            # the damping rule's refresh at constant K, with this step's Lambda (from the next
            # step on; outside the kernel, which stays free of allocation)
            self._since_refresh += 1
            if self._auto_damping and self._since_refresh >= self._refresh_steps:
                modal_damping(self._K, self._work[127:163].reshape(6, 6), self._zeta, self._D)
                self._since_refresh = 0
        if not ok:
            raise RuntimeError(
                f"impedance controller produced a non-finite torque at q={q}, qd={qd}"
            )
        return self._out[:7]
