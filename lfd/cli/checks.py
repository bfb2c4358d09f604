"""Checks of command-line arguments that run before any work, each failing as one line that
names the option (:class:`lfd.cli.CliError`): an hour of trials must not end in "no such
directory", and a typo must not start one.
"""

from __future__ import annotations

import ctypes.util
import os
import socket
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import urlsplit

from lfd.cli import CliError
from lfd.provenance import TUNING_SEEDS, check_seed_drawn
from lfd.sim.tasks.params import DEFAULT_PERCEPTION, DEFAULT_PLANT, PERCEPTION, PLANT

__all__ = ["usable_cores", "count", "seed", "reported_seed", "unique_names", "jobs",
           "output_file", "video_file", "scheduler_reachable", "rendering_available",
           "VIDEO_SUFFIXES", "MAX_TRIALS", "add_perception",
           "add_plant"]

#: Video containers the recorder writes (:class:`lfd.sim.render.VideoRecorder`).
VIDEO_SUFFIXES = (".mp4", ".gif")
#: Largest trial count a command accepts: a 100-trial cell is the largest the book uses, and
#: trials are simulated one by one, so 100,000 per cell is already weeks of computing; larger
#: numbers are typos (their bookkeeping alone would fill the memory before any trial ran).
MAX_TRIALS = 100_000
#: How long a Dask scheduler may take to accept a connection before the command gives up [s].
SCHEDULER_TIMEOUT_S = 5.0


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity, which a container or ``taskset`` can
    restrict below ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def count(value: int, option: str, lo: int = 1, hi: int = MAX_TRIALS) -> int:
    """``value`` if ``lo <= value <= hi``, else a :class:`CliError` naming ``option``."""
    if not lo <= value <= hi:
        raise CliError(f"{option} must be between {lo} and {hi:,}, got {value}")
    return value


def seed(value: int, option: str = "--seed") -> int:
    """A base seed: a non-negative integer (numpy's ``SeedSequence`` takes no negative ones)."""
    if value < 0:
        raise CliError(f"{option} must be a non-negative integer, got {value}")
    return value


def reported_seed(value: int, seed_drawn: str | None, tuning: bool) -> str | None:
    """The date a reported run's base seed ``value`` was drawn (``--seed-drawn``), or ``None``
    for a tuning run (``--tuning``). A run without either, a tuning seed
    (:data:`lfd.provenance.TUNING_SEEDS`) without ``--tuning``, both options at once or a
    malformed or future date is refused: a stored result says which kind it is."""
    if tuning:
        if seed_drawn is not None:
            raise CliError("--tuning and --seed-drawn exclude each other: a tuning seed was not "
                           "drawn afresh")
        return None
    if value in TUNING_SEEDS:
        raise CliError(f"--seed {value} is a tuning seed ({', '.join(map(str, TUNING_SEEDS))}): "
                       f"a reported run needs a base seed drawn afresh (--seed-drawn "
                       f"YYYY-MM-DD), or pass --tuning")
    if seed_drawn is None:
        raise CliError(f"--seed-drawn YYYY-MM-DD (the date base seed {value} was drawn) is "
                       f"required for a reported run, or pass --tuning")
    try:
        return check_seed_drawn(value, seed_drawn)
    except ValueError as e:
        raise CliError(f"--seed-drawn: {e}") from None


def unique_names(names: Sequence[str], option: str) -> list[str]:
    """The comma-separated ``names`` of ``option``; a repeated name is refused (it would run
    the same trials twice and report them as separate cells)."""
    names = list(names)
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise CliError(f"{option} names {', '.join(repeated)} more than once")
    if not names:
        raise CliError(f"{option} is empty")
    return names


def jobs(value: int, force: bool = False, option: str = "--jobs") -> int:
    """Worker processes: ``-1`` (all usable cores), ``-k`` (all but k-1) or ``1..cores``; more
    than :func:`usable_cores` only with ``force`` (each trial is CPU-bound: more workers than
    cores make every trial slower, not the run faster)."""
    cores = usable_cores()
    if value == 0 or value < -cores:
        raise CliError(f"{option} must be -1 (all {cores} usable cores), 1..{cores}, or -k for "
                       f"all but k-1, got {value}")
    if value > cores and not force:
        raise CliError(f"{option} {value} exceeds the {cores} usable cores (trials are "
                       "CPU-bound and would run slower); pass --force-jobs to insist")
    return value


def output_file(path: str | os.PathLike | None, option: str) -> Path | None:
    """``path`` as a ``Path`` if a file can be written there (its directory exists and is
    writable, and it is not a directory); None stays None."""
    if path is None:
        return None
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise CliError(f"{option} {p} is a directory, not a file")
    if not parent.is_dir():
        raise CliError(f"{option} {p}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise CliError(f"{option} {p}: not writable")
    return p


def video_file(path: str | os.PathLike | None, option: str = "--video") -> Path | None:
    """An :func:`output_file` whose suffix is one of :data:`VIDEO_SUFFIXES`."""
    p = output_file(path, option)
    if p is not None and p.suffix.lower() not in VIDEO_SUFFIXES:
        raise CliError(f"{option} {p}: unsupported video format {p.suffix or '(none)'!r}; "
                       f"use {' or '.join(VIDEO_SUFFIXES)}")
    return p


def scheduler_reachable(address: str | None, option: str = "--scheduler",
                        timeout: float = SCHEDULER_TIMEOUT_S) -> str | None:
    """``address`` (``tcp://host:port``) if a TCP connection opens within ``timeout`` seconds;
    else a :class:`CliError` saying so (Dask itself would wait much longer, then raise)."""
    if address is None:
        return None
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls") or not parts.hostname or parts.port is None:
        raise CliError(f"{option} {address!r}: expected tcp://HOST:PORT")
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=timeout):
            pass
    except OSError as e:
        raise CliError(f"{option} {address}: no Dask scheduler answers there within "
                       f"{timeout:g} s ({e.strerror or e}); start one with `dask scheduler` "
                       "or drop the option to run on this machine") from None
    return address


def rendering_available() -> None:
    """Raise :class:`CliError` saying what to install if MuJoCo cannot render offscreen with
    the back end of ``MUJOCO_GL`` (:mod:`lfd.sim` defaults it to ``egl``)."""
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    libs = {"egl": ("EGL", "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri"),
            "osmesa": ("OSMesa", "apt-get install libosmesa6"),
            "glfw": ("glfw", "a display and apt-get install libglfw3")}
    if backend in libs:
        lib, how = libs[backend]
        if ctypes.util.find_library(lib) is None:
            raise CliError(f"rendering needs the {lib} library for MUJOCO_GL={backend}, which is "
                           f"not installed (Debian: {how})")


def add_perception(parser) -> None:
    """Add ``--perception LEVEL`` (the frames every method is given, one of
    :data:`lfd.sim.tasks.params.PERCEPTION`; default ``calibrated``) to ``parser``."""
    parser.add_argument("--perception", default=DEFAULT_PERCEPTION, choices=list(PERCEPTION),
                        help=f"registration error of the perceived frames (default "
                             f"{DEFAULT_PERCEPTION}; see lfd.sim.tasks.params.PERCEPTION)")


def add_plant(parser) -> None:
    """Add ``--plant LEVEL`` (how the simulated robot differs from the controller's model, one
    of :data:`lfd.sim.tasks.params.PLANT`; default ``ideal``) to ``parser``."""
    parser.add_argument("--plant", default=DEFAULT_PLANT, choices=list(PLANT),
                        help=f"the robot's friction, inertia and payload errors (default "
                             f"{DEFAULT_PLANT}; see lfd.sim.tasks.params.PLANT)")
