"""Offscreen rendering of task scenes: PNG stills and MP4/GIF videos (``MUJOCO_GL=egl``).

Every task scene has two cameras: ``closeup`` (the contact of the skill, set per skill by
``Task.closeup``) and ``workcell`` (the whole cell), plus the workcell's ``overview``.
:func:`still` renders one frame; :class:`VideoRecorder` is a post-step hook that grabs frames
at a given rate during any run and writes them with imageio (MP4 through imageio-ffmpeg, or
GIF). On the CPU (Mesa llvmpipe) a frame costs tens of milliseconds (the Fig. 1 and Fig. 4
pages time them): record at 20-30 fps.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["still", "save_png", "VideoRecorder", "CAMERAS"]

CAMERAS = ("closeup", "workcell", "overview")

os.environ.setdefault("MUJOCO_GL", "egl")


def _renderer(model, width: int, height: int):
    import mujoco

    return mujoco.Renderer(model, height=height, width=width)


def still(world, camera: str = "closeup", width: int = 640, height: int = 480) -> np.ndarray:
    """RGB image (height, width, 3) of ``world`` from ``camera``."""
    import mujoco

    if mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise ValueError(f"no camera {camera!r} in the model; tasks have {CAMERAS}")
    r = _renderer(world.model, width, height)
    try:
        mujoco.mj_forward(world.model, world.data)
        r.update_scene(world.data, camera=camera)
        return r.render().copy()
    finally:
        r.close()


def save_png(image: np.ndarray, path: str) -> str:
    """Write an RGB image as PNG; returns the path."""
    import imageio.v3 as iio

    iio.imwrite(path, image)
    return path


class VideoRecorder:
    """Post-step hook that records frames of a world at ``fps`` from ``camera``.

    >>> rec = VideoRecorder(task.world, "closeup")   # doctest: +SKIP
    >>> task.world.post_hooks.append(rec)            # doctest: +SKIP
    >>> ...run...; rec.save("run.mp4")               # doctest: +SKIP
    """

    def __init__(self, world, camera: str = "closeup", fps: float = 25.0, width: int = 480,
                 height: int = 360):
        import mujoco

        if mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise ValueError(f"no camera {camera!r} in the model")
        self.camera = camera
        self.fps = float(fps)
        self.frames: list[np.ndarray] = []
        self._r = _renderer(world.model, width, height)
        self._next = world.time

    def __call__(self, world) -> None:
        if world.time + 1e-9 >= self._next:
            self._r.update_scene(world.data, camera=self.camera)
            self.frames.append(self._r.render().copy())
            self._next += 1.0 / self.fps

    def save(self, path: str) -> str:
        """Write the frames (``.mp4`` via ffmpeg, ``.gif`` otherwise); returns the path."""
        import imageio.v2 as iio

        if not self.frames:
            raise RuntimeError("no frames recorded")
        if path.endswith(".mp4"):
            iio.mimwrite(path, self.frames, fps=self.fps, codec="libx264", quality=7,
                         macro_block_size=8)
        else:
            iio.mimwrite(path, self.frames, duration=1.0 / self.fps, loop=0)
        return path

    def close(self) -> None:
        self._r.close()
