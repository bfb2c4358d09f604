"""The simulated workcell: a MuJoCo Franka Panda, its impedance controller, task scenes, the
simulated teacher, the oracle, disturbances and offscreen rendering.

Imports the core (:mod:`lfd`) only and knows nothing of learning.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, to choose its OpenGL back end for
offscreen rendering. Every module of this package imports MuJoCo after this file has run, so this
is the one place that picks the default: EGL (CPU rendering through Mesa's llvmpipe on a machine
without a display), unless the user has set ``MUJOCO_GL`` already.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
