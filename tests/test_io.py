"""lfd.io: the versioned, pickle-free archive format."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest

import lfd
from lfd.io import (
    META_KEY,
    ArchiveNotFoundError,
    FormatError,
    json_ready,
    load_archive,
    save_archive,
)


def _arrays():
    return {
        "x": np.arange(12.0).reshape(3, 4),
        "i": np.array([1, 2, 3], dtype=np.int64),
        "b": np.array([True, False]),
        "s": np.array(["gear", "shaft"]),
        "inf": np.array([-np.inf, 0.0, np.inf]),
        "part:gear": np.eye(3),
        "scalar": np.float64(2.5),
    }


def test_round_trip_is_exact(tmp_path):
    path = tmp_path / "a.npz"
    arrays = _arrays()
    out = save_archive(path, "lfd.test", 3, arrays, {"user": {"seed": np.int64(7)}, "name": "x"})
    assert out == path and path.exists()
    got, meta = load_archive(path, "lfd.test", [3])
    assert set(got) == set(arrays)
    for k, v in arrays.items():
        np.testing.assert_array_equal(got[k], v)
        assert got[k].dtype == np.asarray(v).dtype
    assert meta["format"] == "lfd.test" and meta["version"] == 3
    assert meta["lfd_version"] == lfd.__version__
    assert "T" in meta["created"] and meta["user"] == {"seed": 7} and meta["name"] == "x"


def test_meta_is_json_inside_the_archive_and_no_pickle(tmp_path):
    path = save_archive(tmp_path / "a.npz", "lfd.test", 1, {"x": np.ones(2)}, {"k": 1})
    with zipfile.ZipFile(path) as z:
        assert sorted(z.namelist()) == sorted([f"{META_KEY}.npy", "x.npy"])
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz[META_KEY][()]))
    assert meta["format"] == "lfd.test" and meta["k"] == 1


def test_path_is_used_exactly(tmp_path):
    path = tmp_path / "model.lfd"
    save_archive(path, "lfd.test", 1, {"x": np.ones(1)}, {})
    assert path.exists() and not (tmp_path / "model.lfd.npz").exists()
    load_archive(path, "lfd.test", (1,))


def test_wrong_kind_is_refused(tmp_path):
    path = save_archive(tmp_path / "a.npz", "lfd.demo", 1, {"x": np.ones(1)}, {})
    with pytest.raises(FormatError, match="'lfd.demo' archive, not a 'lfd.tphsmm'"):
        load_archive(path, "lfd.tphsmm", [1])


def test_newer_version_is_refused_with_a_hint(tmp_path):
    path = save_archive(tmp_path / "a.npz", "lfd.test", 2, {"x": np.ones(1)}, {})
    with pytest.raises(FormatError, match=r"newer lfd\?.*supports versions \[1\]"):
        load_archive(path, "lfd.test", [1])


def test_older_version_is_refused(tmp_path):
    path = save_archive(tmp_path / "a.npz", "lfd.test", 1, {"x": np.ones(1)}, {})
    with pytest.raises(FormatError, match=r"supports versions \[2, 3\]"):
        load_archive(path, "lfd.test", [3, 2])


def test_missing_file(tmp_path):
    with pytest.raises(ArchiveNotFoundError, match="no such file") as e:
        load_archive(tmp_path / "nope.npz", "lfd.test", [1])
    assert isinstance(e.value, FileNotFoundError) and isinstance(e.value, ValueError)


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", "not an .npz"),
        (b"hello, this is not a zip file", "not an .npz"),
        (None, "single .npy"),
        ("truncated", "corrupt or truncated"),
        ("flipped", "corrupt or truncated"),
        ("nometa", "no '__meta__' entry"),
        ("badjson", "corrupt metadata"),
    ],
)
def test_corrupt_files_are_refused(tmp_path, content, match):
    good = save_archive(tmp_path / "good.npz", "lfd.test", 1, {"x": np.arange(1000.0)}, {})
    bad = tmp_path / "bad.npz"
    data = good.read_bytes()
    if content is None:
        np.save(tmp_path / "x.npy", np.arange(3))
        os.replace(tmp_path / "x.npy", bad)
    elif content == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif content == "flipped":
        b = bytearray(data)
        for i in range(60, 90):
            b[i] ^= 0xFF
        bad.write_bytes(bytes(b))
    elif content == "nometa":
        np.savez(bad, x=np.ones(2))
    elif content == "badjson":
        with open(bad, "wb") as f:
            np.savez(f, x=np.ones(2), **{META_KEY: np.array("{not json")})
    else:
        bad.write_bytes(content)
    with pytest.raises(FormatError, match=match):
        load_archive(bad, "lfd.test", [1])


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(FormatError, match="directory"):
        load_archive(tmp_path, "lfd.test", [1])


def test_bad_arguments_are_refused(tmp_path):
    p = tmp_path / "a.npz"
    with pytest.raises(ValueError, match="kind"):
        save_archive(p, "", 1, {}, {})
    with pytest.raises(ValueError, match="version"):
        save_archive(p, "k", 0, {}, {})
    with pytest.raises(ValueError, match="version"):
        save_archive(p, "k", True, {}, {})
    with pytest.raises(ValueError, match="reserved"):
        save_archive(p, "k", 1, {}, {"version": 2})
    with pytest.raises(ValueError, match="reserved"):
        save_archive(p, "k", 1, {META_KEY: np.ones(1)}, {})
    with pytest.raises(ValueError, match="needs pickle"):
        save_archive(p, "k", 1, {"o": np.array([{}, 1], dtype=object)}, {})
    with pytest.raises(ValueError, match="JSON"):
        save_archive(p, "k", 1, {}, {"a": np.ones(3)})
    with pytest.raises(ValueError, match="JSON"):
        save_archive(p, "k", 1, {}, {"nan": float("nan")})
    with pytest.raises(FileNotFoundError):
        save_archive(tmp_path / "no" / "dir" / "a.npz", "k", 1, {}, {})
    assert not p.exists()
    with pytest.raises(ValueError, match="supported_versions"):
        load_archive(p, "k", [])


def test_atomic_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    path = save_archive(tmp_path / "a.npz", "lfd.test", 1, {"x": np.ones(3)}, {"gen": 1})
    before = path.read_bytes()

    def exploding_savez(f, **arrays):
        f.write(b"PK\x03\x04 half a file")
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez_compressed", exploding_savez)
    with pytest.raises(RuntimeError, match="disk full"):
        save_archive(path, "lfd.test", 1, {"x": np.zeros(3)}, {"gen": 2})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]
    _, meta = load_archive(path, "lfd.test", [1])
    assert meta["gen"] == 1


def test_overwrite_replaces_and_respects_umask(tmp_path):
    path = save_archive(tmp_path / "a.npz", "lfd.test", 1, {"x": np.ones(3)}, {"gen": 1})
    save_archive(path, "lfd.test", 1, {"x": np.zeros(3)}, {"gen": 2})
    arrays, meta = load_archive(path, "lfd.test", [1])
    assert meta["gen"] == 2 and not arrays["x"].any()
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]


def test_json_ready_makes_numpy_values_plain():
    import json

    x = {"a": np.bool_(True), 1: (np.int64(3), np.float32(0.5)), "c": np.arange(3.0),
         "d": [np.float64(0.1), "s", None]}
    y = json_ready(x)
    assert y == {"a": True, "1": [3, 0.5], "c": [0.0, 1.0, 2.0], "d": [0.1, "s", None]}
    assert type(y["a"]) is bool and type(y["1"][0]) is int and type(y["d"][0]) is float
    assert json.loads(json.dumps(y)) == y
