"""Marker maps and landmarks (docs/THEORY.md §Pipeline item 3): shipped maps, the Harrington hip-joint-centre
regression against a hand computation, alternatives, gap handling (cubic fill, long/leading/trailing gaps,
all-NaN), missing markers, TOML validation, and the real Gait.c3d / leg2d files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.errors import DataQualityError, MissingFieldError, MissingFileError, ValidationError
from mocap_id.io.maps import load_marker_map, marker_map_from_mapping, shipped_marker_maps
from mocap_id.kinematics.frame import SagittalFrame, sagittal_frame_of
from mocap_id.kinematics.markers import (
    GapFilledWarning,
    LandmarkDef,
    MarkerMap,
    Point,
    fill_gaps,
    landmarks,
    usable_frames,
)

N = 200


def _const(p, n=N):
    return np.tile(np.asarray(p, dtype=float), (n, 1))


def _pelvis(tilt=0.0, pw=0.25, pd=0.17, n=N):
    """World-frame pelvis markers: mid-ASIS at (1, 0.95, 0), ASIS ±pw/2 in z, PSIS pd behind along a line
    tilted ``tilt`` rad (anterior end down for tilt > 0)."""
    mid = np.array([1.0, 0.95, 0.0])
    back = np.array([-np.cos(tilt), np.sin(tilt), 0.0]) * pd
    m = {
        "RASI": mid + [0, 0, pw / 2],
        "LASI": mid - [0, 0, pw / 2],
        "RPSI": mid + back + [0, 0, 0.05],
        "LPSI": mid + back - [0, 0, 0.05],
    }
    return {k: _const(v, n) for k, v in m.items()}


# ------------------------------------------------------------------------------------------------------------
# shipped maps


def test_shipped_maps_load():
    assert {"plugin_gait", "leg2d"} <= set(shipped_marker_maps())
    pig = load_marker_map("plugin_gait")
    assert set(pig.landmarks) == {
        f"{a}_{s}" for a in ("hip", "knee", "ankle", "heel", "toe") for s in "lr"
    } | {"shoulder"}
    assert "Harrington" in pig.landmarks["hip_r"].note and any("Harrington" in r for r in pig.references)
    assert pig.foot_offset == {"l": 0.0, "r": 0.0}
    leg = load_marker_map("leg2d")
    assert {k: d.origin.describe() for k, d in leg.landmarks.items()} == {
        "shoulder": "RSHO",
        "hip_r": "RGTRO",
        "knee_r": "RLEK",
        "ankle_r": "RLM",
        "heel_r": "RHEE",
        "toe_r": "RMT5",
    }


@pytest.mark.parametrize("tilt", [0.0, 0.2, -0.15])
def test_harrington_hip_centre_in_pelvis_axes(tilt):
    """Hand computation of Harrington et al. (2007), sagittal adaptation: from mid-ASIS, along the PSIS → ASIS
    line e1: −0.24 PD − 9.9 mm; along e2 (e1 turned +90° about z): −0.30 PW − 10.9 mm; z: ±(0.33 PW + 7.3 mm).
    The offset turns with the pelvis (tilt)."""
    pw, pd = 0.25, 0.17
    m = _pelvis(tilt, pw, pd)
    pd3 = float(
        np.linalg.norm(np.mean([m["RASI"][0], m["LASI"][0]], 0) - np.mean([m["RPSI"][0], m["LPSI"][0]], 0))
    )
    L = landmarks(m, load_marker_map("plugin_gait"), names=["hip_r", "hip_l"], frame=SagittalFrame.world())
    e1 = np.array([np.cos(tilt), -np.sin(tilt)])
    e2 = np.array([-e1[1], e1[0]])
    mid = np.array([1.0, 0.95])
    a, b = -0.24 * pd3 - 0.0099, -0.30 * pw - 0.0109
    for side, sz in (("r", 1), ("l", -1)):
        np.testing.assert_allclose(L[f"hip_{side}"][:, :2], _const(mid + a * e1 + b * e2)[:, :2], atol=1e-12)
        np.testing.assert_allclose(L[f"hip_{side}"][:, 2], sz * (0.33 * pw + 0.0073), atol=1e-12)
    assert pd3 == pytest.approx(
        pd, abs=1e-12
    )  # PSIS markers are offset in z only by ±0.05 about the mid-line


def test_sacral_marker_replaces_psis():
    """Gait.c3d-style pelvis: no RPSI/LPSI, a VSAC marker: the same regression with PD from VSAC."""
    m = _pelvis(0.1)
    vsac = (m["RPSI"] + m["LPSI"]) / 2
    with_psis = landmarks(m, load_marker_map("plugin_gait"), names=["hip_r"], frame=SagittalFrame.world())
    m2 = {"RASI": m["RASI"], "LASI": m["LASI"], "VSAC": vsac}
    with_vsac = landmarks(m2, load_marker_map("plugin_gait"), names=["hip_r"], frame=SagittalFrame.world())
    np.testing.assert_allclose(with_vsac["hip_r"], with_psis["hip_r"], atol=1e-12)


def test_offsets_need_a_frame_and_are_applied_in_world_axes():
    mm = MarkerMap("t", {"knee_r": LandmarkDef(Point.of("K"), offset=(0.0, -0.05, 0.01))})
    lab = {"K": _const([2.0, 0.3, 0.5])}  # Z-up lab walking +Y: world (x, y, z) = lab (y, z, x)
    with pytest.raises(ValidationError, match="pass frame="):
        landmarks(lab, mm)
    L = landmarks(lab, mm, frame=SagittalFrame.from_axes("+z", "+y"))
    np.testing.assert_allclose(L["knee_r"][0], [0.3, 0.5 - 0.05, 2.0 + 0.01], atol=1e-15)


def test_label_matching_prefix_and_case():
    mm = MarkerMap(
        "t", {"knee_r": LandmarkDef.marker("RKNE"), "ankle_r": LandmarkDef.marker(["RANK", "RMED"])}
    )
    m = {"Subject:rkne": _const([1, 2, 3]), "RANK": _const([0, 0, 0]), "Subject:RMED": _const([2, 0, 0])}
    L = landmarks(m, mm)
    np.testing.assert_array_equal(L["knee_r"][0], [1, 2, 3])
    np.testing.assert_array_equal(L["ankle_r"][0], [1, 0, 0])  # mean of the two


def test_missing_marker_lists_missing_and_available():
    m = {k: v for k, v in _pelvis().items() if k != "LASI"}
    m["RKNE"] = _const([1, 0.5, 0.1])
    with pytest.raises(MissingFieldError) as e:
        landmarks(
            m,
            load_marker_map("plugin_gait"),
            names=["hip_r", "knee_r", "ankle_r"],
            frame=SagittalFrame.world(),
        )
    msg = str(e.value)
    assert "LASI" in msg and "RANK" in msg  # missing
    assert "markers: RASI, RPSI, LPSI, RKNE" in msg  # and what there is
    assert "hip_r needs mean(RASI, LASI)" in msg


def test_unknown_landmark_selection():
    with pytest.raises(MissingFieldError, match="does not define"):
        landmarks({}, load_marker_map("leg2d"), names=["knee_l"])


# ------------------------------------------------------------------------------------------------------------
# gaps


def _cubic(n=N):
    t = np.arange(n) / 100.0
    return np.column_stack([0.3 + 1.2 * t - 0.5 * t**2 + 0.2 * t**3, 0.9 + 0.1 * t**3, 0.05 * t**2])


def test_short_gaps_are_cubic_spline_filled_with_a_warning():
    x = _cubic()
    y = x.copy()
    y[100:105] = np.nan
    y[150, 1] = np.inf  # one bad coordinate makes the frame missing
    with pytest.warns(
        GapFilledWarning, match=r"marker RKNE of trial walk03.c3d: 2 gap.*frames 100–104 \(5\), frame 150"
    ):
        out = fill_gaps(y, name="RKNE", source="walk03.c3d")
    # a not-a-knot cubic spline reproduces a cubic polynomial: 1e-12 m = rounding at ~1 m coordinates
    np.testing.assert_allclose(out, x, atol=1e-12)


def test_linear_option_differs_from_cubic_on_a_cubic():
    x = _cubic()
    y = x.copy()
    y[100:108] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GapFilledWarning)
        lin = fill_gaps(y, method="linear")
        cub = fill_gaps(y)
    np.testing.assert_allclose(cub, x, atol=1e-12)
    assert np.abs(lin - x).max() > 1e-5  # the chord of a curved path over 8 frames is off by > 10 µm


def test_long_gap_names_marker_frames_trial_and_limit():
    y = _cubic()
    y[120:165] = np.nan
    with pytest.raises(DataQualityError) as e:
        fill_gaps(y, name="RKNE", source="walk03.c3d", max_gap=10, rate=100.0)
    assert str(e.value) == (
        "marker RKNE missing in frames 120–164 of trial walk03.c3d; gap 45 frames "
        "(0.45 s at 100 Hz) > max_gap 10"
    )


def test_leading_trailing_and_all_nan():
    y = _cubic()
    y[:5] = np.nan
    with pytest.raises(DataQualityError, match="missing in frames 0–4, before its first valid frame 5"):
        fill_gaps(y, name="RHEE")
    y = _cubic()
    y[-3:] = np.nan
    with pytest.raises(DataQualityError, match=f"frames {N - 3}–{N - 1}, after its last valid frame {N - 4}"):
        fill_gaps(y, name="RHEE")
    with pytest.raises(DataQualityError, match="RHEE has no valid sample"):
        fill_gaps(np.full((10, 3), np.nan), name="RHEE")


def test_landmarks_fill_and_report_every_marker():
    m = {"RKNE": _cubic(), "RANK": _cubic() - [0, 0.4, 0]}
    m["RKNE"] = m["RKNE"].copy()
    m["RKNE"][50:53] = np.nan
    mm = MarkerMap("t", {"knee_r": LandmarkDef.marker("RKNE"), "ankle_r": LandmarkDef.marker("RANK")})
    with pytest.warns(GapFilledWarning, match="RKNE.*frames 50–52"):
        L = landmarks(m, mm, source="x.c3d")
    np.testing.assert_allclose(L["knee_r"], _cubic(), atol=1e-12)
    m["RANK"] = m["RANK"].copy()
    m["RANK"][10:40] = np.nan
    m["RKNE"][:2] = np.nan
    with pytest.raises(DataQualityError) as e:
        landmarks(m, mm, source="x.c3d")
    assert "marker RKNE missing in frames 0–1 of trial x.c3d" in str(e.value)
    assert "marker RANK missing in frames 10–39 of trial x.c3d; gap 30 frames > max_gap 10" in str(e.value)


# ------------------------------------------------------------------------------------------------------------
# TOML


def test_toml_map_round_trip_and_validation(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text(
        'name = "lab"\n[foot_offset_rad]\nr = 0.1\n[landmarks]\nknee_r = "K"\n'
        'shoulder = { any = [["A", "B"], "C"] }\n'
        '[landmarks.hip_r]\norigin = "H"\noffset_m = [0.0, -0.02, 0.0]\n',
        encoding="utf-8",
    )
    mm = load_marker_map(p)
    assert mm.source == str(p) and mm.foot_offset == {"r": 0.1}
    assert mm.landmarks["shoulder"].origin.describe() == "mean(A, B) or C"
    L = landmarks(
        {"K": _const([1, 0.5, 0]), "C": _const([1, 1.4, 0]), "H": _const([1, 0.9, 0])},
        mm,
        frame=SagittalFrame.world(),
    )
    np.testing.assert_allclose(L["hip_r"][0], [1, 0.88, 0], atol=1e-15)
    np.testing.assert_array_equal(L["shoulder"][0], [1, 1.4, 0])  # the alternative C: A and B are absent


@pytest.mark.parametrize(
    "body, match",
    [
        ('[landmarks]\nkne_r = "K"\n', r"unknown landmark\(s\) kne_r"),
        ('colour = 1\n[landmarks]\nknee_r = "K"\n', r"unknown field\(s\) colour"),
        ("[landmarks]\nknee_r = 3\n", "a point is a marker name"),
        ('[landmarks.hip_r]\norigin = "H"\noffset_m = [1, 2]\n', "offset_m must be a list of 3 numbers"),
        ('[landmarks.hip_r]\norigin = "H"\nframe = "axis"\n', "needs axis"),
        ('[landmarks.hip_r]\norigin = "H"\nshift = 1\n', r"unknown field\(s\) shift"),
        ('[foot_offset_rad]\nr = 2.0\n[landmarks]\nknee_r = "K"\n', "foot_offset r must be an angle"),
        ("[landmarks]\n", "non-empty table"),
    ],
)
def test_bad_maps_are_refused_with_file_and_field(tmp_path, body, match):
    p = tmp_path / "bad.toml"
    p.write_text(body, encoding="utf-8")
    with pytest.raises(ValidationError, match=match) as e:
        load_marker_map(p)
    assert "bad.toml" in str(e.value)


def test_missing_map_files():
    with pytest.raises(MissingFileError, match="shipped maps: .*plugin_gait"):
        load_marker_map("vicon_full_body")
    with pytest.raises(MissingFileError, match="does not exist"):
        load_marker_map("/nonexistent/lab.toml")
    with pytest.raises(ValidationError):
        marker_map_from_mapping({"landmarks": {"knee_r": {"any": []}}})


# ------------------------------------------------------------------------------------------------------------
# real files


@pytest.fixture(scope="module")
def gait(shared_data):
    from mocap_id.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_c3d(shared_data / "gait-c3d" / "Gait.c3d")


def test_gait_c3d_plugin_gait_landmarks(gait):
    """Gait.c3d: Plug-in-Gait labels with a sacral marker (VSAC) and duplicated labels, which read_c3d renames
    (RKNE_2, RANK_2, ...: medial markers by their position). Valid frames 133-326 only."""
    assert {"RKNE_2", "RANK_2", "LKNE_2", "LANK_2"} <= set(gait.markers)
    frame = sagittal_frame_of(gait)
    pig = load_marker_map("plugin_gait")
    with pytest.raises(DataQualityError, match=r"missing in frames 0–132 of trial .*Gait.c3d, before"):
        landmarks(gait.markers, pig, frame=frame, source=gait.source)
    sl = usable_frames(gait.markers, pig)
    assert (sl.start, sl.stop) == (133, 327)
    L = landmarks({k: v[sl] for k, v in gait.markers.items()}, pig, frame=frame, source=gait.source)
    w = frame.markers_to_world({k: v[sl] for k, v in gait.markers.items()})
    mid_asis = (w["RASI"] + w["LASI"]) / 2
    d = L["hip_r"] - mid_asis
    # Harrington: PD ~0.19 m, PW ~0.25 m -> 5.5 cm behind and 8.6 cm below mid-ASIS, 9 cm lateral (pelvis tilt
    # turns e1 a few degrees: 1 cm bounds)
    assert np.all((-0.07 < d[:, 0]) & (d[:, 0] < -0.04)) and np.all((-0.10 < d[:, 1]) & (d[:, 1] < -0.07))
    np.testing.assert_allclose(L["hip_r"][:, 2] - L["hip_l"][:, 2], 2 * (0.33 * 0.2498 + 0.0073), atol=0.01)
    # knees ~0.37-0.42 m below the hip centres, ankles at ~0.1 m, heels behind toes (world +x forward)
    assert 0.3 < np.median(L["hip_r"][:, 1] - L["knee_r"][:, 1]) < 0.45
    assert np.median(L["toe_r"][:, 0] - L["heel_r"][:, 0]) > 0.1


def test_leg2d_map_on_the_leg2d_file(shared_data):
    from mocap_id.io.delimited import read_delimited

    trial = read_delimited(shared_data / "leg2d-winter-method" / "rawdata.txt", "leg2d")
    frame = sagittal_frame_of(trial)
    with pytest.warns(GapFilledWarning) as rec:
        L = landmarks(
            trial.markers, load_marker_map("leg2d"), frame=frame, source=trial.source, rate=trial.rate
        )
    msgs = " | ".join(str(r.message) for r in rec)
    assert (
        "marker RSHO" in msgs
        and "frame 50 (1)" in msgs
        and "marker RLM" in msgs
        and "frames 43–46 (4)" in msgs
    )
    ok = np.isfinite(trial.markers["RLEK"]).all(1)
    np.testing.assert_array_equal(L["knee_r"][ok], trial.markers["RLEK"][ok])  # valid samples untouched
    assert np.isfinite(L["knee_r"]).all()
