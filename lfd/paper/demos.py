"""Plots of demonstrations for the book's chapter *Demonstrations* (matplotlib only).

Every function takes loaded :class:`lfd.demo.Demo` s (e.g. ``load_demos("data/demos/<skill>")``)
and draws into the axes it is given (or a new figure); no algorithm lives here.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy import signal

from lfd.demo import Demo, load_demos
from lfd.manifolds import quat_to_matrix
from lfd.sim.tasks import params as P
from lfd.sim.teacher import HAND_STIFFNESS, PUSH_FORCE, STAGE_NAMES

__all__ = [
    "force_thresholds",
    "stage_spans",
    "shade_stages",
    "plot_positions",
    "plot_paths",
    "plot_force_z",
    "plot_stage_stiffness",
    "tremor_velocity",
    "velocity_psd",
    "plot_tremor",
    "skill_overview",
    "dataset_table",
    "stiffness_table",
    "push_force_summary",
    "plot_hand_vs_sensor",
]

#: Colours of successive demonstrations.
DEMO_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
#: Background colours of successive stages.
STAGE_COLORS = ("#f2f2f2", "#e2ecf7", "#f7eadb", "#e4f2e1", "#f3e1ef", "#efefd5")


def force_thresholds(skill: str) -> list[tuple[float, str, str]]:
    """The scene's force thresholds of ``skill`` as ``(value [N], label, colour)``, from
    :mod:`lfd.sim.tasks.params` (nominal values; each trial spreads them by
    ``BREAKAWAY_SPREAD``)."""
    s = P.BREAKAWAY_SPREAD
    if skill == "insert_shaft":
        return [(P.SHAFT_CLICK_FORCE * (1 + s), f"click breakaway (max, {P.SHAFT_CLICK_FORCE:g} N"
                 f" +{100 * s:g} %)", "tab:red")]
    if skill == "press_pcb":
        return [(2 * P.PCB_PIN_FORCE * (1 + s), "site 1 seats pins 1+2 (max)", "tab:green"),
                (P.PCB_PIN_FORCE * (1 + s), "site 2 seats pin 3 (max)", "tab:olive"),
                (P.PCB_DAMAGE_FORCE, "board damage (20 ms mean)", "tab:red")]
    if skill == "mount_gear":
        return [(P.MOUNT_LATCH_FORCE * (1 + s), "seat latch breakaway (max)", "tab:red")]
    if skill == "slide_peg":
        return [(P.PEG_LATCH_FORCE * (1 + s), "washer breakaway (max)", "tab:red")]
    return []


def stage_spans(demo: Demo) -> list[tuple[int, str, float, float]]:
    """``(index, name, t_start, t_end)`` of each stage of ``demo`` from its stage labels."""
    if demo.stage is None:
        raise ValueError("the demonstration has no stage labels")
    names = demo.meta.get("stage_names") or [str(i) for i in range(int(demo.stage.max()) + 1)]
    out = []
    for i in np.unique(demo.stage):
        rows = np.flatnonzero(demo.stage == i)
        t1 = demo.t[min(rows[-1] + 1, demo.T - 1)]
        out.append((int(i), names[int(i)], float(demo.t[rows[0]]), float(t1)))
    return out


def shade_stages(ax, demo: Demo, labels: bool = True) -> None:
    """Shade the stages of ``demo`` in the background of a time plot, names on top."""
    for i, name, t0, t1 in stage_spans(demo):
        ax.axvspan(t0, t1, color=STAGE_COLORS[i % len(STAGE_COLORS)], zorder=0, lw=0)
        if labels:
            ax.text(0.5 * (t0 + t1), 1.0, name, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7, color="0.3")


def _ax(ax, figsize=(6, 3)):
    if ax is None:
        _, ax = plt.subplots(figsize=figsize)
    return ax


def plot_positions(demos: Sequence[Demo], ax=None, relative: bool = True):
    """x, y, z of the TCP over time for every demonstration (solid, dashed, dotted lines);
    ``relative``: minus the start position, in mm."""
    ax = _ax(ax)
    shade_stages(ax, demos[0])
    for m, d in enumerate(demos):
        p = d.pose[:, :3] - (d.pose[0, :3] if relative else 0.0)
        for k, ls in enumerate(("-", "--", ":")):
            ax.plot(d.t, 1e3 * p[:, k], ls=ls, color=DEMO_COLORS[m % len(DEMO_COLORS)], lw=1.2,
                    label=f"{'xyz'[k]} ({('solid', 'dashed', 'dotted')[k]})" if m == 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position - start [mm]" if relative else "position [mm]")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_paths(demos: Sequence[Demo], axes=None, part: str | None = None):
    """Top (x-y, equal axes) and side (x-z) views of the TCP paths in mm; a dot at each start,
    and in the top view the start position of ``part`` (e.g. the skill's second frame) as a
    cross."""
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(7, 3))
    for m, d in enumerate(demos):
        c = DEMO_COLORS[m % len(DEMO_COLORS)]
        p = 1e3 * d.pose[:, :3]
        for ax, (i, j) in zip(axes, ((0, 1), (0, 2))):
            ax.plot(p[:, i], p[:, j], color=c, lw=1.2, label=f"demo {m}")
            ax.plot(p[0, i], p[0, j], "o", color=c, ms=4)
        if part is not None and part in d.parts:
            q = 1e3 * d.parts[part][0, :3]
            axes[0].plot(q[0], q[1], "x", color=c, ms=7, mew=1.5)
    for ax, lab in zip(axes, (("x [mm]", "y [mm]"), ("x [mm]", "z [mm]"))):
        ax.set_xlabel(lab[0])
        ax.set_ylabel(lab[1])
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].set_title("top view", fontsize=9)
    axes[1].set_title("side view", fontsize=9)
    axes[0].legend(fontsize=7)
    return axes


def plot_force_z(demos: Sequence[Demo], skill: str | None = None, ax=None):
    """Measured z force (environment on the tool, N) of every demonstration, with the scene's
    thresholds (:func:`force_thresholds`) as horizontal lines."""
    ax = _ax(ax)
    shade_stages(ax, demos[0])
    skill = skill or demos[0].skill
    for m, d in enumerate(demos):
        ax.plot(d.t, d.wrench[:, 2], color=DEMO_COLORS[m % len(DEMO_COLORS)], lw=1.1,
                label=f"demo {m}")
    for v, label, c in force_thresholds(skill):
        ax.axhline(v, color=c, ls="--", lw=1)
        ax.text(ax.get_xlim()[0], v, " " + label, color=c, fontsize=7, va="bottom")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("$f_z$ [N]")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 0.9))
    return ax


def plot_stage_stiffness(demo: Demo, ax=None, axis: int = 2):
    """The teacher's true stiffness over time as a step plot from the stage labels:
    translational ``K[axis, axis]`` (N/m, left) and rotational ``K[axis, axis]`` (Nm/rad, right)
    of each stage (world frame, ``demo.meta["teacher"]["stages"]``); thin grey lines: the
    applied stiffness with its 0.1 s ramps (``demo.extras["hand_stiffness"]``)."""
    ax = _ax(ax)
    shade_stages(ax, demo)
    stages = {s["index"]: s for s in demo.meta["teacher"]["stages"]}
    kt = np.array([stages[i]["K_trans"][axis][axis] for i in demo.stage])
    kr = np.array([stages[i]["K_rot"][axis][axis] for i in demo.stage])
    ax.step(demo.t, kt, where="post", color="tab:blue", lw=1.6, label="translational")
    if "hand_stiffness" in demo.extras:
        ax.plot(demo.t, demo.extras["hand_stiffness"][:, axis, axis], color="0.5", lw=0.6)
    ax.set_ylabel(f"$K_{{{'xyz'[axis]}{'xyz'[axis]}}}$ [N/m]", color="tab:blue")
    ax.set_xlabel("t [s]")
    ax.set_ylim(0, 1.15 * kt.max())
    ax2 = ax.twinx()
    ax2.step(demo.t, kr, where="post", color="tab:red", lw=1.4, ls="--", label="rotational")
    ax2.set_ylabel(f"$K^{{rot}}_{{{'xyz'[axis]}{'xyz'[axis]}}}$ [Nm/rad]", color="tab:red")
    ax2.set_ylim(0, 1.15 * kr.max())
    lines = ax.get_lines()[:1] + ax2.get_lines()[:1]
    ax.legend(lines, [ln.get_label() for ln in lines], fontsize=7, loc="upper left",
              bbox_to_anchor=(0.0, 0.9))
    return ax, ax2


def tremor_velocity(demo: Demo, window: int = 31) -> np.ndarray:
    """High-passed TCP velocity (T, 3) [m/s]: the twist minus a cubic Savitzky-Golay smoothing
    over ``window`` samples (0.31 s at 100 Hz; passes what is faster than ~3 Hz)."""
    v = demo.twist[:, :3]
    w = min(window, (len(v) - 1) // 2 * 2 + 1)
    return v - signal.savgol_filter(v, w, 3, axis=0)


def velocity_psd(demo: Demo, nperseg: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """Welch power spectral density of :func:`tremor_velocity`, summed over x, y, z:
    ``(f [Hz], PSD [(m/s)^2/Hz])``."""
    fs = 1.0 / demo.dt
    v = tremor_velocity(demo)
    f, P = signal.welch(v, fs=fs, nperseg=min(nperseg, len(v)), axis=0)
    return f, P.sum(axis=1)


def plot_tremor(demo: Demo, axes=None, t0: float | None = None, span: float = 0.5):
    """Left: a ``span``-second zoom of the high-passed velocity (mm/s); right: its spectrum
    with the 8-12 Hz physiological tremor band shaded and the teacher's tremor centre drawn."""
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(8, 2.8))
    v = 1e3 * tremor_velocity(demo)
    if t0 is None:
        t0 = 0.5 * (demo.t[0] + demo.t[-1]) - 0.5 * span
    sel = (demo.t >= t0) & (demo.t <= t0 + span)
    for k in range(3):
        axes[0].plot(demo.t[sel], v[sel, k], lw=1, label="xyz"[k])
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("high-passed velocity [mm/s]")
    axes[0].legend(fontsize=7, ncol=3)
    f, P = velocity_psd(demo)
    axes[1].axvspan(8, 12, color="#f7eadb", lw=0)
    axes[1].semilogy(f, P, color="k", lw=1.2)
    tr = demo.meta.get("teacher", {}).get("tremor")
    if tr:
        axes[1].axvline(tr["f0_hz"], color="tab:red", ls="--", lw=1,
                        label=f"tremor centre {tr['f0_hz']:.1f} Hz")
        axes[1].legend(fontsize=7)
    axes[1].set_xlabel("f [Hz]")
    axes[1].set_ylabel("PSD [(m/s)$^2$/Hz]")
    axes[1].set_xlim(0, f[-1])
    return axes


def tunnel_end_force(demos: Sequence[Demo]) -> float:
    """Mean force [N] along mount_gear's tunnel (fixture y) that the sensor reads in the push
    stage: the end wall's push-back on the key that the teacher keeps against it, over ``demos``."""
    forces = []
    for d in demos:
        R = quat_to_matrix(np.asarray(d.parts["casing"]).reshape(-1, 7)[-1, 3:])
        push = d.stage == list(d.meta["stage_names"]).index("push")
        forces.append(-(d.wrench[push, :3] @ R)[:, 1].mean())
    return float(np.mean(forces))


def skill_overview(demos: Sequence[Demo], skill: str | None = None):
    """One figure per skill: positions over time, top and side views of the paths, the z force
    with the scene's thresholds, and the teacher's stage stiffness (z)."""
    skill = skill or demos[0].skill
    fig = plt.figure(figsize=(12, 6.2), layout="constrained")
    gs = fig.add_gridspec(2, 4)
    plot_positions(demos, fig.add_subplot(gs[0, :2]))
    part = demos[0].meta["frames"][1] if len(demos[0].meta.get("frames", [])) > 1 else None
    plot_paths(demos, [fig.add_subplot(gs[0, 2]), fig.add_subplot(gs[0, 3])], part=part)
    plot_force_z(demos, skill, fig.add_subplot(gs[1, :2]))
    plot_stage_stiffness(demos[0], fig.add_subplot(gs[1, 2:]))
    fig.suptitle(f"{skill}: {len(demos)} demonstrations", fontsize=11)
    return fig


def dataset_table(root, skills: Sequence[str]):
    """A pandas DataFrame summarising the dataset under ``root`` (its manifest and files):
    M, steps, discards, and the largest measured push force per skill."""
    root = Path(root)
    manifest = json.loads((root / "manifest.json").read_text())["skills"]
    rows = []
    for s in skills:
        e = manifest[s]
        demos = load_demos(root / e["dir"])
        rows.append({
            "skill": s,
            "M": e["kept"],
            "discarded": e["discarded"],
            "T nominal [s]": e["T_nominal_s"],
            "steps": ", ".join(str(f["steps"]) for f in e["files"]),
            "stages": ", ".join(e["stage_names"]),
            "frames": ", ".join(e["frames"]),
            "peak f_z [N]": ", ".join(f"{d.wrench[:, 2].max():.1f}" for d in demos),
        })
    return pd.DataFrame(rows).set_index("skill")


def stiffness_table():
    """The teacher's stage stiffness (:data:`lfd.sim.teacher.HAND_STIFFNESS`) as a DataFrame:
    translational (x, y, z) in N/m and rotational (x, y, z) in Nm/rad, task frame."""
    rows = []
    for skill, names in STAGE_NAMES.items():
        for name in dict.fromkeys(names):
            s = HAND_STIFFNESS[skill][name]
            rows.append({"skill": skill, "stage": name,
                         "K trans x,y,z [N/m]": " / ".join(f"{v:g}" for v in s.k_trans),
                         "K rot x,y,z [Nm/rad]": " / ".join(f"{v:g}" for v in s.k_rot),
                         "push target [N]": PUSH_FORCE.get(skill) if name in ("push", "press")
                         else ""})
    return pd.DataFrame(rows).set_index(["skill", "stage"])


def _trial_thresholds(d: Demo) -> dict[str, float]:
    """The breakaway forces of this demonstration's trial (nominal x its random scale)."""
    info, skill = d.meta.get("task", {}), d.skill
    if skill == "insert_shaft":
        return {"click": P.SHAFT_CLICK_FORCE * info["click_force_scale"]}
    if skill == "mount_gear":
        return {"latch": P.MOUNT_LATCH_FORCE * info["latch_force_scale"]}
    if skill == "slide_peg":
        return {"washer": P.PEG_LATCH_FORCE * info["latch_force_scale"]}
    if skill == "press_pcb":
        return {"site 1 (pins 1+2)": P.PCB_PIN_FORCE * (info["pin1_force_scale"]
                                                        + info["pin2_force_scale"]),
                "site 2 (pin 3)": P.PCB_PIN_FORCE * info["pin3_force_scale"]}
    return {}


def push_force_summary(dataset: dict[str, Sequence[Demo]]):
    """Per demonstration of the forceful skills: the trial's breakaway force(s), the peak and the
    final (last 0.2 s, median) measured ``f_z`` of each push/press stage, and the teacher's
    target. A pandas DataFrame."""
    rows = []
    for skill, demos in dataset.items():
        for m, d in enumerate(demos):
            th = _trial_thresholds(d)
            pushes = [i for i, n in enumerate(d.meta["stage_names"]) if n in ("push", "press")]
            if not pushes:
                continue
            needs = list(th.items())
            if len(needs) != len(pushes):  # one breakaway for every push stage
                needs = needs[:1] * len(pushes)
            for j, (k, (name, value)) in enumerate(zip(pushes, needs)):
                rows_k = np.flatnonzero(d.stage == k)
                tail = rows_k[d.t[rows_k] >= d.t[rows_k[-1]] - 0.2]
                rows.append({"skill": skill, "demo": m, "stage": f"{d.meta['stage_names'][k]}"
                             + (f" {j + 1}" if len(pushes) > 1 else ""),
                             "needed [N]": f"{name}: {value:.1f}",
                             "peak f_z [N]": round(float(d.wrench[rows_k, 2].max()), 1),
                             "final f_z [N]": round(float(np.median(d.wrench[tail, 2])), 1),
                             "teacher target [N]": d.meta["teacher"]["push_force_target_n"]})
    return pd.DataFrame(rows).set_index(["skill", "demo", "stage"])


def plot_hand_vs_sensor(demo: Demo, ax=None, axis: int = 2):
    """The hand's force on the robot (``extras["hand_wrench"]``, not measured) and the wrist
    sensor's reading (``wrench``) along ``axis``: in free space the hand works against the
    robot's inertia and the sensor reads almost nothing; in quasi-static contact the two
    balance (``f = -F_h``)."""
    ax = _ax(ax, figsize=(8, 3))
    shade_stages(ax, demo)
    ax.plot(demo.t, demo.extras["hand_wrench"][:, axis], color="tab:purple", lw=1.2,
            label="hand on the robot $F_h$ (above the sensor)")
    ax.plot(demo.t, -demo.wrench[:, axis], color="k", lw=1.0,
            label="$-f$: minus the sensor reading")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"force {'xyz'[axis]} [N]")
    ax.legend(fontsize=7, loc="lower left")
    return ax
