"""Sessions: tests, tests_slow, results_fresh, book, book_classroom, lab, figures, data, sweeps,
screenshots, bench, lint, lock.

Every session installs the exact, hashed pins of ``environment.lock`` (``uv pip sync
--require-hashes``) and then ``lfd`` itself without dependencies, so a run is reproducible.
"""

from __future__ import annotations

import os

import nox

nox.options.default_venv_backend = "uv|virtualenv"
nox.options.sessions = ["tests"]
nox.options.reuse_existing_virtualenvs = True

PYTHON = "3.11"
LOCK = "environment.lock"
PLATFORM = "x86_64-manylinux_2_28"


def _install(session: nox.Session) -> None:
    if session.venv_backend == "uv":
        session.run("uv", "pip", "sync", "--require-hashes", LOCK, silent=True)
        session.run("uv", "pip", "install", "--no-deps", "-e", ".", silent=True)
    else:
        session.install("--require-hashes", "-r", LOCK)
        session.install("--no-deps", "-e", ".")


def _env() -> dict[str, str]:
    return {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONHASHSEED": "0"}


@nox.session(python=PYTHON)
def tests(session: nox.Session) -> None:
    """Fast tests (math, simulation integration); the default session (~ a few minutes). They
    include the check that every stored result was computed from the current code and
    demonstrations (``results_fresh``): a change that alters results fails them until
    ``nox -s sweeps`` is rerun."""
    _install(session)
    session.run("pytest", "-m", "not slow", "-n", "2", *session.posargs, env=_env())


@nox.session(python=PYTHON)
def tests_slow(session: nox.Session) -> None:
    """Long simulation tests (randomised-trial stability sweeps)."""
    _install(session)
    session.run("pytest", "-m", "slow", "-n", "2", *session.posargs, env=_env())


@nox.session(python=PYTHON)
def results_fresh(session: nox.Session) -> None:
    """Every stored result under data/results was computed from the current code and
    demonstrations (its recorded results hash is ``lfd.provenance.results_hash()``); fails,
    naming the file, when ``nox -s sweeps`` must be rerun."""
    _install(session)
    session.run("pytest", "-m", "stale_check", "tests/test_stored_results.py",
                *session.posargs, env=_env())


#: Where each build of the book goes: the reference one (``nox -s book``) and classroom mode
#: (``nox -s book_classroom``, ``LFD_CLASSROOM=1``) into its own folder, so that the two
#: execution caches never mix (a notebook's cache key is its code, not its environment).
BUILD_DIRS = {"normal": "book", "classroom": "book/_build/classroom"}


def _build_book(session: nox.Session, mode: str) -> None:
    """Build the book in ``mode``, record each page's execution time (book/_times/<mode>.json,
    read by the intro page), then re-read the intro page so that it shows the new times.

    Classroom mode first executes the pages into the build's cache, as many at a time as there
    are CPUs (``lfd.cli.book_execute``), records their times and then builds once: every page
    but the intro comes from the cache, and the intro reads the new times in that one pass. The
    reference build executes its pages one at a time inside jupyter-book (its pages report
    timings that another page running beside them would change)."""
    env = {**_env(), "LFD_CLASSROOM": "1" if mode == "classroom" else "0"}
    out = BUILD_DIRS[mode]
    cache = f"{out}/_build/.jupyter_cache"
    build = ["jupyter-book", "build", "book", "-W", "-n", "--keep-going", "--path-output", out]
    if mode == "classroom":
        session.run("python", "-m", "lfd.cli.book_execute", cache, env=env)
        session.run("python", "-m", "lfd.cli.book_times", mode, cache, env=env)
        session.run(*build, *session.posargs, env=env)
        return
    session.run(*build, *session.posargs, env=env)
    session.run("python", "-m", "lfd.cli.book_times", mode, cache, env=env)
    os.utime("book/intro.md")  # intro executes on every read (mystnb execution_mode: force)
    session.run(*build, *session.posargs, env=env)


@nox.session(python=PYTHON)
def book(session: nox.Session) -> None:
    """Execute every notebook and build the HTML book; fails on any cell error or warning.
    Records the pages' run times in book/_times/normal.json."""
    _install(session)
    _build_book(session, "normal")


@nox.session(python=PYTHON)
def book_classroom(session: nox.Session) -> None:
    """The book in classroom mode (``LFD_CLASSROOM=1``: fewer trials, shorter horizons, a banner
    on every page) into book/_build/classroom/_build/html; records the pages' run times in
    book/_times/classroom.json."""
    _install(session)
    _build_book(session, "classroom")


@nox.session(python=PYTHON)
def lab(session: nox.Session) -> None:
    """JupyterLab from the locked environment, started in book/ so that every page opens as a
    notebook (jupytext; book/_jupyter sets the default viewer of .md files) and runs as in the
    build. Options after ``--`` go to JupyterLab, e.g. ``nox -s lab -- --port 8899
    --no-browser``; ``LFD_CLASSROOM=1 nox -s lab`` runs the pages in classroom mode."""
    _install(session)
    config = os.path.abspath("book/_jupyter")
    path = os.pathsep.join(p for p in (config, os.environ.get("JUPYTER_CONFIG_PATH")) if p)
    root = ["--allow-root"] if os.name == "posix" and os.geteuid() == 0 else []  # e.g. in CI
    with session.chdir("book"):
        session.run("jupyter", "lab", *root, *session.posargs,
                    env={**_env(), "JUPYTER_CONFIG_PATH": path})


@nox.session(python=PYTHON)
def figures(session: nox.Session) -> None:
    """Regenerate every figure and table file under book/figures (without building HTML)."""
    _install(session)
    session.run("python", "-m", "lfd.cli", "figures", "--out", "book/figures", env=_env())


@nox.session(python=PYTHON)
def data(session: nox.Session) -> None:
    """Regenerate the demonstrations of all seven skills into data/demos (with the manifest)."""
    _install(session)
    session.run("lfd", "demos", "all", "--force", *session.posargs, env=_env())


#: The precomputed sweeps the book reads from data/results (each also records its own command).
#: Every sweep runs on a base seed drawn afresh (``secrets.randbelow``) after the defaults were
#: frozen and says so: ``--seed S --seed-drawn YYYY-MM-DD`` (table2_100:
#: ``lfd.paper.success.sweep_command()``).
SWEEPS = [
    ["lfd", "sweep", "trials", "--name", "table2_100", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods",
     "pose,replay,paper,ours,manual,pose-stiff", "--trials", "100", "--seed", "647085946",
     "--seed-drawn", "2026-12-22", "--perception", "calibrated", "--jobs", "2"],
    ["lfd", "sweep", "trials", "--name", "robustness_exact", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods", "pose,replay,paper,ours,manual",
     "--trials", "10", "--seed", "1900148305", "--seed-drawn", "2026-12-22", "--perception",
     "exact", "--jobs", "2"],
    ["lfd", "sweep", "trials", "--name", "robustness_calibrated", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods", "pose,replay,paper,ours,manual",
     "--trials", "10", "--seed", "1900148305", "--seed-drawn", "2026-12-22", "--perception",
     "calibrated", "--jobs", "2"],
    ["lfd", "sweep", "trials", "--name", "robustness_camera", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods", "pose,replay,paper,ours,manual",
     "--trials", "10", "--seed", "1900148305", "--seed-drawn", "2026-12-22", "--perception",
     "camera", "--jobs", "2"],
    ["lfd", "sweep", "trials", "--name", "robustness_camera2x", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods", "pose,replay,paper,ours,manual",
     "--trials", "10", "--seed", "1900148305", "--seed-drawn", "2026-12-22", "--perception",
     "camera2x", "--jobs", "2"],
    # the plant levels (robustness_calibrated is the identified level: same seed and perception)
    ["lfd", "sweep", "trials", "--name", "plant_ideal", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods", "pose,replay,paper,ours,manual",
     "--trials", "10", "--seed", "1900148305", "--seed-drawn", "2026-12-22", "--perception",
     "calibrated", "--plant", "ideal", "--jobs", "2"],
    ["lfd", "sweep", "trials", "--name", "plant_identified2x", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods", "pose,replay,paper,ours,manual",
     "--trials", "10", "--seed", "1900148305", "--seed-drawn", "2026-12-22", "--perception",
     "calibrated", "--plant", "identified2x", "--jobs", "2"],
    # the candidates for removing the tracking error, at the identified plant
    ["lfd", "sweep", "trials", "--name", "plant_candidates", "--skills",
     "press_pcb,mount_gear,insert_shaft,slide_peg", "--methods",
     "ours-nowrench,ours-track,ours-wrenchstatic", "--trials", "10", "--seed", "1900148305",
     "--seed-drawn", "2026-12-22", "--perception", "calibrated", "--jobs", "2"],
    ["lfd", "sweep", "ablations", "--trials", "10", "--seed", "1070625169", "--seed-drawn",
     "2026-12-22", "--jobs", "2"],
    ["lfd", "sweep", "new-poses", "--trials", "5", "--seed", "187157869", "--seed-drawn",
     "2026-12-22", "--jobs", "2"],
    ["lfd", "assembly", "--seed", "2110950668", "--seed-drawn", "2026-12-22",
     "--out", "data/results/assembly/assembly_seed2110950668.mp4",
     "--json", "data/results/assembly/assembly_seed2110950668.json",
     "--stills", "data/results/assembly/stills_seed2110950668"],
]  # fmt: skip


@nox.session(python=PYTHON)
def sweeps(session: nox.Session) -> None:
    """Rerun the heavy sweeps under data/results (100-trial Table II, new part poses,
    ablations, the whole assembly); ~80 min on 2 cores. Options after ``--`` go to every
    ``lfd sweep`` (e.g. ``nox -s sweeps -- --resume`` continues interrupted sweeps); for other
    options run the commands of SWEEPS by hand."""
    _install(session)
    for cmd in SWEEPS:
        extra = session.posargs if cmd[:2] == ["lfd", "sweep"] else []
        session.run(*cmd, *extra, env=_env())


@nox.session(python=PYTHON)
def screenshots(session: nox.Session) -> None:
    """Headless-Chromium screenshots of the built book's pages (needs Debian's chromium)."""
    _install(session)
    session.run("python", "-m", "lfd.cli.book_check", "book/_build/html", "--out",
                "book/_build/screenshots", *session.posargs, env=_env())


@nox.session(python=PYTHON)
def bench(session: nox.Session) -> None:
    """Benchmarks at the paper's sizes; prints a table and, last, one JSON line."""
    _install(session)
    session.run("lfd", "bench", "--json", *session.posargs, env=_env())


@nox.session(python=PYTHON)
def lint(session: nox.Session) -> None:
    """ruff check, and the import rules of the floors (tests/test_layout.py)."""
    _install(session)
    session.run("ruff", "check", "lfd", "tests", "noxfile.py")
    session.run("pytest", "-q", "-p", "no:cacheprovider", "tests/test_layout.py",
                "tests/test_book_pages.py", env=_env())


@nox.session(python=PYTHON, venv_backend="none")
def lock(session: nox.Session) -> None:
    """Re-compile environment.lock from requirements.in (exact pins with hashes)."""
    session.run(
        "uv", "pip", "compile", "--generate-hashes", "--python-version", PYTHON,
        "--python-platform", PLATFORM, "requirements.in", "-o", LOCK, external=True,
    )  # fmt: skip
