"""The registry of evaluation methods, and the paper's method (``ours``) and the pose-based
baseline (``pose``) as evaluation methods.

The registry
------------
A *method* is a callable ``method(task, seed) -> dict | None`` registered in :data:`METHODS`
under a name with :func:`register`: it drives ``task.world`` through the skill for ``task.T``
seconds; the evaluator (:func:`lfd.eval.trials.run_trial`) then settles and checks. There is one
way to register: each module that defines methods calls :func:`register` at import (this module:
``ours``, ``paper``, ``pose``, ``pose-stiff``; :mod:`lfd.eval.baselines`: ``replay``,
``manual``; :mod:`lfd.eval.ablations`: the variants on its default grids; :mod:`lfd.eval.trials`:
``oracle``, ``pose-oracle``), and
:mod:`lfd.eval.trials` imports all of them at its top, so the registry is complete wherever
trials run. A method with an ``applies_to`` attribute (a set of skills) is not run on other
skills (:func:`applies`). :func:`get_method` looks a name up with an error that lists the
registered ones.

The methods of this module
--------------------------
``ours``
    lfd's variant of the paper's method: :class:`lfd.skill.ForcefulSkill` (attractor TP-HSMM +
    optimised stiffness, paper Sec. V-A, Table I's frames and N) learned from
    ``<demo root>/<skill>`` with lfd's defaults, executed with online adaptation
    (:mod:`lfd.execution`, Alg. 1, default :class:`~lfd.execution.ExecutionConfig`, whose
    wrench-balance integral removes the tracking error of a robot that is not its controller's
    model). Where it departs from the paper's text is :data:`DEVIATIONS` (with the reason and the
    ablation that measures each).
``paper``
    The method as the paper writes it: the single learning pass (eq. 6 with the attractor
    model's means, ``stiffness_mean="model"``, ``attractor_iterations=0``), eq. 7 literally
    (``objective="paper"``), no MAP stiffness prior, no covariance shrinkage, and eq. 8 as
    printed (no force blend across component switches, the reference's velocity and
    acceleration fed forward everywhere): :data:`VARIANTS` and :data:`CONFIGS` under
    ``"paper"``. What it still shares with ``ours`` (where the paper's text is silent, or
    literally unworkable in this loop) is :data:`SHARED_DEVIATIONS`.
``pose``
    The pose-based baseline (Rozo et al. 2020; paper Sec. VI-C): the same TP-HSMM on the
    demonstrated poses, same frames and N, executed by the same online Viterbi + LQT at the
    paper's initial gains (400 N/m, 40 Nm/rad, :data:`lfd.skill.POSE_BASELINE_STIFFNESS`), with
    the pose itself as the observation and without the wrench-balance integral (which reads the
    force sensor that the pose-based method does not use).
``pose-stiff``
    A sensitivity run, not a row of the paper: ``pose`` executed at ours' free-space stiffness,
    the centre of the MAP prior that ours' stiffness takes where the data do not excite it
    (:data:`lfd.skill.DEFAULT_PRIOR`: 1000 N/m, 40 Nm/rad; :data:`EXECUTION_STIFFNESS`), so
    that a reader sees whether stiffness alone would make the pose-based skill succeed.

``ours-nowrench``, ``ours-track``, ``ours-wrenchstatic``
    The candidates for removing the robot model's tracking error (:data:`COMPENSATION_CANDIDATES`):
    ``ours`` without the wrench-balance integral, with an integral of the free-motion position
    error instead, and with the wrench integral only while the tool is nearly at rest.

Every method (these, :mod:`lfd.eval.baselines`' ``replay`` and ``manual``, the oracle) is
executed by the same impedance controller with the same damping rule and limits
(:mod:`lfd.sim.impedance`: modal critical damping w.r.t. the controller model's task inertia);
the methods differ only in what they command (poses, twists, stiffness, gripper).

A trial (:func:`lfd.eval.trials.run_trial`) builds a new scene ``make(skill, seed)`` (new part
poses, friction, breakaways, sensor noise and start pose per seed); the method drives it for
``task.T`` seconds, then the evaluator settles and calls ``task.check()``. The learned skills are
cached per process (learning is timed on the Table I page), keyed by skill, variant and demo
directory.

The demonstrations come from :func:`lfd.paths.demo_root` ``/<skill>`` (``$LFD_DEMO_ROOT``, or
``data/demos``).
"""

from __future__ import annotations

import copy
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd.demo import load_demos
from lfd.execution import ExecutionConfig, ExecutionTrace, SkillExecutor
from lfd.manifolds import tangent_diagonal
from lfd.paths import demo_root
from lfd.skill import DEFAULT_PRIOR, ForcefulSkill

__all__ = ["MethodFn", "METHODS", "register", "get_method", "applies", "VARIANTS", "CONFIGS",
           "EXECUTION_STIFFNESS", "Deviation", "DEVIATIONS", "SHARED_DEVIATIONS",
           "EVALUATION_METHODS", "demo_root", "learned_skill", "method_config",
           "run_skill_method", "clear_cache", "evaluation_method"]

MethodFn = Callable[[object, int], "dict | None"]
#: The registry of evaluation methods: name -> callable(task, seed) -> dict | None.
METHODS: dict[str, MethodFn] = {}


def register(name: str, fn: MethodFn | None = None):
    """Register ``fn`` as evaluation method ``name`` in :data:`METHODS` (usable as a decorator,
    ``@register("name")``); a later registration under the same name replaces the earlier."""
    def deco(f):
        METHODS[name] = f
        return f
    return deco(fn) if fn is not None else deco


def get_method(name: str) -> MethodFn:
    """The registered method ``name``; ``ValueError`` naming the registered ones if unknown."""
    fn = METHODS.get(name)
    if fn is None:
        raise ValueError(f"unknown method {name!r}; registered: {', '.join(sorted(METHODS))}")
    return fn


def applies(method: str, skill: str) -> bool:
    """Whether registered ``method`` applies to ``skill`` (its ``applies_to`` set, if any)."""
    skills = getattr(get_method(method), "applies_to", None)
    return skills is None or skill in skills

#: Method name -> ForcefulSkill options (``pose-stiff`` learns the ``pose`` model).
VARIANTS: dict[str, dict] = {
    "ours": {},
    "paper": {"stiffness_mean": "model", "attractor_iterations": 0, "objective": "paper",
              "stiffness_prior": None, "shrinkage": 0.0, "rotation_input": "eq5",
              "residual_cap": None},
    "pose": {"use_force": False},
    "pose-stiff": {"use_force": False},
}

#: Method name -> :class:`~lfd.execution.ExecutionConfig` options (others: the defaults).
CONFIGS: dict[str, dict] = {
    "paper": {"force_blend": False, "feedforward": "always", "wrench_integral": 0.0},
    "pose": {"wrench_integral": 0.0},
    "pose-stiff": {"wrench_integral": 0.0},
}

#: Method name -> execution stiffness (6x6) replacing the learned one in every component:
#: ``pose-stiff`` runs ``pose`` at the centre of ours' MAP stiffness prior (free directions).
EXECUTION_STIFFNESS: dict[str, np.ndarray] = {
    "pose-stiff": np.diag(tangent_diagonal(DEFAULT_PRIOR.K_trans, DEFAULT_PRIOR.K_rot)),
}
for _K in EXECUTION_STIFFNESS.values():
    _K.setflags(write=False)


@dataclass(frozen=True)
class Deviation:
    """One place where lfd departs from the paper's text: the ``option`` (where it is set),
    what the ``paper`` says, what lfd does (``ours``), the ``reason``, and ``ablation``: the
    evaluation method of :mod:`lfd.eval.ablations` that measures it (None: none exists yet; the
    book's Implementation notes may still show a one-off comparison)."""

    option: str
    paper: str
    ours: str
    reason: str
    ablation: str | None


#: How ``ours`` differs from ``paper`` (one entry per deviation; the book's Table II page).
DEVIATIONS: tuple[Deviation, ...] = (
    Deviation("ForcefulSkill(stiffness_mean, attractor_iterations)",
              "eq. 6 with the attractor model's means mu_k (attractors of eq. 5 at K_p = 400), "
              "one pass",
              "\"consistent\": the mean the candidate stiffness produces, attractors recomputed "
              "with the learned compliance and the model refitted twice",
              "with mu_k from K_p the residual gives back K_k = K_p wherever the force is nearly "
              "constant in a component, and an unexcited direction going to a bound scales the "
              "demonstrated force by K_k / K_p on those attractors",
              "ours-singlepass"),
    Deviation("ForcefulSkill(objective)",
              "eq. 7: min ||sum_m eps_m|| s.t. K_k >= 0",
              "\"wls\": weighted least squares of the residuals of eq. 6",
              "eq. 7 is one 6-vector equation for the 12 unknowns of the two 3x3 compliance "
              "blocks (ill-posed: many stiffnesses cancel the summed residual)",
              "ours-paperobj"),
    Deviation("ForcefulSkill(stiffness_prior)",
              "none",
              "MAP prior towards 1000 N/m and 40 Nm/rad (var 3 N^2, Nm^2)",
              "directions the demonstrations do not excite go to a bound (mostly the upper) "
              "instead of a moderate stiffness",
              "ours-noprior"),
    Deviation("ForcefulSkill(shrinkage)",
              "the product of the frames' local Gaussians as estimated",
              "local covariances shrunk (0.8) towards a block-isotropic target first",
              "with M = 2-4 demonstrations a component's scatter spans at most M - 1 "
              "directions, so in the others an irrelevant frame looks as certain as the "
              "relevant one and pulls the product",
              None),
    Deviation("ForcefulSkill(rotation_input)",
              "eq. 5's input u = K_d x' + x'' - f (unit inertia, damping 40) in eq. 6 everywhere",
              "\"arm\": in contact, the rotational input is the arm's own, Lambda alpha + "
              "D(K, Lambda) omega - tau (nominal wrist inertia, the controller's modal critical "
              "damping at the learned stiffness); translation and free motion keep eq. 5's",
              "about the wrist eq. 5's unit-inertia motion terms are tens of times the contact "
              "torques (hundredths of a Nm when slide_peg's chamfers turn the peg), so eq. 6 "
              "regressed the wrist's motion instead of its compliance",
              "ours-eq5rot"),
    Deviation("ForcefulSkill(residual_cap)",
              "K_k from eq. 6's regression alone",
              "rotational stiffness of a contact component capped at (sd(tau_v) + 0.005 Nm) / "
              "s_v along each direction v where eq. 6's residuals spread by s_v > 1 deg",
              "where the torque is at the sensor's noise the regression's slope is attenuated "
              "(errors in the variables) and the 40 Nm/rad bound wins: the skill held the peg "
              "at the demonstrations' mean angle, which the unseen teeth of a new scene do not "
              "share (slide_peg 0-1/10 in tuning)",
              "ours-nocap"),
    Deviation("ExecutionConfig(force_blend)",
              "eq. 8 with the stiffness K_{s*_t} of the active component (it jumps at switches)",
              "the two components' spring forces blended across a switch",
              "the MAP prior's stiff press onsets are followed by soft holds whose attractor "
              "lies deep below the surface: a jumping or compliance-blended K makes the force "
              "jump there",
              None),
    Deviation("ExecutionConfig(feedforward)",
              "eq. 8 feeds y*' and y*'' forward everywhere (\"always\")",
              "\"free-motion\": only in components the demonstrations moved freely (gain "
              "ramped in log(motion/wrench) from 0 at ratio 1 to 1 at ratio 4)",
              "in contact the attractor sweeps into the surface at f'/K while the tool cannot "
              "move: feeding its velocity forward adds D y*' of force; the ramp keeps a "
              "component at the threshold (press_pcb's descent onto the board) from flipping "
              "with sub-millimetre registration error of the demonstrations' frames",
              None),
    Deviation("ExecutionConfig(wrench_integral)",
              "\"a manual shift in the object frame\" for two skills, to compensate the "
              "impedance controller's tracking error from the robot's model mismatch",
              "the residual of eq. 8's balance with the wrist sensor's wrench is integrated "
              "(40 /s) into a wrench added to the spring, in free motion and in contact, for "
              "every skill",
              "friction, stiction and inertial errors of a real arm add a wrench the sensor does "
              "not see; nothing per skill is typed by hand, and the sensor tells the contact's "
              "force apart from the model's error (a position integral cannot, ours-track)",
              "ours-nowrench"),
)

#: Where both ``ours`` and ``paper`` depart from the paper's text (lfd's loop, not a choice
#: between the two rows): the common controller, and what the text leaves open or what does
#: not work literally at lfd's 100 Hz re-planning.
SHARED_DEVIATIONS: tuple[Deviation, ...] = (
    Deviation("lfd.sim.impedance (every method)",
              "damping K^nu = 40 for K = 400, eq. 5's choice (critical for a unit mass)",
              "modal critical damping w.r.t. the controller model's task inertia Lambda(q)",
              "the arm's task inertia is 6-12 kg: D = 40 under-damps it (a replayed motion "
              "succeeds by impact); one rule for every method, so rows differ by what they "
              "command",
              None),
    Deviation("ExecutionConfig(observation)",
              "eq. 5 with the stiffness and damping used by the controller",
              "\"controller\": eq. 8's closed loop solved for the attractor (also the arm's "
              "inertia and the fed-forward twist)",
              "eq. 5's unit mass and world-frame damping make the attractor lead y* by "
              "K_d K^-1 x' in every motion, which advances the Viterbi's plan",
              None),
    Deviation("ExecutionConfig(transition_start)",
              "the adapted trajectory starts at the robot's pose x_t, d_y ~ |x_t - y_t|",
              "\"reference\": at the current reference state; d_y from |y*_t - y_t|",
              "at 100 Hz x_t - y_t is the deflection that makes the contact force: each "
              "re-plan would reset the reference to the robot (zero force)",
              None),
    Deviation("ExecutionConfig(transition_gate, transition_persistence, outlier_sigma)",
              "a transition component at each update; Gaussian emissions",
              "a transition only after 10 samples outside the chi-square(6) 99.9 % gate; a "
              "uniform outlier density at 4 standard deviations",
              "a contact impact makes the virtual attractor jump by centimetres for a few "
              "samples, which would skip stages or insert transitions",
              None),
    Deviation("ForcefulSkill(bounds)",
              "K_k >= 0",
              "eigenvalues in [400, 3000] N/m and [40, 300] Nm/rad",
              "the Franka's range; in free space the data hardly constrain K, and a soft K makes "
              "the attractor lead the motion (the arm cuts corners)",
              None),
    Deviation("ForcefulSkill(reg)",
              "not stated (a TP-HSMM's covariances need a regulariser)",
              "(0.1 mm)^2 per translational, 1e-6 rad^2 per rotational direction",
              "the generic 1e-6 in every unit is (1 mm)^2 in position, as large as the scatter "
              "with which the demonstrations place a precise stage (slide_peg's attach, 1 mm "
              "tolerance): every frame looked equally uncertain, and the attach landed half a "
              "new start's offset from the shaft",
              None),
    Deviation("ForcefulSkill gripper channel",
              "not described",
              "a learned opening per component, commanded as move or force-limited grasp",
              "skills that grasp need a gripper command; the demonstrations record only the "
              "opening",
              None),
)

_CACHE: dict[tuple, ForcefulSkill] = {}
_LOCK = threading.Lock()


def learned_skill(skill: str, variant: str = "ours", root: str | os.PathLike | None = None,
                  **options) -> ForcefulSkill:
    """The skill learned from ``root/skill`` for ``variant`` (cached per process)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {', '.join(VARIANTS)}")
    root = demo_root() if root is None else Path(root)
    opts = {**VARIANTS[variant], **options}
    key = (skill, variant, str(root.resolve()), tuple(sorted(opts.items())))
    with _LOCK:
        if key not in _CACHE:
            path = root / skill
            if not path.is_dir():
                raise FileNotFoundError(
                    f"no demonstrations for {skill!r} in {path} (generate them with "
                    f"`lfd demos {skill}` or set LFD_DEMO_ROOT)")
            _CACHE[key] = ForcefulSkill.for_skill(skill, **opts).fit(load_demos(path))
        return _CACHE[key]


def clear_cache() -> None:
    """Forget the learned skills of this process."""
    with _LOCK:
        _CACHE.clear()


def method_config(method: str) -> ExecutionConfig:
    """The :class:`~lfd.execution.ExecutionConfig` of ``method`` (:data:`CONFIGS`, else the
    defaults)."""
    return ExecutionConfig(**CONFIGS.get(method, {}))


def _execution_skill(method: str, skill: ForcefulSkill) -> ForcefulSkill:
    """``skill``, or for a method of :data:`EXECUTION_STIFFNESS` a copy executed at that
    stiffness in every component (the learned model is shared, not modified)."""
    K = EXECUTION_STIFFNESS.get(method)
    if K is None:
        return skill
    out = copy.copy(skill)
    out.K = np.broadcast_to(K, skill.K.shape).copy()
    return out


def run_skill_method(method: str, task, config: ExecutionConfig | None = None, *,
                     progress: bool = False,
                     skill: ForcefulSkill | None = None) -> tuple[dict, ExecutionTrace]:
    """Execute ``method`` (one of :data:`VARIANTS`) on ``task`` for ``task.T`` seconds.

    ``config``: default :func:`method_config` of ``method``. ``skill``: an already learned
    skill to execute under the name ``method`` (e.g. an ablation variant,
    :mod:`lfd.eval.ablations`); default: :func:`learned_skill` of ``method`` (at
    :data:`EXECUTION_STIFFNESS` for the methods there).
    Returns ``(summary, trace)``: the summary holds the re-plan timing statistics, the
    learning times and the number of transitions; the
    :class:`~lfd.execution.ExecutionTrace` the run.
    """
    if skill is None:
        skill = _execution_skill(method, learned_skill(task.name, method))
    if config is None:
        config = method_config(method)
    ex = SkillExecutor(skill, task.world, task.frames, task.T, config,
                       meta={"method": method, "seed": int(task.seed)})
    trace = ex.run(progress=progress)
    stats = trace.replan_stats()
    out = {
        "replan_median_ms": stats.get("median_ms"),
        "replan_p90_ms": stats.get("p90_ms"),
        "replan_max_ms": stats.get("max_ms"),
        "replans": stats.get("n"),
        "transitions": int((trace.replans["d_y"] > 0).sum()),
        "learn_attractor_s": skill.learn_times.attractor,
        "learn_stiffness_s": skill.learn_times.stiffness,
        "learn_total_s": skill.learn_times.total,
    }
    return out, trace


def evaluation_method(name: str, run: Callable, doc: str) -> MethodFn:
    """The evaluation method ``name`` (``method(task, seed) -> dict``) of an executor ``run``
    (``run(name, task) -> (summary dict, trace)``, e.g. :func:`run_skill_method`): its summary,
    the trace dropped."""
    def fn(task, seed: int):
        out, _ = run(name, task)
        return out

    fn.__name__ = f"method_{name.replace('-', '_')}"
    fn.__doc__ = doc
    return fn


def _method(name: str) -> MethodFn:
    return evaluation_method(name, run_skill_method,
                             f"Evaluation method {name!r} (see lfd.eval.methods).")


#: Methods of this module by evaluation name (registered in :data:`METHODS` below).
EVALUATION_METHODS = {name: _method(name) for name in VARIANTS}
for _name, _fn in EVALUATION_METHODS.items():
    register(_name, _fn)


#: Gain [1/s] of ``ours-track``'s integral action (:attr:`ExecutionConfig.tracking_integral`).
TRACKING_INTEGRAL_GAIN = 5.0
#: Speed [m/s] below which ``ours-wrenchstatic`` integrates (:attr:`ExecutionConfig.
#: wrench_integral_speed`).
WRENCH_STATIC_SPEED = 0.01

#: The execution candidates of the robot-model compensation (issue 13) by evaluation name: the
#: :class:`~lfd.execution.ExecutionConfig` fields each sets on top of ``ours``' (the default,
#: ``wrench_integral``, is measured against them on the robot-model page).
COMPENSATION_CANDIDATES: dict[str, dict] = {
    "ours-nowrench": {"wrench_integral": 0.0},
    "ours-track": {"wrench_integral": 0.0, "tracking_integral": TRACKING_INTEGRAL_GAIN},
    "ours-wrenchstatic": {"wrench_integral_speed": WRENCH_STATIC_SPEED},
}


def _candidate(name: str) -> MethodFn:
    def run(method, task):
        cfg = ExecutionConfig(**{**CONFIGS.get("ours", {}), **COMPENSATION_CANDIDATES[name]})
        return run_skill_method("ours", task, cfg)

    return evaluation_method(name, run, f"Evaluation method {name!r}: ours with "
                             f"{COMPENSATION_CANDIDATES[name]} (lfd.eval.methods).")


for _name in COMPENSATION_CANDIDATES:
    register(_name, _candidate(_name))
