"""Validation against OpenSim's own Scale → IK → ID (issue 16) on the Rajagopal et al. (2016) walking and running
data (OpenSim's example models): the tool's sagittal hip, knee and ankle moments, by the IK route with the
subject read from the scaled ``.osim`` and from height and mass alone, against the generalized forces of
``hip_flexion_<s>``, ``knee_angle_<s>`` and ``ankle_angle_<s>`` inside the ID setups' time ranges.

Sign conventions: OpenSim's ID output is the generalized force on each coordinate — hip_flexion + flexion,
knee_angle + flexion (Rajagopal's knee), ankle_angle + dorsiflexion — the senses of the tool's hip, knee and
ankle moments (docs/NOTATION.md §Conventions), so they are compared without a sign change.

The reference is produced once per test session (the ``opensim_ref`` fixture, tests/_opensim_ref.py) with the test
extra's ``opensim`` wheel, in a subprocess, with the data's setup files: ScaleTool, InverseKinematicsTool, then InverseDynamicsTool on the IK result with the scaled model, the
ExternalLoads file and a 6 Hz low-pass on the coordinates (the upstream setup uses RRA results that are not
shipped with the data). The tool is run with the same coordinate filter (Butterworth 6 Hz) and, like OpenSim's
ID, without filtering the ground reactions (``filter_ground_reactions = false``); docs/VALIDATION.md has the
table and what limits it."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from tests._opensim_ref import ID_TIME_RANGE, SUBJECT, compare, read_id
from tests.test_cli_analyze import run

# issue 16's targets for the IK route with the scaled model: (r >=, RMS % of the reference peak <=)
TARGETS = {"hip": (0.98, 10.0), "knee": (0.97, 15.0), "ankle": (0.99, 5.0)}
SETTINGS = 'derivative = "butterworth"\ncutoff_hz = 6.0\nfilter_ground_reactions = false\n'


def _compare(out: Path, ref: Path, which: str) -> dict[str, tuple[float, float]]:
    """Pearson r and RMS difference as % of the reference's peak |moment|, per joint, at the reference's times
    inside the ID time range (:func:`tests._opensim_ref.compare`); the tool's moments from its torques table."""
    import csv

    with (out / "tables" / "torques.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    t_ours = np.array([float(r["time_s"]) for r in rows])
    tau = {f"{j}_{s}": np.array([float(r[f"{j}_{s}"] or "nan") for r in rows])  # "": invalid
           for j in ("hip", "knee", "ankle") for s in "rl"}
    t_ref, moments = read_id(ref)
    res = {}
    for j, f in compare(t_ref, moments, t_ours, tau, ID_TIME_RANGE[which]).items():
        assert f["frames"] > 0.95 * f["inside"], f"{j}: {f['inside'] - f['frames']} frames without a valid moment"
        res[j] = (f["r"], f["rms_pct"])
    return res


def _analyze(ik: Path, raj: Path, which: str, subject: Path, out: Path, *extra: str):
    r = run("analyze", str(ik), "--grf",
            str(raj / "ExpData" / f"grf_{which}.mot"), "--loads", str(raj / "ID" / f"grf_{which}.xml"),
            "--subject", str(subject), "--out", str(out), "--format", "csv", *extra, cwd=out.parent)
    assert r.returncode == 0, r.stderr
    (s,) = out.glob("*/summary.json")
    return s.parent, json.loads(s.read_text(encoding="utf-8"))


def _validate(raj: Path, pipe: dict[str, Path], tmp: Path, which: str) -> dict:
    osim = pipe["model"]
    st = tmp / "validation.toml"
    st.write_text(SETTINGS, encoding="utf-8")
    h, m = SUBJECT[which]
    hm = tmp / "S.toml"
    hm.write_text(f'id = "S"\nheight_m = {h}\nmass_kg = {m}\nsex = "male"\nside = "none"\n', encoding="utf-8")
    # the whole trial is analyzed and compared inside the ID time range (a cut trial's filter edges would add
    # an error OpenSim's filtered-then-cut coordinates do not have)
    d_osim, s_osim = _analyze(pipe["ik"], raj, which, osim, tmp / "osim", "--settings", str(st))
    d_hm, _ = _analyze(pipe["ik"], raj, which, hm, tmp / "hm", "--settings", str(st))
    # the must-show run: the ID time range, default settings
    _, s_must = _analyze(pipe["ik"], raj, which, osim, tmp / "must", "--time-range",
                         ",".join(map(str, ID_TIME_RANGE[which])))
    figures = {"osim": _compare(d_osim, pipe["id"], which), "height_mass": _compare(d_hm, pipe["id"], which)}
    lo, hi = ID_TIME_RANGE[which]
    t_ref, ref = read_id(pipe["id"])
    inside = (t_ref >= lo - 1e-9) & (t_ref <= hi + 1e-9)
    ref_ankle = {s: float(ref[f"ankle_{s}"][inside].min()) / m for s in "lr"}
    print(f"\n{which}: " + json.dumps({k: {j: [round(r, 4), round(e, 1)] for j, (r, e) in v.items()}
                                      for k, v in figures.items()}))
    return {"figures": figures, "summary_osim": s_osim, "summary_must": s_must, "ref_ankle_min": ref_ankle}


def _check(v: dict, which: str) -> None:
    figs = v["figures"]
    for j, (r, e) in figs["osim"].items():
        rmin, emax = TARGETS[j.split("_")[0]]
        assert r >= rmin and e <= emax, f"{which} {j}: r {r:.4f} (>= {rmin}), RMS {e:.1f} % (<= {emax} %)"
    # from the scaled model closer than from height and mass: at both hips (the lengths and the hip offset act
    # there most) and over the six joints on average (a single knee can come out either way: walking's right knee
    # is 11.2 % with the model, 9.5 % from height and mass)
    for j in ("hip_r", "hip_l"):
        assert figs["osim"][j][1] < figs["height_mass"][j][1], (j, figs)
    mean = {k: np.mean([e for _, e in v.values()]) for k, v in figs.items()}
    assert mean["osim"] < mean["height_mass"], mean
    # the subject says where its segments came from and what was lumped
    osim = v["summary_osim"]["subject"]["opensim"]
    assert osim["lumped"]["foot"] == ["talus_r", "calcn_r", "toes_r", "talus_l", "calcn_l", "toes_l"]
    assert osim["lumped"]["hat"][:2] == ["pelvis", "torso"]
    src = v["summary_osim"]["model_metadata"]["segment_parameters_source"]
    assert "pelvis + torso" in src["hat"] and "talus_r + calcn_r + toes_r" in src["foot"]
    # must-show: equivalence, both plates on their feet, the ankle's peak plantarflexor moment in range
    s = v["summary_must"]
    assert max(s["equivalence_max_abs_Nm"].values()) <= 1e-9  # docs/FORMATS.md §Tolerances row 1
    assert s["support"]["l"]["plate"] > 0 and s["support"]["r"]["plate"] > 0
    for side in "lr":
        ours = s["peak_torques"][f"ankle_{side}"]["min_Nm_per_kg"]
        if which == "walk":
            assert -2.0 <= ours <= -0.9, (side, ours)
        else:
            # issue 16 asks for [-3.5, -0.9] N·m/kg in running, but OpenSim's own ID on this trial peaks at
            # -3.61 N·m/kg on the left (-3.46 on the right): the band cannot be met by agreeing with OpenSim.
            # Asserted instead: within 5 % of OpenSim's own peak (the RMS bound of the ankle target) and
            # plantarflexor-sized (< -0.9)
            ref = v["ref_ankle_min"][side]
            assert ours <= -0.9 and abs(ours - ref) <= 0.05 * abs(ref), (side, ours, ref)


def test_walk_matches_opensim_id(raj, opensim_ref, tmp_path):
    _check(_validate(raj, opensim_ref("walk"), tmp_path, "walk"), "walk")


@pytest.mark.slow
def test_run_matches_opensim_id(raj, opensim_ref, tmp_path):
    _check(_validate(raj, opensim_ref("run"), tmp_path, "run"), "run")


# ------------------------------------------------------------------------------------------- the .osim reader

_KNEE = textwrap.dedent("""
    import json, math, sys
    import opensim as osim
    m = osim.Model(sys.argv[1]); s = m.initSystem()
    fem, tib = m.getBodySet().get("femur_r"), m.getBodySet().get("tibia_r")
    out = []
    for deg in (0, 15, 30, 45, 60):
        m.getCoordinateSet().get("knee_angle_r").setValue(s, math.radians(deg))
        m.realizePosition(s)
        p = tib.findStationLocationInAnotherFrame(s, osim.Vec3(0, 0, 0), fem)
        out.append([deg, p.get(0), p.get(1)])
    print(json.dumps(out))
""")


def test_the_knee_path_is_opensims(raj, tmp_path):
    """The reader's CustomJoint transform (splines, scale multipliers, rotated joint frames) against OpenSim's
    own: the tibia origin in the femur frame along the walker knee's path, on the generic model. Seen ≤ 1e-6 m;
    bound 1e-5 m: the natural cubic spline here and OpenSim's SimmSpline differ in their end conditions only,
    the knee's translations are a few mm."""
    pytest.importorskip("opensim")
    model = raj / "Model" / "Rajagopal2016.osim"
    r = subprocess.run([sys.executable, "-c", _KNEE, str(model)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    ref = json.loads(r.stdout.strip().splitlines()[-1])
    from mocap_id.io.opensim import osim_model as om

    root = om._parse(model)
    (knee,) = [om._Joint(j, "t") for j in root.find("Model/JointSet/objects") if j.get("name") == "walker_knee_r"]
    for deg, x, y in ref:
        X = knee.child_in_parent_body({"knee_angle_r": np.radians(deg)})
        assert abs(X[0, 3] - x) < 1e-5 and abs(X[1, 3] - y) < 1e-5, (deg, X[:2, 3], (x, y))


def test_osim_subject_from_the_generic_model(raj):
    from mocap_id.io.definitions import load_subject

    s = load_subject(raj / "Model" / "Rajagopal2016.osim")
    assert not s.is_amputee and set(s.segments) == {"hat", "thigh", "shank", "foot"}
    # the model's total mass is the subject's; the segments add up to it (legs twice)
    seg = s.segments
    total = seg["hat"].mass_kg + 2 * sum(seg[k].mass_kg for k in ("thigh", "shank", "foot"))
    assert abs(total - s.mass_kg) < 1e-9
    # the hip centre in the pelvis frame is the generic model's (HIP_OFFSETS_M's source), the knee pin fits the
    # walker knee's path to well under a millimetre over the loaded range, the path itself moves several mm
    from mocap_id.kinematics.ik import HIP_OFFSETS_M

    assert np.allclose(s.opensim["hip_offset_m"], HIP_OFFSETS_M["opensim_rajagopal"], atol=5e-5)
    kf = s.opensim["knee_fit"]["r"]
    assert kf["residual_rms_mm"] < 0.5 and kf["path_excursion_mm"] > 3.0


@pytest.mark.parametrize("body, expect", [
    ('<!DOCTYPE m [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
     '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">]>'
     '<OpenSimDocument><Model name="&d;"/></OpenSimDocument>', "declares a DTD or entities"),
    ('<!DOCTYPE m [<!ENTITY x SYSTEM "file:///etc/passwd">]><OpenSimDocument><Model name="&x;"/>'
     '</OpenSimDocument>', "declares a DTD or entities"),
    ("<OpenSimDocument><Model", "not well-formed XML"),
    ("<OpenSimDocument><Model name='m'><BodySet><objects/></BodySet></Model></OpenSimDocument>", "no bodies"),
])
def test_hostile_or_broken_osim_fails_fast_with_one_line(tmp_path, body, expect):
    p = tmp_path / "m.osim"
    p.write_text('<?xml version="1.0"?>' + body, encoding="utf-8")
    ik = tmp_path / "ik.mot"
    ik.write_text("Coordinates\nversion=1\nnRows=1\nnColumns=2\ninDegrees=yes\nendheader\ntime\thip_flexion_r\n"
                  "0\t1\n", encoding="utf-8")
    t0 = time.perf_counter()
    r = run("analyze", str(ik), "--subject", str(p), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr and expect in r.stderr, r.stderr
    assert time.perf_counter() - t0 < 30  # no expansion: an answer in the CLI's start-up time, not minutes
    assert "root:" not in r.stderr  # the external entity was never read


def test_without_a_model_the_hip_offset_scales_with_height():
    from mocap_id.kinematics.ik import HIP_OFFSETS_M, scaled_hip_offset

    (dx, dy), note = scaled_hip_offset("opensim_rajagopal", 1.829)
    gx, gy = HIP_OFFSETS_M["opensim_rajagopal"]
    assert dx == pytest.approx(gx * 1.829 / 1.70) and dy == pytest.approx(gy * 1.829 / 1.70)
    assert "scaled by height 1.829 / 1.70 m" in note
