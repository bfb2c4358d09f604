"""200 randomised trials with random disturbances up to the documented limits: the physics stays
finite and stable and no part passes through another (slow: run with ``-m slow``)."""

from __future__ import annotations

import numpy as np
import pytest

from lfd.eval.trials import trial_seed
from lfd.sim import oracle
from lfd.sim.disturbances import random_disturbance
from lfd.sim.robot import ROBOT_CONTYPE
from lfd.sim.tasks import SKILLS, make

pytestmark = [pytest.mark.slow, pytest.mark.sim]

N_TRIALS = 200
MAX_PENETRATION = 2e-3  #: m; deeper contact between rigid parts/fixtures = passing through
MAX_PAD_PENETRATION = 5e-3  #: m; robot geoms (rubber pads) are softer, but must not tunnel


@pytest.mark.parametrize("chunk", range(20))
def test_random_trials_are_stable(chunk):
    for i in range(chunk * N_TRIALS // 20, (chunk + 1) * N_TRIALS // 20):
        seed = trial_seed(2024, i)
        rng = np.random.default_rng(seed)
        skill = SKILLS[i % len(SKILLS)]
        task = make(skill, seed)
        task.world.pre_hooks.append(random_disturbance(task, rng))
        worst = [0.0, 0.0]  # rigid-rigid, robot-any
        # the robot's own geoms (not the parts it holds) carry the robot's collision type
        robot_geom = task.model.geom_contype == ROBOT_CONTYPE

        def hook(world, worst=worst, robot_geom=robot_geom):
            d = world.data
            if d.ncon:
                dist = d.contact.dist[: d.ncon]
                g = d.contact.geom[: d.ncon]
                soft = robot_geom[g[:, 0]] | robot_geom[g[:, 1]]
                if (~soft).any():
                    worst[0] = min(worst[0], float(dist[~soft].min()))
                if soft.any():
                    worst[1] = min(worst[1], float(dist[soft].min()))

        task.world.post_hooks.append(hook)
        oracle.run_oracle(task)  # raises on NaN or MuJoCo instability (mjWARN_BADQACC)
        task.run()
        ok, reason, metrics = task.check()
        d = task.data
        assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all(), (skill, seed)
        assert worst[0] > -MAX_PENETRATION, (skill, seed, worst)
        assert worst[1] > -MAX_PAD_PENETRATION, (skill, seed, worst)
        assert reason in {"success", "not_grasped", "dropped", "off_tunnel", "jammed",
                          "not_seated", "not_inserted", "no_click", "not_attached",
                          "teeth_not_aligned", "not_pushed_down", "pins_not_seated",
                          "board_damaged", "missed_pin"}
