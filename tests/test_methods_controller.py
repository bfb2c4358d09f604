"""One controller for every method (the damping rule of lfd.sim.impedance), the ``paper`` row
(the method as the paper writes it), the ``pose-stiff`` sensitivity run and the DEVIATIONS table
of lfd.eval.methods."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lfd.eval import ablations, methods
from lfd.eval.trials import trial_seed
from lfd.execution import ExecutionConfig, critical_damping_inertia
from lfd.manifolds import tangent_diagonal
from lfd.sim.impedance import DAMPING_REFRESH, DEFAULT_STIFFNESS_DIAGONAL, critical_damping
from lfd.sim.oracle import play_samples
from lfd.sim.tasks import make
from lfd.sim.world import World
from lfd.skill import DEFAULT_PRIOR, POSE_BASELINE_STIFFNESS, ForcefulSkill


def _task_inertia(world, q):
    """``Lambda(q)`` from the controller's model, computed here independently of the kernel."""
    kin = world.kinematics
    J = kin.jacobian(q)
    Lam = np.linalg.inv(J @ np.linalg.solve(kin.mass_matrix(q), J.T) + 1e-6 * np.eye(6))
    return 0.5 * (Lam + Lam.T)


# ---------------------------------------------------------------------------------------------
# The damping rule
# ---------------------------------------------------------------------------------------------
def test_replay_and_executor_commands_get_the_same_damping_at_the_same_K_and_q():
    """A replay step (K as a 6-vector, :func:`play_samples`) and an executor step (K as the
    6x6 inverse of a compliance, ``World.command`` without D) at the same K from the same joint
    state are damped identically: critical w.r.t. Lambda(q), not 2 sqrtm(K)."""
    K6 = np.array([900.0, 700.0, 1200.0, 60.0, 45.0, 80.0])
    S = np.linalg.inv(np.diag(K6))
    K_exec = np.linalg.inv(S)
    K_exec = 0.5 * (K_exec + K_exec.T)
    D = {}
    for name in ("replay", "executor"):
        w = World.empty()
        pose = w.observe().tcp_pose
        q0 = w.q
        if name == "replay":
            play_samples(w, np.array([0.0, 1e-3]), np.array([pose, pose]),
                         lambda j, a: np.zeros(6), [], K6)  # two control steps
        else:
            w.command(pose, None, None, K_exec)
            w.step(2)
        D[name] = w.controller.D
        # the rule w.r.t. the inertia at the state the damping was computed at (the start)
        want = critical_damping_inertia(np.diag(K6), _task_inertia(w, q0))
        np.testing.assert_allclose(D[name], want, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(D["replay"], D["executor"], rtol=1e-12, atol=1e-12)
    assert not np.allclose(D["replay"], critical_damping(np.diag(K6)), rtol=0.05)


def test_damping_is_refreshed_every_period_and_unchanged_K_is_free():
    w = World.empty()  # settled: the controller has stepped
    c = w.controller
    steps = int(round(DAMPING_REFRESH / w.dt))
    target = w.observe().tcp_pose
    target[:3] += [0.05, -0.04, -0.06]  # move, so that Lambda(q) changes
    K = np.diag(DEFAULT_STIFFNESS_DIAGONAL)
    q_last = w.q  # the state of the latest control step is (nearly) this one
    w.command(target, None, None, DEFAULT_STIFFNESS_DIAGONAL)  # a new K: damped at once
    D0 = c.D
    assert np.allclose(D0, critical_damping_inertia(K, _task_inertia(w, q_last)), rtol=1e-3)
    for i in range(steps):
        q = w.q
        w.command(target, None, None, DEFAULT_STIFFNESS_DIAGONAL)  # same K: a no-op
        w.step(1)
        if i < steps - 1:
            np.testing.assert_array_equal(c.D, D0)  # held between refreshes
    # the refresh, one period after the Lambda D0 was computed with: this step's Lambda
    np.testing.assert_allclose(c.D, critical_damping_inertia(K, _task_inertia(w, q)),
                               rtol=1e-9, atol=1e-9)
    assert not np.allclose(c.D, D0, rtol=1e-6, atol=0)
    # an explicit D overrides the rule until the next K without D
    Dx = np.diag([50.0] * 3 + [5.0] * 3)
    w.command(target, None, None, 2 * DEFAULT_STIFFNESS_DIAGONAL, Dx)
    w.step(2 * steps)
    np.testing.assert_array_equal(c.D, Dx)
    with pytest.raises(ValueError, match="positive definite"):
        c.set_stiffness(np.diag([-1.0] + [1.0] * 5))


# ---------------------------------------------------------------------------------------------
# The methods' definitions
# ---------------------------------------------------------------------------------------------
def test_paper_sets_each_option_of_the_papers_text():
    sk = ForcefulSkill.for_skill("press_pcb", **methods.VARIANTS["paper"])
    assert sk.stiffness_mean == "model" and sk.attractor_iterations == 0
    assert sk.objective == "paper" and sk.stiffness_prior is None and sk.shrinkage == 0.0
    cfg = methods.method_config("paper")
    assert cfg.force_blend is False and cfg.feedforward == "always"
    assert cfg.wrench_integral == 0.0  # the paper shifted frames by hand (not reproduced)
    # everything else is ours'
    changed = ("force_blend", "feedforward", "wrench_integral")
    assert {k: v for k, v in dataclasses.asdict(cfg).items() if k not in changed} == {
        k: v for k, v in dataclasses.asdict(ExecutionConfig()).items() if k not in changed}
    assert methods.method_config("ours") == ExecutionConfig()


def _option_names(option: str) -> tuple[str, list[str]]:
    owner, _, rest = option.partition("(")
    return owner, [s.strip() for s in rest.rstrip(")").split(",")] if rest else []


def test_deviations_are_exactly_where_ours_and_paper_differ():
    ours = ForcefulSkill.for_skill("press_pcb")
    paper = ForcefulSkill.for_skill("press_pcb", **methods.VARIANTS["paper"])
    objs = {"ForcefulSkill": (ours, paper),
            "ExecutionConfig": (methods.method_config("ours"), methods.method_config("paper"))}
    named = set()
    for dev in methods.DEVIATIONS:
        owner, names = _option_names(dev.option)
        assert names, dev.option
        a, b = objs[owner]
        for n in names:
            named.add((owner, n))
            assert getattr(a, n) != getattr(b, n), (dev.option, n)
        assert dev.paper and dev.ours and dev.reason
        if dev.ablation in methods.COMPENSATION_CANDIDATES:  # an execution candidate
            assert names[0] in methods.COMPENSATION_CANDIDATES[dev.ablation], dev.option
        elif dev.ablation is not None:
            ab = ablations.ablation(dev.ablation)
            assert set(ab.options) == set(names), dev.option
    # every option the paper row changes is listed
    assert {("ForcefulSkill", k) for k in methods.VARIANTS["paper"]} | {
        ("ExecutionConfig", k) for k in methods.CONFIGS["paper"]} == named
    # the shared deviations keep lfd's choice in both rows
    for dev in methods.SHARED_DEVIATIONS:
        owner, names = _option_names(dev.option)
        if owner in objs:
            a, b = objs[owner]
            for n in names:
                assert getattr(a, n) == getattr(b, n), (dev.option, n)


def test_pose_rows_run_at_the_stated_stiffness():
    np.testing.assert_array_equal(POSE_BASELINE_STIFFNESS, np.diag(DEFAULT_STIFFNESS_DIAGONAL))
    np.testing.assert_array_equal(
        methods.EXECUTION_STIFFNESS["pose-stiff"],
        np.diag(tangent_diagonal(DEFAULT_PRIOR.K_trans, DEFAULT_PRIOR.K_rot)))
    assert methods.VARIANTS["pose-stiff"] == methods.VARIANTS["pose"]


# ---------------------------------------------------------------------------------------------
# A short seeded run of every method: it runs, records, and commands no damping of its own
# ---------------------------------------------------------------------------------------------
SKILL = "insert_shaft"  # the manual program applies to it
METHODS = ("ours", "paper", "pose", "pose-stiff", "replay", "manual")


@pytest.fixture(scope="module")
def runs():
    seed = trial_seed(0, 0)  # a tuning seed
    out = {}
    for m in METHODS:
        task = make(SKILL, seed)
        w = task.world
        calls = []
        command = w.command

        def spy(pose, twist=None, accel=None, K=None, D=None, _c=command, _calls=calls):
            _calls.append((None if K is None else np.array(K, dtype=float), D))
            _c(pose, twist, accel, K, D)

        w.command = spy
        if m in methods.EVALUATION_METHODS:
            rec, trace = methods.run_skill_method(m, task)
        else:
            rec, trace = methods.get_method(m)(task, seed), None
        task.run()
        ok, reason, _ = task.check()
        out[m] = {"rec": rec, "trace": trace, "calls": calls, "ok": ok, "reason": reason}
    return out


@pytest.mark.slow
def test_every_method_runs_records_and_leaves_damping_to_the_controller(runs):
    for m, r in runs.items():
        assert r["calls"], m
        assert all(D is None for _, D in r["calls"]), m  # one damping rule: the controller's
        assert isinstance(r["ok"], bool) and isinstance(r["reason"], str), m
        assert r["rec"], m
    for m in ("ours", "paper", "pose", "pose-stiff"):
        tr = runs[m]["trace"]
        assert tr.meta["method"] == m and tr.meta["seed"] == trial_seed(0, 0)
        assert runs[m]["rec"]["replans"] > 0
    assert runs["paper"]["trace"].meta["config.force_blend"] is False
    assert runs["paper"]["trace"].meta["config.feedforward"] == "always"
    assert runs["ours"]["trace"].meta["config.force_blend"] is True
    # pose-stiff commands the prior's centre throughout, pose the paper's initial gains
    for m, K in (("pose-stiff", methods.EXECUTION_STIFFNESS["pose-stiff"]),
                 ("pose", POSE_BASELINE_STIFFNESS)):
        Ks = [k for k, _ in runs[m]["calls"] if k is not None]
        assert Ks and all(np.allclose(k, K, rtol=1e-12) for k in Ks), m
    # replay at the paper's initial gains
    Ks = [k for k, _ in runs["replay"]["calls"] if k is not None]
    assert Ks and all(np.array_equal(k, DEFAULT_STIFFNESS_DIAGONAL) for k in Ks)
