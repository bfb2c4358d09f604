"""The paper's method (``ours``) and the pose-based baseline (``pose``) as evaluation methods.

Listed in :data:`EVALUATION_METHODS`, which :func:`lfd.eval.trials.load_plugins` registers
(this module is one of :data:`lfd.eval.trials.PLUGINS`):

``ours``
    :class:`lfd.skill.ForcefulSkill` (attractor TP-HSMM + optimised stiffness, paper Sec. V-A,
    Table I's frames and N) learned from ``<demo root>/<skill>``, executed with online adaptation
    (:mod:`lfd.execution`, Alg. 1, default :class:`~lfd.execution.ExecutionConfig`).
``pose``
    The pose-based baseline (Rozo et al. 2020; paper Sec. VI-C): the same TP-HSMM on the
    demonstrated poses, same frames and N, executed by the same online Viterbi + LQT at the
    robot's default stiffness (400 N/m, 40 Nm/rad), with the pose itself as the observation.

A trial (:func:`lfd.eval.trials.run_trial`) builds a new scene ``make(skill, seed)`` (new part
poses, friction, breakaways, sensor noise and start pose per seed); the method drives it for
``task.T`` seconds, then the evaluator settles and calls ``task.check()``. The learned skills
are cached per process (learning takes about a second), keyed by skill, variant and demo
directory.

The demonstrations come from :func:`lfd.paths.demo_root` ``/<skill>`` (``$LFD_DEMO_ROOT``, or
``data/demos``).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

from lfd.execution import ExecutionConfig, SkillExecutor, Trace
from lfd.paths import demo_root
from lfd.skill import ForcefulSkill

__all__ = ["VARIANTS", "EVALUATION_METHODS", "demo_root", "learned_skill", "run_skill_method",
           "clear_cache"]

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
    from lfd.demo import load_demos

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
                     skill: ForcefulSkill | None = None) -> tuple[dict, Trace]:
    """Execute ``method`` (``ours`` or ``pose``) on ``task`` for ``task.T`` seconds.

    ``skill``: an already learned skill to execute under the name ``method`` (e.g. an
    ablation variant, :mod:`lfd.eval.ablations`); default: :func:`learned_skill` of ``method``.
    Returns ``(summary, trace)``: the summary holds the re-plan timing statistics, the
    learning times and the number of transitions; the :class:`~lfd.execution.Trace` the run.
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


def _method(name: str):
    def fn(task, seed: int):
        out, _ = run_skill_method(name, task)
        return out

    fn.__name__ = f"method_{name}"
    fn.__doc__ = f"Evaluation method {name!r} (see lfd.eval.methods)."
    return fn



#: Methods of this module by evaluation name (registered by :func:`lfd.eval.trials.load_plugins`).
EVALUATION_METHODS = {name: _method(name) for name in VARIANTS}
