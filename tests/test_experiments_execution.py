"""Tests of the execution experiments (paper Fig. 3 and Fig. 8, ``lfd.paper.execution``).

Fast: the geometry, the press segmentation, the metrics and the figures are tested on synthetic
records and on monkeypatched runs; one real trial (manual on slide_peg, ~2-4 s) checks that a
Fig. 8 run carries its task frame and outcome. No full execution of the learned skill runs here
(the method's own tests and the book pages do that).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lfd.eval.baselines import BaselineTrace  # noqa: E402
from lfd.manifolds import pose_mul, quat_to_matrix  # noqa: E402
from lfd.paper import execution as E  # noqa: E402
from lfd.sim.tasks import params as P  # noqa: E402
from lfd.sim.tasks.common import pose_from, quat_yaw  # noqa: E402


# ------------------------------------------------------------------------------------------
# geometry
# ------------------------------------------------------------------------------------------
def test_to_frame_inverts_the_frame_transform():
    rng = np.random.default_rng(1)
    frame = pose_from([0.5, -0.1, 0.02], quat=quat_yaw(0.7))
    local = rng.normal(size=(20, 3))
    world = local @ quat_to_matrix(frame[3:]).T + frame[:3]
    np.testing.assert_allclose(E.to_frame(world, frame), local, atol=1e-12)
    poses = np.concatenate([world, np.tile([1.0, 0, 0, 0], (20, 1))], axis=1)
    np.testing.assert_allclose(E.to_frame(poses, frame), local, atol=1e-12)


def test_to_frame_agrees_with_baselines_trace_plane():
    rng = np.random.default_rng(2)
    frame = pose_from([0.3, 0.2, 0.0], quat=quat_yaw(-0.4))
    pos = rng.normal(size=(15, 3))
    pose = np.concatenate([pos, np.tile([1.0, 0, 0, 0], (15, 1))], axis=1)
    tr = BaselineTrace("slide_peg", "manual", 0, np.arange(15) * 0.01, pose, pose,
                       np.zeros((15, 6)), True, "success", {}, {})
    np.testing.assert_allclose(tr.plane("xz", frame=frame), E.to_frame(pose, frame)[:, [0, 2]],
                               atol=1e-12)


def test_to_frame_errors():
    with pytest.raises(ValueError, match="pose"):
        E.to_frame(np.zeros((3, 3)), np.zeros(6))
    with pytest.raises(ValueError, match="unit norm"):
        E.to_frame(np.zeros((3, 3)), np.array([0, 0, 0, 2.0, 0, 0, 0]))
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        E.to_frame(np.zeros((3, 4)), pose_from([0, 0, 0]))


def test_fingertip_height():
    z = np.array([0.1, 0.08])
    np.testing.assert_allclose(E.fingertip_height(z, 0.07),
                               z - P.FINGER_TIP_BELOW_TCP - 0.07)


# ------------------------------------------------------------------------------------------
# presses
# ------------------------------------------------------------------------------------------
def test_press_intervals_merges_short_gaps_and_splits_long_ones():
    t = np.arange(0, 3, 0.01)
    fz = np.zeros_like(t)
    fz[(t >= 0.5) & (t < 1.0)] = 30.0
    fz[(t >= 1.02) & (t < 1.3)] = 30.0  # 20 ms dip < PCB_PRESS_GAP: the same press
    fz[(t >= 2.0) & (t < 2.5)] = 20.0  # a second press
    presses = E.press_intervals(t, fz)
    assert len(presses) == 2
    (a0, b0), (a1, b1) = presses
    assert t[a0] == pytest.approx(0.5) and t[b0] == pytest.approx(1.29)
    assert t[a1] == pytest.approx(2.0) and t[b1] == pytest.approx(2.49)
    assert E.press_intervals(t, np.zeros_like(t)) == []
    # a force at the threshold is not a press (the check uses ">")
    assert E.press_intervals(t, np.full_like(t, P.PCB_PRESS_DETECT)) == []


def test_press_intervals_errors():
    with pytest.raises(ValueError, match="same length"):
        E.press_intervals(np.arange(3.0), np.zeros(4))
    with pytest.raises(ValueError, match="increasing"):
        E.press_intervals(np.array([0.0, 0.2, 0.1]), np.zeros(3))


def test_scene_seeds_are_the_evaluators():
    from lfd.eval.trials import trial_seed

    assert E.scene_seeds(7, 3) == [trial_seed(7, i) for i in range(3)]
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError):
            E.scene_seeds(7, bad)


# ------------------------------------------------------------------------------------------
# Fig. 3 on the real model, with a monkeypatched execution
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def press_fit():
    return E.skill_fit("press_pcb")


def _fake_execution(fit, seed=5):
    """A PressExecution from demonstration 1 of ``fit`` as if it had been executed (the trace
    holds the demonstration's motion and force; the reference is its model attractor)."""
    from lfd.execution import ExecutionTrace

    d = fit.demos[1]
    att = E.model_attractors(fit)[1]
    tr = ExecutionTrace()
    tr.samples = {"time": d.t - d.t[0], "pose": d.pose, "ref_pose": att, "wrench": d.wrench,
                  "component": fit.model.model.responsibilities[1].argmax(axis=1)}
    stage = E.component_stages(fit)[tr.samples["component"]]
    return E.PressExecution(seed, tr, True, "success", {"peak_force": 30.0}, {"seed": seed},
                            float(d.parts["site1"][0, 2]), (18.0, 9.0), d.t - d.t[0],
                            np.abs(d.wrench[:, 2]), stage)


def test_attractors_of_the_demos_lie_below_the_board_while_pressing(press_fit):
    paper = E.paper_attractors(press_fit)
    model = E.model_attractors(press_fit)
    assert len(paper) == len(model) == len(press_fit.demos)
    for d, yp, ym in zip(press_fit.demos, paper, model, strict=True):
        assert yp.shape == ym.shape == d.pose.shape
        top = d.parts["site1"][0, 2]
        for a, b in E.press_intervals(d.t, d.wrench[:, 2]):
            sl = slice(a, b + 1)
            tip = E.fingertip_height(d.pose[sl, 2], top)
            # eq. 5: the attractor is below the pose by about f / K while pushing
            assert np.median(E.fingertip_height(ym[sl, 2], top)) < np.median(tip) - 1e-3
            assert np.median(E.fingertip_height(yp[sl, 2], top)) < np.median(tip) - 0.02


def test_press_table_and_fig3(press_fit):
    data = E.Fig3Data(press_fit, 0, E.model_attractors(press_fit), E.paper_attractors(press_fit),
                      [_fake_execution(press_fit)])
    table = E.press_table(data)
    assert list(table.index.names) == ["source", "press"]
    sources = table.index.get_level_values("source").unique()
    assert [f"demo {m}" for m in range(len(press_fit.demos))] + ["seed 5"] == list(sources)
    # every demonstration presses twice, above the breakaway
    for m in range(len(press_fit.demos)):
        rows = table.loc[f"demo {m}"]
        assert len(rows) == 2
        assert (rows["peak f_z [N]"] > rows["needed [N]"]).all()
        assert (rows["attractor below pose [mm]"] > 0).all()
    # the fake execution is demo 1: same presses as demo 1
    np.testing.assert_allclose(table.loc["seed 5"]["peak f_z [N]"],
                               table.loc["demo 1"]["peak f_z [N]"])
    assert "board peak [N]" in table.columns
    fig = E.fig3(data)
    assert len(fig.axes) == 2
    plt.close(fig)
    with pytest.raises(ValueError, match="no execution with seed"):
        data.execution(99)


def test_fig3_input_errors(press_fit):
    with pytest.raises(ValueError, match="at least one seed"):
        E.fig3_data([])
    with pytest.raises(ValueError, match="non-negative"):
        E.execute_press_pcb(-1, press_fit)
    other = E.SkillFit("insert_shaft", press_fit.model, press_fit.demos)
    with pytest.raises(ValueError, match="press_pcb"):
        E.execute_press_pcb(3, other)
    with pytest.raises(ValueError, match="demo must be"):
        E._demo_index(press_fit, 9)


# ------------------------------------------------------------------------------------------
# Fig. 8
# ------------------------------------------------------------------------------------------
def _synthetic_run(method, seed, skill="insert_shaft", ok=True, tremor=0.0, corner=False):
    """A straight 10 cm descent in a rotated frame, with optional 10 Hz ripple or a corner."""
    frame = pose_from([0.55, 0.01, 0.0], quat=quat_yaw(0.3))
    t = np.arange(0, 4, 0.01)
    local = np.zeros((len(t), 3))
    local[:, 2] = 0.25 - 0.025 * t
    if corner:  # a velocity step half way
        local[200:, 1] = 0.02 * (t[200:] - t[200])
    local[:, 1] += tremor * np.sin(2 * np.pi * 10.0 * t)
    world = local @ quat_to_matrix(frame[3:]).T + frame[:3]
    q = np.tile(pose_mul(frame, pose_from([0, 0, 0]))[3:], (len(t), 1))
    pose = np.concatenate([world, q], axis=1)
    tr = BaselineTrace(skill, method, seed, t, pose, pose.copy(), np.zeros((len(t), 6)), ok,
                       "success" if ok else "no_click", {"tip_radial_mm": 0.4}, {})
    return E.TrajectoryRun(skill, method, seed, "global", frame, tr)


def test_trajectory_metrics_see_corners_and_tremor():
    smooth = E.trajectory_metrics(_synthetic_run("ours", 1))
    shaky = E.trajectory_metrics(_synthetic_run("replay", 1, tremor=2e-4))
    cornered = E.trajectory_metrics(_synthetic_run("manual", 1, corner=True))
    assert smooth["path length [mm]"] == pytest.approx(1e3 * 0.025 * 3.99, rel=1e-6)
    assert smooth["set-point peak acc. [m/s^2]"] < 1e-9
    assert smooth["set-point tremor [mm/s]"] < 1e-3
    # 10 Hz ripple of 0.2 mm: velocity amplitude 2 pi 10 0.2 = 12.6 mm/s, RMS 8.9 mm/s
    assert shaky["set-point tremor [mm/s]"] == pytest.approx(2 * np.pi * 10 * 0.2 / np.sqrt(2),
                                                             rel=0.1)
    # a 20 mm/s step within one 10 ms sample: 2 m/s^2
    assert cornered["set-point peak acc. [m/s^2]"] == pytest.approx(2.0, rel=1e-6)
    assert cornered["set-point tremor [mm/s]"] < shaky["set-point tremor [mm/s]"]
    assert smooth["method"] == "ours" and shaky["method"] == "demo-replay"
    end = _synthetic_run("ours", 1).local()[-1] + [0.003, 0.004, 0.0]
    assert E.trajectory_metrics(_synthetic_run("ours", 1), end)["final offset [mm]"] == \
        pytest.approx(5.0)


def test_run_local_frame_and_errors():
    r = _synthetic_run("ours", 2)
    loc = r.local()
    np.testing.assert_allclose(loc[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(loc[0, 2], 0.25)
    with pytest.raises(ValueError, match="which"):
        r.local("velocity")
    short = _synthetic_run("ours", 2)
    short.trace.t = short.trace.t[:10]
    with pytest.raises(ValueError, match="samples"):
        E.trajectory_metrics(short)


def test_band_rms_errors():
    with pytest.raises(ValueError, match="band"):
        E.band_rms(np.zeros((100, 3)), 0.01, (8.0, 60.0))
    with pytest.raises(ValueError, match="30 samples"):
        E.band_rms(np.zeros((10, 3)), 0.01, (8.0, 12.0))
    lo, hi = E.tremor_band()
    assert 0 < lo < hi < 50


def test_fig8_table_summary_and_figures(monkeypatch):
    runs = [_synthetic_run(m, s, skill, ok=(m != "replay"), tremor=2e-4 if m == "replay" else 0,
                           corner=(m == "manual"))
            for skill in ("insert_shaft", "slide_peg") for m in E.FIG8_METHODS for s in (1, 2)]
    for r in runs:
        if r.skill == "slide_peg":
            r.trace.metrics = {"peg_radial_mm": 0.3}
    table = E.fig8_table(runs)
    assert len(table) == len(runs)
    assert {"final offset [mm]", "set-point tremor [mm/s]", "tip_radial_mm",
            "peg_radial_mm"} <= set(table.columns)
    summary = E.fig8_summary(table)
    assert summary.loc[("insert_shaft", "demo-replay"), "successes"] == 0
    assert summary.loc[("insert_shaft", "demo-replay"), "failures"] == "no_click x2"
    assert summary.loc[("slide_peg", "ours"), "successes"] == 2
    assert summary.loc[("slide_peg", "ours"), "failures"] == "-"
    fig = E.fig8(runs)
    assert len(fig.axes) == 6
    plt.close(fig)
    fig = E.fig8_speed(runs, seed=2)
    assert len(fig.axes) == 2
    plt.close(fig)
    with pytest.raises(ValueError, match="no run"):
        E.fig8_speed(runs, seed=7)
    with pytest.raises(ValueError, match="no runs"):
        E.fig8([])


def test_run_fig8_input_errors():
    with pytest.raises(ValueError, match="at least one seed"):
        E.run_fig8([])
    with pytest.raises(ValueError, match="unknown skill"):
        E.run_fig8([1], skills=["fly"])
    with pytest.raises(ValueError, match="unknown method"):
        E.run_fig8([1], methods=["magic"])
    with pytest.raises(ValueError, match="no program"):
        E.run_fig8([1], skills=["press_pcb"], methods=["manual"])


def test_run_fig8_one_real_trial_in_the_task_frame():
    """One real manual trial of slide_peg: the run carries the scene's task frame, and in that
    frame the trial ends where the demonstrations ended (within a few mm)."""
    from lfd.sim.tasks import make

    (run,) = E.run_fig8([11], skills=["slide_peg"], methods=["manual"])
    assert run.frame_name == "object"
    np.testing.assert_allclose(run.frame, make("slide_peg", 11).frames()["object"])
    assert run.trace.pose.shape[1] == 7 and len(run.trace.t) > 100
    assert isinstance(run.success, bool) and run.reason
    m = E.trajectory_metrics(run, np.mean([d[-1] for d in E.demo_trajectories("slide_peg")],
                                          axis=0))
    assert m["final offset [mm]"] < 10.0


def test_speed_dips_count_slow_downs():
    run = _synthetic_run("ours", 3)
    assert E.trajectory_metrics(run)["set-point speed dips"] == 0
    # a reference that nearly stops 4 times: speed 25 mm/s modulated down to ~0
    t = run.trace.t
    s = 0.0125 * (t - np.sin(2 * np.pi * 1.0 * t) / (2 * np.pi * 1.0))  # speed 12.5(1 - cos)
    local = np.zeros((len(t), 3))
    local[:, 2] = 0.25 - s
    world = local @ quat_to_matrix(run.frame[3:]).T + run.frame[:3]
    run.trace.target = np.concatenate([world, run.trace.target[:, 3:]], axis=1)
    assert E.trajectory_metrics(run)["set-point speed dips"] == 3  # interior minima at 1, 2, 3 s
