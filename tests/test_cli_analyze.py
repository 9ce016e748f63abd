"""`mocap-id analyze`: the main job on the embedded sample, results folder contract, errors, atomic writes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

_BESIDE = Path(sys.executable).parent / "mocap-id"


def run(*args, cwd):
    assert _BESIDE.exists(), "the mocap-id console script is not installed: run `pip install -e .` first"
    return subprocess.run([str(_BESIDE), *args], capture_output=True, text=True, encoding="utf-8", cwd=cwd,
                          timeout=300)


def test_analyze_with_no_arguments_uses_the_embedded_sample(tmp_path):
    r = run("analyze", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    # the default sample is the simulated human-prosthesis trial (it passes the contact checks, issue 6)
    assert "embedded sample amputee_sim.c3d" in r.stdout
    out = tmp_path / "reports" / "amputee_sim"
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["schema_version"] and s["software"]["name"] == "mocap_id"
    assert set(s["equivalence_max_abs_Nm"]) == {"knee_r", "ankle_r"}
    assert max(s["equivalence_max_abs_Nm"].values()) <= 1e-9  # docs/FORMATS.md §Tolerances row 1
    # it has a socket load cell: the measured-F_f subsystem is reported, keyed the same way
    assert set(s["load_cell_torque_diff_max_abs_Nm"]) == {"knee_r", "ankle_r"}
    assert (out / "tables" / "torques.csv").stat().st_size > 0 and (out / "torques.sto").exists()
    # the Quick start's first line produces the report (issue 5): self-contained HTML and a PDF
    assert (out / "report.html").stat().st_size > 10_000 and (out / "report.pdf").read_bytes()[:4] == b"%PDF"
    assert "Traceback" not in r.stderr and "pipeline.py" not in r.stderr
    # no leftover temporary folders
    assert [p.name for p in (tmp_path / "reports").iterdir()] == ["amputee_sim"]


def test_analyze_json_is_one_object_and_out_is_respected(tmp_path):
    from mocap_id import sample

    r = run("analyze", str(sample.path("Gait.c3d")), "--subject", str(sample.path("gait_subject.toml")), "--json",
            "--out", str(tmp_path / "o"), "--derivative", "butterworth", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["trials"][0]["derivative"] == "butterworth"
    assert Path(d["trials"][0]["out"]) == tmp_path / "o" / "Gait"
    # the real trial's notes (renamed labels, a plate baseline) are one line each on stderr, no source location
    assert "pipeline.py" not in r.stderr and "mocap-id: warning:" in r.stderr


def test_analyze_bad_files_exit_1_with_one_line(tmp_path):
    fake = tmp_path / "walk.c3d"
    fake.write_text("this is not a c3d file\n" * 40)
    for args in (["analyze", str(fake)], ["analyze", str(tmp_path / "missing.c3d")],
                 ["analyze", str(tmp_path / "notes.xyz")]):
        if args[-1].endswith(".xyz"):
            Path(args[-1]).write_text("x")
        r = run(*args, cwd=tmp_path)
        assert r.returncode == 1, (args, r.stderr)
        errs = [l for l in r.stderr.splitlines() if l.startswith("mocap-id: error")]
        assert len(errs) == 1 and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())


def test_analyze_usage_errors_exit_2(tmp_path):
    assert run("analyze", "--no-such-option", cwd=tmp_path).returncode == 2


def test_results_are_written_atomically(tmp_path, monkeypatch):
    """A crash while writing leaves no folder that looks complete, and keeps an earlier good result intact."""
    import mocap_id.io.results as R

    class Boom(RuntimeError):
        pass

    class Fake:
        def tables(self):
            import pandas as pd

            return {"torques": pd.DataFrame({"knee_r": [1.0, 2.0]})}

        def summary(self):
            raise Boom("disk full")

    out = tmp_path / "reports" / "walk"
    good = R.write_results(type("G", (), {"tables": Fake.tables, "summary": lambda self: {"ok": 1}})(), out,
                           formats=["csv"])
    assert json.loads((good / "summary.json").read_text())["ok"] == 1
    with pytest.raises(Boom):
        R.write_results(Fake(), out, formats=["csv"])
    assert json.loads((out / "summary.json").read_text())["ok"] == 1  # old result untouched
    assert sorted(p.name for p in out.parent.iterdir()) == ["walk"]  # no partial folder left


def test_report_rerenders_without_recomputing_and_sample_lists_the_files(tmp_path):
    r = run("analyze", "--format", "csv", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    folder = tmp_path / "o" / "amputee_sim"
    assert not (folder / "report.html").exists()
    r = run("report", str(folder), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (folder / "report.html").stat().st_size > 10_000 and (folder / "report.pdf").read_bytes()[:4] == b"%PDF"
    r = run("report", str(tmp_path), cwd=tmp_path)  # not a results folder
    assert r.returncode == 1 and "not a results folder" in r.stderr
    r = run("sample", "--json", cwd=tmp_path)
    assert r.returncode == 0
    names = [f["name"] for f in json.loads(r.stdout)["files"]]
    assert "Gait.c3d" in names and "gait_subject.toml" in names


def test_unwritable_output_folder_is_one_line_and_exit_1(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    r = run("analyze", "--format", "csv", "--out", str(blocker / "sub"), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    errs = [l for l in r.stderr.splitlines() if l.startswith("mocap-id: error")]
    # refused before any analysis: the parent of the output folder is a file, which stays as it was
    assert len(errs) == 1 and f"'{blocker}' exists and is a file" in errs[0]
    assert blocker.read_text() == "not a folder"
