"""The per-trial timeout of ``mocap-id batch`` (issue 14): a trial that hangs is stopped, recorded as failed with
its reason, and the other trials finish; the timeout is validated and is not part of the resume key."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_batch import SUBJECTS, make_batch  # tests/test_batch.py

from mocap_id.app.batch import TIMEOUT_ERROR, run_batch, run_trial
from mocap_id.errors import ValidationError
from mocap_id.io.settings import AnalysisSettings, settings_from_mapping

# Long enough for a fresh worker to start (import scipy, pandas, pinocchio) and analyze one Gait.c3d copy on a
# loaded 2-core machine (~2-10 s), short enough that the test does not wait long for the hung trial.
TIMEOUT_S = 25.0


def hang_on_walk2(job):
    """A worker task that never returns for S01/walk2 (it sleeps far past the timeout)."""
    if job["folder"].replace(os.sep, "/").endswith("S01/walk2"):
        time.sleep(3600)
    return run_trial(job)


def _two_subjects(tmp_path: Path) -> Path:
    text = SUBJECTS.split('[[subjects]]\nid = "S03"')[0].replace(', "S02/walk2.c3d", "S02/walk3.c3d"', "")
    return make_batch(tmp_path, {"S01": ["walk1", "walk2", "walk3"], "S02": ["walk1"]}, text=text)


def test_a_hung_trial_times_out_and_the_others_finish(tmp_path):
    m = _two_subjects(tmp_path)
    t0 = time.monotonic()
    b = run_batch(m, tmp_path / "out", workers=2, _task=hang_on_walk2, trial_timeout_s=TIMEOUT_S,
                  cohort_report=())
    wall = time.monotonic() - t0
    assert wall < 3600 / 4  # it did not wait for the sleeper
    assert b.counts["ok"] == 3 and b.counts["failed"] == 1, b.to_text()
    (f,) = b.failures
    assert f.out == "S01/walk2" and f.error_type == TIMEOUT_ERROR
    assert f"{TIMEOUT_S:g} s" in f.error_message and "killed" in f.error_message
    assert f.seconds is not None and f.seconds >= TIMEOUT_S
    assert all((tmp_path / "out" / r.out / "summary.json").is_file() for r in b.records if r.status == "ok")
    assert not (tmp_path / "out" / "S01" / "walk2").exists()


def test_timeout_setting_is_validated_and_documented():
    assert AnalysisSettings().trial_timeout_s == 600.0
    assert settings_from_mapping({"trial_timeout_s": 30}).trial_timeout_s == 30
    for bad in (0, -1, float("nan"), "ten"):
        with pytest.raises(ValidationError, match="trial_timeout_s"):
            AnalysisSettings(trial_timeout_s=bad)
    docs = (Path(__file__).resolve().parents[1] / "docs" / "FORMATS.md").read_text(encoding="utf-8")
    settings_section = docs.split("## Settings", 1)[1].split("\n## ", 1)[0]
    assert "`trial_timeout_s`" in settings_section and "TrialTimeout" in settings_section


def test_bad_timeout_is_refused_before_anything_runs(tmp_path):
    m = _two_subjects(tmp_path)
    with pytest.raises(ValidationError, match="trial timeout"):
        run_batch(m, tmp_path / "out", trial_timeout_s=0)
    assert not (tmp_path / "out" / "batch_summary.json").exists()
    cli = Path(sys.executable).parent / "mocap-id"
    p = subprocess.run([str(cli), "batch", str(m), "--out", str(tmp_path / "o2"), "--trial-timeout", "-5"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and p.stderr.strip().count("\n") == 0 and "trial timeout" in p.stderr


def test_the_timeout_is_not_in_the_resume_key(tmp_path):
    text = SUBJECTS.split('[[subjects]]\nid = "S02"')[0]
    m = make_batch(tmp_path, {"S01": ["walk1"]}, text=text)
    first = run_batch(m, tmp_path / "out", workers=1, cohort_report=())
    again = run_batch(m, tmp_path / "out", workers=1, resume=True, trial_timeout_s=123.0, cohort_report=())
    assert first.counts["ok"] == 1 and again.counts["reused"] == 1
    assert "trial_timeout_s" not in first.records[0].key["settings"]
