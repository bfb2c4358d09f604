"""A forceful skill learned from multi-modal demonstrations (paper Sec. V-A, Alg. 1 lines 1-3).

:class:`ForcefulSkill` holds the two offline models of the paper (equations numbered as in the
paper's source, see the README):

* the **attractor model** ``Theta_y`` (Sec. V-A.1): every demonstration ``D_m`` (eq. 4) is turned
  into an attractor demonstration ``Psi_m = [(y_t, p_t)]`` by eq. 5, first with the initial gains
  of Sec. VI-B.1 (``K_p = 400 I``, ``K_d = 40 I``, :func:`lfd.attractor.default_gains`)::

      y_t = Exp_{x_t}( K_p^-1 (K_d xd_t + xdd_t - f_t) )                           (eq. 5)

  and a TP-HSMM (eq. 1, :class:`lfd.tphsmm.TPHSMM`) is fitted to the attractors seen from the
  skill's task frames (paper Table I: :data:`TABLE_I`);
* the **stiffness model** ``{K_k}`` (Sec. V-A.2): one 6x6 stiffness per component from the
  residuals of eq. 6 with the responsibilities ``p_{t,k}``, solved by
  :func:`lfd.stiffness.optimize_stiffness` (SDP, eq. 7; objective ``"wls"`` by default, the
  literal ``"paper"`` objective is ill-posed for 3x3 blocks, see :mod:`lfd.stiffness`).

The component mean in eq. 6 (``stiffness_mean``)
-------------------------------------------------
The paper uses the mean ``mu_k`` of ``Theta_y``, i.e. of attractors computed with ``K_p``
(``"model"``). Then the residual ``mu_k - x_t - K_k^-1 u_t`` mostly gives back ``K_k = K_p``
wherever the force is nearly constant within a component (``mu_k - x = K_p^-1 ubar``), whatever
the demonstrator's stiffness. Worse, directions that the data do not excite go to a bound while
their attractors were computed with ``K_p``: executing ``K_k`` on those attractors scales the
demonstrated force by ``K_k / K_p``. The default ``"consistent"`` uses in eq. 6 the mean that the
candidate stiffness itself produces, ``mu_{k,m}(K_k) = xbar_{k,m} + K_k^-1 ubar_{k,m}``: the
residual becomes ``Log_{x_t}(xbar_{k,m}) - K_k^-1 (u_t - ubar_{k,m})`` (the within-component
slope of the poses on eq. 5's input), a rigid contact gives the upper bound as it should, and the
attractors are then recomputed with the learned compliance (``y_t = Exp_{x_t}(S_t u_t)``,
``S_t = sum_k p_{t,k} K_k^-1``), ``Theta_y`` refitted and the stiffness re-estimated,
``attractor_iterations`` (2) times, so that the executed pair (``mu_k``, ``K_k``) reproduces the
demonstrated force. ``"model"`` with ``attractor_iterations=0`` is the paper's single pass (the
ablation ``ours-singlepass``; the book's Implementation notes, "Self-consistent component
means", and the Fig. 5 page).

Bounds (:data:`DEFAULT_BOUNDS`): from the robot's default Cartesian stiffness (400 N/m, 40 Nm/rad,
the stiffness of the pose baseline) to the Franka's maximum (3000 N/m, 300 Nm/rad). In free space
the data hardly constrain ``K``, and a softer ``K`` makes the attractor lead the motion by
``K_d K^-1 x'`` (the arm cuts corners towards the next contact);
:class:`lfd.stiffness.StiffnessBounds()` restores lfd.stiffness's wider defaults (the book's
Implementation notes, "Stiffness bounds").

The MAP prior (``stiffness_prior``, default :data:`DEFAULT_PRIOR`)
-----------------------------------------------------------------
``stiffness_prior=StiffnessPrior(...)`` (:mod:`lfd.stiffness`) adds ``lambda ||S_k - S0||_F^2``
to the residual of eq. 6, so that directions the data do not excite take the prior's
stiffness instead of a bound. The default is towards **1000 N/m** and 40 Nm/rad with
``var = 3`` N^2 and Nm^2 (the prior counts as much as inputs of that variance along every
direction). Without a prior (``stiffness_prior=None``, the ablation ``ours-noprior``) nearly
every stage sits at the upper bounds and the skills do not show the paper's Fig. 5 pattern; with
it the pattern emerges from the data alone (``book/fig5_stiffness.md``: insert_shaft's push,
where the force along z varies, is the stiffest translational stage; slide_peg's twist the
stiffest rotational one). The translational centre is above the robot's default 400 N/m: with
400, the soft free motion of press_pcb sags below its reference between the press sites and the
fingers touch the board.

The prior needs :attr:`lfd.execution.ExecutionConfig.force_blend` (default on): press_pcb's
stiff press onsets (where the force rises against the rigid board) are followed by a softer hold
whose attractor lies deep below the board, and switching or blending the compliance after the
switch keeps the stiff gain on while the reference descends towards the deep attractor; the
force blend keeps the commanded force between the two components' (the book's Implementation
notes, "The MAP stiffness prior" and "The force blend across component switches"). The price of
free directions at the prior's stiffness instead of the upper bound is a slower recovery from a
push (Fig. 7 page).

Covariance shrinkage (``shrinkage``, default 0.8)
-------------------------------------------------
The frames' local covariances are shrunk towards a block-isotropic target before the product of
Gaussians (:func:`shrink_covariances`): with M = 2-4 demonstrations the scatter of a component
between demonstrations spans at most M - 1 directions, so in the others an irrelevant frame (the
robot's start pose, jittered in 3-D) looks as certain as the relevant one and pulls the product
by a large fraction of a new scene's offset (the book's Implementation notes, "Covariance
shrinkage").

Rotation in contact (``rotation_input``, ``residual_cap``)
----------------------------------------------------------
Eq. 6 regresses the pose on a wrench that, about a grasped part's axis, can be at the sensor's
noise while the part turns by tens of degrees (slide_peg's chamfers turn the peg into the
unseen teeth under a light push, against a teacher's loose grip). Two choices let the stiffness
see that compliance. ``rotation_input="arm"`` (:func:`arm_rotation_inputs`): in contact, after
the first stiffness solve, the rotational input is the arm's own inertia and critical damping
instead of eq. 5's unit mass with ``K_d`` = 40, whose motion terms are tens of times the contact
torques. ``residual_cap`` (:func:`residual_capped_stiffness`): in components where the
demonstrations pushed, the rotational stiffness is capped by eq. 6's residuals, at the stiffest
spring that could turn the torques the demonstrations show into the turn they show (the
regression's slope on a noisy regressor is attenuated towards infinite stiffness, and the
40 Nm/rad bound would win). Ablations ``ours-eq5rot`` and ``ours-nocap``; the book's
Implementation notes.

The TP-HSMM's regulariser (:data:`SKILL_REG`) is (0.1 mm)^2 in position: the generic (1 mm)^2
is as large as the scatter with which the demonstrations place a precise stage in its frame.

Free motion and contact (:attr:`ForcefulSkill.free_motion`)
------------------------------------------------------------
Per component, whether the demonstrations moved freely (eq. 5's motion term ``|K_d x' + x''|``
exceeds :data:`FREE_MOTION_RATIO` = 2 times the wrench ``|f|``, responsibility-weighted) or were
in contact; the executor feeds the reference's velocity forward only in free motion
(:mod:`lfd.execution`).

The gripper channel
-------------------
The paper does not write it down, but skills that grasp need a gripper command and the
demonstrations record only the measured opening ``g_t`` (the fingers stop on the part). It is
learned as an extra scalar per component, mapped through ``s*`` at execution: ``w_k = sum_{m,t}
p_{t,k} g_t / sum_{m,t} p_{t,k}``, and ``grasp_k`` = ``w_k`` more than :data:`GRASP_THRESHOLD`
below the opening the demonstrations start with. The executor commands "move to ``w_k``" or
"grasp" (``w_k`` minus a squeeze margin, force-limited), like the Franka hand's ``move`` and
``grasp``; skills whose opening never changes by more than :data:`GRASP_THRESHOLD` (the part is
held throughout) send no gripper commands.

Variants (constructor options) for the ablations and baselines
--------------------------------------------------------------
* ``use_force=False``: the **pose-based** baseline (Rozo et al. 2020): the TP-HSMM on the poses
  ``x_t`` (the wrench is ignored), executed at :data:`POSE_BASELINE_STIFFNESS` (400 N/m,
  40 Nm/rad, as the ``pose-oracle`` baseline of :mod:`lfd.eval.trials`);
* ``optimize_stiffness=False``: attractors as above, executed at ``K_p`` (``ours-fixedK``);
* ``manifold="euclidean"``: the TP-HSMM on 7-vectors (quaternion as a 4-vector, frames by left
  quaternion multiplication, pbdlib-style); quaternion signs are made consistent first (the
  hemisphere of :attr:`ForcefulSkill.quat_reference`), and the global Gaussians are mapped back
  to R^3 x S^3 (normalised mean, covariance through the Jacobian of the rotation vector;
  ``ours-euclid``);
* ``stiffness_mean="model"``, ``attractor_iterations=0``, ``shrinkage=0``,
  ``bounds=StiffnessBounds()``: the paper's learning, literally. The ablation variants of
  :mod:`lfd.eval.ablations` change one option each (the book's Implementation notes,
  "Deviations from the paper").

Time base: demonstrations are resampled to :data:`DT` = 10 ms (the paper logs at 100 Hz) if
sampled otherwise (poses geodesically, the rest linearly, stages by the previous sample).
Component durations are in these steps.

Learning times (paper Table I's last column): :attr:`ForcefulSkill.learn_times` (eq. 5 + TP-HSMM
EM, all iterations; eqs. 6-7, all iterations; total), seconds.

Files: :meth:`ForcefulSkill.save` writes an ``lfd.skill`` version 1 archive (:mod:`lfd.io`, no
pickle); the TP-HSMM is stored inside it as its own ``lfd.tphsmm`` archive (bytes) and read back
by :meth:`lfd.tphsmm.TPHSMM.load`, so that format has one owner. :meth:`ForcefulSkill.load`
refuses other kinds and versions (:class:`lfd.io.FormatError`).
"""

from __future__ import annotations

import os
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd._qkernels import modal_damping
from lfd.attractor import attractor, control_input, default_gains
from lfd.demo import Demo, check_plausible
from lfd.frames import Frame
from lfd.frames import global_gmm as _global_gmm
from lfd.io import FormatError, load_archive, save_archive
from lfd.manifolds import (
    R3S3,
    Euclidean,
    quat_canonical,
    quat_conj,
    quat_right_matrix,
    slerp,
    tangent_diagonal,
)
from lfd.stiffness import (
    OBJECTIVES,
    StiffnessBounds,
    StiffnessPrior,
    StiffnessResult,
    karcher_means,
    optimize_stiffness,
    reset_solvers,
)
from lfd.tphsmm import TPHSMM

__all__ = [
    "ForcefulSkill",
    "LearnTimes",
    "TABLE_I",
    "SKILL_KIND",
    "SKILL_VERSION",
    "DT",
    "CONTACT_FORCE",
    "DEFAULT_BOUNDS",
    "DEFAULT_PRIOR",
    "GRASP_THRESHOLD",
    "FREE_MOTION_RATIO",
    "POSE_BASELINE_STIFFNESS",
    "MANIFOLDS",
    "NOMINAL_TASK_INERTIA",
    "RESIDUAL_CAP",
    "SKILL_REG",
    "arm_rotation_inputs",
    "feedforward_gains",
    "motion_and_force_terms",
    "residual_capped_stiffness",
    "resample_demo",
    "shrink_covariances",
    "stiffness_report",
]

SKILL_KIND = "lfd.skill"
SKILL_VERSION = 1
#: Time step of the attractor model [s]: the paper logs demonstrations at 100 Hz (Sec. VI-B.1).
DT = 0.01
#: A component whose mean finger opening is this much below the starting opening is a grasp [m].
GRASP_THRESHOLD = 0.002
#: A component moves freely when eq. 5's motion term exceeds this times the wrench term: the
#: wrist sensor also reads the tool's own inertia (~1 kg x its acceleration) and the friction of a
#: sliding contact, so the motion must clearly dominate (at a ratio of 1, the end of mount_gear's
#: tunnel slide, a sliding contact, counts as free motion; the book's Implementation notes,
#: "Feed-forward in free motion").
FREE_MOTION_RATIO = 2.0
#: Mean force [N] above which a component counts as a contact for :func:`residual_capped_stiffness`:
#: many times the wrist sensor's noise (about 0.1-0.2 N), so that a slow free motion (whose
#: motion term is as small as its force) does not count as one.
CONTACT_FORCE = 1.0
#: Default of ``ForcefulSkill(residual_cap=...)``: (torque noise [Nm], minimum spread [rad]). The
#: noise is the wrist F/T sensor's (about 0.005-0.01 Nm per sample); the spread below which the
#: regression is left alone is 1 deg, the order of the residuals that the piecewise-constant
#: attractors and the frames' registration leave in every contact.
RESIDUAL_CAP = (0.005, float(np.deg2rad(1.0)))
#: Nominal task-space inertia of the arm at the workcell's configurations, diagonal in the world
#: frame (kg x 3, kg m^2 x 3), for :func:`arm_rotation_inputs`: the Panda's apparent inertia
#: varies with the posture (6-12 kg, 0.3-0.5 kg m^2 about horizontal axes and ~0.06 kg m^2 about
#: the vertical tool axis at these postures; tests/test_skill.py checks it against the robot
#: model), and the demonstrations do not record the joint angles to compute it per sample.
NOMINAL_TASK_INERTIA = np.array([8.0, 8.0, 8.0, 0.4, 0.4, 0.057])
NOMINAL_TASK_INERTIA.setflags(write=False)
#: The TP-HSMM's covariance regulariser of a skill: (0.1 mm)^2 per translational and 1e-6 rad^2
#: (0.06 deg)^2 per rotational tangent direction. The TP-HSMM's generic default (1e-6 in every
#: unit) is (1 mm)^2 in position, as large as the scatter with which the demonstrations place a
#: precise stage in its frame (slide_peg's attach: 0.3 mm, tolerance 1 mm): it made the relevant
#: frame look as uncertain as the robot's start frame, so the product of Gaussians put the attach
#: half a new start's offset away from the shaft.
#: On R^7 (``manifold="euclidean"``) the quaternion's four coordinates take the rotational value.
SKILL_REG: tuple[float, ...] = (1e-8,) * 3 + (1e-6,) * 3
#: Execution stiffness of the pose-based baseline: the robot's default (400 N/m, 40 Nm/rad).
POSE_BASELINE_STIFFNESS = np.diag(tangent_diagonal(400.0, 40.0))
POSE_BASELINE_STIFFNESS.setflags(write=False)
#: Default stiffness bounds of a skill: from the robot's default Cartesian stiffness (400 N/m,
#: 40 Nm/rad, the pose baseline's) up to the Franka's maximum (3000 N/m, 300 Nm/rad).
DEFAULT_BOUNDS = StiffnessBounds(trans_min=400.0, trans_max=3000.0, rot_min=40.0, rot_max=300.0)
#: Default MAP prior of the stiffness model (module docstring, "The MAP prior"): towards
#: 1000 N/m and 40 Nm/rad, ``var = 3`` N^2 / Nm^2; executed with ``ExecutionConfig(force_blend=
#: True)`` (towards 400 N/m, press_pcb's transfer between the sites sags onto the board).
DEFAULT_PRIOR: StiffnessPrior | None = StiffnessPrior(K_trans=1000.0, K_rot=40.0, var_trans=3.0,
                                                      var_rot=3.0)
#: Choices of the TP-HSMM's manifold.
MANIFOLDS = ("riemannian", "euclidean")
#: Choices of the component mean in the residual of eq. 6 (see ForcefulSkill).
STIFFNESS_MEANS = ("model", "consistent")

#: Paper Table I: task frames and number of components per skill (M is in lfd.sim.datasets).
TABLE_I: dict[str, tuple[tuple[str, ...], int]] = {
    "grasp_gear": (("robot", "object"), 8),
    "mount_gear": (("robot", "global"), 18),
    "pick_shaft": (("robot", "object"), 7),
    "insert_shaft": (("robot", "global"), 23),
    "pick_peg": (("robot", "global"), 10),
    "slide_peg": (("robot", "object"), 24),
    "press_pcb": (("robot", "global"), 22),
}

_DT_RTOL = 1e-6  # relative tolerance on the sampling period before a demo is resampled


@dataclass
class LearnTimes:
    """Wall times of :meth:`ForcefulSkill.fit` [s] (paper Table I's ``t(Theta_y | K*)``)."""

    attractor: float = 0.0  #: eq. 5 conversion + TP-HSMM EM (all iterations)
    stiffness: float = 0.0  #: eqs. 6-7 (all iterations)
    total: float = 0.0  #: the whole fit, including resampling and bookkeeping

    def as_dict(self) -> dict[str, float]:
        return {"attractor_s": self.attractor, "stiffness_s": self.stiffness,
                "total_s": self.total}


# ---------------------------------------------------------------------------------------------
# Resampling to the model's time base
# ---------------------------------------------------------------------------------------------
def _interp_pose(t: np.ndarray, pose: np.ndarray, tq: np.ndarray) -> np.ndarray:
    j = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
    a = np.clip((tq - t[j]) / (t[j + 1] - t[j]), 0.0, 1.0)
    out = np.empty((len(tq), 7))
    out[:, :3] = (1 - a)[:, None] * pose[j, :3] + a[:, None] * pose[j + 1, :3]
    q = slerp(pose[j, 3:], pose[j + 1, 3:], a)
    out[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def resample_demo(demo: Demo, dt: float = DT) -> Demo:
    """``demo`` on the uniform grid ``t_0 + k dt`` (returned unchanged if already on it).

    Poses and part poses are interpolated along geodesics of R^3 x S^3, twist, acceleration,
    wrench and gripper opening linearly, the stage label (and the extras) by the previous sample.
    """
    t = demo.t
    steps = np.diff(t)
    if np.all(np.abs(steps - dt) <= _DT_RTOL * dt):
        return demo
    n = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"demo of {t[-1] - t[0]:.4g} s is too short to resample at {dt} s")
    tq = t[0] + dt * np.arange(n)
    lin = lambda a: np.stack([np.interp(tq, t, a[:, i]) for i in range(a.shape[1])], axis=1)  # noqa: E731
    prev = np.clip(np.searchsorted(t, tq + 1e-12, side="right") - 1, 0, len(t) - 1)
    parts = {k: _interp_pose(t, v, tq) for k, v in demo.parts.items()}
    extras = {k: np.asarray(v)[prev] for k, v in demo.extras.items()}
    meta = dict(demo.meta)
    meta["resampled_from_dt"] = float(np.median(steps))
    return Demo(tq, _interp_pose(t, demo.pose, tq), lin(demo.twist),
                lin(demo.accel), lin(demo.wrench), parts,
                None if demo.gripper is None else np.interp(tq, t, demo.gripper),
                None if demo.stage is None else demo.stage[prev], meta, extras)


# ---------------------------------------------------------------------------------------------
# Euclidean ablation: quaternion hemispheres and the map back to R^3 x S^3
# ---------------------------------------------------------------------------------------------
def _hemisphere(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``q`` (..., 4) with signs flipped into the hemisphere of ``ref`` (4,)."""
    s = np.where((q @ ref) < 0.0, -1.0, 1.0)
    return q * s[..., None]


def _euclid_to_pose(means7: np.ndarray, covs7: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gaussians on R^7 (position, 4-vector quaternion) -> R^3 x S^3 (mean, 6x6 tangent cov).

    The rotation vector of a perturbed quaternion ``q + dq`` relative to ``qh = q/|q|`` is, to
    first order, ``2 vec(dq * conj(qh)) / |q|`` (the radial part of ``dq`` drops out).
    """
    K = means7.shape[0]
    means = np.empty((K, 7))
    covs = np.empty((K, 6, 6))
    for k in range(K):
        q = means7[k, 3:]
        nq = float(np.linalg.norm(q))
        qh = quat_canonical(q / nq)
        J = np.zeros((6, 7))
        J[:3, :3] = np.eye(3)
        J[3:, 3:] = 2.0 / nq * quat_right_matrix(quat_conj(qh))[1:, :]
        means[k, :3] = means7[k, :3]
        means[k, 3:] = qh
        c = J @ covs7[k] @ J.T
        covs[k] = 0.5 * (c + c.T)
    return means, covs


# ---------------------------------------------------------------------------------------------
# Covariance shrinkage of the frames' local Gaussians
# ---------------------------------------------------------------------------------------------
def shrink_covariances(covs: np.ndarray, lam: float, manifold=R3S3) -> np.ndarray:
    """``(1 - lam) Sigma + lam T`` with ``T`` block-isotropic: on R^3 x S^3 the translational and
    rotational 3x3 blocks are replaced by ``tr(block) / 3 I`` and the cross terms by 0 (on R^n
    one isotropic block ``tr / n I``). ``covs`` (..., d, d); ``lam`` in [0, 1].

    Why: each frame's covariance of component k mixes the spread within the component (the
    same in every frame, up to rotation) and the scatter of the component between the
    demonstrations (what tells the frames apart). With M = 2-4 demonstrations the scatter spans
    at most M - 1 directions, so in the others even an irrelevant frame (e.g. the robot's start
    pose, jittered in 3-D) looks as certain as the relevant one and pulls the product of
    Gaussians by a large fraction of a new scene's offset in them. Shrinkage towards the
    isotropic target (Ledoit & Wolf 2004) is the standard estimator for rank-deficient
    sample covariances; it keeps each frame's overall spread and removes the spurious
    certainty of the unexplored directions.
    """
    covs = np.asarray(covs, dtype=float)
    if lam == 0.0:
        return covs.copy()
    d = covs.shape[-1]
    blocks = [slice(0, 3), slice(3, 6)] if (manifold == R3S3 and d == 6) else [slice(0, d)]
    target = np.zeros_like(covs)
    for sl in blocks:
        n = sl.stop - sl.start
        tr = np.trace(covs[..., sl, sl], axis1=-2, axis2=-1) / n
        target[..., sl, sl] = tr[..., None, None] * np.eye(n)
    out = (1.0 - lam) * covs + lam * target
    return 0.5 * (out + np.swapaxes(out, -1, -2))


# ---------------------------------------------------------------------------------------------
# The self-consistent residual of eq. 6
# ---------------------------------------------------------------------------------------------
def _consistent_stiffness(x_list, u_list, resp_list, objective, bounds,
                          prior=None) -> StiffnessResult:
    """Eqs. 6-7 with the component mean that the candidate stiffness itself produces.

    The mean of component k's attractors for demonstration m is, for a compliance ``S_k``,
    ``mu_{k,m}(S_k) = xbar_{k,m} + S_k ubar_{k,m}`` (weighted means of the poses and inputs;
    on R^3 x S^3 ``xbar`` is the weighted Karcher mean and the sum is ``Exp``, to first order).
    With it, the residual of eq. 6 becomes ``Log_{x_t}(xbar_{k,m}) - S_k (u_t - ubar_{k,m})``:
    the stiffness is the slope of the poses against the inputs *within* the component, and a
    rigid contact (the pose does not move while the force changes) gives the upper bound, as
    it should. All components in one call of :func:`lfd.stiffness.optimize_stiffness`
    (``centre_inputs=True``, the means ``xbar_{k,m}`` as ``mu_list``; one Clarabel solve),
    with the MAP ``prior`` (:class:`lfd.stiffness.StiffnessPrior`) if given.
    """
    # a component without weight in a demonstration: any pose (its terms vanish)
    mus = [karcher_means(x, r, min_weight=1e-9) for x, r in zip(x_list, resp_list, strict=True)]
    return optimize_stiffness(x_list, u_list, resp_list, mus, objective=objective,
                              bounds=bounds, prior=prior, centre_inputs=True)


def feedforward_gains(motion_term, force_term, ratio: float = FREE_MOTION_RATIO,
                      band: float = 2.0) -> np.ndarray:
    """The feed-forward gain ``g_k`` of each component for ``feedforward="free-motion"``
    (:mod:`lfd.execution`), also the weight of eq. 5's rotational input against the arm's
    (:func:`arm_rotation_inputs`).

    ``rho_k = motion_term_k / force_term_k`` (eq. 5's motion term against the wrench term,
    :attr:`ForcefulSkill.motion_term`); ``g_k = clip(1/2 + log(rho_k / ratio) /
    (2 log band), 0, 1)``: 0 (the attractor as a spring anchor) for ``rho <= ratio / band``,
    1 (tracking) for ``rho >= ratio * band``, and a linear ramp in ``log rho`` between.
    ``band = 1`` is the hard threshold ``g = [rho > ratio]``.

    Why a ramp: a component that ends a free motion on a contact (press_pcb's last centimetre
    down onto the board) has ``rho`` near the threshold, and a sub-millimetre difference in the
    demonstrations (e.g. their frames' registration error, which changes the segmentation a
    little) flips a hard threshold. The flip changes how the tool lands (with or without the
    reference's velocity fed forward) and, through the friction that then holds the tool,
    where it presses: the executed skill would not be a continuous function of its
    demonstrations. With the ramp such a component is executed between the two (a small change
    of ``rho`` changes ``g`` a little), and components that clearly move or push (``rho``
    outside the band) are executed as before.
    """
    m = np.asarray(motion_term, dtype=float)
    f = np.asarray(force_term, dtype=float)
    if band < 1.0 or not np.isfinite(band):
        raise ValueError(f"band must be a finite number >= 1, got {band!r}")
    if band == 1.0:
        return (m > ratio * f).astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lr = np.log(m) - np.log(ratio * f)  # +inf without force, -inf without motion
    lr = np.where(np.isnan(lr), -np.inf, lr)
    return np.clip(0.5 + lr / (2.0 * np.log(band)), 0.0, 1.0)


def motion_and_force_terms(demos, resp_list, u_list) -> tuple[np.ndarray, np.ndarray]:
    """Per component, the responsibility-weighted means of eq. 5's translational motion term
    ``|u + f|`` (``u`` the inputs, whose translational part is eq. 5's) and of the force
    ``|f|`` (:attr:`ForcefulSkill.motion_term`, :attr:`ForcefulSkill.force_term`)."""
    num_m = sum(r.T @ np.linalg.norm(u[:, :3] + d.wrench[:, :3], axis=1)
                for r, u, d in zip(resp_list, u_list, demos, strict=True))
    num_f = sum(r.T @ np.linalg.norm(d.wrench[:, :3], axis=1)
                for r, d in zip(resp_list, demos, strict=True))
    den = np.maximum(sum(r.sum(axis=0) for r in resp_list), 1e-12)
    return num_m / den, num_f / den


def arm_rotation_inputs(demos, resp_list, u_eq5, S_steps,
                        inertia=NOMINAL_TASK_INERTIA) -> list[np.ndarray]:
    """Eq. 5's inputs with, in contact, the rotational part of the arm's own dynamics:
    ``u_rot = Lambda_rot alpha + D(K_t, Lambda)_rot omega - tau`` (``rotation_input="arm"``).

    Why: eq. 5 writes the input for a unit mass damped by ``K_d`` (40). For translation that
    is the paper's choice and works, but about the wrist the arm's apparent inertia is 0.06-0.5
    kg m^2 and the controller damps it critically w.r.t. that inertia (the one controller of
    every method, :mod:`lfd.sim.impedance`): in contact, where the wrist turns slowly under
    torques of hundredths of a Nm (slide_peg's chamfers), eq. 5's ``K_d omega + alpha`` of a
    unit inertia are tens of times larger than the torque, so the stiffness regression reads
    the wrist's motion instead of its compliance. Here the inertia is
    :data:`NOMINAL_TASK_INERTIA` and ``D`` the modal critical damping of the stiffness
    ``K_t = S_t^-1`` of the previous stiffness solve (``S_steps``), the executor's damping rule
    (:func:`lfd._qkernels.modal_damping`). The two inputs are blended by
    :func:`feedforward_gains` (1: eq. 5, in free motion, where eq. 5's input is the model of
    the attractor leading the motion that the executor feeds forward; 0: the arm's, in
    contact). Translation keeps eq. 5's input: with the arm's 6-12 kg there, press_pcb's
    presses overshot the board in tuning.
    """
    g = feedforward_gains(*motion_and_force_terms(demos, resp_list, u_eq5))
    Lam = np.diag(np.asarray(inertia, dtype=float))
    D = np.zeros((6, 6))
    out = []
    for d, r, u, S in zip(demos, resp_list, u_eq5, S_steps, strict=True):
        arm = np.empty((d.T, 3))
        for t in range(d.T):
            K = np.linalg.inv(S[t])
            modal_damping(0.5 * (K + K.T), Lam, 1.0, D)
            arm[t] = (Lam @ d.accel[t] + D @ d.twist[t])[3:]
        gt = (r @ g)[:, None]
        o = np.array(u, dtype=float)
        o[:, 3:] = gt * u[:, 3:] + (1.0 - gt) * (arm - d.wrench[:, 3:])
        out.append(o)
    return out


def residual_capped_stiffness(K, demos, resp_list, mus, u_list, torque_noise: float,
                              min_spread: float) -> np.ndarray:
    """Lower the rotational stiffness of contact components where the demonstrations turned
    by more than any torque they show could explain (``residual_cap``, module docstring).

    For each component ``k`` in contact (:data:`FREE_MOTION_RATIO`, and a mean force of at
    least :data:`CONTACT_FORCE`), the residuals of eq. 6 over every sample of every
    demonstration, ``d_t = Log_{xhat_t}(x_t)`` with ``xhat_t = Exp_{mu_{k,m}}(-K_k^-1 u_t)``
    (``mus[m][k]``: the component's mean in demonstration ``m``'s frames), are taken in their
    rotational part; along each principal direction ``v`` of their weighted covariance whose
    spread ``s_v`` exceeds ``min_spread`` the stiffness is capped at ``(sd(tau_v) +
    torque_noise) / s_v``, the stiffness whose spring would turn the torques the
    demonstrations show (their standard deviation along ``v``, plus the sensor's noise) into
    that spread. The cap raises the compliance along ``v`` (a rank-one update of ``K^-1``),
    it never stiffens.

    Why: eq. 6 regresses the pose on the wrench. Where the torque is at the sensor's noise
    (slide_peg's teeth turning the peg under a light push), the regression's slope is
    attenuated towards zero compliance (errors in the variables) and the bound (40 Nm/rad)
    wins, so the learned skill holds the wrist at the demonstrations' mean angle, which the
    unseen teeth of a new scene do not share. The residual says what the slope cannot: the
    demonstrations turned by degrees without a torque to show for it. Only contact components
    count (in free motion, however slow, the pose's spread is the motion); spreads below
    ``min_spread`` are left to the regression (the piecewise-constant attractors and the
    frames' registration leave residuals of that order everywhere).
    """
    K = np.array(K, dtype=float)
    motion, force = motion_and_force_terms(demos, resp_list, u_list)
    contact = ~(motion > FREE_MOTION_RATIO * force) & (force >= CONTACT_FORCE)
    rot = slice(3, 6)
    for k in np.flatnonzero(contact):
        S = np.linalg.inv(K[k])
        ds, ts, ws = [], [], []
        for d, r, mu, u in zip(demos, resp_list, mus, u_list, strict=True):
            sel = r[:, k] > 1e-3
            if not sel.any():
                continue
            xhat = R3S3.exp(np.broadcast_to(mu[k], (int(sel.sum()), 7)), -(u[sel] @ S.T))
            ds.append(R3S3.log(xhat, d.pose[sel])[:, rot])
            ts.append(d.wrench[sel, rot])
            ws.append(r[sel, k])
        ds, ts, ws = np.concatenate(ds), np.concatenate(ts), np.concatenate(ws)
        ws = ws / ws.sum()
        Dc = ds - ws @ ds
        Tc = ts - ws @ ts
        lam, V = np.linalg.eigh((ws[:, None] * Dc).T @ Dc)
        Ct = (ws[:, None] * Tc).T @ Tc
        Sr = S[rot, rot]
        for i in range(3):
            v, spread = V[:, i], float(np.sqrt(max(lam[i], 0.0)))
            if spread <= min_spread:
                continue
            cap = (float(np.sqrt(v @ Ct @ v)) + torque_noise) / spread
            Sr = Sr + max(0.0, 1.0 / cap - float(v @ Sr @ v)) * np.outer(v, v)
        S[rot, rot] = Sr
        Kk = np.linalg.inv(0.5 * (S + S.T))
        K[k] = 0.5 * (Kk + Kk.T)
    return K


# ---------------------------------------------------------------------------------------------
class ForcefulSkill:
    """Attractor TP-HSMM + per-component stiffness + gripper channel (module docstring).

    Parameters
    ----------
    frames : names of the task frames (paper Table I), e.g. ``("robot", "global")``; each must
        be a key of every demonstration's ``parts`` (frames are constant within a
        demonstration: the first sample is used).
    n_components : N, the number of components (paper Table I).
    use_force : fit the attractors (True, the paper) or the poses (False, pose-based baseline).
    optimize_stiffness : learn ``{K_k}`` (True) or execute at a fixed stiffness (False).
    objective : ``"wls"`` (default) or ``"paper"`` (eq. 7 literally), see :mod:`lfd.stiffness`.
    manifold : ``"riemannian"`` (R^3 x S^3, default) or ``"euclidean"`` (R^7 ablation).
    bounds : eigenvalue bounds of the stiffness blocks (default :data:`DEFAULT_BOUNDS`).
    stiffness_prior : MAP prior of the compliance (:class:`lfd.stiffness.StiffnessPrior`),
        None, or ``"default"`` (:data:`DEFAULT_PRIOR` for the wls objective, none for
        ``"paper"``); module docstring.
    K_p, K_d : initial attractor gains of eq. 5 (default ``400 I``, ``40 I``, paper Sec. VI-B.1).
    reg : the TP-HSMM's covariance regulariser (tangent units squared, :mod:`lfd.tphsmm`;
        default None: :data:`SKILL_REG`, on R^7 with the rotational value for the quaternion).
    attractor_iterations : recomputations of the attractors with the learned compliance, each
        followed by a refit of ``Theta_y`` and the stiffness (default 2; 0: the paper's pass).
    stiffness_mean : ``"consistent"`` (default) or ``"model"`` (the paper's), the component mean
        in the residual of eq. 6 (module docstring).
    shrinkage : intensity in [0, 1] of the shrinkage of the frames' local covariances before
        the product of Gaussians (default 0.8; 0: none).
    warm_start : start the EM of the second and later refits of ``Theta_y`` from the previous
        refit's parameters instead of the time-based initialisation (default False: it does
        not give the cold fit's model, see :meth:`fit`).
    rotation_input : ``"arm"`` (default) or ``"eq5"`` (the paper's): the rotational input of
        eq. 6 in contact after the first stiffness solve (:func:`arm_rotation_inputs`).
    residual_cap : ``(torque_noise, min_spread)`` (default :data:`RESIDUAL_CAP`) or None (the
        paper's): cap the rotational stiffness of contact components by the residuals of eq. 6
        (:func:`residual_capped_stiffness`).
    skill : optional skill name (recorded, used by :meth:`for_skill`).
    **tphsmm_options : passed to :class:`lfd.tphsmm.TPHSMM` (``max_iter``, ``topology``, ...).

    Fitted attributes: :attr:`model` (TPHSMM), :attr:`K` (N, 6, 6) execution stiffness,
    :attr:`gripper_width` (N,), :attr:`grasp` (N,) bool, :attr:`uses_gripper`,
    :attr:`stiffness` (:class:`lfd.stiffness.StiffnessResult` or None), :attr:`learn_times`,
    :attr:`demo_frames` (per demonstration, the frame poses), :attr:`duration` (mean demo
    length, s), :attr:`demo_means` (M, N, 7) the per-demonstration global means ``mu_{k,m}``,
    :attr:`free_motion` (N,) bool with :attr:`motion_term` and :attr:`force_term` (N),
    :attr:`stiffness_history` (iterations, N, 6, 6), :attr:`fit_warnings`.
    """

    def __init__(
        self,
        frames: Sequence[str],
        n_components: int,
        *,
        use_force: bool = True,
        optimize_stiffness: bool = True,
        objective: str = "wls",
        manifold: str = "riemannian",
        bounds: StiffnessBounds | None = None,
        stiffness_prior: StiffnessPrior | str | None = "default",
        K_p: np.ndarray | None = None,
        K_d: np.ndarray | None = None,
        reg: float | Sequence[float] | None = None,
        attractor_iterations: int = 2,
        stiffness_mean: str = "consistent",
        shrinkage: float = 0.8,
        warm_start: bool = False,
        rotation_input: str = "arm",
        residual_cap: tuple[float, float] | None = RESIDUAL_CAP,
        skill: str | None = None,
        **tphsmm_options,
    ):
        frames = tuple(str(f) for f in frames)
        if not frames:
            raise ValueError("a skill needs at least one task frame (paper Table I)")
        if len(set(frames)) != len(frames):
            raise ValueError(f"task frames must be distinct, got {frames}")
        if isinstance(n_components, bool) or int(n_components) != n_components or n_components < 1:
            raise ValueError(f"n_components must be a positive integer, got {n_components!r}")
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        if manifold not in MANIFOLDS:
            raise ValueError(f"manifold must be one of {MANIFOLDS}, got {manifold!r}")
        if int(attractor_iterations) != attractor_iterations or attractor_iterations < 0:
            raise ValueError(f"attractor_iterations must be >= 0, got {attractor_iterations!r}")
        if not use_force and optimize_stiffness:
            # the pose baseline has no attractor, hence no residual of eq. 6 to optimise
            optimize_stiffness = False
        Kp0, Kd0 = default_gains(R3S3)
        self.frame_names = frames
        self.n_components = int(n_components)
        self.use_force = bool(use_force)
        self.optimize_stiffness = bool(optimize_stiffness)
        self.objective = objective
        self.manifold = manifold
        self.bounds = DEFAULT_BOUNDS if bounds is None else bounds
        if isinstance(stiffness_prior, str):
            if stiffness_prior != "default":
                raise ValueError(f"stiffness_prior must be a StiffnessPrior, None or 'default', "
                                 f"got {stiffness_prior!r}")
            # the default for the objective: the paper's eq. 7 has no prior
            stiffness_prior = DEFAULT_PRIOR if objective == "wls" else None
        if stiffness_prior is not None and not isinstance(stiffness_prior, StiffnessPrior):
            raise ValueError(f"stiffness_prior: expected a StiffnessPrior or None, got "
                             f"{type(stiffness_prior).__name__}")
        if stiffness_prior is not None and objective != "wls":
            raise ValueError("stiffness_prior: defined for the wls objective only; pass "
                             "stiffness_prior=None with objective='paper'")
        self.stiffness_prior = stiffness_prior
        self.K_p = Kp0 if K_p is None else np.array(K_p, dtype=float)
        self.K_d = Kd0 if K_d is None else np.array(K_d, dtype=float)
        for name, G in (("K_p", self.K_p), ("K_d", self.K_d)):
            if G.shape != (6, 6):
                raise ValueError(f"{name}: expected a 6x6 gain, got shape {G.shape}")
        if reg is None:
            reg = SKILL_REG if manifold != "euclidean" else SKILL_REG[:3] + (SKILL_REG[3],) * 4
        self.reg = reg
        self.attractor_iterations = int(attractor_iterations)
        if stiffness_mean not in STIFFNESS_MEANS:
            raise ValueError(f"stiffness_mean must be one of {STIFFNESS_MEANS}, "
                             f"got {stiffness_mean!r}")
        self.stiffness_mean = stiffness_mean
        if not (np.isfinite(shrinkage) and 0.0 <= shrinkage <= 1.0):
            raise ValueError(f"shrinkage must be in [0, 1], got {shrinkage!r}")
        self.shrinkage = float(shrinkage)
        self.warm_start = bool(warm_start)
        if rotation_input not in ("arm", "eq5"):
            raise ValueError(f"rotation_input must be 'arm' or 'eq5', got {rotation_input!r}")
        self.rotation_input = rotation_input
        if residual_cap is not None:
            try:
                residual_cap = tuple(float(v) for v in residual_cap)
            except (TypeError, ValueError):
                residual_cap = (float("nan"),)
            if len(residual_cap) != 2 or not all(np.isfinite(v) and v > 0 for v in residual_cap):
                raise ValueError("residual_cap must be None or (torque_noise [Nm], min_spread "
                                 f"[rad]), both > 0, got {residual_cap!r}")
        self.residual_cap = residual_cap
        self.skill = skill
        self.tphsmm_options = dict(tphsmm_options)
        self.quat_reference = np.array([0.0, 1.0, 0.0, 0.0])
        self._fitted = False

    # ----------------------------------------------------------------------------------------
    @classmethod
    def for_skill(cls, skill: str, **kwargs) -> ForcefulSkill:
        """A skill with paper Table I's frames and number of components (overridable)."""
        try:
            frames, n = TABLE_I[skill]
        except KeyError:
            raise ValueError(f"unknown skill {skill!r}; Table I has {', '.join(TABLE_I)}") from None
        kwargs.setdefault("n_components", n)
        kwargs.setdefault("frames", frames)
        return cls(skill=skill, **kwargs)

    @property
    def is_fitted(self) -> bool:
        return self._fitted

    def _require_fitted(self) -> None:
        if not self._fitted:
            raise RuntimeError("this ForcefulSkill is not fitted: call fit(demos) or load()")

    @property
    def tp_manifold(self):
        """The TP-HSMM's manifold: R^3 x S^3, or R^7 for the Euclidean ablation."""
        return R3S3 if self.manifold == "riemannian" else Euclidean(7)

    def __repr__(self) -> str:
        kind = "attractor" if self.use_force else "pose"
        state = "fitted" if self._fitted else "not fitted"
        return (f"ForcefulSkill({self.skill or '?'}: {kind}, N={self.n_components}, "
                f"frames={self.frame_names}, {self.manifold}, {state})")

    # ----------------------------------------------------------------------------------------
    def frames_from_poses(self, poses: Mapping[str, np.ndarray]) -> list[Frame]:
        """The model's frames (in :attr:`frame_names` order) from poses ``name -> (7,)``."""
        missing = [f for f in self.frame_names if f not in poses]
        if missing:
            raise ValueError(f"frame pose(s) {missing} missing; given: {sorted(poses)}")
        man = self.tp_manifold
        out = []
        for f in self.frame_names:
            p = np.array(poses[f], dtype=float)
            if p.shape != (7,):
                raise ValueError(f"frame {f!r}: expected a pose (7,), got shape {p.shape}")
            if self.manifold == "euclidean":
                p[3:] = _hemisphere(p[3:], self.quat_reference)
            out.append(Frame.from_pose(p, man))
        return out

    def _demo_frames(self, demo: Demo, m: int) -> dict[str, np.ndarray]:
        missing = [f for f in self.frame_names if f not in demo.parts]
        if missing:
            raise ValueError(
                f"demo {m}: task frame(s) {missing} not among its parts {sorted(demo.parts)}"
            )
        return {f: demo.parts[f][0].copy() for f in self.frame_names}

    def _to_model_space(self, x: np.ndarray) -> np.ndarray:
        if self.manifold == "euclidean":
            x = x.copy()
            x[:, 3:] = _hemisphere(x[:, 3:], self.quat_reference)
        return x

    # ----------------------------------------------------------------------------------------
    def fit(self, demos: Sequence[Demo], *, progress: bool = False) -> ForcefulSkill:
        """Learn the skill from demonstrations (Alg. 1, lines 1-3); returns ``self``."""
        t_start = time.perf_counter()
        demos = list(demos)
        if not demos:
            raise ValueError("fit: no demonstrations given")
        for m, d in enumerate(demos):
            if not isinstance(d, Demo):
                raise ValueError(f"demo {m}: expected an lfd.demo.Demo, got {type(d).__name__}")
            if self.skill and d.skill and d.skill != self.skill:
                raise ValueError(f"{d.source}: a demonstration of {d.skill!r}, but this skill "
                                 f"is {self.skill!r}")
            check_plausible(d)  # before resampling: wrong units would make it run for minutes
        demos = [resample_demo(d, DT) for d in demos]
        reset_solvers()  # the result must not depend on what this process learned before
        N = self.n_components
        for m, d in enumerate(demos):
            if d.T < N:
                raise ValueError(f"demo {m} has {d.T} steps for {N} components")
        frame_poses = [self._demo_frames(d, m) for m, d in enumerate(demos)]
        if self.manifold == "euclidean":
            self.quat_reference = quat_canonical(demos[0].pose[0, 3:].copy())
        frames = [self.frames_from_poses(fp) for fp in frame_poses]
        x_list = [d.pose for d in demos]
        u_list = [control_input(d.twist, d.accel, d.wrench, self.K_d) for d in demos]
        u_eq5 = u_list
        times = LearnTimes()
        man = self.tp_manifold
        options = dict(self.tphsmm_options)
        options.setdefault("reg", self.reg)

        # --- attractor model Theta_y (eq. 5 + TP-HSMM EM) -----------------------------------
        S_steps = [np.broadcast_to(np.linalg.inv(self.K_p), (d.T, 6, 6)) for d in demos]
        stiff: StiffnessResult | None = None
        history = []
        prev_model: TPHSMM | None = None
        for it in range(self.attractor_iterations + 1 if self.use_force else 1):
            t0 = time.perf_counter()
            if self.use_force:
                data = [R3S3.exp(x, np.einsum("tij,tj->ti", S, u))
                        for x, S, u in zip(x_list, S_steps, u_list, strict=True)]
            else:
                data = [x.copy() for x in x_list]
            model = TPHSMM(N, man, **options)
            # warm start (off by default): the first refit (initial K_p -> learned compliance)
            # moves the attractors so much that EM from the previous fit lands in another,
            # worse local optimum, so only the second and later refits may start warm. Even
            # then the skill differs from the cold fit's by as much as the cold fit differs
            # from one at a tighter EM tolerance: the alternation EM -> stiffness -> attractors
            # amplifies EM's stopping tolerance, so the cold start stays the default.
            init = prev_model if self.warm_start and it >= 2 else None
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                model.fit([self._to_model_space(y) for y in data], frames, init=init)
            prev_model = model
            self.fit_warnings = [str(w.message) for w in caught]
            for w in caught:  # recorded for the report, and passed on to the caller
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            mus = [self._global_gaussians(model, fr)[0] for fr in frames]
            times.attractor += time.perf_counter() - t0
            # --- stiffness model {K_k} (eqs. 6-7) ---------------------------------------------
            if self.optimize_stiffness:
                t1 = time.perf_counter()
                if self.stiffness_mean == "model":
                    stiff = optimize_stiffness(x_list, u_list, model.responsibilities, mus,
                                               objective=self.objective, bounds=self.bounds,
                                               prior=self.stiffness_prior)
                else:
                    stiff = _consistent_stiffness(x_list, u_list, model.responsibilities,
                                                  self.objective, self.bounds,
                                                  self.stiffness_prior)
                if self.residual_cap is not None:
                    stiff.K = residual_capped_stiffness(stiff.K, demos, model.responsibilities,
                                                        mus, u_list, *self.residual_cap)
                times.stiffness += time.perf_counter() - t1
                history.append(stiff.K.copy())
                S_k = np.linalg.inv(stiff.K)
                S_steps = [np.einsum("tk,kij->tij", r, S_k) for r in model.responsibilities]
                if self.rotation_input == "arm":
                    u_list = arm_rotation_inputs(demos, model.responsibilities, u_eq5, S_steps)
            elif it < self.attractor_iterations:
                break  # nothing to iterate on
        self.model = model
        self.stiffness = stiff
        self.stiffness_history = np.array(history) if history else np.zeros((0, N, 6, 6))
        if not self.use_force:
            self.K = np.broadcast_to(POSE_BASELINE_STIFFNESS, (N, 6, 6)).copy()
        elif stiff is None:
            self.K = np.broadcast_to(self.K_p, (N, 6, 6)).copy()
        else:
            self.K = stiff.K.copy()
        self.demo_means = np.array(mus)
        self.demo_frames = frame_poses
        self.demo_lengths = np.array([d.T for d in demos], dtype=np.int64)
        self.duration = float(np.mean([(d.T - 1) * DT for d in demos]))
        self._fit_gripper(demos, model.responsibilities)
        self._fit_free_motion(demos, model.responsibilities, u_list)
        times.total = time.perf_counter() - t_start
        self.learn_times = times
        self._fitted = True
        return self

    def _fit_free_motion(self, demos: list[Demo], resp: list[np.ndarray], u_list) -> None:
        """Per component: did the demonstrations move freely or push? ``free_motion[k]`` is
        true when the motion term of eq. 5's input, ``|K_d x' + x''|``, exceeds
        :data:`FREE_MOTION_RATIO` times the wrench term ``|f|`` (translational parts,
        responsibility-weighted means over all samples)."""
        self.motion_term, self.force_term = motion_and_force_terms(demos, resp, u_list)
        self.free_motion = self.motion_term > FREE_MOTION_RATIO * self.force_term

    def _fit_gripper(self, demos: list[Demo], resp: list[np.ndarray]) -> None:
        N = self.n_components
        if any(d.gripper is None for d in demos):
            self.gripper_width = np.full(N, np.nan)
            self.grasp = np.zeros(N, dtype=bool)
            self.uses_gripper = False
            return
        num = sum(r.T @ d.gripper for r, d in zip(resp, demos, strict=True))
        den = sum(r.sum(axis=0) for r in resp)
        self.gripper_width = num / np.maximum(den, 1e-12)
        start = float(np.mean([d.gripper[0] for d in demos]))
        self.grasp = self.gripper_width < start - GRASP_THRESHOLD
        spread = max(float(np.ptp(d.gripper)) for d in demos)
        self.uses_gripper = spread > GRASP_THRESHOLD

    # ----------------------------------------------------------------------------------------
    def _local_covs(self, model: TPHSMM) -> np.ndarray:
        """The frames' local covariances used for the product of Gaussians: the TP-HSMM's,
        shrunk towards a block-isotropic target with intensity :attr:`shrinkage`."""
        return shrink_covariances(model.local_covs, self.shrinkage, self.tp_manifold)

    def _global_gaussians(self, model: TPHSMM, frames: list[Frame]):
        if self.shrinkage > 0.0:
            means, covs = _global_gmm(self.tp_manifold, frames, model.local_means,
                                      self._local_covs(model))
        else:
            means, covs = model.global_gmm(frames)
        if self.manifold == "euclidean":
            means, covs = _euclid_to_pose(means, covs)
        return means, covs

    def global_gaussians(self, frames: Sequence[Frame]) -> tuple[np.ndarray, np.ndarray]:
        """Global Gaussians of the components for the frames of a scene (paper Sec. V-B):
        means (N, 7) on R^3 x S^3 and covariances (N, 6, 6) in their tangent spaces (mapped
        from R^7 for the Euclidean ablation)."""
        self._require_fitted()
        return self._global_gaussians(self.model, list(frames))

    def observation(self, x, xd, xdd, f, K, K_d=None) -> np.ndarray:
        """The observation the model sees: the virtual attractor of paper eq. 5 with gains
        ``K`` (stiffness) and ``K_d`` (damping, default :attr:`K_d`), or the pose itself for
        the pose baseline. Batched: ``x`` (T, 7), the others (T, 6), ``K`` (6, 6) or (T, 6, 6)."""
        if not self.use_force:
            return np.array(x, dtype=float)
        return attractor(x, xd, xdd, f, K, self.K_d if K_d is None else K_d)

    @property
    def initial_component(self) -> np.ndarray:
        """Components with a finite initial log-probability (where a sequence can start)."""
        self._require_fitted()
        return np.flatnonzero(np.isfinite(self.model.log_pi))

    # ----------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the skill as an ``lfd.skill`` v1 archive (see the module docstring)."""
        self._require_fitted()
        path = Path(path)
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "model.npz"
            self.model.save(p)
            blob = np.frombuffer(p.read_bytes(), dtype=np.uint8).copy()
        s = self.stiffness
        arrays = {
            "tphsmm_archive": blob,
            "K": self.K,
            "K_p": self.K_p,
            "K_d": self.K_d,
            "gripper_width": self.gripper_width,
            "grasp": self.grasp,
            "free_motion": self.free_motion,
            "motion_term": self.motion_term,
            "force_term": self.force_term,
            "demo_means": self.demo_means,
            "demo_lengths": self.demo_lengths,
            "quat_reference": self.quat_reference,
            "stiffness_history": self.stiffness_history,
            "reg": np.atleast_1d(np.asarray(self.reg, dtype=float)),
        }
        for f in self.frame_names:
            arrays[f"demo_frame:{f}"] = np.array([fp[f] for fp in self.demo_frames])
        if s is not None:
            arrays.update({"stiffness_excitation": s.excitation, "stiffness_weight": s.weight,
                           "stiffness_rms_residual": s.rms_residual,
                           "stiffness_objective_value": s.objective_value})
        b = self.bounds
        meta = {
            "skill": self.skill,
            "frames": list(self.frame_names),
            "n_components": self.n_components,
            "use_force": self.use_force,
            "optimize_stiffness": self.optimize_stiffness,
            "objective": self.objective,
            "manifold": self.manifold,
            "attractor_iterations": self.attractor_iterations,
            "stiffness_mean": self.stiffness_mean,
            "shrinkage": self.shrinkage,
            "rotation_input": self.rotation_input,
            "residual_cap": None if self.residual_cap is None else list(self.residual_cap),
            "bounds": {k: np.asarray(getattr(b, k), dtype=float).tolist()
                       for k in ("trans_min", "trans_max", "rot_min", "rot_max")},
            "stiffness_prior": None if self.stiffness_prior is None else {
                k: float(getattr(self.stiffness_prior, k))
                for k in ("K_trans", "K_rot", "var_trans", "var_rot")},
            "uses_gripper": bool(self.uses_gripper),
            "duration": self.duration,
            "dt": DT,
            "learn_times": self.learn_times.as_dict(),
            "tphsmm_options": self.tphsmm_options,
        }
        save_archive(path, SKILL_KIND, SKILL_VERSION, arrays, meta)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> ForcefulSkill:
        """Read a skill written by :meth:`save`; refuses other kinds and versions."""
        arrays, meta = load_archive(path, SKILL_KIND, (SKILL_VERSION,))
        try:
            if float(meta["dt"]) != DT:
                raise FormatError(f"time step {meta['dt']} s differs from this lfd's {DT} s")
            b = meta["bounds"]
            reg = arrays["reg"]
            skill = cls(
                meta["frames"], meta["n_components"], use_force=meta["use_force"],
                optimize_stiffness=meta["optimize_stiffness"], objective=meta["objective"],
                manifold=meta["manifold"],
                bounds=StiffnessBounds(b["trans_min"], b["trans_max"], b["rot_min"], b["rot_max"]),
                # archives written before the prior existed were learned without one
                stiffness_prior=(None if meta.get("stiffness_prior") is None
                                 else StiffnessPrior(**meta["stiffness_prior"])),
                K_p=arrays["K_p"], K_d=arrays["K_d"],
                reg=float(reg[0]) if reg.size == 1 else reg,
                attractor_iterations=meta["attractor_iterations"],
                stiffness_mean=meta["stiffness_mean"], shrinkage=meta["shrinkage"],
                # archives written before these options existed were learned without them
                rotation_input=meta.get("rotation_input", "eq5"),
                residual_cap=meta.get("residual_cap"),
                skill=meta["skill"],
                **meta["tphsmm_options"],
            )
            with tempfile.TemporaryDirectory() as tmp:
                p = Path(tmp) / "model.npz"
                p.write_bytes(arrays["tphsmm_archive"].tobytes())
                try:
                    skill.model = TPHSMM.load(p)
                except (FormatError, ValueError) as e:  # name the user's file, not the temporary
                    raise FormatError(f"its TP-HSMM: {str(e).replace(str(p), 'model')}") from None
            N = skill.n_components
            if skill.model.n_components != N:
                raise FormatError(f"TP-HSMM has {skill.model.n_components} components, "
                                  f"the skill {N}")
            for name, shape in (("K", (N, 6, 6)), ("gripper_width", (N,)), ("grasp", (N,)),
                                ("free_motion", (N,))):
                if arrays[name].shape != shape:
                    raise FormatError(f"array {name!r} has shape {arrays[name].shape}, "
                                      f"expected {shape}")
            skill.K = arrays["K"]
            skill.gripper_width = arrays["gripper_width"]
            skill.grasp = arrays["grasp"].astype(bool)
            skill.free_motion = arrays["free_motion"].astype(bool)
            skill.motion_term = arrays["motion_term"]
            skill.force_term = arrays["force_term"]
            skill.demo_means = arrays["demo_means"]
            skill.demo_lengths = arrays["demo_lengths"]
            skill.quat_reference = arrays["quat_reference"]
            skill.stiffness_history = arrays["stiffness_history"]
            framesets = {f: arrays[f"demo_frame:{f}"] for f in skill.frame_names}
            M = len(skill.demo_lengths)
            skill.demo_frames = [{f: framesets[f][m] for f in skill.frame_names}
                                 for m in range(M)]
            skill.uses_gripper = bool(meta["uses_gripper"])
            skill.duration = float(meta["duration"])
            lt = meta["learn_times"]
            skill.learn_times = LearnTimes(lt["attractor_s"], lt["stiffness_s"], lt["total_s"])
            skill.stiffness = None
            skill.stiffness_diagnostics = {
                k: arrays[k] for k in ("stiffness_excitation", "stiffness_weight",
                                       "stiffness_rms_residual", "stiffness_objective_value")
                if k in arrays
            }
            skill.fit_warnings = []
            _validate_loaded(skill)
        except (KeyError, TypeError) as e:
            raise FormatError(f"{path}: inconsistent lfd.skill archive: {e!r}") from None
        except FormatError as e:
            raise FormatError(f"{path}: {e}") from None
        skill._fitted = True
        return skill


def _validate_loaded(skill: ForcefulSkill) -> None:
    """Refuse a loaded skill that could not be executed: non-finite arrays, a stiffness that is
    not symmetric positive definite, non-positive durations (raised as :class:`FormatError`,
    naming the array and the component; :meth:`ForcefulSkill.load` adds the file)."""
    arrays = {"K": skill.K, "gripper_width": skill.gripper_width,
              "motion_term": skill.motion_term, "force_term": skill.force_term,
              "demo_means": skill.demo_means, "K_p": skill.K_p, "K_d": skill.K_d}
    for name, a in arrays.items():
        a = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(a)):
            raise FormatError(f"array {name!r} holds NaN or inf")
    K = np.asarray(skill.K, dtype=float)
    for k in range(K.shape[0]):
        if not np.allclose(K[k], K[k].T, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(K[k]).max())):
            raise FormatError(f"stiffness of component {k} is not symmetric")
        if np.linalg.eigvalsh(K[k]).min() <= 0:
            raise FormatError(f"stiffness of component {k} is not positive definite")
    if not (np.isfinite(skill.duration) and skill.duration > 0):
        raise FormatError(f"duration {skill.duration!r} s is not positive")
    mu_d = np.asarray(skill.model.dur_mean, dtype=float)
    if not np.all(np.isfinite(mu_d)) or np.any(mu_d <= 0):
        raise FormatError("its TP-HSMM has non-positive or non-finite component durations")


# ---------------------------------------------------------------------------------------------
# Learned vs. true stiffness (for reports only: the stage labels never enter learning)
# ---------------------------------------------------------------------------------------------
def stiffness_report(skill: ForcefulSkill, demos: Sequence[Demo]) -> list[dict]:
    """Per teacher stage: learned vs. the teacher's true stiffness (translational, rotational).

    Each component is mapped to the stage that holds the majority of its responsibility mass
    (``sum_t p_{t,k}`` over the samples of each true stage label, all demonstrations). The
    learned stiffness of a stage is the responsibility-weighted mean of the ``K_k`` of its
    components; the true one is the teacher's world-frame stiffness of the stage
    (``demo.meta["teacher"]["stages"]``), averaged over the demonstrations. The relative error
    is ``||K_learned - K_true||_F / ||K_true||_F`` per block. The stage labels and the teacher's
    stiffness are used here only; learning never sees them.

    Returns one dict per stage with keys ``stage``, ``components``, ``K_trans_learned``,
    ``K_trans_true``, ``K_rot_learned``, ``K_rot_true`` (3x3 lists), ``eig_*`` (eigenvalues),
    ``rel_err_trans``, ``rel_err_rot``. Empty if the demonstrations carry no teacher truth.
    """
    skill._require_fitted()
    demos = [resample_demo(d, DT) for d in demos]
    if any(d.stage is None or "teacher" not in d.meta for d in demos):
        return []
    names = list(demos[0].meta["stage_names"])
    resp = skill.model.responsibilities
    if len(resp) != len(demos) or any(len(r) != d.T for r, d in zip(resp, demos, strict=True)):
        raise ValueError("stiffness_report: the demonstrations are not the ones the skill "
                         "was fitted to (different number or lengths)")
    N = skill.n_components
    mass = np.zeros((N, len(names)))
    for r, d in zip(resp, demos, strict=True):
        for s in range(len(names)):
            mass[:, s] += r[d.stage == s].sum(axis=0)
    owner = mass.argmax(axis=1)
    out = []
    for s, name in enumerate(names):
        comps = np.flatnonzero(owner == s)
        truth = [st for d in demos for st in d.meta["teacher"]["stages"] if st["index"] == s]
        Kt_true = np.mean([np.array(st["K_trans"]) for st in truth], axis=0)
        Kr_true = np.mean([np.array(st["K_rot"]) for st in truth], axis=0)
        row = {"stage": name, "index": s, "components": comps.tolist(),
               "K_trans_true": Kt_true.tolist(), "K_rot_true": Kr_true.tolist(),
               "eig_trans_true": np.linalg.eigvalsh(Kt_true).tolist(),
               "eig_rot_true": np.linalg.eigvalsh(Kr_true).tolist()}
        if len(comps):
            w = mass[comps, s] / mass[comps, s].sum()
            Kt = np.einsum("k,kij->ij", w, skill.K[comps, :3, :3])
            Kr = np.einsum("k,kij->ij", w, skill.K[comps, 3:, 3:])
            row.update({
                "K_trans_learned": Kt.tolist(), "K_rot_learned": Kr.tolist(),
                "eig_trans_learned": np.linalg.eigvalsh(Kt).tolist(),
                "eig_rot_learned": np.linalg.eigvalsh(Kr).tolist(),
                "rel_err_trans": float(np.linalg.norm(Kt - Kt_true) / np.linalg.norm(Kt_true)),
                "rel_err_rot": float(np.linalg.norm(Kr - Kr_true) / np.linalg.norm(Kr_true)),
            })
        out.append(row)
    return out
