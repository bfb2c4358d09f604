"""Online execution of a forceful skill (paper Sec. V-B, Alg. 1 lines 4-11).

:class:`SkillExecutor` drives a robot through the small world interface of :mod:`lfd.sim.world`
(``observe()``, ``command(pose, twist, accel, K)``, ``step()``, ``set_gripper()``, ``dt``; the
controller's model ``kinematics`` for the task-space inertia ``Lambda``), so the same code could
drive a real Franka. Equations are numbered as in the paper's source (README): (2) modified
Viterbi, (3) impedance controller, (5) attractor, (8) control law, (9) prepended transition.

Alg. 1 in the code
------------------
:meth:`SkillExecutor.run` performs the initial synthesis and then one
:meth:`SkillExecutor._control_step` per control period; a control step is

* **observe** (:meth:`SkillExecutor._observe`, every 10 ms): the measurements, the virtual
  attractor ``y_t`` and its log-likelihoods as the next observation of eq. 2;
* **re-plan** (:meth:`SkillExecutor._replan`, every ``1 / replan_hz`` s): frames -> global GMM
  (:meth:`~SkillExecutor._frames_to_global_gmm`); Viterbi, eq. 2
  (:meth:`~SkillExecutor._viterbi`); transition check and prepend, eq. 9
  (:meth:`~SkillExecutor._transition_check`, :meth:`~SkillExecutor._prepend_transition`);
  LQT (:meth:`~SkillExecutor._lqt`);
* **command**, eq. 8 (:meth:`SkillExecutor._command`): the reference at the control time, the
  stiffness and damping of the active component, the gripper.

Everything a run changes lives in one :class:`RunState` (:attr:`SkillExecutor.state`); the
reference ``y*, y*', y*''`` is a :class:`Reference` with named fields.

Initial synthesis (Sec. V-B.1)
------------------------------
1. Frames from the perceived part poses and the robot's start pose -> global GMM (product of the
   frames' local Gaussians, :meth:`lfd.skill.ForcefulSkill.global_gaussians`).
2. Modified Viterbi (eq. 2) over the horizon ``T`` (the skill's duration in the model's 10 ms
   steps) with the observation of step 1 = the virtual attractor of the initial state and a
   **desired final observation** ``xi_T`` = the global mean of the terminal component (the one no
   demonstration leaves): "the skill is completed at ``T``", so the sequence must reach the last
   stage in time (``final_observation=False`` drops it).
3. LQT (:func:`lfd.lqt.lqt_pose`, double integrator on R^3 x S^3, 10 ms steps) through the
   sequence of global Gaussians from the start pose at rest: ``Y*, Y*', Y*''``.

Online adaptation (Sec. V-B.2) every ``1 / replan_hz`` s (default 100 Hz, up to every 1 ms step)
----------------------------------------------------------------------------------------------
1. Frames from the current part poses; the global GMM (and everything derived from it) is
   recomputed only if a frame moved.
2. The virtual attractor of the newest 10 ms sample, eq. 5 "with the stiffness and damping terms
   as used during execution in the impedance controller" (``observation="controller"``,
   default): solving eq. 8's closed loop, ``Lambda (x'' - y*''_c) = K (y* - x) + D (y*'_c - x')
   + f``, for the attractor::

       y_l = Exp_{x_l}( K_l^-1 ( D_l (x'_l - y*'_c) + Lambda_l (x''_l - y*''_c) - f_l ) )

   (``K_l, D_l`` and the fed-forward ``y*'_c, y*''_c`` are what eq. 8 was given, ``x''`` the mean
   acceleration over the sample, ``f`` the wrist sensor). It is eq. 5 with all of the
   execution's gains and the arm's inertia in place of the virtual unit mass, and equals the
   reference ``y*`` when the arm obeys the controller and every external force is measured
   (contacts, a push on the tool). ``"eq5"`` is eq. 5 as printed with the active stiffness and
   the virtual ``K_d = 40 I``, ``y_l = Exp_{x_l}(K_l^-1 (K_d x'_l + x''_l - f_l))``: under
   eq. 8 the arm tracks the reference, so this leads ``y*`` by ``K_d K_l^-1 x'`` in every motion
   and the Viterbi advances the plan. ``"tracking"`` drops the velocity and acceleration terms
   (``y = x - K^-1 f``): wrong by ``K^-1 D y*'`` whenever the arm is blocked while the reference
   moves. The pose baseline observes ``x``. The book's Implementation notes compare the three
   under Fig. 7's disturbances.
3. Its log-likelihoods under the global Gaussians extend the observed past (one row per sample,
   computed once), and eq. 2 with observations ``1..t`` and ``xi_T`` is solved by
   :class:`OnlineViterbi` (identical to :func:`lfd.viterbi.hsmm_viterbi`, tested; ``O(K D^2)`` per
   re-plan). The observation density is the Gaussian **plus a uniform outlier density** at
   ``outlier_sigma`` = 4 standard deviations of the widest component (robust HMM): a contact
   impact makes the virtual attractor jump by centimetres for a few samples, and the Gaussians
   alone (millimetres wide in contact) would make the Viterbi skip several stages on one sample.
4. The transition component ``k_y`` (eq. 9): via-point ``y_t``, covariance and stiffness of the
   current component ``s*_t``, ``d_y`` steps, prepended to ``s*_t..s*_T``. It is inserted when
   ``y_t`` has been outside the current Gaussian (inflated by the observation's own noise
   ``transition_noise``, 1 cm / 0.1 rad) at the chi-square(6) 99.9 % gate for
   ``transition_persistence`` (10) consecutive samples, i.e. for a discrepancy the plan does not
   explain and that is not a transient; ``d_y = round(2000 / m * |Log(z, y_t)|)`` (translation
   plus 0.1 m/rad times rotation: a transition speed of 5 cm/s, at most ``max_transition``),
   and its means ramp along the geodesic from the start state ``z`` to ``y_t``, so the reference
   crosses the via-point at that speed instead of jumping to it (a tight Gaussian repeated
   ``d_y`` times makes the LQT jump). A disturbance the wrist sensor measures is explained
   (``y_t = y*``) and inserts no transition.
5. LQT from the current state through ``k_y`` and ``s*``; Riccati gains are reused
   (``LQTGains.tail``) when the sequence is the previous one from ``t`` on.

Where the new reference starts (``transition_start``)
------------------------------------------------------
The paper starts the adapted trajectory at the robot's current pose ``x_t``, with ``d_y ~ |x_t -
y_t|`` (``"measured"``), which suits occasional re-planning. At 100 Hz it cannot work with
attractors: ``x_t - y_t`` is the deflection that produces the contact force (``f / K``), so every
re-plan would reset the reference to the robot (zero impedance force) and hold it at the
via-point for ``d_y`` steps, i.e. forever. The default ``"reference"`` starts the LQT at the
current reference state ``(y*_t, y*'_t)`` (the command stays continuous) and sizes ``d_y`` by
``|y*_t - y_t|``, the part of the via-point the current plan does not explain.

The control law (eq. 8) and its deviations from the paper
----------------------------------------------------------
``World.command(pose=y*, twist=g y*', accel=g y*'', K=K(t))``:

* **Damping.** The paper's ``K^nu = 40`` is critical damping of a unit mass; the Panda's
  task-space inertia is several kilograms, so ``D = 40`` under-damps it. The executor commands
  no damping: the impedance controller applies its one rule to every method (ours, the paper's,
  the baselines), ``D = 2 Lambda^1/2 (Lambda^-1/2 K Lambda^-1/2)^1/2 Lambda^1/2`` (modal
  critical damping of ``Lambda e'' + D e' + K e`` w.r.t. its own model's ``Lambda(q)``, refreshed
  at each stiffness change and every 10 ms;
  :class:`lfd.sim.impedance.CartesianImpedanceController`), so that a comparison of methods is not
  one of dampings. The observation model (``"controller"``)
  uses the same rule (:func:`critical_damping_inertia`, one compiled kernel,
  :func:`lfd._qkernels.modal_damping`) with the commanded ``K`` and ``Lambda`` of the interval's
  first 10 ms sample. The virtual gains of eq. 5 (``K_d = 40``) stay those of the data.
* **Feed-forward** ``g`` (``feedforward``). The attractor is the anchor of a spring in eq. 5's
  model (damping w.r.t. the world), not a trajectory to track. Where the demonstrations pushed,
  the attractor sweeps into the surface at ``f'/K`` while the tool cannot move, and feeding its
  velocity forward turns eq. 8's relative damping into an extra ``D y*'`` of force. Where they
  moved freely, tracking the attractor's motion matters (a spring anchor lags by ``2
  sqrt(Lambda/K)``: the gripper would close above the grasp). So ``g = 1`` in components the
  skill marks as free motion (:attr:`lfd.skill.ForcefulSkill.free_motion`: eq. 5's motion term
  outweighs the wrench) and ``g = 0`` in contact components (``"free-motion"``, default;
  ``"always"``: eq. 8 as printed; ``"never"``). Between the two, near the threshold, ``g``
  ramps in the log of the ratio (:func:`feedforward_gains`): a component that ends a free
  motion on a contact sits near it, and a hard switch made the landing point jump with
  sub-millimetre changes of the demonstrations.
* **Stiffness switching.** ``K_{s*_t}`` jumps at component boundaries while ``y* - x`` may be
  centimetres (a push): the force would jump by the ratio of the stiffnesses. At a switch the
  compliance (and ``g``) is blended from its value at the switch to the new component's by the
  reference's progress from its pose at the switch towards the new component's mean (at most
  ``blend_max`` = 0.5 s), which keeps ``K (y* - x)`` continuous (``stiffness_blend``, used when
  ``force_blend`` is off). ``force_blend`` (default) instead blends the spring **forces** the
  two components' models predict, ``(1 - beta) K_a (mu_a - x) + beta K_b (mu_b - x)`` (eq. 8
  with the stiffness-weighted attractor), ``beta`` the reference's progress from ``mu_a`` to
  ``mu_b``, and already before the switch (towards the plan's next component): the LQT leaves
  a component's mean before ``s*`` switches. With the MAP stiffness prior (:mod:`lfd.skill`) a
  stiff press onset can be followed by a soft hold whose attractor lies well below the surface:
  blending only after the switch, the stiff gain would act on the way down; with
  ``force_blend`` the commanded force stays between the components', and coupled blocks
  (``K_xz``: an attractor off to the side, consistent only with its own ``K``) stay consistent.
* **Gripper.** The component's learned opening (:mod:`lfd.skill`): "move", or "grasp" = opening
  minus ``grasp_margin`` with ``grasp_force``; a change is sent once requested for
  ``gripper_debounce`` (30 ms): re-plans may move a boundary back and forth across the
  current time.

Reference at the control rate: the LQT holds the acceleration over each 10 ms step, so between
steps ``y*(t_i + h) = Exp_{y*_i}(h y*'_i + h^2/2 y*''_i)``, ``y*'(t_i + h) = y*'_i + h y*''_i``
exactly; evaluated at every 1 kHz step.

Performance: per re-plan one observation row (precomputed inverse Cholesky factors), one forward
step and the combination of :class:`OnlineViterbi`, the gains (reused or one Riccati pass) and
one warm-started :func:`lfd.lqt.lqt_pose`; :attr:`ExecutionTrace.replans` records each
re-plan's wall time (``replan_ms``).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numba
import numpy as np

from lfd._qkernels import exp_pose, log_pose, modal_damping, pose_log, qlog
from lfd.io import load_archive, save_archive
from lfd.lqt import LQTConvergenceWarning, LQTGains, lqt_gains, lqt_pose
from lfd.manifolds import R3S3
from lfd.skill import DT, FREE_MOTION_RATIO, ForcefulSkill, feedforward_gains
from lfd.viterbi import default_max_duration, log_duration_probs

__all__ = [
    "ExecutionConfig",
    "feedforward_gains",
    "ExecutionTrace",
    "OnlineViterbi",
    "Reference",
    "RunState",
    "SkillExecutor",
    "TRACE_KIND",
    "TRACE_VERSION",
    "critical_damping_inertia",
    "execute_skill",
]

#: Where the reference's velocity and acceleration are fed forward in eq. 8 (see ExecutionConfig).
FEEDFORWARD = ("free-motion", "always", "never")

#: force_blend: when a re-plan changes the blended pair, the command moves from its last value to
#: the new one within this time [s]: short enough that a 10 mm anchor step becomes a smooth
#: 0.2 m/s, and longer holds would keep a stale command against the re-timed plan.
REPLAN_BLEND = 0.05

TRACE_KIND = "lfd.trace"
TRACE_VERSION = 2  # 2: + anchor_pose (version 1 archives load with anchor_pose = ref_pose)


# ---------------------------------------------------------------------------------------------
# The modified Viterbi (eq. 2) with a growing observed past and an unobserved future
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _future_values(log_trans, lp, ls, final, T, D):  # pragma: no cover - compiled
    """Backward recursion over the unobserved future (``b~ = 1`` except the final step T).

    ``V[b, h]``: best score of steps ``b+1..T`` after a segment of ``h`` ends at step ``b``;
    ``V[T, h] = final[h]`` (the final observation belongs to the segment that contains T).
    ``W[s, j]``: best score of steps ``s+1..T`` given that a segment of ``j`` starts at
    ``s+1``: ``max_d lp_j(d) + V[s+d, j]`` (``ls`` for the segment ending at T).
    ``V[b, h] = max_{j != h} log a_hj + W[b, j]`` for ``b < T``. Arg-maxes for backtracking:
    ``nxt[b, h]`` (the next component) and ``dur[s, j]`` (the duration).
    """
    K = log_trans.shape[0]
    V = np.full((T + 1, K), -np.inf)
    W = np.full((T + 1, K), -np.inf)
    nxt = np.full((T + 1, K), -1, dtype=np.int64)
    dur = np.zeros((T + 1, K), dtype=np.int64)
    for h in range(K):
        V[T, h] = final[h]
    for s in range(T - 1, -1, -1):
        # W[s, j] from V[s+1 .. s+D]
        for j in range(K):
            best = -np.inf
            bd = 0
            for d in range(1, min(D, T - s) + 1):
                tab = ls if s + d == T else lp
                v = tab[d, j] + V[s + d, j]
                if v > best:
                    best = v
                    bd = d
            W[s, j] = best
            dur[s, j] = bd
        if s >= 1:
            for h in range(K):
                best = -np.inf
                bj = -1
                for j in range(K):
                    if j == h:
                        continue
                    v = log_trans[h, j] + W[s, j]
                    if bj < 0 or v > best:
                        best = v
                        bj = j
                V[s, h] = best
                nxt[s, h] = bj
    return V, W, nxt, dur


@numba.njit(cache=True)
def _forward_step(t, g, delta, C, lp, log_trans, D):  # pragma: no cover - compiled
    """Eq. 2 at observed step ``t`` (< T): ``delta[t]`` and ``g[t] = m_t - C[t]`` in place."""
    K = g.shape[1]
    for k in range(K):
        best = -np.inf
        for d in range(1, min(D, t) + 1):
            v = g[t - d, k] + lp[d, k]
            if v > best:
                best = v
        delta[t, k] = best + C[t, k]
    for k in range(K):
        m = -np.inf
        for h in range(K):
            if h == k:
                continue
            v = delta[t, h] + log_trans[h, k]
            if v > m:
                m = v
        g[t, k] = m - C[t, k]


@numba.njit(cache=True)
def _combine(t, g, C, lp, ls, V, D, T):  # pragma: no cover - compiled
    """Best sequence through the segment that contains step ``t`` (observed 1..t, t < T).

    The segment is in ``k``, starts at ``a + 1`` (``t - D <= a < t``) and ends at ``b``
    (``t <= b <= a + D``); its score is ``g[a, k] + C[t, k] + lp_k(b - a) + V[b, k]`` (``ls``
    if ``b = T``). Returns ``(score, k, a, b)``.
    """
    K = g.shape[1]
    best = -np.inf
    bk, ba, bb = -1, -1, -1
    for k in range(K):
        for a in range(max(0, t - D), t):
            ga = g[a, k]
            if ga == -np.inf:
                continue
            base = ga + C[t, k]
            for b in range(t, min(a + D, T) + 1):
                tab = ls if b == T else lp
                v = base + tab[b - a, k] + V[b, k]
                if v > best:
                    best = v
                    bk, ba, bb = k, a, b
    return best, bk, ba, bb


@numba.njit(cache=True)
def _future_sequence(k, b, t, T, nxt, dur, out):  # pragma: no cover - compiled
    """Fill ``out[0..T-t]`` (steps t..T) with ``k`` up to ``b``, then the backward argmaxes."""
    for s in range(t, b + 1):
        out[s - t] = k
    s = b
    h = k
    while s < T:
        j = nxt[s, h]
        d = dur[s, j]
        for u in range(s + 1, s + d + 1):
            out[u - t] = j
        s += d
        h = j


@numba.njit(cache=True)
def _past_sequence(k, a, g, delta, log_trans, lp, D, out):  # pragma: no cover - compiled
    """Backtrack steps ``1..a`` (``out[0..a-1]``) before a segment of ``k`` that starts at
    ``a + 1``: the best predecessor ``h`` ending at ``a``, its best duration, and so on."""
    K = g.shape[1]
    t = a
    while t > 0:
        hb = -1
        vb = -np.inf
        for h in range(K):
            if h == k:
                continue
            v = delta[t, h] + log_trans[h, k]
            if hb < 0 or v > vb:
                vb = v
                hb = h
        k = hb
        db = 1
        best = -np.inf
        for d in range(1, min(D, t) + 1):
            v = g[t - d, k] + lp[d, k]
            if v > best:
                best = v
                db = d
        for u in range(t - db, t):
            out[u] = k
        t -= db


class OnlineViterbi:
    """Paper eq. 2 for a growing observed past ``1..t`` and a fixed horizon ``T``.

    The past is processed incrementally (:meth:`observe` adds one step's log-observations); the
    unobserved future ``t+1..T-1`` (``b~ = 1``) and the final observation at ``T`` enter through
    the backward values of :func:`_future_values`, computed when the model or the final
    observation changes (:meth:`set_final`). :meth:`plan` returns the most likely ``s*_t..s*_T``
    of the whole sequence (``s*_1..s*_{t-1}`` are not needed to act and are not backtracked),
    identical to :func:`lfd.viterbi.hsmm_viterbi` with ``log_obs`` = the rows given so far,
    ``log_obs_final`` and the same ``max_duration`` (durations normalised over ``1..D``, the
    last segment a complete one). Observations must be finite.
    """

    def __init__(self, log_pi, log_trans, dur_mean, dur_std, T: int,
                 max_duration: int | None = None):
        self.log_pi = np.asarray(log_pi, dtype=float)
        K = self.log_pi.shape[0]
        lt = np.array(log_trans, dtype=float)
        if lt.shape != (K, K):
            raise ValueError(f"log_trans: expected ({K}, {K}), got {lt.shape}")
        np.fill_diagonal(lt, -np.inf)
        self.log_trans = lt
        self.T = int(T)
        if self.T < 2:
            raise ValueError(f"the horizon must be at least 2 steps, got {T}")
        mu = np.ascontiguousarray(dur_mean, dtype=float)
        sd = np.ascontiguousarray(dur_std, dtype=float)
        self.D = default_max_duration(mu, sd, self.T) if max_duration is None else int(max_duration)
        # lp[d, k] = log p_k(d) for d = 1..D (row 0: -inf), the table of hsmm_viterbi
        self.lp = np.vstack([np.full((1, K), -np.inf),
                             log_duration_probs(mu, sd, self.D).T]).copy()
        self.ls = self.lp  # the last segment is a complete one (hsmm_viterbi's default)
        self.K = K
        self.C = np.zeros((self.T + 1, K))
        self.g = np.full((self.T + 1, K), -np.inf)
        self.delta = np.full((self.T + 1, K), -np.inf)
        self.g[0] = self.log_pi
        self.shift = 0.0
        self.t = 0
        self._out = np.empty(self.T, dtype=np.int64)
        self.set_final(None)

    def set_final(self, log_obs_final) -> None:
        """The final observation's log-likelihoods (K,) or None; recomputes the future."""
        fin = np.zeros(self.K) if log_obs_final is None else np.asarray(log_obs_final, float)
        if fin.shape != (self.K,) or not np.all(np.isfinite(fin)):
            raise ValueError(f"log_obs_final: expected {self.K} finite values")
        self.final_shift = float(fin.max())
        self.V, self.W, self.nxt, self.dur = _future_values(
            self.log_trans, self.lp, self.ls, fin - self.final_shift, self.T, self.D)

    def reset(self) -> None:
        """Forget the observations (keep the model and the final observation)."""
        self.g[1:] = -np.inf
        self.delta[:] = -np.inf
        self.C[:] = 0.0
        self.shift = 0.0
        self.t = 0

    def observe(self, log_obs_row) -> None:
        """Append the log-observations (K,) of step ``t + 1``."""
        row = np.asarray(log_obs_row, dtype=float)
        if self.t + 1 >= self.T:
            raise ValueError(f"step {self.t + 1} is beyond the last plannable step {self.T - 1}")
        if row.shape != (self.K,) or not np.all(np.isfinite(row)):
            raise ValueError(f"log_obs_row: expected {self.K} finite values")
        m = float(row.max())
        t = self.t + 1
        self.C[t] = self.C[t - 1] + (row - m)
        self.shift += m
        if t < self.T:
            _forward_step(t, self.g, self.delta, self.C, self.lp, self.log_trans, self.D)
        self.t = t

    def plan(self) -> tuple[np.ndarray, float, int]:
        """``(s, log_prob, start)``: ``s`` (T - t + 1,) the components of steps ``t..T``
        (0-based ids), ``log_prob`` of the whole best sequence (as ``hsmm_viterbi``'s
        ``return_log_prob``), ``start`` the step at which the current segment began."""
        t = self.t
        if t < 1:
            raise ValueError("plan() needs the observation of step 1 (observe() first)")
        score, k, a, b = _combine(t, self.g, self.C, self.lp, self.ls, self.V, self.D, self.T)
        if k < 0 or score == -np.inf:
            raise ValueError(
                f"no component sequence of length T = {self.T} has non-zero probability given "
                f"the observations up to step {t} (max_duration = {self.D})")
        self._last = (k, a, b)
        out = self._out[: self.T - t + 1]
        _future_sequence(k, b, t, self.T, self.nxt, self.dur, out)
        return out.copy(), score + self.shift + self.final_shift, a + 1

    def full_sequence(self) -> np.ndarray:
        """The whole best sequence ``s*_1..s*_T`` (T,) of the last :meth:`plan` (the past
        backtracked through the forward recursion; for traces and tests)."""
        if not hasattr(self, "_last"):
            raise RuntimeError("call plan() first")
        k, a, b = self._last
        s = np.empty(self.T, dtype=np.int64)
        _past_sequence(k, a, self.g, self.delta, self.log_trans, self.lp, self.D, s)
        s[a:b] = k
        fut = np.empty(self.T - a, dtype=np.int64)
        _future_sequence(k, b, a + 1, self.T, self.nxt, self.dur, fut)
        s[a:] = fut
        return s


# ---------------------------------------------------------------------------------------------
# Configuration, damping, trace
# ---------------------------------------------------------------------------------------------
@dataclass
class ExecutionConfig:
    """Options of :class:`SkillExecutor` (the module docstring explains each; the book's
    Implementation notes give the ablations that measured them).

    replan_hz : re-planning rate [Hz] (default 100, the model's sample rate; any divisor of the
        control rate up to it; 0: the initial synthesis is executed open loop).
    transition_start : ``"reference"`` (default: the LQT starts at the current reference) or
        ``"measured"`` (the paper's: at the robot's pose and twist).
    observation : ``"controller"`` (default: eq. 5 with the stiffness, damping and inertia of
        eq. 8), ``"eq5"`` (as printed: the active stiffness and the virtual ``K_d``) or
        ``"tracking"``.
    outlier_sigma : the uniform outlier density of the Viterbi's observations sits this many
        standard deviations out on the widest component (0: pure Gaussians).
    lqt_residual_noise : add the initial synthesis' LQT residual (the covariance of
        ``Log_{mu_{s*_t}}(y*_t)``) to the Viterbi's observation covariances.
    transition_gate, transition_noise, transition_persistence : the transition ``k_y`` is
        inserted when the virtual attractor has been outside the current component's Gaussian,
        inflated by ``transition_noise`` (m, rad standard deviations), at the squared
        Mahalanobis distance ``transition_gate`` (chi-square(6) 99.9 %) for
        ``transition_persistence`` consecutive samples.
    transition_steps_per_m, rotation_length, max_transition : ``d_y = round(steps_per_m *
        (|dp| + rotation_length |dtheta|))`` (2000/m: 5 cm/s), at most ``max_transition`` [s].
    final_observation : the terminal component's global mean as the final observation of eq. 2.
    feedforward : ``"free-motion"`` (default), ``"always"`` (eq. 8 as printed) or ``"never"``:
        where the reference's velocity and acceleration are fed forward; ``free_motion_ratio``:
        a component moves freely when eq. 5's motion term exceeds this times the wrench term
        (:attr:`lfd.skill.ForcefulSkill.motion_term`, ``force_term``); ``free_motion_band``
        (>= 1): the gain ramps from 0 to 1 in log ratio over ``[ratio / band, ratio * band]``
        (:func:`feedforward_gains`; 1: the hard threshold).
    stiffness_blend, blend_max : force-continuous stiffness switching, at most ``blend_max`` [s].
    force_blend : blend the components' **spring forces** ``K_k (mu_k - x)`` instead of the
        compliance (the stiffness-weighted attractor, before and after a switch; see the module
        docstring, "Stiffness switching"). Default on: the default stiffness prior of
        :mod:`lfd.skill` needs it (soft holds after stiff onsets). ``stiffness_blend`` is then
        unused.
    lqt_r : control weight of the LQT. The default 1 (instead of :func:`lfd.lqt.default_r` =
        0.01) gives a bandwidth of about 32 rad/s for a 1 mm component and 10 rad/s for
        1 cm: at 0.01 the reference jumps to the first component (the attractor leads the
        resting start pose) with accelerations beyond what the arm can follow.
    lqt_tol, lqt_max_iter : convergence of :func:`lfd.lqt.lqt_pose` on R^3 x S^3 (a run that
        stops at ``lqt_max_iter`` is counted in the trace's ``lqt_convergence_warnings``).
    grasp_margin, grasp_force, move_force : gripper commands, see the module docstring: a grasp
        component commands its learned (measured) opening minus ``grasp_margin`` [m] with at
        most ``grasp_force`` [N] (the position-servoed fingers then squeeze the part, like
        Franka's ``grasp(width, force)``); open components move to the learned opening.
    gripper_debounce : a gripper change is sent once requested for this long [s].
    tracking_integral : gain [1/s] of an integral action on the free-motion tracking error (0,
        the default: off; issue 13, a candidate): every 10 ms sample at which the commanded
        feed-forward gain is >= 0.5 (the component moves freely), the anchor's position error
        ``(y*_c - o_t) - x`` (what eq. 8 was asked to reach, minus the offset itself, less the
        measured position) is integrated into an offset ``o_t`` added to the commanded
        position, while the reference moves slower than ``tracking_integral_speed`` [m/s] (a
        steady-state error, not the lag of a fast move); in contact it is held, so the offset
        learned while approaching (gravity, payload and friction errors of the robot's model)
        carries into the contact. ``tracking_integral_max`` [m] bounds its norm.
    wrench_integral : gain [1/s] of the wrench-balance integral (default 40; 0: off, as for
        ``paper`` and ``pose``, :data:`lfd.eval.methods.CONFIGS`). It makes a robot that is not
        its controller's model behave as the model (issue 13). On the model, eq. 8 balances the
        arm's inertia, the spring, the damper and the wrench ``f`` the wrist sensor measures:
        ``K Log_x(a) + D (a' - x') + Lambda (a'' - x'') + f = 0`` (``a`` the anchor the skill
        commands, ``x'`` and ``x''`` measured, finite differences over 10 ms). On the real robot
        friction, stiction and inertial errors add a wrench ``d`` that the sensor does not see,
        and the residual ``r`` of that balance is ``-d``. Every 10 ms sample integrates ``u +=
        wrench_integral * dt * r`` and the following commands add ``u`` to eq. 8's spring (the
        anchor moved by ``K^-1 u``), so ``u -> -d`` in free motion and in contact alike: the
        sensor tells the contact's wrench apart from the model's error, which an integral of the
        position error cannot (it would cancel the skill's own compliant yield, and it cannot
        act in contact). The virtual attractor needs no change: it is computed from the same
        balance, so it sees the anchor the skill commanded once ``u = -d``.
        The balance needs the arm's model: without one (``SkillExecutor(inertia=None)``, a
        world that tracks its commands exactly) the integral is off.
        ``wrench_integral_max`` (force [N], torque [Nm]) bounds the norms of ``u``;
        ``wrench_integral_speed`` > 0 [m/s] integrates only while the TCP moves slower (a
        candidate that leaves the moves' friction uncompensated: an ablation, not the default).
    """

    replan_hz: float = 100.0
    transition_start: str = "reference"
    observation: str = "controller"
    transition_steps_per_m: float = 2000.0
    rotation_length: float = 0.1
    transition_gate: float = 22.46
    transition_noise: tuple = (0.01, 0.1)
    transition_persistence: int = 10
    max_transition: float = 1.0
    outlier_sigma: float = 4.0
    lqt_residual_noise: bool = False
    final_observation: bool = True
    lqt_r: float | None = 1.0
    feedforward: str = "free-motion"
    free_motion_ratio: float = FREE_MOTION_RATIO
    free_motion_band: float = 2.0
    stiffness_blend: bool = True
    blend_max: float = 0.5
    force_blend: bool = True
    lqt_tol: float = 1e-8
    lqt_max_iter: int = 50
    grasp_margin: float = 0.012
    grasp_force: float = 60.0
    move_force: float = 70.0
    gripper_debounce: float = 0.03
    tracking_integral: float = 0.0
    tracking_integral_max: float = 0.02
    tracking_integral_speed: float = 0.02
    wrench_integral: float = 40.0
    wrench_integral_max: tuple = (20.0, 2.0)
    wrench_integral_speed: float = 0.0

    def __post_init__(self):
        if self.feedforward not in FEEDFORWARD:
            raise ValueError(f"feedforward must be one of {FEEDFORWARD}, got {self.feedforward!r}")
        if self.transition_start not in ("reference", "measured"):
            raise ValueError(f"transition_start must be 'reference' or 'measured', "
                             f"got {self.transition_start!r}")
        if self.observation not in ("controller", "tracking", "eq5"):
            raise ValueError(f"observation must be 'controller', 'tracking' or 'eq5', "
                             f"got {self.observation!r}")
        if not (np.isfinite(self.replan_hz) and self.replan_hz >= 0):
            raise ValueError(f"replan_hz must be >= 0, got {self.replan_hz!r}")
        if not (np.isfinite(self.free_motion_band) and self.free_motion_band >= 1.0):
            raise ValueError(f"free_motion_band must be a finite number >= 1, "
                             f"got {self.free_motion_band!r}")
        for name in ("transition_steps_per_m", "rotation_length", "transition_gate",
                     "max_transition", "outlier_sigma", "transition_persistence", "blend_max",
                     "free_motion_ratio", "grasp_margin", "grasp_force", "move_force",
                     "gripper_debounce", "tracking_integral", "tracking_integral_max",
                     "tracking_integral_speed", "wrench_integral", "wrench_integral_speed"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        m = self.wrench_integral_max
        if (not isinstance(m, (tuple, list)) or len(m) != 2
                or not all(np.isfinite(c) and c >= 0 for c in m)):
            raise ValueError("wrench_integral_max must be (force [N], torque [Nm]), both finite "
                             f"and >= 0, got {m!r}")


def critical_damping_inertia(K: np.ndarray, Lam: np.ndarray, zeta: float = 1.0) -> np.ndarray:
    """``D = zeta 2 Lambda^1/2 (Lambda^-1/2 K Lambda^-1/2)^1/2 Lambda^1/2``.

    With the generalised eigenvectors ``K V = Lambda V diag(w)``, ``V^T Lambda V = I``:
    ``D = 2 zeta Lambda V diag(sqrt w) V^T Lambda``, so every mode of ``Lambda e'' + D e' + K e``
    has damping ratio ``zeta`` (critical for 1): the damping rule of the impedance controller
    (:mod:`lfd.sim.impedance`), one compiled kernel for both (:func:`lfd._qkernels.modal_damping`);
    ``tests/test_execution.py`` compares it with ``scipy.linalg.eigh(K, Lam)``.
    """
    K = np.ascontiguousarray(K, dtype=float)
    Lam = np.ascontiguousarray(Lam, dtype=float)
    if K.shape != Lam.shape or K.ndim != 2 or K.shape[0] != K.shape[1]:
        raise ValueError(f"K and Lam must be square and of the same shape, got {K.shape}, "
                         f"{Lam.shape}")
    D = np.empty_like(K)
    modal_damping(K, Lam, float(zeta), D)
    return D


@numba.njit(cache=True)
def _progress_kernel(y0, y1, ref, w):  # pragma: no cover - compiled
    """Projection of ``Log_{y0}(ref)`` on ``Log_{y0}(y1)`` (weights ``w``), clipped to [0, 1]."""
    d = np.empty(6)
    e = np.empty(6)
    pose_log(y0, y1, d)
    pose_log(y0, ref, e)
    dd = 0.0
    ed = 0.0
    for i in range(6):
        dd += w[i] * d[i] * d[i]
        ed += w[i] * e[i] * d[i]
    if dd < 1e-6:
        return 1.0
    return min(1.0, max(0.0, ed / dd))


@numba.njit(cache=True)
def _force_blend_kernel(y, mu_a, mu_b, Ka, Kb, beta):  # pragma: no cover - compiled
    """(offset ``o``, ``K_beta``, ``K_beta^-1``) of the force blend
    (:meth:`SkillExecutor._blend_forces`)."""
    da = np.empty(6)
    db = np.empty(6)
    pose_log(y, mu_a, da)
    pose_log(y, mu_b, db)
    Kbeta = (1.0 - beta) * Ka + beta * Kb
    Kbeta = 0.5 * (Kbeta + Kbeta.T)
    S = np.linalg.inv(Kbeta)
    rhs = (1.0 - beta) * (Ka @ da) + beta * (Kb @ db)
    off = S @ rhs - ((1.0 - beta) * da + beta * db)
    return off, Kbeta, 0.5 * (S + S.T)


_TRACE_SAMPLE_FIELDS = {
    "time": (), "ref_pose": (7,), "ref_twist": (6,), "ref_accel": (6,), "stiffness": (6, 6),
    "damping": (6, 6), "component": (), "pose": (7,), "twist": (6,), "wrench": (6,),
    "observation": (7,), "gripper_width": (), "gripper_command": (),
    "anchor_pose": (7,),
}
_TRACE_REPLAN_FIELDS = {
    "replan_time": (), "replan_ms": (), "d_y": (), "log_prob": (), "lqt_iterations": (),
    "gains_reused": (), "gmm_updated": (),
}


@dataclass
class ExecutionTrace:
    """A record of one execution of :class:`SkillExecutor` (archive kind :data:`TRACE_KIND`),
    sampled at the model's 100 Hz (plus one row per re-plan).

    Per sample (``time`` [s] since the start): the reference ``ref_pose``, ``ref_twist``,
    ``ref_accel`` commanded (``y*, y*', y*''``), the commanded ``stiffness`` and ``damping``,
    the active ``component`` ``s*_t``, the measured ``pose``, ``twist``, ``wrench``, the virtual
    attractor ``observation`` ``y_t``, the measured gripper opening and the last gripper command
    (NaN: none), and ``anchor_pose``, the pose the spring of eq. 8 pulled towards: ``y*``, or
    during a ``force_blend`` ``y*`` shifted by the blend's offset (so that the commanded spring
    force is ``stiffness @ Log_pose(anchor_pose)``). Per re-plan: ``replan_time``, its wall
    time ``replan_ms``, ``d_y``, the Viterbi ``log_prob``, the LQT iterations, whether the
    Riccati gains were reused and whether the frames had moved. ``initial_*``: the initial
    synthesis (sequence, ``Y*``, ``Y*'``, ``Y*''`` on the 10 ms grid from t = 0). ``meta``:
    skill, method, configuration.
    """

    samples: dict = field(default_factory=lambda: {k: [] for k in _TRACE_SAMPLE_FIELDS})
    replans: dict = field(default_factory=lambda: {k: [] for k in _TRACE_REPLAN_FIELDS})
    initial_sequence: np.ndarray | None = None
    initial_pose: np.ndarray | None = None
    initial_twist: np.ndarray | None = None
    initial_accel: np.ndarray | None = None
    global_means: np.ndarray | None = None
    global_covs: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __getattr__(self, name):
        for group in ("samples", "replans"):
            d = self.__dict__.get(group, {})
            if name in d:
                return np.asarray(d[name])
        raise AttributeError(name)

    def finish(self) -> ExecutionTrace:
        """Turn the lists into arrays (idempotent)."""
        for group, spec in (("samples", _TRACE_SAMPLE_FIELDS),
                            ("replans", _TRACE_REPLAN_FIELDS)):
            d = getattr(self, group) if group in self.__dict__ else {}
            for k, shape in spec.items():
                d[k] = np.asarray(d[k], dtype=float).reshape((-1,) + shape)
        return self

    def replan_stats(self) -> dict:
        """Median, 90th percentile and maximum wall time of the re-plans [ms] (the initial
        synthesis excluded), and their number."""
        ms = np.asarray(self.replans["replan_ms"], dtype=float)[1:]
        if ms.size == 0:
            return {"n": 0}
        return {"n": int(ms.size), "median_ms": float(np.median(ms)),
                "p90_ms": float(np.percentile(ms, 90)), "max_ms": float(ms.max())}

    def save(self, path) -> None:
        """Write an ``lfd.trace`` archive of :data:`TRACE_VERSION` (:mod:`lfd.io`)."""
        self.finish()
        arrays = {f"sample:{k}": v for k, v in self.samples.items()}
        arrays.update({f"replan:{k}": v for k, v in self.replans.items()})
        for k in ("initial_sequence", "initial_pose", "initial_twist", "initial_accel",
                  "global_means", "global_covs"):
            v = getattr(self, k)
            if v is not None:
                arrays[k] = np.asarray(v)
        save_archive(path, TRACE_KIND, TRACE_VERSION, arrays, dict(self.meta))

    @classmethod
    def load(cls, path) -> ExecutionTrace:
        arrays, meta = load_archive(path, TRACE_KIND, (1, TRACE_VERSION))
        tr = cls()
        tr.samples = {k.split(":", 1)[1]: v for k, v in arrays.items() if k.startswith("sample:")}
        if "anchor_pose" not in tr.samples and "ref_pose" in tr.samples:  # version 1
            tr.samples["anchor_pose"] = np.array(tr.samples["ref_pose"], copy=True)
        tr.replans = {k.split(":", 1)[1]: v for k, v in arrays.items() if k.startswith("replan:")}
        for k in ("initial_sequence", "initial_pose", "initial_twist", "initial_accel",
                  "global_means", "global_covs"):
            setattr(tr, k, arrays.get(k))
        tr.meta = {k: v for k, v in meta.items()
                   if k not in ("format", "version", "lfd_version", "created")}
        return tr


# ---------------------------------------------------------------------------------------------
# Small compiled helpers of the 1 kHz loop
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _reference_at(pose, vel, acc, i, h, out):  # pragma: no cover - compiled
    """Reference at ``t_i + h`` of a plan with the acceleration held over each step:
    ``out`` = :attr:`Reference.packed` (``[pose (7), twist (6), accel (6)]``, the layout of
    :data:`REF_POSE`, :data:`REF_TWIST`, :data:`REF_ACCEL`), pose ``Exp_{pose_i}(h v_i +
    h^2/2 a_i)``."""
    for a in range(3):
        out[a] = pose[i, a] + h * vel[i, a] + 0.5 * h * h * acc[i, a]
    wx = h * vel[i, 3] + 0.5 * h * h * acc[i, 3]
    wy = h * vel[i, 4] + 0.5 * h * h * acc[i, 4]
    wz = h * vel[i, 5] + 0.5 * h * h * acc[i, 5]
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    k = 0.5 - th * th / 48.0 if th < 1e-4 else math.sin(0.5 * th) / th
    ew, ex, ey, ez = math.cos(0.5 * th), k * wx, k * wy, k * wz
    qw, qx, qy, qz = pose[i, 3], pose[i, 4], pose[i, 5], pose[i, 6]
    rw = ew * qw - ex * qx - ey * qy - ez * qz
    rx = ew * qx + ex * qw + ey * qz - ez * qy
    ry = ew * qy - ex * qz + ey * qw + ez * qx
    rz = ew * qz + ex * qy - ey * qx + ez * qw
    n = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    out[3], out[4], out[5], out[6] = rw / n, rx / n, ry / n, rz / n
    for a in range(6):
        out[7 + a] = vel[i, a] + h * acc[i, a]
        out[13 + a] = acc[i, a]


@numba.njit(cache=True)
def _log_gauss_row(y, means, Linv, logdet, floor):  # pragma: no cover - compiled
    """``log(N(y | mu_k, Sigma_k) + exp(floor))`` for all k on R^3 x S^3 (``Linv``: inverse
    Cholesky factors): the Gaussians plus a uniform outlier density (``floor = -inf``: none)."""
    K = means.shape[0]
    out = np.empty(K)
    e = np.empty(6)
    for k in range(K):
        for a in range(3):
            e[a] = y[a] - means[k, a]
        # Log_mu(y): rotation vector of y_q * mu_q^-1 (shorter way)
        mw, mx, my, mz = means[k, 3], -means[k, 4], -means[k, 5], -means[k, 6]
        yw, yx, yy, yz = y[3], y[4], y[5], y[6]
        w = yw * mw - yx * mx - yy * my - yz * mz
        x = yw * mx + yx * mw + yy * mz - yz * my
        yv = yw * my - yx * mz + yy * mw + yz * mx
        z = yw * mz + yx * my - yy * mx + yz * mw
        e[3], e[4], e[5] = qlog(w, x, yv, z, 1e-9)
        m = 0.0
        for a in range(6):
            v = 0.0
            for b in range(a + 1):
                v += Linv[k, a, b] * e[b]
            m += v * v
        v = -0.5 * (6.0 * math.log(2.0 * math.pi) + logdet[k] + m)
        if floor > v:
            v, floor_ = floor, v
        else:
            floor_ = floor
        out[k] = v if floor_ == -np.inf else v + math.log1p(math.exp(floor_ - v))
    return out


# ---------------------------------------------------------------------------------------------
# The executor's state
# ---------------------------------------------------------------------------------------------
#: The packed layout of a :class:`Reference` (the compiled :func:`_reference_at` fills it in
#: place at every control step): ``[pose (7) | twist (6) | accel (6)]``.
REF_POSE = slice(0, 7)
REF_TWIST = slice(7, 13)
REF_ACCEL = slice(13, 19)
REF_SIZE = 19


class Reference:
    """A pose, twist and acceleration on R^3 x S^3 at one instant, e.g. ``y*, y*', y*''``.

    ``pose`` (7,): position [m] and unit quaternion ``(w, x, y, z)``; ``twist`` (6,): [m/s,
    rad/s]; ``accel`` (6,): [m/s^2, rad/s^2]. The three are views of one buffer ``packed``
    (layout :data:`REF_POSE`, :data:`REF_TWIST`, :data:`REF_ACCEL`, the only place that knows
    it), so that the compiled :func:`_reference_at` writes all of them in one call; assign
    into them (``ref.pose[:] = ...``), never rebind them.
    """

    __slots__ = ("packed", "pose", "twist", "accel")

    def __init__(self, pose: np.ndarray):
        self.packed = np.zeros(REF_SIZE)
        self.pose = self.packed[REF_POSE]
        self.twist = self.packed[REF_TWIST]
        self.accel = self.packed[REF_ACCEL]
        self.pose[:] = pose


@dataclass
class GlobalGMM:
    """The global Gaussians for one set of perceived frames (Alg. 1 line 8) and the Viterbi's
    observation densities ``N(y | mu_k, Sigma_k + R) + uniform`` derived from them."""

    frame_key: np.ndarray  #: the frames' poses, concatenated: a change triggers a recomputation
    means: np.ndarray  #: (K, 7) global means ``mu_k`` (m, unit quaternion)
    covs: np.ndarray  #: (K, 6, 6) covariances ``Sigma_k`` in the tangent space (m^2, rad^2)
    prec: np.ndarray  #: (K, 6, 6) precisions ``Sigma_k^-1``, symmetrised: the LQT's weights
    Linv: np.ndarray | None = None  #: (K, 6, 6) inverse Cholesky factors of ``Sigma_k + R``
    logdet: np.ndarray | None = None  #: (K,) ``log det(Sigma_k + R)``
    floor: float = -np.inf  #: log of the uniform outlier density (-inf: none)


@dataclass
class Plan:
    """The LQT's reference from time ``t0`` on, on the 10 ms grid: ``pose`` (H, 7), ``twist``
    (H, 6), ``accel`` (H, 6) = ``Y*, Y*', Y*''``, the component ``seq`` (H,) tracked at each
    step (``k_y``'s steps carry ``s*_t``) and ``next_component`` (H,), per step the next
    different component of ``seq`` (-1 in the last segment; the force blend's target)."""

    t0: float
    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    seq: np.ndarray
    next_component: np.ndarray


@dataclass
class CachedGains:
    """Riccati gains ``gains`` computed at time ``t0`` for the component sequence ``seq``."""

    t0: float
    seq: np.ndarray
    gains: LQTGains


@dataclass
class ComponentGains:
    """Per component ``k`` what eq. 8 commands in it: compliance ``S[k] = K_k^-1``, stiffness
    ``K[k] = sym(S[k]^-1)`` (as :meth:`SkillExecutor._set_stiffness` computes it, one array
    each, so that re-commanding a component is recognised as no change) and the feed-forward
    gain ``ff[k]`` (1: the reference's derivatives are fed forward, 0: not)."""

    S: list[np.ndarray]
    K: list[np.ndarray]
    ff: np.ndarray


@dataclass
class SwitchBlend:
    """The command at the last component switch, blended from (compliance ``S``, feed-forward
    ``ff``) towards the new component's; ``pose``: ``y*`` at the switch, ``time`` [s],
    ``previous``: the component before it."""

    S: np.ndarray
    pose: np.ndarray
    time: float
    ff: float
    previous: int


@dataclass
class ReplanBlend:
    """force_blend: the command (anchor ``offset``, compliance ``S``, feed-forward ``ff``) when
    a re-plan changed the blended pair at ``time`` [s]; the command moves from it to the new
    one within :data:`REPLAN_BLEND`."""

    offset: np.ndarray
    S: np.ndarray
    ff: float
    time: float


@dataclass
class RunState:
    """Everything one :meth:`SkillExecutor.run` changes, created by
    :meth:`SkillExecutor._start`. Units: m, rad, s, N, Nm."""

    trace: ExecutionTrace  #: what the run records
    start_pose: np.ndarray  #: (7,) the TCP pose when the run started: the "robot" frame
    model: ComponentGains  #: per component: compliance, stiffness, feed-forward gain
    ref: Reference  #: ``y*, y*', y*''`` at the control time
    cmd: Reference  #: what eq. 8 was last given: the spring's anchor, ``g y*'``, ``g y*''``
    Lam: np.ndarray  #: (6, 6) task-space inertia at the newest sample (identity without model)
    component: int  #: the commanded component ``s*_t``
    ff: float  #: the commanded feed-forward gain ``g``
    progress_weights: np.ndarray  #: (6,) metric of the blends' progress (rotation_length^2)
    tau: float = 0.0  #: control time [s]
    sample: int = 0  #: index ``l`` of the newest 10 ms sample (time ``l * DT``)
    # frames -> global GMM
    gmm: GlobalGMM | None = None
    R_lqt: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    """(6, 6) the initial synthesis' LQT residual, added to the observation covariances"""
    # observe
    observed: list[np.ndarray] = field(default_factory=list)  #: virtual attractors ``y_1..y_t``
    y_last: np.ndarray | None = None  #: the newest virtual attractor ``y_t``
    x_last: np.ndarray | None = None  #: the newest measured pose ``x_t``
    v_last: np.ndarray | None = None  #: the newest measured twist ``x'_t``
    v_prev: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """twist at the previous sample (finite-difference acceleration ``x''``)"""
    cmd_twist_prev: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """commanded twist at the previous sample (finite-difference ``y*''_c``)"""
    # transition check (eq. 9)
    outside: int = 0  #: consecutive samples with ``y_t`` outside the current Gaussian's gate
    # LQT
    plan: Plan | None = None  #: the reference being executed
    riccati: CachedGains | None = None  #: the last Riccati gains, reused when still valid
    lqt_warnings: int = 0  #: LQT solves that stopped at ``lqt_max_iter``
    # command (eq. 8): gains and their blends
    S_cmd: np.ndarray | None = None  #: commanded compliance
    K_cmd: np.ndarray | None = None  #: commanded stiffness
    D_cmd: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    """the controller's damping for ``K_cmd`` (its rule, :func:`critical_damping_inertia`)"""
    gains_changed: bool = False  #: ``K_cmd`` not yet sent to the world
    next_component: int = -1  #: the plan's next component after ``component`` (-1: none)
    switch: SwitchBlend | None = None  #: the blend after the last component switch
    offset: np.ndarray | None = None  #: force_blend's anchor offset ``o`` (None: zero)
    offset_cmd: np.ndarray | None = None  #: the offset of the last command (the observation's)
    track: np.ndarray | None = None  #: tracking_integral's position offset (None: off)
    wrench_u: np.ndarray | None = None  #: wrench_integral's wrench ``u`` (None: off)
    wrench_shift: np.ndarray | None = None  #: ``K^-1 u``, the anchor's move for ``u``
    wrench_dirty: bool = False  #: ``u`` or ``K`` changed since ``wrench_shift``
    anchor: np.ndarray | None = None  #: the skill's anchor of the last command (before ``u``)
    accel_error: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """commanded minus measured acceleration over the last interval (finite differences)"""
    blend_pair: tuple[int, int] | None = None  #: force_blend's components ``(a, b)``
    replan_blend: ReplanBlend | None = None  #: force_blend's move after a changed pair
    # gripper
    grip_cmd: tuple[float, float] | None = None  #: the last (width [m], force [N]) sent
    grip_pending: tuple[tuple[float, float], float] | None = None
    """a requested (width, force) and the time [s] since which it has been requested"""

# ---------------------------------------------------------------------------------------------
# The executor (Alg. 1, lines 4-11)
# ---------------------------------------------------------------------------------------------
def _terminal_component(skill: ForcefulSkill) -> int:
    """The component the skill ends in: no outgoing transition (the chain's last), or, if every
    component has one, the one the demonstrations end in most often."""
    m = skill.model
    term = np.flatnonzero(np.all(~np.isfinite(m.log_trans), axis=1))
    ends = np.bincount([int(r[-1].argmax()) for r in m.responsibilities],
                       minlength=skill.n_components)
    if len(term) == 1:
        return int(term[0])
    if len(term) > 1:
        return int(term[np.argmax(ends[term])])
    return int(np.argmax(ends))


def _next_components(seq: np.ndarray) -> np.ndarray:
    """Per step of a state sequence, the next different component (-1 in the last segment)."""
    seq = np.asarray(seq, dtype=np.int64)
    out = np.full(len(seq), -1, dtype=np.int64)
    if len(seq) < 2:
        return out
    change = np.flatnonzero(seq[1:] != seq[:-1])  # steps i with seq[i + 1] != seq[i]
    j = np.searchsorted(change, np.arange(len(seq)), side="left")  # first change at or after i
    ok = j < len(change)
    out[ok] = seq[change[j[ok]] + 1]
    return out


def _default_inertia(world) -> Callable[[np.ndarray], np.ndarray] | None:
    """Task-space inertia ``Lambda(q) = (J M^-1 J^T)^-1`` from the controller's model."""
    kin = getattr(world, "kinematics", None)
    if kin is None or not hasattr(kin, "jacobian") or not hasattr(kin, "mass_matrix"):
        return None

    def inertia(q):
        J = kin.jacobian(q)
        M = kin.mass_matrix(q)
        A = J @ np.linalg.solve(M, J.T)
        Lam = np.linalg.inv(A + 1e-6 * np.eye(6))
        return 0.5 * (Lam + Lam.T)

    return inertia


class SkillExecutor:
    """Execute a :class:`~lfd.skill.ForcefulSkill` on a world (paper Alg. 1, lines 4-11).

    Parameters
    ----------
    skill : a fitted skill.
    world : the robot interface (``observe``, ``command``, ``step``, ``set_gripper``, ``dt``;
        ``kinematics`` for the task inertia, see :func:`_default_inertia`).
    perceive : callable returning the current poses of the task frames by name (e.g.
        :meth:`lfd.sim.tasks.common.Task.frames`); called at every re-plan. The ``"robot"``
        frame is always the TCP pose observed when :meth:`run` starts.
    duration : the skill's duration [s]; the Viterbi horizon is ``T = round(duration / 10 ms)``.
    config : :class:`ExecutionConfig`.
    inertia : optional ``Lambda(q)`` (6x6) callable; default from ``world.kinematics``.

    :meth:`run` keeps everything it changes in :attr:`state` (:class:`RunState`); the
    attributes set here are constant over runs.
    """

    def __init__(self, skill: ForcefulSkill, world, perceive: Callable[[], Mapping],
                 duration: float, config: ExecutionConfig | None = None, *,
                 inertia: Callable[[np.ndarray], np.ndarray] | None = None,
                 meta: dict | None = None):
        skill._require_fitted()
        self.skill = skill
        self.world = world
        self.perceive = perceive
        self.cfg = ExecutionConfig() if config is None else config
        self.dt = float(world.dt)
        spc = DT / self.dt
        if abs(spc - round(spc)) > 1e-9 or round(spc) < 1:
            raise ValueError(f"the control period {self.dt} s must divide the model's {DT} s")
        self.spc = int(round(spc))  #: control steps per 10 ms sample
        if not (np.isfinite(duration) and duration > 2 * DT):
            raise ValueError(f"duration must be > {2 * DT} s, got {duration!r}")
        self.duration = float(duration)
        self.T = int(round(self.duration / DT))  #: the Viterbi horizon (10 ms steps)
        self.n_ctrl = int(round(self.duration / self.dt))  #: control steps of a run
        hz = self.cfg.replan_hz
        if hz == 0:
            self.replan_every = 0
        else:
            every = 1.0 / (hz * self.dt)
            if every < 1 - 1e-9 or abs(every - round(every)) > 1e-6:
                raise ValueError(f"replan_hz = {hz} must divide the control rate "
                                 f"{1 / self.dt:g} Hz")
            self.replan_every = int(round(every))  #: control steps per re-plan (0: none)
        self.inertia = _default_inertia(world) if inertia is None else inertia
        #: the wrench-balance integral's gain (0 without an arm model: no balance to form)
        self._wrench_gain = self.cfg.wrench_integral if self.inertia is not None else 0.0
        m = skill.model
        self.hsmm = OnlineViterbi(m.log_pi, m.log_trans, m.dur_mean, m.dur_std, self.T)
        self.terminal = _terminal_component(skill)
        self.meta = dict(meta or {})
        #: the longest transition ``k_y`` [10 ms steps]
        self.max_transition_steps = int(round(self.cfg.max_transition / DT))
        sp, sr = self.cfg.transition_noise
        #: the observation's own noise, added to the covariance of the transition check
        self.transition_noise_cov = np.diag([sp * sp] * 3 + [sr * sr] * 3)
        self.state: RunState | None = None

    # ------------------------------------------------------------------------------------
    # Alg. 1
    # ------------------------------------------------------------------------------------
    def run(self, progress: bool = False) -> ExecutionTrace:
        """Execute for :attr:`duration` seconds; returns the :class:`ExecutionTrace`."""
        self.state = st = self._start()
        self._initial_synthesis()
        bar = None
        if progress:
            from tqdm.auto import tqdm  # deferred: only for progress=True

            bar = tqdm(total=self.n_ctrl, desc=f"run {self.skill.skill or ''}", unit="ms",
                       mininterval=0.5)
        for j in range(self.n_ctrl):
            self._control_step(j)
            if bar is not None and j % 100 == 0:
                bar.update(100)
        if bar is not None:
            bar.close()
        st.trace.meta["lqt_convergence_warnings"] = int(st.lqt_warnings)
        if st.wrench_u is not None:
            st.trace.meta["wrench_integral_u"] = [round(float(c), 4) for c in st.wrench_u]
        st.trace.meta["replan"] = st.trace.replan_stats()
        return st.trace.finish()

    def _initial_synthesis(self) -> None:
        """Sec. V-B.1: frames -> global GMM, the observation of step 1, Viterbi, LQT (and,
        with ``lqt_residual_noise``, the LQT's residual into the observation model)."""
        st = self.state
        self._frames_to_global_gmm()
        self._observe(0)
        self._replan(0.0, initial=True)
        if self.cfg.lqt_residual_noise:
            # a perfectly executed plan is observed along Y*, which reaches each component's
            # mean only after the LQT's smoothing: that residual is part of the observation noise
            seq, Y = st.trace.initial_sequence, st.trace.initial_pose
            r = R3S3.log(st.gmm.means[seq], Y)
            R = r.T @ r / len(r)
            st.R_lqt = 0.5 * (R + R.T)
            self._set_observation_model()

    def _control_step(self, j: int) -> None:
        """Alg. 1 lines 6-11 at control step ``j`` (time ``j dt``): observe (every 10 ms),
        re-plan (every ``replan_every`` steps while a step of the horizon is left), command
        (eq. 8), then advance the world by one control period."""
        st = self.state
        tau = j * self.dt
        st.tau = tau
        if j > 0 and j % self.spc == 0:
            st.sample = j // self.spc
            self._observe(st.sample)
        if (j > 0 and self.replan_every and j % self.replan_every == 0
                and st.sample + 1 <= self.T - 1):
            self._replan(tau)
        self._command(tau)
        self.world.step(1)

    def _replan(self, tau: float, initial: bool = False) -> None:
        """Alg. 1 lines 8-11 at time ``tau``: frames -> global GMM; Viterbi (eq. 2);
        transition check and prepend (eq. 9); LQT. The Viterbi comes first because the
        transition check needs its current component ``s*_t``."""
        t0 = time.perf_counter()
        gmm_updated = self._frames_to_global_gmm()
        s, logp = self._viterbi()
        z_pose, z_twist = self._transition_start(initial)
        d_y = self._transition_check(s[0], z_pose)
        seq, mu = self._prepend_transition(s, d_y, z_pose)
        res, reused = self._lqt(tau, seq, mu, d_y, z_pose, z_twist)
        self.state.plan = Plan(tau, np.ascontiguousarray(res.pose), np.ascontiguousarray(res.vel),
                               np.ascontiguousarray(res.acc), seq, _next_components(seq))
        ms = 1e3 * (time.perf_counter() - t0)
        self._record_replan(tau, ms, d_y, logp, res, reused, gmm_updated, seq, initial)

    # ------------------------------------------------------------------------------------
    # Frames -> global GMM (Alg. 1 line 8)
    # ------------------------------------------------------------------------------------
    def _frames_to_global_gmm(self) -> bool:
        """Global GMM for the perceived frames; recomputed only if a frame moved (then the
        observation model too, and the Riccati gains are invalid). Returns whether it was."""
        st = self.state
        poses = self._perceived()
        key = np.concatenate([np.asarray(poses[f], dtype=float).ravel()
                              for f in self.skill.frame_names])
        if st.gmm is not None and np.array_equal(key, st.gmm.frame_key):
            return False
        frames = self.skill.frames_from_poses(poses)
        means, covs = self.skill.global_gaussians(frames)
        P = np.linalg.inv(covs)
        st.gmm = GlobalGMM(frame_key=key, means=np.ascontiguousarray(means), covs=covs,
                           prec=np.ascontiguousarray(0.5 * (P + np.swapaxes(P, 1, 2))))
        self._set_observation_model()
        st.riccati = None
        return True

    def _perceived(self) -> dict:
        poses = dict(self.perceive())
        if "robot" in self.skill.frame_names:
            poses["robot"] = self.state.start_pose
        return poses

    def _set_observation_model(self) -> None:
        """The Viterbi's observation densities ``N(y | mu_k, Sigma_k + R)`` (plus the outlier
        floor), the final observation, and the past observations under them. ``R`` is the
        residual of the initial synthesis' LQT around the means it tracks (zero before it)."""
        st = self.state
        gmm = st.gmm
        C = gmm.covs + st.R_lqt
        L = np.linalg.cholesky(C)
        gmm.Linv = np.ascontiguousarray(np.linalg.inv(L))
        gmm.logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
        peak = -0.5 * (6.0 * np.log(2.0 * np.pi) + gmm.logdet)
        c = self.cfg.outlier_sigma
        gmm.floor = float(peak.min() - 0.5 * c * c) if c > 0 else -np.inf
        if self.cfg.final_observation:
            fin = _log_gauss_row(gmm.means[self.terminal], gmm.means, gmm.Linv, gmm.logdet,
                                 gmm.floor)
            self.hsmm.set_final(fin)
        else:
            self.hsmm.set_final(None)
        self.hsmm.reset()
        for y in st.observed:
            self.hsmm.observe(_log_gauss_row(y, gmm.means, gmm.Linv, gmm.logdet, gmm.floor))

    # ------------------------------------------------------------------------------------
    # Observe (Alg. 1 line 7): the virtual attractor, eq. 5
    # ------------------------------------------------------------------------------------
    def _observe(self, ell: int) -> None:
        """Sample ``ell`` (t = ell * 10 ms): measurements, the virtual attractor, its
        log-likelihoods (Viterbi step ``ell + 1``), and the trace row."""
        st = self.state
        o = self.world.observe()
        x, v, f = o.tcp_pose, o.tcp_twist, o.wrench
        # the gains eq. 8 used over the last interval: the commanded K and the controller's
        # damping rule for it (critical w.r.t. Lambda)
        modal_damping(st.K_cmd, st.Lam, 1.0, st.D_cmd)  # into st.D_cmd
        k, K, D = st.component, st.K_cmd, st.D_cmd
        y = self._virtual_attractor(ell, x, v, f)
        st.observed.append(y)
        st.y_last, st.x_last, st.v_last = y, x, v
        gmm = st.gmm
        if ell + 1 <= self.T - 1 and gmm is not None:
            self.hsmm.observe(_log_gauss_row(y, gmm.means, gmm.Linv, gmm.logdet, gmm.floor))
        if self.inertia is not None:
            st.Lam = self.inertia(o.q)
        ki = self.cfg.tracking_integral
        if (ki > 0.0 and ell > 0 and st.ff >= 0.5
                and np.linalg.norm(st.ref.twist[:3]) < self.cfg.tracking_integral_speed):
            if st.track is None:
                st.track = np.zeros(3)
            st.track += ki * DT * (st.cmd.pose[:3] - st.track - x[:3])
            n = np.linalg.norm(st.track)
            if n > self.cfg.tracking_integral_max:
                st.track *= self.cfg.tracking_integral_max / n
        if self._wrench_gain > 0.0 and ell > 0:
            self._integrate_wrench(x, v, f)
        self._blend_stiffness()
        self._record_sample(ell, o, k, K, D, y)

    def _integrate_wrench(self, x: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
        """:attr:`ExecutionConfig.wrench_integral`: integrate the residual of eq. 8's balance
        over the last interval into ``u``."""
        st, cfg = self.state, self.cfg
        r = (st.K_cmd @ log_pose(x, st.anchor, np.empty(6)) + st.D_cmd @ (st.cmd.twist - v)
             + f)
        r += st.Lam @ st.accel_error
        if st.wrench_u is None:
            st.wrench_u = np.zeros(6)
        if cfg.wrench_integral_speed > 0 and np.linalg.norm(v[:3]) > cfg.wrench_integral_speed:
            return
        u = st.wrench_u
        u += self._wrench_gain * DT * r
        for sl, bound in ((slice(0, 3), cfg.wrench_integral_max[0]),
                          (slice(3, 6), cfg.wrench_integral_max[1])):
            n = np.linalg.norm(u[sl])
            if n > bound:
                u[sl] *= bound / n
        st.wrench_dirty = True

    def _virtual_attractor(self, ell: int, x: np.ndarray, v: np.ndarray,
                           f: np.ndarray) -> np.ndarray:
        """``y_l`` of the module docstring (``observation``) from the measured pose ``x``, twist
        ``v`` and wrench ``f`` and what eq. 8 was given over the last interval."""
        st = self.state
        cmd = st.cmd  # what eq. 8 was given
        a = (v - st.v_prev) / DT if ell > 0 else np.zeros(6)
        ar = (cmd.twist - st.cmd_twist_prev) / DT if ell > 0 else np.zeros(6)
        st.v_prev, st.cmd_twist_prev = v.copy(), cmd.twist.copy()
        st.accel_error = ar - a
        K, D = st.K_cmd, st.D_cmd
        # Exp of one pose: the compiled exp_pose (R3S3.exp's operations, the same bits)
        if not self.skill.use_force:
            y = x.copy()
        elif self.cfg.observation == "eq5":
            u = self.skill.K_d @ v + a - f
            y = exp_pose(x, np.linalg.solve(K, u), np.empty(7))
        elif self.cfg.observation == "controller":
            u = D @ (v - cmd.twist) + st.Lam @ (a - ar) - f
            y = exp_pose(x, np.linalg.solve(K, u), np.empty(7))
        else:  # eq. 8's closed loop under tracking (x' = y*', x'' = y*''): K (y - x) = -f
            y = exp_pose(x, np.linalg.solve(K, -f), np.empty(7))
        if st.offset_cmd is not None:  # force_blend: the spring's anchor was y* + o
            y = exp_pose(y, -st.offset_cmd, np.empty(7))
        y[3:] /= np.linalg.norm(y[3:])
        return y

    def _record_sample(self, ell: int, o, k: int, K: np.ndarray, D: np.ndarray,
                       y: np.ndarray) -> None:
        st = self.state
        s = st.trace.samples
        s["time"].append(ell * DT)
        s["ref_pose"].append(st.ref.pose.copy())
        s["anchor_pose"].append(st.cmd.pose.copy())
        s["ref_twist"].append(st.ref.twist.copy())
        s["ref_accel"].append(st.ref.accel.copy())
        s["stiffness"].append(K.copy())
        s["damping"].append(D.copy())
        s["component"].append(k)
        s["pose"].append(o.tcp_pose)
        s["twist"].append(o.tcp_twist)
        s["wrench"].append(o.wrench)
        s["observation"].append(y)
        s["gripper_width"].append(o.gripper_width)
        s["gripper_command"].append(st.grip_cmd[0] if st.grip_cmd else np.nan)

    # ------------------------------------------------------------------------------------
    # Viterbi (eq. 2), transition (eq. 9), LQT (Alg. 1 lines 9-11)
    # ------------------------------------------------------------------------------------
    def _viterbi(self) -> tuple[np.ndarray, float]:
        """Eq. 2 over the observed past and the unobserved future: ``s*_t..s*_T`` and the
        log-probability of the whole best sequence (:meth:`OnlineViterbi.plan`)."""
        s, logp, _ = self.hsmm.plan()
        return s, logp

    def _transition_start(self, initial: bool) -> tuple[np.ndarray, np.ndarray]:
        """The state ``z`` (pose, twist) the new reference starts from: the robot at rest for
        the initial synthesis, then the measured state (``transition_start="measured"``) or the
        current reference (``"reference"``, default; see the module docstring)."""
        st = self.state
        if initial or self.cfg.transition_start == "measured":
            if initial:
                return st.x_last.copy(), np.zeros(6)
            o = self.world.observe()
            return o.tcp_pose, o.tcp_twist
        return st.ref.pose.copy(), st.ref.twist.copy()

    def _transition_check(self, current: int, z_pose: np.ndarray) -> int:
        """Eq. 9's trigger: the number ``d_y`` of steps of the transition ``k_y`` (0: none).

        ``y_t`` must have been outside the current component's Gaussian (plus
        :attr:`transition_noise_cov`) at the gate for ``transition_persistence`` consecutive
        samples; ``d_y`` then grows with the distance from ``z`` (transition speed
        ``1 / transition_steps_per_m``), at most :attr:`max_transition_steps`."""
        st, cfg = self.state, self.cfg
        e = log_pose(z_pose, st.y_last, np.empty(6))
        maha2 = float(e @ np.linalg.solve(st.gmm.covs[current] + self.transition_noise_cov, e))
        dist = float(np.linalg.norm(e[:3]) + cfg.rotation_length * np.linalg.norm(e[3:]))
        st.outside = st.outside + 1 if maha2 > cfg.transition_gate else 0
        d_y = 0
        if st.outside >= cfg.transition_persistence:
            d_y = min(int(round(cfg.transition_steps_per_m * dist)), self.max_transition_steps)
        return d_y

    def _prepend_transition(self, s: np.ndarray, d_y: int,
                            z_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 9: ``k_y`` (``d_y`` steps with ``s*_t``'s covariance and stiffness) before
        ``s*_t..s*_T``. Returns the component of every step and the means tracked: the global
        means, and for ``k_y`` a geodesic ramp from ``z`` to the via-point ``y_t``."""
        gmm = self.state.gmm
        seq = np.concatenate([np.full(d_y, s[0], dtype=np.int64), s]) if d_y else s
        mu = gmm.means[seq]
        if d_y:  # the transition: a geodesic ramp from z to the via-point y_t in d_y steps
            y = self.state.y_last
            ramp = (np.arange(1, d_y + 1) / d_y)[:, None]
            mu[:d_y] = R3S3.exp(z_pose[None], ramp * R3S3.log(z_pose, y)[None])
        return seq, mu

    def _lqt(self, tau: float, seq: np.ndarray, mu: np.ndarray, d_y: int, z_pose: np.ndarray,
             z_twist: np.ndarray):
        """LQT on R^3 x S^3 from ``z`` through ``mu`` with the precisions of ``seq``:
        (:class:`lfd.lqt.LQTPoseResult`, whether the Riccati gains were reused). The gains are
        the tail of the previous ones if the sequence is unchanged from here on; the solve is
        warm-started with the previous plan."""
        st, cfg = self.state, self.cfg
        H = len(seq)
        G, reused = None, False
        if st.riccati is not None and d_y == 0:
            cached = st.riccati
            off = int(round((tau - cached.t0) / DT))
            if (abs(tau - cached.t0 - off * DT) < 1e-9 and 0 <= off < len(cached.seq)
                    and len(cached.seq) - off == H and np.array_equal(cached.seq[off:], seq)):
                G = cached.gains.tail(off) if off else cached.gains
                reused = True
        if G is None:
            G = lqt_gains(st.gmm.prec[seq], DT, order=2, r=cfg.lqt_r)
            st.riccati = CachedGains(tau, seq, G)
        init = None
        if st.plan is not None:
            off = min(int(round((tau - st.plan.t0) / DT)), len(st.plan.pose) - 1)
            prev = st.plan.pose[off:]
            init = np.empty((H, 7))
            m = min(H - d_y, len(prev))
            init[d_y:d_y + m] = prev[:m]
            init[d_y + m:] = prev[-1]
            init[:d_y] = z_pose
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LQTConvergenceWarning)
            res = lqt_pose(mu, None, DT, gains=G, x0=z_pose, v0=z_twist, init=init,
                           tol=cfg.lqt_tol, max_iter=cfg.lqt_max_iter)
        st.lqt_warnings += sum(issubclass(w.category, LQTConvergenceWarning) for w in caught)
        return res, reused

    def _record_replan(self, tau, ms, d_y, logp, res, reused, gmm_updated, seq, initial):
        trace = self.state.trace
        r = trace.replans
        r["replan_time"].append(tau)
        r["replan_ms"].append(ms)
        r["d_y"].append(d_y)
        r["log_prob"].append(logp)
        r["lqt_iterations"].append(res.iterations)
        r["gains_reused"].append(reused)
        r["gmm_updated"].append(gmm_updated)
        if initial:
            gmm = self.state.gmm
            trace.initial_sequence = seq.copy()
            trace.initial_pose = res.pose.copy()
            trace.initial_twist = res.vel.copy()
            trace.initial_accel = res.acc.copy()
            trace.global_means = gmm.means.copy()
            trace.global_covs = gmm.covs.copy()

    # ------------------------------------------------------------------------------------
    # Command (eq. 8)
    # ------------------------------------------------------------------------------------
    def _command(self, tau: float) -> None:
        """Reference of the current plan at ``tau``; eq. 8 via ``world.command``."""
        st = self.state
        k = self._reference_at(tau)
        ref, cmd = st.ref, st.cmd
        # eq. 8 with the reference's derivatives scaled by the feed-forward gain (1: tracking;
        # 0: the attractor as the anchor of the spring, damping w.r.t. the world, eq. 5's model)
        g = st.ff
        if g > 0.0:  # in place (g * ref.twist without a temporary: the same products)
            np.multiply(ref.twist, g, out=cmd.twist)
            np.multiply(ref.accel, g, out=cmd.accel)
        else:
            cmd.twist[:] = 0.0
            cmd.accel[:] = 0.0
        if k != st.component:
            st.switch = SwitchBlend(st.S_cmd.copy(), ref.pose.copy(), tau, st.ff, st.component)
            st.component = k
            self._blend_stiffness()
        elif self.cfg.force_blend and (st.offset is not None or st.next_component >= 0
                                       or st.replan_blend is not None):
            self._blend_forces()  # every control step: the offset follows the reference
        # force_blend: the anchor is y* shifted by the stiffness-weighted attractor's offset
        st.offset_cmd = st.offset
        if st.offset is None:
            cmd.pose[:] = ref.pose
        else:  # compiled Exp of one pose, in place (R3S3.exp's operations, the same bits)
            exp_pose(ref.pose, st.offset, cmd.pose)
        if st.track is not None:
            cmd.pose[:3] += st.track
        if self._wrench_gain > 0.0:
            if st.anchor is None:
                st.anchor = cmd.pose.copy()
            else:
                st.anchor[:] = cmd.pose
            if st.wrench_u is not None:
                if st.wrench_shift is None or st.wrench_dirty or st.gains_changed:
                    st.wrench_shift = np.linalg.solve(st.K_cmd, st.wrench_u)
                    st.wrench_dirty = False
                exp_pose(st.anchor, st.wrench_shift, cmd.pose)
        self._gripper(k, tau)
        if st.gains_changed:
            self.world.command(cmd.pose, cmd.twist, cmd.accel, st.K_cmd)
            st.gains_changed = False
        else:
            self.world.command(cmd.pose, cmd.twist, cmd.accel)

    def _reference_at(self, tau: float) -> int:
        """``st.ref`` = the plan's ``y*, y*', y*''`` at ``tau`` (at rest at its last pose after
        its end); sets the plan's next component and returns the component at ``tau``."""
        st = self.state
        p = st.plan
        x = (tau - p.t0) / DT
        i = int(math.floor(x + 1e-9))
        if i >= len(p.seq) - 1:
            i = len(p.seq) - 1
            _reference_at(p.pose, np.zeros_like(p.twist), np.zeros_like(p.accel), i, 0.0,
                          st.ref.packed)
        else:
            h = max(0.0, (x - i) * DT)
            _reference_at(p.pose, p.twist, p.accel, i, h, st.ref.packed)
        st.next_component = int(p.next_component[i])
        return int(p.seq[i])

    def _set_stiffness(self, S: np.ndarray, K: np.ndarray | None = None) -> None:
        """Command the compliance ``S`` (6x6): ``K = S^-1`` (or the given ``K``); the controller
        damps it by its rule. Nothing to do when ``S`` is the commanded array (the 1 kHz force
        blend calls it at every step)."""
        st = self.state
        if S is st.S_cmd:
            return
        if K is None:
            K = np.linalg.inv(S)
            K = 0.5 * (K + K.T)
        st.K_cmd = np.ascontiguousarray(K)
        st.S_cmd = S
        st.gains_changed = True

    def _blend_stiffness(self) -> None:
        """Compliance between the one at the last component switch and the active component's,
        by the reference's progress from its pose at the switch towards the component's mean
        (force continuity: ``K (y* - x)`` does not jump when the stiffness changes)."""
        st = self.state
        k = st.component
        S_k = st.model.S[k]
        g_k = float(st.model.ff[k])
        if self.cfg.force_blend:
            self._blend_forces()
            return
        if not self.cfg.stiffness_blend or st.switch is None:
            st.ff = g_k
            self._set_stiffness(S_k, st.model.K[k])
            return
        sw = st.switch
        alpha = self._progress(sw.pose, st.gmm.means[k])
        if self.cfg.blend_max > 0:
            alpha = max(alpha, min(1.0, (st.tau - sw.time) / self.cfg.blend_max))
        if alpha >= 1.0:
            st.switch = None
        st.ff = (1.0 - alpha) * sw.ff + alpha * g_k
        self._set_stiffness((1.0 - alpha) * sw.S + alpha * S_k)

    def _progress(self, y0: np.ndarray, y1: np.ndarray) -> float:
        """The reference's progress from ``y0`` towards ``y1``, in [0, 1]: its projection on the
        geodesic ``Log_{y0}(y1)`` (rotations weighted by ``rotation_length``)."""
        st = self.state
        return float(_progress_kernel(y0, y1, st.ref.pose, st.progress_weights))

    def _blend_forces(self) -> None:
        """``force_blend``: eq. 8's spring force between two components ``a -> b`` is the blend
        of the forces each component's model predicts, ``(1 - beta) K_a (mu_a - x) + beta K_b
        (mu_b - x)``, with ``beta`` the reference's progress from ``mu_a`` towards ``mu_b``.

        ``a, b`` = (the component before the last switch, the active one) while the reference
        is still on its way from ``mu_a`` (at most ``blend_max`` after the switch), else (the
        active one, the plan's next one): the LQT leaves ``mu_a`` before ``s*`` switches, and a
        stiff ``K_a`` must not act on the way to an attractor ``mu_b`` learned with a softer
        ``K_b`` (a stiff press onset before a soft hold below the surface). Both pairs give the
        same ``beta`` at the switch, so the command is continuous.
        It is the command ``K = K_beta = (1 - beta) K_a + beta K_b`` at ``y*`` shifted by
        ``o = K_beta^-1 ((1 - beta) K_a d_a + beta K_b d_b) - ((1 - beta) d_a + beta d_b)``,
        ``d_k = Log_{y*}(mu_k)`` (the stiffness-weighted attractor minus the blended one, zero
        at ``beta`` = 0 or 1 and for equal stiffnesses); then ``K (y* + o - x) = K_beta (y* -
        ybar) + sum_k w_k K_k (mu_k - x)``: the model's force plus the spring on the LQT's
        deviation from the segment. Coupled blocks (``K_xz``) stay consistent with their means,
        which blending the compliance alone does not do. ``g`` follows ``beta`` too. Evaluated
        at every control step while a blend is active; when a re-plan changes the pair (the
        plan's next component), the command moves from its last value to the new one within
        :data:`REPLAN_BLEND`."""
        st, cfg, model = self.state, self.cfg, self.state.model
        k = st.component
        a = b = k
        beta = 0.0
        if st.switch is not None:
            sw = st.switch
            if sw.previous != k and sw.previous >= 0:
                a, b = sw.previous, k
                beta = self._progress(st.gmm.means[a], st.gmm.means[b])
                if cfg.blend_max > 0:
                    beta = max(beta, min(1.0, (st.tau - sw.time) / cfg.blend_max))
            if a == b or beta >= 1.0:
                st.switch = None
                a = b = k
        if a == b:
            n = st.next_component
            if n >= 0 and n != k:
                a, b = k, n
                beta = self._progress(st.gmm.means[a], st.gmm.means[b])
        pair = (a, b) if a != b else None
        if pair != st.blend_pair:
            # a re-plan changed the pair during a blend (e.g. the next component): move from the
            # last command within REPLAN_BLEND so that the anchor does not jump
            if st.offset is not None and cfg.blend_max > 0:
                st.replan_blend = ReplanBlend(st.offset, st.S_cmd.copy(), st.ff, st.tau)
            st.blend_pair = pair
        if a == b or beta <= 0.0 or beta >= 1.0:
            c = b if beta >= 1.0 else a
            off, g, S, Kbeta = None, float(model.ff[c]), model.S[c], model.K[c]
        else:
            off, Kbeta, S = _force_blend_kernel(st.ref.pose, st.gmm.means[a], st.gmm.means[b],
                                                model.K[a], model.K[b], beta)
            g = (1.0 - beta) * float(model.ff[a]) + beta * float(model.ff[b])
        if st.replan_blend is not None:
            rb = st.replan_blend
            gam = min(1.0, (st.tau - rb.time) / min(cfg.blend_max, REPLAN_BLEND))
            if gam >= 1.0:
                st.replan_blend = None
            else:
                off = (1.0 - gam) * rb.offset + gam * (np.zeros(6) if off is None else off)
                S, g = (1.0 - gam) * rb.S + gam * S, (1.0 - gam) * rb.ff + gam * g
                Kbeta = None
        st.offset = off
        st.ff = g
        self._set_stiffness(S, Kbeta)

    def _gripper(self, k: int, tau: float) -> None:
        """The gripper channel of component ``k`` (:mod:`lfd.skill`): "move" to the learned
        opening, or "grasp" (learned opening minus :attr:`ExecutionConfig.grasp_margin`, force
        limited). A change is sent once it has been requested without interruption for
        :attr:`ExecutionConfig.gripper_debounce` seconds: near a component boundary two
        consecutive re-plans may place the boundary on either side of the current time, and a
        discrete command must not follow every such flip."""
        sk, st = self.skill, self.state
        if not sk.uses_gripper:
            return
        w = float(sk.gripper_width[k])
        if sk.grasp[k]:
            cmd = (max(w - self.cfg.grasp_margin, 0.0), self.cfg.grasp_force)
        else:
            cmd = (min(max(w, 0.0), 0.08), self.cfg.move_force)
        same = (st.grip_cmd is not None and abs(cmd[0] - st.grip_cmd[0]) <= 5e-4
                and cmd[1] == st.grip_cmd[1])
        if same:
            st.grip_pending = None
            return
        if (st.grip_pending is None or abs(cmd[0] - st.grip_pending[0][0]) > 5e-4
                or cmd[1] != st.grip_pending[0][1]):
            st.grip_pending = (cmd, tau)
        waited = tau - st.grip_pending[1]
        if st.grip_cmd is None or waited >= self.cfg.gripper_debounce - 1e-9:
            self.world.set_gripper(*cmd)
            st.grip_cmd = cmd
            st.grip_pending = None

    # ------------------------------------------------------------------------------------
    def _start(self) -> RunState:
        """A fresh :class:`RunState`: the start pose and inertia observed now, the Viterbi's
        past forgotten, the initial component's gains commanded."""
        cfg, skill = self.cfg, self.skill
        trace = ExecutionTrace(meta={"skill": skill.skill, "duration": self.duration,
                                     "horizon_steps": self.T, "replan_every": self.replan_every,
                                     "use_force": skill.use_force,
                                     **{f"config.{k}": v for k, v in vars(cfg).items()},
                                     **self.meta})
        o = self.world.observe()
        start_pose = o.tcp_pose.copy()
        self.hsmm.reset()
        S_model = [np.ascontiguousarray(S) for S in np.linalg.inv(skill.K)]
        K_model = [np.ascontiguousarray(0.5 * (K + K.T)) for K in np.linalg.inv(np.array(S_model))]
        ff = cfg.feedforward
        N = skill.n_components
        ff_model = (np.ones(N) if ff == "always" else np.zeros(N) if ff == "never"
                    else feedforward_gains(skill.motion_term, skill.force_term,
                                           cfg.free_motion_ratio, cfg.free_motion_band))
        k0 = int(skill.initial_component[0])
        self.state = st = RunState(
            trace=trace, start_pose=start_pose, model=ComponentGains(S_model, K_model, ff_model),
            ref=Reference(start_pose), cmd=Reference(start_pose),
            Lam=np.eye(6) if self.inertia is None else self.inertia(o.q),
            component=k0, ff=float(ff_model[k0]),
            progress_weights=np.array([1.0] * 3 + [cfg.rotation_length ** 2] * 3))
        self._set_stiffness(st.model.S[k0], st.model.K[k0])
        return st


def execute_skill(skill: ForcefulSkill, task, config: ExecutionConfig | None = None, *,
                  progress: bool = False, meta: dict | None = None) -> ExecutionTrace:
    """Run ``skill`` on a task scene (:func:`lfd.sim.tasks.make`) for ``task.T`` seconds with
    the task's perceived frames (:meth:`Task.frames`); returns the :class:`ExecutionTrace`."""
    ex = SkillExecutor(skill, task.world, task.frames, task.T, config, meta=meta)
    return ex.run(progress=progress)
