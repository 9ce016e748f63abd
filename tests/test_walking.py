"""The simulate and gait optimize commands end to end (issue 4 and 6 CLI contracts): summary.json keys, exit codes,
one-line errors."""

import json
import subprocess
import sys

import pytest

from mocap_id import sample
from mocap_id.io.gait_file import read_gait_document

REQUIRED = ("steps_completed", "theorem_max_abs_Nm", "run1_run2_state_max_abs", "integrator_rtol",
            "max_eigenvalue_abs", "model2_tracking_rms_rad", "model2_hip_velocity_rms_mps", "contact_violations",
            "speed_m_s", "double_support_pct", "cadence_steps_min", "sampled_max_abs_dev_Nm")


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mocap_id.cli.app", *args], capture_output=True, text=True,
                          encoding="utf-8", cwd=cwd, timeout=900)


def test_simulate_writes_the_summary_the_issue_names(tmp_path):
    out = tmp_path / "sim"
    r = _cli("simulate", "--steps", "2", "--no-poincare", "--format", "csv", "--out", str(out), "--json",
             "--sensor-rates", "")
    assert r.returncode == 0, r.stderr
    printed = json.loads(r.stdout)
    summary = json.loads((out / "summary.json").read_text())
    for k in REQUIRED:
        assert k in summary, k
    assert summary["steps_completed"] == 2 and printed["steps_completed"] == 2
    assert summary["theorem_max_abs_Nm"] <= 1e-9  # docs/FORMATS.md §Tolerances row 3
    # runs 1 and 2 differ only in the loop-closure algebra: states agree far inside the integrator tolerance
    assert max(summary["run1_run2_state_max_abs"].values()) < 100 * summary["integrator_rtol"]
    assert summary["contact_violations"] == {"n_tension": 0, "n_slip": 0, "n_cop_outside": 0, "n_penetration": 0}
    assert summary["limits_check"]["max_violation"] <= 1e-6
    # Model 2: ū_s still linearizes the prosthesis outputs exactly (law deviation), the nominal-model
    # prosthesis controller does not track (paper Fig. 6 and its contrast)
    assert summary["model2_law_deviation_max"] < 1e-6
    assert summary["contrast_tracking_rms_rad"] > 100 * summary["model2_tracking_rms_rad"]
    for f in ("run1_timeseries.csv", "run2_steps.csv", "theorem_log.csv", "gait.toml"):
        assert (out / f).is_file(), f
    # gait metrics from the contact sequence: two footsteps over the two steps' time (cadence), forward pelvis
    # travel over that time (speed, the gait's hip velocity within its output tracking), single support only
    steps = [ln.split(",") for ln in (out / "run1_steps.csv").read_text().splitlines()[1:]]
    head = (out / "run1_steps.csv").read_text().splitlines()[0].split(",")
    dur = sum(float(r[head.index("duration_s")]) for r in steps)
    assert summary["cadence_steps_min"] == pytest.approx(60.0 * 2 / dur, rel=1e-9)
    assert summary["double_support_pct"] == 0.0  # the flat-foot domains are single support
    assert 0.5 < summary["speed_m_s"] < 0.7  # the shipped gait's hip velocity is 0.6 m/s
    assert summary["sampled_max_abs_dev_Nm"] == {}  # --sensor-rates '' skips the sampled runs


def test_simulate_bad_gait_file_is_one_line_and_exit_1(tmp_path):
    bad = tmp_path / "g.toml"
    bad.write_text("[gait]\ndegree = 6\n")
    r = _cli("simulate", "--steps", "2", "--gait", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "g.toml" in r.stderr
    assert not (tmp_path / "o").exists()


def test_gait_optimize_infeasible_request_exits_1_and_writes_the_report(tmp_path):
    out = tmp_path / "fast.toml"
    r = _cli("gait", "optimize", "--speed", "2.5", "--start", str(sample.path("gait_optimized.toml")),
             "--max-iter", "8", "--out", str(out))
    assert r.returncode == 1, r.stderr
    assert "infeasible" in r.stderr and r.stderr.count("\n") == 1
    doc = read_gait_document(out)
    assert doc["design"]["status"] == "infeasible" and doc["design"]["binding"]


@pytest.mark.slow
def test_simulate_realistic_mode_on_the_compliant_socket(tmp_path):
    out = tmp_path / "sim"
    r = _cli("simulate", "--steps", "2", "--no-poincare", "--no-model2", "--format", "csv,html", "--out", str(out),
             "--sensor-rates", "1000,2000")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    rm, dev = summary["realistic_mode"], summary["sampled_max_abs_dev_Nm"]
    assert set(dev) == {"1000", "2000"} and set(rm["ends"]) == {"soft", "stiff"}
    # every deviation is between two consecutive held torques of one domain: positive and far inside the device
    # limit (the order in the period is pinned on a short run, tests/test_socket.py)
    for label, e in rm["ends"].items():
        for r in ("1000", "2000"):
            assert 0.0 < e["rates"][r]["max_abs_dev_Nm"] < 120.0, (label, r)
    assert dev["1000"] == max(e["rates"]["1000"]["max_abs_dev_Nm"] for e in rm["ends"].values())
    assert "Verdict" in (out / "report.html").read_text(encoding="utf-8") and rm["verdict"]
    assert (out / "realistic_mode.csv").is_file()


def test_gait_fit_writes_the_data_gait_and_says_it_is_not_valid(tmp_path):
    out = tmp_path / "fitted.toml"
    r = _cli("gait", "fit", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    # docs/THEORY.md §Pitfalls 9: a data-fitted flat-foot gait is far outside the limits, and the file says so
    assert d["max_violation"] > 1.0 and d["worst_constraints"]
    doc = read_gait_document(out)
    assert doc["design"]["max_violation"] == pytest.approx(d["max_violation"])
    assert "Gait.c3d" in doc["provenance"]["fitted_to"]
