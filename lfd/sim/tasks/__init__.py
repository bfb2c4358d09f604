"""The skill scenes of the E-bike motor assembly (paper Sec. VI-A), one module per skill.

``make(skill, seed)`` builds a randomised trial of a skill (:class:`lfd.sim.tasks.common.Task`):
``task.world`` (the MuJoCo world with the Panda), ``task.part_poses()``, ``task.frames()`` (as
perceived at the trial's perception level), ``task.true_frames()``, ``task.check()``,
``task.T``. All numbers live in :mod:`lfd.sim.tasks.params`.
"""

from __future__ import annotations

from lfd.sim.tasks.common import Task
from lfd.sim.tasks.grasp_gear import GraspGear
from lfd.sim.tasks.insert_shaft import InsertShaft
from lfd.sim.tasks.mount_gear import MountGear
from lfd.sim.tasks.pick_peg import PickPeg
from lfd.sim.tasks.pick_shaft import PickShaft
from lfd.sim.tasks.press_pcb import PressPCB
from lfd.sim.tasks.slide_peg import SlidePeg

__all__ = ["SKILLS", "FORCEFUL_SKILLS", "TASKS", "Task", "make"]

#: Task classes by skill name.
TASKS: dict[str, type[Task]] = {
    "press_pcb": PressPCB,
    "insert_shaft": InsertShaft,
    "mount_gear": MountGear,
    "slide_peg": SlidePeg,
    "grasp_gear": GraspGear,
    "pick_shaft": PickShaft,
    "pick_peg": PickPeg,
}

#: The seven skills of the paper's Table I, in assembly order.
SKILLS: list[str] = [s for s in ("grasp_gear", "mount_gear", "pick_shaft", "insert_shaft",
                                 "pick_peg", "slide_peg", "press_pcb") if s in TASKS]
#: The four forceful skills of the paper's Table II.
FORCEFUL_SKILLS: list[str] = [s for s in ("press_pcb", "mount_gear", "insert_shaft", "slide_peg")
                              if s in TASKS]


def make(skill: str, seed: int = 0, **kwargs) -> Task:
    """A randomised trial of ``skill`` (one of :data:`SKILLS`) drawn from ``seed``; keywords
    go to the task class (``ft_noise``, ``part_offset=(dx, dy, yaw)``, ``perception``: see
    :class:`Task`)."""
    try:
        cls = TASKS[skill]
    except KeyError:
        raise ValueError(f"unknown skill {skill!r}; known: {', '.join(SKILLS)}") from None
    return cls(seed, **kwargs)
