"""The book's page *Assembly*: the seven skills chained in one workcell.

The chain (:mod:`lfd.eval.assembly`) runs once beforehand, with its video and stills, into
``data/results/assembly/``; the page reads that run and builds the scene afresh. Here are the
page's table of checks (:func:`chain_table`, the key metrics of each skill's check in
:data:`CHECK_METRICS`), the failures with what failed upstream (:func:`failure_summary`), the
stills and the freshly built scene, and the values its text glues in.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import imageio.v3 as iio
import matplotlib.pyplot as plt
import mujoco
import numpy as np

from lfd.paper.glue import Md
from lfd.paper.tables import assembly

__all__ = ["CHECK_METRICS", "run_values", "chain_table", "failure_summary", "plot_stills",
           "render_scene", "same_draws"]

#: Per skill, the metrics of its check that the table shows: lift and pad forces for the picks,
#: the key in the tunnel and the latch for mount_gear, the plunger for insert_shaft, the washer
#: and the teeth for slide_peg, the pins and the force for press_pcb.
CHECK_METRICS: dict[str, list[str]] = {
    "grasp_gear": ["lift_mm", "pad_forces"], "pick_shaft": ["lift_mm", "pad_forces"],
    "pick_peg": ["lift_mm", "pad_forces"],
    "mount_gear": ["key_lateral_mm", "key_from_end_mm", "latch_travel_mm"],
    "insert_shaft": ["tip_radial_mm", "tip_above_plunger_mm", "plunger_travel_mm"],
    "slide_peg": ["peg_radial_mm", "teeth_angle_error_deg", "washer_travel_mm"],
    "press_pcb": ["pin_depth_mm", "peak_force", "press_site_dist_mm"]}


def run_values(res: assembly.AssemblyResult, video: Path) -> dict:
    """The text's values of the saved run: skills passed, simulated and wall time, the video's
    size and the scripted transfers' total time."""
    return {"n_success": res.n_success, "n_skills": len(res.outcomes), "sim_time": res.sim_time,
            "wall_time": res.wall_s, "video_mb": video.stat().st_size / 1e6,
            "transfer_total": sum(o.transfer_before for o in res.outcomes)}


def chain_table(res: assembly.AssemblyResult):
    """Each skill's check in chain order: outcome, timing, re-plans and the metrics of
    :data:`CHECK_METRICS`."""
    outcomes = {o.skill: o for o in res.outcomes}
    table = assembly.table(res)
    table["check metrics"] = [", ".join(f"{k} = {outcomes[s].metrics.get(k)}"
                                        for k in CHECK_METRICS[s]) for s in table.index]
    return table[["success", "reason", "start [s]", "duration [s]", "transfer before [s]",
                  "re-plans", "re-plan median [ms]", "check metrics"]]


def failure_summary(outcomes: Sequence, chain: Sequence[str] = assembly.CHAIN) -> Md:
    """The failed skills of a chain (outcomes with ``skill``, ``success``, ``reason``), each
    with the failures upstream of it, as a Markdown list."""
    lines = []
    for o in outcomes:
        if o.success:
            continue
        k = chain.index(o.skill)
        before = [p.skill for p in outcomes[:k] if not p.success]
        upstream = (f" (after the failure of {', '.join(before)} upstream)" if before
                    else " (every skill before it passed)")
        lines.append(f"* `{o.skill}`: **{o.reason}**{upstream}")
    return Md("Failures in this chain:\n\n" + "\n".join(lines) if lines
              else "Every skill of this chain passed its check.")


def plot_stills(res: assembly.AssemblyResult, stills_dir: Path, seed: int):
    """The saved close-up of each station at its skill's check, titled with the outcome."""
    outcomes = {o.skill: o for o in res.outcomes}
    stills = sorted(Path(stills_dir).glob("*.png"), key=lambda p: assembly.CHAIN.index(p.stem))
    fig, axes = plt.subplots(2, 4, figsize=(13, 5.2))
    for ax in axes.flat:
        ax.axis("off")
    for ax, path in zip(axes.flat, stills):
        o = outcomes[path.stem]
        ax.imshow(iio.imread(path))
        ax.set_title(f"{path.stem}: {o.reason}", fontsize=9,
                     color="tab:green" if o.success else "tab:red")
    fig.suptitle(f"The close-up of each station at the skill's check (chain seed {seed})")
    fig.tight_layout()
    return fig


def render_scene(seed: int):
    """Build the assembly scene of ``seed`` now and render it before the first skill (camera
    ``assembly``); returns the scene and the figure."""
    scene = assembly.AssemblyScene(seed)
    r = mujoco.Renderer(scene.model, height=420, width=640)
    mujoco.mj_forward(scene.model, scene.data)
    r.update_scene(scene.data, camera="assembly")
    img = r.render().copy()
    r.close()
    fig, ax = plt.subplots(figsize=(8, 5.3))
    ax.imshow(img)
    ax.axis("off")
    ax.set_title(f"The assembly scene of seed {seed}: {scene.model.nbody} bodies, "
                 f"{scene.model.ngeom} geoms, {scene.model.neq - 1} grasp welds (off)")
    return scene, fig


def _builtin(x):
    """numpy arrays and scalars as JSON writes them (``json.dumps``'s ``default``)."""
    return x.tolist() if isinstance(x, np.ndarray) else x.item()


def same_draws(info: Mapping, saved: Mapping) -> bool:
    """Whether a scene's random draws (``info``, numpy values) are those of a saved run
    (``saved``, read from its JSON): compared after the same JSON round trip."""
    return json.loads(json.dumps(dict(info), default=_builtin)) == saved
