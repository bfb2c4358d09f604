"""Synthetic task-parameterized demonstrations, for teaching, tests and benchmarks.

A demonstration moves from a *start* frame to a *goal* frame: its first part is a fixed path
expressed in the start frame, its last part a fixed approach expressed in the goal frame, and the
two are blended smoothly in time. Frames move between demonstrations, so only a model that sees
the data from both frames (a TP-GMM/TP-HSMM) can reproduce it for new frames. Every draw comes
from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import numpy as np

from lfd.frames import Frame, to_world
from lfd.manifolds import R3S3, Euclidean, min_jerk, quat_exp, quat_mul

__all__ = ["two_frame_demos_2d", "two_frame_demos_pose"]


def _rot2(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def two_frame_demos_2d(
    n_demos: int,
    T: int,
    rng: np.random.Generator,
    *,
    noise: float = 0.005,
    time_jitter: float = 0.08,
):
    """2-D demonstrations between a start and a goal frame that move from demo to demo.

    Returns ``(data, frames)``: ``data`` a list of (T, 2) arrays, ``frames`` a list of
    ``[start_frame, goal_frame]`` (``Frame`` with ``A`` a 2-D rotation).
    """
    s = np.linspace(0.0, 1.0, T)
    # a hook-shaped path leaving the start frame along its x axis
    local_start = np.stack([0.6 * s, 0.25 * np.sin(np.pi * s)], axis=1)
    # an approach entering the goal frame from its -x side, ending at its origin
    local_goal = np.stack([-0.6 * (1 - s), 0.1 * np.sin(2 * np.pi * (1 - s)) * (1 - s)], axis=1)
    data, frames = [], []
    for _ in range(n_demos):
        b1 = rng.uniform([-0.1, -0.1], [0.1, 0.1])
        A1 = _rot2(rng.uniform(-0.4, 0.4))
        b2 = rng.uniform([0.7, 0.2], [1.0, 0.6])
        A2 = _rot2(rng.uniform(-1.2, 0.2))
        f1, f2 = Frame(b1, A1), Frame(b2, A2)
        warp = np.clip(s + time_jitter * np.sin(np.pi * s) * rng.uniform(-1, 1), 0, 1)
        w = min_jerk(warp)[:, None]
        E = Euclidean(2)
        p1 = to_world(E, f1, np.interp(warp, s, local_start[:, 0])[:, None] * [1, 0]
                      + np.interp(warp, s, local_start[:, 1])[:, None] * [0, 1])  # fmt: skip
        p2 = to_world(E, f2, np.interp(warp, s, local_goal[:, 0])[:, None] * [1, 0]
                      + np.interp(warp, s, local_goal[:, 1])[:, None] * [0, 1])  # fmt: skip
        x = (1 - w) * p1 + w * p2 + noise * rng.standard_normal((T, 2))
        data.append(x)
        frames.append([f1, f2])
    return data, frames


def two_frame_demos_pose(
    n_demos: int,
    T: int,
    rng: np.random.Generator,
    *,
    noise: float = 1e-3,
    rot_noise: float = 5e-3,
    twist_turns: float = 0.5,
):
    """Pose (R^3 x S^3) demonstrations from a start frame to a goal frame.

    The path leaves the start pose, travels ~0.4 m, and approaches the goal from above while
    turning about the goal's z axis by ``twist_turns`` full turns (large rotations, as when
    twisting a peg). Returns ``(data, frames)`` with data (T, 7) arrays and two ``Frame`` each.
    """
    s = np.linspace(0.0, 1.0, T)
    data, frames = [], []
    for _ in range(n_demos):
        start = np.concatenate([rng.uniform(-0.05, 0.05, 3) + [0.4, -0.2, 0.5],
                                quat_exp(rng.uniform(-0.2, 0.2, 3) + [np.pi, 0, 0])])  # fmt: skip
        goal = np.concatenate([rng.uniform(-0.08, 0.08, 3) + [0.5, 0.25, 0.1],
                               quat_exp(np.array([0, 0, rng.uniform(-0.8, 0.8)]))])  # fmt: skip
        f1, f2 = Frame.from_pose(start), Frame.from_pose(goal)
        # local paths: away from start along its z (down), and onto the goal along -z (from above)
        loc1 = np.zeros((T, 7))
        loc1[:, 2] = 0.25 * min_jerk(s)
        loc1[:, 3] = 1.0
        loc2 = np.zeros((T, 7))
        loc2[:, 2] = 0.2 * (1 - min_jerk(s))
        flip = quat_exp(np.array([np.pi, 0.0, 0.0]))  # tool pointing down in the goal frame
        turn = quat_exp(np.outer(2 * np.pi * twist_turns * (min_jerk(s) - 1.0), [0, 0, 1.0]))
        loc2[:, 3:] = quat_mul(turn, flip)
        w1 = to_world(R3S3, f1, loc1)
        w2 = to_world(R3S3, f2, loc2)
        w = min_jerk(s)[:, None]
        # blend on the manifold: Exp_{w1}(w Log_{w1}(w2)); the rotation of w2 relative to w1 is
        # kept below pi by construction of the frames
        x = R3S3.exp(w1, w * R3S3.log(w1, w2))
        v = np.concatenate([noise * rng.standard_normal((T, 3)),
                            rot_noise * rng.standard_normal((T, 3))], axis=1)  # fmt: skip
        data.append(R3S3.exp(x, v))
        frames.append([f1, f2])
    return data, frames
