"""Multi-modal demonstrations (paper eq. 4) and their on-disk format.

A demonstration ``D_m = [((x_t, x'_t, x''_t, f_t), p_t)]`` holds, per step:

============  ==========  ======================================================================
field         shape       meaning
============  ==========  ======================================================================
``t``         (T,)        time [s], strictly increasing (100 Hz in the paper)
``pose``      (T, 7)      end-effector pose ``[x, y, z, qw, qx, qy, qz]`` in the world
``twist``     (T, 6)      linear [m/s] and angular [rad/s] velocity, world frame
``accel``     (T, 6)      linear [m/s^2] and angular [rad/s^2] acceleration, world frame
``wrench``    (T, 6)      force [N] / torque [Nm] the environment exerts on the tool, world frame,
                          tool gravity removed (a calibrated wrist F/T sensor)
``parts``     name: (T,7) poses of the parts / objects of interest (task frames)
``gripper``   (T,)        gripper opening [m]
``stage``     (T,) int    the teacher's true stage label: for checking only, never for learning
``extras``    name: (T,..) optional per-step arrays that are not part of eq. 4 (e.g. the simulated
                          teacher's hand set-point and stiffness): ground truth for checking
============  ==========  ======================================================================

and metadata (skill, seed, teacher parameters, package versions, free-form).

On disk a demonstration is an ``.npz`` archive written by :mod:`lfd.io` (kind ``"lfd.demo"``,
version 1; no pickle). :func:`load_demos` also reads a user's own recordings from CSV, with a
header naming the columns ``t, x, y, z, qw, qx, qy, qz`` and optionally ``vx vy vz wx wy wz``
(twist), ``ax ay az alx aly alz`` (acceleration), ``fx fy fz tx ty tz`` (wrench), ``gripper``,
``stage`` and ``<part>.x ... <part>.qz`` for each part. Missing twist/acceleration are estimated
by finite differences on the manifold (:meth:`Demo.from_poses`); a missing wrench is an error,
since a forceful skill cannot be learned without it.
"""

from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lfd.io import FormatError, load_archive, save_archive
from lfd.manifolds import QUAT_TOL, R3S3

__all__ = ["Demo", "load_demos", "DemoFormatError", "ImplausibleDemoError", "check_plausible",
           "PLAUSIBLE", "DEMO_KIND", "DEMO_VERSION", "CSV_COLUMNS", "content_digest"]

DEMO_KIND = "lfd.demo"
DEMO_VERSION = 1

CSV_COLUMNS = {
    "pose": ["x", "y", "z", "qw", "qx", "qy", "qz"],
    "twist": ["vx", "vy", "vz", "wx", "wy", "wz"],
    "accel": ["ax", "ay", "az", "alx", "aly", "alz"],
    "wrench": ["fx", "fy", "fz", "tx", "ty", "tz"],
}
_PART_SUFFIX = ["x", "y", "z", "qw", "qx", "qy", "qz"]


class DemoFormatError(FormatError):
    """A demonstration file or array does not follow the format; the message names field and row."""


class ImplausibleDemoError(DemoFormatError):
    """A well-formed demonstration whose values cannot be a kinesthetic demonstration in SI units
    (e.g. time in milliseconds, positions in millimetres, forces of a crash); see
    :func:`check_plausible`."""


#: Ranges a kinesthetic demonstration of a table-top skill falls in, in SI units (see
#: :func:`check_plausible`). They are wide on purpose: they catch wrong units and broken logs,
#: not unusual skills. ``dt``: median sampling period [s] (the paper logs at 100 Hz; a log at
#: 10 kHz or below 10 Hz is not one); ``duration`` [s] (a skill of Table I lasts seconds; a time
#: column in milliseconds makes it thousands); ``reach`` [m]: largest distance of a position
#: from the world origin (a Panda reaches 0.855 m from its base; 3 m leaves room for a base
#: placed anywhere in a cell, and catches millimetres); ``force`` [N] / ``torque`` [Nm]: largest
#: wrench magnitude (a Panda's payload and joint torque limits are far below; a sensor in the
#: wrong unit or an unfiltered crash is far above).
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "dt": (1e-4, 0.1),
    "duration": (0.05, 600.0),
    "reach": (0.0, 3.0),
    "force": (0.0, 500.0),
    "torque": (0.0, 100.0),
}


def check_plausible(demo: Demo, source: str | None = None) -> None:
    """Raise :class:`ImplausibleDemoError` (naming ``source``, the quantity, its value and the
    range of :data:`PLAUSIBLE`) if ``demo`` cannot be a demonstration in SI units.

    Run before any long computation (:meth:`lfd.skill.ForcefulSkill.fit` calls it before
    resampling, ``lfd verify`` on every file): a time column in milliseconds would otherwise
    resample a skill of seconds to hundreds of thousands of steps, and positions in millimetres
    would drive every learned stiffness to its bound without a word.
    """
    src = source or demo.source
    dt, duration = demo.dt, float(demo.t[-1] - demo.t[0])
    reach = float(np.max(np.linalg.norm(
        np.concatenate([demo.pose[:, :3], *[p[:, :3] for p in demo.parts.values()]]), axis=1)))
    force = float(np.max(np.linalg.norm(demo.wrench[:, :3], axis=1)))
    torque = float(np.max(np.linalg.norm(demo.wrench[:, 3:], axis=1)))
    hints = {
        "dt": "is the time column in seconds?",
        "duration": "is the time column in seconds?",
        "reach": "are positions in metres?",
        "force": "is the wrench in N and Nm, gravity of the tool removed?",
        "torque": "is the wrench in N and Nm, gravity of the tool removed?",
    }
    units = {"dt": "s", "duration": "s", "reach": "m", "force": "N", "torque": "Nm"}
    values = {"dt": dt, "duration": duration, "reach": reach, "force": force, "torque": torque}
    for name, value in values.items():
        lo, hi = PLAUSIBLE[name]
        if not lo <= value <= hi:
            u = units[name]
            raise ImplausibleDemoError(
                f"{src}: implausible {name} {value:.6g} {u} (expected {lo:g} to {hi:g} {u}); "
                f"{hints[name]}")


def _first_bad_row(mask: np.ndarray) -> int:
    rows = np.flatnonzero(mask)
    return int(rows[0])


@dataclass
class Demo:
    """One multi-modal demonstration (paper eq. 4). See the module docstring for the fields."""

    t: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    wrench: np.ndarray
    parts: dict[str, np.ndarray] = field(default_factory=dict)
    gripper: np.ndarray | None = None
    stage: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    #: Where the demonstration came from (its file, once loaded), for error messages.
    source: str = field(default="demo", compare=False, repr=False)

    def __post_init__(self):
        self.validate()

    # ----------------------------------------------------------------------------------------
    @property
    def T(self) -> int:
        """Number of steps."""
        return len(self.t)

    @property
    def dt(self) -> float:
        """Median sampling period [s]."""
        return float(np.median(np.diff(self.t))) if self.T > 1 else float("nan")

    @property
    def skill(self) -> str | None:
        return self.meta.get("skill")

    def validate(self, source: str = "demo") -> None:
        """Check shapes, finiteness, unit quaternions and increasing time (raise naming the
        field and the row)."""
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1 or len(self.t) < 2:
            raise DemoFormatError(
                f"{source}: field 't' must be 1-D with >= 2 steps, got {self.t.shape}"
            )
        T = len(self.t)
        for name, width in (("pose", 7), ("twist", 6), ("accel", 6), ("wrench", 6)):
            arr = np.asarray(getattr(self, name), dtype=float)
            setattr(self, name, arr)
            _check_array(arr, (T, width), name, source)
        for pname, arr in list(self.parts.items()):
            arr = np.asarray(arr, dtype=float)
            self.parts[pname] = arr
            _check_array(arr, (T, 7), f"parts[{pname!r}]", source)
            _check_quat(arr[:, 3:], f"parts[{pname!r}]", source)
        if self.gripper is not None:
            self.gripper = np.asarray(self.gripper, dtype=float)
            _check_array(self.gripper, (T,), "gripper", source)
        for ename, arr in list(self.extras.items()):
            arr = np.asarray(arr, dtype=float)
            self.extras[ename] = arr
            if arr.ndim < 1:
                raise DemoFormatError(f"{source}: field 'extras[{ename!r}]' must have T rows")
            _check_array(arr, (T,) + arr.shape[1:], f"extras[{ename!r}]", source)
        if self.stage is not None:
            st = np.asarray(self.stage)
            if st.shape != (T,) or not np.issubdtype(st.dtype, np.integer):
                raise DemoFormatError(
                    f"{source}: field 'stage' must be ({T},) integers, got {st.shape} {st.dtype}"
                )
            self.stage = st.astype(np.int64)
        _check_time(self.t, source)
        _check_quat(self.pose[:, 3:], "pose", source)

    # ----------------------------------------------------------------------------------------
    @classmethod
    def from_poses(
        cls,
        t: np.ndarray,
        pose: np.ndarray,
        wrench: np.ndarray,
        *,
        parts: dict[str, np.ndarray] | None = None,
        gripper: np.ndarray | None = None,
        stage: np.ndarray | None = None,
        meta: dict | None = None,
    ) -> Demo:
        """Build a demo from poses and wrenches, estimating twist and acceleration.

        Velocities are central differences on the manifold, ``Log_{x_{t-1}}(x_{t+1}) / (2 dt)``
        (one-sided at the ends); accelerations are central differences of the velocities.
        """
        t = np.asarray(t, dtype=float)
        pose = np.asarray(pose, dtype=float)
        if t.ndim != 1 or len(t) < 2:
            raise DemoFormatError(f"demo: field 't' must be 1-D with >= 2 steps, got {t.shape}")
        _check_time(t, "demo")  # before differencing: a bad time axis is named as such
        twist = _central_diff_manifold(t, pose)
        accel = _central_diff(t, twist)
        return cls(t, pose, twist, accel, np.asarray(wrench, dtype=float), dict(parts or {}),
                   gripper, stage, dict(meta or {}))  # fmt: skip

    # ----------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the demonstration as an ``lfd.demo`` v1 archive (``.npz``)."""
        arrays = {
            "t": self.t, "pose": self.pose, "twist": self.twist, "accel": self.accel,
            "wrench": self.wrench,
        }  # fmt: skip
        for name, arr in self.parts.items():
            arrays[f"part:{name}"] = arr
        if self.gripper is not None:
            arrays["gripper"] = self.gripper
        if self.stage is not None:
            arrays["stage"] = self.stage
        for name, arr in self.extras.items():
            arrays[f"extra:{name}"] = arr
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        save_archive(path, DEMO_KIND, DEMO_VERSION, arrays, _jsonable(self.meta))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Demo:
        path = Path(path)
        if path.suffix.lower() == ".csv":
            return _load_csv(path)
        arrays, meta = load_archive(path, DEMO_KIND, (DEMO_VERSION,))
        missing = [k for k in ("t", "pose", "twist", "accel", "wrench") if k not in arrays]
        if missing:
            raise DemoFormatError(f"{path}: missing field(s) {', '.join(repr(m) for m in missing)}")
        parts = {k.split(":", 1)[1]: v for k, v in arrays.items() if k.startswith("part:")}
        demo = cls.__new__(cls)
        demo.t, demo.pose, demo.twist = arrays["t"], arrays["pose"], arrays["twist"]
        demo.accel, demo.wrench, demo.parts = arrays["accel"], arrays["wrench"], parts
        demo.gripper = arrays.get("gripper")
        demo.stage = arrays.get("stage")
        demo.meta = dict(meta.get("user", {}))
        demo.extras = {k.split(":", 1)[1]: v for k, v in arrays.items() if k.startswith("extra:")}
        demo.source = str(path)
        demo.validate(str(path))
        return demo


# ---------------------------------------------------------------------------------------------
def _check_array(arr: np.ndarray, shape: tuple, name: str, source: str) -> None:
    if arr.shape != shape:
        raise DemoFormatError(f"{source}: field {name!r} has shape {arr.shape}, expected {shape}")
    bad = ~np.isfinite(arr)
    if bad.ndim > 1:
        bad = bad.any(axis=tuple(range(1, bad.ndim)))
    if bad.any():
        raise DemoFormatError(
            f"{source}: field {name!r} has NaN or inf at row {_first_bad_row(bad)}"
        )


def _check_time(t: np.ndarray, source: str) -> None:
    bad_t = ~np.isfinite(t)
    if bad_t.any():
        raise DemoFormatError(f"{source}: field 't' is not finite at row {_first_bad_row(bad_t)}")
    dec = np.diff(t) <= 0
    if dec.any():
        r = _first_bad_row(dec) + 1
        raise DemoFormatError(
            f"{source}: field 't' is not strictly increasing at row {r} "
            f"(t[{r - 1}] = {t[r - 1]:.6g}, t[{r}] = {t[r]:.6g})"
        )


def _check_quat(q: np.ndarray, name: str, source: str) -> None:
    n = np.linalg.norm(q, axis=1)
    bad = np.abs(n - 1.0) > QUAT_TOL
    if bad.any():
        r = _first_bad_row(bad)
        raise DemoFormatError(
            f"{source}: field {name!r} has a non-unit quaternion at row {r} (|q| = {n[r]:.9g}); "
            "quaternions are (w, x, y, z) and must be normalised"
        )


def _central_diff_manifold(t: np.ndarray, pose: np.ndarray) -> np.ndarray:
    v = np.empty((len(t), 6))
    v[1:-1] = R3S3.log(pose[:-2], pose[2:]) / (t[2:] - t[:-2])[:, None]
    v[0] = R3S3.log(pose[0], pose[1]) / (t[1] - t[0])
    v[-1] = R3S3.log(pose[-2], pose[-1]) / (t[-1] - t[-2])
    return v


def _central_diff(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.gradient(v, t, axis=0)


def _jsonable(meta: dict) -> dict:
    """Round-trip metadata through JSON so that it is storable (numpy values become lists)."""

    def default(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(f"metadata value of type {type(o).__name__} is not JSON-serialisable")

    return {"user": json.loads(json.dumps(meta, default=default))}


def _load_csv(path: Path) -> Demo:
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise DemoFormatError(f"{path}: empty file") from None
        rows = list(reader)
    col = {name: i for i, name in enumerate(header)}
    if len(col) != len(header):
        raise DemoFormatError(f"{path}: duplicate column names in the header")
    if not rows:
        raise DemoFormatError(f"{path}: no data rows")
    try:
        data = np.array([[float(v) for v in r] for r in rows], dtype=float)
    except ValueError as exc:
        for i, r in enumerate(rows):
            if len(r) != len(header):
                raise DemoFormatError(
                    f"{path}: row {i} has {len(r)} values for {len(header)} columns"
                ) from None
            for j, v in enumerate(r):
                try:
                    float(v)
                except ValueError:
                    raise DemoFormatError(
                        f"{path}: field {header[j]!r} is not a number at row {i}: {v!r}"
                    ) from None
        raise DemoFormatError(f"{path}: {exc}") from None
    if data.shape[1] != len(header):
        raise DemoFormatError(f"{path}: rows do not match the {len(header)} header columns")

    def cols(names: list[str], field_name: str, required: bool) -> np.ndarray | None:
        missing = [n for n in names if n not in col]
        if missing and (required or len(missing) < len(names)):
            raise DemoFormatError(f"{path}: field {field_name!r} is missing column(s) {missing}")
        if missing:
            return None
        return data[:, [col[n] for n in names]]

    if "t" not in col:
        raise DemoFormatError(f"{path}: field 't' (time) is missing")
    t = data[:, col["t"]]
    pose = cols(CSV_COLUMNS["pose"], "pose", True)
    wrench = cols(CSV_COLUMNS["wrench"], "wrench", True)
    twist = cols(CSV_COLUMNS["twist"], "twist", False)
    accel = cols(CSV_COLUMNS["accel"], "accel", False)
    part_names = sorted({h.rsplit(".", 1)[0] for h in header if "." in h})
    parts = {}
    for pn in part_names:
        parts[pn] = cols([f"{pn}.{s}" for s in _PART_SUFFIX], f"parts[{pn!r}]", True)
    gripper = data[:, col["gripper"]] if "gripper" in col else None
    stage = None
    if "stage" in col:
        st = data[:, col["stage"]]
        if not np.all(st == np.round(st)):
            raise DemoFormatError(f"{path}: field 'stage' must hold integers")
        stage = st.astype(np.int64)
    meta = {"source": str(path)}
    if len(t) < 2:
        raise DemoFormatError(f"{path}: field 't' must have >= 2 rows, got {len(t)}")
    _check_time(t, str(path))
    if twist is None or accel is None:
        demo = Demo.from_poses(
            t, pose, wrench, parts=parts, gripper=gripper, stage=stage, meta=meta
        )
        if twist is not None:
            demo.twist = twist
    else:
        demo = Demo(t, pose, twist, accel, wrench, parts, gripper, stage, meta)
    demo.source = str(path)
    demo.validate(str(path))
    return demo


def content_digest(path: str | Path) -> str:
    """SHA-256 (hex) of a demonstration file's *content*, the digest the dataset manifest records
    and ``lfd verify`` checks (:mod:`lfd.sim.datasets`). For an ``lfd.demo`` archive: for every
    array (sorted by name) its name, dtype, shape and little-endian bytes, then the metadata as
    sorted JSON without the write time ``created``, so the zip container's timestamps do not
    count; for a ``.csv`` recording (no container, no write time), its bytes."""
    path = Path(path)
    h = hashlib.sha256()
    if path.suffix.lower() == ".csv":
        h.update(path.read_bytes())
        return h.hexdigest()
    arrays, meta = load_archive(path, DEMO_KIND, (DEMO_VERSION,))
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        h.update(name.encode())
        h.update(str(a.dtype.str).encode())
        h.update(json.dumps(list(a.shape)).encode())
        h.update(a.tobytes())
    meta = {k: v for k, v in meta.items() if k != "created"}
    h.update(json.dumps(meta, sort_keys=True, allow_nan=False).encode())
    return h.hexdigest()


def load_demos(path: str | Path, skill: str | None = None) -> list[Demo]:
    """Load demonstrations from a directory (every ``*.npz`` and ``*.csv``, sorted) or one file.

    Every file is checked completely before anything is returned: a malformed file raises
    :class:`DemoFormatError` naming the file, the field and the row, and nothing is half-loaded.
    ``skill``: the skill the demonstrations must be of; a file whose metadata names another skill
    is refused (naming the file and both skills), so that a demonstration copied into the wrong
    folder is never learned silently. Files without a skill in their metadata (a user's CSV) are
    accepted.
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".npz", ".csv"))
        if not files:
            raise FileNotFoundError(f"no demonstrations (*.npz, *.csv) in {path}")
    elif path.exists():
        files = [path]
    else:
        raise FileNotFoundError(f"no such file or directory: {path}")
    demos = [Demo.load(f) for f in files]
    if skill is not None:
        for d in demos:
            if d.skill is not None and d.skill != skill:
                raise DemoFormatError(
                    f"{d.source}: a demonstration of {d.skill!r}, not of {skill!r}")
    return demos
