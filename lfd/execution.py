"""Online execution of a forceful skill (paper Sec. V-B, Alg. 1 lines 4-11).

:class:`SkillExecutor` drives a robot through the small world interface of :mod:`lfd.sim.world`
(``observe()``, ``command(pose, twist, accel, K, D)``, ``step()``, ``set_gripper()``, ``dt``; the
controller's model ``kinematics`` for the task-space inertia ``Lambda``), so the same code could
drive a real Franka. Equations are numbered as in the paper's source (README): (3) impedance
controller, (5) attractor, (8) control law, (9) prepended transition.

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
   (contacts, a push on the tool): median 0.7 mm from ``y*`` over an insert_shaft run.
   ``"eq5"`` is eq. 5 as printed with the active stiffness and the virtual ``K_d = 40 I``,
   ``y_l = Exp_{x_l}(K_l^-1 (K_d x'_l + x''_l - f_l))``: under eq. 8 the arm tracks the reference,
   so this leads ``y*`` by ``K_d K_l^-1 x'`` in every motion (p90 34 mm), and the Viterbi
   advances the plan: up to 0.86 s ahead of the initial synthesis on insert_shaft (0.5 s with
   ``"controller"``), the shaft reaching the gear 0.4 s early. Measured with Fig. 7's
   disturbances (x pushes of 30 N at 30 % and 45 % of the skill, +-20 N along z in contact;
   8 trials each on insert_shaft, press_pcb, slide_peg, mount_gear): 119/128 with
   ``"controller"`` (press_pcb's push between the sites 4/8: the pushed arm's virtual attractor,
   through the sensor's filter and the finite-difference accelerations, re-times the plan by
   about a component and the later, lower reference lets the fingers graze the board), 122/128
   with ``"eq5"``; undisturbed 24/24 both. ``"tracking"`` drops the velocity and acceleration
   terms (``y = x - K^-1 f``): wrong by ``K^-1 D y*'`` whenever the arm is blocked while the
   reference moves. The pose baseline observes ``x``.
3. Its log-likelihoods under the global Gaussians extend the observed past (one row per sample,
   computed once), and eq. 2 with observations ``1..t`` and ``xi_T`` is solved by
   :class:`OnlineViterbi` (identical to :func:`lfd.viterbi.hsmm_viterbi`, tested; ``O(K D^2)`` per
   re-plan). The observation density is the Gaussian **plus a uniform outlier density** at
   ``outlier_sigma`` = 4 standard deviations of the widest component (robust HMM): a contact
   impact makes the virtual attractor jump by centimetres for 10-40 ms, and the Gaussians alone
   (1 mm wide in contact) would make the Viterbi skip several stages on one sample (measured).
4. The transition component ``k_y`` (eq. 9): via-point ``y_t``, covariance and stiffness of the
   current component ``s*_t``, ``d_y`` steps, prepended to ``s*_t..s*_T``. It is inserted when
   ``y_t`` has been outside the current Gaussian (inflated by the observation's own noise
   ``transition_noise``, 1 cm / 0.1 rad) at the chi-square(6) 99.9 % gate for
   ``transition_persistence`` (10) consecutive samples, i.e. for a discrepancy the plan does not
   explain and that is not a transient; ``d_y = round(2000 / m * |Log(z, y_t)|)`` (translation
   plus 0.1 m/rad times rotation: a transition speed of 5 cm/s, at most ``max_transition``),
   and its means ramp along the geodesic from the start state ``z`` to ``y_t``, so the reference
   crosses the via-point at that speed instead of jumping to it (a tight Gaussian repeated
   ``d_y`` times makes the LQT jump; measured: divergence). In the evaluation runs, including
   Fig. 7's disturbances (measured by the wrist sensor, hence explained: ``y_t = y*``) and a 25 N
   push above the sensor, it never fired.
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
``World.command(pose=y*, twist=g y*', accel=g y*'', K=K(t), D=D(t))``:

* **Damping.** The paper's ``K^nu = 40`` is critical damping of a unit mass; the Panda's
  task-space inertia is 6-12 kg, so ``D = 40`` under-damps it. We command ``D = zeta 2
  Lambda^1/2 (Lambda^-1/2 K Lambda^-1/2)^1/2 Lambda^1/2`` (modal critical damping of ``Lambda e''
  + D e' + K e``, ``zeta = damping_ratio = 1``), ``Lambda`` from the controller's model at each
  10 ms sample. The virtual gains of eq. 5 (``K_d = 40``) stay those of the data.
* **Feed-forward** ``g`` (``feedforward``). The attractor is the anchor of a spring in eq. 5's
  model (damping w.r.t. the world), not a trajectory to track. Where the demonstrations pushed,
  the attractor sweeps into the surface at ``f'/K`` while the tool cannot move, and feeding its
  velocity forward turns eq. 8's relative damping into an extra ``D y*'`` of force (measured:
  +100 %, board damaged). Where they moved freely, tracking the attractor's motion matters (a
  spring anchor lags by ``2 sqrt(Lambda/K)``, 0.1-0.2 s: the gripper closed 12 mm above the
  grasp). So ``g = 1`` in components the skill marks as free motion
  (:attr:`lfd.skill.ForcefulSkill.free_motion`: eq. 5's motion term outweighs the wrench) and
  ``g = 0`` in contact components (``"free-motion"``, default; ``"always"``: eq. 8 as printed;
  ``"never"``).
* **Stiffness switching.** ``K_{s*_t}`` jumps at component boundaries while ``y* - x`` may be
  centimetres (a push): the force would jump by the ratio of the stiffnesses (measured: 32 ->
  102 N). At a switch the compliance (and ``g``) is blended from its value at the switch to the
  new component's by the reference's progress from its pose at the switch towards the new
  component's mean (at most ``blend_max`` = 0.5 s), which keeps ``K (y* - x)`` continuous
  (``stiffness_blend``, used when ``force_blend`` is off). ``force_blend`` (default) instead
  blends the spring **forces** the two
  components' models predict, ``(1 - beta) K_a (mu_a - x) + beta K_b (mu_b - x)`` (eq. 8 with
  the stiffness-weighted attractor), ``beta`` the reference's progress from ``mu_a`` to
  ``mu_b``, and already before the switch (towards the plan's next component): the LQT leaves
  a component's mean before ``s*`` switches. With the MAP stiffness prior (:mod:`lfd.skill`)
  press_pcb's stiff press onsets (2200-3000 N/m) are followed by a soft hold (~500 N/m) whose
  attractor lies 60 mm below the board: blending only after the switch, the stiff gain acts
  on the way down (104-111 N on the board, limit 65); with ``force_blend`` the commanded force
  stays between the components' (measured 32-38 N), and coupled blocks (``K_xz``: the
  attractor 10 mm off laterally, consistent only with its own ``K``) stay consistent.
* **Gripper.** The component's learned opening (:mod:`lfd.skill`): "move", or "grasp" = opening
  minus ``grasp_margin`` with ``grasp_force``; a change is sent once requested for
  ``gripper_debounce`` (30 ms): re-plans may move a boundary back and forth across the
  current time.

Reference at the control rate: the LQT holds the acceleration over each 10 ms step, so between
steps ``y*(t_i + h) = Exp_{y*_i}(h y*'_i + h^2/2 y*''_i)``, ``y*'(t_i + h) = y*'_i + h y*''_i``
exactly; evaluated at every 1 kHz step.

Performance: per re-plan one observation row (precomputed inverse Cholesky factors), one forward
step and the combination of :class:`OnlineViterbi`, the gains (reused or one Riccati pass) and
one warm-started :func:`lfd.lqt.lqt_pose`; :attr:`Trace.replans` records each re-plan's wall time
(``replan_ms``).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numba
import numpy as np

from lfd._qkernels import pose_log
from lfd.io import load_archive, save_archive
from lfd.lqt import LQTConvergenceWarning, lqt_gains, lqt_pose
from lfd.manifolds import R3S3
from lfd.skill import DT, FREE_MOTION_RATIO, ForcefulSkill
from lfd.viterbi import default_max_duration, log_duration_probs

__all__ = [
    "ExecutionConfig",
    "OnlineViterbi",
    "SkillExecutor",
    "Trace",
    "TRACE_KIND",
    "TRACE_VERSION",
    "critical_damping_inertia",
    "execute_skill",
]

#: Where the reference's velocity and acceleration are fed forward in eq. 8 (see ExecutionConfig).
FEEDFORWARD = ("free-motion", "always", "never")

#: force_blend: when a re-plan changes the blended pair, the command moves from its last value to
#: the new one within this time [s] (a 10 mm anchor step becomes 0.2 m/s; longer holds keep a
#: stale command against the re-timed plan: press_pcb 5/10 at 0.5 s, missed pins).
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
    """Options of :class:`SkillExecutor` (the module docstring explains and measures each).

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
    damping_ratio : ``zeta`` of the controller damping (modal, w.r.t. the task inertia).
    feedforward : ``"free-motion"`` (default), ``"always"`` (eq. 8 as printed) or ``"never"``:
        where the reference's velocity and acceleration are fed forward; ``free_motion_ratio``:
        a component moves freely when eq. 5's motion term exceeds this times the wrench term
        (:attr:`lfd.skill.ForcefulSkill.motion_term`, ``force_term``).
    stiffness_blend, blend_max : force-continuous stiffness switching, at most ``blend_max`` [s].
    force_blend : blend the components' **spring forces** ``K_k (mu_k - x)`` instead of the
        compliance (the stiffness-weighted attractor, before and after a switch; see the module
        docstring, "Stiffness switching"). Default on: needed by the default stiffness prior of
        :mod:`lfd.skill` (press_pcb 10/10 with it, 3/10 without). ``stiffness_blend`` is then
        unused.
    lqt_r : control weight of the LQT. The default 1 (instead of :func:`lfd.lqt.default_r` =
        0.01) gives a bandwidth of 32 rad/s for a 1 mm component and 10 rad/s for 1 cm: at
        0.01 the reference jumped to the first component 1 cm ahead with 53 m/s^2 (the
        attractor leads the resting start pose), beyond what the arm can follow.
    lqt_tol, lqt_max_iter : convergence of :func:`lfd.lqt.lqt_pose` on R^3 x S^3 (a run that
        stops at ``lqt_max_iter`` is counted in the trace's ``lqt_convergence_warnings``).
    grasp_margin, grasp_force, move_force : gripper commands, see the module docstring: a grasp
        component commands its learned (measured) opening minus ``grasp_margin`` [m] with at
        most ``grasp_force`` [N] (the position-servoed fingers then squeeze the part, like
        Franka's ``grasp(width, force)``); open components move to the learned opening.
    gripper_debounce : a gripper change is sent once requested for this long [s].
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
    damping_ratio: float = 1.0
    lqt_r: float | None = 1.0
    feedforward: str = "free-motion"
    free_motion_ratio: float = FREE_MOTION_RATIO
    stiffness_blend: bool = True
    blend_max: float = 0.5
    force_blend: bool = True
    lqt_tol: float = 1e-8
    lqt_max_iter: int = 50
    grasp_margin: float = 0.012
    grasp_force: float = 60.0
    move_force: float = 70.0
    gripper_debounce: float = 0.03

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
        for name in ("transition_steps_per_m", "rotation_length", "transition_gate",
                     "max_transition", "outlier_sigma", "transition_persistence", "blend_max",
                     "free_motion_ratio",
                     "damping_ratio", "grasp_margin", "grasp_force", "move_force",
                     "gripper_debounce"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")


def critical_damping_inertia(K: np.ndarray, Lam: np.ndarray, zeta: float = 1.0) -> np.ndarray:
    """``D = zeta 2 Lambda^1/2 (Lambda^-1/2 K Lambda^-1/2)^1/2 Lambda^1/2``.

    With the generalised eigenvectors ``K V = Lambda V diag(w)``, ``V^T Lambda V = I``:
    ``D = 2 zeta Lambda V diag(sqrt w) V^T Lambda``, so every mode of ``Lambda e'' + D e' + K e``
    has damping ratio ``zeta`` (critical for 1). Compiled (it runs at every stiffness change of
    the 1 kHz loop); ``tests/test_execution.py`` compares it with ``scipy.linalg.eigh(K, Lam)``.
    """
    K = np.ascontiguousarray(K, dtype=float)
    Lam = np.ascontiguousarray(Lam, dtype=float)
    if K.shape != Lam.shape or K.ndim != 2 or K.shape[0] != K.shape[1]:
        raise ValueError(f"K and Lam must be square and of the same shape, got {K.shape}, "
                         f"{Lam.shape}")
    return _critical_damping(K, Lam, float(zeta))


@numba.njit(cache=True)
def _critical_damping(K, Lam, zeta):  # pragma: no cover - compiled
    # generalised symmetric eigenproblem by Cholesky: Lam = L L^T, A = L^-1 K L^-T = U w U^T,
    # V = L^-T U (V^T Lam V = I), Lam V = L U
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
    D = LV @ LV.T
    return 0.5 * (D + D.T)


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
class Trace:
    """A record of one execution, sampled at the model's 100 Hz (plus one row per re-plan).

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

    def finish(self) -> Trace:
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
    def load(cls, path) -> Trace:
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
    ``out = [pose (7), twist (6), accel (6)]``, pose ``Exp_{pose_i}(h v_i + h^2/2 a_i)``."""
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
        if w < 0.0:
            w, x, yv, z = -w, -x, -yv, -z
        s = math.sqrt(x * x + yv * yv + z * z)
        f = 2.0 / max(w, 1e-300) if s < 1e-9 else 2.0 * math.atan2(s, w) / s
        e[3], e[4], e[5] = f * x, f * yv, f * z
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
        self.spc = int(round(spc))
        if not (np.isfinite(duration) and duration > 2 * DT):
            raise ValueError(f"duration must be > {2 * DT} s, got {duration!r}")
        self.duration = float(duration)
        self.T = int(round(self.duration / DT))
        self.n_ctrl = int(round(self.duration / self.dt))
        hz = self.cfg.replan_hz
        if hz == 0:
            self.replan_every = 0
        else:
            every = 1.0 / (hz * self.dt)
            if every < 1 - 1e-9 or abs(every - round(every)) > 1e-6:
                raise ValueError(f"replan_hz = {hz} must divide the control rate "
                                 f"{1 / self.dt:g} Hz")
            self.replan_every = int(round(every))
        self.inertia = _default_inertia(world) if inertia is None else inertia
        m = skill.model
        self.hsmm = OnlineViterbi(m.log_pi, m.log_trans, m.dur_mean, m.dur_std, self.T)
        self.terminal = _terminal_component(skill)
        self.meta = dict(meta or {})
        self._frame_key = None
        self._max_dy = int(round(self.cfg.max_transition / DT))
        sp, sr = self.cfg.transition_noise
        self._R_obs = np.diag([sp * sp] * 3 + [sr * sr] * 3)

    # ------------------------------------------------------------------------------------
    def _update_gmm(self, poses: Mapping) -> bool:
        """Global GMM for the perceived frames; recomputes only if a frame moved."""
        key = np.concatenate([np.asarray(poses[f], dtype=float).ravel()
                              for f in self.skill.frame_names])
        if self._frame_key is not None and np.array_equal(key, self._frame_key):
            return False
        self._frame_key = key
        frames = self.skill.frames_from_poses(poses)
        means, covs = self.skill.global_gaussians(frames)
        self.means = np.ascontiguousarray(means)
        self.covs = covs
        P = np.linalg.inv(covs)
        self.prec = np.ascontiguousarray(0.5 * (P + np.swapaxes(P, 1, 2)))
        self._set_observation_model()
        self._gains = None
        return True

    def _set_observation_model(self) -> None:
        """The Viterbi's observation densities ``N(y | mu_k, Sigma_k + R)`` (plus the outlier
        floor), the final observation, and the past observations under them. ``R`` is the
        residual of the initial synthesis' LQT around the means it tracks (zero before it)."""
        C = self.covs + self._R_lqt
        L = np.linalg.cholesky(C)
        self.Linv = np.ascontiguousarray(np.linalg.inv(L))
        self.logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
        peak = -0.5 * (6.0 * np.log(2.0 * np.pi) + self.logdet)
        c = self.cfg.outlier_sigma
        self.floor = float(peak.min() - 0.5 * c * c) if c > 0 else -np.inf
        if self.cfg.final_observation:
            fin = _log_gauss_row(self.means[self.terminal], self.means, self.Linv, self.logdet,
                                 self.floor)
            self.hsmm.set_final(fin)
        else:
            self.hsmm.set_final(None)
        self.hsmm.reset()
        for y in self._obs_y:
            self.hsmm.observe(_log_gauss_row(y, self.means, self.Linv, self.logdet, self.floor))

    def _perceived(self) -> dict:
        poses = dict(self.perceive())
        if "robot" in self.skill.frame_names:
            poses["robot"] = self.start_pose
        return poses

    def _set_stiffness(self, S: np.ndarray, K: np.ndarray | None = None) -> None:
        """Command the compliance ``S`` (6x6): ``K = S^-1`` (or the given ``K``) and its damping
        for ``Lambda``. Nothing to do when ``S`` is the commanded array and ``Lambda`` has not
        changed since (the 1 kHz force blend calls it at every step)."""
        Lam = self._eye6 if self.Lam is None else self.Lam
        if S is self._S_cmd and Lam is self._Lam_cmd:
            return
        if K is None:
            K = np.linalg.inv(S)
            K = 0.5 * (K + K.T)
        self._K_cmd = K
        self._D_cmd = _critical_damping(np.ascontiguousarray(K), np.ascontiguousarray(Lam),
                                        float(self.cfg.damping_ratio))
        self._S_cmd = S
        self._Lam_cmd = Lam
        self._stiffness_dirty = True

    def _blend_stiffness(self) -> None:
        """Compliance between the one at the last component switch and the active component's,
        by the reference's progress from its pose at the switch towards the component's mean
        (force continuity: ``K (y* - x)`` does not jump when the stiffness changes)."""
        k = self._cmd_k
        S_k = self._S_model[k]
        g_k = float(self._ff_model[k])
        if self.cfg.force_blend:
            self._blend_forces()
            return
        if not self.cfg.stiffness_blend or self._blend is None:
            self._ff_cmd = g_k
            self._set_stiffness(S_k, self._K_model[k])
            return
        S0, y0, t0, g0, _ = self._blend
        alpha = self._progress(y0, self.means[k])
        if self.cfg.blend_max > 0:
            alpha = max(alpha, min(1.0, (self._tau - t0) / self.cfg.blend_max))
        if alpha >= 1.0:
            self._blend = None
        self._ff_cmd = (1.0 - alpha) * g0 + alpha * g_k
        self._set_stiffness((1.0 - alpha) * S0 + alpha * S_k)

    def _progress(self, y0: np.ndarray, y1: np.ndarray) -> float:
        """The reference's progress from ``y0`` towards ``y1``, in [0, 1]: its projection on the
        geodesic ``Log_{y0}(y1)`` (rotations weighted by ``rotation_length``)."""
        return float(_progress_kernel(y0, y1, self._ref[:7], self._progress_w))

    def _blend_forces(self) -> None:
        """``force_blend``: eq. 8's spring force between two components ``a -> b`` is the blend
        of the forces each component's model predicts, ``(1 - beta) K_a (mu_a - x) + beta K_b
        (mu_b - x)``, with ``beta`` the reference's progress from ``mu_a`` towards ``mu_b``.

        ``a, b`` = (the component before the last switch, the active one) while the reference
        is still on its way from ``mu_a`` (at most ``blend_max`` after the switch), else (the
        active one, the plan's next one): the LQT leaves ``mu_a`` before ``s*`` switches, and a
        stiff ``K_a`` must not act on the way to an attractor ``mu_b`` learned with a softer
        ``K_b`` (press_pcb with the stiffness prior: 2200 N/m towards a hold 60 mm below the
        board). Both pairs give the same ``beta`` at the switch, so the command is continuous.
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
        k = self._cmd_k
        a = b = k
        beta = 0.0
        if self._blend is not None:
            S0, y0, t0, g0, prev = self._blend
            if prev != k and prev >= 0:
                a, b = prev, k
                beta = self._progress(self.means[a], self.means[b])
                if self.cfg.blend_max > 0:
                    beta = max(beta, min(1.0, (self._tau - t0) / self.cfg.blend_max))
            if a == b or beta >= 1.0:
                self._blend = None
                a = b = k
        if a == b:
            n = self._look_k
            if n >= 0 and n != k:
                a, b = k, n
                beta = self._progress(self.means[a], self.means[b])
        pair = (a, b) if a != b else None
        if pair != self._fb_pair:
            # a re-plan changed the pair during a blend (e.g. the next component): move from the
            # last command within REPLAN_BLEND so that the anchor does not jump
            if self._offset is not None and self.cfg.blend_max > 0:
                self._fb_from = (self._offset, self._S_cmd.copy(), self._ff_cmd, self._tau)
            self._fb_pair = pair
        if a == b or beta <= 0.0 or beta >= 1.0:
            c = b if beta >= 1.0 else a
            off, g, S, Kbeta = None, float(self._ff_model[c]), self._S_model[c], self._K_model[c]
        else:
            off, Kbeta, S = _force_blend_kernel(self._ref[:7], self.means[a], self.means[b],
                                                self._K_model[a], self._K_model[b], beta)
            g = (1.0 - beta) * float(self._ff_model[a]) + beta * float(self._ff_model[b])
        if self._fb_from is not None:
            o0, S0, g0, t0 = self._fb_from
            gam = min(1.0, (self._tau - t0) / min(self.cfg.blend_max, REPLAN_BLEND))
            if gam >= 1.0:
                self._fb_from = None
            else:
                off = (1.0 - gam) * o0 + gam * (np.zeros(6) if off is None else off)
                S, g = (1.0 - gam) * S0 + gam * S, (1.0 - gam) * g0 + gam * g
                Kbeta = None
        self._offset = off
        self._ff_cmd = g
        self._set_stiffness(S, Kbeta)

    # ------------------------------------------------------------------------------------
    def _observe_sample(self, ell: int) -> None:
        """Sample ``ell`` (t = ell * 10 ms): measurements, the virtual attractor, its
        log-likelihoods (Viterbi step ``ell + 1``), and the trace row."""
        o = self.world.observe()
        x, v, f = o.tcp_pose, o.tcp_twist, o.wrench
        ref = self._ref
        cmd = self._cmd  # what eq. 8 was given
        a = (v - self._v_prev) / DT if ell > 0 else np.zeros(6)
        ar = (cmd[7:13] - self._rv_prev) / DT if ell > 0 else np.zeros(6)
        self._v_prev, self._rv_prev = v.copy(), cmd[7:13].copy()
        k = self._cmd_k
        K, D = self._K_cmd, self._D_cmd  # the gains eq. 8 used over the last interval
        if not self.skill.use_force:
            y = x.copy()
        elif self.cfg.observation == "eq5":
            u = self.skill.K_d @ v + a - f
            y = R3S3.exp(x, np.linalg.solve(K, u))
        elif self.cfg.observation == "controller":
            Lam = np.eye(6) if self.Lam is None else self.Lam
            u = D @ (v - cmd[7:13]) + Lam @ (a - ar) - f
            y = R3S3.exp(x, np.linalg.solve(K, u))
        else:  # eq. 8's closed loop under tracking (x' = y*', x'' = y*''): K (y - x) = -f
            y = R3S3.exp(x, np.linalg.solve(K, -f))
        if self._offset_cmd is not None:  # force_blend: the spring's anchor was y* + o
            y = R3S3.exp(y, -self._offset_cmd)
        y[3:] /= np.linalg.norm(y[3:])
        self._obs_y.append(y)
        self._y_last, self._x_last, self._v_last = y, x, v
        if ell + 1 <= self.T - 1 and self._frame_key is not None:
            self.hsmm.observe(_log_gauss_row(y, self.means, self.Linv, self.logdet, self.floor))
        if self.inertia is not None:
            self.Lam = self.inertia(o.q)
        self._blend_stiffness()  # also refreshes the damping for the new Lambda
        s = self.trace.samples
        s["time"].append(ell * DT)
        s["ref_pose"].append(ref[:7].copy())
        s["anchor_pose"].append(cmd[:7].copy())
        s["ref_twist"].append(ref[7:13].copy())
        s["ref_accel"].append(ref[13:19].copy())
        s["stiffness"].append(K.copy())
        s["damping"].append(D.copy())
        s["component"].append(k)
        s["pose"].append(x)
        s["twist"].append(v)
        s["wrench"].append(f)
        s["observation"].append(y)
        s["gripper_width"].append(o.gripper_width)
        s["gripper_command"].append(self._grip_cmd[0] if self._grip_cmd else np.nan)

    def _replan(self, tau: float, initial: bool = False) -> None:
        """Alg. 1 lines 8-11 at time ``tau``: frames, GMM, Viterbi, transition, LQT."""
        t0 = time.perf_counter()
        cfg = self.cfg
        gmm_updated = self._update_gmm(self._perceived())
        s, logp, _ = self.hsmm.plan()
        y = self._y_last
        if initial or cfg.transition_start == "measured":
            if initial:
                z_pose, z_twist = self._x_last.copy(), np.zeros(6)
            else:
                o = self.world.observe()
                z_pose, z_twist = o.tcp_pose, o.tcp_twist
        else:
            z_pose, z_twist = self._ref[:7].copy(), self._ref[7:13].copy()
        e = R3S3.log(z_pose, y)
        maha2 = float(e @ np.linalg.solve(self.covs[s[0]] + self._R_obs, e))
        dist = float(np.linalg.norm(e[:3]) + cfg.rotation_length * np.linalg.norm(e[3:]))
        self._outside = self._outside + 1 if maha2 > cfg.transition_gate else 0
        d_y = 0
        if self._outside >= cfg.transition_persistence:
            d_y = min(int(round(cfg.transition_steps_per_m * dist)), self._max_dy)
        seq = np.concatenate([np.full(d_y, s[0], dtype=np.int64), s]) if d_y else s
        H = len(seq)
        mu = self.means[seq]
        if d_y:  # the transition: a geodesic ramp from z to the via-point y_t in d_y steps
            ramp = (np.arange(1, d_y + 1) / d_y)[:, None]
            mu[:d_y] = R3S3.exp(z_pose[None], ramp * R3S3.log(z_pose, y)[None])
        # Riccati gains: the tail of the previous ones if the sequence is unchanged from here on
        G, reused = None, False
        if self._gains is not None and d_y == 0:
            g_t0, g_seq, g = self._gains
            off = int(round((tau - g_t0) / DT))
            if (abs(tau - g_t0 - off * DT) < 1e-9 and 0 <= off < len(g_seq)
                    and len(g_seq) - off == H and np.array_equal(g_seq[off:], seq)):
                G = g.tail(off) if off else g
                reused = True
        if G is None:
            G = lqt_gains(self.prec[seq], DT, order=2, r=cfg.lqt_r)
            self._gains = (tau, seq, G)
        init = None
        if self._plan is not None:
            p_t0, p_pose = self._plan[0], self._plan[1]
            off = min(int(round((tau - p_t0) / DT)), len(p_pose) - 1)
            prev = p_pose[off:]
            init = np.empty((H, 7))
            m = min(H - d_y, len(prev))
            init[d_y:d_y + m] = prev[:m]
            init[d_y + m:] = prev[-1]
            init[:d_y] = z_pose
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LQTConvergenceWarning)
            res = lqt_pose(mu, None, DT, gains=G, x0=z_pose, v0=z_twist, init=init,
                           tol=cfg.lqt_tol, max_iter=cfg.lqt_max_iter)
        self._lqt_warnings += sum(issubclass(w.category, LQTConvergenceWarning) for w in caught)
        self._plan = (tau, np.ascontiguousarray(res.pose), np.ascontiguousarray(res.vel),
                      np.ascontiguousarray(res.acc), seq)
        self._plan_next = _next_components(seq)
        ms = 1e3 * (time.perf_counter() - t0)
        r = self.trace.replans
        r["replan_time"].append(tau)
        r["replan_ms"].append(ms)
        r["d_y"].append(d_y)
        r["log_prob"].append(logp)
        r["lqt_iterations"].append(res.iterations)
        r["gains_reused"].append(reused)
        r["gmm_updated"].append(gmm_updated)
        if initial:
            self.trace.initial_sequence = seq.copy()
            self.trace.initial_pose = res.pose.copy()
            self.trace.initial_twist = res.vel.copy()
            self.trace.initial_accel = res.acc.copy()
            self.trace.global_means = self.means.copy()
            self.trace.global_covs = self.covs.copy()

    def _command(self, tau: float) -> None:
        """Reference of the current plan at ``tau``; eq. 8 via ``world.command``."""
        t_p, pose, vel, acc, seq = self._plan
        x = (tau - t_p) / DT
        i = int(math.floor(x + 1e-9))
        if i >= len(seq) - 1:
            i, h = len(seq) - 1, 0.0
            _reference_at(pose, np.zeros_like(vel), np.zeros_like(acc), i, 0.0, self._ref)
        else:
            h = max(0.0, (x - i) * DT)
            _reference_at(pose, vel, acc, i, h, self._ref)
        k = int(seq[i])
        self._look_k = int(self._plan_next[i])
        ref = self._ref
        # eq. 8 with the reference's derivatives scaled by the feed-forward gain (1: tracking;
        # 0: the attractor as the anchor of the spring, damping w.r.t. the world, eq. 5's model)
        g = self._ff_cmd
        self._cmd[7:19] = g * ref[7:19] if g > 0.0 else 0.0
        if k != self._cmd_k:
            self._blend = (self._S_cmd.copy(), self._ref[:7].copy(), tau, self._ff_cmd,
                           self._cmd_k)
            self._cmd_k = k
            self._blend_stiffness()
        elif self.cfg.force_blend and (self._offset is not None or self._look_k >= 0
                                       or self._fb_from is not None):
            self._blend_forces()  # every control step: the offset follows the reference
        # force_blend: the anchor is y* shifted by the stiffness-weighted attractor's offset
        self._offset_cmd = self._offset
        self._cmd[:7] = ref[:7] if self._offset is None else R3S3.exp(ref[:7], self._offset)
        ref = self._cmd
        self._gripper(k, tau)
        if self._stiffness_dirty:
            self.world.command(ref[:7], ref[7:13], ref[13:19], self._K_cmd, self._D_cmd)
            self._stiffness_dirty = False
        else:
            self.world.command(ref[:7], ref[7:13], ref[13:19])

    def _gripper(self, k: int, tau: float) -> None:
        """The gripper channel of component ``k`` (:mod:`lfd.skill`): "move" to the learned
        opening, or "grasp" (learned opening minus :attr:`ExecutionConfig.grasp_margin`, force
        limited). A change is sent once it has been requested without interruption for
        :attr:`ExecutionConfig.gripper_debounce` seconds: near a component boundary two
        consecutive re-plans may place the boundary on either side of the current time, and a
        discrete command must not follow every such flip."""
        sk = self.skill
        if not sk.uses_gripper:
            return
        w = float(sk.gripper_width[k])
        if sk.grasp[k]:
            cmd = (max(w - self.cfg.grasp_margin, 0.0), self.cfg.grasp_force)
        else:
            cmd = (min(max(w, 0.0), 0.08), self.cfg.move_force)
        same = (self._grip_cmd is not None and abs(cmd[0] - self._grip_cmd[0]) <= 5e-4
                and cmd[1] == self._grip_cmd[1])
        if same:
            self._grip_pending = None
            return
        if (self._grip_pending is None or abs(cmd[0] - self._grip_pending[0][0]) > 5e-4
                or cmd[1] != self._grip_pending[0][1]):
            self._grip_pending = (cmd, tau)
        waited = tau - self._grip_pending[1]
        if self._grip_cmd is None or waited >= self.cfg.gripper_debounce - 1e-9:
            self.world.set_gripper(*cmd)
            self._grip_cmd = cmd
            self._grip_pending = None

    # ------------------------------------------------------------------------------------
    def run(self, progress: bool = False) -> Trace:
        """Execute for :attr:`duration` seconds; returns the :class:`Trace`."""
        w = self.world
        self.trace = Trace(meta={"skill": self.skill.skill, "duration": self.duration,
                                 "horizon_steps": self.T, "replan_every": self.replan_every,
                                 "use_force": self.skill.use_force,
                                 **{f"config.{k}": v for k, v in vars(self.cfg).items()},
                                 **self.meta})
        o = w.observe()
        self.start_pose = o.tcp_pose.copy()
        self.hsmm.reset()
        self._frame_key = None
        self._obs_y: list[np.ndarray] = []
        self._plan = None
        self._gains = None
        self._lqt_warnings = 0
        self._grip_cmd = None
        self._grip_pending = None
        self._outside = 0
        self.Lam = None if self.inertia is None else self.inertia(o.q)
        # per component: compliance and stiffness (K = sym(inv(S)), as _set_stiffness computes
        # it), one array each, so that re-commanding a component is recognised as no change
        self._S_model = [np.ascontiguousarray(S) for S in np.linalg.inv(self.skill.K)]
        self._K_model = [np.ascontiguousarray(0.5 * (K + K.T))
                         for K in np.linalg.inv(np.array(self._S_model))]
        self._S_cmd = self._Lam_cmd = None
        self._eye6 = np.eye(6)
        ff = self.cfg.feedforward
        N = self.skill.n_components
        free = self.skill.motion_term > self.cfg.free_motion_ratio * self.skill.force_term
        self._ff_model = (np.ones(N) if ff == "always" else np.zeros(N) if ff == "never"
                          else free.astype(float))
        self._ff_cmd = 0.0
        self._blend = None
        self._look_k = -1
        self._offset = self._offset_cmd = None
        self._fb_pair = self._fb_from = None
        self._progress_w = np.array([1.0] * 3 + [self.cfg.rotation_length ** 2] * 3)
        self._tau = 0.0
        self._ref = np.zeros(19)
        self._ref[:7] = self.start_pose
        self._cmd = np.zeros(19)  # the command when the reference's derivatives are not fed
        self._cmd[:7] = self.start_pose
        self._v_prev = np.zeros(6)
        self._rv_prev = np.zeros(6)
        self._cmd_k = int(self.skill.initial_component[0])
        self._ff_cmd = float(self._ff_model[self._cmd_k])
        self._set_stiffness(self._S_model[self._cmd_k], self._K_model[self._cmd_k])
        # initial synthesis: frames, GMM, the observation of step 1, Viterbi, LQT
        self._R_lqt = np.zeros((6, 6))
        self._update_gmm(self._perceived())
        self._observe_sample(0)
        self._replan(0.0, initial=True)
        if self.cfg.lqt_residual_noise:
            # a perfectly executed plan is observed along Y*, which reaches each component's
            # mean only after the LQT's smoothing: that residual is part of the observation noise
            seq, Y = self.trace.initial_sequence, self.trace.initial_pose
            r = R3S3.log(self.means[seq], Y)
            R = r.T @ r / len(r)
            self._R_lqt = 0.5 * (R + R.T)
            self._set_observation_model()
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=self.n_ctrl, desc=f"run {self.skill.skill or ''}", unit="ms",
                       mininterval=0.5)
        last_obs = 0
        for j in range(self.n_ctrl):
            tau = j * self.dt
            self._tau = tau
            if j > 0 and j % self.spc == 0:
                last_obs = j // self.spc
                self._observe_sample(last_obs)
            if (j > 0 and self.replan_every and j % self.replan_every == 0
                    and last_obs + 1 <= self.T - 1):
                self._replan(tau)
            self._command(tau)
            w.step(1)
            if bar is not None and j % 100 == 0:
                bar.update(100)
        if bar is not None:
            bar.close()
        self.trace.meta["lqt_convergence_warnings"] = int(self._lqt_warnings)
        self.trace.meta["replan"] = self.trace.replan_stats()
        return self.trace.finish()


def execute_skill(skill: ForcefulSkill, task, config: ExecutionConfig | None = None, *,
                  progress: bool = False, meta: dict | None = None) -> Trace:
    """Run ``skill`` on a task scene (:func:`lfd.sim.tasks.make`) for ``task.T`` seconds with
    the task's perceived frames (:meth:`Task.frames`); returns the :class:`Trace`."""
    ex = SkillExecutor(skill, task.world, task.frames, task.T, config, meta=meta)
    return ex.run(progress=progress)
