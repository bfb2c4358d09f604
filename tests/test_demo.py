"""lfd.demo: the multi-modal demonstration (paper eq. 4), its files, and their checks."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from lfd.demo import CSV_COLUMNS, Demo, DemoFormatError, load_demos
from lfd.io import FormatError, save_archive
from lfd.manifolds import quat_exp, quat_mul

T = 20


def _demo(seed: int = 0, T: int = T) -> Demo:
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.01
    pose = np.zeros((T, 7))
    pose[:, :3] = rng.normal(size=(T, 3))
    pose[:, 3:] = quat_exp(rng.normal(size=(T, 3)))
    part = np.zeros((T, 7))
    part[:, :3] = [0.5, 0.0, 0.1]
    part[:, 3] = 1.0
    return Demo(
        t,
        pose,
        rng.normal(size=(T, 6)),
        rng.normal(size=(T, 6)),
        rng.normal(size=(T, 6)),
        parts={"object": part, "global": part.copy()},
        gripper=np.linspace(0.08, 0.02, T),
        stage=np.repeat(np.arange(4), T // 4),
        meta={"skill": "insert_shaft", "seed": np.int64(3), "K": np.eye(2)},
        extras={"hand_pose": pose.copy(), "hand_stiffness": np.tile(np.eye(6), (T, 1, 1))},
    )


def _arrays(demo: Demo) -> dict[str, np.ndarray]:
    a = {"t": demo.t, "pose": demo.pose, "twist": demo.twist, "accel": demo.accel,
         "wrench": demo.wrench, "gripper": demo.gripper, "stage": demo.stage}
    for k, v in demo.parts.items():
        a[f"part:{k}"] = v
    for k, v in demo.extras.items():
        a[f"extra:{k}"] = v
    return a


def _write(path, arrays, meta=None):
    save_archive(path, "lfd.demo", 1, arrays, {"user": meta or {}})
    return path


# --------------------------------------------------------------------------------------------
def test_round_trip_is_exact(tmp_path):
    d = _demo()
    path = d.save(tmp_path / "d")
    assert path.suffix == ".npz"
    e = Demo.load(path)
    for name in ("t", "pose", "twist", "accel", "wrench", "gripper", "stage"):
        np.testing.assert_array_equal(getattr(e, name), getattr(d, name))
    assert set(e.parts) == {"object", "global"}
    np.testing.assert_array_equal(e.parts["object"], d.parts["object"])
    assert set(e.extras) == {"hand_pose", "hand_stiffness"}
    assert e.extras["hand_stiffness"].shape == (T, 6, 6)
    assert e.meta == {"skill": "insert_shaft", "seed": 3, "K": [[1.0, 0.0], [0.0, 1.0]]}
    assert e.stage.dtype == np.int64
    assert e.T == T and e.dt == pytest.approx(0.01) and e.skill == "insert_shaft"


def test_optional_fields_may_be_absent(tmp_path):
    d = _demo()
    a = _arrays(d)
    for k in ("gripper", "stage", "part:object", "part:global", "extra:hand_pose",
              "extra:hand_stiffness"):
        del a[k]
    e = Demo.load(_write(tmp_path / "min.npz", a))
    assert e.gripper is None and e.stage is None and e.parts == {} and e.extras == {}


def test_load_demos_reads_a_directory_sorted(tmp_path):
    for i in (2, 0, 1):
        _demo(i).save(tmp_path / f"demo_{i:03d}.npz")
    (tmp_path / "notes.txt").write_text("not a demo")
    demos = load_demos(tmp_path)
    assert len(demos) == 3
    np.testing.assert_array_equal(demos[1].pose, _demo(1).pose)
    assert len(load_demos(tmp_path / "demo_002.npz")) == 1


def test_load_demos_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no demonstrations"):
        load_demos(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_demos(tmp_path / "nope")


@pytest.mark.parametrize("field", ["t", "pose", "twist", "accel", "wrench"])
def test_missing_field_is_refused_by_name(tmp_path, field):
    a = _arrays(_demo())
    del a[field]
    with pytest.raises(DemoFormatError, match=f"missing field.*'{field}'"):
        Demo.load(_write(tmp_path / "m.npz", a))


@pytest.mark.parametrize(
    "field, bad",
    [
        ("pose", np.zeros((T, 6))),
        ("twist", np.zeros((T - 1, 6))),
        ("accel", np.zeros(T)),
        ("wrench", np.zeros((T, 6, 1))),
        ("gripper", np.zeros((T, 2))),
        ("part:object", np.zeros((T, 3))),
        ("extra:hand_pose", np.zeros((T + 1, 7))),
    ],
)
def test_wrong_shape_is_refused_by_name(tmp_path, field, bad):
    a = _arrays(_demo())
    a[field] = bad
    name = field.split(":", 1)[-1]
    with pytest.raises(DemoFormatError, match=f"{name}.*shape"):
        Demo.load(_write(tmp_path / "s.npz", a))


@pytest.mark.parametrize("field", ["twist", "accel", "wrench", "pose", "part:global",
                                   "gripper", "extra:hand_pose"])
def test_nan_is_refused_with_field_and_row(tmp_path, field):
    a = {k: v.copy() for k, v in _arrays(_demo()).items()}
    if a[field].ndim == 1:
        a[field][7] = np.nan
    else:
        a[field][7, 1] = np.inf if field == "wrench" else np.nan
    name = field.split(":", 1)[-1]
    with pytest.raises(DemoFormatError, match=f"{name}.*NaN or inf at row 7"):
        Demo.load(_write(tmp_path / "n.npz", a))


@pytest.mark.parametrize("field", ["pose", "part:object"])
def test_non_unit_quaternion_is_refused_with_row(tmp_path, field):
    a = {k: v.copy() for k, v in _arrays(_demo()).items()}
    a[field][11, 3:] *= 1.01
    name = field.split(":", 1)[-1]
    with pytest.raises(DemoFormatError, match=f"{name}.*non-unit quaternion at row 11"):
        Demo.load(_write(tmp_path / "q.npz", a))


def test_tiny_quaternion_rounding_is_accepted(tmp_path):
    a = {k: v.copy() for k, v in _arrays(_demo()).items()}
    a["pose"][4, 3:] *= 1 + 1e-9
    Demo.load(_write(tmp_path / "ok.npz", a))


@pytest.mark.parametrize("row, value", [(5, 0.04), (6, 0.05), (19, 0.0)])
def test_time_not_increasing_is_refused_with_row(tmp_path, row, value):
    a = {k: v.copy() for k, v in _arrays(_demo()).items()}
    a["t"][row] = value
    with pytest.raises(DemoFormatError, match=f"'t' is not strictly increasing at row {row}"):
        Demo.load(_write(tmp_path / "t.npz", a))


def test_time_nan_and_too_short_are_refused(tmp_path):
    a = {k: v.copy() for k, v in _arrays(_demo()).items()}
    a["t"][3] = np.nan
    with pytest.raises(DemoFormatError, match="'t' is not finite at row 3"):
        Demo.load(_write(tmp_path / "tn.npz", a))
    with pytest.raises(DemoFormatError, match="'t' must be 1-D with >= 2 steps"):
        Demo(np.zeros(1), np.zeros((1, 7)), np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6)))


def test_stage_must_be_integers(tmp_path):
    a = _arrays(_demo())
    a["stage"] = a["stage"].astype(float)
    with pytest.raises(DemoFormatError, match="'stage' must be"):
        Demo.load(_write(tmp_path / "st.npz", a))


def test_other_archive_kind_is_refused(tmp_path):
    path = tmp_path / "model.npz"
    save_archive(path, "lfd.tphsmm", 1, {"x": np.zeros(3)})
    with pytest.raises(FormatError, match="not a 'lfd.demo' archive"):
        Demo.load(path)


def test_a_bad_file_in_a_directory_loads_nothing_and_names_it(tmp_path):
    _demo(0).save(tmp_path / "demo_000.npz")
    a = {k: v.copy() for k, v in _arrays(_demo(1)).items()}
    a["wrench"][2, 0] = np.nan
    _write(tmp_path / "demo_001.npz", a)
    _demo(2).save(tmp_path / "demo_002.npz")
    with pytest.raises(DemoFormatError, match=r"demo_001\.npz.*'wrench'.*row 2"):
        load_demos(tmp_path)


def test_constructor_validates_and_names_field():
    d = _demo()
    with pytest.raises(DemoFormatError, match="'twist' has shape"):
        Demo(d.t, d.pose, d.twist[:, :3], d.accel, d.wrench)
    with pytest.raises(DemoFormatError, match="extras\\['x'\\]"):
        Demo(d.t, d.pose, d.twist, d.accel, d.wrench, extras={"x": np.zeros(T - 2)})


# --------------------------------------------------------------------------------------------
# CSV: a user's own recording
# --------------------------------------------------------------------------------------------
def _user_recording(T=50, twist=False, with_part=True):
    """A pure translation at constant velocity plus a constant-rate rotation about z."""
    t = np.arange(T) * 0.01
    v = np.array([0.1, -0.05, 0.02])
    w = 0.5
    pos = np.array([0.4, 0.0, 0.3]) + t[:, None] * v
    quat = quat_mul(quat_exp(np.outer(t, [0.0, 0.0, w])), np.array([0.0, 1.0, 0.0, 0.0]))
    header = ["t"] + CSV_COLUMNS["pose"] + CSV_COLUMNS["wrench"]
    rows = [np.concatenate([[t[i]], pos[i], quat[i], [0, 0, -5.0 * (i > 25), 0, 0, 0]])
            for i in range(T)]
    if twist:
        header += CSV_COLUMNS["twist"]
        rows = [np.concatenate([r, v, [0, 0, w]]) for r in rows]
    if with_part:
        header += [f"hole.{s}" for s in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        rows = [np.concatenate([r, [0.5, 0.1, 0.0, 1, 0, 0, 0]]) for r in rows]
    header += ["gripper", "stage"]
    rows = [np.concatenate([r, [0.02, int(i > 25)]]) for i, r in enumerate(rows)]
    return header, rows, v, w


def _write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(header)
        for r in rows:
            wr.writerow([repr(float(x)) for x in r])
    return path


def test_csv_estimates_twist_and_accel(tmp_path):
    header, rows, v, w = _user_recording()
    d = load_demos(_write_csv(tmp_path / "rec.csv", header, rows))[0]
    assert d.T == 50 and set(d.parts) == {"hole"}
    np.testing.assert_allclose(d.twist[:, :3], np.tile(v, (50, 1)), atol=1e-9)
    np.testing.assert_allclose(d.twist[:, 3:], np.tile([0, 0, 0.5], (50, 1)), atol=1e-6)
    np.testing.assert_allclose(d.accel, 0.0, atol=1e-5)
    assert d.wrench[30, 2] == -5.0
    np.testing.assert_array_equal(d.stage[24:28], [0, 0, 1, 1])
    assert d.stage.dtype == np.int64 and d.gripper[0] == 0.02
    assert d.meta["source"].endswith("rec.csv")


def test_csv_with_twist_keeps_the_given_twist(tmp_path):
    header, rows, v, w = _user_recording(twist=True, with_part=False)
    d = Demo.load(_write_csv(tmp_path / "rec.csv", header, rows))
    np.testing.assert_array_equal(d.twist[:, :3], np.tile(v, (50, 1)))
    assert d.parts == {}


def test_csv_missing_wrench_is_refused(tmp_path):
    header, rows, _, _ = _user_recording()
    keep = [i for i, h in enumerate(header) if h not in CSV_COLUMNS["wrench"]]
    path = _write_csv(tmp_path / "rec.csv", [header[i] for i in keep],
                      [r[keep] for r in rows])
    with pytest.raises(DemoFormatError, match="'wrench' is missing column"):
        Demo.load(path)


def test_csv_partial_part_is_refused(tmp_path):
    header, rows, _, _ = _user_recording()
    keep = [i for i, h in enumerate(header) if h != "hole.qz"]
    path = _write_csv(tmp_path / "rec.csv", [header[i] for i in keep], [r[keep] for r in rows])
    with pytest.raises(DemoFormatError, match=r"parts\['hole'\].*hole\.qz"):
        Demo.load(path)


def test_csv_bad_cells_are_refused_with_field_and_row(tmp_path):
    header, rows, _, _ = _user_recording()
    path = _write_csv(tmp_path / "rec.csv", header, rows)
    lines = path.read_text().splitlines()
    cells = lines[1 + 9].split(",")
    cells[header.index("fy")] = "oops"
    lines[1 + 9] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DemoFormatError, match="'fy' is not a number at row 9"):
        Demo.load(path)
    lines = _write_csv(tmp_path / "r2.csv", header, rows).read_text().splitlines()
    lines[1 + 4] = ",".join(lines[1 + 4].split(",")[:-1])
    (tmp_path / "r2.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DemoFormatError, match="row 4 has"):
        Demo.load(tmp_path / "r2.csv")


def test_csv_nan_and_unnormalised_quaternion_are_refused(tmp_path):
    header, rows, _, _ = _user_recording()
    rows = [r.copy() for r in rows]
    rows[12][header.index("fz")] = np.nan
    with pytest.raises(DemoFormatError, match="'wrench'.*row 12"):
        Demo.load(_write_csv(tmp_path / "a.csv", header, rows))
    header, rows, _, _ = _user_recording()
    rows = [r.copy() for r in rows]
    rows[3][header.index("qw")] += 0.1
    with pytest.raises(DemoFormatError, match="'pose'.*non-unit quaternion at row 3"):
        Demo.load(_write_csv(tmp_path / "b.csv", header, rows))


def test_csv_time_and_stage_checks(tmp_path):
    header, rows, _, _ = _user_recording()
    rows = [r.copy() for r in rows]
    rows[8][0] = rows[7][0]
    with pytest.raises(DemoFormatError, match="'t' is not strictly increasing at row 8"):
        Demo.load(_write_csv(tmp_path / "a.csv", header, rows))
    header, rows, _, _ = _user_recording()
    rows = [r.copy() for r in rows]
    rows[2][header.index("stage")] = 0.5
    with pytest.raises(DemoFormatError, match="'stage' must hold integers"):
        Demo.load(_write_csv(tmp_path / "b.csv", header, rows))
    no_t = [h for h in header if h != "t"]
    with pytest.raises(DemoFormatError, match="'t'.*missing"):
        Demo.load(_write_csv(tmp_path / "c.csv", no_t, [r[1:] for r in rows]))


def test_csv_empty_files_are_refused(tmp_path):
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(DemoFormatError, match="empty file"):
        Demo.load(tmp_path / "e.csv")
    (tmp_path / "h.csv").write_text("t,x,y,z,qw,qx,qy,qz,fx,fy,fz,tx,ty,tz\n")
    with pytest.raises(DemoFormatError, match="no data rows"):
        Demo.load(tmp_path / "h.csv")
    (tmp_path / "d.csv").write_text("t,t\n0,1\n")
    with pytest.raises(DemoFormatError, match="duplicate column"):
        Demo.load(tmp_path / "d.csv")


def test_a_saved_csv_demo_round_trips_as_npz(tmp_path):
    header, rows, _, _ = _user_recording()
    d = Demo.load(_write_csv(tmp_path / "rec.csv", header, rows))
    e = Demo.load(d.save(tmp_path / "rec.npz"))
    np.testing.assert_array_equal(e.accel, d.accel)
    np.testing.assert_array_equal(e.parts["hole"], d.parts["hole"])
