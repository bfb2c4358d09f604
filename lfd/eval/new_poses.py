"""New part poses: success against part displacement and rotation (beyond the paper).

The paper did not move the work pieces between demonstration and execution (Sec. VI-C: "due
to the lack of reliable and accurate perception module, the poses of the work pieces are *not*
changed in this experiment, which remains part of our future work"). Its skills are
task-parameterised, so they should follow a part that moved, as long as the robot can reach it.
This module measures how far that holds in the simulated workcell.

Which part moves
----------------
The fixture the skill acts on (:data:`lfd.sim.tasks.common.MOVABLE_FIXTURES`), with everything
built on it: insert_shaft the casing (the hole, its click plunger and the mounted gear),
press_pcb the motor base (pins and PCB), slide_peg the casing (gear, inserted shaft, teeth and
washer), mount_gear the casing (tunnel and seat latch). The part in the hand stays in the hand,
and the robot starts where it starts without the offset: the trial of seed ``S`` is drawn as
usual (fixture jitter, friction, breakaways, sensor noise, start pose), then the fixture alone
is moved by :class:`Offset` (``lfd.sim.tasks.make(skill, S, part_offset=(dx, dy, yaw))``).

Offsets
-------
Two axes from the trial's pose: a *shift* of ``shift_m`` along the table direction
``direction_deg`` (angle from the world x axis, the robot's forward direction; default
:data:`DIRECTION_DEG`), and a *yaw* of ``yaw_deg`` about the fixture's own vertical axis (the
motor axis). The training randomisation is +-4 mm and +-3 deg (``JITTER_FIXTURE_*`` of
:mod:`lfd.sim.tasks.params`); the default levels (:data:`SHIFTS_M`, :data:`YAWS_DEG`) go to
30 cm and 90 deg.

Named failures of the scene (no method is run)
----------------------------------------------
:func:`feasibility` checks, in this order, ``off_table`` (a corner of the fixture's footprint
beyond the table top), ``collides_with_robot`` (the footprint within
:data:`BASE_KEEPOUT_RADIUS` of the robot's base axis, or any contact between the robot with its
held part and the fixture in the start configuration) and ``out_of_reach`` (a target of the
oracle's plan, :func:`lfd.sim.oracle.plan`, the poses the skill must reach at the true part
pose, has no joint configuration within the joint limits reached by damped least squares from
the start configuration, ``Task._ik``). Such a trial is recorded as a failure with that reason
for every method; the sweep never crashes on a pose.

Sweep
-----
:func:`run_new_poses` runs ``trials`` seeded trials per (skill, method, offset): trial ``i``
uses ``lfd.eval.trials.trial_seed(seed, i)``, the same scene for every method AND every offset (so
the levels differ by the offset only), one job per (skill, offset, trial, method) through the
sweep runner :func:`lfd.eval.sweeps.run_cells`. It writes, with the conventions of
:mod:`lfd.eval.sweeps`,
``<dir>/new_poses.csv`` (one row per trial: ``skill, method, shift_m, yaw_deg, dx, dy, trial,
seed, success, reason, metrics, applicable, error, wall_s``) and ``<dir>/new_poses.json``
(``summary`` with Wilson 95 % intervals, seeds, levels, direction, ``provenance``
(:func:`lfd.provenance.stamp`), the rerun ``command``, ``wall_s``, backend, errors, and the
explanation's inputs: :func:`frame_weights` and :func:`demo_frame_spread` per skill). CLI (a
reported sweep on a base seed drawn afresh; ``--tuning`` instead of ``--seed-drawn`` for a
tuning seed)::

    lfd sweep new-poses --trials 5 --seed S --seed-drawn YYYY-MM-DD --jobs 2
"""

from __future__ import annotations

import json
import math
import shlex
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lfd.eval.baselines import load_skill_demos, task_frame_name
from lfd.eval.methods import applies, get_method, learned_skill
from lfd.eval.sweeps import (
    DEFAULT_DIR,
    metrics_json,
    parse_bool,
    parse_float,
    parse_metrics,
    read_csv_rows,
    run_cells,
    seed_args,
)
from lfd.eval.sweeps import summarize as summarize_cells
from lfd.eval.trials import trial_seed
from lfd.manifolds import pose_inv, pose_mul, quat_conj, quat_log, quat_mul, quat_to_matrix, yaw_of
from lfd.paths import data_dir
from lfd.sim import oracle
from lfd.sim.render import still
from lfd.sim.tasks import TASKS, make
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import MOVABLE_FIXTURES, subtree_mask

__all__ = [
    "NAME",
    "SKILLS",
    "METHODS",
    "SHIFTS_M",
    "YAWS_DEG",
    "DIRECTION_DEG",
    "BASE_KEEPOUT_RADIUS",
    "INFEASIBLE_REASONS",
    "Offset",
    "offset_levels",
    "make_displaced",
    "feasibility",
    "run_trial",
    "sweep_trial",
    "run_new_poses",
    "summarize",
    "SUMMARY_COLUMNS",
    "TRIAL_COLUMNS",
    "results_dir",
    "load_new_poses",
    "reach_map",
    "demo_frame_spread",
    "frame_weights",
    "sweep_frame_weights",
    "render_scene",
]

#: File stem of the sweep: ``data/results/new_poses.csv|json``.
NAME = "new_poses"
#: Skills of the sweep (those with a movable fixture: the four forceful skills of Table II).
SKILLS: tuple[str, ...] = ("insert_shaft", "press_pcb", "slide_peg", "mount_gear")
#: Methods of the sweep (``manual`` applies to insert_shaft and slide_peg only: N/A elsewhere).
METHODS: tuple[str, ...] = ("ours", "pose", "replay", "manual")
#: Default shift levels [m] (training randomisation: +-4 mm); denser below 10 cm, where a
#: task-parameterised skill is expected to start to miss.
SHIFTS_M: tuple[float, ...] = (0.0, 0.02, 0.05, 0.10, 0.20, 0.30)
#: Default yaw levels [deg] (training randomisation: +-3 deg).
YAWS_DEG: tuple[float, ...] = (0.0, 5.0, 15.0, 30.0, 60.0, 90.0)
#: Default shift direction [deg from world x]: to the robot's left, along the table's front,
#: where 30 cm stays inside the Panda's reach (straight ahead, +x, it leaves the reach).
DIRECTION_DEG = 90.0
#: Keep-out radius [m] around the robot's base axis: ``panda_link0`` (about 0.11 m) and the
#: shoulder's sweep above it.
BASE_KEEPOUT_RADIUS = 0.15
#: Reasons :func:`feasibility` gives, in the order it checks them.
INFEASIBLE_REASONS: tuple[str, ...] = ("off_table", "collides_with_robot", "out_of_reach")

#: Position [m] and rotation [rad] error within which an IK solution reaches a target.
REACH_TOL = (1e-4, 1e-3)


# ------------------------------------------------------------------------------------------
# Offsets
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Offset:
    """A part pose beyond the randomisation: a shift of ``shift_m`` [m] along the table
    direction ``direction_deg`` [deg from world x] and a rotation of ``yaw_deg`` [deg] about the
    fixture's vertical axis."""

    shift_m: float = 0.0
    yaw_deg: float = 0.0
    direction_deg: float = DIRECTION_DEG

    def __post_init__(self):
        for k in ("shift_m", "yaw_deg", "direction_deg"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"Offset.{k} must be a number, not {v!r}")
            if not math.isfinite(float(v)):
                raise ValueError(f"Offset.{k} must be finite, got {v}")
            object.__setattr__(self, k, float(v))
        if self.shift_m < 0:
            raise ValueError(f"Offset.shift_m must be >= 0 (use direction_deg for the sense), "
                             f"got {self.shift_m}")

    @property
    def dx(self) -> float:
        return self.shift_m * math.cos(math.radians(self.direction_deg))

    @property
    def dy(self) -> float:
        return self.shift_m * math.sin(math.radians(self.direction_deg))

    @property
    def yaw(self) -> float:
        """Rotation [rad]."""
        return math.radians(self.yaw_deg)

    @property
    def part_offset(self) -> tuple[float, float, float]:
        """``(dx, dy, yaw)`` for ``lfd.sim.tasks.make(..., part_offset=)``."""
        return (self.dx, self.dy, self.yaw)

    @property
    def is_zero(self) -> bool:
        return self.shift_m == 0.0 and self.yaw_deg == 0.0

    def label(self) -> str:
        return f"shift {100 * self.shift_m:g} cm, yaw {self.yaw_deg:g} deg"


def offset_levels(shifts_m: Sequence[float] = SHIFTS_M, yaws_deg: Sequence[float] = YAWS_DEG,
                  direction_deg: float = DIRECTION_DEG) -> list[Offset]:
    """The offsets of a sweep: every shift at yaw 0 and every yaw at shift 0 (the zero offset
    once, first), in the given order. Raises ValueError on an empty or repeated level list."""
    shifts, yaws = [float(s) for s in shifts_m], [float(y) for y in yaws_deg]
    if not shifts or not yaws:
        raise ValueError("offset_levels: need at least one shift and one yaw level (0 counts)")
    for name, lv in (("shift", shifts), ("yaw", yaws)):
        if len(set(lv)) != len(lv):
            raise ValueError(f"offset_levels: repeated {name} levels {lv}")
    out = [Offset(0.0, 0.0, direction_deg)]
    out += [Offset(s, 0.0, direction_deg) for s in shifts if s != 0.0]
    out += [Offset(0.0, y, direction_deg) for y in yaws if y != 0.0]
    return out


def make_displaced(skill: str, seed: int, offset: Offset):
    """The trial ``seed`` of ``skill`` with its fixture moved by ``offset`` (zero offset: the
    scene of ``lfd.sim.tasks.make(skill, seed)`` exactly)."""

    if not isinstance(offset, Offset):
        raise TypeError(f"offset must be an Offset, not {type(offset).__name__}")
    if skill not in SKILLS:
        raise ValueError(f"no movable fixture for skill {skill!r}; skills: {', '.join(SKILLS)}")
    return make(skill, seed, part_offset=None if offset.is_zero else offset.part_offset)


# ------------------------------------------------------------------------------------------
# Feasibility of a displaced scene
# ------------------------------------------------------------------------------------------
def _footprint(task) -> np.ndarray:
    """World xy of the fixture footprint's four corners (motor base size, fixture yaw)."""

    F = task.fixture_pose
    R = quat_to_matrix(F[3:])[:2, :2]
    hx, hy = 0.5 * P.MOTOR_BASE_SIZE[0], 0.5 * P.MOTOR_BASE_SIZE[1]
    corners = np.array([[hx, hy], [hx, -hy], [-hx, -hy], [-hx, hy]])
    return F[:2] + corners @ R.T


def _dist_point_polygon(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from point ``p`` to the convex polygon ``poly`` (0 inside)."""
    inside = True
    best = math.inf
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ab, ap = b - a, p - a
        if ab[0] * ap[1] - ab[1] * ap[0] < 0:
            inside = False
        s = float(np.clip(ap @ ab / (ab @ ab), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(ap - s * ab)))
    return 0.0 if inside else best


def _start_contacts(task) -> list[tuple[str, str]]:
    """Contacts between the robot (with the held part) and the fixture in the start state."""


    m, d = task.model, task.data
    mujoco.mj_forward(m, d)
    robot = task.robot_body_mask()
    fixture = subtree_mask(m, m.body(MOVABLE_FIXTURES[task.name]).id)  # with its sliders
    out = []
    for i in range(d.ncon):
        b1, b2 = m.geom_bodyid[d.contact.geom[i]]
        if (robot[b1] and fixture[b2]) or (robot[b2] and fixture[b1]):
            out.append((m.geom(d.contact.geom[i][0]).name, m.geom(d.contact.geom[i][1]).name))
    return out


def feasibility(task) -> tuple[bool, str, dict]:
    """``(feasible, reason, metrics)`` of a (displaced) scene; reason ``"feasible"`` or one of
    :data:`INFEASIBLE_REASONS` (see the module docstring). Leaves the world in its start
    state (the IK runs on the controller's kinematic model, not on the simulation)."""

    m = task.model
    table = m.geom("table").id
    tpos, tsize = m.geom_pos[table], m.geom_size[table]
    corners = _footprint(task)
    over = np.maximum(np.abs(corners - tpos[:2]) - tsize[:2], 0.0).max()
    metrics: dict = {"fixture_xy": [round(float(v), 4) for v in task.fixture_pose[:2]]}
    if over > 0:
        metrics["beyond_table_mm"] = round(1e3 * float(over), 1)
        return False, "off_table", metrics
    base = task.body_pose("panda_link0")[:2]
    clearance = _dist_point_polygon(base, corners)
    metrics["base_clearance_mm"] = round(1e3 * clearance, 1)
    if clearance < BASE_KEEPOUT_RADIUS:
        return False, "collides_with_robot", metrics
    contacts = _start_contacts(task)
    if contacts:
        metrics["start_contacts"] = [f"{a}/{b}" for a, b in contacts[:5]]
        return False, "collides_with_robot", metrics
    kin = task.world.kinematics
    worst = 0.0
    margin = math.inf
    for seg in oracle.plan(task):
        try:
            q = task._ik(seg.pose, task.q0)
        except RuntimeError:
            metrics["unreachable_stage"] = seg.label
            return False, "out_of_reach", metrics
        cur = kin.frame_pose(q)
        ep = float(np.linalg.norm(seg.pose[:3] - cur[:3]))
        er = float(np.linalg.norm(quat_log(quat_mul(seg.pose[3:], quat_conj(cur[3:])))))
        if ep > REACH_TOL[0] or er > REACH_TOL[1]:
            metrics["unreachable_stage"] = seg.label
            return False, "out_of_reach", metrics
        worst = max(worst, ep)
        margin = min(margin, float(np.min(np.minimum(q - kin.q_lower, kin.q_upper - q))))
    metrics["joint_limit_margin_rad"] = round(margin, 4)
    return True, "feasible", metrics


# ------------------------------------------------------------------------------------------
# Trials and the sweep
# ------------------------------------------------------------------------------------------
def run_trial(skill: str, method: str, seed: int, offset: Offset) -> dict:
    """One trial of ``method`` on the displaced scene: build, check feasibility, run for
    ``task.T``, settle, check. Returns a record like :func:`lfd.eval.trials.run_trial` (``success,
    reason, metrics, info, method_out, build_s, run_s, applicable``) plus ``offset``; an
    infeasible scene gives its named reason without running the method."""
    fn = get_method(method)
    base = {"skill": skill, "method": method, "seed": int(seed), "offset": offset}
    if not applies(method, skill):
        return {**base, "success": False, "applicable": False, "reason": "n/a", "metrics": {},
                "info": {}, "method_out": {}, "build_s": 0.0, "run_s": 0.0}
    t0 = time.perf_counter()
    task = make_displaced(skill, seed, offset)
    ok, why, fmetrics = feasibility(task)
    t1 = time.perf_counter()
    if not ok:
        return {**base, "success": False, "applicable": True, "reason": why,
                "metrics": {"feasibility": fmetrics}, "info": dict(task.info), "method_out": {},
                "build_s": t1 - t0, "run_s": 0.0}
    out = fn(task, seed) or {}
    task.run()
    ok, reason, metrics = task.check()
    t2 = time.perf_counter()
    return {**base, "success": bool(ok), "applicable": True, "reason": reason,
            "metrics": {**metrics, "feasibility": fmetrics}, "info": dict(task.info),
            "method_out": out, "build_s": t1 - t0, "run_s": t2 - t1}


#: Columns of the per-trial CSV, in order.
TRIAL_COLUMNS = ["skill", "method", "shift_m", "yaw_deg", "dx", "dy", "trial", "seed",
                 "success", "reason", "metrics", "applicable", "error", "wall_s"]


def sweep_trial(spec: dict) -> dict:
    """One CSV row from a job spec (``skill, method, trial, seed, shift_m, yaw_deg,
    direction_deg``)."""

    off = Offset(spec["shift_m"], spec["yaw_deg"], spec["direction_deg"])
    r = run_trial(spec["skill"], spec["method"], spec["seed"], off)
    return {"skill": spec["skill"], "method": spec["method"], "shift_m": off.shift_m,
            "yaw_deg": off.yaw_deg, "dx": round(off.dx, 6), "dy": round(off.dy, 6),
            "trial": spec["trial"], "seed": spec["seed"], "success": bool(r["success"]),
            "reason": r["reason"],
            "metrics": metrics_json(r["metrics"]),
            "applicable": bool(r["applicable"]), "error": "",
            "wall_s": round(r["build_s"] + r["run_s"], 4)}


def summarize(rows: Iterable[Mapping], confidence: float = 0.95) -> list[dict]:
    """Successes/trials per (skill, method, shift_m, yaw_deg) with Wilson intervals
    (:func:`lfd.eval.sweeps.summarize` per offset); columns ``skill, method, shift_m, yaw_deg,
    trials, successes, rate, ci_low, ci_high, failures, errors`` (:data:`SUMMARY_COLUMNS`),
    ordered by skill and method (first appearance), then shift and yaw."""
    rows = list(rows)
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((r["shift_m"], r["yaw_deg"]), []).append(r)
    if not groups:
        raise ValueError("summarize: no trials")
    out = []
    for (shift, yaw), g in groups.items():
        for c in summarize_cells(g, confidence):
            out.append({"skill": c["skill"], "method": c["method"], "shift_m": float(shift),
                        "yaw_deg": float(yaw), **{k: v for k, v in c.items()
                                                  if k not in ("skill", "method")}})
    rank = {c: {k: i for i, k in enumerate(dict.fromkeys(r[c] for r in rows))}
            for c in ("skill", "method")}
    return sorted(out, key=lambda r: (rank["skill"][r["skill"]], rank["method"][r["method"]],
                                      r["shift_m"], r["yaw_deg"]))


#: Columns of :func:`summarize`, in order.
SUMMARY_COLUMNS = ["skill", "method", "shift_m", "yaw_deg", "trials", "successes", "rate",
                   "ci_low", "ci_high", "failures", "errors"]


def _command(trials, seed, skills, methods, shifts, yaws, direction, out_dir, name,
             seed_drawn=None) -> str:
    args = ["lfd", "sweep", "new-poses", "--trials", str(trials), *seed_args(seed, seed_drawn),
            "--skills", ",".join(skills), "--methods", ",".join(methods),
            "--shifts-cm", ",".join(f"{100 * s:g}" for s in shifts),
            "--yaws-deg", ",".join(f"{y:g}" for y in yaws), "--direction-deg", f"{direction:g}"]
    if name != NAME:
        args += ["--name", name]

    if Path(out_dir) != DEFAULT_DIR:
        args += ["--dir", str(out_dir)]
    return shlex.join(args)


def run_new_poses(trials: int = 5, seed: int = 0, *, skills: Sequence[str] = SKILLS,
                  methods: Sequence[str] = METHODS, shifts_m: Sequence[float] = SHIFTS_M,
                  yaws_deg: Sequence[float] = YAWS_DEG, direction_deg: float = DIRECTION_DEG,
                  n_jobs: int = -1, scheduler=None, progress: bool = True,
                  out_dir: str | Path | None = None, name: str = NAME,
                  on_error: str = "raise", journal: bool = False, resume: bool = False,
                  seed_drawn: str | None = None):
    """Run the sweep and write ``<out_dir>/<name>.csv|json`` (see the module docstring) with
    the sweep runner :func:`lfd.eval.sweeps.run_cells`.

    ``out_dir`` defaults to :data:`lfd.eval.sweeps.DEFAULT_DIR` (``data/results``). A trial that
    raises becomes a row with reason ``error`` (files written in any case); then
    ``on_error="raise"`` raises :class:`lfd.eval.parallel.TrialsFailed`, ``"keep"`` returns.
    ``journal``, ``resume``, ``seed_drawn``: as for :func:`lfd.eval.sweeps.run_cells`. Returns
    ``(summary rows, trial rows)``.
    """
    if on_error not in ("raise", "keep"):
        raise ValueError(f"on_error must be 'raise' or 'keep', not {on_error!r}")
    if int(trials) < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    skills, methods = list(skills), list(methods)
    for s in skills:
        if s not in SKILLS:
            raise ValueError(f"skill {s!r} has no movable fixture; skills: {', '.join(SKILLS)}")
    for m in methods:
        get_method(m)
    offsets = offset_levels(shifts_m, yaws_deg, direction_deg)
    out_dir = DEFAULT_DIR if out_dir is None else Path(out_dir)
    specs = [{"skill": s, "method": m, "trial": i, "seed": trial_seed(seed, i),
              "shift_m": o.shift_m, "yaw_deg": o.yaw_deg, "direction_deg": o.direction_deg}
             for s in skills for o in offsets for i in range(int(trials)) for m in methods]
    import lfd.eval.new_poses as this  # deferred: picklable by reference even when run as __main__

    def offset_fields(spec: dict) -> dict:
        o = Offset(spec["shift_m"], spec["yaw_deg"], spec["direction_deg"])
        return {"dx": round(o.dx, 6), "dy": round(o.dy, 6)}

    def timings(rows: list[dict]) -> dict:
        ran = [r["wall_s"] for r in rows if r["applicable"] and r["error"] == ""]
        return {"trial_wall_s_mean": round(float(np.mean(ran)), 3) if ran else None}

    def explanation(rows: list[dict]) -> dict:
        if not {"ours", "pose"} & set(methods):
            return {}
        # why the learned skills follow a moved part or not (learned once more here, so that
        # the book page need not learn them)
        return {"frame_weights": {sk: frame_weights(sk, "ours") for sk in skills},
                "demo_frame_spread": {sk: demo_frame_spread(sk) for sk in skills}}

    res = run_cells(
        name, this.sweep_trial, specs, columns=TRIAL_COLUMNS,
        params={"seed": int(seed), "trial_seeds": [trial_seed(seed, i) for i in range(int(trials))],
                "skills": skills, "methods": methods, "trials": int(trials),
                "shifts_m": [float(s) for s in shifts_m], "yaws_deg": [float(y) for y in yaws_deg],
                "direction_deg": float(direction_deg)},
        command=_command(trials, seed, skills, methods, shifts_m, yaws_deg, direction_deg,
                         out_dir, name, seed_drawn),
        results_dir=out_dir, n_jobs=n_jobs, scheduler=scheduler, progress=progress,
        on_error=on_error, error_fields=offset_fields, summarize_rows=summarize,
        timings=timings, extra=explanation, journal=journal, resume=resume,
        seed_drawn=seed_drawn)
    return res.summary, res.rows


# ------------------------------------------------------------------------------------------
# Reading the sweep back, and a picture of a displaced scene
# ------------------------------------------------------------------------------------------
def results_dir() -> Path:
    """Where the sweep is read from: ``$LFD_RESULTS_DIR`` if set, else ``data/results`` of the
    working directory if it exists, else ``data/results`` of the repository holding ``lfd``."""
    return data_dir("results", "LFD_RESULTS_DIR")


#: Parsers of the typed columns of the sweep's CSV (:func:`load_new_poses`).
TRIAL_TYPES = {"shift_m": parse_float, "yaw_deg": parse_float, "dx": parse_float,
               "dy": parse_float, "trial": int, "seed": int, "success": parse_bool,
               "applicable": parse_bool, "metrics": parse_metrics, "wall_s": parse_float}


def load_new_poses(out_dir: str | Path | None = None, name: str = NAME
                   ) -> tuple[list[dict], dict]:
    """``(trial rows, record)`` of a sweep written by :func:`run_new_poses` (metrics parsed
    from JSON, numbers and booleans typed); FileNotFoundError with the command that makes it if
    it is missing."""
    d = results_dir() if out_dir is None else Path(out_dir)
    csv, js = d / f"{name}.csv", d / f"{name}.json"
    if not csv.is_file() or not js.is_file():
        raise FileNotFoundError(
            f"no sweep {name!r} in {d.resolve()} (missing {csv.name} or {js.name}); run "
            f"`lfd sweep new-poses --trials 5 --seed S --seed-drawn YYYY-MM-DD --jobs 2` (or "
            f"`--seed 0 --tuning`) in the repository, "
            f"or point $LFD_RESULTS_DIR to the directory holding it")
    _, rows = read_csv_rows(csv, TRIAL_TYPES)
    meta = json.loads(js.read_text())
    return rows, meta


def reach_map(skill: str, seed: int, xs: Sequence[float], ys: Sequence[float],
              yaw_deg: float = 0.0):
    """:func:`feasibility` of the trial ``seed`` of ``skill`` with its fixture moved so that
    its pose (before the trial's jitter) is at each table point ``(x, y)`` [m, world] of the
    grid ``xs`` x ``ys``, rotated by ``yaw_deg``. Returns rows ``x, y, reason,
    joint_limit_margin_rad`` (one per point; only kinematics and geometry, no skill run)."""


    rows = []
    for x in xs:
        for y in ys:
            dx, dy = float(x) - P.ASSEMBLY_XY[0], float(y) - P.ASSEMBLY_XY[1]
            off = Offset(math.hypot(dx, dy), yaw_deg, math.degrees(math.atan2(dy, dx)))
            _, why, m = feasibility(make_displaced(skill, seed, off))
            rows.append({"x": float(x), "y": float(y), "reason": why,
                         "joint_limit_margin_rad": m.get("joint_limit_margin_rad", math.nan)})
    return rows


def demo_frame_spread(skill: str, root: str | Path | None = None) -> dict:
    """How much the demonstrations of ``skill`` varied the robot's start relative to the
    skill's task frame (the non-robot frame of Table I): the start TCP in that frame at each
    demonstration's first sample; returns ``n_demos``, ``frame``, ``range_mm`` (largest
    pairwise distance of those positions) and ``yaw_range_deg`` (their yaw range). A
    task-parameterised model only learns which frame a component follows from such
    variation."""

    frame = task_frame_name(TASKS[skill])
    rel = np.array([pose_mul(pose_inv(np.asarray(d.parts[frame][0])), np.asarray(d.pose[0]))
                    for _, d in load_skill_demos(skill, root)])
    pos = rel[:, :3]
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    yaws = np.degrees(np.unwrap([yaw_of(q) for q in rel[:, 3:]]))
    return {"n_demos": len(rel), "frame": frame, "range_mm": float(1e3 * dist.max()),
            "yaw_range_deg": float(yaws.max() - yaws.min())}


def frame_weights(skill: str, variant: str = "ours"):
    """Which frame each component of the learned TP-HSMM follows: per component ``k``, the
    share of the task frame (the non-robot frame) in the precision of the product of the
    frames' Gaussians, ``w_k = tr(S_task^-1) / (tr(S_robot^-1) + tr(S_task^-1))`` of the
    local covariances' position (``w_pos``) and rotation (``w_rot``) blocks. With ``w = 1`` a
    component moves with the part, with ``w = 0.5`` it lands half way between where the part
    is and where the robot's start frame puts it. Returns the columns ``component, w_pos,
    w_rot`` as lists (the skill learned by :func:`lfd.eval.methods.learned_skill`)."""


    learned = learned_skill(skill, variant)
    model = learned.model
    names = list(learned.frame_names)
    task = [i for i, n in enumerate(names) if n != "robot"]
    if "robot" not in names or len(task) != 1:
        raise ValueError(f"{skill}: frame_weights needs the frames robot + one task frame, "
                         f"got {names}")
    r, t = names.index("robot"), task[0]
    covs = np.asarray(model.local_covs)

    def prec(p, sl):
        return np.array([np.trace(np.linalg.inv(C[sl, sl])) for C in covs[p]])

    rows = {}
    for key, sl in (("w_pos", slice(0, 3)), ("w_rot", slice(3, 6))):
        pr, pt = prec(r, sl), prec(t, sl)
        rows[key] = pt / (pr + pt)
    return {"component": list(range(covs.shape[1])), **{k: v.tolist() for k, v in rows.items()}}


def sweep_frame_weights(meta: dict, skill: str) -> dict[str, list]:
    """:func:`frame_weights` of ``skill`` as recorded in a sweep's metadata (``meta`` of
    :func:`load_new_poses`), or learned now if the sweep did not record them."""
    rec = meta.get("frame_weights", {}).get(skill)
    return rec if rec else frame_weights(skill, "ours")


def render_scene(skill: str, seed: int, offset: Offset, camera: str = "workcell",
                 width: int = 480, height: int = 360) -> np.ndarray:
    """RGB image of the displaced scene in its start state (robot at its start pose)."""

    return still(make_displaced(skill, seed, offset).world, camera, width, height)


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------
