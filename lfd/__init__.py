"""lfd: learning forceful manipulation skills from multi-modal demonstrations.

A replication of Le, Guo, van Duijkeren, Rozo, Krug, Kupcsik, Buerger, "Learning Forceful
Manipulation Skills from Multi-modal Human Demonstrations", IROS 2021.

The names a researcher reaches first are importable from here (``from lfd import TPHSMM``; the
list is ``lfd.__all__``)::

    model = TPHSMM(K, Euclidean(2)).fit(demos, frames)              # eq. 1
    ref = model.reproduce(new_frames, x0, T, final=goal)           # global GMM, eq. 2, LQT
    skill = ForcefulSkill.for_skill("press_pcb").fit(load_demos(path))   # Sec. V

Floors (dependencies point downwards only; see the README's "Layout"):

- ``lfd`` (this package, the core: numpy, scipy, numba, cvxpy): ``manifolds``, ``gaussians``,
  ``frames`` (the math); ``tphsmm``, ``viterbi``, ``lqt`` (Sec. III and trajectory retrieval);
  ``attractor``, ``stiffness`` (Sec. V-A); ``skill``, ``execution`` (the method, Alg. 1);
  ``demo``, ``io``, ``synthetic``; ``reference`` (plain-numpy twins of the compiled kernels)
- ``lfd.sim``: the MuJoCo workcell; ``lfd.eval``: methods, baselines, trials, sweeps;
  ``lfd.paper``: the book's pages and figures; ``lfd.cli``: the ``lfd`` command

The names below are resolved on first use (PEP 562), so that ``import lfd.manifolds`` does not
load the convex solver of :mod:`lfd.stiffness`; none of them needs MuJoCo, Pinocchio,
matplotlib or pandas. A function named like its module stays in the module (``lfd.lqt`` is the
module, ``lfd.lqt.lqt`` the Euclidean LQT; ``lfd.attractor.attractor`` eq. 5): a package
attribute cannot be both.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: name -> the core module that defines it
_SURFACE = {
    # the math floor
    "Manifold": "lfd.manifolds",
    "Euclidean": "lfd.manifolds",
    "Sphere3": "lfd.manifolds",
    "Product": "lfd.manifolds",
    "R3S3": "lfd.manifolds",
    "Frame": "lfd.frames",
    "global_gmm": "lfd.frames",
    "logpdf": "lfd.gaussians",
    "product_of_gaussians": "lfd.gaussians",
    # Sec. III: TP-HSMM (eq. 1), modified Viterbi (eq. 2), LQT
    "TPHSMM": "lfd.tphsmm",
    "Reproduction": "lfd.tphsmm",
    "hsmm_viterbi": "lfd.viterbi",
    "segments": "lfd.viterbi",
    "lqt_gains": "lfd.lqt",
    "lqt_pose": "lfd.lqt",
    "default_r": "lfd.lqt",
    # Sec. V: stiffness (eqs. 6-7), the skill and its execution (Alg. 1)
    "optimize_stiffness": "lfd.stiffness",
    "ForcefulSkill": "lfd.skill",
    "SkillExecutor": "lfd.execution",
    "ExecutionConfig": "lfd.execution",
    "execute_skill": "lfd.execution",
    # data
    "Demo": "lfd.demo",
    "load_demos": "lfd.demo",
}

__all__ = [
    "__version__", "reference", "Manifold", "Euclidean", "Sphere3", "Product", "R3S3", "Frame",
    "global_gmm", "logpdf", "product_of_gaussians", "TPHSMM", "Reproduction", "hsmm_viterbi",
    "segments", "lqt_gains", "lqt_pose", "default_r", "optimize_stiffness",
    "ForcefulSkill", "SkillExecutor", "ExecutionConfig", "execute_skill", "Demo", "load_demos",
]  # the keys of _SURFACE, the module `reference` and the version


if TYPE_CHECKING:  # for type checkers and IDEs; at run time, __getattr__ below
    from lfd import reference
    from lfd.demo import Demo, load_demos
    from lfd.execution import ExecutionConfig, SkillExecutor, execute_skill
    from lfd.frames import Frame, global_gmm
    from lfd.gaussians import logpdf, product_of_gaussians
    from lfd.lqt import default_r, lqt_gains, lqt_pose
    from lfd.manifolds import R3S3, Euclidean, Manifold, Product, Sphere3
    from lfd.skill import ForcefulSkill
    from lfd.stiffness import optimize_stiffness
    from lfd.tphsmm import TPHSMM, Reproduction
    from lfd.viterbi import hsmm_viterbi, segments


def __getattr__(name: str) -> Any:
    """``lfd.<name>`` for the names of :data:`__all__`, imported from their module on first use."""
    if name == "reference":
        return importlib.import_module("lfd.reference")
    module = _SURFACE.get(name)
    if module is None:
        raise AttributeError(f"module 'lfd' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
