"""Force plates -> feet: loaded intervals and sub-sample crossings, assignment (incl. shared and unassigned
plates), block-average resampling that conserves impulse, several plates under one foot, bad inputs, and the
real plates of Gait.c3d and Qualisys.c3d.

Synthetic walking (:func:`walk`): two feet alternating, flat feet in stance (heel marker 5 cm, toe marker 3 cm
above the floor, 0.25 m apart), cosine swing with a 10 cm lift, markers at 100 Hz, analogs at 1000 Hz sampled
C3D-style (10 per frame from the frame's time). Loads on chosen stances: trapezoidal or "M"-shaped vertical
force, braking then propulsive horizontal force, COP moving heel -> toe, a small free moment.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import brentq

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.plates import (
    FootLandmarks,
    PlateAssignmentWarning,
    PlateSignal,
    _bin_index,
    assign_plates,
    block_edges,
    loaded_intervals,
    sole_distance,
)

W = 700.0  # N, body weight of the synthetic walker
FOOT = 0.25  # m, heel marker to toe marker
HEEL_Y, TOE_Y = 0.05, 0.03  # m, marker heights in stance


# --------------------------------------------------------------------------------------------- synthetic walk


@dataclass
class Walk:
    time: np.ndarray  # (n,) marker time stamps
    analog_time: np.ndarray  # (10 n,)
    feet: dict  # side -> FootLandmarks
    pelvis_x: np.ndarray
    stances: dict  # side -> list of (strike, off, heel_x)
    stride: float
    stance: float
    speed: float


def walk(n_frames=300, stride=1.1, stance_frac=0.6, speed=1.2, first_strike=0.3037, rate=100.0,
         analog_per_frame=10, t0=0.0) -> Walk:
    """Alternating gait, left strikes at first_strike + k*stride, right half a stride later."""
    t = t0 + np.arange(n_frames) / rate
    ta = t0 + np.arange(n_frames * analog_per_frame) / (rate * analog_per_frame)
    L = speed * stride
    stance = stance_frac * stride
    feet, stances = {}, {}
    for side, shift in (("l", 0.0), ("r", 0.5)):
        ks = range(-4, int((t[-1] - t0) / stride) + 5)
        st = [(first_strike + (k + shift) * stride, first_strike + (k + shift) * stride + stance,
               0.2 + (k + shift) * L) for k in ks]
        heel = np.empty((n_frames, 2))
        for i, ti in enumerate(t):
            for (s0, s1, x), (n0, _, xn) in zip(st, st[1:]):
                if s0 <= ti < s1:
                    heel[i] = (x, HEEL_Y)
                    break
                if s1 <= ti < n0:
                    u = (ti - s1) / (n0 - s1)
                    heel[i] = (x + (xn - x) * 0.5 * (1 - np.cos(np.pi * u)), HEEL_Y + 0.1 * np.sin(np.pi * u))
                    break
        toe = heel + np.array([FOOT, TOE_Y - HEEL_Y])
        feet[side] = FootLandmarks(heel=heel, toe=toe, ankle=heel + np.array([0.05, 0.05]))
        stances[side] = [s for s in st if t[0] - stride < s[0] < t[-1] + stride]
    return Walk(t, ta, feet, speed * t + 0.1, stances, stride, stance, speed)


def profile(shape: str, s: np.ndarray) -> np.ndarray:
    """Vertical force (N) over normalized stance time s in [0, 1]; zero outside."""
    inside = (s >= 0) & (s <= 1)
    if shape == "trapezoid":
        f = W * np.clip(np.minimum(s, 1 - s) / 0.1, 0, 1)
    else:  # "M": two humps
        f = W * (np.sin(np.pi * s) + 0.3 * np.sin(3 * np.pi * s))
    return np.where(inside, f, 0.0)


def plate_for(w: Walk, contacts, name="FP", shape="trapezoid", cop_shift=0.0) -> PlateSignal:
    """One plate carrying the given stances [(side, index)], loads summed; COP NaN where unloaded."""
    ta = w.analog_time
    F = np.zeros((ta.size, 2))
    Mo = np.zeros(ta.size)  # moment about the origin, to combine several feet exactly
    free = np.zeros(ta.size)
    for side, k in contacts:
        s0, s1, x = w.stances[side][k]
        s = (ta - s0) / (s1 - s0)
        fy = profile(shape, s)
        fx = -0.15 * fy * np.cos(np.pi * np.clip(s, 0, 1))
        px = x + FOOT * np.clip(s, 0, 1) + cop_shift
        m = np.where(fy > 0, 1.5 * np.sin(np.pi * np.clip(s, 0, 1)), 0.0)
        F[:, 0] += fx
        F[:, 1] += fy
        Mo += m + px * fy  # COP on y = 0
        free += m
    cop = np.full((ta.size, 2), np.nan)
    loaded = F[:, 1] > 20.0
    # One foot: its own COP. Several: the COP of the resultant (free moment taken as the sum).
    cop[loaded, 0] = (Mo[loaded] - free[loaded]) / F[loaded, 1]
    cop[loaded, 1] = 0.0
    return PlateSignal(name, ta.copy(), F, cop, np.where(loaded, free, 0.0))


def crossing_times(w: Walk, side: str, k: int, shape: str, level: float = 20.0) -> tuple[float, float]:
    s0, s1, _ = w.stances[side][k]
    f = lambda s: profile(shape, np.array([s]))[0] - level  # noqa: E731
    return s0 + brentq(f, 0.0, 0.2) * (s1 - s0), s0 + brentq(f, 0.8, 1.0) * (s1 - s0)


@pytest.fixture(scope="module")
def w() -> Walk:
    return walk()


def two_plates(w: Walk, shape="trapezoid"):
    return [plate_for(w, [("l", 2)], "A", shape), plate_for(w, [("r", 2)], "B", shape)]


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlateAssignmentWarning)
        return fn(*a, **k)


# ------------------------------------------------------------------------------------------- loaded intervals


def test_trapezoid_crossings_are_exact(w):
    plate = plate_for(w, [("l", 2)], "A", "trapezoid")
    (iv,) = loaded_intervals(plate.time, plate.force[:, 1])
    start, end = crossing_times(w, "l", 2, "trapezoid")
    # The ramps are linear, so linear interpolation between the bracketing samples is exact: only rounding of
    # times ~1 s (1e-16 s) and of the ramp slope remains; 1e-12 s is 1e-9 of an analog sample.
    assert iv.start == pytest.approx(start, abs=1e-12)
    assert iv.end == pytest.approx(end, abs=1e-12)
    assert not iv.truncated_start and not iv.truncated_end
    assert iv.peak_N == pytest.approx(W)
    # and not simply the first loaded sample: the crossing lies strictly between samples
    assert plate.time[iv.first - 1] < iv.start < plate.time[iv.first]


def test_m_shape_crossings_within_a_small_fraction_of_a_sample(w):
    plate = plate_for(w, [("r", 2)], "B", "M")
    (iv,) = loaded_intervals(plate.time, plate.force[:, 1])
    start, end = crossing_times(w, "r", 2, "M")
    h = 1e-3
    # Linear interpolation of a smooth crossing errs by about h^2 |F''| / (8 |F'|). At the crossings (s ~
    # 0.005 of the stance) |F'| ~ W*1.9*pi/stance ~ 6.3e3 N/s and |F''| ~ W*pi^3*s*9.1/stance^2 ~ 2e3
    # N/s^2, so the error is ~4e-8 s; the bound 0.01 of a sample (1e-5 s) is far tighter than the brief's
    # half a sample.
    assert abs(iv.start - start) < 0.01 * h
    assert abs(iv.end - end) < 0.01 * h


def test_noise_spikes_are_dropped_and_short_dips_bridged(w):
    plate = plate_for(w, [("l", 2)], "A", "trapezoid")
    fy = plate.force[:, 1].copy()
    ta = plate.time
    s0, s1, _ = w.stances["l"][2]
    fy[(ta > s0 - 0.3) & (ta < s0 - 0.3 + 0.004)] = 35.0  # 4 ms spike above 20 N, before the contact
    mid = 0.5 * (s0 + s1)
    fy[(ta > mid) & (ta < mid + 0.010)] = 5.0  # 10 ms dip below 20 N inside the stance
    ivs = loaded_intervals(ta, fy)
    assert len(ivs) == 1, "the spike (< min_duration_s) must be dropped and the dip (< min_gap_s) bridged"
    # with hysteresis switched off both survive: the options are what does it
    assert len(loaded_intervals(ta, fy, min_duration_s=0.0, min_gap_s=0.0)) == 3


def test_interval_loaded_at_the_record_ends_is_truncated(w):
    plate = plate_for(w, [("l", 2)], "A", "trapezoid")
    s0, s1, _ = w.stances["l"][2]
    keep = (plate.time > 0.5 * (s0 + s1)) & (plate.time < s1 + 0.1)
    (iv,) = loaded_intervals(plate.time[keep], plate.force[keep, 1])
    assert iv.truncated_start and not iv.truncated_end
    assert iv.start == plate.time[keep][0]


def test_loaded_intervals_bad_inputs():
    t = np.arange(10) * 0.001
    with pytest.raises(DataQualityError, match="strictly increasing"):
        loaded_intervals(t[::-1], np.zeros(10))
    with pytest.raises(ValidationError, match="shape"):
        loaded_intervals(t, np.zeros(9))
    with pytest.raises(ValidationError, match="threshold_N"):
        loaded_intervals(t, np.zeros(10), threshold_N=-1)
    assert loaded_intervals(t, np.full(10, np.nan)) == ()


def test_sole_distance_to_segment():
    heel, toe = np.array([[0.0, 0.0]] * 3), np.array([[1.0, 0.0]] * 3)
    p = np.array([[0.5, 0.2], [-0.3, -0.4], [1.6, 0.8]])  # above the middle, beyond the heel, beyond the toe
    np.testing.assert_allclose(sole_distance(p, heel, toe), [0.2, 0.5, 1.0], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------------------- assignment


def test_two_feet_on_two_plates_are_assigned(w):
    loads = quiet(assign_plates, two_plates(w), w.feet, w.time)
    rep = loads.to_frame()
    assert list(rep["plate"]) == ["A", "B"] and list(rep["side"]) == ["l", "r"]
    # COP on the floor under a sole whose markers are 3-5 cm up: distance 3-5 cm; the other foot a step away.
    a, b = loads.assignments
    assert 0.03 - 1e-9 <= a.distance_l_m <= 0.05 and a.distance_r_m > 0.3
    assert 0.03 - 1e-9 <= b.distance_r_m <= 0.05 and b.distance_l_m > 0.3
    assert not loads.shared.any() and not loads.unassigned.any()
    (cl,), (cr,) = loads.contacts["l"], loads.contacts["r"]
    assert cl.plates == ("A",) and cr.plates == ("B",)
    assert cl.start == pytest.approx(crossing_times(w, "l", 2, "trapezoid")[0], abs=1e-12)


def test_the_swing_foot_passing_over_the_stance_foot_does_not_make_a_plate_shared(w):
    plates = two_plates(w)
    loads = quiet(assign_plates, plates, w.feet, w.time)
    # Make sure the situation happens: during the left stance the right sole comes within the tolerance of
    # the COP (the swing foot passes it in the sagittal projection) -- and is fast then.
    a = loads.assignments[0]
    sl = slice(*np.searchsorted(plates[0].time, [a.start, a.end]))
    ta, cop = plates[0].time[sl], plates[0].cop[sl]
    r = w.feet["r"]
    d = sole_distance(cop, *(np.column_stack([np.interp(ta, w.time, x[:, j]) for j in range(2)])
                             for x in (r.heel, r.toe)))
    assert d.min() < 0.15
    assert a.side == "l"


def test_one_plate_under_both_feet_in_double_support_is_shared(w):
    big = plate_for(w, [("l", 2), ("r", 2)], "BIG", "trapezoid")
    with pytest.warns(PlateAssignmentWarning, match="shared by both feet"):
        loads = assign_plates([big], w.feet, w.time)
    (a,) = loads.assignments
    assert a.side == "shared"
    # no load is given to either foot for that interval; its frames are flagged for contact constraints
    assert not loads.loaded("l").any() and not loads.loaded("r").any()
    k = np.searchsorted(w.time, [a.start, a.end])
    assert loads.shared[k[0] + 1:k[1] - 1].all() and not loads.shared[:k[0] - 1].any()
    assert loads.contacts == {"l": (), "r": ()}


def test_standing_with_both_feet_on_one_plate_is_shared():
    n = 200
    t = np.arange(n) * 0.01
    heel = np.tile([0.3, HEEL_Y], (n, 1))
    feet = {s: FootLandmarks(heel.copy(), heel + [FOOT, TOE_Y - HEEL_Y]) for s in "lr"}  # side by side
    ta = np.arange(10 * n) * 0.001
    fy = np.where((ta > 0.2) & (ta < 1.8), W, 0.0)
    cop = np.where(fy[:, None] > 20, [0.42, 0.0], np.nan)
    plate = PlateSignal("P", ta, np.column_stack([np.zeros_like(fy), fy]), cop, np.zeros_like(fy))
    with pytest.warns(PlateAssignmentWarning, match="stationary"):
        loads = assign_plates([plate], feet, t)
    assert loads.assignments[0].side == "shared"
    # the same plate with only one foot given is that foot's
    one = quiet(assign_plates, [plate], {"r": feet["r"]}, t)
    assert one.assignments[0].side == "r"


def test_a_load_far_from_both_feet_is_unassigned(w):
    stray = plate_for(w, [("l", 2)], "A", "trapezoid", cop_shift=-0.6)  # 0.6 m behind the left heel
    with pytest.warns(PlateAssignmentWarning, match="not assigned"):
        loads = assign_plates([stray], w.feet, w.time)
    (a,) = loads.assignments
    assert a.side == "unassigned" and "tolerance" in a.reason
    assert loads.unassigned.any() and not loads.loaded("l").any()


def test_tolerance_decides(w):
    # COP 0.25 m behind where it should be: from 0.25 m behind the heel marker to the heel; median distance to
    # the sole ~ hypot(0.125, 0.05) = 0.135 m. Only the left foot is given, so only the tolerance decides.
    shifted = plate_for(w, [("l", 2)], "A", "trapezoid", cop_shift=-0.25)
    left = {"l": w.feet["l"]}
    a = quiet(assign_plates, [shifted], left, w.time).assignments[0]
    assert a.side == "l" and 0.12 < a.distance_l_m < 0.15
    with pytest.warns(PlateAssignmentWarning):
        tight = assign_plates([shifted], left, w.time, tolerance_m=0.10)
    assert tight.assignments[0].side == "unassigned"


def test_a_cop_between_two_stationary_feet_means_a_shared_plate(w):
    # The same shifted load with both feet: at the start of the left stance (double support, the right foot
    # still down 0.41 m behind the left heel) the COP lies between the feet, > 0.15 m from both: two feet.
    shifted = plate_for(w, [("l", 2)], "A", "trapezoid", cop_shift=-0.25)
    with pytest.warns(PlateAssignmentWarning, match="shared"):
        loads = assign_plates([shifted], w.feet, w.time)
    assert loads.assignments[0].side == "shared" and "between the feet" in loads.assignments[0].reason


# ------------------------------------------------------------------------------------------------- resampling


@pytest.mark.parametrize("shape", ["trapezoid", "M"])
def test_block_average_conserves_linear_and_angular_impulse(w, shape):
    plates = two_plates(w, shape)
    loads = quiet(assign_plates, plates, w.feet, w.time)
    dt_a = 1e-3
    dt_m = np.diff(block_edges(w.time))  # bin widths = marker steps
    for side, plate in zip("lr", plates):
        wr = loads.loads[side]
        # The foot's load is the plate's loaded interval (samples above 20 N; the sub-threshold ramp ends are
        # by definition nobody's load).
        (iv,) = loaded_intervals(plate.time, plate.force[:, 1])
        sl = slice(iv.first, iv.last + 1)
        F, cop, m = plate.force[sl], plate.cop[sl], plate.moment[sl]
        Mo_a = m + cop[:, 0] * F[:, 1] - cop[:, 1] * F[:, 0]
        Mo_m = wr.moment_about(np.zeros(2))
        # Each analog sample lands in exactly one bin and a bin's mean times its width (10 samples x 1 ms) is
        # the sum of its samples x 1 ms: equal up to summation rounding (~1e-16 per term over ~700 terms).
        for a, b in ((F[:, 0], wr.force[:, 0]), (F[:, 1], wr.force[:, 1]), (Mo_a, Mo_m)):
            ia, im = np.sum(a * dt_a), np.sum(b * dt_m)
            assert im == pytest.approx(ia, rel=1e-12, abs=1e-12 * np.sum(np.abs(a)) * dt_a)
        # and it is a real check: a plain sample-and-hold at the marker times would not conserve it
        held = np.interp(w.time, plate.time, np.where(np.arange(plate.time.size) >= iv.first, 1.0, 0.0)
                         * np.where(np.arange(plate.time.size) <= iv.last, plate.force[:, 1], 0.0))
        assert abs(np.sum(held * dt_m) - np.sum(F[:, 1] * dt_a)) > 1e-9 * np.sum(F[:, 1] * dt_a)


def test_block_average_by_hand_at_the_strike_frame(w):
    plate = plate_for(w, [("l", 2)], "A", "trapezoid")
    loads = quiet(assign_plates, [plate], w.feet, w.time)
    wr = loads.loads["l"]
    (iv,) = loaded_intervals(plate.time, plate.force[:, 1])
    k = int(np.round((plate.time[iv.first] - w.time[0]) * 100))  # frame whose centred bin holds the strike
    inbin = (plate.time >= w.time[k] - 0.005 - 1e-9) & (plate.time < w.time[k] + 0.005 - 1e-9)
    assert inbin.sum() == 10  # centred bin of 10 analog samples, t_k - 5 ms .. t_k + 4 ms
    on = inbin & (plate.force[:, 1] > 20)
    # force: mean of the bin's 10 samples, the unloaded ones counting as 0; point: Fy-weighted COP
    assert wr.force[k, 1] == pytest.approx(plate.force[on, 1].sum() / 10, rel=1e-14)
    px = np.sum(plate.force[on, 1] * plate.cop[on, 0]) / plate.force[on, 1].sum()
    assert wr.point[k, 0] == pytest.approx(px, rel=1e-14)
    # unloaded before, loaded after; a fully loaded mid-stance frame is the plain mean of its samples
    assert np.isnan(wr.point[k - 2]).all() and wr.force[k - 2].tolist() == [0.0, 0.0]
    m = k + 30
    inb = (plate.time >= w.time[m] - 0.005 - 1e-9) & (plate.time < w.time[m] + 0.005 - 1e-9)
    np.testing.assert_allclose(wr.force[m], plate.force[inb].mean(axis=0), rtol=1e-14)
    # the right foot carries nothing
    assert np.isnan(loads.loads["r"].point).all() and not loads.loads["r"].force.any()


def test_two_plates_under_one_foot_sum_to_the_single_plate_result(w):
    whole = plate_for(w, [("l", 2)], "A", "M")
    ta = whole.time
    s0, s1, x = w.stances["l"][2]
    # Split the foot's load between a heel plate and a toe plate: fraction on the toe plate rises over stance.
    frac = np.clip((ta - s0) / (s1 - s0), 0, 1)
    fa, fb = whole.force * (1 - frac)[:, None], whole.force * frac[:, None]
    # COPs that keep the resultant's moment: heel plate 2 cm behind, toe plate so that fa*pa + fb*pb = F*p
    cop = whole.cop[:, 0]
    pa = cop - 0.02
    with np.errstate(invalid="ignore", divide="ignore"):
        pb = (whole.force[:, 1] * cop - fa[:, 1] * pa) / fb[:, 1]

    def mk(name, f, p, share):
        c = np.where((f[:, 1] > 20)[:, None], np.column_stack([p, np.zeros_like(p)]), np.nan)
        return PlateSignal(name, ta, f, c, whole.moment * share)

    heelp, toep = mk("HEEL", fa, pa, 1 - frac), mk("TOE", fb, pb, frac)
    one = quiet(assign_plates, [whole], w.feet, w.time)
    two = quiet(assign_plates, [heelp, toep], w.feet, w.time)
    assert [a.side for a in two.assignments] == ["l", "l"]
    (c,) = two.contacts["l"]
    assert set(c.plates) == {"HEEL", "TOE"}
    A, B = one.loads["l"], two.loads["l"]
    # Where every analog sample of the bin is above 20 N on both plates, the sum is the single plate's result
    # to rounding (same samples, a different order of additions).
    k = _bin_index(ta, block_edges(w.time))
    full = np.ones(w.time.size, bool)
    for f in (fa, fb):
        below = (k >= 0) & (k < w.time.size) & ~(f[:, 1] > 20)
        full[np.unique(k[below])] = False
    assert full.sum() > 40
    np.testing.assert_allclose(B.force[full], A.force[full], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(B.point[full], A.point[full], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B.moment[full], A.moment[full], rtol=1e-9, atol=1e-9)
    # Elsewhere a plate below its 20 N threshold contributes nothing (that is what the threshold means): the
    # sum misses less than 20 N.
    both = np.isfinite(A.point[:, 0]) & np.isfinite(B.point[:, 0])
    assert np.all(np.abs(B.force[both, 1] - A.force[both, 1]) < 20.0)


def test_time_stamps_on_bin_edges_do_not_move_samples_between_bins():
    n = 50
    t = 2.0 + np.arange(n) * 0.01  # rounding of 2.0 + k*0.01 and of the analog times at the bin edges
    ta = 2.0 - 0.005 + np.arange(10 * n) * 0.001  # analog samples starting exactly on the first edge
    k = _bin_index(ta, block_edges(t))
    assert np.bincount(k, minlength=n).tolist() == [10] * n


# ------------------------------------------------------------------------------------------------- bad inputs


def test_bad_inputs(w):
    plates = two_plates(w)
    with pytest.raises(ValidationError, match="side must be one of"):
        assign_plates(plates, {"left": w.feet["l"]}, w.time)
    with pytest.raises(ValidationError, match="heel: expected shape"):
        assign_plates(plates, {"l": FootLandmarks(w.feet["l"].heel[:-1], w.feet["l"].toe)}, w.time)
    with pytest.raises(MissingFieldError, match="heel and toe"):
        assign_plates(plates, {"l": SimpleNamespace(heel=w.feet["l"].heel)}, w.time)
    with pytest.raises(ValidationError, match=r"force plate 'A' force .* expected shape"):
        assign_plates([replace(plates[0], force=plates[0].force[:, :1])], w.feet, w.time)
    with pytest.raises(MissingFieldError, match="moment"):
        assign_plates([SimpleNamespace(name="X", time=plates[0].time, force=plates[0].force,
                                       cop=plates[0].cop)], w.feet, w.time)
    with pytest.raises(DataQualityError, match="strictly increasing"):
        assign_plates(plates, w.feet, w.time[::-1])
    with pytest.raises(ValidationError, match="unique"):
        assign_plates([plates[0], plates[0]], w.feet, w.time)
    with pytest.raises(ValidationError, match="tolerance_m"):
        assign_plates(plates, w.feet, w.time, tolerance_m=0)
    with pytest.raises(ValidationError, match="sequence"):
        assign_plates(plates[0], w.feet, w.time)


def test_an_unusable_plate_is_skipped_with_a_warning(w):
    dead = replace(two_plates(w)[0], name="DEAD", force=np.full((w.analog_time.size, 2), np.nan))
    with pytest.warns(PlateAssignmentWarning, match="'DEAD' has no finite force"):
        loads = assign_plates([dead, two_plates(w)[1]], w.feet, w.time)
    assert [a.plate for a in loads.assignments] == ["B"]


def test_free_moment_is_accepted_as_the_attribute_name(w):
    p = two_plates(w)[0]
    ns = SimpleNamespace(name="A", time=p.time, force=p.force, cop=p.cop, free_moment=p.moment)
    a = quiet(assign_plates, [ns], w.feet, w.time)
    b = quiet(assign_plates, [p], w.feet, w.time)
    np.testing.assert_array_equal(a.loads["l"].moment, b.loads["l"].moment)


def test_math_core_imports_no_io():
    code = ("import sys; import mocap_id.kinematics.plates\n"
            "bad = [m for m in ('ezc3d', 'typer', 'matplotlib', 'mocap_id.io', 'mocap_id.cli')"
            " if m in sys.modules]\n"
            "print('BAD=' + ','.join(bad))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "BAD="


# ------------------------------------------------------------------------------------------------- real files


def sagittal_c3d(path, forward_sign: int, heel: str, toes: tuple[str, ...], pelvis: tuple[str, ...]):
    """Read a Z-up C3D walking along ±X and project it by a plain axis swap: x = ±X, y = Z (the free moment
    about the vertical does not enter the sagittal plane: 0)."""
    c3d = pytest.importorskip("mocap_id.io.c3d", reason="C3D reader not available")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trial = c3d.read_c3d(path)

    def proj(a):
        return np.column_stack([forward_sign * a[:, 0], a[:, 2]])

    feet = {}
    for s in "lr":
        S = s.upper()
        h = proj(trial.markers[heel.format(S)])
        toe = np.mean([proj(trial.markers[m.format(S)]) for m in toes], axis=0)
        feet[s] = FootLandmarks(h, toe)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN frames outside the capture volume
        px = np.nanmean([proj(trial.markers[m])[:, 0] for m in pelvis], axis=0)
    plates = [PlateSignal(p.name, p.time, proj(p.force), proj(p.cop), np.zeros(p.time.size))
              for p in trial.force_plates]
    return SimpleNamespace(trial=trial, feet=feet, pelvis_x=px, plates=plates)


@pytest.fixture(scope="module")
def gait(shared_data):
    return sagittal_c3d(shared_data / "gait-c3d" / "Gait.c3d", -1, "{}HEE", ("{}TOE",),
                        ("RASI", "LASI", "VSAC"))


@pytest.fixture(scope="module")
def qualisys(shared_data):
    return sagittal_c3d(shared_data / "c3d-vendor-corpus" / "Qualisys.c3d", +1, "{}_FCC",
                        ("{}_FM1", "{}_FM5"), ("L_IAS", "R_IAS", "L_IPS", "R_IPS"))


@pytest.mark.parametrize("name", ["gait", "qualisys"])
def test_real_plates_go_to_the_foot_standing_on_them(name, request):
    d = request.getfixturevalue(name)
    loads = quiet(assign_plates, d.plates, d.feet, d.trial.time)
    # Independent check in the lab's horizontal plane (which the sagittal projection discards; Gait.c3d's two
    # plates lie side by side across the walkway): at mid-contact the assigned foot's heel marker rests inside
    # the plate's corners (within 6 cm of the floor), the other foot's heel is outside them or more than 8 cm
    # up (swinging over the plate).
    label = {"gait": "{}HEE", "qualisys": "{}_FCC"}[name]
    for p in d.trial.force_plates:
        (a,) = [a for a in loads.assignments if a.plate == p.name]
        assert a.side in ("l", "r")
        k = int(np.argmin(np.abs(d.trial.time - (0.5 * (a.start + a.end)))))
        lo, hi = p.corners[:, :2].min(axis=0), p.corners[:, :2].max(axis=0)
        for s in "lr":
            xyz = d.trial.markers[label.format(s.upper())][k]
            on_plate = bool(np.all((lo <= xyz[:2]) & (xyz[:2] <= hi))) and xyz[2] < 0.06
            clear = bool(np.any((xyz[:2] < lo) | (xyz[:2] > hi))) or xyz[2] > 0.08
            assert (on_plate if s == a.side else clear), (a, s, xyz, lo, hi)
        # the COP is on that sole: a few cm (marker height), far less than the 0.15 m tolerance
        assert getattr(a, f"distance_{a.side}_m") < 0.05
    assert sorted(a.side for a in loads.assignments) == ["l", "r"]
