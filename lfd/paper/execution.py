"""Skill execution experiments: the paper's Fig. 3 (press_pcb) and Fig. 8 (trajectories).

The book's pages ``fig3_press_pcb`` and ``fig8_trajectories`` call these functions; the runs,
the measurements and the drawings live here, the pages only call and plot. Equations and
sections are numbered as in the paper's source (README): (5) attractor, (8) control law,
Sec. VI-B.2 "Skill Reproduction", Sec. VI-C "Comparison and Discussion".

Fig. 3 (:func:`fig3_data`, :func:`press_table`, :func:`fig3`)
    Paper: "Top: trajectories in z-axis for the press-PCB skill: one demonstration, the learned
    attractor, and one execution. Bottom: the recorded force in z-axis during demonstration and
    one execution." The skill is learned from ``data/demos/press_pcb`` as every later chapter
    executes it (``lfd.eval.methods.learned_skill("press_pcb", "ours")``, Table I's frames and
    N) and executed with online adaptation (Alg. 1, :mod:`lfd.execution`) on new scenes
    (``lfd.sim.tasks.make("press_pcb", seed)``); the physical check of the scene then says
    whether the pins were seated and the board survived. Heights are the **fingertip height
    above the seated board top** at the press sites (TCP z minus
    :data:`lfd.sim.tasks.params.FINGER_TIP_BELOW_TCP`, minus the board top's z when seated):
    the fingers touch the unseated board at ``PCB_TRAVEL`` = 3 mm, the pins are seated at 0,
    and an attractor below 0 encodes a push into the board (eq. 5: ``y = x - K^-1 f`` at rest).
    Three attractors are distinguished: eq. 5 with the paper's initial gain ``K_p = 400 N/m``
    (the paper's first pass, :func:`paper_attractors`), the attractors the TP-HSMM was finally
    fitted to (learned compliance, :func:`lfd.paper.learning.model_attractors`), and the
    reference ``y*`` that the execution re-planned from the model for the new scene (LQT through
    the Viterbi sequence, fed to eq. 8). Presses are found in the force, the way the scene's
    check finds them (:func:`press_intervals`: ``f_z > PCB_PRESS_DETECT``, gaps shorter than
    ``PCB_PRESS_GAP`` merged), in the demonstrations and in the executions alike. The thresholds
    drawn are the scene's: the breakaway of each board segment (sum of its pins' press-fit
    forces, drawn per trial) and the damage limit ``PCB_DAMAGE_FORCE`` on the 20 ms mean of the
    force at the board (``PCB_FORCE_WINDOW``), which :func:`execute_press_pcb` records at the
    board itself besides the wrist sensor.

Fig. 8 (:func:`run_fig8`, :func:`fig8_table`, :func:`fig8`)
    Paper: "Comparison of executed trajectories via demo-replay, manual tuning and our method,
    for the Insert-Shaft skill (left) projected on y-z plane and Slide-Peg skill (right)
    projected on x-z plane." Each method (:data:`FIG8_METHODS`, registered in
    :data:`lfd.eval.trials.METHODS`) runs on the same seeded scenes
    (:func:`lfd.eval.baselines.record_trace`: the executed TCP at 100 Hz through the evaluator's
    settling time, and the check's outcome). The trials' scenes differ (fixture and part
    jitter), so the trajectories are drawn in the skill's task frame of each trial
    (:func:`lfd.eval.baselines.task_frame_name`: insert_shaft's ``global`` frame = the casing,
    origin on the hole axis at the table; slide_peg's ``object`` frame = the shaft's top, x
    along a tooth gap), and the demonstrations in the same frame of their own scene. Beside the
    check's outcome and its physical metrics, :func:`trajectory_metrics` measures the
    paper's two observations on the commanded set-point and on the executed motion: the
    "harsh transitions" of linearly interpolated waypoints (the set-point's peak acceleration)
    and the "shaky" replayed demonstrations (the velocity within the teacher's tremor band),
    and the final TCP position relative to where the demonstrations ended (in the task frame).
    :func:`fig8_speed` draws the set-point's speed over time, where the three characters
    (steps, tremor, smooth pulses from component to component) are seen directly.

Seeds: every run is identified by its scene seed, an integer given to
:func:`lfd.sim.tasks.make` (``lfd run SKILL --seed S`` builds the same scene);
:func:`scene_seeds` derives seeds from a base seed with :func:`lfd.eval.trials.trial_seed`, as
``lfd evaluate`` does. The pages use seeds that no method was tuned on (the tuning used the
trials of base seed 0) and print them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy import signal
from scipy.signal import find_peaks

from lfd.demo import Demo, load_demos
from lfd.eval.baselines import DEFAULT_K, load_skill_demos, record_trace, task_frame_name
from lfd.eval.methods import demo_root, learned_skill
from lfd.eval.parallel import map_trials
from lfd.eval.trials import METHODS, resolve_names, trial_seed
from lfd.execution import execute_skill
from lfd.manifolds import quat_to_matrix
from lfd.paper.demos import STAGE_COLORS
from lfd.paper.glue import Md, signed_percent, span
from lfd.paper.learning import SkillFit, component_stages, model_attractors
from lfd.sim.tasks import make
from lfd.sim.tasks import params as P
from lfd.sim.teacher import TeacherParams
from lfd.skill import DT, TABLE_I, resample_demo

__all__ = [
    "FIG3_SKILL",
    "FIG8_PLANES",
    "FIG8_METHODS",
    "METHOD_LABELS",
    "OUTCOME_METRICS",
    "SPEED_DIP",
    "FORCE_MATCH_TOL",
    "LONG_PRESS_S",
    "ONSET_IMPACT_RATIO",
    "fig3_press_values",
    "fig3_values",
    "TREMOR_SAME_BAND",
    "one_decimal",
    "fig8_values",
    "scene_seeds",
    "skill_fit",
    "to_frame",
    "fingertip_height",
    "press_intervals",
    "paper_attractors",
    "PressExecution",
    "Fig3Data",
    "execute_press_pcb",
    "fig3_data",
    "press_table",
    "fig3",
    "TrajectoryRun",
    "trajectory_job",
    "run_fig8",
    "demo_trajectories",
    "tremor_band",
    "band_rms",
    "trajectory_metrics",
    "fig8_speed",
    "fig8_table",
    "fig8_summary",
    "fig8",
]

#: The skill of the paper's Fig. 3.
FIG3_SKILL = "press_pcb"
#: The skills of the paper's Fig. 8 and their projection planes (paper: "Insert-Shaft ...
#: projected on y-z plane and Slide-Peg ... on x-z plane").
FIG8_PLANES: dict[str, str] = {"insert_shaft": "yz", "slide_peg": "xz"}
#: The methods of the paper's Fig. 8, in its order (evaluation names of lfd.eval.trials).
FIG8_METHODS: tuple[str, ...] = ("replay", "manual", "ours")
#: The paper's names of the methods.
METHOD_LABELS: dict[str, str] = {"replay": "demo-replay", "manual": "manual", "ours": "ours",
                                 "pose": "pose-based"}
#: Per skill, the check's metrics shown as the trial's physical outcome (see the scenes'
#: ``check``): radial error of the part's axis and how far it went down.
OUTCOME_METRICS: dict[str, tuple[str, ...]] = {
    "insert_shaft": ("tip_radial_mm", "tip_above_plunger_mm", "plunger_travel_mm"),
    "slide_peg": ("peg_radial_mm", "teeth_angle_error_deg", "washer_travel_mm"),
    "press_pcb": ("peak_force", "pin_depth_mm", "press_site_dist_mm"),
}
#: Prominence [m/s] of a dip of the set-point's speed counted by :func:`trajectory_metrics`
#: (10 mm/s: a fifth of the demonstrations' typical approach speed of about 50 mm/s).
SPEED_DIP = 0.01
_COLORS = {"replay": "tab:orange", "manual": "tab:purple", "ours": "tab:blue",
           "pose": "tab:brown"}


# ==========================================================================================
# Common helpers
# ==========================================================================================
def scene_seeds(base: int, n: int) -> list[int]:
    """The scene seeds of trials ``0 .. n-1`` of base seed ``base``
    (:func:`lfd.eval.trials.trial_seed`, the seeds ``lfd evaluate --seed base`` uses)."""
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"need a positive number of seeds, got {n!r}")
    return [trial_seed(int(base), i) for i in range(int(n))]


def skill_fit(skill: str, method: str = "ours", **options) -> SkillFit:
    """The skill exactly as the evaluation executes it (:func:`lfd.eval.methods.learned_skill`,
    cached per process; ``options`` change the :class:`~lfd.skill.ForcefulSkill` options, e.g.
    the paper's single pass) with the resampled demonstrations it was learned from, as a
    :class:`lfd.paper.learning.SkillFit` (so that its analyses apply)."""
    model = learned_skill(skill, method, **options)
    demos = [resample_demo(d, DT) for d in load_demos(demo_root() / skill)]
    if len(demos) != len(model.demo_lengths) or any(
            d.T != n for d, n in zip(demos, model.demo_lengths, strict=True)):
        raise RuntimeError(f"{skill}: the demonstrations on disk are not those the cached skill "
                           f"was learned from (call lfd.eval.methods.clear_cache())")
    return SkillFit(skill, model, demos, {"method": method, **options})


def to_frame(points: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Positions ``points`` (n, 3) (or poses (n, 7): their positions) expressed in ``frame``
    (7: position and unit quaternion w, x, y, z, in the world): ``R^T (p - b)``."""
    points = np.asarray(points, dtype=float)
    frame = np.asarray(frame, dtype=float)
    if frame.shape != (7,):
        raise ValueError(f"frame must be a pose (7,), got shape {frame.shape}")
    if points.ndim != 2 or points.shape[1] not in (3, 7):
        raise ValueError(f"points must be (n, 3) positions or (n, 7) poses, got {points.shape}")
    if not np.isclose(np.linalg.norm(frame[3:]), 1.0, atol=1e-6):
        raise ValueError("frame: the quaternion is not of unit norm")
    return (points[:, :3] - frame[:3]) @ quat_to_matrix(frame[3:])


def fingertip_height(z_tcp: np.ndarray, board_top: float) -> np.ndarray:
    """Height [m] of the closed fingertips above ``board_top`` (world z) for TCP heights
    ``z_tcp``, the hand pointing down (the press skills' orientation): the pads end
    :data:`~lfd.sim.tasks.params.FINGER_TIP_BELOW_TCP` below the TCP."""
    return np.asarray(z_tcp, dtype=float) - P.FINGER_TIP_BELOW_TCP - float(board_top)


def press_intervals(t: np.ndarray, fz: np.ndarray, detect: float = P.PCB_PRESS_DETECT,
                    gap: float = P.PCB_PRESS_GAP) -> list[tuple[int, int]]:
    """Presses in a force record, found as press_pcb's check finds them: samples with
    ``fz > detect`` (default :data:`~lfd.sim.tasks.params.PCB_PRESS_DETECT`), runs separated by
    less than ``gap`` seconds (:data:`~lfd.sim.tasks.params.PCB_PRESS_GAP`) merged. Returns
    ``(first, last)`` sample indices (inclusive) of each press, in time order."""
    t = np.asarray(t, dtype=float)
    fz = np.asarray(fz, dtype=float)
    if t.ndim != 1 or t.shape != fz.shape:
        raise ValueError(f"t and fz must be 1-D of the same length, got {t.shape}, {fz.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    idx = np.flatnonzero(fz > detect)
    if idx.size == 0:
        return []
    out = [[int(idx[0]), int(idx[0])]]
    for i in idx[1:]:
        if t[i] - t[out[-1][1]] < gap:
            out[-1][1] = int(i)
        else:
            out.append([int(i), int(i)])
    return [(a, b) for a, b in out]


def paper_attractors(fit: SkillFit) -> list[np.ndarray]:
    """Eq. 5 on every demonstration of ``fit`` with the skill's initial gains ``K_p``,
    ``K_d`` (the paper's 400 I and 40 I, Sec. VI-B.1): the attractor of the paper's first
    pass, ``y_t = Exp_{x_t}(K_p^-1 (K_d x'_t + x''_t - f_t))``; one (T, 7) array per demo."""
    sk = fit.model
    if not sk.use_force:
        raise ValueError("paper_attractors: the pose baseline has no attractor")
    return [sk.observation(d.pose, d.twist, d.accel, d.wrench, sk.K_p) for d in fit.demos]


def _demo_index(fit: SkillFit, demo: int) -> int:
    if isinstance(demo, bool) or int(demo) != demo or not 0 <= demo < len(fit.demos):
        raise ValueError(f"demo must be an index in 0..{len(fit.demos) - 1}, got {demo!r}")
    return int(demo)


def _stage_names(fit: SkillFit) -> list[str]:
    names = fit.demos[0].meta.get("stage_names")
    if not names:
        raise ValueError(f"{fit.skill}: the demonstrations carry no stage names")
    return list(names)


# ==========================================================================================
# Fig. 3: press_pcb
# ==========================================================================================
@dataclass
class PressExecution:
    """One execution of press_pcb by ``ours`` on the scene of ``seed``.

    ``trace``: the :class:`lfd.execution.ExecutionTrace` (100 Hz: ``time``, ``ref_pose`` = y*,
    ``pose``, ``wrench``, ``component``, ...); ``success``, ``reason``, ``metrics``: the scene's
    check after the evaluator's settling time; ``info``: the scene's random draws;
    ``board_top``: world z of the seated board top at the press sites; ``breakaway``: the
    press-fit breakaway [N] of board segment a (pins 1+2, press site 1) and b (pin 3, site 2)
    of this scene; ``board_t``, ``board_force``: the contact force of the robot on the board
    [N], 20 ms moving average (the quantity the damage check judges), sampled at 100 Hz
    through the settling time; ``stage``: per trace sample, the teacher's stage that the active
    component belongs to (:func:`lfd.paper.learning.component_stages`, for display)."""

    seed: int
    trace: object
    success: bool
    reason: str
    metrics: dict
    info: dict
    board_top: float
    breakaway: tuple[float, float]
    board_t: np.ndarray
    board_force: np.ndarray
    stage: np.ndarray


def execute_press_pcb(seed: int, fit: SkillFit | None = None, config=None) -> PressExecution:
    """Execute press_pcb with the paper's method on the scene of ``seed``: the skill of ``fit``
    (default :func:`skill_fit`, the evaluation's ``ours``) by :func:`lfd.execution.execute_skill`
    (Alg. 1 with the default :class:`lfd.execution.ExecutionConfig` or ``config``), as
    :func:`lfd.eval.methods.run_skill_method` does; then settle as the evaluator does and check.
    Records the force at the board."""
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    fit = skill_fit(FIG3_SKILL) if fit is None else fit
    if fit.skill != FIG3_SKILL:
        raise ValueError(f"execute_press_pcb: a fit of {FIG3_SKILL!r} is needed, got {fit.skill!r}")
    task = make(FIG3_SKILL, int(seed))
    w = task.world
    n_win = max(1, int(round(P.PCB_FORCE_WINDOW / w.dt)))
    every = max(1, int(round(0.01 / w.dt)))
    mask = getattr(task, "_board_mask", None)
    if mask is None:
        raise RuntimeError("press_pcb scene without a board geometry mask (_board_mask)")
    window: list[float] = []
    rec_t: list[float] = []
    rec_f: list[float] = []
    count = [0]
    t0 = w.time

    def board_hook(world) -> None:
        f, _, _ = task.contact_force_between(mask)
        window.append(float(np.linalg.norm(f)))
        if len(window) > n_win:
            window.pop(0)
        count[0] += 1
        if count[0] % every == 0:
            rec_t.append(world.time - t0)
            rec_f.append(sum(window) / len(window))

    w.post_hooks.append(board_hook)
    try:
        trace = execute_skill(fit.model, task, config,
                              meta={"method": fit.options.get("method", "ours"),
                                    "seed": int(seed)})
        task.run()
    finally:
        w.post_hooks.remove(board_hook)
    ok, reason, metrics = task.check()
    segs = {name: pins for name, _, pins in task.segments}
    breakaway = tuple(float(sum(task.pin_force[k] for k in segs[n])) for n in ("pcb_a", "pcb_b"))
    owner = component_stages(fit)
    comp = np.asarray(trace.component, dtype=int)
    return PressExecution(int(seed), trace, bool(ok), reason, metrics, dict(task.info),
                          float(task.site_world(0, seated=True)[2]), breakaway,
                          np.array(rec_t), np.array(rec_f), owner[comp])


@dataclass
class Fig3Data:
    """Everything Fig. 3 draws: the skill as executed (``fit``), the demonstration shown
    (``demo``), the attractors of every demonstration (``model_attractors``: what the TP-HSMM
    was fitted to; ``paper_attractors``: eq. 5 with ``K_p = 400``) and the executions."""

    fit: SkillFit
    demo: int
    model_attractors: list[np.ndarray]
    paper_attractors: list[np.ndarray]
    executions: list[PressExecution] = field(default_factory=list)

    def execution(self, seed: int | None = None) -> PressExecution:
        """The execution of ``seed`` (default: the first)."""
        if not self.executions:
            raise ValueError("no executions in this Fig3Data")
        if seed is None:
            return self.executions[0]
        for e in self.executions:
            if e.seed == seed:
                return e
        raise ValueError(f"no execution with seed {seed}; have "
                         f"{[e.seed for e in self.executions]}")


def fig3_data(seeds: Sequence[int], demo: int = 0) -> Fig3Data:
    """Learn (cached) press_pcb and execute it on the scenes of ``seeds`` (Fig. 3)."""
    seeds = list(seeds)
    if not seeds:
        raise ValueError("fig3_data: give at least one seed")
    fit = skill_fit(FIG3_SKILL)
    demo = _demo_index(fit, demo)
    data = Fig3Data(fit, demo, model_attractors(fit), paper_attractors(fit))
    data.executions = [execute_press_pcb(s, fit) for s in seeds]
    return data


def _demo_board_top(d: Demo) -> float:
    """World z of the seated board top at press site 1 of a demonstration's scene."""
    if "site1" not in d.parts:
        raise ValueError("the demonstration does not record the press site 'site1'")
    return float(d.parts["site1"][0, 2])


def _demo_breakaway(d: Demo) -> tuple[float, float]:
    task = d.meta.get("task", {})
    try:
        s = [task[f"pin{i + 1}_force_scale"] for i in range(3)]
    except KeyError:
        return (math.nan, math.nan)
    return (P.PCB_PIN_FORCE * (s[0] + s[1]), P.PCB_PIN_FORCE * s[2])


def _press_rows(source: str, t, fz, tip, attractor_tip, breakaway, board=None):
    rows = []
    for j, (a, b) in enumerate(press_intervals(t, fz)):
        sl = slice(a, b + 1)
        row = {"source": source, "press": j + 1, "t0 [s]": float(t[a]),
               "duration [s]": float(t[b] - t[a]),
               "peak f_z [N]": float(fz[sl].max()), "median f_z [N]": float(np.median(fz[sl])),
               "needed [N]": float(breakaway[j]) if j < len(breakaway) else math.nan,
               "fingertip min [mm]": 1e3 * float(tip[sl].min()),
               "attractor min [mm]": 1e3 * float(attractor_tip[sl].min()),
               "attractor below pose [mm]": 1e3 * float(np.median(tip[sl] - attractor_tip[sl]))}
        if board is not None:
            bt, bf = board
            m = (bt >= t[a]) & (bt <= t[b])
            row["board peak [N]"] = float(bf[m].max()) if m.any() else math.nan
        rows.append(row)
    return rows


def press_table(data: Fig3Data):
    """One row per press (found in the force, :func:`press_intervals`) of every
    demonstration and every execution: start and duration, peak and median wrist ``f_z``
    (environment on the tool, N), the breakaway the press had to overcome, the lowest fingertip
    height and the lowest attractor height above the seated board top (demonstrations: the
    model's attractor; executions: the reference ``y*``), the median attractor depth below the
    pose, and for executions the peak 20 ms board force. A pandas DataFrame, indexed by
    ``(source, press)``; sources ``"demo m"`` and ``"seed s"``."""
    rows = []
    for m, d in enumerate(data.fit.demos):
        top = _demo_board_top(d)
        rows += _press_rows(f"demo {m}", d.t - d.t[0], d.wrench[:, 2],
                            fingertip_height(d.pose[:, 2], top),
                            fingertip_height(data.model_attractors[m][:, 2], top),
                            _demo_breakaway(d))
    for e in data.executions:
        tr = e.trace
        rows += _press_rows(f"seed {e.seed}", tr.time, tr.wrench[:, 2],
                            fingertip_height(tr.pose[:, 2], e.board_top),
                            fingertip_height(tr.ref_pose[:, 2], e.board_top), e.breakaway,
                            board=(e.board_t, e.board_force))
    if not rows:
        raise ValueError("press_table: no press found in any record")
    return pd.DataFrame(rows).set_index(["source", "press"])


#: The execution "presses at the level of the demonstrations" (the paper: "the exerted force
#: profile during execution matches the demonstrations well") when the median wrist force of its
#: long presses is within this fraction of the demonstrations' median. The paper gives no
#: number; the breakaway each press must overcome is drawn per scene
#: (:data:`lfd.sim.tasks.params.BREAKAWAY_SPREAD`), so a press that follows its scene's breakaway
#: differs from the teacher's by that scatter, which the tolerance must admit.
FORCE_MATCH_TOL = 0.15
#: Presses of at least this duration [s] are the intended presses of a site; shorter contacts
#: with the board are grazes (a touch during the transfer between the sites).
LONG_PRESS_S = 0.3
#: The first press's median peak above this multiple of the demonstrations' is called an impact
#: at the contact onset (the reference already below the board when the fingers arrive).
ONSET_IMPACT_RATIO = 1.1


def fig3_press_values(table, n_ok: int, n_seeds: int) -> dict:
    """The values and verdicts of the Fig. 3 page that follow from :func:`press_table` (rows
    ``"demo m"`` and ``"seed s"``) and the number of successful executions: spans of the
    demonstrations' and the long presses' forces and attractor heights, the median force
    ratio, the onset note and the two verdicts of "What matches the paper". Numbers are plain
    floats, phrases :class:`lfd.paper.glue.Md`."""
    source = table.index.get_level_values("source")
    demo_rows = table[source.str.startswith("demo")]
    exec_rows = table[source.str.startswith("seed")]
    long = exec_rows[exec_rows["duration [s]"] >= LONG_PRESS_S]
    short = exec_rows[exec_rows["duration [s]"] < LONG_PRESS_S]
    ratio = long["median f_z [N]"].median() / demo_rows["median f_z [N]"].median() - 1
    first = long.xs(1, level="press") if 1 in long.index.get_level_values("press") else long
    d_first = demo_rows.xs(1, level="press")
    impact = first["peak f_z [N]"].median() > ONSET_IMPACT_RATIO * d_first["peak f_z [N]"].median()
    return {
        "d_peak": span(demo_rows["peak f_z [N]"].min(), demo_rows["peak f_z [N]"].max()),
        "d_med": span(demo_rows["median f_z [N]"].min(), demo_rows["median f_z [N]"].max()),
        "need_hi": demo_rows["needed [N]"].max(),
        "d_att": span(demo_rows["attractor min [mm]"].min(),
                      demo_rows["attractor min [mm]"].max()),
        "d_below": demo_rows["attractor below pose [mm]"].median(),
        "d_tip": demo_rows["fingertip min [mm]"].min(),
        "n_long": len(long),
        "x_peak": span(long["peak f_z [N]"].min(), long["peak f_z [N]"].max()),
        "x_med": span(long["median f_z [N]"].min(), long["median f_z [N]"].max()),
        "x_att": span(long["attractor min [mm]"].min(), long["attractor min [mm]"].max()),
        "x_below": long["attractor below pose [mm]"].median(),
        "short_note": Md(
            "no other contact with the board" if short.empty else
            f"{len(short)} further short contact(s) with the board of at most "
            f"{short['duration [s]'].max() * 1e3:.0f} ms and {short['peak f_z [N]'].max():.0f} N "
            f"(fingertips down to {short['fingertip min [mm]'].min():.1f} mm)"),
        "med_ratio": signed_percent(ratio),
        "x_peak1": first["peak f_z [N]"].median(),
        "d_peak1": d_first["peak f_z [N]"].median(),
        "onset_note": Md(
            "(the fingers arrive on the board with the reference already below it: a short "
            "impact, whose 20 ms mean at the board is in the largest board forces above)"
            if impact else "(no larger impact than the teacher's)"),
        "force_match": Md(
            "the execution presses at the level of the demonstrations"
            if abs(ratio) < FORCE_MATCH_TOL else
            "the execution does **not** press at the demonstrations' level"),
        "check_match": Md(
            "every execution seated the pins without damaging the board, as the paper's 9/10 "
            "for press_pcb (Table II) leads one to expect" if n_ok == n_seeds else
            f"{n_seeds - n_ok} of the {n_seeds} executions failed the check "
            "(see *Table II* for the success rate over more scenes)"),
    }


def fig3_values(data: Fig3Data, table) -> dict:
    """Every value the Fig. 3 page glues into its text, from the runs (``data``) and their
    :func:`press_table`: the settings (demonstration, seed, gains, the scene's thresholds), the
    outcome of the checks, :func:`fig3_press_values`, the paper's single-pass attractors, the
    board force against the wrist sensor and the press start times of the drawn execution."""
    seeds = [e.seed for e in data.executions]
    e0 = data.execution(seeds[0])
    n_ok = sum(e.success for e in data.executions)
    reasons = pd.Series([e.reason for e in data.executions if not e.success]).value_counts()
    paper_min = min(1e3 * fingertip_height(y[:, 2], d.parts["site1"][0, 2]).min()
                    for y, d in zip(data.paper_attractors, data.fit.demos, strict=True))
    paper_below = np.median([
        1e3 * np.median(d.pose[a:b + 1, 2] - y[a:b + 1, 2])
        for y, d in zip(data.paper_attractors, data.fit.demos, strict=True)
        for a, b in press_intervals(d.t, d.wrench[:, 2])])
    d_board = [d.meta["check"]["metrics"]["peak_force"] for d in data.fit.demos]
    x_board = [e.metrics["peak_force"] for e in data.executions]
    seated = [min(e.metrics["pin_depth_mm"]) >= 1e3 * (P.PCB_TRAVEL - P.PCB_SEAT_TOL)
              for e in data.executions]
    dists = [d for e in data.executions for d in e.metrics["press_site_dist_mm"]]
    diffs = []
    for e in data.executions:
        tr = e.trace
        board = np.interp(tr.time, e.board_t, e.board_force)
        for a, b in press_intervals(tr.time, tr.wrench[:, 2]):
            diffs.append(np.abs(tr.wrench[a:b + 1, 2] - board[a:b + 1]))
    return {
        "demo_i": data.demo, "seed0": seeds[0], "kp": float(data.fit.model.K_p[2, 2]),
        "detect": P.PCB_PRESS_DETECT, "gap_ms": 1e3 * P.PCB_PRESS_GAP,
        "damage": P.PCB_DAMAGE_FORCE, "n_seeds": len(seeds), "n_demos": len(data.fit.demos),
        "n_ok": n_ok,
        "fail_list": Md(", ".join(f"`{k}` ({v})" for k, v in reasons.items()) or "none"),
        "outcome0": Md("succeeded" if e0.success else f"failed (`{e0.reason}`)"),
        **fig3_press_values(table, n_ok, len(seeds)),
        "paper_att": paper_min, "paper_below": paper_below,
        "d_board": span(min(d_board), max(d_board)),
        "x_board": span(min(x_board), max(x_board)),
        "damage_vs": Md("below" if max(x_board) <= P.PCB_DAMAGE_FORCE else "**above**"),
        "n_seated": int(sum(seated)), "travel_mm": 1e3 * P.PCB_TRAVEL,
        "site_max": max(dists), "site_tol": 1e3 * P.PCB_SITE_TOL,
        "wrist_board": np.median(np.concatenate(diffs)),
        "t_press0_demo": table.loc[(f"demo {data.demo}", 1), "t0 [s]"],
        "t_press0_exec": table.loc[f"seed {seeds[0]}"].iloc[0]["t0 [s]"],
    }


def _stage_strip(ax, t, stage, names, y, h, label):
    t = np.asarray(t, dtype=float)
    stage = np.asarray(stage, dtype=int)
    cuts = np.flatnonzero(np.diff(stage)) + 1
    starts = np.r_[0, cuts]
    ends = np.r_[cuts, len(stage) - 1]
    for a, b in zip(starts, ends, strict=True):
        s = int(stage[a])
        ax.broken_barh([(t[a], t[b] - t[a])], (y, h), color=STAGE_COLORS[s % len(STAGE_COLORS)],
                       edgecolor="0.6", lw=0.4, transform=ax.get_xaxis_transform(), clip_on=False)
        if t[b] - t[a] > 0.25:
            ax.text(0.5 * (t[a] + t[b]), y + 0.5 * h, names[s], ha="center", va="center",
                    fontsize=6.5, color="0.25", transform=ax.get_xaxis_transform(),
                    clip_on=False)
    ax.text(t[0] - 0.05, y + 0.5 * h, label, ha="right", va="center", fontsize=7,
            transform=ax.get_xaxis_transform(), clip_on=False)


def fig3(data: Fig3Data, seed: int | None = None, ax=None):
    """The paper's Fig. 3: top, fingertip height above the seated board top (mm) over time of
    the demonstration, its attractors (model, and eq. 5 with K_p = 400, clipped where it leaves
    the axes) and the execution of ``seed`` (reference y* and the executed motion); bottom, the
    wrist z force of both, the board force of the execution (20 ms mean) and the scene's
    thresholds. Strips above the axes: the teacher's stages of the demonstration, and the stage
    of the execution's active component. Returns the figure."""
    e = data.execution(seed)
    fit = data.fit
    d = fit.demos[data.demo]
    names = _stage_names(fit)
    if ax is None:
        fig, ax = plt.subplots(2, 1, figsize=(12.5, 6.8), sharex=True,
                               gridspec_kw={"height_ratios": [1.15, 1.0]})
    else:
        fig = ax[0].figure
    ax_z, ax_f = ax
    td = d.t - d.t[0]
    top = _demo_board_top(d)
    tr = e.trace
    mm = 1e3
    lines = [
        (td, fingertip_height(d.pose[:, 2], top), "k", "--", 1.3, f"demonstration {data.demo}"),
        (td, fingertip_height(data.model_attractors[data.demo][:, 2], top), "tab:green", "-",
         1.3, f"attractor of demo {data.demo}\n(eq. 5, learned compliance: the model's data)"),
        (tr.time, fingertip_height(tr.ref_pose[:, 2], e.board_top), "tab:blue", "-", 1.6,
         f"learned attractor y* of the execution (seed {e.seed})"),
        (tr.time, fingertip_height(tr.pose[:, 2], e.board_top), "tab:red", "-", 1.2,
         f"execution (seed {e.seed}): {'success' if e.success else e.reason}"),
    ]
    for t, z, c, ls, lw, label in lines:
        ax_z.plot(t, mm * z, color=c, ls=ls, lw=lw, label=label)
    lo = min(mm * z.min() for _, z, *_ in lines)
    hi = max(mm * z.max() for _, z, *_ in lines)
    span = hi - lo
    ylim = (lo - 0.08 * span, hi + 0.08 * span)
    zp = mm * fingertip_height(data.paper_attractors[data.demo][:, 2], top)
    sk_kp = float(fit.model.K_p[2, 2])
    ax_z.plot(td, zp, color="0.55", lw=0.8,
              label=f"eq. 5 with $K_p$ = {sk_kp:.0f} N/m (the paper's first pass),\n"
                    f"lowest {zp.min():.0f} mm (off the axes)" if zp.min() < ylim[0] else
                    f"eq. 5 with $K_p$ = {sk_kp:.0f} N/m (the paper's first pass)")
    ax_z.set_ylim(*ylim)
    ax_z.axhline(0.0, color="0.3", lw=0.8)
    ax_z.axhline(mm * P.PCB_TRAVEL, color="0.3", lw=0.8, ls=":")
    lab = ax_z.get_yaxis_transform()
    ax_z.text(0.005, 0.0, "board seated", ha="left", va="top", fontsize=7, color="0.3",
              transform=lab)
    ax_z.text(0.005, mm * P.PCB_TRAVEL, "board on the pin tips", ha="left", va="bottom",
              fontsize=7, color="0.3", transform=lab)
    ax_z.set_ylabel("fingertip height above\nseated board top [mm]")
    ax_z.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    _stage_strip(ax_z, td, d.stage, names, 1.09, 0.07, f"demo {data.demo}")
    _stage_strip(ax_z, tr.time, e.stage, names, 1.01, 0.07, "execution")

    ax_f.plot(td, d.wrench[:, 2], color="k", ls="--", lw=1.2,
              label=f"demonstration {data.demo} (wrist)")
    ax_f.plot(tr.time, tr.wrench[:, 2], color="tab:red", lw=1.2,
              label=f"execution, seed {e.seed} (wrist)")
    ax_f.plot(e.board_t, e.board_force, color="tab:orange", lw=0.9, alpha=0.8,
              label="execution: force at the board (20 ms mean)")
    for v, label, c in ((e.breakaway[0], "site 1 breakaway (pins 1+2)", "tab:green"),
                        (e.breakaway[1], "site 2 breakaway (pin 3)", "tab:olive"),
                        (P.PCB_DAMAGE_FORCE, "board damage (20 ms mean)", "tab:red")):
        ax_f.axhline(v, color=c, ls="--", lw=0.9)
        ax_f.text(0.02, v, f" {label}: {v:.1f} N", color=c, fontsize=7, va="bottom")
    ax_f.set_ylim(-5.0, 1.12 * max(P.PCB_DAMAGE_FORCE, float(np.max(tr.wrench[:, 2])),
                                   float(np.max(d.wrench[:, 2]))))
    ax_f.set_xlabel("t [s] from the start of each run")
    ax_f.set_ylabel("$f_z$ [N]")
    ax_f.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    return fig


# ==========================================================================================
# Fig. 8: demo-replay vs manual vs ours
# ==========================================================================================
@dataclass
class TrajectoryRun:
    """One trial of Fig. 8: the :class:`lfd.eval.baselines.BaselineTrace` of ``method`` on
    ``skill``'s scene of ``seed`` (executed TCP ``pose``, set-point ``target``, 100 Hz, outcome)
    and the pose of the skill's task frame in that scene (``frame_name``, ``frame``)."""

    skill: str
    method: str
    seed: int
    frame_name: str
    frame: np.ndarray
    trace: object

    @property
    def success(self) -> bool:
        return bool(self.trace.success)

    @property
    def reason(self) -> str:
        return str(self.trace.reason)

    def local(self, which: str = "pose") -> np.ndarray:
        """Positions (n, 3) of the executed TCP (``"pose"``) or of the set-point
        (``"target"``) in the trial's task frame."""
        if which not in ("pose", "target"):
            raise ValueError(f"which must be 'pose' or 'target', got {which!r}")
        return to_frame(getattr(self.trace, which), self.frame)


def trajectory_job(spec: dict) -> TrajectoryRun:
    """One Fig. 8 trial from ``spec`` (``skill``, ``method``, ``seed``): module level and
    picklable, for :func:`lfd.eval.parallel.map_trials`."""
    skill, method, seed = spec["skill"], spec["method"], int(spec["seed"])
    task = make(skill, seed)  # the same scene record_trace builds: its task frame
    name = task_frame_name(task)
    frame = np.array(task.frames()[name], dtype=float)
    trace = record_trace(skill, method, seed)
    return TrajectoryRun(skill, method, seed, name, frame, trace)


def run_fig8(seeds: Sequence[int], skills: Sequence[str] | None = None,
             methods: Sequence[str] = FIG8_METHODS, *, n_jobs: int = 1,
             progress: bool = False) -> list[TrajectoryRun]:
    """Every method on every skill's scene of every seed (Fig. 8), through
    :func:`lfd.eval.parallel.map_trials` (``n_jobs=1``: in this process; ``J > 1``: joblib); the
    runs in the order skill, method, seed."""
    skills = list(FIG8_PLANES) if skills is None else list(skills)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("run_fig8: give at least one seed")
    resolve_names(skills, methods)  # unknown skills or methods (the lists stay as given)
    for m in methods:
        applies = getattr(METHODS[m], "applies_to", None)
        bad = [s for s in skills if applies is not None and s not in applies]
        if bad:
            raise ValueError(f"method {m!r} has no program for {bad} (it applies to "
                             f"{sorted(applies)})")
    specs = [{"skill": s, "method": m, "seed": seed}
             for s in skills for m in methods for seed in seeds]
    return map_trials(trajectory_job, specs, n_jobs=n_jobs, progress=progress,
                      desc="Fig. 8 trials")


def demo_trajectories(skill: str, root=None) -> list[np.ndarray]:
    """The demonstrations' TCP positions (T, 3), each in the skill's task frame
    (:func:`lfd.eval.baselines.task_frame_name`'s frame: ``global`` or ``object``) of its own scene
    (the frame's pose at the demonstration's first sample)."""
    frames = [f for f in TABLE_I[skill][0] if f != "robot"]
    if not frames:
        raise ValueError(f"{skill}: no task frame besides 'robot'")
    out = []
    for name, d in load_skill_demos(skill, root):
        if frames[0] not in d.parts:
            raise ValueError(f"{skill}/{name}: no recorded frame {frames[0]!r}")
        out.append(to_frame(d.pose, d.parts[frames[0]][0]))
    return out


def _plane_idx(axes: str) -> list[int]:
    if len(axes) != 2 or any(c not in "xyz" for c in axes) or axes[0] == axes[1]:
        raise ValueError(f"axes must name two different axes of x, y, z, got {axes!r}")
    return ["xyz".index(c) for c in axes]


def tremor_band() -> tuple[float, float]:
    """The band [Hz] of the simulated teacher's physiological tremor: its centre range
    ``TeacherParams.tremor_f0`` widened by the band-pass half width (8-12 Hz by default)."""
    prm = TeacherParams()
    return (prm.tremor_f0[0] - prm.tremor_halfwidth, prm.tremor_f0[1] + prm.tremor_halfwidth)


def band_rms(v: np.ndarray, dt: float, band: tuple[float, float]) -> float:
    """RMS [same unit as ``v``] of the vector signal ``v`` (n, d) sampled every ``dt`` within
    the frequency ``band`` (4th-order Butterworth band-pass, applied forwards and backwards):
    ``sqrt(mean_t |v_band(t)|^2)``."""
    v = np.asarray(v, dtype=float)
    lo, hi = band
    nyq = 0.5 / dt
    if not 0 < lo < hi < nyq:
        raise ValueError(f"band {band} Hz must lie within (0, {nyq:g}) Hz for dt = {dt:g} s")
    sos = signal.butter(4, [lo, hi], btype="bandpass", fs=1.0 / dt, output="sos")
    if v.shape[0] < 30:
        raise ValueError(f"band_rms: need at least 30 samples, got {v.shape[0]}")
    vb = signal.sosfiltfilt(sos, v, axis=0)
    return float(np.sqrt(np.mean(np.sum(vb.reshape(len(vb), -1) ** 2, axis=1))))


def trajectory_metrics(run: TrajectoryRun, demo_end: np.ndarray | None = None) -> dict:
    """Measures of one Fig. 8 trial: outcome and reason, the check's physical metrics
    (:data:`OUTCOME_METRICS`), and on the 100 Hz record, in the trial's task frame:

    * ``final offset [mm]``: distance of the final TCP position from ``demo_end`` (e.g. the
      demonstrations' mean final position in their task frames), if given;
    * ``path length [mm]`` of the executed TCP;
    * ``set-point peak acc. [m/s^2]``: the largest acceleration of the commanded set-point,
      ``max |p_{i+1} - 2 p_i + p_{i-1}| / dt^2``: the velocity steps at the corners of
      linearly interpolated waypoints (the paper's "harsh transitions") show here;
    * ``set-point tremor [mm/s]`` and ``executed tremor [mm/s]``: RMS of the set-point's and of
      the executed TCP's velocity within the teacher's tremor band (:func:`tremor_band`,
      :func:`band_rms`): a replayed demonstration carries the hand's tremor (the paper's
      "shaky" demonstrations);
    * ``set-point speed dips``: the number of local minima of the set-point's speed (rounded to
      0.1 mm/s; a plateau counts once) deeper than :data:`SPEED_DIP` (prominence): how often
      the reference slows down and speeds up again (an LQT through a sequence of component
      means passes each mean almost at rest).
    """
    tr = run.trace
    t = np.asarray(tr.t, dtype=float)
    if t.size < 30:
        raise ValueError(f"trajectory_metrics: the record has {t.size} samples (< 30)")
    dt = float(np.median(np.diff(t)))
    p = run.local("pose")
    q = run.local("target")
    band = tremor_band()
    out = {"skill": run.skill, "method": METHOD_LABELS.get(run.method, run.method),
           "seed": run.seed, "success": run.success, "reason": run.reason}
    for k in OUTCOME_METRICS.get(run.skill, ()):
        out[k] = tr.metrics.get(k, math.nan)
    if demo_end is not None:
        out["final offset [mm]"] = 1e3 * float(np.linalg.norm(p[-1] - np.asarray(demo_end)))
    out["path length [mm]"] = 1e3 * float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    out["set-point peak acc. [m/s^2]"] = float(
        np.linalg.norm(np.diff(q, 2, axis=0), axis=1).max() / dt**2)
    out["set-point tremor [mm/s]"] = 1e3 * band_rms(np.diff(q, axis=0) / dt, dt, band)
    out["executed tremor [mm/s]"] = 1e3 * band_rms(np.diff(p, axis=0) / dt, dt, band)
    # rounded to 0.1 mm/s, so that a constant-speed segment is one flat plateau, not noise
    speed = np.round(np.linalg.norm(np.diff(q, axis=0), axis=1) / dt, 4)
    out["set-point speed dips"] = int(len(find_peaks(-speed, prominence=SPEED_DIP)[0]))
    return out


def _demo_end(skill: str) -> np.ndarray:
    return np.mean([d[-1] for d in demo_trajectories(skill)], axis=0)


def fig8_table(runs: Sequence[TrajectoryRun]):
    """One row per trial (:func:`trajectory_metrics`, the final offset from the
    demonstrations' mean final TCP position in the task frame). A pandas DataFrame."""
    if not runs:
        raise ValueError("fig8_table: no runs")
    ends = {s: _demo_end(s) for s in {r.skill for r in runs}}
    return pd.DataFrame([trajectory_metrics(r, ends[r.skill]) for r in runs])


def fig8_summary(table):
    """Per skill and method: successes out of the trials drawn, the failure reasons, and the
    medians of the numeric measures of :func:`fig8_table`."""
    rows = []
    for (skill, method), g in table.groupby(["skill", "method"], sort=False):
        fails = g.loc[~g["success"], "reason"].value_counts()
        row = {"skill": skill, "method": method, "successes": int(g["success"].sum()),
               "trials": len(g),
               "failures": ", ".join(f"{k} x{v}" for k, v in fails.items()) or "-"}
        for c in g.columns:
            if c in ("skill", "method", "seed", "success", "reason"):
                continue
            vals = pd.to_numeric(g[c], errors="coerce")
            if vals.notna().any():
                row[f"median {c}"] = float(vals.median())
        rows.append(row)
    return pd.DataFrame(rows).set_index(["skill", "method"])


#: The executed tremor of ours is "about as much as" the replay's while the ratio of their
#: medians stays within this band of 1 (above: "more than", below: "less than"); a reading of
#: a few trials, so only a clear factor is called a difference.
TREMOR_SAME_BAND = 0.2


def one_decimal(v: float) -> str:
    """``v`` with one decimal, without ``"-0.0"``."""
    v = round(float(v), 1)
    return f"{v if v else 0.0:.1f}"


def fig8_values(table, summary, n_seeds: int) -> dict:
    """Every value the Fig. 8 page glues into its text, from :func:`fig8_table` and
    :func:`fig8_summary` of ``n_seeds`` scenes per skill and method: the outcomes, per skill and
    method the medians of the measures (``<skill>_<method>_acc``, ``_trem``, ``_xtrem``,
    ``_off``, ``_len``, ``_dips``), which method has the largest set-point acceleration and
    tremor, and which of the paper's three outcomes hold. Numbers are plain values, phrases
    :class:`lfd.paper.glue.Md`."""
    labels = METHOD_LABELS

    def cell(skill, method, col):
        return summary.loc[(skill, labels[method]), col]

    band = tremor_band()
    values = {"band": Md(f"{band[0]:g}-{band[1]:g} Hz"), "n": n_seeds, "dip": 1e3 * SPEED_DIP}
    outcomes = []
    for skill in FIG8_PLANES:
        parts = []
        for m in FIG8_METHODS:
            fails = cell(skill, m, "failures")
            note = "" if fails == "-" else f" ({', '.join(f'`{f}`' for f in fails.split(', '))})"
            parts.append(f"{labels[m]} {int(cell(skill, m, 'successes'))}/{n_seeds}{note}")
        outcomes.append(f"{skill}: " + ", ".join(parts))
    values["outcomes"] = Md("; ".join(outcomes))
    measures = {"acc": "median set-point peak acc. [m/s^2]",
                "trem": "median set-point tremor [mm/s]",
                "xtrem": "median executed tremor [mm/s]", "off": "median final offset [mm]",
                "len": "median path length [mm]", "dips": "median set-point speed dips"}
    for skill in FIG8_PLANES:
        for m in FIG8_METHODS:
            for key, col in measures.items():
                values[f"{skill}_{m}_{key}"] = cell(skill, m, col)
    values["ins_rad"] = Md(", ".join(
        f"{labels[m]} {cell('insert_shaft', m, 'median tip_radial_mm'):.2f}"
        for m in FIG8_METHODS))
    values["peg_rad"] = Md(", ".join(
        f"{labels[m]} {cell('slide_peg', m, 'median peg_radial_mm'):.2f}" for m in FIG8_METHODS))
    values["ins_travel"] = Md(", ".join(
        f"{labels[m]} {one_decimal(cell('insert_shaft', m, 'median plunger_travel_mm'))}"
        for m in FIG8_METHODS))
    values["ins_above"] = Md(", ".join(
        f"{labels[m]} {one_decimal(cell('insert_shaft', m, 'median tip_above_plunger_mm'))}"
        for m in FIG8_METHODS))
    rep = table[(table.skill == "insert_shaft") & (table.method == labels["replay"])]
    values["rep_ins_noclick"] = Md(
        "did not click the shaft in" if (rep.reason == "no_click").all() else
        "ended with " + ", ".join(f"`{r}`" for r in rep.reason.unique()))
    top = {key: {s: max(FIG8_METHODS, key=lambda m, s=s, c=measures[key]: cell(s, m, c))
                 for s in FIG8_PLANES} for key in ("acc", "trem")}
    values["acc_top"] = Md(
        "the manual program, on both skills" if set(top["acc"].values()) == {"manual"} else
        "; ".join(f"{labels[m]} on {s}" for s, m in top["acc"].items()))
    values["trem_top"] = Md(
        "the replay, on both skills" if set(top["trem"].values()) == {"replay"} else
        "; ".join(f"{labels[m]} on {s}" for s, m in top["trem"].items()))
    for key, m in (("ours_ok", "ours"), ("man_ok", "manual"), ("rep_ok", "replay")):
        values[key] = int(sum(cell(s, m, "successes") for s in FIG8_PLANES))
    values["n_all"] = n_seeds * len(FIG8_PLANES)
    ok = {(s, m): int(cell(s, m, "successes")) for s in FIG8_PLANES for m in FIG8_METHODS}
    items = []
    if ok[("insert_shaft", "replay")] == 0:
        items.append("the replay fails where force is needed (the shaft's click)")
    if all(ok[(s, "manual")] == n_seeds for s in FIG8_PLANES):
        items.append("the manual programs are reliable, with a piecewise-linear, cornered motion")
    if all(ok[(s, "ours")] == n_seeds for s in FIG8_PLANES):
        items.append("ours is reliable, with a motion shaped by the demonstrations")
    values["match_list"] = Md("; ".join(items) if items else
                              "none of the three outcomes of the paper holds in these trials")
    xr = [cell(s, "ours", measures["xtrem"]) / cell(s, "replay", measures["xtrem"])
          for s in FIG8_PLANES]
    values["xtrem_cmp"] = Md("more than" if min(xr) > 1 + TREMOR_SAME_BAND else
                             "less than" if max(xr) < 1 - TREMOR_SAME_BAND else
                             "about as much as")
    values["peg_latch"] = P.PEG_LATCH_FORCE
    values["k_default"] = DEFAULT_K[2]
    values["peg_err"] = 1e3 * P.PEG_LATCH_FORCE / DEFAULT_K[2]
    peg_rep = ok[("slide_peg", "replay")]
    values["peg_rep_note"] = Md("succeeded" if peg_rep == n_seeds else
                                f"succeeded {peg_rep} times of {n_seeds}")
    return values


def fig8_speed(runs: Sequence[TrajectoryRun], seed: int | None = None,
               skills: Sequence[str] | None = None):
    """Speed of the commanded set-point over time, one panel per skill, one line per method,
    for the trials of ``seed`` (default: the first seed of the runs); the executed TCP's speed
    thin. Returns the figure."""
    if not runs:
        raise ValueError("fig8_speed: no runs")
    seed = runs[0].seed if seed is None else int(seed)
    skills = list(dict.fromkeys(r.skill for r in runs)) if skills is None else list(skills)
    fig, axes = plt.subplots(len(skills), 1, figsize=(10, 2.6 * len(skills)), squeeze=False)
    for ax, skill in zip(axes[:, 0], skills, strict=True):
        mine = [r for r in runs if r.skill == skill and r.seed == seed]
        if not mine:
            raise ValueError(f"fig8_speed: no run of {skill} with seed {seed}")
        for r in mine:
            t = np.asarray(r.trace.t, dtype=float)
            dt = float(np.median(np.diff(t)))
            color = _COLORS.get(r.method, "tab:gray")
            for which, lw, alpha, label in (("target", 1.3, 1.0, "set-point"),
                                            ("pose", 0.7, 0.6, "executed")):
                v = np.linalg.norm(np.diff(r.local(which), axis=0), axis=1) / dt
                ax.plot(t[1:], 1e3 * v, color=color, lw=lw, alpha=alpha,
                        label=f"{METHOD_LABELS.get(r.method, r.method)}: {label}")
        ax.set_title(f"{skill}, seed {seed}", fontsize=9)
        ax.set_ylabel("speed [mm/s]")
        ax.legend(fontsize=7, ncol=3, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s] from the start of the method")
    fig.tight_layout()
    return fig


def fig8(runs: Sequence[TrajectoryRun], skills: Sequence[str] | None = None,
         methods: Sequence[str] | None = None, *, show_target: bool = False):
    """The paper's Fig. 8: one row per skill (its plane of :data:`FIG8_PLANES`), one column
    per method; in each panel the executed TCP of every trial in the trial's task frame (one
    line per seed, the end marked: circle = success, cross = failure, the reason in the
    legend), the demonstrations in their own task frame (grey), and with ``show_target`` the
    set-point (thin). Returns the figure."""
    if not runs:
        raise ValueError("fig8: no runs")
    skills = list(dict.fromkeys(r.skill for r in runs)) if skills is None else list(skills)
    methods = (list(dict.fromkeys(r.method for r in runs)) if methods is None
               else list(methods))
    fig, axes = plt.subplots(len(skills), len(methods), figsize=(4.0 * len(methods),
                                                                  3.9 * len(skills)),
                             squeeze=False, sharey="row", sharex="row")
    shades = ("-", "--", "-.", ":")
    for i, skill in enumerate(skills):
        axes_names = FIG8_PLANES.get(skill, "xz")
        idx = _plane_idx(axes_names)
        demos = demo_trajectories(skill)
        for j, method in enumerate(methods):
            ax = axes[i, j]
            for m, d in enumerate(demos):
                ax.plot(1e3 * d[:, idx[0]], 1e3 * d[:, idx[1]], color="0.6", lw=1.0,
                        label="demonstrations" if m == 0 else None, zorder=1)
            mine = [r for r in runs if r.skill == skill and r.method == method]
            color = _COLORS.get(method, "tab:gray")
            for k, r in enumerate(mine):
                p = 1e3 * r.local("pose")[:, idx]
                ax.plot(p[:, 0], p[:, 1], color=color, lw=1.2, ls=shades[k % len(shades)],
                        zorder=2, label=f"seed {r.seed}: {'success' if r.success else r.reason}")
                ax.plot(p[-1, 0], p[-1, 1], marker="o" if r.success else "x", ms=7,
                        mfc="none" if r.success else None, mec=color, color=color, zorder=3)
                if show_target:
                    q = 1e3 * r.local("target")[:, idx]
                    ax.plot(q[:, 0], q[:, 1], color=color, lw=0.5, alpha=0.6, zorder=2)
            n_ok = sum(r.success for r in mine)
            ax.set_title(f"{skill}: {METHOD_LABELS.get(method, method)} ({n_ok}/{len(mine)})",
                         fontsize=9)
            ax.set_xlabel(f"{axes_names[0]} [mm] (task frame)")
            if j == 0:
                ax.set_ylabel(f"{axes_names[1]} [mm] (task frame)")
            ax.legend(fontsize=6.5, loc="best", framealpha=0.85)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
