"""OpenSim workflows through the front door (issue 16): ``mocap-id analyze`` with ``--grf``/``--loads`` on the
Rajagopal et al. (2016) example data (OpenSim's example models), by IK coordinates and by markers, and in a batch.

The IK coordinates are produced by OpenSim's own ScaleTool and InverseKinematicsTool (the test extra's ``opensim``
wheel) with the data's setup files, as the data's upstream pipeline does, once per session (the ``opensim_ref``
fixture, tests/conftest.py)."""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests._opensim_ref import ID_TIME_RANGE, STATIC, SUBJECT
from tests.test_cli_analyze import run


def _subject(path: Path, height: float, mass: float) -> Path:
    path.write_text(f'id = "S"\nheight_m = {height}\nmass_kg = {mass}\nsex = "male"\nside = "none"\n\n'
                    '[virtual_socket]\nside = "right"\nsegment = "thigh"\nfraction = 0.5\n', encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def ik_walk(opensim_ref):
    return opensim_ref("walk")["ik"]


def _summary(out: Path) -> dict:
    (s,) = out.glob("*/summary.json")
    return json.loads(s.read_text(encoding="utf-8"))


def test_ik_route_walk_end_to_end(raj, ik_walk, tmp_path):
    subj = _subject(tmp_path / "S.toml", 1.829, 85.0668)  # Scale/scale_setup_walk_scaleOnly.xml
    out = tmp_path / "out"
    r = run("analyze", str(ik_walk), "--grf", str(raj / "ExpData" / "grf_walk.mot"), "--loads",
            str(raj / "ID" / "grf_walk.xml"), "--subject", str(subj), "--out", str(out), "--format", "csv",
            "--time-range", "0.45,1.8", "-v", cwd=tmp_path)  # the ID setup's time range
    assert r.returncode == 0, r.stderr
    s = _summary(out)
    eq = s["equivalence_max_abs_Nm"]
    assert set(eq) == {"knee_r", "ankle_r"} and max(eq.values()) <= 1e-9  # docs/FORMATS.md §Tolerances row 1
    # the ExternalLoads file put each plate's forces on its foot: both feet carried plate loads
    assert s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
    # inside the ID time range every stance is on a plate: nothing estimated off the plates
    assert all(s["support"][f].get("estimated", 0) == 0 for f in "lr")
    sides = {a["plate"]: a["side"] for a in s["ground_reactions"]["assignment"]}
    assert sides == {"r": "r", "l": "l"}
    # issue 16's target for walking: the ankle's peak plantarflexor moment -2.0..-0.9 N·m/kg on both sides
    for side in "lr":
        assert -2.0 <= s["peak_torques"][f"ankle_{side}"]["min_Nm_per_kg"] <= -0.9
    assert s["file"]["coordinate_map_choice"]["map"] == "opensim_rajagopal"
    assert s["file"]["time_range_s"] == [0.45, 1.8]
    # -v says what was read: angle units as the file said, the GRF file and each set's foot
    assert "units: angles in deg (inDegrees=yes)" in r.stderr
    assert "2000 Hz; force N, point m, torque N·m" in r.stderr
    assert "set r (ground_force_r_v*, ground_force_r_p*, ground_torque_r_*) -> right foot (ExternalLoads" in r.stderr
    assert "set l (ground_force_l_v*, ground_force_l_p*, ground_torque_l_*) -> left foot" in r.stderr


def test_ik_route_walk_whole_trial_runs(raj, ik_walk, tmp_path):
    # without a time range the whole IK file is analyzed; the left foot's first and last stances have no plate
    # data: their ground reactions are estimated off the plates (reported, not hidden), and their frames count as
    # estimated or invalid, never as measured
    subj = _subject(tmp_path / "S.toml", 1.829, 85.0668)
    out = tmp_path / "out"
    r = run("analyze", str(ik_walk), "--grf", str(raj / "ExpData" / "grf_walk.mot"), "--loads",
            str(raj / "ID" / "grf_walk.xml"), "--subject", str(subj), "--out", str(out), "--format", "csv",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = _summary(out)
    assert max(s["equivalence_max_abs_Nm"].values()) <= 1e-9
    assert s["analyzed_frames"]["count"] == 238
    assert s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
    assert s["support"]["l"]["estimated"] > 0
    assert s["frame_status"]["l"]["estimated"] + s["frame_status"]["l"]["invalid"] > 0


@pytest.mark.slow
def test_ik_route_run_end_to_end(raj, opensim_ref, tmp_path):
    ik = opensim_ref("run")["ik"]
    subj = _subject(tmp_path / "S.toml", 1.800, 72.840)  # Scale/scale_setup_run.xml
    out = tmp_path / "out"
    r = run("analyze", str(ik), "--grf", str(raj / "ExpData" / "grf_run.mot"), "--loads",
            str(raj / "ID" / "grf_run.xml"), "--subject", str(subj), "--out", str(out), "--format", "csv",
            "--time-range", "0.832,1.546", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = _summary(out)
    assert max(s["equivalence_max_abs_Nm"].values()) <= 1e-9
    assert s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
    # the older-header GRF file (datarows/datacolumns) and its R_/L_ sets went to the right feet
    assert {a["plate"]: a["side"] for a in s["ground_reactions"]["assignment"] if a["side"] in "lr"} == \
        {"R": "r", "L": "l"}
    # running ankle moments are larger; the height-and-mass model gives about -3.6..-3.8 N·m/kg here (issue 16's
    # -3.5 target is for a subject from the scaled .osim, a later part): a loose sanity band until then
    for side in "lr":
        assert -4.5 <= s["peak_torques"][f"ankle_{side}"]["min_Nm_per_kg"] <= -2.0


def _marker_route(raj: Path, tmp: Path, which: str, *extra: str, subject: Path | None = None):
    """``mocap-id analyze`` on the TRC with --grf, --loads and --static (the issue's command), csv output."""
    h, m = SUBJECT[which]
    subj = subject or _subject(tmp / "S.toml", h, m)
    d = raj / "ExpData"
    out = tmp / "out"
    r = run("analyze", str(d / f"motion_capture_{which}.trc"), "--grf", str(d / f"grf_{which}.mot"), "--loads",
            str(raj / "ID" / f"grf_{which}.xml"), "--static", str(d / STATIC[which]), "--subject", str(subj),
            "--out", str(out), "--format", "csv", *extra, cwd=tmp)
    return r, out


def _check_summary(s: dict, band: tuple[float, float]) -> None:
    assert max(s["equivalence_max_abs_Nm"].values()) <= 1e-9  # docs/FORMATS.md §Tolerances row 1
    assert s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
    for side in "lr":
        assert band[0] <= s["peak_torques"][f"ankle_{side}"]["min_Nm_per_kg"] <= band[1]


def test_marker_route_walk_end_to_end(raj, tmp_path):
    # the walking TRC has thigh and shank clusters; its knee and ankle centres are located on the static trial
    r, out = _marker_route(raj, tmp_path, "walk", "-v")
    assert r.returncode == 0, r.stderr
    s = _summary(out)
    # issue 16's walking band over the whole trial; the left foot's first push-off, before the plates, has an
    # estimated load (-1.9 N·m/kg; -2.3 when the HAT's pitch followed the pelvis' markers)
    _check_summary(s, (-2.0, -0.9))
    mm = s["marker_map"]
    # the map was picked from the labels, and the results say why
    assert mm["name"] == "opensim_walk" and mm["choice"]["why"].startswith("all ")
    assert "required labels present" in mm["choice"]["why"]
    assert "lacks" in mm["choice"]["tried"]["plugin_gait"]
    # every joint centre was located on the static trial, in a cluster
    assert {f"{j}_{s_}" for j in ("hip", "knee", "ankle") for s_ in "lr"} <= set(mm["calibration"])
    assert "static_walk_1.trc" in mm["calibration"]["knee_r"]["how"]
    assert mm["kinematics"]["method"] == "global_ik" and mm["kinematics"]["markers"] >= 20
    from mocap_id.io.maps import load_marker_map

    # every cluster marker is fitted but the pelvis' (they are in the hip centres, held; the trunk gives the pitch)
    clusters = load_marker_map("opensim_walk").clusters
    assert mm["kinematics"]["markers"] == sum(len(v) for k, v in clusters.items() if k != "pelvis")
    # the global IK's markers sit within a few cm of the model (skin motion, toes bending): a broken placement is
    # decimetres off
    assert mm["kinematics"]["rms_residual_mm"]["median"] < 20
    # segment lengths from the static trial, said so (not "this trial's markers")
    assert s["segment_lengths_source"].startswith("static trial") and "static_walk_1.trc" in r.stderr
    assert "marker map: opensim_walk" in r.stderr and "required labels present" in r.stderr
    # axes from the map's roles: the static trial faces +z of the lab, the walk goes along +x
    assert s["sagittal_frame"]["forward_axis"] == "+x"


def test_marker_route_walk_inside_the_id_time_range(raj, tmp_path):
    # inside the ID setup's time range every stance is on a plate: issue 16's ankle band for walking, measured loads
    r, out = _marker_route(raj, tmp_path, "walk", "--time-range", "0.45,1.8")
    assert r.returncode == 0, r.stderr
    s = _summary(out)
    _check_summary(s, (-2.0, -0.9))
    assert all(s["support"][f].get("estimated", 0) == 0 for f in "lr")


def test_marker_route_subject_lengths_are_said_to_be_the_subject_files(raj, tmp_path):
    subj = _subject(tmp_path / "S.toml", *SUBJECT["walk"])
    subj.write_text(subj.read_text(encoding="utf-8") + "\n[segment_lengths]\nthigh = 0.40\nshank = 0.41\n",
                    encoding="utf-8")
    r, out = _marker_route(raj, tmp_path, "walk", "-v", "--time-range", "0.45,1.8", subject=subj)
    assert r.returncode == 0, r.stderr
    src = _summary(out)["segment_lengths_source"]
    assert src.startswith("subject file (thigh, shank); static trial") and "(hat, foot, ankle_height, heel)" in src
    assert f"segment lengths: {src}" in r.stderr
    assert _summary(out)["segment_lengths_m"]["thigh"] == pytest.approx(0.40)


@pytest.mark.slow
def test_marker_route_run_end_to_end(raj, tmp_path):
    # the running TRC has clusters only on the legs (no knee or ankle marker at all): the static trial's condyles
    # and malleoli locate the joint centres in the shank and foot clusters
    r, out = _marker_route(raj, tmp_path, "run", "--time-range", ",".join(map(str, ID_TIME_RANGE["run"])))
    assert r.returncode == 0, r.stderr
    s = _summary(out)
    assert s["marker_map"]["name"] == "opensim_run"
    # issue 16's running band is -3.5..-0.9, but OpenSim's own Scale -> IK -> ID of this trial peaks at -3.62 (left)
    # and -3.46 N·m/kg (right) in this range: the band is widened to -4.0 on the left (docs/VALIDATION.md)
    _check_summary(s, (-4.0, -0.9))
    assert s["peak_torques"]["ankle_r"]["min_Nm_per_kg"] >= -3.6


def test_a_cluster_map_without_its_static_trial_says_which_to_give(raj, tmp_path):
    # no static trial: the map needs one; the second static of the walk has no landmarks: it says which it lacks
    subj = _subject(tmp_path / "S.toml", *SUBJECT["walk"])
    d = raj / "ExpData"
    base = ["analyze", str(d / "motion_capture_walk.trc"), "--grf", str(d / "grf_walk.mot"), "--subject", str(subj),
            "--out", str(tmp_path / "out"), "--format", "csv"]
    for extra, says in (([], "from a static trial: give the static trial (--static FILE)"),
                        (["--static", str(d / "static_walk_2.trc")], "lacks L_HJC")):
        r = run(*base, *extra, cwd=tmp_path)
        errs = [ln for ln in r.stderr.splitlines() if ln.startswith("mocap-id: error")]
        assert r.returncode == 1 and len(errs) == 1 and says in errs[0] and "Traceback" not in r.stderr


def test_a_cluster_only_trial_without_a_matching_map_stops_with_one_line(shared_data, tmp_path):
    # Sample01 has only thigh/shank/foot/pelvis clusters and no static trial: no map can place its joint centres
    f = shared_data / "c3d-org-samples" / "Sample01_Eb015pi.c3d"
    if not f.is_file():
        pytest.skip(f"{f} is absent")
    subj = _subject(tmp_path / "S.toml", 1.8, 80.0)
    r = run("analyze", str(f), "--subject", str(subj), "--out", str(tmp_path / "out"), "--format", "csv",
            cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    errs = [ln for ln in r.stderr.splitlines() if ln.startswith("mocap-id: error")]
    assert len(errs) == 1 and "no shipped marker map matches" in errs[0] and "--markers FILE.toml" in errs[0]
    # the trial's 26 labels are cut with a count: one readable line
    assert "… and 18 more" in errs[0] and len(errs[0]) < 700


def test_cast_landmark_labels_are_recognised(shared_data, tmp_path):
    # Qualisys.c3d names CAST landmarks (L_IAS, L_FLE, L_FAL, L_FCC, ...): the shipped map is picked from them
    f = shared_data / "c3d-vendor-corpus" / "Qualisys.c3d"
    if not f.is_file():
        pytest.skip(f"{f} is absent")
    subj = _subject(tmp_path / "S.toml", 1.8, 80.0)
    r = run("analyze", str(f), "--subject", str(subj), "--out", str(tmp_path / "out"), "--format", "csv",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = _summary(tmp_path / "out")
    assert s["marker_map"]["name"] == "cast_landmarks"
    assert s["marker_map"]["choice"]["why"].startswith("all 20 required labels present")


def test_a_grf_file_given_as_the_trial_says_to_use_grf(raj, tmp_path):
    r = run("analyze", str(raj / "ExpData" / "grf_walk.mot"), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 1 and "holds ground reactions" in r.stderr and "--grf" in r.stderr


def test_loads_without_grf_is_an_error(raj, tmp_path):
    r = run("analyze", str(raj / "ExpData" / "motion_capture_walk.trc"), "--loads",
            str(raj / "ID" / "grf_walk.xml"), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 1 and "give the ground-reaction file too (--grf" in r.stderr


def test_batch_manifest_takes_grf_and_loads_per_trial(raj, ik_walk, tmp_path):
    man = tmp_path / "m.toml"
    man.write_text(textwrap.dedent(f"""
        [[subjects]]
        id = "W"
        height_m = 1.829
        mass_kg = 85.0668
        sex = "male"
        side = "none"
        loads = "{raj / 'ID' / 'grf_walk.xml'}"
        trials = [{{ file = "{ik_walk}", grf = "{raj / 'ExpData' / 'grf_walk.mot'}" }}]
        [subjects.virtual_socket]
        side = "right"
        segment = "thigh"
        fraction = 0.5
    """), encoding="utf-8")
    from mocap_id.io.manifest import load_manifest

    m = load_manifest(man)
    (s,) = m.subjects
    assert s.inputs_of(ik_walk.resolve()) == {"grf": (raj / "ExpData" / "grf_walk.mot").resolve(),
                                              "loads": (raj / "ID" / "grf_walk.xml").resolve()}
    r = run("batch", str(man), "--out", str(tmp_path / "b"), "--format", "csv", "--workers", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "b" / "W" / ik_walk.stem / "summary.json").read_text(encoding="utf-8"))
    assert s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
    assert s["file"]["grf_file"]["feet_from"].endswith("grf_walk.xml")


def test_batch_manifest_takes_a_scaled_osim_subject(raj, opensim_ref, tmp_path):
    """A manifest subject ``osim = "subject_scaled.osim"`` is the model's body, like ``--subject model.osim``: the
    batch's torques equal the CLI's on the same IK trial (both tables print ``%.10g``: 1e-9 relative); a marker
    trial of the same subject takes its static trial from the manifest (``static``), as ``--static``."""
    ref = opensim_ref("walk")
    grf, loads = raj / "ExpData" / "grf_walk.mot", raj / "ID" / "grf_walk.xml"
    trc, static = raj / "ExpData" / "motion_capture_walk.trc", raj / "ExpData" / "static_walk_1.trc"
    man = tmp_path / "m.toml"
    man.write_text(f'[[subjects]]\nid = "W"\nosim = "{ref["model"]}"\nloads = "{loads}"\n'
                   f'trials = [{{ file = "{ref["ik"]}", grf = "{grf}" }},\n'
                   f'          {{ file = "{trc}", grf = "{grf}", static = "{static}" }}]\n', encoding="utf-8")
    r = run("batch", str(man), "--out", str(tmp_path / "b"), "--format", "csv", "--workers", "1",
            "--cohort-report", "", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    b = tmp_path / "b" / "W" / ref["ik"].stem
    s = json.loads((b / "summary.json").read_text(encoding="utf-8"))
    assert s["subject"]["opensim"]["lumped"]["foot"][:3] == ["talus_r", "calcn_r", "toes_r"]
    assert "talus_r + calcn_r + toes_r" in s["model_metadata"]["segment_parameters_source"]["foot"]
    # the model's digest is in the resume key: a re-scaled model is a new trial
    rec = json.loads((tmp_path / "b" / "batch_summary.json").read_text(encoding="utf-8"))["trials"][0]
    assert len(rec["key"]["subject"]["osim_sha256"]) == 64
    # the marker trial: the cluster map chosen from the labels, its joint centres located on the manifest's static
    mk = json.loads((tmp_path / "b" / "W" / trc.stem / "summary.json").read_text(encoding="utf-8"))
    assert mk["marker_map"]["name"] == "opensim_walk"
    assert "static_walk_1.trc" in mk["marker_map"]["calibration"]["knee_r"]["how"]
    assert mk["subject"]["opensim"]["lumped"]["hat"][:2] == ["pelvis", "torso"]
    r = run("analyze", str(ref["ik"]), "--grf", str(grf), "--loads", str(loads), "--subject", str(ref["model"]),
            "--out", str(tmp_path / "cli"), "--format", "csv", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import csv

    def table(folder: Path) -> np.ndarray:
        with (folder / "tables" / "torques.csv").open(encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        return np.array([[float(x[k] or "nan") for k in ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l",
                                                          "ankle_l")] for x in rows])

    np.testing.assert_allclose(table(b), table(tmp_path / "cli" / ref["ik"].stem), rtol=1e-9, atol=1e-9)


def test_manifest_osim_rules(raj, tmp_path):
    from mocap_id.errors import MissingFileError, ValidationError
    from mocap_id.io.manifest import load_manifest

    model = raj / "Model" / "Rajagopal2016.osim"
    trc = raj / "ExpData" / "motion_capture_walk.trc"
    man = tmp_path / "m.csv"
    # a CSV column; with it the subject columns may be absent
    man.write_text(f"subject_id,osim,trials\nA,{model},{trc}\n", encoding="utf-8")
    (s,) = load_manifest(man).subjects
    assert s.definition["osim"] == str(model.resolve())
    for body, err, says in (
            (f"subject_id,osim,mass_kg,trials\nA,{model},80,{trc}\n", ValidationError,
             "field(s) mass_kg cannot be given with osim"),
            (f"subject_id,osim,prosthesis,trials\nA,{model},ampro3,{trc}\n", ValidationError,
             "a subject from an OpenSim model is able-bodied"),
            (f"subject_id,osim,trials\nA,{tmp_path / 'none.osim'},{trc}\n", MissingFileError,
             "field 'osim': the file"),
            (f"subject_id,osim,trials\nA,{trc},{trc}\n", ValidationError, "must name an OpenSim model"),
            (f"subject_id,osim,trials,static\nA,{model},{trc},{tmp_path / 'st.trc'}\n", MissingFileError,
             "field 'static' of trial")):
        man.write_text(body, encoding="utf-8")
        with pytest.raises(err, match=re.escape(says)):
            load_manifest(man)
    # a static trial is for marker trials: with an IK file it is an error, not ignored
    from mocap_id.app.pipeline import analyze_file

    ik = tmp_path / "ik.mot"
    ik.write_text("Coordinates\nversion=1\nnRows=1\nnColumns=2\ninDegrees=yes\nendheader\ntime\thip_flexion_r\n"
                  "0\t1\n", encoding="utf-8")
    with pytest.raises(ValidationError, match="a static trial .* applies to marker trials only"):
        analyze_file(ik, static=raj / "ExpData" / "static_walk_1.trc")


def test_manifest_grf_rules(raj, tmp_path):
    from mocap_id.errors import ValidationError
    from mocap_id.io.manifest import load_manifest

    trc = raj / "ExpData" / "motion_capture_walk.trc"
    grf = raj / "ExpData" / "grf_walk.mot"
    man = tmp_path / "m.csv"
    man.write_text("subject_id,height_m,mass_kg,sex,side,trials,grf,loads\n"
                   f"A,1.8,80,male,none,{trc};{raj / 'ExpData' / 'motion_capture_run.trc'},{grf},\n",
                   encoding="utf-8")
    with pytest.raises(ValidationError, match=r"field 'grf' belongs to one trial but the subject lists 2"):
        load_manifest(man)
    man.write_text("subject_id,height_m,mass_kg,sex,side,trials,grf,loads\n"
                   f"A,1.8,80,male,none,{trc},{grf},{raj / 'ID' / 'grf_walk.xml'}\n"
                   f"A,,,,,{raj / 'ExpData' / 'motion_capture_run.trc'},,\n", encoding="utf-8")
    (s,) = load_manifest(man).subjects
    assert s.inputs_of(trc.resolve())["grf"] == grf.resolve()
    assert s.inputs_of((raj / "ExpData" / "motion_capture_run.trc").resolve()) == {}


def test_an_ik_file_with_static_or_markers_is_an_error_not_ignored(raj, tmp_path):
    ik = tmp_path / "ik.mot"  # the route is refused before the file is analyzed: a minimal IK file is enough
    ik.write_text("Coordinates\nversion=1\nnRows=1\nnColumns=2\ninDegrees=yes\nendheader\ntime\thip_flexion_r\n"
                  "0\t1\n", encoding="utf-8")
    r = run("analyze", str(ik), "--static", str(raj / "ExpData" / "static_walk_1.trc"), "--out",
            str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 1 and "apply to marker trials only" in r.stderr


def test_sto_works_like_mot_for_ik_and_grf(raj, ik_walk, tmp_path):
    ik = tmp_path / "ik_walk.sto"
    ik.write_bytes(ik_walk.read_bytes())
    grf = tmp_path / "grf_walk.sto"
    grf.write_bytes((raj / "ExpData" / "grf_walk.mot").read_bytes())
    subj = _subject(tmp_path / "S.toml", 1.829, 85.0668)
    r = run("analyze", str(ik), "--grf", str(grf), "--loads", str(raj / "ID" / "grf_walk.xml"), "--subject",
            str(subj), "--out", str(tmp_path / "out"), "--format", "csv", "--time-range", "0.45,1.8",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = _summary(tmp_path / "out")
    assert s["file"]["format"] == "STO" and s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
