"""Tracking error of the impedance controller on a plant that is not its model (issue 13).

The paper needed "a manual shift in the object frame ... to compensate for the tracking error of
the underlying impedance controller ... due to robot model mismatch" (Sec. VI-B). This module
measures that error at a plant level (:data:`lfd.sim.tasks.params.PLANT`) in the empty workcell
(the robot on the table, :func:`lfd.sim.world.workcell_spec`), with the controller's one damping
rule, at a stiffness ``K`` (default the paper's initial 400 N/m, 40 Nm/rad):

free motion
    From the home posture the attractor moves by minimum-jerk timing (``move_s``; its velocity
    and acceleration fed forward as eq. 8's ``y*'`` and ``y*''``) to a point
    above the table (fingertips ``clearance`` above it) and holds for ``hold_s``.
    ``free_mm``: the mean distance TCP - attractor over the last ``window_s`` of the hold (the
    steady-state error); ``free_peak_mm``: its largest value during the move (the lag).
contact
    The attractor then moves down (``press_s``) to ``depth`` below the table surface under the
    fingertips and holds. Over the last ``window_s``: ``contact_lateral_mm``, the horizontal
    distance TCP - attractor (the table's friction holds the tool where it lands), and
    ``contact_force_mm``, the force error along the push expressed as an attractor offset,
    ``(f_z - K_z (z - z_d)) / K_z`` (``f_z`` the calibrated wrist sensor, what the
    environment pushes back with; ``K_z (z_d - z)`` what eq. 3 commands): the shift of the
    attractor that would give the force the skill asked for. The commanded force is
    ``contact_force_n``.

An ideal plant gives errors at the level of the numerical settling (micrometres) in free motion;
joint friction (the stiction, above all) holds the arm short of its attractor, and the model's
inertial and payload errors add a gravity error that the stiffness turns into an offset.
"""

from __future__ import annotations

import numpy as np

from lfd.sim.impedance import DEFAULT_STIFFNESS
from lfd.sim.robot import Q_HOME
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import apply_plant, plant_draws, plant_world_options
from lfd.sim.world import World, workcell_spec

__all__ = ["TRACKING_TARGET", "tracking_error"]

#: Horizontal position [m] of the fingertips' target above (and on) the table.
TRACKING_TARGET = (0.5, 0.05)


def _min_jerk(s: float) -> tuple[float, float, float]:
    """Minimum-jerk profile at phase ``s`` in [0, 1]: value, first and second derivative."""
    s = min(max(s, 0.0), 1.0)
    return (s ** 3 * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s * s * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s))


def _move(world: World, start: np.ndarray, goal: np.ndarray, duration: float, K,
          errs: list | None = None) -> None:
    """Attractor from ``start`` to ``goal`` (positions; orientation of ``start``) by
    minimum-jerk timing over ``duration`` s, with its velocity and acceleration fed forward,
    commanded at every step (1 kHz)."""
    n = int(round(duration / world.dt))
    quat = world.controller.target_pose[3:]
    d = goal - start
    v, a = np.zeros(6), np.zeros(6)
    for k in range(1, n + 1):
        s, ds, dds = _min_jerk(k / n)
        p = start + s * d
        v[:3] = ds / duration * d
        a[:3] = dds / duration ** 2 * d
        world.command(np.concatenate([p, quat]), v, a, K=K)
        world.step()
        if errs is not None:
            errs.append(np.linalg.norm(world.observe().tcp_pose[:3] - p))


def tracking_error(plant: str = P.DEFAULT_PLANT, seed: int = 3, *, K=DEFAULT_STIFFNESS,
                   clearance: float = 0.05, depth: float = 0.01, move_s: float = 2.0,
                   hold_s: float = 2.0, press_s: float = 1.0, window_s: float = 0.5) -> dict:
    """Free-motion and contact tracking error [mm] of the impedance controller on the robot of
    plant level ``plant`` drawn from ``seed`` (the trial's plant stream, as in a task; see the
    module docstring). Returns ``free_mm``, ``free_peak_mm``, ``contact_lateral_mm``,
    ``contact_force_mm``, ``contact_force_n`` and ``plant``, ``seed``."""
    level = P.plant_level(plant)
    draws = plant_draws(int(seed), level)
    spec = workcell_spec()
    spec.option.noslip_iterations = P.NOSLIP_ITERATIONS
    apply_plant(spec, level, draws)
    world = World.from_spec(spec, **plant_world_options(level, draws))
    world.reset(Q_HOME)
    Km = np.diag(K) if np.ndim(K) == 1 else np.asarray(K, dtype=float)
    n_win = int(round(window_s / world.dt))
    tip = P.FINGER_TIP_BELOW_TCP

    start = world.observe().tcp_pose[:3].copy()
    above = np.array([*TRACKING_TARGET, clearance + tip])
    lag: list[float] = []
    _move(world, start, above, move_s, Km, lag)
    free = []
    for _ in range(int(round(hold_s / world.dt))):
        world.step()
        free.append(np.linalg.norm(world.observe().tcp_pose[:3] - above))
    press = np.array([*TRACKING_TARGET, tip - depth])
    _move(world, above, press, press_s, Km)
    lateral, force = [], []
    for _ in range(int(round(hold_s / world.dt))):
        world.step()
        o = world.observe()
        e = o.tcp_pose[:3] - press
        lateral.append(np.linalg.norm(e[:2]))
        force.append((o.wrench[2] - Km[2, 2] * e[2]) / Km[2, 2])
    return {"plant": level.name, "seed": int(seed),
            "free_mm": round(1e3 * float(np.mean(free[-n_win:])), 4),
            "free_peak_mm": round(1e3 * float(np.max(lag)), 3),
            "contact_lateral_mm": round(1e3 * float(np.mean(lateral[-n_win:])), 4),
            "contact_force_mm": round(1e3 * float(np.mean(force[-n_win:])), 4),
            "contact_force_n": round(float(Km[2, 2] * depth), 2)}
