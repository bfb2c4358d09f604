"""The plant levels: a simulated robot that is not the controller's model (issue 13;
lfd.sim.tasks.params.PLANT, lfd.sim.robot.JointFriction, lfd.sim.tasks.common.plant_draws /
apply_plant, the controller's friction feed-forward, lfd.sim.tracking)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from lfd.cli import main
from lfd.eval.methods import get_method
from lfd.eval.trials import run_trials, trial_seed
from lfd.sim.robot import JOINT_FRICTION, Q_HOME, JointFriction, PinocchioPanda
from lfd.sim.tasks import make
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import plant_draws


def test_levels_are_named_with_sources():
    assert list(P.PLANT)[:3] == ["ideal", "identified", "identified2x"]
    assert P.DEFAULT_PLANT in P.PLANT
    assert P.PLANT["ideal"].ideal and not P.PLANT["ideal"].payload_model
    for lv in P.PLANT.values():
        assert lv.source
    idf, x2 = P.PLANT["identified"], P.PLANT["identified2x"]
    assert not idf.ideal and idf.friction_scale == 1.0 and x2.friction_scale == 2.0
    assert x2.compensation == idf.compensation  # the controller's model is not doubled
    with pytest.raises(ValueError, match="unknown plant level 'real'.*ideal, identified"):
        P.plant_level("real")


def test_friction_is_the_closed_form_of_gaz_et_al():
    rng = np.random.default_rng(0)
    f = JointFriction()
    p1, p2, p3 = JOINT_FRICTION
    for qd in (np.zeros(7), rng.normal(0, 0.5, 7), np.full(7, 10.0), np.full(7, -10.0)):
        closed = p1 / (1 + np.exp(-p2 * (qd + p3))) - p1 / (1 + np.exp(-p2 * p3))
        np.testing.assert_allclose(f(qd), closed, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(f(np.zeros(7)), 0.0, atol=1e-15)  # no friction at rest
    c = f.coulomb()
    np.testing.assert_allclose(f(np.full(7, 50.0)), c[0], rtol=1e-9)
    np.testing.assert_allclose(-f(np.full(7, -50.0)), c[1], rtol=1e-9)
    assert np.all((c > 0.1) & (c < 0.8))  # Coulomb levels of the published phi1 0.3-1.3 Nm
    qd = rng.normal(0, 0.3, 7)
    np.testing.assert_allclose(JointFriction(scale=2.0)(qd), 2.0 * f(qd).copy(), rtol=1e-13)
    with pytest.raises(ValueError, match="scale"):
        JointFriction(scale=-1.0)


def test_draws_are_deterministic_and_common_across_levels():
    idf = P.PLANT["identified"]
    a, b = plant_draws(12345, idf), plant_draws(12345, idf)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c = plant_draws(12346, idf)
    assert not np.allclose(a["mass"], c["mass"])
    x2 = plant_draws(12345, P.PLANT["identified2x"])
    for k in a:  # same sigmas, same stream: the same errors at both levels
        np.testing.assert_array_equal(a[k], x2[k])
    for k, v in plant_draws(12345, P.PLANT["ideal"]).items():
        assert np.all(v == 0.0), k


def test_payload_changes_the_controllers_gravity_only_by_its_weight():
    kin = PinocchioPanda()
    g0 = kin.gravity(Q_HOME)
    J = kin.jacobian(Q_HOME)
    kin.add_payload(0.5, [0.0, 0.0, 0.0])  # a point mass at the TCP
    np.testing.assert_allclose(kin.gravity(Q_HOME) - g0, J[:3].T @ [0.0, 0.0, 0.5 * 9.81],
                               atol=1e-10)


def test_a_task_at_the_identified_level():
    t = make("insert_shaft", 5, plant="identified")
    m = t.model
    assert m.body_gravcomp[m.body("shaft").id] == 0.0  # the part weighs on the arm
    assert m.dof_frictionloss[m.joint("panda_joint4").dofadr[0]] > 0.0
    assert t.world.plant_friction is not None and t.world.controller.friction is not None
    assert t.info["plant"] == "identified" and t.info["payload_true"]["mass"] == 0.23
    assert t.info["payload_model"]["mass"] != 0.23
    ideal = make("insert_shaft", 5, plant="ideal")
    assert ideal.model.body_gravcomp[ideal.model.body("shaft").id] == 1.0
    assert ideal.world.plant_friction is None and ideal.world.controller.friction is None
    # the scene's own draws do not depend on the plant level
    assert {k: v for k, v in ideal.info.items() if not k.startswith(("plant", "payload"))} == \
        {k: v for k, v in t.info.items() if not k.startswith(("plant", "payload"))}


#: Recorded on main at 5d1541f (before the plant levels), on this environment.lock: a full
#: seeded trial of each skill, sha256 of the final qpos and qvel bytes.
RECORDED = {
    ("insert_shaft", "manual"):
        "3e3781b200a977d1d31d12aaebefe20f5c31f39e1f380baf88751fafba26645c",
    ("press_pcb", "oracle"):
        "a509b36b288ba295aa1feb2bef29694ddf0ad744510eaf4e6813b0408a1f554a",
}


def _final_state(skill, method, **kw):
    seed = trial_seed(3, 0)
    task = make(skill, seed, **kw)
    get_method(method)(task, seed)
    task.run()
    d = task.world.data
    return hashlib.sha256(np.ascontiguousarray(d.qpos).tobytes()
                          + np.ascontiguousarray(d.qvel).tobytes()).hexdigest()


@pytest.mark.parametrize("skill,method", sorted(RECORDED))
def test_ideal_is_bit_identical_to_before(skill, method):
    """The ``ideal`` plant is the simulation before the plant levels bit for bit (a whole
    trial, against the state recorded on main)."""
    assert _final_state(skill, method, plant="ideal") == RECORDED[(skill, method)]


def test_trials_record_the_plant(tmp_path):
    out = tmp_path / "f.csv"
    rows, recs = run_trials(["pick_shaft"], ["oracle"], 1, seed=3, out_csv=str(out),
                            progress=False, plant="identified")
    assert rows[0]["plant"] == "identified" and recs[0]["plant"] == "identified"
    header = out.read_text().splitlines()[0].split(",")
    assert "plant" in header
    trials = (tmp_path / "f.trials.csv").read_text().splitlines()
    assert "plant" in trials[0].split(",") and ",identified," in trials[1]


def test_cli_rejects_an_unknown_plant(capsys):
    code = main(["evaluate", "--skills", "pick_shaft", "--methods", "oracle", "--plant", "real"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--plant" in err and "'real'" in err and "identified2x" in err


def test_tracking_error_grows_with_the_plants_friction():
    from lfd.sim.tracking import tracking_error

    kw = {"move_s": 1.0, "hold_s": 1.0, "press_s": 0.5, "window_s": 0.3}
    ideal = tracking_error("ideal", 3, **kw)
    idf = tracking_error("identified", 3, **kw)
    assert ideal["free_mm"] < 0.1 and abs(ideal["contact_force_mm"]) < 0.1
    assert idf["free_mm"] > 10 * ideal["free_mm"] and idf["plant"] == "identified"


def test_a_sweep_records_the_plant(tmp_path):
    import json

    from lfd.eval.sweeps import run_sweep

    _, rows = run_sweep("unit", ["pick_shaft"], ["oracle"], 1, seed=3, n_jobs=1,
                        progress=False, results_dir=tmp_path, plant="identified2x")
    meta = json.loads((tmp_path / "unit.json").read_text())
    assert meta["plant"] == "identified2x" and "--plant identified2x" in meta["command"]
    assert rows[0]["plant"] == "identified2x"
    _, rows = run_sweep("unit", ["pick_shaft"], ["oracle"], 1, seed=3, n_jobs=1,
                        progress=False, results_dir=tmp_path)  # the default: not on the line
    meta = json.loads((tmp_path / "unit.json").read_text())
    assert meta["plant"] == P.DEFAULT_PLANT and "--plant" not in meta["command"]


def test_the_default_plant_is_identified_and_the_demos_are_recorded_on_the_ideal_one():
    assert P.DEFAULT_PLANT == "identified" and make("pick_shaft", 3).plant.name == "identified"
    assert P.RECORDING_PLANT == "ideal"


def test_tracking_integral_is_an_option_off_by_default():
    from lfd.eval.methods import METHODS
    from lfd.execution import ExecutionConfig

    assert ExecutionConfig().tracking_integral == 0.0
    with pytest.raises(ValueError, match="tracking_integral"):
        ExecutionConfig(tracking_integral=-1.0)
    assert "ours-track" in METHODS


def test_wrench_integral_options_are_checked():
    from lfd.execution import ExecutionConfig

    assert ExecutionConfig().wrench_integral > 0  # ours' default
    with pytest.raises(ValueError, match="wrench_integral_max"):
        ExecutionConfig(wrench_integral_max=(20.0,))
    with pytest.raises(ValueError, match="wrench_integral_max"):
        ExecutionConfig(wrench_integral_max=(20.0, float("nan")))
    with pytest.raises(ValueError, match="wrench_integral"):
        ExecutionConfig(wrench_integral=-1.0)


@pytest.mark.sim
def test_the_wrench_integral_removes_the_identified_plants_error():
    """press_pcb on the identified plant (tuning seed 3, trial 0): without the integral the
    second press misses the pins; with it the board is pressed, and the integral's wrench is
    what the model lacks, inside its bounds."""
    from lfd.eval.methods import COMPENSATION_CANDIDATES, run_skill_method
    from lfd.execution import ExecutionConfig

    out = {}
    for name, opts in (("ours", {}), ("ours-nowrench", COMPENSATION_CANDIDATES["ours-nowrench"])):
        task = make("press_pcb", trial_seed(3, 0), plant="identified")
        _, trace = run_skill_method("ours", task, ExecutionConfig(**opts))
        task.run()
        out[name] = (task.check()[:2], trace.meta.get("wrench_integral_u"))
    assert out["ours"][0] == (True, "success")
    assert out["ours-nowrench"][0][0] is False and out["ours-nowrench"][1] is None
    u = np.asarray(out["ours"][1])
    assert 0.5 < np.linalg.norm(u[:3]) <= 20.0 + 1e-9 and np.linalg.norm(u[3:]) <= 2.0 + 1e-9
