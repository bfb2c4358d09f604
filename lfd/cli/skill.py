"""Command-line functions ``lfd learn`` and ``lfd run`` (wired into :mod:`lfd.cli`).

``lfd learn SKILL [--json] [--n-components N] [--objective wls|paper] [--out PATH]``
    Learns the skill from ``<demo root>/SKILL`` (:func:`lfd.eval.methods.demo_root`) with paper
    Table I's frames and N, prints the learning times (attractor model, stiffness, total; paper
    Table I's last column) and, where the demonstrations carry the simulated teacher's true
    stiffness per stage, the learned vs. true stiffness per stage
    (:func:`lfd.skill.stiffness_report`: components mapped to stages by the majority true stage
    label of their responsibilities; the labels serve this report only). ``--out`` saves the
    skill (``lfd.skill`` archive).

``lfd run SKILL --method M --seed S [--perception L] [--plant P] [--disturb D] [--video F]
[--trace F]``
    One trial of a method on a fresh scene ``make(SKILL, S, perception=LEVEL, plant=P)`` (the
    method is given the frames of LEVEL, default ``calibrated``:
    :data:`lfd.sim.tasks.params.PERCEPTION`, and runs on the robot of plant level P, default
    ``ideal``: :data:`lfd.sim.tasks.params.PLANT`;
    ``--skill-file PATH`` runs a saved skill): prints success and reason (the
    scene's physical check) and, for ``ours``/``pose``, the re-plan timing; ``--trace`` saves
    the execution trace (``lfd.trace`` npz), ``--video`` an MP4/GIF of the close-up camera.
    Methods: any of :data:`lfd.eval.trials.METHODS` (``ours``, ``pose``, ``replay``, ``manual``,
    ``oracle``, ...). Disturbances: the catalogue :data:`lfd.sim.disturbances.DISTURBANCES`
    (paper Fig. 6 and 7), e.g. ``push-x``/``push-y`` (a 20 N push on the tool for 0.5 s starting
    at 30 % of the skill), ``force-z`` (15 N lift for 0.5 s once in contact), ``force-z-down``
    (15 N push down).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lfd.cli import ArgumentParser, CliError, checks
from lfd.demo import load_demos
from lfd.eval.methods import demo_root, learned_skill
from lfd.eval.trials import METHODS
from lfd.execution import ExecutionConfig, SkillExecutor
from lfd.sim.datasets import MANIFEST_NAME, verify_manifest
from lfd.sim.disturbances import DISTURBANCES, make_disturbance
from lfd.sim.render import VideoRecorder
from lfd.sim.tasks import SKILLS, make
from lfd.skill import TABLE_I, ForcefulSkill, stiffness_report

__all__ = ["learn_main", "run_main"]

__all__ = ["learn_main", "run_main"]


# ---------------------------------------------------------------------------------------------
def _learn_parser() -> ArgumentParser:
    p = ArgumentParser(prog="lfd learn", description="Learn a skill (paper Sec. V-A) "
                                "from its demonstrations and report timings and stiffness.")
    p.add_argument("skill")
    p.add_argument("--n-components", type=int, default=None,
                   help="number of components (default: paper Table I)")
    p.add_argument("--objective", choices=("wls", "paper"), default="wls",
                   help="stiffness objective (default wls; 'paper' is eq. 7 literally)")
    p.add_argument("--pose", action="store_true", help="the pose-based baseline (no force)")
    p.add_argument("--demos", default=None, help="demonstration root (default data/demos)")
    p.add_argument("--out", default=None, help="save the learned skill to this file")
    p.add_argument("--no-verify", action="store_true",
                   help="do not check the demonstrations against the dataset's manifest")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    return p


def _verify_against_manifest(root: Path, skill: str) -> None:
    """Refuse to learn from a skill directory that differs from its manifest (when there is
    one): a changed, added or missing file would be learned without a word otherwise."""
    if not (root / MANIFEST_NAME).exists():
        return
    problems = [p for p in verify_manifest(root) if p.startswith(f"{skill}:")
                or p.startswith(str(root / MANIFEST_NAME))]
    if problems:
        more = f" (+{len(problems) - 1} more; `lfd verify {root}` lists them)" \
            if len(problems) > 1 else ""
        raise CliError(f"{root / skill} does not match its manifest: {problems[0]}{more}; "
                       "pass --no-verify to learn anyway")


def _fmt_eig(v) -> str:
    return "[" + " ".join(f"{x:7.1f}" for x in v) + "]"


def learn_main(argv: Sequence[str] | None = None) -> int:
    """``lfd learn``: see the module docstring. Returns the exit status."""

    a = _learn_parser().parse_args(argv)
    if a.skill not in TABLE_I:
        raise CliError(f"unknown skill {a.skill!r}; Table I has {', '.join(TABLE_I)}")
    if a.n_components is not None:
        checks.count(a.n_components, "--n-components", 1, 1000)
    checks.output_file(a.out, "--out")
    root = demo_root() if a.demos is None else Path(a.demos)
    if not a.no_verify:
        _verify_against_manifest(root, a.skill)
    demos = load_demos(root / a.skill, skill=a.skill)
    opts = {"objective": a.objective}
    if a.n_components is not None:
        opts["n_components"] = a.n_components
    if a.pose:
        opts["use_force"] = False
    skill = ForcefulSkill.for_skill(a.skill, **opts).fit(demos)
    lt = skill.learn_times
    report = stiffness_report(skill, demos) if skill.use_force else []
    print(f"{a.skill}: M = {len(demos)} demonstrations, N = {skill.n_components}, frames "
          f"{', '.join(skill.frame_names)}, objective {skill.objective}")
    print(f"learning time: attractor model {lt.attractor:.3f} s, stiffness {lt.stiffness:.3f} s, "
          f"total {lt.total:.3f} s (the first fit of a process; it includes compiling the "
          f"convex program and loading the compiled kernels once: `lfd bench` times warm fits)")
    if report:
        print("stiffness per teacher stage (eigenvalues; translation N/m, rotation Nm/rad):")
        for r in report:
            if "rel_err_trans" not in r:
                print(f"  {r['stage']:<11} no component")
                continue
            print(f"  {r['stage']:<11} comps {r['components']}")
            print(f"    trans learned {_fmt_eig(r['eig_trans_learned'])}  true "
                  f"{_fmt_eig(r['eig_trans_true'])}  rel. error {r['rel_err_trans']:.2f}")
            print(f"    rot   learned {_fmt_eig(r['eig_rot_learned'])}  true "
                  f"{_fmt_eig(r['eig_rot_true'])}  rel. error {r['rel_err_rot']:.2f}")
    if a.out:
        path = skill.save(a.out)
        print(f"saved {path}")
    if a.json:
        print(json.dumps({"skill": a.skill, "n_demos": len(demos),
                          "n_components": skill.n_components, "objective": skill.objective,
                          "learn_times": lt.as_dict(),
                          "stages": [{k: v for k, v in r.items()
                                      if k.startswith(("stage", "rel_err", "eig", "comp"))}
                                     for r in report]}))
    return 0


# ---------------------------------------------------------------------------------------------
def _run_parser() -> ArgumentParser:
    p = ArgumentParser(prog="lfd run", description="Execute one trial of a skill.")
    p.add_argument("skill")
    p.add_argument("--method", default="ours", help="ours, pose, replay, manual, oracle, ...")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--disturb", default=None, choices=sorted(DISTURBANCES))
    p.add_argument("--video", default=None, help="write a video (.mp4 or .gif)")
    p.add_argument("--camera", default="closeup")
    p.add_argument("--trace", default=None, help="save the execution trace (.npz; ours/pose)")
    p.add_argument("--skill-file", default=None, help="use a saved skill (ours/pose)")
    p.add_argument("--replan-hz", type=float, default=None, help="re-plan rate (ours/pose)")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    checks.add_perception(p)
    checks.add_plant(p)
    return p


def run_main(argv: Sequence[str] | None = None) -> int:
    """``lfd run``: see the module docstring. Returns 0 on success, 1 on failure."""

    a = _run_parser().parse_args(argv)
    if a.method not in METHODS:
        raise CliError(f"unknown method {a.method!r}; registered: {', '.join(sorted(METHODS))}")
    if a.skill not in SKILLS:
        raise CliError(f"unknown skill {a.skill!r}; known: {', '.join(SKILLS)}")
    checks.seed(a.seed)
    learned = a.method in ("ours", "pose")
    for option, value in (("--trace", a.trace), ("--skill-file", a.skill_file),
                          ("--replan-hz", a.replan_hz)):
        if value is not None and not learned:
            raise CliError(f"{option} applies to the learned methods (ours, pose), not to "
                           f"{a.method!r}")
    if a.replan_hz is not None and not a.replan_hz > 0:
        raise CliError(f"--replan-hz must be positive, got {a.replan_hz}")
    checks.output_file(a.trace, "--trace")
    checks.video_file(a.video)
    if a.video:
        checks.rendering_available()
    loaded = None
    if a.skill_file:
        loaded = ForcefulSkill.load(a.skill_file)
        if loaded.skill and loaded.skill != a.skill:
            raise CliError(f"--skill-file {a.skill_file} is a skill for {loaded.skill!r}, not "
                           f"for {a.skill!r}")
        if loaded.use_force != (a.method == "ours"):
            kind = "force-based (ours)" if loaded.use_force else "pose-based (pose)"
            raise CliError(f"--skill-file {a.skill_file} holds a {kind} skill; run it with "
                           f"--method {'ours' if loaded.use_force else 'pose'}")
    task = make(a.skill, a.seed, perception=a.perception, plant=a.plant)
    if a.disturb:
        task.world.pre_hooks.append(make_disturbance(a.disturb, task))
    rec = None
    if a.video:
        rec = VideoRecorder(task.world, a.camera)
        task.world.post_hooks.append(rec)
    t0 = time.perf_counter()
    trace = None
    if a.method in ("ours", "pose") and (a.trace or a.skill_file or a.replan_hz is not None):
        skill = loaded if loaded is not None else learned_skill(a.skill, a.method)
        cfg = ExecutionConfig() if a.replan_hz is None else ExecutionConfig(replan_hz=a.replan_hz)
        trace = SkillExecutor(skill, task.world, task.frames, task.T, cfg,
                              meta={"method": a.method, "seed": a.seed,
                                    "disturbance": a.disturb or "",
                                    "perception": a.perception, "plant": a.plant}).run()
        out = {"replan": trace.replan_stats()}
    else:
        out = METHODS[a.method](task, a.seed) or {}
    task.run()
    ok, reason, metrics = task.check()
    wall = time.perf_counter() - t0
    print(f"{a.skill} {a.method} seed {a.seed}{' ' + a.disturb if a.disturb else ''}: "
          f"{'success' if ok else 'FAILURE'} ({reason}) in {wall:.1f} s")
    print("metrics: " + ", ".join(f"{k} = {v}" for k, v in metrics.items()))
    rs = out.get("replan") or ({"median_ms": out["replan_median_ms"], "n": out.get("replans")}
                               if out.get("replan_median_ms") is not None else None)
    if rs and rs.get("n"):
        print(f"re-plans: {rs['n']}, median {rs['median_ms']:.3f} ms")
    if trace is not None and a.trace:
        trace.meta.update({"success": bool(ok), "reason": reason})
        trace.save(a.trace)
        print(f"trace saved to {a.trace}")
    if rec is not None:
        rec.save(a.video)
        rec.close()
        print(f"video saved to {a.video}")
    if a.json:
        def plain(o):
            if isinstance(o, dict):
                return {k: plain(v) for k, v in o.items()}
            if isinstance(o, list | tuple):
                return [plain(v) for v in o]
            if isinstance(o, np.generic):
                return o.item()
            return o

        print(json.dumps(plain({"skill": a.skill, "method": a.method, "seed": a.seed,
                                "perception": a.perception, "plant": a.plant,
                                "disturbance": a.disturb,
                                "success": bool(ok), "reason": reason,
                                "metrics": metrics, "method_out": out, "wall_s": wall})))
    return 0 if ok else 1

