"""Nothing finished is lost: every finished trial is journalled as it completes; an interrupted
run continued with --resume writes exactly the rows of an uninterrupted run; a failing trial is
recorded with its error while the others are kept, and the exit status says so."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import lfd.eval.sweeps as sweeps
import lfd.eval.trials as trials
from lfd.cli import main
from lfd.eval.journal import ResumeError, TrialJournal, journal_path

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.sim


def rows_without_times(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if not k.startswith("wall_s")}
                for r in csv.DictReader(fh)]


def interrupt_after(fn, n: int):
    calls = []

    def wrapped(spec):
        if len(calls) == n:
            raise KeyboardInterrupt
        calls.append(spec)
        return fn(spec)

    return wrapped


def test_journal_round_trip_and_refusals(tmp_path):
    specs = [{"skill": "a", "trial": i, "seed": 10 + i} for i in range(3)]
    path = tmp_path / "j.jsonl"
    with TrialJournal(path, specs, resume=False) as j:
        j.append(1, {"x": 0.1 + 0.2, "ok": True, "nan": float("nan")})
    with pytest.raises(ResumeError, match="pass --resume"):
        TrialJournal(path, specs, resume=False)
    with open(path, "a") as fh:
        fh.write('{"spec": {"skill": "a", "tri')  # a write cut short by the interruption
    with TrialJournal(path, specs, resume=True) as j:
        assert j.pending == [0, 2] and j.done[1]["x"] == 0.1 + 0.2 and j.done[1]["ok"] is True
    assert path.read_text().endswith("}\n")  # the cut line was dropped
    other = [{"skill": "a", "trial": i, "seed": 99} for i in range(3)]
    with pytest.raises(ResumeError, match="other arguments"):
        TrialJournal(path, other, resume=True)


def test_an_interrupted_sweep_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path, monkeypatch,
                                                                         capsys):
    args = ["sweep", "trials", "--name", "s", "--skills", "pick_shaft,grasp_gear", "--methods",
            "oracle,replay", "--trials", "2", "--seed", "4", "--tuning", "--jobs", "1", "--quiet"]
    assert main([*args, "--dir", str(tmp_path / "full")]) == 0
    real = sweeps.sweep_trial
    monkeypatch.setattr(sweeps, "sweep_trial", interrupt_after(real, 3))
    assert main([*args, "--dir", str(tmp_path / "cut")]) == 130
    journal = journal_path(tmp_path / "cut" / "s.csv")
    assert len(journal.read_text().splitlines()) == 3 and not (tmp_path / "cut" / "s.csv").exists()
    capsys.readouterr()
    assert main([*args, "--dir", str(tmp_path / "cut")]) == 2  # not without --resume
    assert "pass --resume" in capsys.readouterr().err
    # the journal keeps the results hash it was computed with: other code cannot resume it
    side = journal.with_name("s.csv.provenance.partial.jsonl")
    kept = side.read_text()
    side.write_text(json.dumps({"results_hash": "0" * 64}) + "\n")
    assert main([*args, "--dir", str(tmp_path / "cut"), "--resume"]) == 2
    assert "cannot be resumed as this code's" in capsys.readouterr().err
    side.write_text(kept)
    calls = []
    monkeypatch.setattr(sweeps, "sweep_trial", lambda spec: calls.append(spec) or real(spec))
    assert main([*args, "--dir", str(tmp_path / "cut"), "--resume"]) == 0
    assert len(calls) == 5 and not journal.exists() and not side.exists()
    assert rows_without_times(tmp_path / "cut" / "s.csv") == \
        rows_without_times(tmp_path / "full" / "s.csv")


def test_a_failing_trial_is_kept_as_a_row_and_the_exit_status_says_so(tmp_path, monkeypatch,
                                                                      capsys):
    real = trials._job_spec

    def flaky(spec):
        if spec["trial"] == 1:
            raise RuntimeError("the gripper slipped")
        return real(spec)

    monkeypatch.setattr(trials, "_job_spec", flaky)
    out = tmp_path / "e.csv"
    code = main(["evaluate", "--skills", "pick_shaft", "--methods", "oracle", "--trials", "3",
                 "--seed", "2", "--jobs", "1", "--quiet", "--out", str(out)])
    assert code == 1 and "the gripper slipped" in capsys.readouterr().err
    rows = rows_without_times(out.with_name("e.trials.csv"))
    assert [r["reason"] for r in rows] == ["success", "error", "success"]
    assert rows[1]["error"] == "RuntimeError: the gripper slipped"
    assert journal_path(out).exists()  # kept: --resume retries only the failed trial
    monkeypatch.setattr(trials, "_job_spec", real)
    assert main(["evaluate", "--skills", "pick_shaft", "--methods", "oracle", "--trials", "3",
                 "--seed", "2", "--jobs", "1", "--quiet", "--out", str(out), "--resume"]) == 0
    assert [r["reason"] for r in rows_without_times(out.with_name("e.trials.csv"))] == \
        ["success"] * 3


def test_sigint_then_resume_gives_the_rows_of_an_uninterrupted_run(tmp_path):
    """The real thing: ``lfd evaluate`` in its own process, interrupted by SIGINT once some
    trials are journalled, then continued with --resume."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}
    args = [sys.executable, "-m", "lfd", "evaluate", "--skills", "pick_shaft,grasp_gear",
            "--methods", "oracle", "--trials", "6", "--seed", "8", "--jobs", "1", "--quiet"]
    subprocess.run([*args, "--out", str(tmp_path / "full.csv")], env=env, cwd=REPO, check=True,
                   capture_output=True, timeout=600)
    cut = tmp_path / "cut.csv"
    # a process started in the background of a non-interactive shell (nox in CI, say) inherits
    # SIGINT ignored, and Python then leaves it so: the child gets the default back before exec
    proc = subprocess.Popen([*args, "--out", str(cut)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    journal = journal_path(cut)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300 and proc.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) >= 2:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.05)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130 and "interrupted" in err
    assert not cut.exists() and 2 <= len(journal.read_text().splitlines()) < 12
    subprocess.run([*args, "--out", str(cut), "--resume"], env=env, cwd=REPO, check=True,
                   capture_output=True, timeout=600)
    assert rows_without_times(tmp_path / "cut.trials.csv") == \
        rows_without_times(tmp_path / "full.trials.csv")
    assert rows_without_times(cut) == rows_without_times(tmp_path / "full.csv")
