"""Online adaptation experiments: the paper's Fig. 6 (the adaptation scheme with its transition
phase, Sec. V-B.2) and Fig. 7 (insert_shaft under disturbances, Sec. VI-B.3).

The book's pages ``fig6_online`` and ``fig7_disturbance`` call these functions; no algorithm
lives in the pages. Every run is a real execution of Alg. 1 (:class:`lfd.execution.
SkillExecutor`) on a fresh scene ``make(skill, seed)``; success is the scene's physical check.

Fig. 6 (:func:`fig6_run`, :func:`draw_fig6_scheme`, :func:`draw_fig6_timeline`)
    The :class:`lfd.execution.ExecutionTrace` records one row per re-plan (time, wall time,
    ``d_y``) but not the re-planned sequence itself. :class:`RecordingExecutor` is a
    :class:`~lfd.execution.SkillExecutor` that, after selected re-plans, keeps the complete
    plan (:class:`ReplanSnapshot`): the virtual attractor ``y_t`` (eq. 5), the pose ``x_t``,
    the start state of the LQT, the whole Viterbi sequence ``s*_1..s*_T`` (eq. 2, the past
    backtracked), the prepended transition ``k_y`` repeated ``d_y`` times (eq. 9) with the
    means it tracks, and the LQT reference ``y*`` over the horizon. It only reads the
    executor's state after each re-plan, so the run is identical to an unrecorded one (tested).

    The transition phase needs a discrepancy the plan does not explain. A push on the tool
    below the wrist sensor is measured, so its virtual attractor stays on the reference (Fig.
    7: no transition). :class:`~lfd.sim.disturbances.UnsensedPush` pushes the flange *above*
    the sensor (a hand on the arm, :data:`FIG6_PUSH`): the robot moves and nothing measures
    why, so ``y_t`` leaves the reference. Whether the gate of the transition fires (``y_t``
    outside the current Gaussian, inflated by the observation noise ``transition_noise``, at
    chi-square(6) 99.9 % for 10 consecutive samples) depends on how far the learned stiffness
    lets the push move the arm; with the default noise (1 cm / 0.1 rad) it may not (the page
    reports it). The figure run uses :data:`FIG6_CONFIG`, the default executor with a tighter
    observation noise (3 mm / 0.03 rad), so that the transition fires; it is the only change.

Fig. 7 (:func:`fig7_runs`, :func:`fig7_table`, :func:`draw_fig7`, :func:`draw_fig7_forces`)
    insert_shaft under the named disturbances of ``lfd run --disturb``
    (:data:`lfd.sim.disturbances.DISTURBANCES`: ``push-x``, a 20 N push along x for 0.5 s at
    30 % of the skill; ``force-z`` / ``force-z-down``, a 15 N lift / push-down for 0.5 s once the
    sensed force exceeds 5 N, i.e. when the shaft first touches the gear) and, since the paper
    disturbs the force "during insertion" and reads the pushing force, the same 15 N lift and
    push-down once the sensed force exceeds 30 N, i.e. while the shaft is pushed against the
    click (``force-z-push``, ``force-z-down-push``, of the same catalogue); ``fig7``
    combines ``push-x`` and ``force-z-push`` in one run, as the paper's figure. Each for ``ours``
    and the pose baseline. Measured per run (:func:`deviation_metrics`, :func:`force_metrics`):
    the largest deviation of the tool from the reference in the pushed axis and when it is back
    (recovery), the force on the part (the sensed force minus the applied disturbance: the
    disturbance acts on the tool below the sensor) during the disturbance against the
    undisturbed run and at the end of the push against the demonstrated pushing force
    (:func:`demo_push_force`), and the outcome. The runs of the page are :data:`FIG7_PAGE`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Rectangle

from lfd.eval.methods import VARIANTS, learned_skill
from lfd.execution import ExecutionConfig, ExecutionTrace, SkillExecutor
from lfd.manifolds import R3S3
from lfd.paper.glue import Md
from lfd.sim.disturbances import (
    AXES,
    UNSENSED_PUSH,
    ContactForce,
    Push,
    UnsensedPush,
    make_disturbances,
)
from lfd.sim.tasks import make
from lfd.skill import DT, ForcefulSkill

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "FIG6_SEED", "FIG7_SEED", "FIG6_CONFIG", "FIG6_PUSH",
    "FIG7_CONDITIONS", "ReplanSnapshot", "RecordingExecutor", "AdaptationRun",
    "run_adaptation", "fig6_run", "fig6_numbers", "REPLAN_BUDGET_MS",
    "fig6_values", "fig7_values",
    "demo_push_force", "deviation_metrics", "force_metrics", "FIG7_PAGE", "fig7_runs",
    "fig7_table",
    "draw_fig6_scheme", "draw_fig6_timeline", "draw_fig7", "draw_fig7_forces",
]

#: Seeds of the scenes (recorded; not the 0 of the evaluation runs).
FIG6_SEED = 61
FIG7_SEED = 71

#: Fig. 6's executor options: the default executor with a tighter noise of the transition gate.
FIG6_CONFIG = {"transition_noise": (0.003, 0.03), "wrench_integral": 0.0}
#: The plant of the disturbance figures (Figs. 6 and 7) and their executor's options: the paper's
#: conditions, the robot its controller's model and no wrench-balance integral
#: (:attr:`lfd.execution.ExecutionConfig.wrench_integral`). The figures isolate the online
#: adaptation's reaction to a push; the integral would reject a push above the sensor as a model
#: error within a few tenths of a second (which is what it is for on a real arm, and what the
#: Robot model page measures).
ADAPTATION_PLANT = "ideal"
ADAPTATION_CONFIG = {"wrench_integral": 0.0}
#: Fig. 6's disturbance (the catalogue's ``unsensed-push-x``): 30 N along x above the wrist
#: sensor, 0.5 s from 30 % of the skill.
FIG6_PUSH = UNSENSED_PUSH

#: Fig. 7's conditions: name -> the disturbances of the run.
FIG7_CONDITIONS: dict[str, tuple[str, ...]] = {
    "none": (),
    "push-x": ("push-x",),
    "force-z": ("force-z",),
    "force-z-down": ("force-z-down",),
    "force-z-push": ("force-z-push",),
    "force-z-down-push": ("force-z-down-push",),
    "fig7": ("push-x", "force-z-push"),
}


class _AppliedForceLog:
    """Post-step hook: the external force applied to the robot (sum of ``xfrc_applied``, N,
    world frame) at every 10 ms sample, i.e. the force during the step that the next
    observation sees."""

    def __init__(self, t0: float, dt: float):
        self.t0, self.dt = float(t0), float(dt)
        self.times: list[float] = []
        self.forces: list[np.ndarray] = []

    def __call__(self, world) -> None:
        t = world.time - self.t0
        if abs(t / DT - round(t / DT)) < 0.5 * self.dt / DT:
            self.times.append(round(t / DT) * DT)
            self.forces.append(world.data.xfrc_applied[:, :3].sum(axis=0).copy())

    def at(self, times: np.ndarray) -> np.ndarray:
        """The applied force (n, 3) at the trace's sample ``times`` (zero before the log)."""
        out = np.zeros((len(times), 3))
        if not self.times:
            return out
        lt = np.asarray(self.times)
        lf = np.asarray(self.forces)
        idx = np.searchsorted(lt, np.asarray(times) - 1e-9)
        ok = (idx < len(lt)) & (np.abs(lt[np.minimum(idx, len(lt) - 1)] - times) < 1e-6)
        out[ok] = lf[idx[ok]]
        return out


# ---------------------------------------------------------------------------------------------
# Recording the re-plans (Fig. 6)
# ---------------------------------------------------------------------------------------------
@dataclass
class ReplanSnapshot:
    """One complete re-plan of Alg. 1 (lines 8-11) at time ``time`` [s].

    ``x``: the measured pose of the newest sample ``x_t``; ``y``: its virtual attractor ``y_t``
    (eq. 5 with the execution's gains); ``start``: the state the LQT starts from (the current
    reference, ``transition_start="reference"``); ``full_sequence``: the Viterbi's ``s*_1..s*_T``
    (0-based components; step ``l`` is at time ``l * 10 ms``); ``sequence``: the sequence the
    LQT tracks from ``time`` on, ``k_y`` repeated ``d_y`` times and then ``s*_t..s*_T``
    (``k_y``'s steps carry the index of ``s*_t``, whose covariance and stiffness it has);
    ``means``, ``covs``: the Gaussians tracked (``k_y``: the geodesic ramp to ``y_t``);
    ``pose``, ``twist``, ``accel``: the LQT reference ``y*`` on the 10 ms grid from ``time``;
    ``replan_ms``: its wall time."""

    time: float
    d_y: int
    x: np.ndarray
    y: np.ndarray
    start: np.ndarray
    full_sequence: np.ndarray
    sequence: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    replan_ms: float

    @property
    def times(self) -> np.ndarray:
        """Times [s] of the plan's steps."""
        return self.time + DT * np.arange(len(self.sequence))


class RecordingExecutor(SkillExecutor):
    """A :class:`~lfd.execution.SkillExecutor` that keeps :class:`ReplanSnapshot` s.

    ``snapshot_at``: times [s] at which the re-plan is kept (the first re-plan at or after each);
    ``transitions``: also keep every re-plan that prepends a transition ``k_y`` (``d_y > 0``),
    at most ``max_snapshots`` in all. The snapshots are in :attr:`snapshots` after :meth:`run`.
    It reads the executor's state after each re-plan and changes nothing.
    """

    def __init__(self, *args, snapshot_at: Sequence[float] = (), transitions: bool = True,
                 max_snapshots: int = 50, **kwargs):
        super().__init__(*args, **kwargs)
        at = np.sort(np.asarray(list(snapshot_at), dtype=float))
        if at.size and not np.all(np.isfinite(at)):
            raise ValueError("snapshot_at must hold finite times")
        if max_snapshots < 1:
            raise ValueError(f"max_snapshots must be >= 1, got {max_snapshots}")
        self._snap_at = at
        self._snap_transitions = bool(transitions)
        self._max_snap = int(max_snapshots)
        self.snapshots: list[ReplanSnapshot] = []

    def run(self, progress: bool = False) -> ExecutionTrace:
        self.snapshots = []
        self._snap_next = 0
        return super().run(progress=progress)

    def _replan(self, tau: float, initial: bool = False) -> None:
        super()._replan(tau, initial)
        if initial:
            return
        d_y = int(self.state.trace.replans["d_y"][-1])
        want = False
        while self._snap_next < len(self._snap_at) and tau >= self._snap_at[self._snap_next] - 1e-9:
            self._snap_next += 1
            want = True
        if (d_y > 0 and self._snap_transitions) or want:
            if len(self.snapshots) < self._max_snap:
                self.snapshots.append(self._snapshot(tau, d_y))

    def _snapshot(self, tau: float, d_y: int) -> ReplanSnapshot:
        st = self.state
        pose, vel, acc = st.plan.pose, st.plan.twist, st.plan.accel
        seq = np.asarray(st.plan.seq, dtype=np.int64).copy()
        means = st.gmm.means[seq].copy()
        y = np.asarray(st.y_last, dtype=float).copy()
        start = pose[0].copy()
        if d_y:  # the ramp of the transition, as the executor builds it (eq. 9)
            ramp = (np.arange(1, d_y + 1) / d_y)[:, None]
            means[:d_y] = R3S3.exp(start[None], ramp * R3S3.log(start, y)[None])
        return ReplanSnapshot(
            time=float(tau), d_y=d_y, x=np.asarray(st.x_last, dtype=float).copy(), y=y,
            start=start, full_sequence=self.hsmm.full_sequence(), sequence=seq, means=means,
            covs=st.gmm.covs[seq].copy(), pose=pose.copy(), twist=vel.copy(), accel=acc.copy(),
            replan_ms=float(st.trace.replans["replan_ms"][-1]))


# ---------------------------------------------------------------------------------------------
# One run
# ---------------------------------------------------------------------------------------------
@dataclass
class AdaptationRun:
    """One execution of a skill under disturbances.

    ``trace``: the :class:`~lfd.execution.ExecutionTrace`; ``snapshots``: the kept re-plans;
    ``applied``: the external force applied to the robot (n, 3) at the trace's samples;
    ``sensed_applied``: the part of it that acts below the wrist sensor (all but
    :class:`UnsensedPush`); ``windows``: per disturbance name, ``(start, end)`` [s] of the
    samples at which its force acted (None if it never did); ``success``, ``reason``,
    ``check``: the scene's physical check; ``wall_s``: the wall time of the run."""

    skill: str
    method: str
    seed: int
    disturbances: tuple[str, ...]
    trace: ExecutionTrace
    snapshots: list[ReplanSnapshot]
    applied: np.ndarray
    sensed_applied: np.ndarray
    windows: dict[str, tuple[float, float] | None]
    success: bool
    reason: str
    check: dict
    wall_s: float
    skill_model: ForcefulSkill | None = field(repr=False, default=None)

    @property
    def time(self) -> np.ndarray:
        return self.trace.samples["time"]

    @property
    def part_force(self) -> np.ndarray:
        """Force (n, 3) the environment exerts on the tool: the sensed force minus the
        disturbance that acts below the sensor (quasi-static: the tool's inertia neglected)."""
        return self.trace.samples["wrench"][:, :3] - self.sensed_applied


def run_adaptation(skill: str = "insert_shaft", method: str = "ours", seed: int = FIG7_SEED,
                   disturbances: Sequence[str] = (), config: ExecutionConfig | None = None, *,
                   snapshot_at: Sequence[float] = (), transitions: bool = True,
                   skill_model: ForcefulSkill | None = None) -> AdaptationRun:
    """Execute ``method`` (``"ours"`` or ``"pose"``, :func:`lfd.eval.methods.learned_skill`) on
    ``make(skill, seed)`` under the named ``disturbances`` (:func:`make_disturbances`; at most
    one of the contact-triggered kinds, and their forces must not overlap in time: the world
    holds one external wrench), with :class:`RecordingExecutor`; settle and check the scene.
    The scene is on :data:`ADAPTATION_PLANT`; ``config`` defaults to :data:`ADAPTATION_CONFIG`.
    ``skill_model`` overrides the learned skill."""
    if method not in VARIANTS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(VARIANTS)}")
    seed = int(seed)
    names = tuple(disturbances)
    model = learned_skill(skill, method) if skill_model is None else skill_model
    t0 = time.perf_counter()
    task = make(skill, seed, plant=ADAPTATION_PLANT)
    if config is None:
        config = ExecutionConfig(**ADAPTATION_CONFIG)
    hooks = make_disturbances(names, task)
    if sum(isinstance(h, ContactForce) for h in hooks) > 1:
        raise ValueError(f"at most one contact-triggered disturbance per run, got {names}")
    task.world.pre_hooks.extend(hooks)
    log = _AppliedForceLog(task.world.time, task.world.dt)
    task.world.post_hooks.append(log)
    ex = RecordingExecutor(model, task.world, task.frames, task.T, config,
                           snapshot_at=snapshot_at, transitions=transitions,
                           meta={"method": method, "seed": seed,
                                 "disturbance": "+".join(names)})
    trace = ex.run()
    task.run()
    ok, reason, check = task.check()
    t = trace.samples["time"]
    applied = log.at(t)
    windows = _windows(names, hooks, t, applied)
    sensed = np.zeros_like(applied)
    for n, h in zip(names, hooks, strict=True):
        if windows[n] is not None and not isinstance(h, UnsensedPush):
            a, b = windows[n]
            m = (t >= a - 1e-9) & (t <= b + 1e-9)
            sensed[m] = applied[m]
    return AdaptationRun(skill=skill, method=method, seed=seed, disturbances=names,
                         trace=trace, snapshots=ex.snapshots, applied=applied,
                         sensed_applied=sensed, windows=windows, success=bool(ok),
                         reason=reason, check=check, wall_s=time.perf_counter() - t0,
                         skill_model=model)


def _windows(names, hooks, t, applied) -> dict:
    """``(start, end)`` [s] of the samples at which each disturbance acted (None: never).

    A :class:`~lfd.sim.disturbances.Push` owns the samples with an applied force inside its
    own window ``[t0, t0 + duration]``; a :class:`~lfd.sim.disturbances.ContactForce` (at most
    one per run) the remaining ones."""
    on = np.abs(applied).sum(axis=1) > 0
    claimed = np.zeros_like(on)
    out: dict = {}
    for n, h in zip(names, hooks, strict=True):
        if isinstance(h, Push):
            m = on & (t >= h.t0 - DT) & (t <= h.t0 + h.duration + DT)
            claimed |= m
            out[n] = (float(t[m].min()), float(t[m].max())) if m.any() else None
    rest = on & ~claimed
    for n, h in zip(names, hooks, strict=True):
        if not isinstance(h, Push):
            out[n] = (float(t[rest].min()), float(t[rest].max())) if rest.any() else None
    return out


# ---------------------------------------------------------------------------------------------
# Fig. 6
# ---------------------------------------------------------------------------------------------
def fig6_run(seed: int = FIG6_SEED, config: ExecutionConfig | dict | None = None,
             skill_model: ForcefulSkill | None = None) -> AdaptationRun:
    """insert_shaft with ``ours`` under :data:`FIG6_PUSH` above the sensor; ``config``: an
    :class:`~lfd.execution.ExecutionConfig` or its options (default :data:`FIG6_CONFIG`; ``{}``:
    the default executor). Keeps every re-plan that prepends a transition."""
    if config is None:
        config = FIG6_CONFIG
    cfg = config if isinstance(config, ExecutionConfig) else ExecutionConfig(**config)
    return run_adaptation("insert_shaft", "ours", seed, ("unsensed-push-x",), cfg,
                          skill_model=skill_model)


def _first_snapshot(run: AdaptationRun) -> ReplanSnapshot:
    if not run.snapshots:
        raise ValueError(
            f"no re-plan was kept in this run ({run.skill}, seed {run.seed}, disturbances "
            f"{run.disturbances}): no transition fired; use snapshot_at=..., a stronger "
            "unmeasured push or a tighter transition_noise")
    return run.snapshots[0]


def _segments(seq: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs ``(component, first, last)`` (indices, inclusive) of a sequence."""
    seq = np.asarray(seq)
    if seq.size == 0:
        return []
    cut = np.flatnonzero(np.diff(seq) != 0) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut - 1, [len(seq) - 1]])
    return [(int(seq[a]), int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def fig6_numbers(run: AdaptationRun, snap: ReplanSnapshot | None = None) -> dict:
    """The numbers Fig. 6's page shows: the re-plan instant, ``d_y``, the distances of eq. 9,
    the change of the sequence against the initial synthesis, the timing of the run."""
    tr = run.trace
    snap = _first_snapshot(run) if snap is None else snap
    stats = tr.replan_stats()
    dy = tr.replans["d_y"]
    i_t = int(round(snap.time / DT))
    init = np.asarray(tr.initial_sequence, dtype=int)
    fut = snap.sequence[snap.d_y:]
    n = min(len(fut), len(init) - i_t)
    # the plan from t on against the initial synthesis over the same steps
    changed = float(np.mean(fut[:n] != init[i_t:i_t + n])) if n > 0 else float("nan")
    ex = np.asarray(tr.samples["component"], dtype=int)

    def boundary_shift():
        b0 = {k: a for k, a, _ in _segments(init)}
        b1 = {k: a for k, a, _ in _segments(np.concatenate([np.full(i_t, -1), fut]))}
        common = [k for k in b1 if k in b0 and k >= 0 and b1[k] > i_t]
        return (float(np.median([b1[k] - b0[k] for k in common]) * DT) if common
                else float("nan"))

    d = run.windows.get("unsensed-push-x") or (float("nan"), float("nan"))
    return {
        "t": snap.time, "d_y": snap.d_y, "d_y_s": snap.d_y * DT,
        "x_minus_y_mm": 1e3 * float(np.linalg.norm(snap.x[:3] - snap.y[:3])),
        "ref_minus_y_mm": 1e3 * float(np.linalg.norm(snap.start[:3] - snap.y[:3])),
        "ref_minus_x_mm": 1e3 * float(np.linalg.norm(snap.start[:3] - snap.x[:3])),
        "component": int(snap.sequence[0]), "horizon_steps": int(len(snap.sequence)),
        "changed_fraction": changed, "boundary_shift_s": boundary_shift(),
        "transitions": int((dy > 0).sum()),
        "transition_first": float(tr.replans["replan_time"][dy > 0].min()) if (dy > 0).any()
        else float("nan"),
        "transition_last": float(tr.replans["replan_time"][dy > 0].max()) if (dy > 0).any()
        else float("nan"),
        "replans": int(stats.get("n", 0)), "replan_median_ms": stats.get("median_ms"),
        "replan_p90_ms": stats.get("p90_ms"), "replan_max_ms": stats.get("max_ms"),
        "snapshot_ms": snap.replan_ms, "push_start": d[0], "push_end": d[1],
        "executed_switches": int((np.diff(ex) != 0).sum()),
        "success": run.success, "reason": run.reason,
    }


# ---------------------------------------------------------------------------------------------
# Fig. 7 metrics
# ---------------------------------------------------------------------------------------------
#: The re-plan time budget [ms] the text compares with: a re-plan at 100 Hz should take at
#: most 1 ms (the target of ``lfd bench``), a tenth of the control period.
REPLAN_BUDGET_MS = 1.0


def _outcome(run: AdaptationRun) -> Md:
    return Md("succeeds" if run.success else f"fails ({run.reason})")


def _max_observation_offset_mm(run: AdaptationRun) -> float:
    """Largest distance along x [mm] of the virtual attractor observations from the reference."""
    y = run.trace.samples
    return 1e3 * float(np.abs(y["observation"][:, 0] - y["ref_pose"][:, 0]).max())


def fig6_values(run: AdaptationRun, default: AdaptationRun, sensed: AdaptationRun,
                num: dict) -> dict:
    """Every value the Fig. 6 page glues into its text: :func:`fig6_numbers` of the drawn
    re-plan (``num``, as ``f6_<key>``), the outcome of the run with the page's gate
    (``run``), with the default gate (``default``) and with the push below the sensor
    (``sensed``), their numbers of transitions, whether ``d_y`` reached the cap
    ``max_transition``, the share of re-plans over :data:`REPLAN_BUDGET_MS` and how far the
    virtual observations ran from the reference. Numbers are plain values, phrases
    :class:`lfd.paper.glue.Md`."""
    v = {f"f6_{k}": num[k] for k in (
        "t", "d_y", "d_y_s", "x_minus_y_mm", "ref_minus_y_mm", "ref_minus_x_mm",
        "horizon_steps", "changed_fraction", "transitions", "transition_first",
        "transition_last", "replans", "replan_median_ms", "replan_p90_ms", "replan_max_ms",
        "snapshot_ms", "push_start", "push_end")}
    cap = ExecutionConfig().max_transition
    ms = run.trace.replans["replan_ms"][1:]
    v.update({
        "f6_comp": num["component"] + 1, "f6_changed_pct": 100 * num["changed_fraction"],
        "f6_success": _outcome(run),
        "f6_dy_capped": Md("the cap `max_transition`" if num["d_y_s"] >= cap - 1e-9
                           else "below the cap `max_transition`"),
        "f6_over1": 100 * float(np.mean(ms > REPLAN_BUDGET_MS)), "f6_seed": run.seed,
        "f6_sensed_transitions": int((sensed.trace.replans["d_y"] > 0).sum()),
        "f6_default_transitions": int((default.trace.replans["d_y"] > 0).sum()),
        "f6_default_success": _outcome(default), "f6_sensed_success": _outcome(sensed),
        "f6_sensed_obs_mm": _max_observation_offset_mm(sensed),
        "f6_obs_mm": _max_observation_offset_mm(run)})
    return v


def demo_push_force(demos, last: float = 0.5) -> np.ndarray:
    """Per demonstration, the steady pushing force: the median force along z [N] over the last
    ``last`` seconds of its "push" stage (the sensed force; no disturbance in the
    demonstrations; the stage label serves this comparison only)."""
    out = []
    for d in demos:
        names = list(d.meta.get("stage_names", []))
        if d.stage is None or "push" not in names:
            raise ValueError("demo_push_force needs demonstrations with a 'push' stage label")
        m = d.stage == names.index("push")
        tp = d.t[m]
        out.append(float(np.median(d.wrench[m, 2][tp >= tp[-1] - last])))
    return np.asarray(out)


def deviation_metrics(t: np.ndarray, pose: np.ndarray, ref: np.ndarray,
                      window: tuple[float, float] | None, axis: str = "x",
                      settle: float = 0.2, floor: float = 1e-3) -> dict:
    """Deviation of the measured ``pose`` from the reference ``ref`` along ``axis`` around a
    disturbance ``window`` = (start, end) [s].

    Returns ``max_mm`` (largest ``|x - y*|`` from the window's start to 0.5 s after its end),
    ``t_max``, ``threshold_mm`` = max(``floor``, twice the largest deviation in the 0.4 s before
    the window), ``recovered_at`` (the first time after ``t_max`` from which the deviation stays
    below the threshold for ``settle`` s; NaN if never) and ``recovery_s`` (from the window's
    end; negative if back before the force ended)."""
    t = np.asarray(t, dtype=float)
    if axis not in AXES:
        raise ValueError(f"axis must be one of {tuple(AXES)}, got {axis!r}")
    nan = float("nan")
    if window is None:
        return {"max_mm": nan, "t_max": nan, "threshold_mm": nan, "recovered_at": nan,
                "recovery_s": nan}
    a, b = window
    if not (np.isfinite(a) and np.isfinite(b) and b >= a):
        raise ValueError(f"window must be (start, end) with end >= start, got {window!r}")
    i = AXES[axis]
    e = np.abs(np.asarray(pose)[:, i] - np.asarray(ref)[:, i])
    pre = (t >= a - 0.4) & (t < a)
    thr = max(floor, 2.0 * float(e[pre].max())) if pre.any() else floor
    win = (t >= a) & (t <= b + 0.5)
    if not win.any():
        return {"max_mm": nan, "t_max": nan, "threshold_mm": 1e3 * thr, "recovered_at": nan,
                "recovery_s": nan}
    j = int(np.flatnonzero(win)[np.argmax(e[win])])
    n_settle = max(1, int(round(settle / DT)))
    rec = nan
    below = e < thr
    for k in range(j, len(t) - n_settle + 1):
        if below[k:k + n_settle].all():
            rec = float(t[k])
            break
    return {"max_mm": 1e3 * float(e[j]), "t_max": float(t[j]), "threshold_mm": 1e3 * thr,
            "recovered_at": rec, "recovery_s": rec - b if np.isfinite(rec) else nan}


def force_metrics(run: AdaptationRun, window: tuple[float, float] | None = None,
                  reference: AdaptationRun | None = None, last: float = 0.5) -> dict:
    """Force on the part along z (:attr:`AdaptationRun.part_force`): ``steady_N``, the median
    over the last ``last`` s of the run (the steady push, after the click); inside the
    disturbance ``window``: ``window_mean_N``, the mean applied force ``applied_mean_N``
    (z) and, with the undisturbed ``reference`` run of the same scene and method,
    ``change_N`` = the mean of ``f - f_reference`` at the same times (``-applied``: the
    disturbance went straight into the part; 0: fully compensated)."""
    t = run.time
    fz = run.part_force[:, 2]
    nan = float("nan")
    out = {"steady_N": float(np.median(fz[t >= t[-1] - last])), "window_mean_N": nan,
           "applied_mean_N": nan, "change_N": nan}
    if window is None:
        return out
    a, b = window
    inside = (t >= a - 1e-9) & (t <= b + 1e-9)
    if not inside.any():
        return out
    out["window_mean_N"] = float(fz[inside].mean())
    out["applied_mean_N"] = float(run.sensed_applied[inside, 2].mean())
    if reference is not None:
        fr = np.interp(t[inside], reference.time, reference.part_force[:, 2])
        out["change_N"] = float((fz[inside] - fr).mean())
    return out


#: The runs of the book's Fig. 7 page: method -> conditions (:data:`FIG7_CONDITIONS`).
FIG7_PAGE: dict[str, tuple[str, ...]] = {
    "ours": ("none", "fig7", "force-z-down-push"),
    "pose": ("none", "fig7"),
}


def fig7_runs(plan: dict[str, Sequence[str]] | None = None, seed: int = FIG7_SEED,
              progress: Callable[[str], None] | None = None) -> dict:
    """Run the conditions of :data:`FIG7_CONDITIONS` named per method in ``plan`` (default
    :data:`FIG7_PAGE`) on ``make("insert_shaft", seed)``; returns
    ``{(method, condition): AdaptationRun}``."""
    plan = FIG7_PAGE if plan is None else plan
    bad = [c for cs in plan.values() for c in cs if c not in FIG7_CONDITIONS]
    if bad:
        raise ValueError(f"unknown condition(s) {bad}; known: {', '.join(FIG7_CONDITIONS)}")
    out = {}
    for m, conditions in plan.items():
        for c in conditions:
            out[(m, c)] = r = run_adaptation("insert_shaft", m, seed, FIG7_CONDITIONS[c])
            if progress is not None:
                progress(f"{m:5s} {c:18s} {'success' if r.success else r.reason} "
                         f"({r.wall_s:.1f} s)")
    return out


def _x_window(run: AdaptationRun):
    return run.windows.get("push-x") or run.windows.get("unsensed-push-x")


def _z_window(run: AdaptationRun):
    for n in ("force-z", "force-z-down", "force-z-push", "force-z-down-push"):
        if run.windows.get(n):
            return run.windows[n]
    return None


def fig7_table(runs: dict, demos) -> pd.DataFrame:
    """One row per run: the outcome; for an x push, the largest deviation of the tool from the
    reference along x, its recovery (:func:`deviation_metrics`) and how far the reference
    itself moved from the undisturbed run's (``none``); for a z force, its window, the mean
    applied force and the mean change of the force on the part against the undisturbed run
    (:func:`force_metrics`); the steady pushing force beside the demonstrations'
    (:func:`demo_push_force`, their mean); the number of transitions ``k_y``."""
    level = demo_push_force(demos)
    rows = []
    for (m, c), r in runs.items():
        s = r.trace.samples
        ref = runs.get((m, "none"))
        xw, zw = _x_window(r), _z_window(r)
        dev = deviation_metrics(r.time, s["pose"], s["ref_pose"], xw, "x")
        shift = float("nan")
        if xw is not None and ref is not None:
            w = (r.time >= xw[0]) & (r.time <= xw[1] + 0.5)
            yr = np.interp(r.time[w], ref.time, ref.trace.samples["ref_pose"][:, 0])
            shift = 1e3 * float(np.abs(s["ref_pose"][w, 0] - yr).max())
        f = force_metrics(r, zw, ref if ref is not r else None)
        rows.append({
            "method": m, "condition": c, "success": r.success, "reason": r.reason,
            "x push [s]": "" if xw is None else f"{xw[0]:.2f}-{xw[1]:.2f}",
            "max |x - y*| along x [mm]": dev["max_mm"], "recovery [s]": dev["recovery_s"],
            "y* moved [mm]": shift,
            "z force [s]": "" if zw is None else f"{zw[0]:.2f}-{zw[1]:.2f}",
            "applied z [N]": f["applied_mean_N"], "part force change [N]": f["change_N"],
            "steady push [N]": f["steady_N"], "demos [N]": float(level.mean()),
            "transitions": int((r.trace.replans["d_y"] > 0).sum()),
        })
    return pd.DataFrame(rows).set_index(["method", "condition"])


# ---------------------------------------------------------------------------------------------
# Drawing
# ---------------------------------------------------------------------------------------------
_C = {"init": "0.55", "ref": "tab:blue", "trans": "tab:green", "x": "k", "y": "tab:orange",
      "push": "#cdebc5", "force": "#cfe0f5", "gauss": "#9ecae1", "hidden": "#f3e3bd"}


def fig7_values(table, level: np.ndarray, seed: int = FIG7_SEED) -> dict:
    """Every value the Fig. 7 page glues into its text, from :func:`fig7_table` (``table``)
    and the demonstrations' steady pushing force (``level``, :func:`demo_push_force`): the
    deviation and recovery under the x push (ours and the pose baseline), the lift's effect on
    the part, the steady push against the demonstrations', the push down, the outcomes and the
    number of transitions. Numbers are plain values, outcomes :class:`lfd.paper.glue.Md`."""
    o, p = table.loc[("ours", "fig7")], table.loc[("pose", "fig7")]
    d = table.loc[("ours", "force-z-down-push")]
    ok = table["success"]
    return {
        "f7_seed": seed, "f7_xmax": o["max |x - y*| along x [mm]"], "f7_xrec": o["recovery [s]"],
        "f7_ymoved": o["y* moved [mm]"], "f7_pxmax": p["max |x - y*| along x [mm]"],
        "f7_pxrec": p["recovery [s]"], "f7_lift": o["applied z [N]"],
        "f7_lift_change": o["part force change [N]"],
        "f7_lift_share": 100 * -o["part force change [N]"] / o["applied z [N]"],
        "f7_steady": o["steady push [N]"], "f7_demo": level.mean(),
        "f7_demo_min": level.min(), "f7_demo_max": level.max(),
        "f7_steady_rel": 100 * (o["steady push [N]"] / level.mean() - 1),
        "f7_ours": Md("succeeds" if o["success"] else "fails"),
        "f7_pose": Md("succeeds" if p["success"] else f"fails ({p['reason']})"),
        "f7_pose_steady": p["steady push [N]"],
        "f7_down_change": d["part force change [N]"], "f7_down_steady": d["steady push [N]"],
        "f7_down": Md("succeeds" if d["success"] else "fails"),
        "f7_none_steady": table.loc[("ours", "none"), "steady push [N]"],
        "f7_transitions": int(table.loc["ours", "transitions"].sum()),
        "f7_ours_ok": int(ok.loc["ours"].sum()), "f7_ours_n": int(len(ok.loc["ours"])),
        "f7_pose_ok": int(ok.loc["pose"].sum()), "f7_pose_n": int(len(ok.loc["pose"])),
    }


def _shade(ax, run: AdaptationRun):
    xw, zw = _x_window(run), _z_window(run)
    if xw:
        hidden = "unsensed-push-x" in run.windows
        ax.axvspan(*xw, color=_C["hidden" if hidden else "push"], zorder=0, lw=0)
    if zw:
        ax.axvspan(*zw, color=_C["force"], zorder=0, lw=0)


def draw_fig6_scheme(run: AdaptationRun, snap: ReplanSnapshot | None = None,
                     before: float = 0.8, after: float = 1.4, axes=None):
    """Fig. 6 from a real re-plan: per axis (x, z; mm), around the instant ``t`` of ``snap``:
    the initial plan (dashed), the measured pose up to ``t``, the past virtual attractor
    observations ``y_l`` (eq. 5), ``x_t`` and ``y_t``, the Gaussians of the re-planned sequence
    (mean +- 2 sigma over each segment's steps), the transition ``k_y`` (green: its ramp of
    means and the reference over its ``d_y`` steps) and the LQT reference ``y*`` after it
    (blue), and, thin, what was executed afterwards. Returns the figure."""
    tr = run.trace
    snap = _first_snapshot(run) if snap is None else snap
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(9.5, 6.4), sharex=True)
    else:
        fig = axes[0].figure
    s = tr.samples
    t = s["time"]
    ts = snap.time
    lo, hi = ts - before, ts + after
    tp = snap.times
    ti = DT * np.arange(len(tr.initial_pose))
    past = (t <= ts + 1e-9) & (t >= lo)
    fut = (t > ts) & (t <= hi)
    for ax, (name, i) in zip(axes, (("x", 0), ("z", 2)), strict=True):
        _shade(ax, run)
        m = (ti >= lo) & (ti <= hi)
        ax.plot(ti[m], 1e3 * tr.initial_pose[m, i], ls="--", color=_C["init"], lw=1.3,
                label="initial plan $Y^\\star$ (t = 0)")
        # the Gaussians of the re-planned sequence (after the transition)
        for k, a, b in _segments(snap.sequence[snap.d_y:]):
            a += snap.d_y
            b += snap.d_y
            if tp[a] > hi:
                break
            mu = 1e3 * snap.means[a, i]
            sd = 1e3 * np.sqrt(snap.covs[a, i, i])
            ax.add_patch(Rectangle((tp[a], mu - 2 * sd), min(tp[b], hi) - tp[a] + DT, 4 * sd,
                                   color=_C["gauss"], alpha=0.45, lw=0, zorder=1))
            ax.text(tp[a] + 0.5 * (min(tp[b], hi) - tp[a]), mu + 2 * sd, str(k + 1),
                    ha="center", va="bottom", fontsize=7, color="tab:blue")
        if snap.d_y:
            dy = slice(0, snap.d_y)
            sd = 1e3 * np.sqrt(snap.covs[0, i, i])
            ax.fill_between(tp[dy], 1e3 * snap.means[dy, i] - 2 * sd,
                            1e3 * snap.means[dy, i] + 2 * sd, color=_C["trans"], alpha=0.25,
                            lw=0, label=f"transition $k_y$ (eq. 9): $d_y$ = {snap.d_y} steps")
        ax.plot(t[past], 1e3 * s["pose"][past, i], color=_C["x"], lw=1.6,
                label="measured pose $x_\\ell$, $\\ell \\leq t$")
        ax.plot(t[past], 1e3 * s["observation"][past, i], ".", ms=3, color=_C["y"],
                label="virtual attractor observations $y_\\ell$ (eq. 5)")
        ax.plot(t[fut], 1e3 * s["pose"][fut, i], color=_C["x"], lw=0.6, alpha=0.6,
                label="measured pose afterwards")
        ax.plot(t[fut], 1e3 * s["ref_pose"][fut, i], color=_C["ref"], lw=0.8, ls="-.",
                label="reference executed afterwards (later re-plans)")
        mp = tp <= hi
        tm = mp & (np.arange(len(tp)) < snap.d_y + 1)
        ax.plot(tp[tm], 1e3 * snap.pose[tm, i], color=_C["trans"], lw=2.4)
        rest = mp & (np.arange(len(tp)) >= snap.d_y)
        ax.plot(tp[rest], 1e3 * snap.pose[rest, i], color=_C["ref"], lw=2.0,
                label="re-planned reference $y^\\star$ (LQT)")
        ax.plot([ts], [1e3 * snap.x[i]], "o", color=_C["x"], ms=7, label="$x_t$", zorder=5)
        ax.plot([ts], [1e3 * snap.y[i]], "*", color=_C["y"], ms=13, mec="k", mew=0.6,
                label="$y_t$", zorder=5)
        ax.axvline(ts, color="0.3", lw=0.8, ls=":")
        ax.set_ylabel(f"{name} [mm]")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"re-plan at t = {ts:.2f} s (insert_shaft, seed {run.seed}): "
                      f"push above the sensor in the sand-coloured band", fontsize=10)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(lo, hi)
    h, lab = axes[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=3, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.01))
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return fig


def draw_fig6_timeline(run: AdaptationRun, snap: ReplanSnapshot | None = None, axes=None):
    """Fig. 6's second panel: (top) the component sequence over the whole skill: the initial
    synthesis, the Viterbi's ``s*_1..s*_T`` at the re-plan ``snap`` with ``k_y`` in green, and
    the executed ``s*_t`` (``k_y``'s steps carry ``s*_t``'s index); (bottom) the wall time of
    every re-plan with its median and 90th percentile, transitions marked. Returns the
    figure."""
    tr = run.trace
    snap = _first_snapshot(run) if snap is None else snap
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(9.5, 5.6), sharex=True,
                                 gridspec_kw={"height_ratios": [1.6, 1]})
    else:
        fig = axes[0].figure
    ax = axes[0]
    _shade(ax, run)
    ti = DT * np.arange(len(tr.initial_sequence))
    ax.step(ti, tr.initial_sequence + 1, where="post", color=_C["init"], ls="--", lw=1.3,
            label="initial synthesis $s^\\star$ (t = 0)")
    full = snap.full_sequence
    tf = DT * np.arange(1, len(full) + 1)
    ax.step(tf, full + 1, where="post", color=_C["ref"], lw=1.4, alpha=0.8,
            label=f"Viterbi $s^\\star_1..s^\\star_T$ at t = {snap.time:.2f} s")
    if snap.d_y:
        ty = snap.times[:snap.d_y]
        k = snap.sequence[0] + 1
        ax.fill_between(ty, k - 0.45, k + 0.45, color=_C["trans"], alpha=0.8, lw=0,
                        label=f"$k_y$ prepended at t ({snap.d_y} steps)")
    ax.step(tr.samples["time"], tr.samples["component"] + 1, where="post", color="k", lw=1.0,
            label="executed $s^\\star_t$")
    ax.axvline(snap.time, color="0.3", lw=0.8, ls=":")
    ax.set_ylabel("component")
    ax.set_ylim(0.5, run.skill_model.n_components + 0.5)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[1]
    r = tr.replans
    rt, ms, dy = r["replan_time"][1:], r["replan_ms"][1:], r["d_y"][1:]
    st = tr.replan_stats()
    reused = r["gains_reused"][1:].astype(bool)
    ax.plot(rt[reused], ms[reused], ".", ms=2.5, color="0.4", label="Riccati gains reused")
    ax.plot(rt[~reused], ms[~reused], ".", ms=4, color="tab:purple",
            label="new Riccati pass")
    if (dy > 0).any():
        ax.plot(rt[dy > 0], ms[dy > 0], "o", mfc="none", color=_C["trans"], ms=6,
                label="with transition $k_y$")
    ax.axhline(st["median_ms"], color="tab:red", lw=1, label=f"median {st['median_ms']:.2f} ms")
    ax.axhline(st["p90_ms"], color="tab:red", lw=1, ls="--",
               label=f"90th percentile {st['p90_ms']:.2f} ms")
    ax.set_yscale("log")
    ax.set_ylabel("re-plan wall time [ms]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right", ncol=2)
    fig.tight_layout()
    return fig


def draw_fig7(run: AdaptationRun, demo_level: np.ndarray, baseline: AdaptationRun | None = None,
              axes=None):
    """Fig. 7 for one run (and, thin, a ``baseline`` run of the same scene): over time, the
    measured x and z with the re-planned reference ``y*`` and the initial plan, the commanded
    stiffness ``K_xx``, ``K_zz``, and the force on the part along z with the demonstrations'
    pushing force (band: min-max of the per-demonstration medians). Green band: the x push;
    blue band: the z force. Returns the figure."""
    if axes is None:
        fig, axes = plt.subplots(4, 1, figsize=(9.5, 9.0), sharex=True)
    else:
        fig = axes[0].figure
    s = run.trace.samples
    t = s["time"]
    ti = DT * np.arange(len(run.trace.initial_pose))
    for ax, (name, i) in zip(axes[:2], (("x", 0), ("z", 2)), strict=True):
        _shade(ax, run)
        ax.plot(ti, 1e3 * run.trace.initial_pose[:, i], ls="--", color=_C["init"], lw=1.2,
                label="initial plan $Y^\\star$")
        ax.plot(t, 1e3 * s["ref_pose"][:, i], color=_C["ref"], lw=1.6,
                label="re-planned reference $y^\\star$")
        ax.plot(t, 1e3 * s["pose"][:, i], color="k", lw=1.0, label=f"measured ({run.method})")
        if baseline is not None:
            bs = baseline.trace.samples
            ax.plot(bs["time"], 1e3 * bs["pose"][:, i], color="tab:red", lw=0.8, alpha=0.8,
                    label=f"measured ({baseline.method})")
        ax.set_ylabel(f"{name} [mm]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best", ncol=2)
    ax = axes[2]
    _shade(ax, run)
    K = s["stiffness"]
    ax.plot(t, K[:, 0, 0], color="tab:purple", label="$K_{xx}$")
    ax.plot(t, K[:, 2, 2], color="tab:brown", label="$K_{zz}$")
    if baseline is not None:
        bK = baseline.trace.samples["stiffness"]
        ax.plot(baseline.time, bK[:, 2, 2], color="tab:red", lw=0.8, ls=":",
                label=f"$K_{{zz}}$ ({baseline.method})")
    ax.set_ylabel("stiffness [N/m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[3]
    _shade(ax, run)
    lv = np.asarray(demo_level, dtype=float)
    ax.axhspan(lv.min(), lv.max(), color="0.85", zorder=0.5, lw=0)
    ax.axhline(lv.mean(), color="0.4", lw=1, ls="--",
               label=f"demonstrations' pushing force ({lv.mean():.0f} N)")
    ax.plot(t, s["wrench"][:, 2], color="0.5", lw=0.8, label="wrist sensor $f_z$")
    ax.plot(t, run.part_force[:, 2], color="k", lw=1.3, label="force on the part")
    ax.plot(t, run.applied[:, 2], color="tab:blue", lw=1.0, label="applied disturbance $z$")
    if baseline is not None:
        ax.plot(baseline.time, baseline.part_force[:, 2], color="tab:red", lw=0.8,
                label=f"force on the part ({baseline.method})")
    ax.set_ylabel("force z [N]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    outcome = "success" if run.success else run.reason
    title = f"insert_shaft, seed {run.seed}, {run.method}: {outcome}"
    if baseline is not None:
        title += f"; {baseline.method}: {'success' if baseline.success else baseline.reason}"
    axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def draw_fig7_forces(runs: dict, demo_level: np.ndarray,
                     conditions: Sequence[str] = ("fig7", "force-z-down-push", "force-z",
                                                  "force-z-push", "force-z-down"),
                     methods: Sequence[str] = ("ours", "pose"), axes=None):
    """The force on the part along z for each z disturbance (one panel each) and method,
    beside the undisturbed run (``none``, dotted) and the demonstrations' pushing force.
    Returns the figure."""
    conditions = [c for c in conditions if any((m, c) in runs for m in methods)]
    if not conditions:
        raise ValueError("no run of the requested conditions")
    if axes is None:
        fig, axes = plt.subplots(1, len(conditions), figsize=(3.2 * len(conditions), 3.4),
                                 sharey=True, squeeze=False)
        axes = axes[0]
    else:
        fig = axes[0].figure
    colors = {"ours": "k", "pose": "tab:red"}
    lv = np.asarray(demo_level, dtype=float)
    for ax, c in zip(axes, conditions, strict=True):
        ax.axhspan(lv.min(), lv.max(), color="0.85", zorder=0, lw=0)
        ax.axhline(lv.mean(), color="0.4", lw=1, ls="--")
        for m in methods:
            r = runs.get((m, c))
            if r is None:
                continue
            zw = _z_window(r)
            if zw:
                ax.axvspan(*zw, color=_C["force"], alpha=0.6 if m == "ours" else 0.3, lw=0)
            ok = "ok" if r.success else r.reason
            ax.plot(r.time, r.part_force[:, 2], color=colors.get(m, None), lw=1.1,
                    label=f"{m} ({ok})")
            base = runs.get((m, "none"))
            if base is not None:
                ax.plot(base.time, base.part_force[:, 2], color=colors.get(m, None), lw=0.7,
                        ls=":")
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[0].set_ylabel("force on the part z [N]")
    fig.tight_layout()
    return fig
