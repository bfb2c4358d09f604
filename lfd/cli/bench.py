"""Benchmarks at the paper's sizes (``lfd bench``, ``nox -s bench``).

Figures (medians over repetitions after a warm-up that compiles the numba kernels and fills the
caches):

=========================  ========================================================================
``em_s``                   TP-HSMM EM, M = 4 demos x 600 steps, N = 24, 2 frames, R^3 x S^3
                           (synthetic, :mod:`lfd.synthetic`, seed 0)
``viterbi_ms``             modified HSMM Viterbi (eq. 2), T = 600, N = 24, observations 1..300, T
``lqt_ms``                 pose LQT (Riccati, tangent spaces) of 600 Gaussians
``product_ms``             global GMM: product of the 2 frames' Gaussians for all 24 components
``replan_synthetic_ms``    one *cold* re-plan on synthetic data (product of Gaussians + Viterbi
                           + LQT, nothing reused): an upper bound, not the executor's re-plan;
                           ``replan_synthetic_cpu_ms`` its process CPU time
``stiffness_s``            stiffness SDP of all components on the synthetic data
``learn_synthetic_s``      ``em_s + stiffness_s`` (synthetic data of the paper's size)
``learn_s``                :meth:`lfd.skill.ForcefulSkill.fit` with the shipped demonstrations
                           (``data/demos``) of the largest skill of Table I (most components x
                           demonstration samples), wall time; ``learn_attractor_s`` /
                           ``learn_stiffness_s`` split it (``skill.learn_times``), ``learn_cpu_s``
                           is its process CPU time (less sensitive to a loaded machine)
``replan_exec_ms``         re-plan wall times inside real executions (:mod:`lfd.eval.methods`,
                           :class:`lfd.execution.SkillExecutor`, method ``ours``) on task scenes
                           with a fixed seed, the initial synthesis excluded
                           (``ExecutionTrace.replan_stats``); median, p90, max, count, per skill
``sim_rtf``                simulation real-time factor with the controller in the loop, one core
``trial_wall_s``           per-trial wall (and process CPU) time of each method on task scenes, as
                           ``lfd evaluate`` counts it (scene build + execution + settle + check,
                           :func:`lfd.eval.trials.run_trial`), a few trials per skill after one
                           untimed warm-up trial per (skill, method) (learning, JIT); per skill
                           the ratio ``ours / replay`` of the mean walls and of the mean CPU
                           times, and ``trial_ours_over_replay`` (the largest CPU ratio): the
                           cost of the sweeps (``nox -s sweeps``) is the sum of these trials
=========================  ========================================================================

Targets (:data:`TARGETS`; the book's Implementation notes, "Performance"): the learning of the
largest skill (``learn_s``), one re-plan inside real executions within the 1 ms control cycle
(``replan_exec_ms``, median; the synthetic cold figure is reported against the same target for
reference), the simulation's real-time factor (``sim_rtf``) and ours' trial against
replay's on the same scenes (``trial_ours_over_replay``: the executor's own work per trial, on
top of the simulation that every method pays). They are reported (``targets``
in the JSON: value, target, met), never asserted. The JSON also records the machine (cores, load
averages before and after) and every seed: on a shared machine the wall times include waiting
for a core (a re-plan doing the same work as the others, same LQT iterations and gains reuse,
can take a scheduler slice longer), which is why the CPU times are reported next to them and
``replan_exec_ms`` is a median. A benchmark that fails is reported under ``errors`` (and
``lfd bench`` exits with status 1); the others still run.
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numba
import numpy as np

from lfd.attractor import attractor, control_input
from lfd.cli import ArgumentParser, checks
from lfd.demo import load_demos
from lfd.eval.methods import VARIANTS, run_skill_method
from lfd.eval.trials import run_trial, trial_seed
from lfd.lqt import lqt_pose
from lfd.manifolds import R3S3
from lfd.paths import demo_root
from lfd.sim.bench import sim_rtf
from lfd.sim.tasks import SKILLS, make
from lfd.skill import DT as SKILL_DT
from lfd.skill import TABLE_I, ForcefulSkill, resample_demo
from lfd.stiffness import optimize_stiffness
from lfd.synthetic import two_frame_demos_pose
from lfd.tphsmm import TPHSMM
from lfd.viterbi import hsmm_viterbi

__all__ = [
    "run_benchmarks",
    "bench_main",
    "benchmark_learning",
    "benchmark_replan_exec",
    "largest_skill",
    "target_report",
    "machine_info",
    "TARGETS",
    "REPLAN_EXEC_SKILLS",
    "REPLAN_EXEC_SEED",
    "benchmark_trial_walls",
    "TRIAL_WALL_SKILLS",
    "TRIAL_WALL_METHODS",
    "TRIAL_WALL_SEED",
    "TRIAL_WALL_TRIALS",
]

#: name -> (comparison, limit, what is measured): the performance floor the project keeps.
TARGETS: dict[str, tuple[str, float, str]] = {
    "learn_s": ("<=", 0.5, "learning of the largest skill from the shipped demos, wall s"),
    "replan_exec_ms": ("<=", 1.0, "median re-plan inside real executions, wall ms"),
    "replan_synthetic_ms": ("<=", 1.0, "one cold re-plan on synthetic data (reference), ms"),
    "sim_rtf": (">=", 10.0, "simulation real-time factor with the controller, one core"),
    "trial_ours_over_replay": ("<=", 2.0, "ours' trial over replay's on the same scenes, CPU"),
}

#: Scenes, methods, base seed and trials of ``trial_wall_s`` (the two scenes where ours'
#: trial cost the most over replay's; the trials' seeds are ``trial_seed(seed, i)`` of
#: :mod:`lfd.eval.trials`, a tuning seed's).
TRIAL_WALL_SKILLS = ("press_pcb", "slide_peg")
TRIAL_WALL_METHODS = ("ours", "pose", "replay", "manual")
TRIAL_WALL_SEED = 3
TRIAL_WALL_TRIALS = 2

#: Scenes and seed of ``replan_exec_ms`` (the insertion with the most components and the
#: largest skill of Table I by component count).
REPLAN_EXEC_SKILLS = ("insert_shaft", "slide_peg")
REPLAN_EXEC_SEED = 3

M, T, N, P = 4, 600, 24, 2
DT = 0.01
SYNTHETIC_SEED = 0


def _median_time(fn, repeats: int, cpu: bool = False):
    """Median wall time of ``fn()`` over ``repeats`` calls after one warm-up call (JIT, caches);
    with ``cpu``, also the median process CPU time: ``(wall, cpu)``."""
    fn()  # warm-up (JIT compilation, caches)
    times, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    if cpu:
        return float(np.median(times)), float(np.median(cpus))
    return float(np.median(times))


def machine_info() -> dict:
    """Cores, load averages (1, 5, 15 min; None where unavailable) and software versions."""

    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on Linux/macOS
        load = None
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        affinity = None
    return {
        "cores": os.cpu_count(),
        "cores_usable": affinity,
        "load": load,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "platform": platform.platform(),
        "numpy": np.__version__,
        "numba": numba.__version__,
    }


# ---------------------------------------------------------------------------------------------
# learn_s: the largest skill of Table I, learned from the shipped demonstrations
# ---------------------------------------------------------------------------------------------
def _skill_sizes(root: Path) -> dict[str, dict]:
    """Per skill with demonstrations under ``root``: components, demos, samples (at the
    model's time base) and their product."""

    sizes = {}
    for skill, (_, n_comp) in TABLE_I.items():
        path = root / skill
        if not path.is_dir():
            continue
        demos = load_demos(path)
        samples = int(sum(resample_demo(d, SKILL_DT).T for d in demos))
        sizes[skill] = {"components": n_comp, "demos": len(demos), "samples": samples,
                        "size": n_comp * samples}
    return sizes


def largest_skill(root: str | os.PathLike | None = None) -> tuple[str, dict[str, dict]]:
    """The skill of Table I with the most components x demonstration samples under ``root``
    (default: :func:`lfd.paths.demo_root`), and the sizes of all skills found."""

    root = demo_root() if root is None else Path(root)
    sizes = _skill_sizes(root)
    if not sizes:
        raise FileNotFoundError(
            f"no demonstrations of any Table I skill under {root} (generate them with "
            "`lfd demos all` or set LFD_DEMO_ROOT)")
    return max(sizes, key=lambda s: sizes[s]["size"]), sizes


def benchmark_learning(skill: str | None = None, repeats: int = 3,
                       root: str | os.PathLike | None = None, quick: bool = False) -> dict:
    """Wall time of ``ForcefulSkill.for_skill(skill).fit(demos)`` with the shipped demos.

    ``skill`` defaults to :func:`largest_skill`. One warm-up fit (numba and cvxpy caches), then
    the median of ``repeats`` fits (1 when ``quick``): wall time ``learn_s``, process CPU time
    ``learn_cpu_s`` and the split of :attr:`lfd.skill.ForcefulSkill.learn_times`.
    """

    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    repeats = 1 if quick else int(repeats)
    root = demo_root() if root is None else Path(root)
    if skill is None:
        skill, sizes = largest_skill(root)
    else:
        if skill not in TABLE_I:
            raise ValueError(f"unknown skill {skill!r}; Table I has {', '.join(TABLE_I)}")
        sizes = _skill_sizes(root)
        if skill not in sizes:
            raise FileNotFoundError(f"no demonstrations of {skill!r} in {root / skill}")
    demos = load_demos(root / skill)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fit warnings are the skill's business, not timing's
        ForcefulSkill.for_skill(skill).fit(demos)  # warm-up
        walls, cpus, splits = [], [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            fitted = ForcefulSkill.for_skill(skill).fit(demos)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            splits.append(fitted.learn_times.as_dict())
    return {
        "learn_s": float(np.median(walls)),
        "learn_cpu_s": float(np.median(cpus)),
        "learn_attractor_s": float(np.median([t["attractor_s"] for t in splits])),
        "learn_stiffness_s": float(np.median([t["stiffness_s"] for t in splits])),
        "learn_skill": skill,
        "learn_size": sizes[skill],
        "learn_repeats": repeats,
        "learn_walls_s": [float(w) for w in walls],
        "learn_em_iterations": int(fitted.model.n_iter),
        "learn_sizes": {k: v["size"] for k, v in sizes.items()},
        "learn_demos": str(root / skill),
    }


# ---------------------------------------------------------------------------------------------
# replan_exec_ms: re-plans inside real executions
# ---------------------------------------------------------------------------------------------
def benchmark_replan_exec(skills: Sequence[str] = REPLAN_EXEC_SKILLS,
                          seed: int = REPLAN_EXEC_SEED, method: str = "ours") -> dict:
    """Re-plan wall times inside real executions of ``method`` on ``make(skill, seed)``.

    Every skill is learned (cached per process), executed on its scene by
    :func:`lfd.eval.methods.run_skill_method` and checked (``task.check()``, reported with the
    timings: a failing run is still a real execution). The re-plans of all runs are pooled
    for ``replan_exec_ms`` (median), ``..._p90_ms``, ``..._max_ms`` and ``..._n``; the
    initial synthesis of each run is excluded (:meth:`lfd.execution.ExecutionTrace.replan_stats`).
    """

    skills = list(skills)
    if not skills:
        raise ValueError("benchmark_replan_exec: no skills given")
    unknown = [s for s in skills if s not in SKILLS]
    if unknown:
        raise ValueError(f"unknown skill(s) {unknown}; known: {', '.join(SKILLS)}")
    if method not in VARIANTS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(VARIANTS)}")
    runs, pooled = {}, []
    for skill in skills:
        task = make(skill, int(seed))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, trace = run_skill_method(method, task)
        task.run()
        ok, reason, _ = task.check()
        ms = np.asarray(trace.replans["replan_ms"], dtype=float)[1:]
        if ms.size == 0:
            raise RuntimeError(f"{skill} seed {seed}: the execution made no re-plan")
        pooled.append(ms)
        runs[skill] = {**trace.replan_stats(), "initial_ms": float(trace.replans["replan_ms"][0]),
                       "success": bool(ok), "reason": str(reason)}
    allms = np.concatenate(pooled)
    return {
        "replan_exec_ms": float(np.median(allms)),
        "replan_exec_p90_ms": float(np.percentile(allms, 90)),
        "replan_exec_max_ms": float(allms.max()),
        "replan_exec_n": int(allms.size),
        "replan_exec_method": method,
        "replan_exec_seed": int(seed),
        "replan_exec_runs": runs,
    }


# ---------------------------------------------------------------------------------------------
# trial_wall_s: the per-trial cost of each method, the cost of the sweeps
# ---------------------------------------------------------------------------------------------
def benchmark_trial_walls(skills: Sequence[str] = TRIAL_WALL_SKILLS,
                          methods: Sequence[str] = TRIAL_WALL_METHODS,
                          seed: int = TRIAL_WALL_SEED, trials: int = TRIAL_WALL_TRIALS) -> dict:
    """Per-trial wall and process CPU time of every method on ``trials`` scenes per skill.

    A trial is :func:`lfd.eval.trials.run_trial` (what ``lfd evaluate`` times: build, execute,
    settle, check) of the trial seeds ``trial_seed(seed, i)``; one untimed trial per (skill,
    method) first, so that the learning of the skill (``learn_s``) and the JIT compilation are
    not counted. A method that does not apply to a skill is left out. Per skill and method:
    mean ``wall_s``, ``cpu_s``, the ``successes``; per skill ``ours_over_replay`` (walls) and
    ``ours_over_replay_cpu``. ``trial_ours_over_replay``: the largest CPU ratio over the skills
    (CPU time: on a shared machine the walls include waiting for a core).
    """
    skills, methods = list(skills), list(methods)
    if not skills or not methods:
        raise ValueError("benchmark_trial_walls: no skills or no methods given")
    unknown = [s for s in skills if s not in SKILLS]
    if unknown:
        raise ValueError(f"unknown skill(s) {unknown}; known: {', '.join(SKILLS)}")
    if int(trials) != trials or trials < 1:
        raise ValueError(f"trials must be a positive integer, got {trials!r}")
    seeds = [trial_seed(int(seed), i) for i in range(int(trials))]
    walls: dict[str, dict] = {}
    for skill in skills:
        per: dict[str, dict] = {}
        for method in methods:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if not run_trial(skill, method, seeds[0])["applicable"]:  # warm-up
                    continue
                w, c, ok = [], [], 0
                for s in seeds:
                    c0 = time.process_time()
                    r = run_trial(skill, method, s)
                    c.append(time.process_time() - c0)
                    w.append(r["build_s"] + r["run_s"])
                    ok += bool(r["success"])
            per[method] = {"wall_s": float(np.mean(w)), "cpu_s": float(np.mean(c)),
                           "successes": ok, "trials": len(seeds)}
        if "ours" in per and "replay" in per:
            per["ours_over_replay"] = per["ours"]["wall_s"] / per["replay"]["wall_s"]
            per["ours_over_replay_cpu"] = per["ours"]["cpu_s"] / per["replay"]["cpu_s"]
        walls[skill] = per
    out: dict = {"trial_wall_s": walls, "trial_wall_seeds": seeds}
    ratios = [p["ours_over_replay_cpu"] for p in walls.values() if "ours_over_replay_cpu" in p]
    if ratios:
        out["trial_ours_over_replay"] = float(max(ratios))
    return out


# ---------------------------------------------------------------------------------------------
def target_report(res: dict) -> dict:
    """``{name: {"value", "target", "met"}}`` for every figure of :data:`TARGETS` in ``res``."""
    out = {}
    for key, (op, lim, what) in TARGETS.items():
        val = res.get(key)
        if not isinstance(val, int | float) or isinstance(val, bool):
            continue
        met = val <= lim if op == "<=" else val >= lim
        out[key] = {"value": float(val), "target": f"{op} {lim:g}", "met": bool(met),
                    "what": what}
    return out


def _section(out: dict, name: str, fn: Callable[[], dict], say) -> None:
    """Run one benchmark section; a failure is recorded under ``errors`` (with the traceback
    on stderr), never swallowed silently, and the other sections still run."""
    say(f"timing {name} ...")
    try:
        out.update(fn())
    except Exception as e:  # noqa: BLE001 - reported, see the docstring
        out.setdefault("errors", {})[name] = f"{type(e).__name__}: {e}"
        print(f"lfd bench: {name} failed:", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)


def _synthetic(repeats: int, quick: bool, say) -> dict:
    """The kernels on synthetic data of the paper's size (seed :data:`SYNTHETIC_SEED`)."""

    out: dict = {"M": M, "T": T, "N": N, "P": P}
    rng = np.random.default_rng(SYNTHETIC_SEED)
    data, frames = two_frame_demos_pose(M, T, rng)

    t0 = time.perf_counter()
    model = TPHSMM(N, R3S3).fit(data, frames)
    out["em_s"] = time.perf_counter() - t0  # first fit includes JIT loading
    em_reps = 1 if quick else 3
    out["em_s"] = min(
        out["em_s"], _median_time(lambda: TPHSMM(N, R3S3).fit(data, frames), em_reps)
    )
    out["em_iterations"] = len(model.log_likelihood_history)

    new_frames = frames[0]
    means, covs = model.global_gmm(new_frames)
    out["product_ms"] = 1e3 * _median_time(lambda: model.global_gmm(new_frames), repeats)

    # Viterbi: observed first half and the final observation
    t_obs = T // 2
    x_obs = data[0][:t_obs]
    log_obs = model.log_obs(x_obs, means, covs)
    log_final = model.log_obs(data[0][-1:], means, covs)[0]

    def viterbi():
        return hsmm_viterbi(model.log_pi, model.log_trans, model.dur_mean, model.dur_std,
                            log_obs, T, log_obs_final=log_final)  # fmt: skip

    out["viterbi_ms"] = 1e3 * _median_time(viterbi, repeats)
    s = viterbi()
    prec = np.linalg.inv(covs)

    def lqt():
        return lqt_pose(means[s], prec[s], DT, x0=data[0][0])

    out["lqt_ms"] = 1e3 * _median_time(lqt, repeats)

    def replan():
        m, c = model.global_gmm(new_frames)
        lo = model.log_obs(x_obs[-1:], m, c)  # the newest observation; the rest is cached
        lo_all = np.concatenate([log_obs[:-1], lo])
        seq = hsmm_viterbi(model.log_pi, model.log_trans, model.dur_mean, model.dur_std,
                           lo_all, T, log_obs_final=log_final)  # fmt: skip
        future = seq[t_obs:]
        pr = np.linalg.inv(c)
        return lqt_pose(m[future], pr[future], DT, x0=x_obs[-1])

    wall, cpu = _median_time(replan, repeats, cpu=True)
    out["replan_synthetic_ms"], out["replan_synthetic_cpu_ms"] = 1e3 * wall, 1e3 * cpu

    if importlib.util.find_spec("lfd.stiffness") is not None:

        say("timing stiffness SDP (synthetic) ...")
        twists = [R3S3.log(d[:-1], d[1:]) / DT for d in data]
        xd = [np.vstack([v, v[-1:]]) for v in twists]
        xdd = [np.gradient(v, DT, axis=0) for v in xd]
        f = [np.zeros((T, 6)) for _ in data]
        u = [control_input(a, b, c) for a, b, c in zip(xd, xdd, f)]
        ys = [attractor(x, a, b, c) for x, a, b, c in zip(data, xd, xdd, f)]
        amodel = TPHSMM(N, R3S3).fit(ys, frames)
        mu_list = [amodel.global_gmm(fr)[0] for fr in frames]

        def stiff():
            return optimize_stiffness(data, u, amodel.responsibilities, mu_list)

        out["stiffness_s"] = _median_time(stiff, 1 if quick else 3)
        out["learn_synthetic_s"] = out["em_s"] + out["stiffness_s"]
    return out


def run_benchmarks(repeats: int = 50, quick: bool = False, progress: bool = True, *,
                   learn_skill: str | None = None, learn_repeats: int = 3,
                   replan_skills: Sequence[str] = REPLAN_EXEC_SKILLS,
                   replan_seed: int = REPLAN_EXEC_SEED, sections: Sequence[str] | None = None,
                   trial_skills: Sequence[str] = TRIAL_WALL_SKILLS,
                   trial_methods: Sequence[str] = TRIAL_WALL_METHODS,
                   trial_seed_base: int = TRIAL_WALL_SEED, trials: int = TRIAL_WALL_TRIALS,
                   ) -> dict:
    """Run the benchmarks; return a dict of figures (module docstring), with ``targets``,
    ``machine``, ``seeds`` and, if any section failed, ``errors``.

    ``sections`` (default all): a subset of ``synthetic``, ``learn``, ``replan_exec``, ``sim``,
    ``trials``.
    """
    all_sections = ("synthetic", "learn", "replan_exec", "sim", "trials")
    sections = all_sections if sections is None else tuple(sections)
    bad = [s for s in sections if s not in all_sections]
    if bad:
        raise ValueError(f"unknown benchmark section(s) {bad}; known: {', '.join(all_sections)}")
    if quick:
        repeats = max(3, repeats // 10)
    say = print if progress else (lambda *a, **k: None)
    out: dict = {"repeats": repeats, "quick": bool(quick),
                 "seeds": {"synthetic": SYNTHETIC_SEED, "replan_exec": int(replan_seed),
                           "trials": int(trial_seed_base)}}
    machine = machine_info()
    if "synthetic" in sections:
        _section(out, "synthetic", lambda: _synthetic(repeats, quick, say), say)
    if "learn" in sections:
        _section(out, "learn", lambda: benchmark_learning(learn_skill, learn_repeats,
                                                          quick=quick), say)
    if "replan_exec" in sections:
        _section(out, "replan_exec",
                 lambda: benchmark_replan_exec(replan_skills, replan_seed), say)
    if "sim" in sections and importlib.util.find_spec("lfd.sim.bench") is not None:

        _section(out, "sim", lambda: {"sim_rtf": float(sim_rtf(seconds=1.0 if quick else 3.0))},
                 say)
    if "trials" in sections:
        _section(out, "trials", lambda: benchmark_trial_walls(trial_skills, trial_methods,
                                                              trial_seed_base, trials), say)
    machine["load_end"] = machine_info()["load"]
    machine["load_start"] = machine.pop("load")
    out["machine"] = machine
    out["targets"] = target_report(out)
    return out


def _table(res: dict) -> str:
    rows = []
    for key, val in res.items():
        if key in ("targets", "machine", "errors", "seeds") or isinstance(val, dict | list):
            continue
        if isinstance(val, float):
            tgt = res.get("targets", {}).get(key)
            mark = f"  target {tgt['target']}: {'met' if tgt['met'] else 'NOT met'}" if tgt else ""
            rows.append(f"  {key:<22} {val:12.4g}{mark}")
        else:
            rows.append(f"  {key:<22} {val!s:>12}")
    for skill, r in res.get("replan_exec_runs", {}).items():
        rows.append(f"  re-plans {skill:<13} n {r.get('n')}, median {r.get('median_ms', 0):.3f} "
                    f"ms, p90 {r.get('p90_ms', 0):.3f}, max {r.get('max_ms', 0):.3f}; "
                    f"{'success' if r['success'] else 'FAILURE'} ({r['reason']})")
    for skill, per in res.get("trial_wall_s", {}).items():
        cells = ", ".join(f"{k} {v['wall_s']:.2f} s (cpu {v['cpu_s']:.2f})"
                          for k, v in per.items() if isinstance(v, dict))
        ratio = per.get("ours_over_replay")
        tail = (f"; ours/replay {ratio:.2f} (cpu {per['ours_over_replay_cpu']:.2f})"
                if ratio is not None else "")
        rows.append(f"  trial {skill:<16} {cells}{tail}")
    m = res.get("machine", {})
    rows.append(f"  machine: {m.get('cores')} cores, load {m.get('load_start')} -> "
                f"{m.get('load_end')}")
    for name, err in res.get("errors", {}).items():
        rows.append(f"  ERROR in {name}: {err}")
    return "\n".join(["lfd benchmarks (medians)", *rows])


def main(json_out: bool = False, repeats: int = 50, quick: bool = False, **kwargs) -> int:
    res = run_benchmarks(repeats=repeats, quick=quick, progress=not json_out, **kwargs)
    print(_table(res))
    if json_out:  # strict JSON: a figure that could not be measured is null, never NaN
        print(json.dumps(_strict(res), sort_keys=True, allow_nan=False))
    return 1 if res.get("errors") else 0


def _strict(o):
    """``o`` with every non-finite float replaced by None (JSON has no NaN or infinity)."""
    if isinstance(o, dict):
        return {k: _strict(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_strict(v) for v in o]
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def bench_main(argv=None) -> int:
    ap = ArgumentParser(prog="lfd bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    ap.add_argument("--repeats", type=int, default=50, help="repetitions of the timed kernels")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    ap.add_argument("--learn-skill", default=None,
                    help="skill of learn_s (default: the largest of Table I by components x "
                         "demonstration samples)")
    ap.add_argument("--learn-repeats", type=int, default=3, help="timed fits of learn_s")
    ap.add_argument("--replan-skills", default=",".join(REPLAN_EXEC_SKILLS),
                    help="comma-separated scenes of replan_exec_ms")
    ap.add_argument("--replan-seed", type=int, default=REPLAN_EXEC_SEED,
                    help="scene seed of replan_exec_ms")
    ap.add_argument("--trial-skills", default=",".join(TRIAL_WALL_SKILLS),
                    help="comma-separated scenes of trial_wall_s")
    ap.add_argument("--trial-methods", default=",".join(TRIAL_WALL_METHODS),
                    help="comma-separated methods of trial_wall_s")
    ap.add_argument("--trial-seed", type=int, default=TRIAL_WALL_SEED,
                    help="base seed of trial_wall_s's trials")
    ap.add_argument("--trials", type=int, default=TRIAL_WALL_TRIALS,
                    help="timed trials per skill and method of trial_wall_s")
    ap.add_argument("--only", default=None,
                    help="comma-separated sections: synthetic, learn, replan_exec, sim, trials")
    a = ap.parse_args(argv)
    checks.count(a.repeats, "--repeats", 1, 100_000)
    checks.count(a.learn_repeats, "--learn-repeats", 1, 1000)
    checks.seed(a.replan_seed, "--replan-seed")
    checks.seed(a.trial_seed, "--trial-seed")
    checks.count(a.trials, "--trials", 1, 1000)
    return main(json_out=a.json, repeats=a.repeats, quick=a.quick, learn_skill=a.learn_skill,
                learn_repeats=a.learn_repeats,
                replan_skills=[s for s in a.replan_skills.split(",") if s],
                replan_seed=a.replan_seed,
                trial_skills=[s for s in a.trial_skills.split(",") if s],
                trial_methods=[s for s in a.trial_methods.split(",") if s],
                trial_seed_base=a.trial_seed, trials=a.trials,
                sections=None if a.only is None else [s for s in a.only.split(",") if s])
