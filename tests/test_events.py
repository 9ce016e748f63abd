"""Gait events, strides, domains, spatiotemporal parameters, symmetry and per-stride normalization.

Known answers: event sets and heel trajectories built so that every parameter can be computed by hand (heel x
constant around each strike, so interpolating it at a strike between frames is exact); the 7 events stored in
Qualisys.c3d (data/README.md); plate threshold crossings of the synthetic walk of test_plates.py; kinematic
events on Gait.c3d against its plates.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from test_plates import crossing_times, plate_for, sagittal_c3d, two_plates, walk

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.events import (
    GaitEvent,
    GaitEventWarning,
    events_from_kinematics,
    events_from_load,
    events_from_plates,
    map_file_events,
    merge_events,
)
from mocap_id.kinematics.gait_cycles import (
    PARAMETERS,
    Stride,
    domains,
    normalize_strides,
    spatiotemporal,
    strides,
    symmetry_index,
)
from mocap_id.kinematics.plates import FootLandmarks, PlateAssignmentWarning, assign_plates

# Qualisys.c3d's events (data/README.md), in file order
QUALISYS = [("LHS", 3.590), ("RTO", 3.685), ("RHS", 4.050), ("LTO", 4.160), ("LHS", 4.535), ("RTO", 4.650),
            ("RHS", 5.030)]


def ev(side, kind, time, source="file"):
    return GaitEvent(time, side, kind, source)


def qualisys_events():
    return map_file_events([SimpleNamespace(label=lab, context="", time=t) for lab, t in QUALISYS])


def no_warnings(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitEventWarning)
        warnings.simplefilter("error", PlateAssignmentWarning)
        return fn(*a, **k)


# ----------------------------------------------------------------------------------------------- file events


def test_file_labels_are_mapped_and_unknown_ones_kept_aside():
    raw = [("Foot Strike", "Left", 1.0), ("Foot Off", "Right", 1.1), ("LHS", "", 1.2), ("RTO", "", 1.3),
           ("Left Foot Off", "", 1.4), ("HS_R", "", 1.5), ("heel strike", "RIGHT", 1.6), ("LFO", "", 1.7),
           ("Event", "General", 2.0), ("Foot Strike", "General", 2.1), ("LHS", "Right", 2.2),
           ("RHS", "", float("nan"))]
    got = map_file_events([SimpleNamespace(label=a, context=b, time=c) for a, b, c in raw])
    assert [(e.side, e.kind, e.time) for e in got.events] == [
        ("l", "strike", 1.0), ("r", "off", 1.1), ("l", "strike", 1.2), ("r", "off", 1.3), ("l", "off", 1.4),
        ("r", "strike", 1.5), ("r", "strike", 1.6), ("l", "off", 1.7)]
    assert all(e.source == "file" for e in got.events)
    reasons = {u.label + "/" + u.context: u.reason for u in got.unknown}
    assert "not a foot strike" in reasons["Event/General"]
    assert "no side" in reasons["Foot Strike/General"]
    assert "says left but context 'Right' says right" in reasons["LHS/Right"]
    assert "not a finite number" in reasons["RHS/"]
    with pytest.raises(MissingFieldError, match="label"):
        map_file_events([SimpleNamespace(context="Left", time=1.0)])


def test_qualisys_events_give_the_right_strides_and_step_times():
    evs = qualisys_events()
    (sl,), (sr,) = no_warnings(strides, evs, "l"), no_warnings(strides, evs, "r")
    assert (sl.strike, sl.off, sl.next_strike) == (3.590, 4.160, 4.535)
    assert (sr.strike, sr.off, sr.next_strike) == (4.050, 4.650, 5.030)
    assert sl.duration == pytest.approx(4.535 - 3.590, abs=1e-12)  # 0.945 s
    assert sr.duration == pytest.approx(5.030 - 4.050, abs=1e-12)  # 0.980 s


# Heels at rest at these x (m) around each strike; walk forward.
HEEL_AT_STRIKE = {("l", 3.590): 0.10, ("l", 4.535): 1.49, ("r", 4.050): 0.80, ("r", 5.030): 2.22}


def heel_track(time, side, events):
    """Heel x: constant from 30 ms before each strike through its foot off, linear in between."""
    evs = sorted((e for e in events if e.side == side), key=lambda e: e.time)
    knots_t, knots_x = [], []
    x = None
    for e in evs:
        if e.kind == "strike":
            x = HEEL_AT_STRIKE[(side, round(e.time, 3))]
            knots_t += [e.time - 0.03]
            knots_x += [x]
        elif x is not None:
            knots_t += [e.time]
            knots_x += [x]
    return np.column_stack([np.interp(time, knots_t, knots_x), np.full(time.size, 0.05)])


def test_qualisys_spatiotemporal_by_hand():
    evs = qualisys_events()
    t = 3.52 + np.arange(340) / 200.0  # the file's frames
    feet = {s: FootLandmarks(heel_track(t, s, evs.events), heel_track(t, s, evs.events) + [0.25, -0.02])
            for s in "lr"}
    st = no_warnings(spatiotemporal, evs, feet, t, pelvis_x=1.45 * t, prosthesis_side="r")
    L, R = (st.per_stride[st.per_stride["side"] == s].iloc[0] for s in "lr")
    # The file's times are float32 (3.5899999141693115): rounding ~2.4e-7 s each, 1e-6 s / 1e-4 % bounds.
    tol = dict(abs=1e-6)
    assert L["stride_time_s"] == pytest.approx(0.945, **tol)
    assert R["stride_time_s"] == pytest.approx(0.980, **tol)
    assert L["step_time_s"] == pytest.approx(4.535 - 4.050, **tol)  # RHS -> LHS
    assert R["step_time_s"] == pytest.approx(5.030 - 4.535, **tol)  # LHS -> RHS
    assert L["stance_pct"] == pytest.approx(100 * 0.570 / 0.945, abs=1e-4)
    assert R["swing_pct"] == pytest.approx(100 * 0.380 / 0.980, abs=1e-4)
    # Double support: left stance [3.590, 4.160) overlaps right stance before RTO 3.685 and from RHS 4.050;
    # right stance [4.050, 4.650) overlaps left stance until LTO 4.160 and from LHS 4.535.
    ds_l = 100 * ((3.685 - 3.590) + (4.160 - 4.050)) / 0.945  # 21.69 %
    ds_r = 100 * ((4.160 - 4.050) + (4.650 - 4.535)) / 0.980  # 22.96 %
    assert L["double_support_pct"] == pytest.approx(ds_l, abs=1e-4)
    assert R["double_support_pct"] == pytest.approx(ds_r, abs=1e-4)
    # Lengths from the heel positions (exact: the heel rests around each strike)
    assert L["stride_length_m"] == pytest.approx(1.49 - 0.10, abs=1e-12)
    assert L["step_length_m"] == pytest.approx(1.49 - 0.80, abs=1e-12)
    assert R["step_length_m"] == pytest.approx(2.22 - 1.49, abs=1e-12)
    assert L["speed_m_s"] == pytest.approx(1.39 / 0.945, rel=1e-6)
    assert L["speed_pelvis_m_s"] == pytest.approx(1.45, rel=1e-12)
    assert L["cadence_steps_min"] == pytest.approx(120 / 0.945, rel=1e-6)


def test_qualisys_file_real(shared_data):
    c3d = pytest.importorskip("mocap_id.io.c3d", reason="C3D reader not available")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trial = c3d.read_c3d(shared_data / "c3d-vendor-corpus" / "Qualisys.c3d")
    evs = map_file_events(trial.events)
    assert len(evs.events) == 7 and evs.unknown == ()
    (sl,), (sr,) = no_warnings(strides, evs, "l"), no_warnings(strides, evs, "r")
    assert sl.duration == pytest.approx(0.945, abs=1e-6) and sr.duration == pytest.approx(0.980, abs=1e-6)
    d = domains(trial.time, evs, "r")
    k = int(np.argmin(np.abs(trial.time - 4.10)))  # between RHS 4.050 and LTO 4.160
    assert d.label[k] == "double support"


# ------------------------------------------------------------------------------------------- plate events


def test_plate_events_are_the_sub_sample_threshold_crossings():
    w = walk()
    loads = no_warnings(assign_plates, two_plates(w, "M"), w.feet, w.time)
    evs = events_from_plates(loads)
    assert [(e.side, e.kind) for e in evs.events] == [("l", "strike"), ("r", "strike"), ("l", "off"),
                                                      ("r", "off")]
    for side in "lr":
        start, end = crossing_times(w, side, 2, "M")
        strike, off = (e.time for e in evs.of(side))
        # see test_plates: linear interpolation of the M-shaped crossing, error ~4e-8 s; bound 0.01 sample
        assert abs(strike - start) < 1e-5 and abs(off - end) < 1e-5
    assert all(e.source == "plate" for e in evs.events)


def test_no_plate_event_where_the_contact_is_cut_by_the_record():
    w = walk()
    plate = plate_for(w, [("l", 2)], "A", "trapezoid")
    s0, s1, _ = w.stances["l"][2]
    keep = plate.time > 0.5 * (s0 + s1)  # the record starts in mid-stance
    cut = SimpleNamespace(name="A", time=plate.time[keep], force=plate.force[keep], cop=plate.cop[keep],
                          moment=plate.moment[keep])
    loads = no_warnings(assign_plates, [cut], w.feet, w.time)
    assert [(e.side, e.kind) for e in events_from_plates(loads).events] == [("l", "off")]
    # the same from a load series directly
    got = events_from_load(cut.time, cut.force[:, 1], "l")
    assert [(e.kind, e.time) for e in got.events] == [("off", pytest.approx(crossing_times(w, "l", 2,
                                                                                           "trapezoid")[1]))]


def test_events_from_load_bad_side():
    with pytest.raises(ValidationError, match="side"):
        events_from_load(np.arange(5.0), np.zeros(5), "left")


# -------------------------------------------------------------------------------------- kinematic events


def test_zeni_extrema_to_sub_frame_accuracy():
    t = np.arange(400) / 100.0
    T, A, v = 1.1, 0.3, 1.2
    pelvis = v * t
    ts, to = 0.4321, 0.4321 + 0.66  # strike and off phases of the left foot
    heel = np.column_stack([pelvis + A * np.cos(2 * np.pi * (t - ts) / T), np.zeros_like(t)])
    toe = np.column_stack([pelvis - A * np.cos(2 * np.pi * (t - to) / T), np.zeros_like(t)])
    got = events_from_kinematics(t, {"l": FootLandmarks(heel, toe)}, pelvis)
    strikes = [e.time for e in got.of("l", "strike")]
    offs = [e.time for e in got.of("l", "off")]
    # Extrema at the ends of the record are not events; the interior ones are ts + kT, to + kT.
    want_s = [ts + k * T for k in range(4) if 0.01 < ts + k * T < t[-1] - 0.01]
    want_o = [to + k * T for k in range(4) if 0.01 < to + k * T < t[-1] - 0.01]
    # A three-point parabola on a cosine misplaces the vertex by O(h^3 w^2): with w = 2 pi / T and h = 0.01 s,
    # h (w h)^2 / 4 ~ 8e-6 s bounds it (a frame is 1e-2 s).
    np.testing.assert_allclose(strikes, want_s, rtol=0, atol=8e-6)
    np.testing.assert_allclose(offs, want_o, rtol=0, atol=8e-6)
    with pytest.raises(MissingFieldError, match="pelvis_x"):
        events_from_kinematics(t, {"l": FootLandmarks(heel, toe)})


def test_velocity_thresholds_to_sub_frame_accuracy():
    t = np.arange(200) / 100.0
    a, tz, to = 10.0, 0.7237, 1.3111  # m/s^2; the heel stops at tz, the toe starts at to
    hx = np.where(t < tz, 2.0 - 0.5 * a * (tz - t) ** 2, 2.0)  # decelerates linearly to rest
    tx = np.where(t > to, 2.2 + 0.5 * a * (t - to) ** 2, 2.2)  # accelerates linearly from rest
    z = np.zeros_like(t)
    got = events_from_kinematics(t, {"r": FootLandmarks(np.column_stack([hx, z]), np.column_stack([tx, z]))},
                                 method="velocity")
    (strike,), (off,) = got.of("r", "strike"), got.of("r", "off")
    # Central differences are exact on a quadratic, and the speed is linear in time there, so the 0.5 m/s
    # crossings (50 ms from the kinks) are found exactly up to rounding.
    assert strike.time == pytest.approx(tz - 0.5 / a, abs=1e-9)
    assert off.time == pytest.approx(to + 0.5 / a, abs=1e-9)
    with pytest.raises(ValidationError, match="method"):
        events_from_kinematics(t, {}, method="magic")


@pytest.fixture(scope="module")
def gait(shared_data):
    return sagittal_c3d(shared_data / "gait-c3d" / "Gait.c3d", -1, "{}HEE", ("{}TOE",),
                        ("RASI", "LASI", "VSAC"))


def _nearest(events, e):
    same = [x.time for x in events.of(e.side, e.kind)]
    return min(same, key=lambda x: abs(x - e.time)) - e.time if same else math.inf


def test_kinematic_events_agree_with_plates_on_gait_c3d(gait):
    loads = no_warnings(assign_plates, gait.plates, gait.feet, gait.trial.time)
    plate = events_from_plates(loads)
    assert [(e.side, e.kind) for e in plate.events] == [("r", "strike"), ("l", "strike"), ("r", "off"),
                                                        ("l", "off")]
    zeni = events_from_kinematics(gait.trial.time, gait.feet, gait.pelvis_x)
    vel = events_from_kinematics(gait.trial.time, gait.feet, method="velocity")
    for e in plate.events:
        dz, dv = _nearest(zeni, e), _nearest(vel, e)
        # Two frames (20 ms at 100 Hz) is Zeni et al.'s criterion (98 % of overground events within two frames
        # of the plates). It holds here for Zeni's foot off (+10 ms) and the velocity method's foot strike
        # (-8/-15 ms). Zeni's foot strike leads the 20 N crossing by 45-52 ms on this trial (the heel is most
        # anterior relative to the pelvis in terminal swing, before it lands) and the 0.5 m/s toe speed is
        # reached 25-29 ms before the load leaves: those two get 60 ms, still far below the ~0.5 s between
        # consecutive events of one side and kind, so a missed, extra or wrong-side event fails.
        if e.kind == "off":
            assert abs(dz) <= 0.020 and abs(dv) <= 0.060, (e, dz, dv)
        else:
            assert abs(dv) <= 0.020 and abs(dz) <= 0.060, (e, dz, dv)
    # Zeni also finds the events the plates cannot see (one plate contact per foot here).
    assert len(zeni.events) > len(plate.events)


# ------------------------------------------------------------------------------------------------ merging


def test_merge_precedence_and_sources():
    file = [ev("l", "strike", 1.0), ev("l", "off", 1.6)]
    plate = [ev("l", "strike", 1.004, "plate"), ev("l", "strike", 2.1, "plate")]
    kin = [ev("l", "strike", 1.01, "kinematics"), ev("l", "off", 2.7, "kinematics"),
           ev("r", "strike", 1.55, "kinematics")]
    m = merge_events(file, plate, kin)
    assert [(e.time, e.source) for e in m.events] == [(1.0, "file"), (1.55, "kinematics"), (1.6, "file"),
                                                      (2.1, "plate"), (2.7, "kinematics")]
    assert sorted((e.time, e.source) for e in m.dropped) == [(1.004, "plate"), (1.01, "kinematics")]
    df = m.to_frame()
    assert list(df.columns) == ["time_s", "side", "kind", "source", "label"] and len(df) == 5
    # configurable: kinematics first; plates left out altogether
    m2 = merge_events(file, plate, kin, precedence=("kinematics", "file"))
    # kinematics' strike 1.01 wins over the file's 1.0; without the plate's strike 2.1 the file's off 1.6 and
    # kinematics' off 2.7 are two offs in a row, and the lower-ranked one (now the file's) goes
    assert [(e.time, e.source) for e in m2.of("l")] == [(1.01, "kinematics"), (2.7, "kinematics")]
    assert {(e.time, e.source) for e in m2.dropped} >= {(1.0, "file"), (1.6, "file"), (2.1, "plate")}
    assert m2.precedence == ("kinematics", "file")


def test_merge_drops_the_lower_precedence_event_that_breaks_alternation():
    file = [ev("l", "strike", 1.0), ev("l", "off", 1.6), ev("l", "strike", 2.1)]
    kin = [ev("l", "off", 1.3, "kinematics")]  # 0.3 s from the file's off: not a duplicate by the window
    m = merge_events(file, kin)
    assert [e.time for e in m.events] == [1.0, 1.6, 2.1]
    assert [e.time for e in m.dropped] == [1.3]


def test_merge_bad_precedence():
    with pytest.raises(ValidationError, match="precedence"):
        merge_events([], precedence=("file", "video"))
    with pytest.raises(ValidationError, match="precedence"):
        merge_events([], precedence=("file", "file"))
    with pytest.raises(ValidationError, match="match_window_s"):
        merge_events([], match_window_s=0)


def test_merge_on_qualisys_keeps_every_file_event(shared_data):
    q = sagittal_c3d(shared_data / "c3d-vendor-corpus" / "Qualisys.c3d", +1, "{}_FCC", ("{}_FM1", "{}_FM5"),
                     ("L_IAS", "R_IAS", "L_IPS", "R_IPS"))
    file = map_file_events(q.trial.events)
    plate = events_from_plates(no_warnings(assign_plates, q.plates, q.feet, q.trial.time))
    kin = events_from_kinematics(q.trial.time, q.feet, q.pelvis_x)
    # Each plate event is its file event seen by the plates: same side and kind within 30 ms (measured
    # 4-24 ms; the file's events were not placed by a 20 N rule), less than a tenth of the 0.46 s between a
    # left strike and the nearest right one -- a plate given to the wrong foot fails.
    for e in plate.events:
        assert abs(_nearest(file, e)) < 0.03, e
    m = merge_events(file, plate, kin)
    assert [e for e in m.events if e.source == "file"] == list(file.events)
    assert not [e for e in m.events if e.source == "plate"]  # all duplicates of file events
    extra = [e for e in m.events if e.source == "kinematics"]
    assert extra and all(e.time > 5.03 or e.time < 3.59 for e in extra)  # only outside the file's span


# ------------------------------------------------------------------------------------------ strides (bad)


def test_a_stride_without_foot_off_is_left_out_with_a_warning():
    evs = [ev("l", "strike", 1.0), ev("l", "strike", 2.1), ev("l", "off", 2.7), ev("l", "strike", 3.2)]
    with pytest.warns(GaitEventWarning, match="1.000-2.100 s has no foot off"):
        got = strides(evs, "l")
    assert got == (Stride("l", 2.1, 2.7, 3.2, ("file", "file", "file")),)
    with pytest.raises(DataQualityError, match="no foot off"):
        strides(evs, "l", strict=True)
    # input order does not matter (events are sorted by time)
    with pytest.warns(GaitEventWarning):
        assert strides(evs[::-1], "l") == got


def test_two_foot_offs_in_one_stride_and_no_stride_at_all():
    with pytest.warns(GaitEventWarning) as rec:
        bad = [ev("l", "strike", 1.0), ev("l", "off", 1.5), ev("l", "off", 1.6), ev("l", "strike", 2.1)]
        got = strides(bad, "l")
    assert got == ()
    msgs = [str(r.message) for r in rec]
    assert any("2 foot offs" in m for m in msgs) and any("no complete left stride" in m for m in msgs)
    with pytest.warns(GaitEventWarning, match="no complete left stride"):
        assert strides([ev("l", "strike", 1.0), ev("l", "off", 1.6)], "l") == ()
    with pytest.raises(DataQualityError, match="no complete left stride"):
        strides([ev("l", "strike", 1.0)], "l", strict=True)
    with pytest.raises(ValidationError, match="side"):
        strides([], "left")
    with pytest.raises(ValidationError, match="GaitEvent"):
        strides([("l", "strike", 1.0)], "l")
    with pytest.raises(ValidationError, match="bad gait event"):
        strides([GaitEvent(float("nan"), "l", "strike", "file")], "l")


def test_spatiotemporal_without_strides_raises():
    t = np.arange(100) / 100.0
    foot = FootLandmarks(np.zeros((100, 2)), np.zeros((100, 2)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitEventWarning)
        with pytest.raises(DataQualityError, match="at least one complete stride"):
            spatiotemporal([ev("l", "strike", 0.2), ev("l", "off", 0.8)], {"l": foot, "r": foot}, t)


# ------------------------------------------------------------------------------------------------ domains


def test_domains_on_the_qualisys_events_by_hand():
    evs = qualisys_events()
    # L: swing before LHS 3.590 is known back to 3.590 - 0.375 (its only swing) = 3.215; stance after LHS
    # 4.535 until 4.535 + 0.570 = 5.105. R: stance before RTO 3.685 back to 3.685 - 0.600 = 3.085.
    table = {
        3.100: ("unknown", "unknown", "prosthesis stance"),
        3.300: ("prosthesis stance", "intact swing", "prosthesis stance"),
        3.600: ("double support", "double support", "prosthesis stance"),
        3.800: ("prosthesis swing", "intact stance", "prosthesis swing"),
        4.050: ("double support", "double support", "prosthesis stance"),  # at RHS itself: stance already
        4.300: ("prosthesis stance", "intact swing", "prosthesis stance"),
        4.590: ("double support", "double support", "prosthesis stance"),
        4.800: ("prosthesis swing", "intact stance", "prosthesis swing"),
        5.100: ("double support", "double support", "prosthesis stance"),
        5.110: ("unknown", "unknown", "prosthesis stance"),
    }
    t = np.array(sorted(table))
    d = domains(t, evs, "r")
    for i, ti in enumerate(t):
        assert (d.label[i], d.intact_label[i], d.domain[i]) == table[ti], ti
    assert d.state["l"][list(t).index(3.300)] == "swing"
    # without extrapolation, only between a side's first and last events
    d2 = domains(t, evs, "r", extrapolate=False)
    assert d2.label[list(t).index(3.300)] == "unknown" and d2.label[list(t).index(5.100)] == "unknown"
    # inside both sides' spans (L 3.590-4.535, R 3.685-5.030) nothing changes
    assert d2.label[list(t).index(4.300)] == "prosthesis stance"
    assert d2.label[list(t).index(4.800)] == "unknown"  # after the last left event
    df = d.to_frame()
    assert list(df.columns) == ["time_s", "label", "intact_label", "domain", "state_l", "state_r"]


def test_domains_double_support_matches_spatiotemporal():
    evs = qualisys_events()
    t = 3.0 + np.arange(25000) * 1e-4
    d = domains(t, evs, "l")
    inside = (t >= 3.590) & (t < 4.535)
    frac = 100 * np.count_nonzero(inside & (d.label == "double support")) * 1e-4 / 0.945
    # A 1e-4 s grid resolves each of the two double-support intervals to one sample: 2e-4 s of 0.945 s.
    assert frac == pytest.approx(100 * 0.205 / 0.945, abs=100 * 2e-4 / 0.945 + 1e-9)
    with pytest.raises(ValidationError, match="prosthesis_side"):
        domains(t, evs, "x")


def test_flight_phase():
    # running: l down 0.0-0.3 and 0.8-1.1, r down 0.4-0.7 and from 1.2 (its swing of 0.5 s also tells that it
    # was in the air before 0.4, back to -0.1)
    evs = [ev("l", "strike", 0.0), ev("l", "off", 0.3), ev("r", "strike", 0.4), ev("r", "off", 0.7),
           ev("l", "strike", 0.8), ev("l", "off", 1.1), ev("r", "strike", 1.2)]
    d = domains(np.array([0.35, 0.5, 0.75, 0.9]), evs, "r")
    assert list(d.label) == ["flight", "prosthesis stance", "flight", "prosthesis swing"]


# ------------------------------------------------------------------------------------------ spatiotemporal

# An asymmetric walker: left stride 1.10 s (stance 0.66), right 1.12 s (stance 0.62).
ASYM = [("l", "strike", 0.50), ("r", "off", 0.60), ("r", "strike", 1.02), ("l", "off", 1.16),
        ("l", "strike", 1.60), ("r", "off", 1.64), ("r", "strike", 2.14), ("l", "off", 2.26),
        ("l", "strike", 2.70), ("r", "off", 2.76),
        ("r", "strike", 3.26)]
ASYM_HEEL = {("l", 0.50): 0.20, ("l", 1.60): 1.52, ("l", 2.70): 2.84, ("r", 1.02): 0.85, ("r", 2.14): 2.20,
             ("r", 3.26): 3.55}


def asym_feet(t):
    feet = {}
    for side in "lr":
        kt, kx = [], []
        x = {"l": 0.20, "r": -0.40}[side]
        for s, kind, time in ASYM:
            if s != side:
                continue
            if kind == "strike":
                x = ASYM_HEEL[(side, time)]
                kt.append(time - 0.03)
            else:
                kt.append(time)
            kx.append(x)
        heel = np.column_stack([np.interp(t, kt, kx), np.full(t.size, 0.05)])
        feet[side] = FootLandmarks(heel, heel + [0.25, -0.02])
    return feet


def test_spatiotemporal_by_hand_with_symmetry():
    t = np.arange(360) / 100.0
    evs = [ev(*x) for x in ASYM]
    st = no_warnings(spatiotemporal, evs, asym_feet(t), t, pelvis_x=1.2 * t + 0.3, prosthesis_side="r")
    per = st.per_stride
    assert list(per.columns[:5]) == ["side", "stride", "strike_s", "off_s", "next_strike_s"]
    assert list(per.columns[5:]) == list(PARAMETERS)
    L, R = per[per["side"] == "l"], per[per["side"] == "r"]
    exact = dict(rtol=0, atol=1e-12)  # sums and ratios of exactly placed events and heel positions
    np.testing.assert_allclose(L["stride_time_s"], [1.10, 1.10], **exact)
    np.testing.assert_allclose(R["stride_time_s"], [1.12, 1.12], **exact)
    np.testing.assert_allclose(L["step_time_s"], [1.60 - 1.02, 2.70 - 2.14], **exact)
    np.testing.assert_allclose(R["step_time_s"], [2.14 - 1.60, 3.26 - 2.70], **exact)
    np.testing.assert_allclose(L["stride_length_m"], [1.32, 1.32], **exact)
    np.testing.assert_allclose(R["stride_length_m"], [1.35, 1.35], **exact)
    np.testing.assert_allclose(L["step_length_m"], [1.52 - 0.85, 2.84 - 2.20], **exact)
    np.testing.assert_allclose(R["step_length_m"], [2.20 - 1.52, 3.55 - 2.84], **exact)
    np.testing.assert_allclose(L["speed_m_s"], [1.2, 1.2], **exact)
    np.testing.assert_allclose(R["speed_m_s"], [1.35 / 1.12] * 2, **exact)
    np.testing.assert_allclose(per["speed_pelvis_m_s"], [1.2] * 4, **exact)
    np.testing.assert_allclose(L["cadence_steps_min"], [120 / 1.1] * 2, **exact)
    np.testing.assert_allclose(L["stance_pct"], [60.0, 60.0], **exact)
    np.testing.assert_allclose(R["stance_pct"], [100 * 0.62 / 1.12] * 2, **exact)
    np.testing.assert_allclose(R["swing_pct"], [100 * 0.50 / 1.12] * 2, **exact)
    # Double support (time both feet are down during the stride's stance):
    #   L [0.50, 1.16): R down until 0.60 and from 1.02 -> 0.10 + 0.14;  L [1.60, 2.26): 0.04 + 0.12
    #   R [1.02, 1.64): L down until 1.16 and from 1.60 -> 0.14 + 0.04;  R [2.14, 2.76): 0.12 + 0.06
    np.testing.assert_allclose(L["double_support_pct"], [100 * 0.24 / 1.10, 100 * 0.16 / 1.10], **exact)
    np.testing.assert_allclose(R["double_support_pct"], [100 * 0.18 / 1.12] * 2, **exact)
    # mean +- SD over strides
    s = st.summary
    assert s.loc[("step_time_s", "l"), "mean"] == pytest.approx(0.57, abs=1e-12)
    assert s.loc[("step_time_s", "l"), "sd"] == pytest.approx(0.02 / math.sqrt(2), abs=1e-12)
    assert s.loc[("stride_time_s", "r"), "sd"] == pytest.approx(0.0, abs=1e-12)
    assert s.loc[("step_length_m", "r"), "n"] == 2 and s.loc[("speed_m_s", "l"), "unit"] == "m/s"
    # symmetry: intact = left, prosthesis = right
    sym = st.symmetry
    xi, xp = (0.67 + 0.64) / 2, (0.68 + 0.71) / 2
    assert sym.loc["step_length_m", "si_pct"] == pytest.approx(200 * (xi - xp) / (xi + xp), abs=1e-10)
    assert sym.loc["step_length_m", "ratio"] == pytest.approx(xp / xi, abs=1e-12)
    assert sym.loc["stance_pct", "si_pct"] == pytest.approx(
        200 * (60 - 100 * 0.62 / 1.12) / (60 + 100 * 0.62 / 1.12), abs=1e-10)
    assert sym.loc["speed_pelvis_m_s", "si_pct"] == pytest.approx(0.0, abs=1e-10)
    assert list(sym.columns) == ["intact", "prosthesis", "si_pct", "ratio", "unit"]
    assert set(sym.index) == set(PARAMETERS)
    # no prosthesis side: no symmetry table
    st2 = no_warnings(spatiotemporal, evs, asym_feet(t), t, pelvis_x=1.2 * t + 0.3)
    assert st2.symmetry.empty and st2.per_stride.equals(st.per_stride)
    # no pelvis: no pelvis speed, the rest unchanged
    st3 = no_warnings(spatiotemporal, evs, asym_feet(t), t)
    assert st3.per_stride["speed_pelvis_m_s"].isna().all()
    rest = [c for c in st.per_stride.columns if c != "speed_pelvis_m_s"]
    assert st3.per_stride[rest].equals(st.per_stride[rest])


def test_double_support_is_nan_where_the_other_foot_is_unknown():
    t = np.arange(360) / 100.0
    evs = [ev(*x) for x in ASYM if not (x[0] == "r" and x[2] == 0.60)]  # drop RTO 0.60
    st = no_warnings(spatiotemporal, evs, asym_feet(t), t)
    # Without RTO 0.60, the right foot's state before RHS 1.02 is known only back to 1.02 - 0.50 = 0.52 s,
    # which does not cover the left strike at 0.50 s.
    L = st.per_stride[st.per_stride["side"] == "l"]
    assert np.isnan(L["double_support_pct"].iloc[0]) and np.isfinite(L["double_support_pct"].iloc[1])
    assert st.summary.loc[("double_support_pct", "l"), "n"] == 1


def test_symmetry_index_definition():
    assert symmetry_index(1.0, 1.0) == 0.0
    assert symmetry_index(0.6, 0.4) == pytest.approx(40.0, abs=1e-12)  # 2*0.2/1.0*100
    assert symmetry_index(0.4, 0.6) == pytest.approx(-40.0, abs=1e-12)
    assert np.isnan(symmetry_index(1.0, -1.0))


# ----------------------------------------------------------------------------------------- normalization


def test_normalize_strides_linear_signal_is_exact_and_partials_are_counted():
    t = np.arange(360) / 100.0
    evs = [ev(*x) for x in ASYM]
    ss = no_warnings(strides, evs, "l") + (Stride("l", 2.70, 3.36, 3.80),)  # the last one runs past the end
    sig = np.column_stack([t, 2 * t - 1])
    nrm = normalize_strides(t, sig, ss)
    assert nrm.values.shape == (101, 2, 2) and nrm.n_excluded == 1 and nrm.excluded[0].strike == 2.70
    pct = np.linspace(0, 1, 101)
    for j, s in enumerate(nrm.strides):
        want = s.strike + pct * s.duration
        # linear interpolation of a linear signal: exact up to rounding of times ~3 s
        np.testing.assert_allclose(nrm.values[:, 0, j], want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(nrm.values[:, 1, j], 2 * want - 1, rtol=0, atol=1e-12)
    # mean and SD over the two strides (1.10 s apart): mean = midpoint, SD = 1.10 / sqrt(2)
    np.testing.assert_allclose(nrm.mean()[:, 0], 0.5 * (0.5 + 1.6) + pct * 1.1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(nrm.sd()[:, 0], 1.1 / math.sqrt(2), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(nrm.percent, np.arange(101.0))


def test_normalize_strides_sine_within_interpolation_error_and_bad_inputs():
    t = np.arange(360) / 100.0
    s = Stride("l", 0.5037, 1.1637, 1.6037)
    x = np.sin(2 * np.pi * (t - s.strike) / s.duration)
    nrm = normalize_strides(t, x, [s])
    # linear interpolation of a sine: error <= h^2 w^2 / 8 = (0.01 * 2 pi / 1.1)^2 / 8 ~ 4.1e-4
    np.testing.assert_allclose(nrm.values[:, 0, 0], np.sin(2 * np.pi * np.arange(101) / 100), atol=4.1e-4)
    assert np.isnan(nrm.sd()).all()  # one stride: no SD
    with pytest.raises(DataQualityError, match="no stride lies within"):
        normalize_strides(t, x, [Stride("l", 3.0, 3.5, 4.0)])
    with pytest.raises(ValidationError, match="shape"):
        normalize_strides(t, x[:-1], [s])
    with pytest.raises(ValidationError, match="Stride"):
        normalize_strides(t, x, [(0.5, 1.6)])


def test_events_modules_import_no_io():
    code = ("import sys; import mocap_id.kinematics.events, mocap_id.kinematics.gait_cycles\n"
            "bad = [m for m in ('ezc3d', 'typer', 'matplotlib', 'mocap_id.io', 'mocap_id.cli')"
            " if m in sys.modules]\n"
            "print('BAD=' + ','.join(bad))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "BAD="
