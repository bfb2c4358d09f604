"""External disturbances of paper Fig. 7, applied through ``World.apply_tcp_wrench``.

- :class:`Push`: a push on the end effector along a chosen world axis during a time window
  (smooth force profile ``F sin^2(pi (t - t0) / duration)``, N), like the paper's "position
  disturbance in robot x-axis";
- :class:`ContactForce`: a lift (``+z``) or push-down (``-z``) force on the wrist while the tool
  is in contact (wrench magnitude above a threshold), like the paper's force disturbance during
  insertion;
- :class:`UnsensedPush`: a :class:`Push` on the flange, above the wrist sensor (a hand on the
  arm: the robot moves and the sensor does not see why).

:data:`DISTURBANCES` is the one catalogue of named disturbances (``lfd run --disturb``, the
paper's Fig. 6 and 7 runs): name -> ``task -> hook``; :func:`make_disturbance` and
:func:`make_disturbances` build the hooks by name.

A disturbance is a *pre-step hook*: install it with ``task.world.pre_hooks.append(d)`` (a
:class:`lfd.sim.tasks.common.TaskWorld`), or call ``d(world)`` before each ``world.step()``.
The force acts on the TCP body, downstream of the wrist sensor (the sensor measures it, as a
hand pushing the tool). Documented limits (``lfd.sim.tasks.params``): push up to
``PUSH_MAX_FORCE`` (30 N) for up to ``PUSH_MAX_DURATION`` (1 s); contact force up to
``CONTACT_DISTURBANCE_MAX`` (20 N). Larger values raise ``ValueError``: beyond them the oracle's
stiffnesses cannot be expected to recover within the skill's duration, and the randomised
stability test (``tests/test_tasks_slow.py``) covers exactly these ranges.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lfd.sim.tasks import params as P

__all__ = ["AXES", "Push", "ContactForce", "UnsensedPush", "UNSENSED_PUSH", "DISTURBANCES",
           "make_disturbance", "make_disturbances", "random_disturbance"]

#: World axis names -> index.
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class Push:
    """Push of peak ``force`` [N] along world ``axis`` ('x', 'y', 'z' or a 3-vector; the sign
    of ``force`` gives the direction) from ``t0`` for ``duration`` seconds (sin^2 profile)."""

    force: float
    t0: float
    duration: float
    axis: str | tuple = "x"

    def __post_init__(self):
        if not (abs(self.force) <= P.PUSH_MAX_FORCE):
            raise ValueError(f"push force {self.force} N beyond the limit {P.PUSH_MAX_FORCE} N")
        if not (0 < self.duration <= P.PUSH_MAX_DURATION):
            raise ValueError(f"push duration must be in (0, {P.PUSH_MAX_DURATION}] s")
        if isinstance(self.axis, str):
            d = np.zeros(3)
            d[AXES[self.axis]] = 1.0
        else:
            d = np.asarray(self.axis, dtype=float)
            d = d / np.linalg.norm(d)
        self._dir = d
        self._start = None
        self._on = False

    def force_at(self, t: float) -> float:
        """Force magnitude [N] at time ``t`` since the disturbance was installed."""
        s = (t - self.t0) / self.duration
        if s <= 0.0 or s >= 1.0:
            return 0.0
        return self.force * math.sin(math.pi * s) ** 2

    def __call__(self, world) -> None:
        if self._start is None:
            self._start = world.time
        f = self.force_at(world.time - self._start)
        if f != 0.0 or self._on:
            world.apply_tcp_wrench(np.concatenate([f * self._dir, np.zeros(3)]))
            self._on = f != 0.0


@dataclass
class ContactForce:
    """Force ``force`` [N] along world z (positive lifts, negative pushes down) applied for
    ``duration`` seconds once the sensed wrench exceeds ``contact_threshold`` [N] (contact),
    after ``delay`` seconds of contact; ramped in and out over ``ramp`` seconds."""

    force: float
    duration: float = 0.5
    contact_threshold: float = 5.0
    delay: float = 0.1
    ramp: float = 0.05

    def __post_init__(self):
        if not (abs(self.force) <= P.CONTACT_DISTURBANCE_MAX):
            raise ValueError(f"contact force {self.force} N beyond the limit "
                             f"{P.CONTACT_DISTURBANCE_MAX} N")
        self._contact_t = None
        self._on = False

    def __call__(self, world) -> None:
        t = world.time
        if self._contact_t is None:
            if np.linalg.norm(world.observe().wrench[:3]) > self.contact_threshold:
                self._contact_t = t
            return
        s = t - self._contact_t - self.delay
        if s <= 0.0 or s >= self.duration:
            if self._on:
                world.apply_tcp_wrench(np.zeros(6))
                self._on = False
            return
        env = min(1.0, s / self.ramp, (self.duration - s) / self.ramp)
        world.apply_tcp_wrench(np.array([0.0, 0.0, self.force * env, 0.0, 0.0, 0.0]))
        self._on = True


@dataclass
class UnsensedPush(Push):
    """A :class:`Push` applied to the flange, above the wrist sensor
    (``World.apply_tcp_wrench(..., below_sensor=False)``): the robot is pushed and the sensor
    does not see it, as a hand on the arm. Same limits and profile as ``Push``."""

    def __call__(self, world) -> None:
        if self._start is None:
            self._start = world.time
        f = self.force_at(world.time - self._start)
        if f != 0.0 or self._on:
            world.apply_tcp_wrench(np.concatenate([f * self._dir, np.zeros(3)]),
                                   below_sensor=False)
            self._on = f != 0.0


#: The push of ``unsensed-push-x`` (the paper's Fig. 6 run): 30 N along x above the wrist
#: sensor, for 0.5 s from 30 % of the skill's duration.
UNSENSED_PUSH = {"force": 30.0, "fraction": 0.3, "duration": 0.5, "axis": "x"}


def _push(axis: str, sign: float) -> Callable:
    def make(task):
        return Push(force=sign * 20.0, t0=0.3 * task.T, duration=0.5, axis=axis)

    return make


def _contact(force: float, contact_threshold: float = 5.0) -> Callable:
    def make(task):
        return ContactForce(force=force, duration=0.5, contact_threshold=contact_threshold)

    return make


def _unsensed_push(task):
    p = UNSENSED_PUSH
    return UnsensedPush(force=p["force"], t0=p["fraction"] * task.T, duration=p["duration"],
                        axis=p["axis"])


#: Named disturbances, as ``task -> hook``: ``push-x`` / ``push-y`` / ``push-minus-x``, a 20 N
#: push on the tool for 0.5 s at 30 % of the skill (paper Fig. 7's position disturbance);
#: ``force-z`` / ``force-z-down``, a 15 N lift / push-down for 0.5 s once the sensed force
#: exceeds 5 N (first contact); ``force-z-push`` / ``force-z-down-push``, the same once it
#: exceeds 30 N (while the part is pushed: the paper's force disturbance "during insertion");
#: ``unsensed-push-x``, :data:`UNSENSED_PUSH` above the sensor (Fig. 6).
DISTURBANCES: dict[str, Callable] = {
    "push-x": _push("x", 1.0),
    "push-y": _push("y", 1.0),
    "push-minus-x": _push("x", -1.0),
    "force-z": _contact(15.0),
    "force-z-down": _contact(-15.0),
    "force-z-push": _contact(15.0, contact_threshold=30.0),
    "force-z-down-push": _contact(-15.0, contact_threshold=30.0),
    "unsensed-push-x": _unsensed_push,
}


def make_disturbance(name: str, task):
    """The pre-step hook of disturbance ``name`` for ``task`` (see :data:`DISTURBANCES`)."""
    try:
        make = DISTURBANCES[name]
    except KeyError:
        known = ", ".join(DISTURBANCES)
        raise ValueError(f"unknown disturbance {name!r}; known: {known}") from None
    return make(task)


def make_disturbances(names: Sequence[str], task) -> list:
    """Pre-step hooks of the named disturbances (:data:`DISTURBANCES`) for ``task``."""
    if isinstance(names, str):
        raise TypeError("names must be a sequence of disturbance names, not a string")
    return [make_disturbance(n, task) for n in names]


def random_disturbance(task, rng: np.random.Generator):
    """A random disturbance within the documented limits for ``task`` (used by the slow
    stability tests): a push along x or y, or a contact force along z."""
    if rng.random() < 0.5:
        return Push(force=float(rng.uniform(-P.PUSH_MAX_FORCE, P.PUSH_MAX_FORCE)),
                    t0=float(rng.uniform(0.0, 0.7 * task.T)),
                    duration=float(rng.uniform(0.1, P.PUSH_MAX_DURATION)),
                    axis=str(rng.choice(["x", "y"])))
    return ContactForce(force=float(rng.uniform(-P.CONTACT_DISTURBANCE_MAX,
                                                P.CONTACT_DISTURBANCE_MAX)),
                        duration=float(rng.uniform(0.1, 0.8)))
