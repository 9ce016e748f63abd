"""The CLI contract (docs/FORMATS.md §Command line): exit codes 0/1/2, one JSON object on stdout with --json,
one-line errors."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

# The console script installed beside this interpreter (the README installs the project before testing; a
# missing script is a packaging bug, so this fails rather than skips).
_BESIDE = Path(sys.executable).parent / "mocap-id"
EXE = str(_BESIDE) if _BESIDE.exists() else shutil.which("mocap-id")


def run(*args, cwd=None):
    assert EXE is not None, "the mocap-id console script is not installed: run `pip install -e .` first"
    return subprocess.run([EXE, *args], capture_output=True, text=True, encoding="utf-8", cwd=cwd,
                          timeout=120)


def test_version_and_help(tmp_path):
    r = run("--version", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.startswith("mocap-id ")
    r = run("--help", cwd=tmp_path)
    assert r.returncode == 0 and "model" in r.stdout


def test_model_show_works_with_no_arguments_from_any_directory(tmp_path):
    r = run("model", "show", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "knee_r" in r.stdout and "prosthesis_shank" in r.stdout and "65.800" in r.stdout
    assert "Erdmann" in r.stdout  # the stand-in radii are said, every time


def test_model_show_json_is_exactly_one_object(tmp_path):
    r = run("model", "show", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)  # raises if anything else is on stdout
    assert d["coordinates"][-2:] == ["knee_r", "ankle_r"]
    assert d["total_mass_kg"] == pytest.approx(65.8)


def test_model_check_json_reports_the_three_identities(tmp_path):
    r = run("model", "check", "--json", "--states", "30", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["g3_block_rel_max"] <= 1e-10
    assert d["id_equivalence_max_abs_Nm"] <= 1e-9
    assert d["constraint_decomposition_max_abs_N"] <= 1e-8
    # Theorems 1 and 2 on the walking law of the shipped gait (docs/FORMATS.md §Tolerances row 3)
    assert d["theorem1_max_abs_Nm"] <= 1e-9 and d["theorem2_max_abs_Nm"] <= 1e-9
    assert d["theorem_check"]["n_states"] > 0 and "gait_optimized" in d["theorem_check"]["gait"]
    assert d["passed"] is True


def test_model_check_with_the_osl_prosthesis(tmp_path):
    r = run("model", "check", "--prosthesis", "osl-v2", "--states", "20", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "passed" in r.stdout


def test_bad_subject_file_is_one_line_and_exit_1(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('height_m = 1.7\nmass_kg = -3\nsex = "female"\nside = "right"\n')
    r = run("model", "show", "--subject", str(bad), cwd=tmp_path)
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "bad.toml" in lines[0] and "mass_kg" in lines[0]
    assert r.stdout == ""


def test_missing_file_is_exit_1_not_2(tmp_path):
    r = run("model", "show", "--subject", str(tmp_path / "nope.toml"), cwd=tmp_path)
    assert r.returncode == 1 and "does not exist" in r.stderr


def test_usage_errors_exit_2(tmp_path):
    assert run("model", "show", "--no-such-flag", cwd=tmp_path).returncode == 2
    assert run("model", "check", "--states", "zero", cwd=tmp_path).returncode == 2
    assert run("model", "export-urdf", cwd=tmp_path).returncode == 2  # missing FILE


def test_export_urdf_writes_a_file_pinocchio_reads(tmp_path):
    out = tmp_path / "model.urdf"
    r = run("model", "export-urdf", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import pinocchio as pin

    assert pin.buildModelFromUrdf(str(out)).nq == 12
    r = run("model", "export-urdf", str(tmp_path / "no" / "dir" / "m.urdf"), cwd=tmp_path)
    assert r.returncode == 1 and "does not exist" in r.stderr


def test_help_is_fast_because_imports_are_lazy():
    """`mocap-id --help` must not import pinocchio, numpy or pandas (docs/FORMATS.md §Command line: lazy
    imports)."""
    code = ("import sys, runpy; sys.argv=['mocap-id','--help']\n"
            "from mocap_id.cli import app\n"
            "try:\n    app.main()\nexcept SystemExit:\n    pass\n"
            "heavy = [m for m in ('pinocchio', 'numpy', 'pandas', 'scipy') if m in sys.modules]\n"
            "print('HEAVY=' + ','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "HEAVY=\n" in r.stdout or r.stdout.strip().endswith("HEAVY="), r.stdout + r.stderr


def test_bad_user_table_is_one_line_and_exit_1(tmp_path):
    (tmp_path / "t.csv").write_text("segment,sex,mass_fraction,com_fraction\nthigh,male,1.5,0.4\n")
    s = tmp_path / "s.toml"
    s.write_text('height_m = 1.7\nmass_kg = 70\nsex = "male"\nside = "none"\n[tables]\nuser_table = "t.csv"\n')
    r = run("model", "show", "--subject", str(s), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    errs = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(errs) == 1 and "t.csv" in errs[0], r.stderr


def test_non_physical_prosthesis_is_one_line_and_exit_1(tmp_path):
    from mocap_id.io.definitions import load_prosthesis
    from mocap_id.model.urdf import prosthesis_to_urdf

    p = tmp_path / "p.urdf"
    p.write_text(prosthesis_to_urdf(load_prosthesis("osl-v2")).replace('izz="0.00141"', 'izz="1e-12"'))
    r = run("model", "show", "--prosthesis", str(p), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr and "p.urdf" in r.stderr, r.stderr


def test_help_texts_keep_their_square_brackets(tmp_path):
    """typer renders help as rich markup, where '[name]' is a style tag and silently vanishes: the manifest's
    '[[subjects]]' table and the 'dask[distributed]' extra must reach the reader."""
    r = subprocess.run([EXE, "batch", "--help"], capture_output=True, text=True, encoding="utf-8", cwd=tmp_path,
                       timeout=120, env={**os.environ, "COLUMNS": "200"})
    assert r.returncode == 0, r.stderr
    assert "[[subjects]]" in r.stdout and "dask[distributed]" in r.stdout, r.stdout
