"""Per-component stiffness of the attractor model (paper Sec. V-A.2, eqs. 6-7).

For component ``k`` and demonstration ``m`` the paper's accumulated residual (eq. 6) is, on
R^3 x S^3 (Sec. V-A.3: pose differences become logarithmic maps)::

    eps_m = sum_t p_{t,k} ( Log_{x_t}(mu_{k,m}) - S_k u_t ),   u_t = K_d xd_t + xdd_t - f_t

with ``S_k = K_k^-1`` the compliance to optimise (the residual is affine in it, so the problem is
convex), ``p_{t,k}`` the responsibilities of the attractor model (a by-product of EM), and
``mu_{k,m}`` the global mean of component ``k`` **for demonstration m's frames** (the product of
Gaussians over frames depends on the frames, which differ between demonstrations; see the
book's Implementation notes). ``u_t`` is :func:`lfd.attractor.control_input`; the damping stays
fixed, as in the paper. If ``mu_{k,m}`` is an attractor pose of the virtual system of eq. 5,
every term vanishes for the true compliance: ``Log_{x_t}(y) = K^-1 u_t``.

Two objectives (``objective=``):

``"paper"``
    eq. 7 literally: ``min || sum_m eps_m ||_2``. It is one 6-vector equation for the 12 unknowns
    of the two symmetric 3x3 blocks, so its minimisers form a whole set whenever the summed
    residual can be made zero; the solver returns one point of it, and positive and negative
    residuals of different time steps cancel. Clarabel (interior point) lands near the centre of
    that set: only one direction per block is set by the data, the other two stiffness
    eigenvalues come out near the middle of the compliance bounds, ``2 / (1/K_min + 1/K_max)``
    (98 N/m and 9.8 Nm/rad for the default bounds), whatever the demonstrated stiffness.
    Well-posed only when each block is 1x1 (``Euclidean(1)``) or when the bounds bind. Kept for
    the ablation; do not use it to learn a skill.
``"wls"`` (default)
    weighted least squares ``min sum_m sum_t p_{t,k} || Log_{x_t}(mu_{k,m}) - S_k u_t ||^2``,
    the sum of the squared residuals of eq. 6 term by term. Strictly convex (unique) as soon as
    the control inputs ``u_t`` seen by component ``k`` span each block's 3 dimensions (in free
    space or against a rigid surface they do not, and the data say little about ``K``; the
    bounds then decide, see the book's Implementation notes). :attr:`StiffnessResult.excitation`
    reports it.

Constraints (both objectives): ``S_k = blkdiag(S_trans, S_rot)``, each block a full symmetric
3x3 matrix with ``K_max^-1 I <= S_block <= K_min^-1 I``, i.e. every eigenvalue of the stiffness
block ``K_block = S_block^-1`` lies in ``[K_min, K_max]`` (matrix inversion reverses the
Loewner order). This implies the paper's ``K_k >= 0`` and keeps ``K_k`` invertible and
executable. Defaults (:class:`StiffnessBounds`): translation 50..3000 N/m, rotation 5..300 Nm/rad.
The upper values are the Franka Panda's default Cartesian impedance (libfranka's examples set
``setCartesianImpedance({3000, 3000, 3000, 300, 300, 300})``); the lower values keep the arm from
being so soft that model errors and friction dominate the tracking.

Blocks and units. Because ``S_k`` and its bounds are block-diagonal, the translational (m) and
rotational (rad) residuals decouple: each objective's minimisers are the product of the two
blocks' minimisers, so mixing metres and radians in one norm does not change the result. We use
this to scale each block separately for the solver.

Sensitivity (``tests/test_stiffness.py`` checks it on data that obey the model exactly). With
one-hot responsibilities the stiffness comes back to solver precision. Soft responsibilities at
component boundaries attribute samples driven by one attractor (and stiffness) to the neighbour,
where the residual is of the order of the deflection times the ratio of the two stiffnesses: the
error grows with the share of hand-over samples in a component (short components at a low
sample rate), and finite-difference velocities and accelerations add to it. The fixed damping
``K_d = 40`` also makes the virtual system overdamped for soft components (time constant
``K_d / K``: 0.5 s at 80 Nm/rad), so short contacts barely deflect it and excite ``K`` little.

What the residual cannot see (a known limitation, not a remedy). Eq. 6 is a *pose* residual
regressed on the input ``u``: the compliance is the slope of the poses on the inputs. Where the
pose varies while the input does not, e.g. a part that the environment turns about an axis the
demonstrator holds loosely, under a near-zero torque, no compliance explains the variation
(``S (u_t - ubar)`` stays zero for every ``S``), so that direction is left to the prior or
the bounds; the evidence of softness lies only in the converse reading, that a stiffness
``K`` would have shown a wrench ``K Log_x(mu)`` for the deflection seen, i.e. in the
equation-error (wrench) residual ``K Log_{x_t}(mu) - u_t``, and, with self-consistent means
(:mod:`lfd.skill`), the spread *between* the demonstrations about a common mean is removed
before the regression. Moreover ``u`` carries the motion terms of eq. 5's virtual system, a
unit inertia (1 kg m^2) with ``K_d = 40`` Nms/rad: an environment-driven turn at ``omega``
"needs" ``K_d omega + omega'`` there, orders of magnitude more than a wrist's real inertia and
damping need, so about such an axis the fitted slope relates the pose to these terms and not
to the measured torque.

The paper computes the attractor model with the initial gains and optimises the stiffness once,
without iterating; so does this module. Re-estimation (attractors recomputed with the learned
compliance, then the stiffness again, until a fixed number of iterations) is the caller's:
:class:`lfd.skill.ForcefulSkill` (``attractor_iterations``).

MAP prior (``prior=StiffnessPrior(...)``, wls only). Directions that the data do not excite
(free space, a steady push) should be decided by a stated prior, not by an accident of the
regression or by the bounds. The prior adds ``lambda_kb ||S_kb - S0_b||_F^2`` to the wls
objective, ``S0_b = I / K0_b`` (default the robot's default stiffness, 400 N/m and 40 Nm/rad)
and ``lambda_kb = w_k var_b`` with ``w_k`` the component's weight: it counts as much as inputs
of variance ``var_b`` (N^2, Nm^2) along every direction, so that along a direction whose inputs
vary by ``v`` (:attr:`StiffnessResult.excitation`) the compliance is the average
``(v c_data + var_b c0) / (v + var_b)``. The term is folded into the statistics
(``C += lambda I``, ``B += lambda S0``), so the program is the same convex SDP. The book's
Fig. 5 page (``lfd.paper.learning``) shows its effect on the dataset with the skills' default
:data:`lfd.skill.DEFAULT_PRIOR`: the stages that push or twist come out stiffer in those
directions without stage labels, while without the prior the bounds decide most directions.

Solving. One cvxpy problem (Parameters, DPP) holds **all** components and blocks; it is
compiled once per (objective, block sizes, number of components) and cached, and each call
is a single Clarabel solve (the components share no variable, so the joint minimiser is the
tuple of the per-component ones; ``tests/test_stiffness.py`` checks it against solving each
component alone). If the joint solve is not ``optimal`` the components are re-solved one by
one only to name the failing one: :class:`StiffnessError` with ``.component``; there is no
fallback to another method. One joint solve is faster than one solve per component (each
Clarabel call has a fixed overhead); compiling the program costs once per process
(:attr:`StiffnessResult.build_time`; ``lfd bench`` times both).

Computation. The wls objective is reduced to sufficient statistics per component and block,
``C = sum w u u^T``, ``B = sum w e u^T``, ``c = sum w e^T e`` (``w = p_{t,k}``,
``e = Log_{x_t}(mu_{k,m})``), so that ``sum w ||e - S u||^2 = c - 2 <S, B> + tr(S C S)`` and the
SDP's size does not depend on ``T``; the paper objective needs only ``E = sum w e`` and
``U = sum w u`` (with ``centre_inputs``, ``u`` is replaced by ``u_t - ubar_{k,m}``), solved
with ``solver=cp.CLARABEL`` as described under "Solving".

The fit in pieces (:func:`optimize_stiffness` calls them in this order). Initialisation:
:func:`_check_options`, :func:`_blocks`, :func:`_validate`, :func:`_component_bounds`.
Statistics: :func:`_statistics` (compiled on R^3 x S^3, :func:`_statistics_numpy` its
reference), :func:`_check_weights`, :func:`_add_prior`. The SDP per component (eq. 7):
:func:`_solve_sdp` (:func:`_normalised_data`, the cached :class:`_Program`,
:func:`_into_bounds`), then :func:`_stiffness_from_compliance`. Evaluation (eq. 6):
:func:`_evaluate`, :func:`_prior_value`, :func:`_excitation`. There is no convergence loop here
(see the paragraph on iterating above).
"""

from __future__ import annotations

import math
import threading
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import clarabel
import cvxpy as cp
import numba
import numpy as np

from lfd._qkernels import pose_exp, pose_log
from lfd.attractor import control_input
from lfd.manifolds import R3S3, Euclidean, Manifold

__all__ = [
    "StiffnessBounds",
    "StiffnessPrior",
    "StiffnessResult",
    "StiffnessError",
    "optimize_stiffness",
    "reset_solvers",
    "control_input",
    "sufficient_statistics",
    "karcher_means",
    "OBJECTIVES",
]

#: The objectives of :func:`optimize_stiffness`.
OBJECTIVES = ("wls", "paper")

# Relative slack on the eigenvalue bounds accepted from the solver (interior-point tolerance);
# eigenvalues within it are clipped onto the bound, beyond it the solve is refused.
_BOUND_SLACK = 1e-6
# Responsibilities may exceed [0, 1] by this much (round-off of a normalisation).
_RESP_TOL = 1e-9


class StiffnessError(RuntimeError):
    """The stiffness of a component could not be learned (infeasible bounds, no data, or a solve
    that did not reach ``optimal``). ``component`` and ``status`` say which and why."""

    def __init__(self, message: str, component: int | None = None, status: str | None = None):
        super().__init__(message)
        self.component = component
        self.status = status


@dataclass(frozen=True)
class StiffnessBounds:
    """Eigenvalue bounds of the stiffness blocks: ``K_min I <= K_block <= K_max I``.

    Translation in N/m, rotation in Nm/rad. Each value is a scalar (shared by all components) or
    an array with one entry per component. On ``Euclidean(n)`` (one n x n block) the
    translational bounds apply. Defaults: see the module docstring (Franka Panda).
    """

    trans_min: float | Sequence[float] | np.ndarray = 50.0
    trans_max: float | Sequence[float] | np.ndarray = 3000.0
    rot_min: float | Sequence[float] | np.ndarray = 5.0
    rot_max: float | Sequence[float] | np.ndarray = 300.0

    def __post_init__(self):
        for name in ("trans_min", "trans_max", "rot_min", "rot_max"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.ndim > 1:
                raise ValueError(f"StiffnessBounds.{name}: expected a scalar or a 1-D array")
            if not (np.isfinite(v).all() and (v > 0).all()):
                raise ValueError(
                    f"StiffnessBounds.{name}: stiffness bounds must be finite and > 0, got {v}"
                )

    def resolve(self, n_components: int, kinds: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Per-component bounds ``(K_min, K_max)``, each of shape ``(n_components, len(kinds))``."""
        cols_min, cols_max = [], []
        for kind in kinds:
            pre = "trans" if kind == "translational" else "rot"
            for name, cols in ((f"{pre}_min", cols_min), (f"{pre}_max", cols_max)):
                v = np.asarray(getattr(self, name), dtype=float)
                if v.ndim == 1 and v.shape[0] != n_components:
                    raise ValueError(
                        f"StiffnessBounds.{name}: {v.shape[0]} values for {n_components} components"
                    )
                cols.append(np.broadcast_to(v, (n_components,)))
        return np.stack(cols_min, axis=1), np.stack(cols_max, axis=1)


@dataclass(frozen=True)
class StiffnessPrior:
    """MAP prior of the compliance (wls objective): the term ``lambda_kb ||S_kb - S0_b||_F^2``.

    ``S0_b = I / K0_b`` is the prior compliance of block ``b`` (``K_trans`` N/m, ``K_rot``
    Nm/rad, isotropic) and ``lambda_kb = w_k * var_b`` with ``w_k = sum_m sum_t p_{t,k}`` the
    component's number of samples and ``var_b`` the **prior input variance** (``var_trans``
    N^2, ``var_rot`` Nm^2). Along a direction ``d`` in which the component's inputs have
    variance ``v = d^T (C_k / w_k) d`` (:attr:`StiffnessResult.excitation`), the 1-D solution
    is the average ``c = (v c_data + var_b / K0_b) / (v + var_b)`` of the data's compliance and
    the prior's: the data decide where their input varies by more than ``sqrt(var_b)``, the
    prior where it varies less. The objective stays a convex SDP in ``S``.
    """

    K_trans: float = 400.0
    K_rot: float = 40.0
    var_trans: float = 1.0
    var_rot: float = 1.0

    def __post_init__(self):
        for name in ("K_trans", "K_rot"):
            v = getattr(self, name)
            if not (np.isscalar(v) and np.isfinite(v) and v > 0):
                raise ValueError(f"StiffnessPrior.{name}: expected a finite stiffness > 0, "
                                 f"got {v!r}")
        for name in ("var_trans", "var_rot"):
            v = getattr(self, name)
            if not (np.isscalar(v) and np.isfinite(v) and v >= 0):
                raise ValueError(f"StiffnessPrior.{name}: expected a finite variance >= 0, "
                                 f"got {v!r}")

    def block(self, kind: str) -> tuple[float, float]:
        """``(K0, var)`` of the ``"translational"`` or ``"rotational"`` block."""
        if kind == "translational":
            return float(self.K_trans), float(self.var_trans)
        return float(self.K_rot), float(self.var_rot)


@dataclass
class StiffnessResult:
    """The optimised stiffness model ``{K_k}`` (paper eq. 7) and diagnostics, per component.

    Attributes
    ----------
    K, S : (n_components, d, d)
        Stiffness and compliance ``S = K^-1``, block-diagonal, symmetric positive definite.
    objective : str
        ``"wls"`` or ``"paper"``.
    objective_value : (n_components,)
        The optimised objective at the solution, in data units (``wls_value`` or ``paper_value``).
    wls_value : (n_components,)
        ``sum_m sum_t p_{t,k} ||Log_{x_t}(mu_{k,m}) - S_k u_t||^2`` (m^2 + rad^2).
    paper_value : (n_components,)
        ``||sum_m eps_m||`` of eq. 7 (m and rad in one norm, as in the paper).
    rms_residual : (n_components, n_blocks)
        ``sqrt(sum p ||r_block||^2 / sum p)`` per block: metres, then radians.
    weight : (n_components,)
        Total responsibility ``sum_m sum_t p_{t,k}`` (the number of samples it explains).
    excitation : (n_components, n_blocks, block_size)
        Eigenvalues (ascending) of the responsibility-weighted second moment of ``u`` per block
        (N^2, Nm^2). A near-zero eigenvalue means the data do not determine ``K`` in that
        direction: the optimum there is decided by the bounds (wls) or arbitrary (paper).
    status : list of str
        Solver status per component (always ``"optimal"``: anything else raised).
    solve_time, solver_time : (n_components,)
        Each component's equal share of the one joint solve (cvxpy + Clarabel) and of
        Clarabel's own time, seconds (:attr:`joint_solve_time` is the whole solve).
    setup_time, build_time, total_time : float
        Validation + statistics; building and compiling the cvxpy problem (0 when cached);
        the whole call. Seconds.
    prior, prior_weight, prior_value
        The :class:`StiffnessPrior` (or None), its weights ``lambda`` (n_components, n_blocks;
        N^2, Nm^2) and the prior term at the solution (n_components,); ``objective_value`` of
        the wls objective is ``wls_value + prior_value``.
    """

    K: np.ndarray
    S: np.ndarray
    objective: str
    objective_value: np.ndarray
    wls_value: np.ndarray
    paper_value: np.ndarray
    rms_residual: np.ndarray
    weight: np.ndarray
    excitation: np.ndarray
    status: list[str]
    solve_time: np.ndarray
    solver_time: np.ndarray
    setup_time: float
    build_time: float
    total_time: float
    block_slices: list[slice] = field(default_factory=list)
    block_kinds: list[str] = field(default_factory=list)
    K_min: np.ndarray | None = None
    K_max: np.ndarray | None = None
    prior: StiffnessPrior | None = None
    prior_weight: np.ndarray | None = None
    prior_value: np.ndarray | None = None
    joint_solve_time: float = 0.0

    @property
    def n_components(self) -> int:
        return self.K.shape[0]

    def block(self, kind: str) -> np.ndarray:
        """The ``"translational"`` or ``"rotational"`` stiffness blocks, (n_components, 3, 3)."""
        if kind not in self.block_kinds:
            raise KeyError(f"no {kind!r} block; blocks are {self.block_kinds}")
        sl = self.block_slices[self.block_kinds.index(kind)]
        return self.K[:, sl, sl]

    @property
    def K_trans(self) -> np.ndarray:
        """Translational stiffness blocks (n_components, 3, 3), N/m."""
        return self.block("translational")

    @property
    def K_rot(self) -> np.ndarray:
        """Rotational stiffness blocks (n_components, 3, 3), Nm/rad."""
        return self.block("rotational")


# ---------------------------------------------------------------------------------------------
# Block structure
# ---------------------------------------------------------------------------------------------
def _blocks(manifold: Manifold) -> tuple[list[slice], list[str]]:
    if manifold == R3S3:
        return [slice(0, 3), slice(3, 6)], ["translational", "rotational"]
    if isinstance(manifold, Euclidean):
        return [slice(0, manifold.tdim)], ["translational"]
    raise ValueError(
        f"optimize_stiffness: supported manifolds are R^3 x S^3 and R^n, not {manifold.name}"
    )


# ---------------------------------------------------------------------------------------------
# Input validation and sufficient statistics
# ---------------------------------------------------------------------------------------------
def _as_list(a, name):
    if isinstance(a, np.ndarray):
        return list(a)  # an (M, ...) array: one entry per demonstration
    if not isinstance(a, (list, tuple)):
        raise ValueError(f"{name}: expected a list with one array per demonstration")
    return list(a)


def _validate(manifold, x_list, u_list, resp_list, mu_list):
    x_list = _as_list(x_list, "x_list")
    u_list = _as_list(u_list, "u_list")
    resp_list = _as_list(resp_list, "resp_list")
    mu_list = _as_list(mu_list, "mu_list")
    M = len(x_list)
    if M == 0:
        raise ValueError("optimize_stiffness: no demonstrations given")
    for lst, name in ((u_list, "u_list"), (resp_list, "resp_list"), (mu_list, "mu_list")):
        if len(lst) != M:
            raise ValueError(f"{name}: {len(lst)} entries for {M} demonstrations in x_list")
    n_comp = None
    out = []
    for m in range(M):
        x = np.asarray(x_list[m], dtype=float)
        if x.ndim != 2 or x.shape[1] != manifold.dim or x.shape[0] < 1:
            raise ValueError(
                f"x_list[{m}]: expected shape (T, {manifold.dim}) with T >= 1, got {x.shape}"
            )
        x = manifold.check(x, f"x_list[{m}]")
        T = x.shape[0]
        u = np.asarray(u_list[m], dtype=float)
        if u.shape != (T, manifold.tdim):
            raise ValueError(f"u_list[{m}]: expected shape ({T}, {manifold.tdim}), got {u.shape}")
        u = manifold.check_tangent(u, f"u_list[{m}]")
        p = np.asarray(resp_list[m], dtype=float)
        if p.ndim != 2 or p.shape[0] != T:
            raise ValueError(f"resp_list[{m}]: expected shape ({T}, K), got {p.shape}")
        if n_comp is None:
            n_comp = p.shape[1]
            if n_comp < 1:
                raise ValueError("resp_list: at least one component is needed")
        elif p.shape[1] != n_comp:
            raise ValueError(
                f"resp_list[{m}]: {p.shape[1]} components, but resp_list[0] has {n_comp}"
            )
        if not np.isfinite(p).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(p))[0])
            raise ValueError(f"resp_list[{m}]: NaN or infinite responsibility at index {idx}")
        if (p < -_RESP_TOL).any() or (p > 1 + _RESP_TOL).any():
            idx = tuple(int(i) for i in np.argwhere((p < -_RESP_TOL) | (p > 1 + _RESP_TOL))[0])
            raise ValueError(
                f"resp_list[{m}]: responsibilities must lie in [0, 1], got {p[idx]:.6g} at {idx}"
            )
        p = np.clip(p, 0.0, 1.0)
        mu = np.asarray(mu_list[m], dtype=float)
        if mu.shape != (n_comp, manifold.dim):
            raise ValueError(
                f"mu_list[{m}]: expected the {n_comp} global means of demonstration {m}, shape "
                f"({n_comp}, {manifold.dim}), got {mu.shape}"
            )
        mu = manifold.check(mu, f"mu_list[{m}]")
        out.append((x, u, p, mu))
    return out, n_comp


def _component_inputs(u: np.ndarray, p: np.ndarray, centre: bool) -> np.ndarray:
    """The inputs each component sees, ``(T, K, d)``: ``u_t`` itself, or with ``centre`` the
    inputs minus their responsibility-weighted mean ``ubar_{k,m}`` in this demonstration
    (the self-consistent residual of :mod:`lfd.skill`; a component without weight in the
    demonstration keeps ``u_t``, its terms vanish anyway)."""
    T, K = p.shape
    uk = np.broadcast_to(u[:, None, :], (T, K, u.shape[1]))
    if not centre:
        return uk
    w = p.sum(axis=0)
    ub = (p.T @ u) / np.where(w > 0, w, 1.0)[:, None]
    return uk - ub[None]


def sufficient_statistics(
    x_list, u_list, resp_list, mu_list, *, manifold: Manifold = R3S3, centre_inputs: bool = False
) -> dict[str, np.ndarray]:
    """Responsibility-weighted statistics of eqs. 6-7 per component (inputs as in
    :func:`optimize_stiffness`, validated).

    With ``e_t = Log_{x_t}(mu_{k,m})`` and ``w = p_{t,k}``, summed over demonstrations and time:
    ``C = sum w u u^T`` (K, d, d), ``B = sum w e u^T`` (K, d, d), ``c = sum w e^T e`` (K, d) per
    tangent coordinate, ``E = sum w e`` (K, d), ``U = sum w u`` (K, d), ``weight = sum w`` (K,).
    With ``centre_inputs``, ``u`` is replaced by ``u_t - ubar_{k,m}`` (see
    :func:`optimize_stiffness`).
    """
    data, _ = _validate(manifold, x_list, u_list, resp_list, mu_list)
    return _statistics(manifold, data, centre_inputs)


def _statistics(manifold, data, centre=False):
    if manifold is R3S3:
        return _statistics_r3s3(data, centre)
    return _statistics_numpy(manifold, data, centre)


@numba.njit(cache=True)
def _input_means(u, p, centre):  # pragma: no cover - compiled
    """``ubar_{k,m}`` (K, d) of :func:`_component_inputs` (zeros without ``centre`` or weight)."""
    T, K = p.shape
    d = u.shape[1]
    ub = np.zeros((K, d))
    if not centre:
        return ub
    for k in range(K):
        w = 0.0
        for t in range(T):
            w += p[t, k]
        if w > 0.0:
            for t in range(T):
                for i in range(d):
                    ub[k, i] += p[t, k] * u[t, i]
            for i in range(d):
                ub[k, i] /= w
    return ub


@numba.njit(inline="always")
def _residual_inputs(x, mu, u, ub, e, uk):  # pragma: no cover - compiled
    """The terms of eq. 6 at one (t, k): ``e = Log_{x_t}(mu_k)``, ``uk = u_t - ubar_k``."""
    pose_log(x, mu, e)
    for i in range(6):
        uk[i] = u[i] - ub[i]


@numba.njit(cache=True)
def _stats_kernel(x, u, p, mu, centre, C, B, c, E, U, W):  # pragma: no cover - compiled
    """Adds one demonstration's statistics (see :func:`sufficient_statistics`) on R^3 x S^3,
    one pass over (t, k) without (T, K, 6) temporaries. Terms with ``p_tk = 0`` add exactly 0."""
    T, K = p.shape
    ub = _input_means(u, p, centre)
    e = np.empty(6)
    uk = np.empty(6)
    for t in range(T):
        for k in range(K):
            w = p[t, k]
            W[k] += w
            if w == 0.0:
                continue
            _residual_inputs(x[t], mu[k], u[t], ub[k], e, uk)
            for i in range(6):
                we = w * e[i]
                wu = w * uk[i]
                E[k, i] += we
                U[k, i] += wu
                c[k, i] += we * e[i]
                for j in range(6):
                    C[k, i, j] += wu * uk[j]
                    B[k, i, j] += we * uk[j]


def _statistics_r3s3(data, centre):
    K = data[0][2].shape[1]
    C, B = np.zeros((K, 6, 6)), np.zeros((K, 6, 6))
    c, E, U, W = np.zeros((K, 6)), np.zeros((K, 6)), np.zeros((K, 6)), np.zeros(K)
    for x, u, p, mu in data:
        _stats_kernel(np.ascontiguousarray(x), np.ascontiguousarray(u), np.ascontiguousarray(p),
                      np.ascontiguousarray(mu), bool(centre), C, B, c, E, U, W)
    return {"C": C, "B": B, "U": U, "c": c, "E": E, "weight": W}


def _statistics_numpy(manifold, data, centre=False):
    """:func:`_statistics` with numpy arrays (any manifold; the reference for the kernel)."""
    stats = None
    for x, u, p, mu in data:
        T, K = p.shape
        d = u.shape[1]
        e = manifold.log(x[:, None, :], mu[None, :, :])  # (T, K, d): Log_{x_t}(mu_{k,m})
        pe = p[:, :, None] * e  # (T, K, d)
        if centre:
            uk = _component_inputs(u, p, True)  # (T, K, d)
            pu = p[:, :, None] * uk
            s = {
                "C": np.einsum("tki,tkj->kij", pu, uk),
                "B": np.einsum("tki,tkj->kij", pe, uk),
                "U": pu.sum(axis=0),
            }
        else:
            uu = (u[:, :, None] * u[:, None, :]).reshape(T, d * d)
            s = {
                "C": (p.T @ uu).reshape(K, d, d),  # sum_t p_tk u_t u_t^T
                "B": (pe.reshape(T, K * d).T @ u).reshape(K, d, d),  # sum_t p_tk e_tk u_t^T
                "U": p.T @ u,  # sum_t p_tk u_t
            }
        s.update({
            "c": (pe * e).sum(axis=0),  # sum_t p_tk e_tk * e_tk (per coordinate)
            "E": pe.sum(axis=0),  # sum_t p_tk e_tk
            "weight": p.sum(axis=0),
        })
        stats = s if stats is None else {k: stats[k] + s[k] for k in stats}
    return stats


def _add_prior(stats, prior: StiffnessPrior, slices, kinds):
    """The MAP term ``lambda_kb ||S_b - S0_b||_F^2`` folded into the wls statistics: it equals
    ``tr(S (lambda I) S) - 2 <S, lambda S0> + lambda ||S0||^2``, i.e. ``C += lambda I``,
    ``B += lambda S0``, ``c += lambda s0^2`` per coordinate (``S0_b = s0 I``). Returns the new
    statistics and ``lambda`` (K, n_blocks)."""
    out = {k: v.copy() for k, v in stats.items()}
    lam = np.zeros((stats["weight"].shape[0], len(slices)))
    for b, (sl, kind) in enumerate(zip(slices, kinds, strict=True)):
        k0, var = prior.block(kind)
        lam[:, b] = var * stats["weight"]
        n = sl.stop - sl.start
        eye = np.eye(n)
        out["C"][:, sl, sl] += lam[:, b, None, None] * eye
        out["B"][:, sl, sl] += (lam[:, b] / k0)[:, None, None] * eye
        out["c"][:, sl] += (lam[:, b] / k0**2)[:, None]
    return out, lam


@numba.njit(cache=True)
def _karcher_means_kernel(x, p, min_weight, max_iter, tol):  # pragma: no cover - compiled
    """Per column ``k`` of ``p``: the weighted Karcher mean of the poses ``x`` (T, 7), as
    :func:`lfd.gaussians.weighted_mean` (start at the heaviest sample, Exp of the weighted
    mean Log until its norm is below ``tol``); ``x[0]`` for a column of weight <= min_weight."""
    T, K = p.shape
    out = np.empty((K, 7))
    lg = np.empty(6)
    delta = np.empty(6)
    mu = np.empty(7)
    nxt = np.empty(7)
    for k in range(K):
        sw = 0.0
        best = 0
        for t in range(T):
            sw += p[t, k]
            if p[t, k] > p[best, k]:
                best = t
        if not sw > min_weight:
            out[k] = x[0]
            continue
        for i in range(7):
            mu[i] = x[best, i]
        for _ in range(max_iter):
            for i in range(6):
                delta[i] = 0.0
            for t in range(T):
                w = p[t, k] / sw
                pose_log(mu, x[t], lg)
                for i in range(6):
                    delta[i] += w * lg[i]
            pose_exp(mu, delta, nxt)
            for i in range(7):
                mu[i] = nxt[i]
            nrm = 0.0
            for i in range(6):
                nrm += delta[i] * delta[i]
            if math.sqrt(nrm) < tol:
                break
        out[k] = mu
    return out


def karcher_means(x: np.ndarray, resp: np.ndarray, *, min_weight: float = 1e-9,
                  max_iter: int = 50, tol: float = 1e-12) -> np.ndarray:
    """Responsibility-weighted Karcher means (K, 7) of one demonstration's poses ``x`` (T, 7) on
    R^3 x S^3, one per column of ``resp`` (T, K): :func:`lfd.gaussians.weighted_mean` for all
    components in one compiled call; a column of total weight <= ``min_weight`` gives ``x[0]``
    (its terms in eq. 6 vanish)."""
    x = np.ascontiguousarray(x, dtype=float)
    p = np.ascontiguousarray(resp, dtype=float)
    if x.ndim != 2 or x.shape[1] != 7 or p.ndim != 2 or p.shape[0] != x.shape[0]:
        raise ValueError(f"karcher_means: expected x (T, 7) and resp (T, K), got {x.shape}, "
                         f"{p.shape}")
    return _karcher_means_kernel(x, p, float(min_weight), int(max_iter), float(tol))


# ---------------------------------------------------------------------------------------------
# The convex programs, built once (DPP) and cached
# ---------------------------------------------------------------------------------------------
class _Program:
    """One cvxpy problem per (objective, block sizes, number of components): all components and
    blocks in one problem, so that a learning is a single Clarabel call.

    Variables are scaled compliance blocks ``St_kb = S_kb / s_kb`` with ``s_kb = sqrt(lo hi)``
    (geometric middle of the compliance bounds), so the feasible set is
    ``lo/s I <= St_kb <= hi/s I`` around 1, and each (component, block) term is normalised to
    unit size. The objective is the sum of the components' objectives (wls: sums of squares;
    paper: one norm per component); the terms share no variable, so the joint minimiser is the
    tuple of the separate ones, and scaling a term by a positive factor changes no minimiser.
    """

    def __init__(self, objective: str, sizes: tuple[int, ...], n_comp: int):
        t0 = time.perf_counter()
        self.objective = objective
        self.sizes = sizes
        self.n_comp = n_comp
        nb = len(sizes)
        self.St = [[cp.Variable((n, n), symmetric=True, name=f"S{k}_{b}")
                    for b, n in enumerate(sizes)] for k in range(n_comp)]
        self.lo = [[cp.Parameter(nonneg=True, name=f"lo{k}_{b}") for b in range(nb)]
                   for k in range(n_comp)]
        self.hi = [[cp.Parameter(nonneg=True, name=f"hi{k}_{b}") for b in range(nb)]
                   for k in range(n_comp)]
        cons = []
        for k in range(n_comp):
            for St, lo, hi, n in zip(self.St[k], self.lo[k], self.hi[k], sizes, strict=True):
                cons += [St - lo * np.eye(n) >> 0, hi * np.eye(n) - St >> 0]
        terms = []
        if objective == "wls":
            # sum_kb ( ||St_kb L_kb||_F^2 - 2 <St_kb, B_kb> ),  L L^T = C (normalised)
            self.L = [[cp.Parameter((n, n), name=f"L{k}_{b}") for b, n in enumerate(sizes)]
                      for k in range(n_comp)]
            self.B = [[cp.Parameter((n, n), name=f"B{k}_{b}") for b, n in enumerate(sizes)]
                      for k in range(n_comp)]
            for k in range(n_comp):
                terms += [cp.sum_squares(St @ L) - 2 * cp.sum(cp.multiply(St, B))
                          for St, L, B in zip(self.St[k], self.L[k], self.B[k], strict=True)]
        elif objective == "paper":
            # sum_k || stack_b (E_kb - St_kb U_kb) ||_2
            self.E = [[cp.Parameter(n, name=f"E{k}_{b}") for b, n in enumerate(sizes)]
                      for k in range(n_comp)]
            self.U = [[cp.Parameter(n, name=f"U{k}_{b}") for b, n in enumerate(sizes)]
                      for k in range(n_comp)]
            for k in range(n_comp):
                residual = [E - St @ U
                            for St, E, U in zip(self.St[k], self.E[k], self.U[k], strict=True)]
                terms.append(cp.norm(cp.hstack(residual), 2))
        else:  # pragma: no cover - checked by the caller
            raise ValueError(objective)
        self.problem = cp.Problem(cp.Minimize(cp.sum(cp.hstack(terms))), cons)
        if not self.problem.is_dpp():  # pragma: no cover - a programming error
            raise RuntimeError("stiffness program is not DPP")
        self.lock = threading.Lock()
        self.compiled = False
        # The next solve sets up its Clarabel solver afresh (see reset_solvers) instead of
        # updating the data of the previous one (cvxpy's warm start), whose result can differ
        # from a fresh solver's in the last digits and, for the paper's ill-posed objective,
        # in which of its many minimisers it returns.
        self.fresh = True
        # Clarabel settings ever changed through ``solver_options``. cvxpy re-uses the cached
        # Clarabel solver between solves of a parametrised problem and only overwrites the
        # settings it is given, so a changed setting would leak into later calls: we pass the
        # default value for every key changed before.
        self.touched: set[str] = set()
        self.build_time = time.perf_counter() - t0

    def options(self, user: dict) -> dict:
        """Clarabel options for one solve: defaults for previously changed keys, then ``user``."""
        self.touched |= set(user)
        defaults = clarabel.DefaultSettings()
        opts = {key: getattr(defaults, key) for key in self.touched if hasattr(defaults, key)}
        opts.update(user)
        return opts

    def set_parameters(self, data, comps: Sequence[int], lo, hi, scale):
        """Load the normalised data and bounds of components ``comps`` into the program's slots
        ``0 .. len(comps) - 1``."""
        for j, k in enumerate(comps):
            for b, blk in enumerate(data):
                self.lo[j][b].value = lo[k, b] / scale[k, b]
                self.hi[j][b].value = hi[k, b] / scale[k, b]
                if self.objective == "wls":
                    self.L[j][b].value = blk["L"][k]
                    self.B[j][b].value = blk["B"][k]
                else:
                    self.E[j][b].value = blk["E"][k]
                    self.U[j][b].value = blk["U"][k]

    def solve(self, opts: dict) -> tuple[str, float, float, str | None]:
        """One Clarabel call: (status, wall time, Clarabel's time, solver error or None)."""
        t0 = time.perf_counter()
        err = None
        try:
            with warnings.catch_warnings():
                # cvxpy warns "Solution may be inaccurate"; we raise on any non-optimal status
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=cp.CLARABEL, warm_start=not self.fresh, **opts)
            self.fresh = False
        except cp.error.SolverError as exc:
            err = str(exc)
        dt = time.perf_counter() - t0
        self.compiled = True
        if err is not None:
            return "solver_error", dt, np.nan, err
        st = self.problem.solver_stats
        return self.problem.status, dt, np.nan if st.solve_time is None else st.solve_time, None


_PROGRAMS: dict[tuple[str, tuple[int, ...], int], _Program] = {}
_PROGRAMS_LOCK = threading.Lock()


def reset_solvers() -> None:
    """Make the next solve of every cached program set up its Clarabel solver afresh.

    Within one learning the programs' later solves update the solver's data (fast); across
    learnings that would make a result depend on what the process solved before (a worker
    that learned another skill first would return other stiffnesses). A learning
    (:meth:`lfd.skill.ForcefulSkill.fit`) calls this first, so that every learning gives what
    it gives in a fresh process, whatever ran before it.
    """
    with _PROGRAMS_LOCK:
        programs = list(_PROGRAMS.values())
    for prog in programs:
        with prog.lock:
            prog.fresh = True


def _program(objective: str, sizes: tuple[int, ...], n_comp: int) -> _Program:
    key = (objective, sizes, n_comp)
    with _PROGRAMS_LOCK:
        if key not in _PROGRAMS:
            _PROGRAMS[key] = _Program(objective, sizes, n_comp)
        return _PROGRAMS[key]


def _normalised_data(objective: str, stats, slices, scale) -> list[dict[str, np.ndarray]]:
    """Each block's data for the scaled program, for all components at once.

    With ``S_b = s_b St_b`` the wls terms become ``s^2 tr(St C St) - 2 s <St, B>`` and the paper
    residual ``E - s St U``; each block is divided by its own positive factor ``nu`` (the largest
    of its data terms), which leaves the minimisers unchanged and the data of size 1.
    """
    out = []
    for b, sl in enumerate(slices):
        s = scale[:, b]
        if objective == "wls":
            C = stats["C"][:, sl, sl]
            B = stats["B"][:, sl, sl]
            B = 0.5 * (B + np.swapaxes(B, -1, -2))  # <S, B> = <S, sym(B)> for symmetric S
            nu = np.maximum(
                s * s * np.trace(C, axis1=-2, axis2=-1), s * np.linalg.norm(B, axis=(-2, -1))
            )
            nu = np.where(nu > 0, nu, 1.0)
            Cn = 0.5 * (C + np.swapaxes(C, -1, -2)) * (s * s / nu)[:, None, None]
            lam, V = np.linalg.eigh(Cn)
            L = V * np.sqrt(np.clip(lam, 0.0, None))[:, None, :]  # L L^T = Cn (also if singular)
            out.append({"L": L, "B": B * (s / nu)[:, None, None]})
        else:
            E = stats["E"][:, sl]
            U = stats["U"][:, sl]
            nu = np.maximum(np.linalg.norm(E, axis=-1), s * np.linalg.norm(U, axis=-1))
            nu = np.where(nu > 0, nu, 1.0)
            out.append({"E": E / nu[:, None], "U": U * (s / nu)[:, None]})
    return out


# ---------------------------------------------------------------------------------------------
# The optimiser
# ---------------------------------------------------------------------------------------------
def optimize_stiffness(
    x_list: Sequence[np.ndarray],
    u_list: Sequence[np.ndarray],
    resp_list: Sequence[np.ndarray],
    mu_list: Sequence[np.ndarray],
    *,
    objective: str = "wls",
    bounds: StiffnessBounds | None = None,
    prior: StiffnessPrior | None = None,
    centre_inputs: bool = False,
    manifold: Manifold = R3S3,
    min_weight: float = 1e-6,
    solver_options: dict | None = None,
) -> StiffnessResult:
    """Optimise the stiffness of every component of the attractor model (paper eqs. 6-7).

    Parameters
    ----------
    x_list : M arrays (T_m, 7)
        Demonstrated poses ``x_t`` (R^3 x S^3; ``(T_m, n)`` on ``Euclidean(n)``).
    u_list : M arrays (T_m, 6)
        ``u_t = K_d xd_t + xdd_t - f_t`` (:func:`control_input`, the same ``K_d`` as for the
        attractors).
    resp_list : M arrays (T_m, K)
        Responsibilities ``p_{t,k}`` in [0, 1] (rows need not sum to 1).
    mu_list : M arrays (K, 7)
        Global means of the components for each demonstration's frames, ``mu_{k,m}``.
    objective : ``"wls"`` (default) or ``"paper"``
        See the module docstring.
    bounds : StiffnessBounds
        Eigenvalue bounds of each block of ``K_k``; default :class:`StiffnessBounds()`.
    prior : StiffnessPrior or None
        MAP prior of the compliance (wls objective only; module docstring). None: no prior.
    centre_inputs : bool
        Use ``u_t - ubar_{k,m}`` (the responsibility-weighted mean input of component ``k`` in
        demonstration ``m``) in the residual instead of ``u_t``: with ``mu_{k,m}`` the weighted
        mean pose this is the self-consistent residual of :mod:`lfd.skill`.
    manifold : ``R3S3`` (default) or ``Euclidean(n)`` (one n x n block, translational bounds).
    min_weight : float
        A component whose total responsibility ``sum_m sum_t p_{t,k}`` is below this has no
        data: :class:`StiffnessError` (the caller decides, e.g. drop the component or give it a
        default stiffness explicitly).
    solver_options : dict
        Extra keyword arguments for Clarabel (e.g. tolerances).

    Returns
    -------
    StiffnessResult

    Raises
    ------
    ValueError
        Malformed input (shapes, NaN, non-unit quaternions, responsibilities outside [0, 1]), a
        prior with the paper objective.
    StiffnessError
        Infeasible bounds (``K_min > K_max``), a component without data, or a solve whose
        status is not optimal; ``.component`` names the component.
    """
    t_start = time.perf_counter()
    # initialisation: options, blocks, data, bounds
    bounds = _check_options(objective, bounds, prior)
    slices, kinds = _blocks(manifold)
    data, n_comp = _validate(manifold, x_list, u_list, resp_list, mu_list)
    kmin, kmax = _component_bounds(bounds, n_comp, kinds)
    # statistics of eq. 6 (and the prior folded into them)
    centre = bool(centre_inputs)
    stats = _statistics(manifold, data, centre)
    weight = stats["weight"]
    _check_weights(weight, min_weight)
    lam = np.zeros((n_comp, len(slices)))
    solve_stats = stats
    if prior is not None:
        solve_stats, lam = _add_prior(stats, prior, slices, kinds)
    t_setup = time.perf_counter() - t_start
    # the SDP of every component (eq. 7), one joint solve
    sol = _solve_sdp(objective, solve_stats, slices, kinds, kmin, kmax, manifold.tdim,
                     dict(solver_options or {}))
    S = sol.S
    K = _stiffness_from_compliance(S, slices)
    # evaluation: the residuals of eq. 6 at the solution
    wls_value, paper_value, rms = _evaluate(manifold, data, S, slices, weight, centre)
    prior_value = _prior_value(S, prior, lam, slices, kinds)
    return StiffnessResult(
        K=K,
        S=S,
        objective=objective,
        objective_value=wls_value + prior_value if objective == "wls" else paper_value,
        wls_value=wls_value,
        paper_value=paper_value,
        rms_residual=rms,
        weight=weight,
        excitation=_excitation(stats, weight, slices),
        status=[cp.OPTIMAL] * n_comp,
        solve_time=np.full(n_comp, sol.joint_time / n_comp),
        solver_time=np.full(n_comp, sol.solver_time / n_comp),
        setup_time=t_setup,
        build_time=sol.build_time,
        total_time=time.perf_counter() - t_start,
        block_slices=list(slices),
        block_kinds=list(kinds),
        K_min=kmin,
        K_max=kmax,
        prior=prior,
        prior_weight=lam,
        prior_value=prior_value,
        joint_solve_time=sol.joint_time,
    )


# ---------------------------------------------------------------------------------------------
# The pieces of optimize_stiffness: initialisation
# ---------------------------------------------------------------------------------------------
def _check_options(objective: str, bounds: StiffnessBounds | None,
                   prior: StiffnessPrior | None) -> StiffnessBounds:
    """Validate the objective, bounds and prior of :func:`optimize_stiffness`; returns the
    bounds (default :class:`StiffnessBounds()`)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    bounds = StiffnessBounds() if bounds is None else bounds
    if not isinstance(bounds, StiffnessBounds):
        raise ValueError(f"bounds: expected a StiffnessBounds, got {type(bounds).__name__}")
    if prior is not None:
        if not isinstance(prior, StiffnessPrior):
            raise ValueError(f"prior: expected a StiffnessPrior or None, got "
                             f"{type(prior).__name__}")
        if objective != "wls":
            raise ValueError("prior: a stiffness prior is defined for the wls objective only")
    return bounds


def _component_bounds(bounds: StiffnessBounds, n_comp: int,
                      kinds: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per-component eigenvalue bounds ``(K_min, K_max)`` (n_comp, n_blocks);
    :class:`StiffnessError` naming the first component with ``K_min > K_max``."""
    kmin, kmax = bounds.resolve(n_comp, kinds)
    for k in range(n_comp):
        for b, kind in enumerate(kinds):
            if kmin[k, b] > kmax[k, b]:
                unit = "N/m" if kind == "translational" else "Nm/rad"
                raise StiffnessError(
                    f"component {k}: infeasible {kind} stiffness bounds, K_min = {kmin[k, b]:g} "
                    f"{unit} > K_max = {kmax[k, b]:g} {unit}",
                    component=k,
                    status="infeasible_bounds",
                )
    return kmin, kmax


def _check_weights(weight: np.ndarray, min_weight: float) -> None:
    """:class:`StiffnessError` naming the first component whose total responsibility is below
    ``min_weight`` (no data to learn its stiffness from)."""
    for k in range(weight.shape[0]):
        if not weight[k] >= min_weight:
            raise StiffnessError(
                f"component {k}: total responsibility {weight[k]:.3g} < min_weight = "
                f"{min_weight:g}; no demonstration data to learn its stiffness from",
                component=k,
                status="no_data",
            )


# ---------------------------------------------------------------------------------------------
# The SDP per component (eq. 7)
# ---------------------------------------------------------------------------------------------
@dataclass
class _Solution:
    """The compliances ``S`` (n_comp, d, d) of one joint solve and its times [s]: the whole
    solve, Clarabel's own, and building + compiling the program (0 when cached)."""

    S: np.ndarray
    joint_time: float
    solver_time: float
    build_time: float


def _solve_sdp(objective, stats, slices, kinds, kmin, kmax, d, user_opts) -> _Solution:
    """Eq. 7 for every component in one Clarabel call on the cached program: each block's
    compliance ``K_max^-1 I <= S_b <= K_min^-1 I``, scaled by ``s = sqrt(lo hi)`` and its data
    normalised (:func:`_normalised_data`). If the joint solve is not optimal, the components
    are solved one by one to name the failing one (:func:`_solve_one_by_one`). The solved
    blocks are symmetrised and clipped onto the bounds within the solver's tolerance
    (:func:`_into_bounds`)."""
    n_comp = kmin.shape[0]
    # compliance bounds: K_max^-1 I <= S_b <= K_min^-1 I
    s_lo, s_hi = 1.0 / kmax, 1.0 / kmin
    scale = np.sqrt(s_lo * s_hi)
    pdata = _normalised_data(objective, stats, slices, scale)
    sizes = tuple(sl.stop - sl.start for sl in slices)
    prog = _program(objective, sizes, n_comp)
    build_time = 0.0
    with prog.lock:
        opts = prog.options(user_opts)
        first = not prog.compiled
        prog.set_parameters(pdata, range(n_comp), s_lo, s_hi, scale)
        st, dt, solver_dt, err = prog.solve(opts)
        if first:
            build_time = prog.build_time + dt  # the first solve compiles the DPP program
        if st == cp.OPTIMAL:
            blocks = [[prog.St[k][b].value for b in range(len(slices))] for k in range(n_comp)]
        else:
            # Diagnose: solve the components one by one to name the one that fails. (The
            # problem is separable, so if each alone is optimal these are the joint optimum.)
            blocks = _solve_one_by_one(objective, sizes, pdata, n_comp, s_lo, s_hi, scale,
                                       user_opts, st, err)
    S = np.zeros((n_comp, d, d))
    for k in range(n_comp):
        for b, (sl, kind) in enumerate(zip(slices, kinds, strict=True)):
            Sb = blocks[k][b]
            if Sb is None:
                raise StiffnessError(
                    f"component {k}: solver returned no value for the {kind} block",
                    component=k,
                    status=cp.OPTIMAL,
                )
            S[k, sl, sl] = _into_bounds(scale[k, b] * Sb, s_lo[k, b], s_hi[k, b], k, kind,
                                        cp.OPTIMAL)
    return _Solution(S, dt, solver_dt, build_time)


def _stiffness_from_compliance(S: np.ndarray, slices: Sequence[slice]) -> np.ndarray:
    """``K = S^-1`` block by block (eigen-decomposition of each SPD block), symmetrised."""
    K = np.zeros_like(S)
    for sl in slices:
        ev, V = np.linalg.eigh(S[:, sl, sl])
        K[:, sl, sl] = (V / ev[:, None, :]) @ np.swapaxes(V, -1, -2)
    return 0.5 * (K + np.swapaxes(K, -1, -2))


def _solve_one_by_one(objective, sizes, pdata, n_comp, s_lo, s_hi, scale, user_opts, joint_status,
                      joint_error):
    """After a joint solve that was not optimal: each component alone (a one-component program),
    raising :class:`StiffnessError` for the first that fails; the blocks if none does."""
    prog = _program(objective, sizes, 1)
    blocks = []
    with prog.lock:
        opts = prog.options(user_opts)
        for k in range(n_comp):
            prog.set_parameters(pdata, [k], s_lo, s_hi, scale)
            st, _, _, err = prog.solve(opts)
            if err is not None:
                raise StiffnessError(
                    f"component {k}: Clarabel failed ({objective} objective): {err}",
                    component=k,
                    status="solver_error",
                )
            if st != cp.OPTIMAL:
                raise StiffnessError(
                    f"component {k}: stiffness optimisation ({objective} objective) ended with "
                    f"status {st!r}, not 'optimal'",
                    component=k,
                    status=st,
                )
            blocks.append([v.value for v in prog.St[0]])
    return blocks


def _into_bounds(Sb, lo, hi, k, kind, status):
    """Symmetrise a solved block and clip its eigenvalues onto [lo, hi] if they exceed the bounds
    by at most the solver's tolerance; refuse larger violations."""
    Sb = 0.5 * (Sb + Sb.T)
    lam, V = np.linalg.eigh(Sb)
    viol = max(lo - lam.min(), lam.max() - hi, 0.0)
    if viol > _BOUND_SLACK * hi:
        raise StiffnessError(
            f"component {k}: the {kind} compliance returned by the solver (status {status!r}) "
            f"violates its bounds by {viol:.3g} (eigenvalues {lam}, bounds [{lo:.6g}, {hi:.6g}])",
            component=k,
            status="bound_violation",
        )
    Sb = (V * np.clip(lam, lo, hi)) @ V.T
    return 0.5 * (Sb + Sb.T)


def _evaluate(manifold, data, S, slices, weight, centre=False):
    """Exact objective values at the solution (no cancellation from the statistics):
    wls value per component, the paper's ``||sum eps||`` per component, rms residual per block."""
    if manifold is not R3S3:
        return _evaluate_numpy(manifold, data, S, slices, weight, centre)
    n_comp = S.shape[0]
    wls_blocks = np.zeros((n_comp, 2))
    eps_sum = np.zeros((n_comp, 6))
    S = np.ascontiguousarray(S)
    for x, u, p, mu in data:
        _evaluate_kernel(np.ascontiguousarray(x), np.ascontiguousarray(u),
                         np.ascontiguousarray(p), np.ascontiguousarray(mu), bool(centre), S,
                         wls_blocks, eps_sum)
    rms = np.sqrt(wls_blocks / weight[:, None])
    return wls_blocks.sum(axis=1), np.linalg.norm(eps_sum, axis=1), rms


@numba.njit(cache=True)
def _evaluate_kernel(x, u, p, mu, centre, S, wls_blocks, eps_sum):  # pragma: no cover
    """Adds one demonstration's residuals of eq. 6 (R^3 x S^3, blocks 0:3 and 3:6)."""
    T, K = p.shape
    ub = _input_means(u, p, centre)
    e = np.empty(6)
    uk = np.empty(6)
    for t in range(T):
        for k in range(K):
            w = p[t, k]
            if w == 0.0:
                continue
            _residual_inputs(x[t], mu[k], u[t], ub[k], e, uk)
            for i in range(6):
                r = e[i]
                for j in range(6):
                    r -= S[k, i, j] * uk[j]
                eps_sum[k, i] += w * r
                wls_blocks[k, 0 if i < 3 else 1] += w * r * r


def _evaluate_numpy(manifold, data, S, slices, weight, centre=False):
    """:func:`_evaluate` with numpy arrays (any manifold; the reference for the kernel)."""
    n_comp = S.shape[0]
    wls_blocks = np.zeros((n_comp, len(slices)))
    eps_sum = np.zeros((n_comp, manifold.tdim))
    for x, u, p, mu in data:
        e = manifold.log(x[:, None, :], mu[None, :, :])
        uk = _component_inputs(u, p, centre)  # (T, K, d)
        r = e - np.einsum("kij,tkj->tki", S, uk)  # residual of eq. 6 per time step, (T, K, d)
        eps_sum += np.einsum("tk,tki->ki", p, r)
        for b, sl in enumerate(slices):
            wls_blocks[:, b] += np.einsum("tk,tki->k", p, r[:, :, sl] ** 2)
    rms = np.sqrt(wls_blocks / weight[:, None])
    return wls_blocks.sum(axis=1), np.linalg.norm(eps_sum, axis=1), rms


# ---------------------------------------------------------------------------------------------
# Evaluation at the solution: the residuals of eq. 6, the prior term, the excitation
# ---------------------------------------------------------------------------------------------
def _prior_value(S: np.ndarray, prior: StiffnessPrior | None, lam: np.ndarray,
                 slices: Sequence[slice], kinds: Sequence[str]) -> np.ndarray:
    """The MAP term ``sum_b lambda_kb ||S_kb - S0_b||_F^2`` per component (zeros without a
    prior)."""
    value = np.zeros(S.shape[0])
    if prior is not None:
        for b, (sl, kind) in enumerate(zip(slices, kinds, strict=True)):
            k0 = prior.block(kind)[0]
            dev = S[:, sl, sl] - np.eye(sl.stop - sl.start) / k0
            value += lam[:, b] * np.sum(dev * dev, axis=(-2, -1))
    return value


def _excitation(stats: dict, weight: np.ndarray, slices: Sequence[slice]) -> np.ndarray:
    """Eigenvalues (ascending) of each block of the responsibility-weighted second moment of
    the inputs, ``C / weight`` (n_comp, n_blocks, block size): :attr:`StiffnessResult.excitation`
    (the data's own statistics, without the prior)."""
    return np.stack(
        [np.linalg.eigvalsh(stats["C"][:, sl, sl] / weight[:, None, None]) for sl in slices],
        axis=1,
    )
