"""Ablations of the paper's method (``ours``) as evaluation methods, and the ablation sweep.

Each ablation changes **one** choice of :class:`lfd.skill.ForcefulSkill` relative to its
defaults (so the variants stay valid when the defaults change) and is executed exactly like
``ours`` (online adaptation, :mod:`lfd.execution`, Alg. 1, default
:class:`~lfd.execution.ExecutionConfig`). Names (:func:`ablation` parses them):

``ours``
    the reference: the lfd defaults (:mod:`lfd.eval.methods`).
``ours-noprior``
    ``stiffness_prior=None``: no MAP prior on the compliance (:mod:`lfd.skill`, "The MAP
    prior"); the directions the data do not excite go to a bound (mostly the upper ones).
``ours-fixedK``
    ``optimize_stiffness=False``: no stiffness model (no eqs. 6-7); the attractors of eq. 5 are
    executed at the initial gain ``K_p`` (paper Sec. VI-B.1: 400 N/m and 400 Nm/rad). Tests
    whether the *learned* stiffness matters or the attractor alone carries the force.
``ours-paperobj``
    ``objective="paper"``: eq. 7 literally, ``min ||sum_m eps_m||`` (one 6-vector equation for
    the 12 unknowns of the two 3x3 compliance blocks, :mod:`lfd.stiffness`), instead of the
    weighted least squares ``"wls"`` of the residuals of eq. 6. The default objective is
    chosen by this ablation (:func:`choose_objective`; the book's Implementation notes,
    "The stiffness objective").
``ours-singlepass``
    ``stiffness_mean="model"``, ``attractor_iterations=0``: the paper's single learning pass
    (eq. 6 with the attractor model's mean, no re-estimation of the attractors) instead of
    lfd's self-consistent means (see :mod:`lfd.skill`). Two options, one choice.
``ours-eq5rot``
    ``rotation_input="eq5"``: eq. 5's rotational input (unit inertia, damping 40) in contact
    too, instead of the arm's own (:func:`lfd.skill.arm_rotation_inputs`).
``ours-nocap``
    ``residual_cap=None``: the rotational stiffness of contact components from eq. 6's
    regression alone, without the cap by its residuals
    (:func:`lfd.skill.residual_capped_stiffness`).
``ours-euclid``
    ``manifold="euclidean"``: the TP-HSMM on 7-vectors (quaternion as a 4-vector, pbdlib
    style) instead of R^3 x S^3 (paper Sec. V-A.3, Riemannian manifold).
``ours-N<n>``
    ``n_components=n`` instead of paper Table I's N.
``ours-M<m>``
    learned from the first ``m`` demonstrations instead of Table I's M (all of ``data/demos``).
    For ``m`` above the M of ``data/demos`` the missing ones come from the same simulated
    teacher (:func:`lfd.sim.datasets.generate_demos` with the dataset seed of ``data/demos``),
    generated once into :func:`extra_demo_root` (``data/extra_demos``, its own manifest with
    every task and teacher seed): the first M of them reproduce ``data/demos`` (checked by
    content digest and recorded), the M+1-th onwards are new demonstrations.

:data:`EVALUATION_METHODS` holds the variants above on the default grids :data:`N_GRID` and
:data:`M_GRID`, registered in :data:`lfd.eval.methods.METHODS` at import (:mod:`lfd.eval.trials`
imports this module at its top); :func:`register_ablation` registers any other ``ours-N<n>`` /
``ours-M<m>`` in this process.

The sweep (:func:`run_ablations`, CLI ``lfd sweep ablations``) runs the cells of
:func:`sweep_cells`: the four method variants on :data:`SWEEP_SKILLS` (insert_shaft and
press_pcb are force-dependent, slide_peg's twist is where rotations and the manifold matter),
and the N and M curves on :data:`CURVE_SKILLS` (the cell at Table I's value is ``ours`` and is
not run twice). Trial ``i`` of base seed ``S`` uses ``lfd.eval.trials.trial_seed(S, i)``: every
variant meets the same scenes. The trials run through the sweep runner
:func:`lfd.eval.sweeps.run_cells`. Files, with the conventions of :mod:`lfd.eval.sweeps`:

``<dir>/<name>.csv``
    one row per trial (:data:`lfd.eval.sweeps.TRIAL_COLUMNS`; readable by
    :func:`lfd.eval.sweeps.load_sweep`).
``<dir>/<name>_learning.csv``
    one row per (skill, method): learning times (paper Table I's last column; the fastest of
    ``learn_repeats`` fresh fits) and the fit of the attractor TP-HSMM (:func:`learning_record`:
    log-likelihood, parameters, BIC, EM iterations, unvisited components, learned stiffness).
``<dir>/<name>.json``
    ``summary`` (Wilson 95 % intervals), ``seed``, ``cells``, ``trials``, ``ablations`` (the
    options of every method), ``defaults`` (the ForcefulSkill defaults they are relative to),
    ``extra_demos`` (their seeds and digests), ``provenance`` (:func:`lfd.provenance.stamp`),
    ``command`` (reruns the sweep), ``wall_s`` and ``learn_wall_s``, ``backend``, ``errors``.
"""

from __future__ import annotations

import contextlib
import fcntl
import inspect
import json
import math
import os
import re
import shlex
import threading
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact

from lfd.demo import Demo, load_demos
from lfd.eval.methods import (
    METHODS,
    demo_root,
    evaluation_method,
    learned_skill,
    register,
    run_skill_method,
)
from lfd.eval.parallel import TrialError, map_trials
from lfd.eval.sweeps import (
    DEFAULT_DIR,
    TRIAL_COLUMNS,
    load_sweep,
    parse_bool,
    parse_float,
    read_csv_rows,
    run_cells,
    seed_args,
    summarize,
    sweep_trial,
)
from lfd.paths import data_dir
from lfd.provenance import check_seed_drawn
from lfd.sim.datasets import TABLE_I_M, generate_demos
from lfd.skill import TABLE_I, ForcefulSkill

__all__ = [
    "Ablation",
    "ABLATIONS",
    "REFERENCE",
    "SWEEP_SKILLS",
    "CURVE_SKILLS",
    "N_GRID",
    "M_GRID",
    "EVALUATION_METHODS",
    "ablation",
    "register_ablation",
    "extra_demo_root",
    "extra_demo_record",
    "ablation_demos",
    "fit_ablation",
    "learned_ablation",
    "run_ablation",
    "learning_record",
    "sweep_cells",
    "run_ablations",
    "load_ablations",
    "variant_summary",
    "curve_summary",
    "learning_curve",
    "compare_to_reference",
    "choose_objective",
]

#: The reference method (the lfd defaults, :mod:`lfd.eval.methods`).
REFERENCE = "ours"
#: Skills of the method variants: force-dependent (insert_shaft, press_pcb) and rotational
#: (slide_peg's compliant twist).
SWEEP_SKILLS: tuple[str, ...] = ("insert_shaft", "press_pcb", "slide_peg")
#: Skills of the N and M curves (the force-dependent ones).
CURVE_SKILLS: tuple[str, ...] = ("insert_shaft", "press_pcb")
#: Numbers of components of the registered ``ours-N<n>`` (Table I: 23 for insert_shaft, 22 for
#: press_pcb, 24 for slide_peg).
N_GRID: tuple[int, ...] = (6, 12, 18, 30)
#: Numbers of demonstrations of the registered ``ours-M<m>`` (Table I: 2, 4, 2).
M_GRID: tuple[int, ...] = (1, 2, 3, 4, 6)

_NAME_RE = re.compile(r"^ours-(?P<kind>[NM])(?P<value>[0-9]+)$")


@dataclass(frozen=True)
class Ablation:
    """One variant of the method: an evaluation method name and what it changes.

    ``options`` are :class:`~lfd.skill.ForcefulSkill` keyword overrides of the defaults (given
    to :meth:`~lfd.skill.ForcefulSkill.for_skill`); ``n_demos`` restricts (or extends) the
    demonstrations to the first ``n_demos``; ``group`` is ``"reference"``, ``"stiffness"``,
    ``"objective"``, ``"learning"``, ``"manifold"``, ``"N"`` or ``"M"``; ``value`` is N or M
    for the curves.
    """

    name: str
    group: str
    description: str
    options: dict = field(default_factory=dict)
    n_demos: int | None = None
    value: int | None = None

    def as_dict(self) -> dict:
        return {"name": self.name, "group": self.group, "description": self.description,
                "options": dict(self.options), "n_demos": self.n_demos, "value": self.value}


#: The fixed variants by name (``ours-N<n>``, ``ours-M<m>`` are parsed by :func:`ablation`).
ABLATIONS: dict[str, Ablation] = {a.name: a for a in (
    Ablation("ours", "reference", "lfd defaults (wls objective, self-consistent stiffness, "
             "MAP prior towards 1000 N/m and 40 Nm/rad, force-blended execution, R^3 x S^3, "
             "Table I's N and M)"),
    Ablation("ours-noprior", "stiffness", "no MAP prior: the directions the data do not "
             "excite go to a bound", {"stiffness_prior": None}),
    Ablation("ours-fixedK", "stiffness", "no stiffness optimisation: attractors executed at "
             "the initial K_p (400 N/m, 400 Nm/rad)", {"optimize_stiffness": False}),
    Ablation("ours-paperobj", "objective", "eq. 7 literally: min ||sum eps|| instead of the "
             "weighted least squares of eq. 6's residuals", {"objective": "paper"}),
    Ablation("ours-singlepass", "learning", "the paper's single pass: eq. 6 with the attractor "
             "model's mean, no re-estimation", {"stiffness_mean": "model",
                                                "attractor_iterations": 0}),
    Ablation("ours-eq5rot", "stiffness", "eq. 5's unit-inertia rotational input in contact "
             "instead of the arm's", {"rotation_input": "eq5"}),
    Ablation("ours-nocap", "stiffness", "no cap of the rotational stiffness by eq. 6's "
             "residuals in contact", {"residual_cap": None}),
    Ablation("ours-euclid", "manifold", "Euclidean TP-HSMM on R^7 (quaternion as a 4-vector) "
             "instead of R^3 x S^3", {"manifold": "euclidean"}),
)}

#: Groups in the order the book shows them.
GROUPS = ("reference", "stiffness", "objective", "learning", "manifold", "N", "M")


def ablation(name: str) -> Ablation:
    """The :class:`Ablation` called ``name``: one of :data:`ABLATIONS`, ``ours-N<n>`` (n >= 1
    components) or ``ours-M<m>`` (the first m >= 1 demonstrations)."""
    if not isinstance(name, str):
        raise TypeError(f"an ablation name is a string, got {type(name).__name__}")
    if name in ABLATIONS:
        return ABLATIONS[name]
    m = _NAME_RE.match(name)
    if m is None:
        raise ValueError(f"unknown ablation {name!r}; known: {', '.join(ABLATIONS)}, "
                         "ours-N<n> (components), ours-M<m> (demonstrations)")
    value = int(m["value"])
    if value < 1:
        raise ValueError(f"{name!r}: the number must be >= 1")
    if m["kind"] == "N":
        return Ablation(name, "N", f"N = {value} components instead of Table I's",
                        {"n_components": value}, value=value)
    return Ablation(name, "M", f"the first M = {value} demonstrations instead of Table I's",
                    n_demos=value, value=value)


# ---------------------------------------------------------------------------------------------
# Demonstrations
# ---------------------------------------------------------------------------------------------
_GEN_LOCK = threading.Lock()


def extra_demo_root() -> Path:
    """Cache of the extra demonstrations of ``ours-M<m>``: ``$LFD_EXTRA_DEMO_ROOT`` if set,
    else ``data/extra_demos`` of the working directory if it exists, else of the repository
    holding ``lfd`` (:func:`lfd.paths.data_dir`; outside ``data/demos``, so that no other code
    loads them as part of the dataset)."""
    return data_dir("extra_demos", "LFD_EXTRA_DEMO_ROOT")


def _dataset_seed(root: Path, skill: str) -> int:
    """The dataset seed ``data/demos`` was generated with (its manifest), 0 if not recorded."""
    try:
        m = json.loads((root / "manifest.json").read_text())
        return int(m["skills"][skill]["seed"])
    except (OSError, KeyError, ValueError, TypeError):
        return 0


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock on ``path`` across processes (POSIX ``flock``), and across threads."""

    path.parent.mkdir(parents=True, exist_ok=True)
    with _GEN_LOCK, open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _extra_files(skill: str, n: int, root: Path, extra_root: Path) -> list[Path]:
    """The first ``n`` demonstration files of the teacher's sequence for ``skill`` in
    ``extra_root`` (generated there, seeded like ``root``, if fewer exist)."""

    d = extra_root / skill
    with _file_lock(extra_root / f".{skill}.lock"):
        files = sorted(d.glob("demo_*.npz"))
        if len(files) < n:
            generate_demos(skill, n=max(n, max(M_GRID)), seed=_dataset_seed(root, skill),
                           out_dir=d, progress=False, manifest=extra_root / "manifest.json")
            files = sorted(d.glob("demo_*.npz"))
    return files[:n]


def extra_demo_record(skill: str, root: str | os.PathLike | None = None,
                      extra_root: str | os.PathLike | None = None) -> dict | None:
    """What the extra demonstrations of ``skill`` are: their manifest entry (seeds, digests)
    and ``prefix_matches``, whether the first M reproduce ``data/demos`` (content digests).
    None if none were generated."""

    root = demo_root() if root is None else Path(root)
    extra_root = extra_demo_root() if extra_root is None else Path(extra_root)
    try:
        entry = json.loads((extra_root / "manifest.json").read_text())["skills"][skill]
    except (OSError, KeyError, ValueError):
        return None
    try:
        base = json.loads((root / "manifest.json").read_text())["skills"][skill]["files"]
        ref = [f["sha256"] for f in base]
        got = [f["sha256"] for f in entry["files"]][: len(ref)]
        prefix = got == ref
    except (OSError, KeyError, ValueError):
        prefix = None
    files = [{k: f[k] for k in ("file", "attempt", "task_seed", "teacher_seed", "sha256")}
             for f in entry["files"]]
    return {"dir": str(extra_root / skill), "seed": entry["seed"], "n": entry["n"],
            "discarded": entry["discarded"], "files": files, "prefix_matches": prefix}


def ablation_demos(skill: str, m: int, root: str | os.PathLike | None = None,
                   extra_root: str | os.PathLike | None = None) -> list:
    """The first ``m`` demonstrations of ``skill``: those of ``root/skill`` (default
    ``data/demos``, Table I's M) and, beyond them, the next ones of the same seeded teacher
    from :func:`extra_demo_root` (generated on first use by the simulated teacher)."""

    if isinstance(m, bool) or int(m) != m or m < 1:
        raise ValueError(f"the number of demonstrations must be a positive integer, got {m!r}")
    m = int(m)
    root = demo_root() if root is None else Path(root)
    path = root / skill
    if not path.is_dir():
        raise FileNotFoundError(f"no demonstrations for {skill!r} in {path} (generate them with "
                                f"`lfd demos {skill}` or set LFD_DEMO_ROOT)")
    base = load_demos(path)
    if m <= len(base):
        return base[:m]
    extra_root = extra_demo_root() if extra_root is None else Path(extra_root)
    files = _extra_files(skill, m, root, extra_root)
    if len(files) < m:
        raise RuntimeError(f"{skill}: only {len(files)} demonstrations in {extra_root / skill}, "
                           f"{m} needed")
    return base + [Demo.load(f) for f in files[len(base):m]]


# ---------------------------------------------------------------------------------------------
# Learning and execution
# ---------------------------------------------------------------------------------------------
_CACHE: dict[tuple, object] = {}
_LOCK = threading.Lock()


def fit_ablation(skill: str, name: str, root: str | os.PathLike | None = None):
    """A fresh :class:`~lfd.skill.ForcefulSkill` of variant ``name`` learned for ``skill``
    (not cached; warnings of the fit, e.g. unvisited TP-HSMM components, are recorded in
    ``fit_warnings`` and suppressed)."""


    ab = ablation(name)
    root = demo_root() if root is None else Path(root)
    if ab.n_demos is None:
        path = root / skill
        if not path.is_dir():
            raise FileNotFoundError(f"no demonstrations for {skill!r} in {path} (generate them "
                                    f"with `lfd demos {skill}` or set LFD_DEMO_ROOT)")
        demos = load_demos(path)
    else:
        demos = ablation_demos(skill, ab.n_demos, root)
    model = ForcefulSkill.for_skill(skill, **ab.options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model.fit(demos)


def learned_ablation(skill: str, name: str, root: str | os.PathLike | None = None):
    """The skill of variant ``name`` learned for ``skill`` (cached per process; variants that
    only change options share :func:`lfd.eval.methods.learned_skill`'s cache)."""

    ab = ablation(name)
    if ab.n_demos is None:
        return learned_skill(skill, REFERENCE, root, **ab.options)
    root = demo_root() if root is None else Path(root)
    key = (skill, name, str(root.resolve()))
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = fit_ablation(skill, name, root)
        return _CACHE[key]


def run_ablation(name: str, task, config=None, *, progress: bool = False):
    """Execute variant ``name`` on ``task`` for ``task.T`` seconds, as ``ours`` is executed
    (:func:`lfd.eval.methods.run_skill_method`). Returns ``(summary dict, ExecutionTrace)``."""

    skill = learned_ablation(task.name, name)
    out, trace = run_skill_method(name, task, config, progress=progress, skill=skill)
    return {
        "replan_median_ms": out["replan_median_ms"],
        "replans": out["replans"],
        "transitions": out["transitions"],
        "n_components": skill.n_components,
        "n_demos": len(skill.demo_lengths),
        "learn_total_s": out["learn_total_s"],
    }, trace


def _method(name: str):
    return evaluation_method(name, run_ablation, f"Evaluation method {name!r}: "
                             f"{ablation(name).description} (lfd.eval.ablations).")


def _default_names() -> list[str]:
    return ([n for n in ABLATIONS if n != REFERENCE] + [f"ours-N{n}" for n in N_GRID]
            + [f"ours-M{m}" for m in M_GRID])


#: The variants on the default grids by evaluation name (registered in
#: :data:`lfd.eval.methods.METHODS` at import; ``ours`` itself is :mod:`lfd.eval.methods`').
EVALUATION_METHODS = {name: _method(name) for name in _default_names()}


def register_ablation(name: str) -> str:
    """Register variant ``name`` (e.g. ``ours-N40``) in :data:`lfd.eval.methods.METHODS` of this
    process, if it is not there yet; returns the name. ``ours`` is left to lfd.eval.methods."""
    ablation(name)  # validates
    if name not in METHODS:
        register(name, _method(name))
    return name


for _name, _fn in EVALUATION_METHODS.items():
    if _name not in METHODS:
        register(_name, _fn)


# ---------------------------------------------------------------------------------------------
# The fit of a variant
# ---------------------------------------------------------------------------------------------
def _n_params(model) -> int:
    """Free parameters of the TP-HSMM's likelihood: per component and frame a mean (tdim) and
    a covariance (tdim (tdim+1)/2), plus K-1 mixing weights and K-1 stay probabilities of the
    left-to-right chain (the durations and transitions are read off afterwards)."""
    d = model.manifold.tdim
    K, P = model.n_components, model.n_frames
    return int(K * P * (d + d * (d + 1) // 2) + 2 * (K - 1))


def learning_record(skill: str, name: str, root: str | os.PathLike | None = None,
                    repeats: int = 2) -> dict:
    """Learning times and the fit of variant ``name`` for ``skill`` (``repeats`` fresh fits;
    the times are those of the fastest, so a first call's compilation or a busy core counts
    less).

    Columns: ``skill, method, group, value, n_components, n_demos, n_samples`` (resampled
    steps of all demonstrations), ``learn_attractor_s, learn_stiffness_s, learn_total_s``
    (:class:`lfd.skill.LearnTimes`), ``loglik`` (the penalised log-likelihood that EM
    maximises, :attr:`lfd.tphsmm.TPHSMM.log_likelihood_history` at convergence; it sums the
    frames' log densities), ``loglik_per_sample``, ``n_params`` (:func:`_n_params`), ``bic``
    (``-2 loglik + n_params ln n_samples``), ``em_iter``, ``converged``, ``unvisited`` (components
    that are no demonstration's most likely state), ``K_trans_max`` and ``K_rot_max`` (the
    largest stiffness eigenvalue of the translational / rotational blocks over components,
    N/m and Nm/rad). The log-likelihoods are of the data the final TP-HSMM saw: the attractors
    (computed with the learned compliance for the default), on R^3 x S^3, or on R^7 for
    ``ours-euclid``; compare them only between variants that fit the same data.
    """
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    ab = ablation(name)
    best = None
    for _ in range(int(repeats)):
        fit = fit_ablation(skill, name, root)
        if best is None or fit.learn_times.total < best.learn_times.total:
            best = fit
    model = best.model
    n = int(np.sum(best.demo_lengths))
    ll = float(model.log_likelihood_history[-1])
    k = _n_params(model)
    K = np.asarray(best.K)
    eig_t = np.linalg.eigvalsh(K[:, :3, :3]).max(axis=1)
    eig_r = np.linalg.eigvalsh(K[:, 3:, 3:]).max(axis=1)
    return {
        "skill": skill, "method": name, "group": ab.group, "value": ab.value,
        "n_components": int(best.n_components), "n_demos": len(best.demo_lengths),
        "n_samples": n, "learn_attractor_s": round(float(best.learn_times.attractor), 4),
        "learn_stiffness_s": round(float(best.learn_times.stiffness), 4),
        "learn_total_s": round(float(best.learn_times.total), 4),
        "loglik": ll, "loglik_per_sample": ll / n, "n_params": k,
        "bic": -2.0 * ll + k * math.log(n), "em_iter": int(model.n_iter),
        "converged": bool(model.converged), "unvisited": int((~model.visited).sum()),
        "K_trans_max": float(eig_t.max()), "K_rot_max": float(eig_r.max()),
    }


def _learning_job(spec: dict) -> dict:
    return learning_record(spec["skill"], spec["method"], repeats=spec["repeats"])


def _trial_job(spec: dict) -> dict:
    """One trial of the sweep (registers the variant in this worker first)."""
    if spec["method"] != REFERENCE:
        register_ablation(spec["method"])
    return sweep_trial(spec)


# ---------------------------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------------------------
def sweep_cells(skills: Sequence[str] = SWEEP_SKILLS, curve_skills: Sequence[str] = CURVE_SKILLS,
                n_grid: Sequence[int] = N_GRID, m_grid: Sequence[int] = M_GRID,
                variants: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """The (skill, method) cells of the sweep: ``ours`` and the ``variants`` (default: every
    fixed ablation of :data:`ABLATIONS`) on ``skills``; ``ours-N<n>`` and ``ours-M<m>`` on
    ``curve_skills``, leaving out Table I's own N and M (that cell is ``ours``). Ordered by
    skill, then method."""

    variants = [n for n in ABLATIONS if n != REFERENCE] if variants is None else list(variants)
    for v in variants:
        if ablation(v).group in ("N", "M", "reference"):
            raise ValueError(f"{v!r} is not a fixed variant (use n_grid / m_grid)")
    for s in (*skills, *curve_skills):
        if s not in TABLE_I:
            raise ValueError(f"unknown skill {s!r}; known: {', '.join(TABLE_I)}")
    for label, grid in (("n_grid", n_grid), ("m_grid", m_grid)):
        for v in grid:
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{label}: values must be positive integers, got {v!r}")
    cells = []
    for s in dict.fromkeys((*skills, *curve_skills)):
        methods = [REFERENCE, *variants] if s in skills else [REFERENCE]
        if s in curve_skills:
            methods += [f"ours-N{n}" for n in sorted(set(n_grid)) if n != TABLE_I[s][1]]
            methods += [f"ours-M{m}" for m in sorted(set(m_grid)) if m != TABLE_I_M[s]]
        cells += [(s, m) for m in methods]
    return cells


def _defaults() -> dict:
    """The ForcefulSkill defaults the variants are relative to (plain values)."""

    out = {}
    for n, p in inspect.signature(ForcefulSkill.__init__).parameters.items():
        if p.default is inspect.Parameter.empty or n in ("self", "skill"):
            continue
        v = p.default
        out[n] = v if isinstance(v, (bool, int, float, str, type(None))) else repr(v)
    return out


def _command(name, trials, seed, skills, curve_skills, n_grid, m_grid, variants, results_dir,
             learn_repeats, seed_drawn=None) -> str:
    args = ["lfd", "sweep", "ablations", "--name", name, "--trials", str(trials),
            *seed_args(seed, seed_drawn), "--skills", ",".join(skills),
            "--curve-skills", ",".join(curve_skills),
            "--n-grid", ",".join(map(str, n_grid)), "--m-grid", ",".join(map(str, m_grid)),
            "--variants", ",".join(variants), "--learn-repeats", str(learn_repeats)]
    if Path(results_dir) != DEFAULT_DIR:
        args += ["--dir", str(results_dir)]
    return shlex.join(args)


def run_ablations(trials: int = 20, seed: int = 0, *, name: str = "ablations",
                  skills: Sequence[str] = SWEEP_SKILLS,
                  curve_skills: Sequence[str] = CURVE_SKILLS,
                  n_grid: Sequence[int] = N_GRID, m_grid: Sequence[int] = M_GRID,
                  variants: Sequence[str] | None = None, n_jobs: int = 1, scheduler=None,
                  results_dir: str | Path | None = None, learn_repeats: int = 2,
                  progress: bool = True, on_error: str = "keep", journal: bool = False,
                  resume: bool = False, seed_drawn: str | None = None
                  ) -> tuple[list[dict], list[dict], list[dict]]:
    """Run the ablation sweep and write its three files (module docstring).

    ``trials`` seeded trials per cell of :func:`sweep_cells` (trial ``i`` uses
    ``trial_seed(seed, i)``), on the backend of :func:`lfd.eval.parallel.map_trials` (``n_jobs``,
    ``scheduler``), through the sweep runner :func:`lfd.eval.sweeps.run_cells`. A trial that
    raises is a row with reason ``error`` (as in :func:`lfd.eval.sweeps.run_sweep`); with
    ``on_error="raise"`` :class:`lfd.eval.parallel.TrialsFailed` is raised after the files are
    written. ``journal``, ``resume``: as for :func:`lfd.eval.sweeps.run_cells` (the trials; the
    learning jobs, minutes in all, run again on resume). ``seed_drawn``: as for
    :func:`lfd.eval.sweeps.run_cells` (checked before any work). Returns ``(summary rows, trial
    rows, learning rows)``.
    """
    import lfd.eval.ablations as this  # deferred: picklable by reference even when run as __main__
    from lfd.eval.trials import trial_seed  # deferred: trials imports this module (registry)

    if on_error not in ("raise", "keep"):
        raise ValueError(f"on_error must be 'raise' or 'keep', not {on_error!r}")
    if int(trials) != trials or trials < 1:
        raise ValueError(f"trials must be a positive integer, got {trials!r}")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ValueError(f"name must be a plain file stem, got {name!r}")
    check_seed_drawn(seed, seed_drawn)  # before minutes of learning
    variants = [n for n in ABLATIONS if n != REFERENCE] if variants is None else list(variants)
    skills, curve_skills = list(skills), list(curve_skills)
    n_grid, m_grid = sorted(set(map(int, n_grid))), sorted(set(map(int, m_grid)))
    cells = sweep_cells(skills, curve_skills, n_grid, m_grid, variants)
    results_dir = DEFAULT_DIR if results_dir is None else Path(results_dir)

    # extra demonstrations first, in this process (the workers then only read them)
    extra = {}
    for s, m in cells:
        ab = ablation(m)
        if ab.n_demos is not None and ab.n_demos > TABLE_I_M[s]:
            ablation_demos(s, ab.n_demos)
            extra[s] = extra_demo_record(s)

    t0 = time.perf_counter()
    learn = map_trials(this._learning_job, [{"skill": s, "method": m, "repeats": learn_repeats}
                                            for s, m in cells],
                       n_jobs=n_jobs, scheduler=scheduler, progress=progress,
                       desc=f"{name}: learning", on_error="return")
    learn_wall = time.perf_counter() - t0
    learning = [r if not isinstance(r, TrialError) else
                {**{k: r.spec[k] for k in ("skill", "method")}, "group": ablation(
                    r.spec["method"]).group, "error": f"{r.exc_type}: {r.message}"}
                for r in learn]
    learning_columns = list(dict.fromkeys(k for r in learning for k in r))
    if "error" not in learning_columns:
        learning_columns.append("error")
    learning = [{**r, "error": r.get("error", "")} for r in learning]

    specs = [{"skill": s, "method": m, "trial": i, "seed": trial_seed(seed, i)}
             for s in dict.fromkeys(s for s, _ in cells) for i in range(int(trials))
             for s2, m in cells if s2 == s]
    methods = list(dict.fromkeys(m for _, m in cells))

    def timings(rows: list[dict]) -> dict:
        walls = [r["wall_s"] for r in rows if not math.isnan(r["wall_s"])]
        mean = round(float(np.mean(walls)), 3) if walls else math.nan
        return {"learn_wall_s": round(learn_wall, 3),
                "wall_s_per_trial": mean if rows else None}

    res = run_cells(
        name, this._trial_job, specs, columns=TRIAL_COLUMNS, cells=cells,
        params={"seed": int(seed), "skills": skills, "curve_skills": curve_skills,
                "methods": methods, "cells": [list(c) for c in cells], "trials": int(trials),
                "n_grid": n_grid, "m_grid": m_grid, "learn_repeats": int(learn_repeats),
                "ablations": {m: ablation(m).as_dict() for m in methods},
                "defaults": _defaults(), "extra_demos": extra,
                "learning_file": f"{name}_learning.csv"},
        command=_command(name, trials, seed, skills, curve_skills, n_grid, m_grid, variants,
                         results_dir, learn_repeats, seed_drawn),
        results_dir=results_dir, n_jobs=n_jobs, scheduler=scheduler, progress=progress,
        on_error=on_error, timings=timings,
        counts={"learning_errors": sum(r["error"] != "" for r in learning)},
        extra_files={f"{name}_learning.csv": (learning, learning_columns)},
        journal=journal, resume=resume, seed_drawn=seed_drawn)
    return res.summary, res.rows, learning


def _number(text: str):
    """A numeric cell of the learning file: an int, a float, or NaN where empty."""
    try:
        return int(text)
    except ValueError:
        return parse_float(text)


#: Text columns of the learning file (every other is a number, ``converged`` a boolean).
LEARNING_TEXT = ("skill", "method", "group", "error")


def load_ablations(name: str = "ablations", results_dir: str | os.PathLike | None = None
                   ) -> tuple[list[dict], list[dict], dict]:
    """Read a sweep of :func:`run_ablations`: ``(trial rows, learning rows, record)`` (the
    trial rows as :func:`lfd.eval.sweeps.load_sweep` reads them; in the learning rows numbers
    as int or float, NaN where a fit raised or a variant has no N/M value).

    ``results_dir`` defaults to ``data/results`` of the working directory if it exists, else
    of the repository holding ``lfd``. A missing sweep is a :class:`FileNotFoundError` that
    says how to run it.
    """
    if results_dir is None:
        results_dir = (DEFAULT_DIR if DEFAULT_DIR.is_dir()
                       else Path(__file__).resolve().parents[2] / DEFAULT_DIR)
    d = Path(results_dir)
    missing = [p for p in (d / f"{name}.csv", d / f"{name}.json", d / f"{name}_learning.csv")
               if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"ablation sweep {name!r} not found in {d.resolve()} (missing "
            f"{', '.join(p.name for p in missing)}); run it from the repository root with "
            f"`lfd sweep ablations --name {name} --trials 20 --seed S --seed-drawn YYYY-MM-DD "
            f"--jobs 2` (or `--seed 0 --tuning`)")
    trial_rows, meta = load_sweep(name, d)
    columns, learning = read_csv_rows(d / f"{name}_learning.csv")
    types = {c: (parse_bool if c == "converged" else _number) for c in columns
             if c not in LEARNING_TEXT}
    learning = [{c: (types[c](v) if c in types else v) for c, v in r.items()} for r in learning]
    return trial_rows, learning, meta


# ---------------------------------------------------------------------------------------------
# Reading a sweep
# ---------------------------------------------------------------------------------------------
def annotate(summary: Sequence[Mapping]) -> list[dict]:
    """Summary rows with each method's ``group`` and ``value`` (N or M, None for the fixed
    variants) and the skill's Table I ``table1_N`` and ``table1_M``."""
    return [{**r, "group": ablation(r["method"]).group, "value": ablation(r["method"]).value,
             "table1_N": TABLE_I[r["skill"]][1], "table1_M": TABLE_I_M[r["skill"]]}
            for r in summary]


def variant_summary(trial_rows: Sequence[Mapping]) -> list[dict]:
    """Successes per (skill, method) with Wilson 95 % intervals (:func:`lfd.eval.sweeps.summarize`)
    and each method's ``group`` and ``value`` (:func:`annotate`)."""
    return annotate(summarize(trial_rows))


def _check_group(group: str) -> None:
    if group not in ("N", "M"):
        raise ValueError(f"group must be 'N' or 'M', got {group!r}")


def curve_summary(trial_rows: Sequence[Mapping], group: str) -> list[dict]:
    """The N (``group="N"``) or M (``"M"``) curve: one row per (skill, value) with the
    success rate and Wilson interval; the value of Table I is the ``ours`` row."""
    _check_group(group)
    s = variant_summary(trial_rows)
    curve = [r for r in s if r["group"] == group]
    curve_skills = {r["skill"] for r in curve}
    ref = [{**r, "value": r[f"table1_{group}"]} for r in s
           if r["method"] == REFERENCE and r["skill"] in curve_skills]
    out = [{**r, "value": int(r["value"])} for r in curve + ref]
    return sorted(out, key=lambda r: (r["skill"], r["value"]))


def learning_curve(learning: Sequence[Mapping], group: str,
                   skills: Sequence[str] | None = None) -> list[dict]:
    """The learning records of the N (``group="N"``) or M (``"M"``) curve: rows of the
    learning file (:func:`load_ablations`) of that group plus ``ours`` (at Table I's value),
    with ``value``, for the skills of the curve (or ``skills``), sorted by value."""
    _check_group(group)
    lrn = [r for r in learning if not (r.get("error") or "")]
    if skills is None:
        skills = list(dict.fromkeys(r["skill"] for r in lrn if r["group"] == group))
    table = {s: (TABLE_I[s][1] if group == "N" else TABLE_I_M[s]) for s in skills}
    out = [{**r, "value": int(table[r["skill"]] if r["method"] == REFERENCE
                              else ablation(r["method"]).value)}
           for r in lrn if r["skill"] in table
           and (r["method"] == REFERENCE or ablation(r["method"]).group == group)]
    return sorted(out, key=lambda r: (r["skill"], r["value"]))


def compare_to_reference(trial_rows: Sequence[Mapping]) -> list[dict]:
    """Each variant against ``ours`` on the same scenes: per skill, successes of both, the
    difference of the rates and the two-sided p-value of Fisher's exact test (the trials are
    independent scenes; the same seeds for both methods)."""
    s = variant_summary(trial_rows)
    rows = []
    for skill in dict.fromkeys(r["skill"] for r in s):
        g = [r for r in s if r["skill"] == skill]
        ref = [r for r in g if r["method"] == REFERENCE]
        if not ref:
            continue
        k0, n0 = int(ref[0]["successes"]), int(ref[0]["trials"])
        for r in g:
            if r["method"] == REFERENCE or r["successes"] is None or r["trials"] == 0 \
                    or n0 == 0:
                continue
            k1, n1 = int(r["successes"]), int(r["trials"])
            p = fisher_exact([[k0, n0 - k0], [k1, n1 - k1]])[1]
            rows.append({"skill": skill, "method": r["method"], "group": r["group"],
                         "ours": f"{k0}/{n0}", "variant": f"{k1}/{n1}",
                         "delta_rate": k1 / n1 - k0 / n0, "fisher_p": float(p)})
    return rows


def choose_objective(trial_rows: Sequence[Mapping], alpha: float = 0.05) -> dict:
    """The stiffness objective that the ablation supports (the default is chosen by it).

    Pools ``ours`` (``"wls"`` unless the defaults changed) and ``ours-paperobj`` (``"paper"``)
    over the skills where both ran. If Fisher's exact test on the pooled counts rejects equal
    success at ``alpha``, the objective with more successes is chosen; otherwise
    ``"wls"``, the well-posed one (a unique minimiser once the inputs excite the block,
    :mod:`lfd.stiffness`). Returns the counts, the p-value, the choice and the reason.
    """
    default = inspect.signature(ForcefulSkill.__init__).parameters["objective"].default
    s = variant_summary(trial_rows)
    a = {r["skill"]: r for r in s if r["method"] == REFERENCE}
    b = {r["skill"]: r for r in s if r["method"] == "ours-paperobj"}
    both = [k for k in a if k in b]
    if not both:
        raise ValueError("the sweep has no skill with both 'ours' and 'ours-paperobj'")
    ka, na = sum(int(a[k]["successes"]) for k in both), sum(int(a[k]["trials"]) for k in both)
    kb, nb = sum(int(b[k]["successes"]) for k in both), sum(int(b[k]["trials"]) for k in both)
    p = float(fisher_exact([[ka, na - ka], [kb, nb - kb]])[1])
    if p < alpha:
        choice = default if ka / na > kb / nb else "paper" if default != "paper" else "wls"
        reason = f"different success, p = {p:.2g} < {alpha}"
    else:
        choice = "wls"
        reason = (f"no significant difference, p = {p:.2g} >= {alpha}; wls is the well-posed "
                  "objective")
    return {"skills": both, "alpha": float(alpha), "default_objective": default,
            "default_successes": ka,
            "default_trials": na, "paper_successes": kb, "paper_trials": nb, "p": p,
            "choice": choice, "reason": reason}


# ---------------------------------------------------------------------------------------------
