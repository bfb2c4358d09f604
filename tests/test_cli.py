"""The command line refuses wrong input before any work, as one line naming the option, with the
exit codes of ``lfd --help``; ``python -m lfd`` is the same command."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from lfd.cli import EXIT_CODES, CliError, checks, main

REPO = Path(__file__).resolve().parents[1]
DEMOS = REPO / "data" / "demos"


def run(argv, capsys):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_help_lists_commands_and_exit_codes(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0
    for name in ("evaluate", "run", "learn", "demos", "verify", "bench"):
        assert f"  {name} " in out
    for status in EXIT_CODES:
        assert f"  {status} " in out


def test_python_dash_m_lfd_is_the_command():
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-m", "lfd", "--version"], capture_output=True,
                         text=True, env=env, cwd=REPO, timeout=120)
    assert out.returncode == 0 and out.stdout.startswith("lfd ")


def test_unknown_command_is_one_line(capsys):
    code, _, err = run(["juggle"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "unknown command" in err


@pytest.mark.parametrize("argv, message", [
    (["run", "insert_shaft", "--method", "oracle", "--video", "x.avi"], "unsupported video"),
    (["run", "insert_shaft", "--method", "oracle", "--video", "nodir/a.mp4"],
     "directory nodir does not exist"),
    (["run", "insert_shaft", "--method", "replay", "--trace", "t.npz"],
     "--trace applies to the learned methods"),
    (["run", "insert_shaft", "--method", "oracle", "--skill-file", "s.npz"],
     "--skill-file applies to the learned methods"),
    (["run", "insert_shaft", "--seed", "-1"], "--seed must be a non-negative integer"),
    (["run", "insert_shaft", "--seed", "abc"], "argument --seed: invalid int value"),
    (["run", "juggle"], "unknown skill 'juggle'"),
    (["run", "insert_shaft", "--method", "nope"], "unknown method 'nope'"),
    (["learn", "insert_shaft", "--out", "nodir/x.npz"], "--out nodir/x.npz: directory nodir"),
    (["learn", "juggle"], "unknown skill 'juggle'"),
    (["run", "insert_shaft", "--perception", "gps"], "argument --perception: invalid choice"),
    (["evaluate", "--perception", "perfect"], "argument --perception: invalid choice"),
    (["sweep", "trials", "--name", "x", "--methods", "ours", "--perception", "x"],
     "argument --perception: invalid choice"),
    # a reported sweep needs a base seed drawn afresh, with its date; a tuning one says so
    (["sweep", "trials", "--name", "x", "--methods", "oracle", "--seed", "3000"],
     "--seed 3000 is a tuning seed"),
    (["sweep", "ablations", "--seed", "2021"], "--seed 2021 is a tuning seed"),
    (["sweep", "new-poses", "--seed", "123457"], "--seed-drawn YYYY-MM-DD (the date base seed"),
    (["sweep", "trials", "--name", "x", "--methods", "oracle", "--seed", "123457",
      "--seed-drawn", "22.12.2026"], "--seed-drawn: seed_drawn must be a date YYYY-MM-DD"),
    (["sweep", "trials", "--name", "x", "--methods", "oracle", "--seed", "123457",
      "--seed-drawn", "2999-01-01"], "is in the future"),
    (["sweep", "trials", "--name", "x", "--methods", "oracle", "--seed", "0", "--tuning",
      "--seed-drawn", "2026-12-22"], "--tuning and --seed-drawn exclude each other"),
    (["assembly", "--seed", "0"], "--seed 0 is a tuning seed"),
])  # fmt: skip
def test_bad_arguments_fail_before_any_work_as_one_line(argv, message, capsys, tmp_path,
                                                        monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative paths: nothing exists here
    monkeypatch.setenv("LFD_DEMO_ROOT", str(DEMOS))
    code, _, err = run(argv, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_a_skill_file_of_another_skill_is_refused(tmp_path, capsys):
    assert main(["learn", "pick_shaft", "--out", str(tmp_path / "pick.npz")]) == 0
    capsys.readouterr()
    code, _, err = run(["run", "insert_shaft", "--method", "ours", "--skill-file",
                        str(tmp_path / "pick.npz")], capsys)
    assert code == 2 and "is a skill for 'pick_shaft', not for 'insert_shaft'" in err


def test_learn_refuses_a_dataset_that_differs_from_its_manifest(tmp_path, capsys):
    root = tmp_path / "demos"
    shutil.copytree(DEMOS, root)
    shutil.copy(DEMOS / "press_pcb" / "demo_000.npz", root / "insert_shaft" / "demo_002.npz")
    code, _, err = run(["learn", "insert_shaft", "--demos", str(root)], capsys)
    assert code == 2 and "does not match its manifest" in err and "--no-verify" in err
    # without the manifest check, the skill check still refuses the foreign file
    code, _, err = run(["learn", "insert_shaft", "--demos", str(root), "--no-verify"], capsys)
    assert code == 2 and "a demonstration of 'press_pcb', not of 'insert_shaft'" in err


def test_debug_shows_the_traceback(capsys):
    code, _, err = run(["--debug", "run", "juggle"], capsys)
    assert code == 2 and "Traceback" in err


# --------------------------------------------------------------------------------------------
# lfd.cli.checks
# --------------------------------------------------------------------------------------------
def test_counts_seeds_names_and_jobs():
    assert checks.count(5, "--trials") == 5
    for bad in (0, -1, checks.MAX_TRIALS + 1):
        with pytest.raises(CliError, match="--trials must be between 1 and"):
            checks.count(bad, "--trials")
    with pytest.raises(CliError, match="--seed must be a non-negative"):
        checks.seed(-1)
    assert checks.reported_seed(123457, "2026-12-22", False) == "2026-12-22"
    assert checks.reported_seed(0, None, True) is None  # a tuning run, labelled so
    with pytest.raises(CliError, match="--skills names insert_shaft more than once"):
        checks.unique_names(["insert_shaft", "press_pcb", "insert_shaft"], "--skills")
    cores = checks.usable_cores()
    assert checks.jobs(-1) == -1 and checks.jobs(cores) == cores
    with pytest.raises(CliError, match="exceeds the .* usable cores"):
        checks.jobs(cores + 1)
    assert checks.jobs(cores + 1, force=True) == cores + 1
    with pytest.raises(CliError, match="--jobs must be"):
        checks.jobs(0)


def test_output_and_video_files(tmp_path):
    assert checks.output_file(tmp_path / "a.csv", "--out") == tmp_path / "a.csv"
    with pytest.raises(CliError, match="is a directory"):
        checks.output_file(tmp_path, "--out")
    with pytest.raises(CliError, match="does not exist"):
        checks.output_file(tmp_path / "no" / "a.csv", "--out")
    assert checks.video_file(tmp_path / "v.GIF") == tmp_path / "v.GIF"
    with pytest.raises(CliError, match="unsupported video format"):
        checks.video_file(tmp_path / "v.avi")


def test_an_unreachable_scheduler_is_named_within_seconds():
    with socket.socket() as s:  # a port that nobody listens on: bind, then close
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(CliError, match=f"--scheduler tcp://127.0.0.1:{port}: no Dask scheduler"):
        checks.scheduler_reachable(f"tcp://127.0.0.1:{port}", timeout=1.0)
    with pytest.raises(CliError, match="expected tcp://HOST:PORT"):
        checks.scheduler_reachable("tcp://nohost")
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        address = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
        assert checks.scheduler_reachable(address, timeout=1.0) == address


def test_rendering_check_names_what_to_install(monkeypatch):
    import ctypes.util

    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    with pytest.raises(CliError, match="apt-get install libegl1"):
        checks.rendering_available()


def test_bench_refuses_zero_repeats_and_writes_strict_json(capsys):
    import json

    from lfd.cli import bench

    code, _, err = run(["bench", "--repeats", "0", "--json"], capsys)
    assert code == 2 and "--repeats must be between 1 and" in err
    text = json.dumps(bench._strict({"a": float("nan"), "b": [1.0, float("inf")], "c": 2}),
                      allow_nan=False)
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": 2}


def test_rendering_needs_no_set_up():
    """Without MUJOCO_GL, lfd.sim picks EGL before MuJoCo is first imported."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["PYTHONPATH"] = str(REPO)
    code = ("import os, sys; import lfd.sim.world; "
            "assert 'mujoco' in sys.modules; print(os.environ['MUJOCO_GL'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=REPO, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "egl", out.stderr
