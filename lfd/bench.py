"""Benchmarks at the paper's sizes (``lfd bench``, ``nox -s bench``).

Figures (medians over repetitions after a warm-up that compiles the numba kernels):

========================  =========================================================================
``em_s``                  TP-HSMM EM, M = 4 demos x 600 steps, N = 24, 2 frames, R^3 x S^3
``viterbi_ms``            modified HSMM Viterbi (eq. 2), T = 600, N = 24, observations 1..300 and T
``lqt_ms``                pose LQT (Riccati, tangent spaces) of 600 Gaussians
``product_ms``            global GMM: product of the 2 frames' Gaussians for all 24 components
``replan_ms``             one re-plan on synthetic data: product of Gaussians + Viterbi + LQT
``stiffness_s``           stiffness SDP of all components (when ``lfd.stiffness`` is present)
``learn_s``               whole learning of the largest skill (``lfd.skill``) once present;
                          until then EM + stiffness on the synthetic data of the paper's size
``replan_exec_ms``        median re-plan measured inside a real execution (``lfd.execution``)
``sim_rtf``               simulation real-time factor with the controller in the loop, one core
========================  =========================================================================

Targets (DESIGN.md section 8): ``learn_s <= 0.5``, ``replan_ms <= 1.0``, ``sim_rtf >= 10``. They are
reported, never asserted. The data are synthetic (:mod:`lfd.synthetic`) with seed 0.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import time

import numpy as np

__all__ = ["run_benchmarks", "bench_main", "TARGETS"]

TARGETS = {"learn_s": ("<=", 0.5), "replan_ms": ("<=", 1.0), "sim_rtf": (">=", 10.0)}

M, T, N, P = 4, 600, 24, 2
DT = 0.01


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up (JIT compilation, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run_benchmarks(repeats: int = 50, quick: bool = False, progress: bool = True) -> dict:
    """Run every benchmark whose module is present; return a dict of figures."""
    from lfd.lqt import lqt_pose
    from lfd.manifolds import R3S3
    from lfd.synthetic import two_frame_demos_pose
    from lfd.tphsmm import TPHSMM
    from lfd.viterbi import hsmm_viterbi

    if quick:
        repeats = max(3, repeats // 10)
    out: dict = {"seed": 0, "M": M, "T": T, "N": N, "P": P, "repeats": repeats}
    say = print if progress else (lambda *a, **k: None)

    rng = np.random.default_rng(0)
    data, frames = two_frame_demos_pose(M, T, rng)

    say("timing EM ...")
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

    out["replan_ms"] = 1e3 * _median_time(replan, repeats)

    if importlib.util.find_spec("lfd.stiffness") is not None:
        from lfd.attractor import attractor, control_input
        from lfd.stiffness import optimize_stiffness

        say("timing stiffness SDP ...")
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
        out["learn_s"] = out["em_s"] + out["stiffness_s"]
        out["learn_s_what"] = "EM + stiffness SDP on synthetic data of the paper's size"
    else:
        out["learn_s"] = out["em_s"]
        out["learn_s_what"] = "EM alone (lfd.stiffness not present)"

    if importlib.util.find_spec("lfd.skill") is not None:
        try:
            from lfd.skill import benchmark_learning  # type: ignore[attr-defined]
        except ImportError:
            benchmark_learning = None
        if benchmark_learning is not None:
            say("timing skill learning ...")
            res = benchmark_learning(quick=quick)
            out.update(res)

    if importlib.util.find_spec("lfd.sim.bench") is not None:
        from lfd.sim.bench import sim_rtf

        say("timing simulation ...")
        out["sim_rtf"] = float(sim_rtf(seconds=1.0 if quick else 3.0))

    out["python"] = platform.python_version()
    out["machine"] = platform.machine()
    return out


def _table(res: dict) -> str:
    rows = []
    for key, val in res.items():
        if isinstance(val, float):
            tgt = TARGETS.get(key)
            mark = ""
            if tgt:
                op, lim = tgt
                ok = val <= lim if op == "<=" else val >= lim
                mark = f"  target {op} {lim:g}: {'met' if ok else 'NOT met'}"
            rows.append(f"  {key:<18} {val:12.4g}{mark}")
        else:
            rows.append(f"  {key:<18} {val!s:>12}")
    return "\n".join(["lfd benchmarks (medians)", *rows])


def main(json_out: bool = False, repeats: int = 50, quick: bool = False) -> int:
    res = run_benchmarks(repeats=repeats, quick=quick, progress=not json_out)
    print(_table(res))
    if json_out:
        print(json.dumps(res, sort_keys=True))
    return 0


def bench_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="lfd bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    ap.add_argument("--repeats", type=int, default=50, help="repetitions of the timed kernels")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    a = ap.parse_args(argv)
    return main(json_out=a.json, repeats=a.repeats, quick=a.quick)
