"""The registry of evaluation methods, and the paper's method (``ours``) and the pose-based
baseline (``pose``) as evaluation methods.

The registry
------------
A *method* is a callable ``method(task, seed) -> dict | None`` registered in :data:`METHODS`
under a name with :func:`register`: it drives ``task.world`` through the skill for ``task.T``
seconds; the evaluator (:func:`lfd.eval.trials.run_trial`) then settles and checks. There is one
way to register: each module that defines methods calls :func:`register` at import (this module:
``ours``, ``pose``; :mod:`lfd.eval.baselines`: ``replay``, ``manual``; :mod:`lfd.eval.ablations`:
the variants on its default grids; :mod:`lfd.eval.trials`: ``oracle``, ``pose-oracle``), and
:mod:`lfd.eval.trials` imports all of them at its top, so the registry is complete wherever
trials run. A method with an ``applies_to`` attribute (a set of skills) is not run on other
skills (:func:`applies`). :func:`get_method` looks a name up with an error that lists the
registered ones.

The methods of this module
--------------------------
``ours``
    :class:`lfd.skill.ForcefulSkill` (attractor TP-HSMM + optimised stiffness, paper Sec. V-A,
    Table I's frames and N) learned from ``<demo root>/<skill>``, executed with online adaptation
    (:mod:`lfd.execution`, Alg. 1, default :class:`~lfd.execution.ExecutionConfig`).
``pose``
    The pose-based baseline (Rozo et al. 2020; paper Sec. VI-C): the same TP-HSMM on the
    demonstrated poses, same frames and N, executed by the same online Viterbi + LQT at the
    robot's default stiffness, with the pose itself as the observation.

A trial (:func:`lfd.eval.trials.run_trial`) builds a new scene ``make(skill, seed)`` (new part
poses, friction, breakaways, sensor noise and start pose per seed); the method drives it for
``task.T`` seconds, then the evaluator settles and calls ``task.check()``. The learned skills are
cached per process (learning is timed on the Table I page), keyed by skill, variant and demo
directory.

The demonstrations come from :func:`lfd.paths.demo_root` ``/<skill>`` (``$LFD_DEMO_ROOT``, or
``data/demos``).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

from lfd.demo import load_demos
from lfd.execution import ExecutionConfig, ExecutionTrace, SkillExecutor
from lfd.paths import demo_root
from lfd.skill import ForcefulSkill

__all__ = ["MethodFn", "METHODS", "register", "get_method", "applies", "VARIANTS",
           "EVALUATION_METHODS", "demo_root", "learned_skill", "run_skill_method", "clear_cache",
           "evaluation_method"]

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

#: Method name -> ForcefulSkill options.
VARIANTS: dict[str, dict] = {
    "ours": {},
    "pose": {"use_force": False},
}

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


def run_skill_method(method: str, task, config: ExecutionConfig | None = None, *,
                     progress: bool = False,
                     skill: ForcefulSkill | None = None) -> tuple[dict, ExecutionTrace]:
    """Execute ``method`` (``ours`` or ``pose``) on ``task`` for ``task.T`` seconds.

    ``skill``: an already learned skill to execute under the name ``method`` (e.g. an
    ablation variant, :mod:`lfd.eval.ablations`); default: :func:`learned_skill` of ``method``.
    Returns ``(summary, trace)``: the summary holds the re-plan timing statistics, the
    learning times and the number of transitions; the
    :class:`~lfd.execution.ExecutionTrace` the run.
    """
    if skill is None:
        skill = learned_skill(task.name, method)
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
