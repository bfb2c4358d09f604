"""The book's page *New poses*: success when the part is moved beyond the demonstrations.

The sweep (:mod:`lfd.eval.new_poses`, stored in ``data/results/new_poses.csv|json``) runs every
method with the part shifted along one direction and rotated about the vertical; the page reads
it. Here are its figures (success against shift and yaw, the frame weights, the reach map, the
scenes at the sweep's extremes) and the values its text glues in: how far each method keeps
its success (:func:`holds_up_to`, at :data:`HOLD_THRESHOLD`), the pooled counts of the moved
trials, and why the learned skill falls short (:func:`frame_values`: the spread of the
demonstrations' frames and the share of the part's frame in the components' precision).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from lfd.paper.glue import Md
from lfd.paper.tables import new_poses
from lfd.sim.tasks import params as P

__all__ = ["HOLD_THRESHOLD", "METHOD_COLORS", "REACH_MARKS", "sweep_values", "plot_success",
           "cell", "holds_up_to", "pooled", "success_values", "frame_spread", "frame_values",
           "plot_frame_weights", "moved_table", "plot_reach", "plot_offsets"]

#: A method "holds" a skill up to the largest level (shift or yaw) below which every level keeps
#: at least this success rate: the page asks where a method stops working, not where it loses a
#: trial, so one failure in a few trials per cell does not end the range, a clear drop does.
HOLD_THRESHOLD = 0.8
#: Colours of the methods in the figures.
METHOD_COLORS = {"ours": "C0", "pose": "C1", "replay": "C2", "manual": "C3"}
#: Marker and colour of each feasibility reason of the reach map.
REACH_MARKS = {"feasible": ("o", "C2"), "out_of_reach": ("x", "C3"),
               "collides_with_robot": ("s", "C1"), "off_table": ("^", "0.5")}


def sweep_values(meta: Mapping) -> dict:
    """The sweep's settings the text quotes: trials per cell, the largest shift and yaw, and
    the training randomisation of the fixture (:mod:`lfd.sim.tasks.params`)."""
    return {"n_trials": int(meta["trials"]), "max_shift_cm": 100 * max(meta["shifts_m"]),
            "max_yaw": max(meta["yaws_deg"]), "jitter_xy_mm": 1e3 * P.JITTER_FIXTURE_XY,
            "jitter_yaw": np.degrees(P.JITTER_FIXTURE_YAW), "threshold_pct": 100 * HOLD_THRESHOLD}


def plot_success(curves, skills: Sequence[str], methods: Sequence[str], n_trials: int):
    """Success rate with its Wilson interval against the shift (top row, yaw 0) and the yaw
    (bottom row, shift 0), one column per skill; returns the figure."""
    fig, axes = plt.subplots(2, len(skills), figsize=(3.3 * len(skills), 6.2), sharey=True,
                             squeeze=False)
    for row, (axis, unit) in enumerate((("shift", "shift [cm]"), ("yaw", "yaw [deg]"))):
        for col, skill in enumerate(skills):
            ax = axes[row, col]
            for j, method in enumerate(methods):
                c = curves[(curves["axis"] == axis) & (curves["skill"] == skill)
                           & (curves["method"] == method)]
                if c.empty:
                    continue
                span = c["level"].max() or 1.0
                x = c["level"] + (j - 1.5) * 0.012 * span  # small offsets: bars do not overlap
                ax.errorbar(x, c["rate"], yerr=[c["rate"] - c["ci_low"], c["ci_high"] - c["rate"]],
                            marker="o", ms=4, capsize=2, lw=1.3, elinewidth=0.8, alpha=0.85,
                            color=METHOD_COLORS[method], label=method)
            ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel(unit)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(skill)
        axes[row, 0].set_ylabel("success rate")
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"Success against the part's shift (top, yaw 0) and yaw (bottom, shift 0); "
                 f"{n_trials} trials per point, Wilson 95 % intervals", fontsize=10)
    fig.tight_layout()
    return fig


def cell(summary, skill: str, method: str, shift: float = 0.0, yaw: float = 0.0):
    """The summary row of one cell (None if it is missing or the method does not apply)."""
    r = summary[(summary["skill"] == skill) & (summary["method"] == method)
                & np.isclose(summary["shift_m"], shift) & np.isclose(summary["yaw_deg"], yaw)]
    return None if r.empty or pd.isna(r.iloc[0]["successes"]) else r.iloc[0]


def holds_up_to(summary, skill: str, method: str, axis: str, levels: Sequence[float],
                threshold: float = HOLD_THRESHOLD):
    """Largest level of ``axis`` ("shift" or "yaw") up to which every level keeps a rate
    ``>= threshold`` (None: not even the unmoved part)."""
    last = None
    for lv in sorted(levels):
        r = cell(summary, skill, method, *((lv, 0.0) if axis == "shift" else (0.0, lv)))
        if r is None or r["rate"] < threshold:
            break
        last = lv
    return last


def pooled(curves, method: str, axis: str, skip_zero: bool = True) -> tuple[int, int]:
    """Successes and trials of a method over all skills and the (nonzero) levels of an axis."""
    c = curves[(curves["method"] == method) & (curves["axis"] == axis)]
    if skip_zero:
        c = c[c["level"] > 0]
    return int(c["successes"].sum()), int(c["trials"].sum())


def _reach(v, unit: str) -> str:
    if v is None:
        return "never"
    if v == 0:
        return "only unmoved"
    return f"up to {100 * v:g} cm" if unit == "cm" else f"up to {v:g} deg"


def success_values(trials, summary, curves, meta: Mapping, skills: Sequence[str],
                   methods: Sequence[str]) -> dict:
    """The text's success values: ``per_skill`` (a Markdown list: per method the unmoved count,
    how far it holds, the counts at the largest shift and yaw), per method the pooled moved
    counts (``<m>_shift_k``, ``_n``, ``_pct``, the same for ``yaw``) and the unmoved ones
    (``<m>_zero_k``, ``_n``), the most frequent failures of ``ours`` with the part moved, and
    the method with the highest mean success over the moved levels."""
    shifts, yaws = meta["shifts_m"], meta["yaws_deg"]
    lines = []
    for skill in skills:
        parts = []
        for method in methods:
            r0 = cell(summary, skill, method)
            if r0 is None:
                continue
            hs = holds_up_to(summary, skill, method, "shift", shifts)
            hy = holds_up_to(summary, skill, method, "yaw", yaws)
            rs = cell(summary, skill, method, max(shifts))
            ry = cell(summary, skill, method, 0.0, max(yaws))
            parts.append(f"{method} {int(r0['successes'])}/{int(r0['trials'])} unmoved, "
                         f">= {100 * HOLD_THRESHOLD:.0f} % {_reach(hs, 'cm')} and "
                         f"{_reach(hy, 'deg')}, "
                         f"{int(rs['successes'])}/{int(rs['trials'])} at {100 * max(shifts):g} cm, "
                         f"{int(ry['successes'])}/{int(ry['trials'])} at {max(yaws):g} deg")
        lines.append(f"- **{skill}**: " + "; ".join(parts) + ".")
    v = {"per_skill": Md("\n".join(lines))}
    for m in methods:
        for axis in ("shift", "yaw"):
            k, n = pooled(curves, m, axis)
            v[f"{m}_{axis}_k"], v[f"{m}_{axis}_n"] = k, n
            v[f"{m}_{axis}_pct"] = 100.0 * k / n if n else float("nan")
        unmoved = [cell(summary, s, m) for s in skills if cell(summary, s, m) is not None]
        v[f"{m}_zero_k"] = int(sum(r["successes"] for r in unmoved))
        v[f"{m}_zero_n"] = int(sum(r["trials"] for r in unmoved))
    mv = trials[(trials["method"] == "ours") & ~trials["success"]
                & ((trials["shift_m"] > 0) | (trials["yaw_deg"] > 0))]["reason"].value_counts()
    v["ours_moved_fails"] = Md(", ".join(f"`{r}` ({c})" for r, c in mv.head(4).items())
                               or "none")
    best = max(methods, key=lambda m: sum(pooled(curves, m, a)[0]
                                          / max(1, pooled(curves, m, a)[1])
                                          for a in ("shift", "yaw")))
    v["best_method"] = Md(f"`{best}`")
    return v


def frame_spread(meta: Mapping, skills: Sequence[str]):
    """Per skill the spread of the demonstrations' start pose in the task frame (recorded by
    the sweep, else :func:`lfd.eval.new_poses.demo_frame_spread`) and the share ``w_pos`` of
    the part's frame in the position precision (mean of the last three components, min, max);
    returns the table and the per-skill weights (:func:`lfd.eval.new_poses.sweep_frame_weights`)."""
    spread = pd.DataFrame({s: meta.get("demo_frame_spread", {}).get(s)
                           or new_poses.demo_frame_spread(s) for s in skills}).T
    weights = {s: new_poses.sweep_frame_weights(meta, s) for s in skills}
    spread["w_pos last 3 (mean)"] = [weights[s]["w_pos"].iloc[-3:].mean() for s in skills]
    spread["w_pos min"] = [weights[s]["w_pos"].min() for s in skills]
    spread["w_pos max"] = [weights[s]["w_pos"].max() for s in skills]
    return spread, weights


def frame_values(spread) -> dict:
    """The text's values of the frame analysis: the largest spreads, the range of ``w_pos``,
    the shift that uses up the press-site tolerance at the largest ``w`` of the last
    components, ``(1 - w) d = tol``, and the mechanisms' margins it is compared with."""
    return {"spread_mm_max": spread["range_mm"].astype(float).max(),
            "spread_yaw_max": spread["yaw_range_deg"].astype(float).max(),
            "w_last_min": spread["w_pos last 3 (mean)"].min(),
            "w_last_max": spread["w_pos last 3 (mean)"].max(),
            "w_max": spread["w_pos max"].max(), "site_tol_mm": 1e3 * P.PCB_SITE_TOL,
            "d_site_cm": 100 * P.PCB_SITE_TOL / (1.0 - spread["w_pos last 3 (mean)"].max()),
            "chamfer_mm": 1e3 * P.HOLE_CHAMFER, "attach_mm": 1e3 * P.PEG_ATTACH_TOL,
            "key_play_mm": 1e3 * 0.5 * (P.TUNNEL_WIDTH - P.GEAR_KEY_SIZE[0]),
            "site_x_cm": 100 * abs(P.PCB_SITES[0][0]), "slide_cm": 100 * P.MOUNT_SLIDE}


def plot_frame_weights(weights: Mapping, skills: Sequence[str]):
    """The share of the part's frame in each component's position and rotation precision."""
    fig, ax = plt.subplots(1, 2, figsize=(10, 3), sharey=True)
    for s in skills:
        w = weights[s]
        ax[0].plot(w["component"] / max(1, len(w) - 1), w["w_pos"], marker=".", label=s)
        ax[1].plot(w["component"] / max(1, len(w) - 1), w["w_rot"], marker=".", label=s)
    for a, t in zip(ax, ("position", "rotation"), strict=True):
        a.axhline(1.0, color="k", lw=0.6, ls=":")
        a.axhline(0.5, color="k", lw=0.6, ls=":")
        a.set_xlabel("component (0 = first, 1 = last)")
        a.set_title(f"share of the part's frame in the {t} precision")
        a.grid(alpha=0.3)
    ax[0].set_ylabel("w (1 = follows the part)")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def moved_table(summary, meta: Mapping):
    """Successes per moved cell ("k/n (failures)"), one column per shift and yaw level."""
    shifts, yaws = meta["shifts_m"], meta["yaws_deg"]
    moved = summary[(summary["shift_m"] > 0) | (summary["yaw_deg"] > 0)].copy()
    moved = moved[moved["successes"].notna()]
    moved["offset"] = [f"{100 * s:g} cm" if s > 0 else f"{y:g} deg"
                       for s, y in zip(moved["shift_m"], moved["yaw_deg"], strict=True)]
    moved["result"] = [f"{int(k)}/{int(n)}" + (f" ({f})" if f else "")
                       for k, n, f in zip(moved["successes"], moved["trials"], moved["failures"],
                                          strict=True)]
    table = moved.pivot_table(index=["skill", "method"], columns="offset", values="result",
                              aggfunc="first", sort=False)
    order = [f"{100 * s:g} cm" for s in shifts if s > 0] + [f"{y:g} deg" for y in yaws if y > 0]
    return table[[c for c in order if c in table.columns]]


def plot_reach(reach, meta: Mapping):
    """The reach map of :func:`lfd.eval.new_poses.reach_map` (marker per reason) with the
    sweep's shifts and the robot base, in world coordinates seen from above."""
    fig, ax = plt.subplots(figsize=(5.5, 4.6))
    for why, g in reach.groupby("reason"):
        m, c = REACH_MARKS.get(why, ("*", "k"))
        ax.scatter(g["y"], g["x"], marker=m, c=c, s=55, label=why)
    d = np.radians(meta["direction_deg"])
    sx = [P.ASSEMBLY_XY[0] + s * np.cos(d) for s in meta["shifts_m"]]
    sy = [P.ASSEMBLY_XY[1] + s * np.sin(d) for s in meta["shifts_m"]]
    ax.plot(sy, sx, "k.-", lw=1, label="the sweep's shifts")
    ax.scatter([0], [0], marker="P", c="k", s=90, label="robot base")
    ax.set_xlabel("world y [m] (left +)")
    ax.set_ylabel("world x [m] (forward)")
    ax.invert_xaxis()
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("insert_shaft: feasibility of the casing's position (yaw 0)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_offsets(meta: Mapping, skill: str = "press_pcb"):
    """The scene of the sweep's first trial seed unmoved, at the largest shift and at the
    largest yaw (:func:`lfd.eval.new_poses.render_scene`)."""
    seed0 = int(meta["trial_seeds"][0])
    shifts, yaws, direction = meta["shifts_m"], meta["yaws_deg"], meta["direction_deg"]
    shows = [("unmoved", new_poses.Offset(0.0, 0.0, direction)),
             (f"shift {100 * max(shifts):g} cm", new_poses.Offset(max(shifts), 0.0, direction)),
             (f"yaw {max(yaws):g} deg", new_poses.Offset(0.0, max(yaws), direction))]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (title, off) in zip(axes, shows, strict=True):
        ax.imshow(new_poses.render_scene(skill, seed0, off, width=480, height=360))
        ax.set_title(f"{skill}, {title}", fontsize=10)
        ax.axis("off")
    fig.tight_layout()
    return fig
