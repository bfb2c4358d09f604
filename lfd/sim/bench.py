"""Benchmarks of the simulated workcell: real-time factor with the controller in the loop.

Target (``lfd bench``, :data:`lfd.cli.bench.TARGETS`): simulation with the impedance controller
in the loop >= 10x real time per core. These are measurements, not tests: report them, never
assert on them in unit tests.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from lfd.sim.world import World, ft_sample

__all__ = ["sim_rtf", "step_timing"]


def _circle_target(center: np.ndarray, t: float, radius: float = 0.05, freq: float = 0.5):
    """Pose, twist and acceleration of a point moving on a horizontal circle (fixed orientation)."""
    w = 2.0 * np.pi * freq
    c, s = np.cos(w * t), np.sin(w * t)
    pose = center.copy()
    pose[0] += radius * (c - 1.0)
    pose[1] += radius * s
    twist = np.array([-radius * w * s, radius * w * c, 0.0, 0.0, 0.0, 0.0])
    accel = np.array([-radius * w * w * c, -radius * w * w * s, 0.0, 0.0, 0.0, 0.0])
    return pose, twist, accel


def sim_rtf(seconds: float = 2.0, world: World | None = None) -> float:
    """Real-time factor (simulated time / wall time) of the robot alone tracking a moving target.

    Each 1 ms step: a new impedance target (a 5 cm circle at 0.5 Hz with twist and acceleration
    feed-forward, validated like any command), the controller (Pinocchio + numba kernel), one
    ``mj_step`` and the F/T sensor update, i.e. the loop an executor runs at 1 kHz. One core;
    JIT compilation and a short warm-up are excluded.
    """
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be positive, got {seconds}")
    w = World.empty() if world is None else world
    w.reset()
    center = w.observe().tcp_pose
    dt = w.dt
    for k in range(50):  # warm-up (caches, branch predictors)
        w.command(*_circle_target(center, k * dt))
        w.step(1)
    w.reset()
    n = max(1, int(round(seconds / dt)))
    t0 = time.perf_counter()
    for k in range(n):
        w.command(*_circle_target(center, k * dt))
        w.step(1)
    wall = time.perf_counter() - t0
    return n * dt / wall


def step_timing(n: int = 2000, world: World | None = None) -> dict[str, float]:
    """Median per-step cost [us] of the loop's parts on the robot alone (moving target).

    Keys: ``command`` (target validation), ``controller`` (Pinocchio + kernel), ``mj_step``,
    ``sensor`` (F/T sample and filter), ``loop`` (``command`` + ``World.step(1)``), and
    ``loop_mean`` (the mean of ``loop``; larger than the median when the core is shared).
    """
    w = World.empty() if world is None else world
    w.reset()
    center = w.observe().tcp_pose
    m, d, ctrl = w.model, w.data, w.controller
    parts: dict[str, list[float]] = {
        k: [] for k in ("command", "controller", "mj_step", "sensor", "loop")
    }
    pc = time.perf_counter
    for k in range(int(n)):
        tgt = _circle_target(center, k * w.dt)
        t0 = pc()
        w.command(*tgt)
        t1 = pc()
        tau = ctrl.torque(d.qpos[w._qs], d.qvel[w._vs])
        d.ctrl[w._acts] = tau
        t2 = pc()
        mujoco.mj_step(m, d)
        t3 = pc()
        ft_sample(
            d.sensordata,
            w._fadr,
            w._tadr,
            d.site_xmat,
            d.site_xpos,
            w._ft_site,
            w._tcp_site,
            d.subtree_com,
            w._hand_body,
            w._tool_mass,
            w._gravity,
            w._noise,
            w._alpha,
            w._ft_bias,
            w._ft_state,
        )
        t4 = pc()
        parts["command"].append(t1 - t0)
        parts["controller"].append(t2 - t1)
        parts["mj_step"].append(t3 - t2)
        parts["sensor"].append(t4 - t3)
    w.reset()
    for k in range(int(n)):
        tgt = _circle_target(center, k * w.dt)
        t0 = pc()
        w.command(*tgt)
        w.step(1)
        parts["loop"].append(pc() - t0)
    out = {k: float(np.median(v) * 1e6) for k, v in parts.items()}
    out["loop_mean"] = float(np.mean(parts["loop"]) * 1e6)
    return out
