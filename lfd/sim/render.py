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
    import mujoco  # deferred: loaded on first render, after MUJOCO_GL is set (above)

    return mujoco.Renderer(model, height=height, width=width)


def still(world, camera: str = "closeup", width: int = 640, height: int = 480) -> np.ndarray:
    """RGB image (height, width, 3) of ``world`` from ``camera``."""
    import mujoco  # deferred: loaded on first render, after MUJOCO_GL is set (above)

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
    import imageio.v3 as iio  # deferred: only writing images needs imageio

    iio.imwrite(path, image)
    return path


class VideoRecorder:
    """Post-step hook that grabs a frame of a world every ``1 / fps`` seconds of simulated time.

    A frame is the image of ``camera``, or, with ``compose``, what ``compose(world)`` makes of
    the views that :meth:`view` renders (several cameras, captions). Without ``path`` the
    frames are kept in :attr:`frames` and :meth:`save` writes them; with ``path`` (``.mp4``)
    they are encoded as they come (libx264 through imageio-ffmpeg) and only the last one is
    kept (:attr:`last`), so a long run needs no memory for its video; :meth:`close` finishes
    the file. :attr:`n_frames` counts the frames either way.

    >>> rec = VideoRecorder(task.world, "closeup")   # doctest: +SKIP
    >>> task.world.post_hooks.append(rec)            # doctest: +SKIP
    >>> ...run...; rec.save("run.mp4")               # doctest: +SKIP
    """

    def __init__(self, world, camera: str = "closeup", fps: float = 25.0, width: int = 480,
                 height: int = 360, *, path: str | None = None, compose=None,
                 quality: float = 7):
        import mujoco  # deferred: loaded on first render, after MUJOCO_GL is set (above)

        if mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise ValueError(f"no camera {camera!r} in the model")
        if fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.camera = camera
        self.fps = float(fps)
        self.quality = quality
        self.frames: list[np.ndarray] = []
        self.last: np.ndarray | None = None
        self.n_frames = 0
        self._compose = compose
        self._writer = None
        if path is not None:
            import imageio.v2 as iio  # deferred: only writing videos needs imageio

            if not str(path).endswith(".mp4"):
                raise ValueError(f"a streamed video is written as .mp4, got {path!r}")
            self._writer = iio.get_writer(str(path), fps=self.fps, codec="libx264",
                                          quality=quality, macro_block_size=8,
                                          ffmpeg_log_level="error")
        self._r = _renderer(world.model, width, height)
        self._next = world.time

    def view(self, world, camera: str | None = None) -> np.ndarray:
        """The image of ``camera`` (default: the recorder's) now; the renderer's buffer, valid
        until the next view (copy it to keep it)."""
        self._r.update_scene(world.data, camera=self.camera if camera is None else camera)
        return self._r.render()

    def __call__(self, world) -> None:
        if world.time + 1e-9 >= self._next:
            frame = self.view(world).copy() if self._compose is None else self._compose(world)
            self._next += 1.0 / self.fps
            self.add(frame)

    def add(self, frame: np.ndarray) -> None:
        """Append ``frame`` (an RGB image of the video's size) to the video."""
        if self._writer is None:
            self.frames.append(frame)
        else:
            self._writer.append_data(frame)
        self.last = frame
        self.n_frames += 1

    def save(self, path: str) -> str:
        """Write the kept frames (``.mp4`` via ffmpeg, ``.gif`` otherwise); returns the path."""
        import imageio.v2 as iio  # deferred: only writing videos needs imageio

        if self._writer is not None:
            raise RuntimeError("this recorder streams its frames to a file; close() it")
        if not self.frames:
            raise RuntimeError("no frames recorded")
        if path.endswith(".mp4"):
            iio.mimwrite(path, self.frames, fps=self.fps, codec="libx264", quality=self.quality,
                         macro_block_size=8)
        else:
            iio.mimwrite(path, self.frames, duration=1.0 / self.fps, loop=0)
        return path

    def close(self) -> None:
        """Finish a streamed file and free the renderer."""
        if self._writer is not None:
            self._writer.close()
        self._r.close()
