"""`--format c3d`: the input C3D copied with the results added as Nexus-style points (labels, units, signs),
everything else in the file kept, NaN and unanalyzed frames marked invalid, non-C3D input refused."""

from __future__ import annotations

import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mocap_id.sample as S
from mocap_id.app.pipeline import analyze_file
from mocap_id.errors import InputFileError, ValidationError
from mocap_id.io.results import write_results, write_results_c3d

ezc3d = pytest.importorskip("ezc3d")

JOINTS = {"hip_l": "LHip", "knee_l": "LKnee", "ankle_l": "LAnkle", "hip_r": "RHip", "knee_r": "RKnee",
          "ankle_r": "RAnkle"}
# Points are stored as 32-bit floats: relative precision 2**-24 ≈ 6e-8; 1e-6 relative plus a small absolute
# floor (values that are 0 in float64 but were computed as differences) leaves room and no more.
F32 = {"rtol": 1e-6, "atol": 1e-6}


@pytest.fixture(scope="module")
def result():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze_file(S.path("Gait.c3d"), S.path("gait_subject.toml"))


@pytest.fixture(scope="module")
def exported(result, tmp_path_factory):
    out = write_results(result, tmp_path_factory.mktemp("c3d") / "Gait", formats=["csv", "c3d"])
    return out / "Gait.c3d"


def _point(c, label):
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    i = labels.index(label)
    return c["data"]["points"][:3, i, :].T, c["data"]["meta_points"]["residuals"][0, i, :]


def _analyzed(result):
    fr = result.metadata["analyzed_frames"]
    return slice(fr["first"], fr["first"] + fr["count"])


def test_the_copy_has_nexus_labels_groups_and_units(exported):
    c = ezc3d.c3d(str(exported))
    P = c["parameters"]["POINT"]
    labels = list(P["LABELS"]["value"])
    angles = [f"{s}Angles" for s in JOINTS.values()]
    moments = [f"{s}Moment" for s in JOINTS.values()]
    powers = [f"{s}Power" for s in JOINTS.values()]
    assert set(angles + moments + powers) <= set(labels)
    # the virtual socket's subsystem torques: the right knee and ankle
    assert {"RKneeMomentSubsystem", "RAnkleMomentSubsystem"} <= set(labels)
    assert list(P["ANGLES"]["value"]) == angles
    assert list(P["MOMENTS"]["value"]) == moments + ["RKneeMomentSubsystem", "RAnkleMomentSubsystem"]
    assert list(P["POWERS"]["value"]) == powers
    assert list(P["ANGLE_UNITS"]["value"]) == ["deg"]
    assert list(P["MOMENT_UNITS"]["value"]) == ["Nmm"]
    assert list(P["POWER_UNITS"]["value"]) == ["W"]
    assert int(P["USED"]["value"][0]) == len(labels) == 33 + 20
    m = c["parameters"]["MOCAP_ID"]
    signs = " ".join(m["SIGNS"]["value"])
    assert "extensor" in signs and "plantarflexor" in signs and "dorsiflexion +" in signs
    assert float(m["BODY_MASS_KG"]["value"][0]) == pytest.approx(S_mass())


def S_mass():
    from mocap_id.io.definitions import load_subject

    return load_subject(S.path("gait_subject.toml")).mass_kg


def test_values_equal_the_result_tables_in_nexus_units_and_signs(result, exported):
    c = ezc3d.c3d(str(exported))
    t = result.tables()
    mass = result.body_mass_kg
    sl = _analyzed(result)
    for j, stem in JOINTS.items():
        ang, res = _point(c, f"{stem}Angles")
        np.testing.assert_allclose(ang[sl, 0], np.degrees(t["kinematics"][j].to_numpy()), **F32)
        assert np.all(ang[sl, 1:] == 0) and np.all(res[sl] == 0)
        mom, mres = _point(c, f"{stem}Moment")
        # Nexus: + extensor / plantarflexor, N·mm/kg; mocap_id: + flexor / dorsiflexor, N·m
        np.testing.assert_allclose(mom[sl, 0], -t["torques"][j].to_numpy() * 1000.0 / mass, rtol=1e-6, atol=1e-4)
        # frames whose kinetics are invalid (docs/FORMATS.md §Frame status) are NaN in the tables and invalid
        # (residual -1) in the C3D, as any NaN
        bad = t["torques"][j].isna().to_numpy()
        assert np.all(mom[sl][~bad, 1:] == 0) and np.all(mres[sl][bad] == -1)
        pw, _ = _point(c, f"{stem}Power")
        expected = t["powers"][j].to_numpy() / mass
        np.testing.assert_allclose(pw[sl, 0], expected, **F32)
        np.testing.assert_allclose(pw[sl, 2], expected, **F32)  # Nexus's total power component
        assert np.all(pw[sl][~bad, 1] == 0)
    for j in ("knee_r", "ankle_r"):
        sub, _ = _point(c, f"{JOINTS[j]}MomentSubsystem")
        np.testing.assert_allclose(sub[sl, 0], -t["subsystem_torques"][j].to_numpy() * 1000.0 / mass, rtol=1e-6,
                                   atol=1e-4)


def test_original_points_analogs_plates_and_events_are_kept(exported):
    src = S.path("Gait.c3d")
    a, b = ezc3d.c3d(str(src)), ezc3d.c3d(str(exported))
    n = a["data"]["points"].shape[1]
    assert list(b["parameters"]["POINT"]["LABELS"]["value"])[:n] == list(a["parameters"]["POINT"]["LABELS"]["value"])
    # Gait.c3d stores scaled 16-bit integers (POINT:SCALE 0.074 mm); the copy stores float32 of the same values:
    # 1e-3 mm covers float32 rounding of coordinates up to ~4 m and is far below the 0.074 mm quantum.
    np.testing.assert_allclose(b["data"]["points"][:, :n], a["data"]["points"], atol=1e-3)
    np.testing.assert_array_equal(b["data"]["meta_points"]["residuals"][:, :n], a["data"]["meta_points"]["residuals"])
    np.testing.assert_array_equal(b["data"]["analogs"], a["data"]["analogs"])
    assert list(b["parameters"]["ANALOG"]["LABELS"]["value"]) == list(a["parameters"]["ANALOG"]["LABELS"]["value"])
    for name in ("USED", "TYPE", "CORNERS", "ORIGIN", "CHANNEL"):
        np.testing.assert_array_equal(b["parameters"]["FORCE_PLATFORM"][name]["value"],
                                      a["parameters"]["FORCE_PLATFORM"][name]["value"])
    assert b["header"]["points"]["first_frame"] == a["header"]["points"]["first_frame"]
    assert b["header"]["points"]["frame_rate"] == a["header"]["points"]["frame_rate"]
    assert b["header"]["events"] == a["header"]["events"]
    # and mocap_id reads the copy's plates as it read the original's
    from mocap_id.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ta, tb = read_c3d(src), read_c3d(exported)
    for pa, pb in zip(ta.force_plates, tb.force_plates, strict=True):
        np.testing.assert_allclose(pb.force, pa.force, rtol=1e-6, atol=1e-4)
    assert [(e.label, e.time) for e in tb.events] == [(e.label, e.time) for e in ta.events]


def test_nan_values_and_unanalyzed_frames_have_residual_minus_one(result, tmp_path):
    sl = _analyzed(result)
    q = result.q.copy()
    k = 5
    q[k, result.names.index("knee_l")] = np.nan
    dest = write_results_c3d(replace(result, q=q), tmp_path / "nan.c3d")
    c = ezc3d.c3d(str(dest))
    ang, res = _point(c, "LKneeAngles")
    assert res[sl.start + k] == -1 and np.all(np.isnan(ang[sl.start + k]))  # ezc3d reads residual -1 as NaN
    assert np.all(res[sl][np.arange(sl.stop - sl.start) != k] == 0)
    _hip, hip_res = _point(c, "LHipAngles")
    assert hip_res[sl.start + k] == 0  # only the NaN point is invalid in that frame
    outside = np.ones(hip_res.size, bool)
    outside[sl] = False
    if outside.any():  # frames the analysis trimmed (marker gaps at the edges)
        assert np.all(hip_res[outside] == -1)
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_a_file_that_already_has_these_labels_gets_suffixed_copies(result, exported, tmp_path):
    c = ezc3d.c3d(str(exported))
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    md = dict(result.metadata)
    md["file"] = {**md["file"], "file": str(exported), "n_points": len(labels), "point_labels_as_written": labels}
    again = write_results_c3d(replace(result, trial=str(exported), metadata=md), tmp_path / "again.c3d")
    d = ezc3d.c3d(str(again))
    new = list(d["parameters"]["POINT"]["LABELS"]["value"])
    assert new[:len(labels)] == labels and "LHipAngles_mocap_id" in new
    assert "LHipAngles_mocap_id" in list(d["parameters"]["POINT"]["ANGLES"]["value"])
    assert list(d["parameters"]["POINT"]["ANGLES"]["value"]).count("LHipAngles") == 1


def test_a_changed_source_file_is_refused_and_nothing_is_written(result, tmp_path):
    md = dict(result.metadata)
    md["analyzed_frames"] = {**md["analyzed_frames"], "of": md["analyzed_frames"]["of"] + 1}
    with pytest.raises(InputFileError, match="changed since it was analyzed"):
        write_results_c3d(replace(result, metadata=md), tmp_path / "x.c3d")
    assert list(tmp_path.iterdir()) == []


def test_non_c3d_trials_are_refused(result, tmp_path):
    md = dict(result.metadata)
    md["file"] = {**md["file"], "format": "TRC", "file": "walk.trc"}
    with pytest.raises(ValidationError, match="needs a C3D trial"):
        write_results(replace(result, trial="walk.trc", metadata=md), tmp_path / "walk", formats=["csv", "c3d"])
    assert not (tmp_path / "walk").exists()


def test_cli_format_c3d_with_a_trc_trial_is_one_line_and_exit_1(tmp_path):
    exe = Path(sys.executable).parent / "mocap-id"
    trc = tmp_path / "walk.trc"
    trc.write_text("PathFileType\t4\t(X/Y/Z)\twalk.trc\n", encoding="utf-8")
    r = subprocess.run([str(exe), "analyze", str(trc), "--format", "csv,c3d", "--out", str(tmp_path / "o")],
                       check=False, capture_output=True, text=True, encoding="utf-8", cwd=tmp_path, timeout=300)
    assert r.returncode == 1
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "c3d" in err[0] and "walk.trc" in err[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()
