"""Fast known-answer tests for the kinematics floor that kill the survivors of a `benchmarks/mutation.py` run
(docs/VALIDATION.md §Mutation testing): each input is built here — an unlabelled marker cloud, a walk that turns
around, a marker map's own definitions, a stride of a heel moving at a known speed — so every expected value
follows from the construction or from the documented rule, not from the code's own output."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.errors import DataQualityError, ValidationError
from mocap_id.io.maps import load_marker_map
from mocap_id.kinematics.derivatives import differentiate
from mocap_id.kinematics.events import GaitEvent
from mocap_id.kinematics.frame import FrameWarning, SagittalFrame, detect_sagittal_frame
from mocap_id.kinematics.gait_cycles import spatiotemporal
from mocap_id.kinematics.markers import LandmarkDef, MarkerMap, Point, fill_gaps, landmarks
from mocap_id.kinematics.plates import FootLandmarks, noise_threshold

RATE = 100.0  # Hz
T = np.arange(200) / RATE  # s, 2 s


def _cloud(z, y=None, x=None, speed=1.0):
    """Unlabelled markers (no body-part label is recognised) at fixed heights z (m) walking along +x."""
    y = y or [0.0] * len(z)
    x = x or [0.0] * len(z)
    return {f"M{i}": np.column_stack([x[i] + speed * T, y[i] + 0 * T, z[i] + 0 * T]) for i in range(len(z))}


# ------------------------------------------------------------------------------------------------ derivatives


def test_butterworth_reports_its_padding_in_seconds():
    """The edge padding is three periods of the cut-off (docstring of zero_lag_butterworth): at 100 Hz and 6 Hz,
    ceil(3 x 100 / 6) = 50 samples = 0.5 s; `pad_s` is that count times the sample interval."""
    t = np.arange(301) / RATE
    s = differentiate(t, np.sin(2 * np.pi * t), method="butterworth", cutoff_hz=6.0).settings
    assert s["pad_samples"] == 50
    # 50 x 0.01 s: exact up to the rounding of 0.01 (1e-12 s)
    assert s["pad_s"] == pytest.approx(0.5, abs=1e-12)


# ------------------------------------------------------------------------------------------------ frame


def test_three_unlabelled_markers_are_enough_for_the_vertical():
    """Three markers is the documented minimum of the cloud rule: tallest along z (1.45 m), lowest at 0.05 m."""
    f = detect_sagittal_frame(_cloud([0.05, 0.9, 1.5], [0.0, 0.1, -0.1]), rate=RATE)
    assert (f.vertical_axis, f.forward_axis) == ("+z", "+x")


@pytest.mark.parametrize("z, x", [
    ([0.05, 0.5, 1.0, 0.3], [0.0, 0.9, 0.2, 0.4]),  # tall enough (0.95 m) but x nearly as tall (0.9 m)
    ([0.05, 0.5, 0.2, 0.3], [0.0, 0.0, 0.0, 0.0]),  # clearly tallest along z, but only 0.45 m: no body
])
def test_a_cloud_without_a_clearly_tallest_axis_of_body_height_is_refused(z, x):
    """The rule needs both: extent >= 0.8 m and >= 1.3 x the next axis's."""
    with pytest.raises(DataQualityError, match="no clearly tallest axis"):
        detect_sagittal_frame(_cloud(z, [0.0, 0.1, -0.1, 0.0], x), rate=RATE)


@pytest.mark.parametrize("up, expected", [(["+z", "+z"], "+z"), (["-z"], "-z")])
def test_plate_normal_decides_the_vertical_sign_when_no_marker_is_near_the_floor(up, expected):
    """Markers 1.0-2.5 m up (neither end near the floor): the plates' agreeing upward normal gives the sign."""
    m = _cloud([1.0, 1.9, 2.5, 1.5], [0.0, 0.1, -0.1, 0.0])
    f = detect_sagittal_frame(m, rate=RATE, hints={"axis_hints": {"plate_up": up}})
    assert f.vertical_axis == expected
    with pytest.raises(DataQualityError, match="cannot detect the sign"):  # plates that disagree are no hint
        detect_sagittal_frame(m, rate=RATE, hints={"axis_hints": {"plate_up": ["+z", "-z"]}})


def test_a_short_out_and_back_walk_is_flagged_as_reversing():
    """0.7 s forward then 0.7 s back at 0.5 m/s (0.35 m each way): both passes outlast min_pass_s (0.5 s) at
    well over min_walking_speed (0.2 m/s), so the turn at frame 70 must be reported, with the forward axis
    given (the reversal check then runs on its own) — also for a walk shorter than 1 m and with the velocity
    smoothed over 0.25 s (a 1 s window would blur 0.7 s passes below the speed)."""
    v = np.r_[np.full(70, 0.5), np.full(70, -0.5)] / RATE
    x = np.r_[0.0, np.cumsum(v)]
    m = {f"M{i}": np.column_stack([x + 0.1 * i, 0.1 * i + 0 * x, h + 0 * x]) for i, h in enumerate([0.05, 0.9, 1.5])}
    with pytest.warns(FrameWarning, match=r"reverses at frame\(s\) 70 "):
        detect_sagittal_frame(m, vertical="z", forward="x", rate=RATE)


# ------------------------------------------------------------------------------------------------ gait cycles


def test_a_stride_starting_on_the_first_sample_has_a_length():
    """A heel moving at 1.2 m/s: a stride from t[0] = 0 s to 1 s is 1.2 m long (the span is inclusive), and
    one whose strike lies before the first sample has no length (NaN, not an extrapolation)."""
    t = np.arange(301) / RATE  # 0-3 s
    heel = np.column_stack([1.2 * t, 0 * t])
    foot = FootLandmarks(heel=heel, toe=heel + [0.2, 0.0], ankle=None)
    evs = [GaitEvent(x, s, k, "file") for s, k, x in [
        ("l", "strike", 0.0), ("l", "off", 0.6), ("l", "strike", 1.0), ("l", "off", 1.6), ("l", "strike", 2.0),
        ("r", "strike", -0.5), ("r", "off", 0.1), ("r", "strike", 0.5), ("r", "off", 1.1), ("r", "strike", 1.5)]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the out-of-span event's warning is not what is tested
        per = spatiotemporal(evs, {"l": foot, "r": foot}, t).per_stride
    left = per[per["side"] == "l"].sort_values("strike_s")
    # 1.2 m/s x 1.0 s, interpolation of a linear signal: rounding only
    assert left["stride_length_m"].iloc[0] == pytest.approx(1.2, abs=1e-9)
    right = per[per["side"] == "r"].sort_values("strike_s")
    assert np.isnan(right["stride_length_m"].iloc[0])
    assert right["stride_length_m"].iloc[1] == pytest.approx(1.2, abs=1e-9)  # same rule inside the span


# ------------------------------------------------------------------------------------------------ markers


def test_role_labels_feet_are_the_maps_heel_toe_and_ankle_markers():
    """Plug-in Gait's map defines heel, toe and ankle by LHEE/LTOE/LANK (and R…): those are the foot markers."""
    roles = load_marker_map("plugin_gait").role_labels()
    assert set(roles["feet"]) == {"LHEE", "LTOE", "LANK", "RHEE", "RTOE", "RANK"}
    assert set(roles["heel"]) == {"LHEE", "RHEE"} and set(roles["toe"]) == {"LTOE", "RTOE"}


def test_landmarks_refuse_a_marker_array_that_is_not_n_by_3():
    mm = MarkerMap("t", {"knee_r": LandmarkDef.marker("RKNE")})
    with pytest.raises(ValidationError, match=r"markers must all be \(n, 3\) arrays.*\(10, 3, 1\)"):
        landmarks({"RKNE": np.zeros((10, 3, 1))}, mm)


def test_max_gap_zero_is_allowed_and_negative_is_not():
    """max_gap is documented as a whole number of frames >= 0: 0 (fill nothing) is valid, -1 is not."""
    x = np.column_stack([np.arange(10) * 0.1, np.zeros(10), np.zeros(10)])
    np.testing.assert_array_equal(fill_gaps(x, max_gap=0), x)
    with pytest.raises(ValidationError, match="max_gap must be a whole number of frames >= 0"):
        fill_gaps(x, max_gap=-1)


def test_degenerate_landmark_axis_names_its_first_and_last_frames():
    """The axis A→B is 5 cm along x except in frames 3-5, where B sits above A's sagittal projection."""
    A = np.zeros((10, 3))
    B = A + [0.1, 0.0, 0.0]
    B[3:6] = A[3:6] + [0.0, 0.0, 0.05]
    mm = MarkerMap("t", {"knee_r": LandmarkDef(Point.of("A"), offset=(0.0, 0.05, 0.0), frame="axis",
                                               axis=(Point.of("A"), Point.of("B")))})
    with pytest.raises(DataQualityError, match="shorter than 1 mm in the sagittal plane in frames 3–5"):
        landmarks({"A": A, "B": B}, mm, frame=SagittalFrame.world())


# ------------------------------------------------------------------------------------------------ plates


def test_noise_threshold_settings_are_keyword_only():
    """Its tuning (k, floor_N, ...) is keyword-only, so a stray positional number cannot silently set k."""
    t = np.arange(100) / 1000.0
    with pytest.raises(TypeError):
        noise_threshold(t, np.zeros(100), 5.0)


def test_a_trial_that_does_not_move_never_reverses():
    """Markers standing still: there is no progression to reverse, even with a walking-speed floor of 0 m/s
    (at which every frame of a standing trial would otherwise count as walking in both directions)."""
    z = np.zeros(200)
    m = {f"M{i}": np.column_stack([z + 0.1 * i, z, z + h]) for i, h in enumerate([0.05, 0.9, 1.5])}
    with warnings.catch_warnings():
        warnings.simplefilter("error", FrameWarning)
        f = detect_sagittal_frame(m, vertical="z", forward="x", rate=RATE, min_walking_speed=0.0)
    assert not f.progression_reverses and f.reversal_frames == ()
