"""Landmarks → model coordinates (docs/THEORY.md §Model, docs/NOTATION.md §Conventions): exact round trips
through Pinocchio's forward kinematics for every layout and side, the docs/NOTATION.md signs on hand-built
poses, single-leg trials, static calibration, and the real files: Gait.c3d's gait pattern and leg2d's
known-answer angles (refresults.mat)."""

from __future__ import annotations

import subprocess
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.io.definitions import load_prosthesis
from mocap_id.kinematics.coordinates import (
    coordinates_from_landmarks,
    foot_offsets_from_static,
    landmarks_from_coordinates,
    segment_length_variation,
    segment_lengths_from_static,
)
from mocap_id.model.spec import full_system_spec, subsystem_spec
from mocap_id.model.subject import Subject, VirtualSocket, able_bodied_subject

# Round trips: atan2 of differences of FK points and sums of angles, all of order 1 rad or 1 m: rounding only.
EXACT = 1e-12


def _spec(kind: str, side: str):
    if kind == "amputee":
        return full_system_spec(Subject(side=side), load_prosthesis(None))
    if kind == "amputee_offset":
        # a prosthesis with every geometric offset non-zero: knee ahead of the socket axis, ankle ahead of the
        # knee,
        # heel higher than the toe (sloped sole line) — the coordinates must follow the model's geometry
        p = replace(
            load_prosthesis(None),
            knee=(0.02, -0.2),
            ankle=(0.015, -0.4),
            heel=(-0.06, -0.07),
            toe=(0.16, -0.09),
        )
        return full_system_spec(Subject(side=side), p)
    return full_system_spec(able_bodied_subject(1.75, 70.0, socket=VirtualSocket(side, kind, 0.4)))


LAYOUTS = [(k, s) for k in ("amputee", "amputee_offset", "hip", "thigh", "shank") for s in ("right", "left")]


def _random_q(spec, n=200, seed=0):
    """Random configurations within physiological ranges (rad, m)."""
    rng = np.random.default_rng(seed)
    ranges = {
        "base_x": (-1.0, 5.0),
        "base_y": (0.75, 1.1),
        "base_rz": (-0.5, 0.5),
        "hip": (-0.5, 1.2),
        "knee": (0.0, 1.4),
        "ankle": (-0.6, 0.5),
    }
    q = np.zeros((n, len(spec.coordinate_names)))
    for i, c in enumerate(spec.coordinate_names):
        key = c if c.startswith("base") else c.split("_")[0]
        if key in ranges:
            q[:, i] = rng.uniform(*ranges[key], n)
    return q


@pytest.mark.parametrize("kind, side", LAYOUTS)
def test_round_trip_q_to_landmarks_to_q(kind, side):
    spec = _spec(kind, side)
    q = _random_q(spec)
    L = landmarks_from_coordinates(spec, q)
    jc = coordinates_from_landmarks(L, spec)
    np.testing.assert_allclose(jc.q, q, rtol=0, atol=EXACT)
    assert jc.missing == ()
    assert jc.layout == ("human-prosthesis" if kind.startswith("amputee") else "virtual-socket")
    # rigid FK landmarks: no segment stretches
    assert max(jc.length_variation.values()) < EXACT


@pytest.mark.parametrize("kind, side", LAYOUTS)
def test_socket_world_pose_matches_pinocchio(kind, side):
    import pinocchio as pin

    from mocap_id.model.build import build

    spec = _spec(kind, side)
    rm = build(spec)
    q = _random_q(spec, n=20, seed=3)
    jc = coordinates_from_landmarks(landmarks_from_coordinates(rm, q), rm)
    data = rm.model.createData()
    sub = subsystem_spec(spec)
    assert jc.subsystem_names == sub.coordinate_names
    for i in range(q.shape[0]):
        pin.framesForwardKinematics(rm.model, data, q[i])
        M = data.oMf[rm.frame_id["socket"]]
        th = np.arctan2(M.rotation[1, 0], M.rotation[0, 0])
        np.testing.assert_allclose(jc.socket_world[i], [M.translation[0], M.translation[1], th], atol=EXACT)
    s = spec.side
    for c in sub.coordinate_names[3:]:  # the subsystem's joints are the full system's, same names (docs/NOTATION.md §Conventions)
        np.testing.assert_array_equal(jc.column(c), jc.q[:, spec.coordinate_names.index(c)])
        assert c.endswith(f"_{s}")


@pytest.mark.parametrize("side", ["r", "l"])
def test_foot_offset_is_subtracted(side):
    """Toe marker raised by rotating it 0.12 rad about the heel: with foot_offset 0.12 the ankle is
    unchanged."""
    spec = _spec("thigh", "right")
    q = _random_q(spec, n=30)
    L = landmarks_from_coordinates(spec, q)
    d = L[f"toe_{side}"] - L[f"heel_{side}"]
    a = 0.12
    c, s = np.cos(a), np.sin(a)
    L[f"toe_{side}"] = L[f"heel_{side}"] + np.column_stack(
        [c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]]
    )
    i = spec.coordinate_names.index(f"ankle_{side}")
    shifted = coordinates_from_landmarks(L, spec).q
    np.testing.assert_allclose(shifted[:, i], q[:, i] + a, atol=EXACT)  # toe up = dorsiflexion +
    np.testing.assert_allclose(coordinates_from_landmarks(L, spec, foot_offset={side: a}).q, q, atol=EXACT)


# ------------------------------------------------------------------------------------------------------------
# signs on hand-built poses (docs/NOTATION.md §Conventions)


def _pose(
    hip=(0.0, 1.0),
    shoulder=(0.0, 1.5),
    knee=(0.0, 0.6),
    ankle=(0.0, 0.2),
    heel=(-0.05, 0.13),
    toe=(0.15, 0.13),
):
    pts = {"hip_r": hip, "shoulder": shoulder, "knee_r": knee, "ankle_r": ankle, "heel_r": heel, "toe_r": toe}
    return {k: np.array([[v[0], v[1], 0.0]]) for k, v in pts.items()}


def _q(pose, name):
    spec = _spec("hip", "right")
    return coordinates_from_landmarks(pose, spec, legs=("r",)).column(name)[0]


def test_sign_conventions_on_hand_built_poses():
    d = np.radians(30.0)
    assert _q(_pose(), "hip_r") == pytest.approx(0.0, abs=EXACT)
    assert _q(_pose(), "knee_r") == pytest.approx(0.0, abs=EXACT)
    assert _q(_pose(), "ankle_r") == pytest.approx(0.0, abs=EXACT)
    assert _q(_pose(), "base_rz") == pytest.approx(0.0, abs=EXACT)
    # HAT tilted backward (shoulder behind the hip, world -x): base_rz > 0 ("rotated by +rz about +z")
    assert _q(_pose(shoulder=(-0.5 * np.sin(d), 1 + 0.5 * np.cos(d))), "base_rz") == pytest.approx(d)
    # thigh swung forward (knee ahead of the hip): hip flexion +; the whole leg moves with it
    knee = (0.4 * np.sin(d), 1 - 0.4 * np.cos(d))
    ankle = (knee[0], knee[1] - 0.4)  # shank hanging straight down from the forward knee: knee flexion = 30°
    heel, toe = (ankle[0] - 0.05, ankle[1] - 0.07), (ankle[0] + 0.15, ankle[1] - 0.07)  # sole level
    p = _pose(knee=knee, ankle=ankle, heel=heel, toe=toe)
    assert _q(p, "hip_r") == pytest.approx(d)
    assert _q(p, "knee_r") == pytest.approx(d)  # flexion +, although the knee axis is -z
    assert _q(p, "ankle_r") == pytest.approx(0.0, abs=EXACT)
    # toe raised relative to a vertical shank: dorsiflexion +
    toe_up = (0.2 * np.cos(d) - 0.05, 0.13 + 0.2 * np.sin(d))
    assert _q(_pose(toe=toe_up), "ankle_r") == pytest.approx(d)
    # HAT relative: a backward HAT tilt of 30° with a vertical thigh is 30° of hip extension (hip = phi -
    # base_rz)
    assert _q(_pose(shoulder=(-0.5 * np.sin(d), 1 + 0.5 * np.cos(d))), "hip_r") == pytest.approx(-d)


# ------------------------------------------------------------------------------------------------------------
# single leg, missing and bad landmarks


def test_single_leg_says_what_is_missing():
    spec = _spec("hip", "right")
    q = _random_q(spec, n=40)
    L = {k: v for k, v in landmarks_from_coordinates(spec, q).items() if not k.endswith("_l")}
    with pytest.raises(MissingFieldError) as e:
        coordinates_from_landmarks(L, spec)
    msg = str(e.value)
    assert "hip_l, knee_l, ankle_l, heel_l, toe_l" in msg and "needed by hip_l, knee_l, ankle_l" in msg
    assert "available: hip_r, knee_r, ankle_r, shoulder, heel_r, toe_r" in msg and "legs=('r',)" in msg
    jc = coordinates_from_landmarks(L, spec, legs=("r",))
    assert jc.layout == "single-leg" and jc.missing == ("hip_l", "knee_l", "ankle_l")
    for i, c in enumerate(jc.names):
        if c in jc.missing:
            assert np.isnan(jc.q[:, i]).all()
        else:
            np.testing.assert_allclose(jc.q[:, i], q[:, i], atol=EXACT)
    # hip virtual socket: subsystem = socket world pose (hip position, HAT angle) + hip, knee, ankle —
    # complete
    assert jc.subsystem_names == (
        "socket_world_x",
        "socket_world_y",
        "socket_world_rz",
        "hip_r",
        "knee_r",
        "ankle_r",
    )
    np.testing.assert_allclose(jc.subsystem_q, q[:, [0, 1, 2, 9, 10, 11]], atol=EXACT)
    assert any("NaN, not estimated" in n for n in jc.notes)


def test_single_leg_on_the_other_side_has_no_subsystem():
    spec = _spec("thigh", "right")
    q = _random_q(spec, n=10)
    L = {k: v for k, v in landmarks_from_coordinates(spec, q).items() if not k.endswith("_r") or k == "hip_r"}
    jc = coordinates_from_landmarks(L, spec, legs=("l",))
    assert jc.missing == ("hip_r", "knee_r", "ankle_r")
    assert np.isnan(jc.socket_world).all() and np.isnan(jc.subsystem_q).all()


def test_bad_landmarks():
    spec = _spec("hip", "right")
    L = landmarks_from_coordinates(spec, _random_q(spec, n=10))
    L["knee_r"] = L["knee_r"].copy()
    L["knee_r"][4] = np.nan
    with pytest.raises(DataQualityError, match="knee_r is not finite in 1 frame"):
        coordinates_from_landmarks(L, spec)
    L["knee_r"] = L["hip_r"].copy()
    with pytest.raises(DataQualityError, match="hip_r and knee_r coincide"):
        coordinates_from_landmarks(L, spec)
    with pytest.raises(ValidationError, match="not a full-system model"):
        coordinates_from_landmarks(L, subsystem_spec(spec))
    with pytest.raises(ValidationError, match="legs"):
        coordinates_from_landmarks(L, spec, legs=("x",))
    with pytest.raises(ValidationError, match="foot_offset"):
        coordinates_from_landmarks(L, spec, foot_offset={"right": 0.1})


def test_amputee_needs_socket_and_prosthesis_landmarks():
    spec = _spec("amputee", "right")
    L = landmarks_from_coordinates(spec, _random_q(spec, n=5))
    assert {"socket_r", "socket_axis_r", "pknee_r", "pankle_r", "pheel_r", "ptoe_r"} <= set(L)
    del L["socket_axis_r"]
    with pytest.raises(MissingFieldError, match=r"socket_axis_r \(needed by hip_r\)"):
        coordinates_from_landmarks(L, spec)


# ------------------------------------------------------------------------------------------------------------
# static calibration and data quality


def test_segment_lengths_from_a_static_pose_recover_the_model():
    subject = able_bodied_subject(
        1.75,
        70.0,
        socket=VirtualSocket("right", "thigh", 0.5),
        segment_lengths={
            "thigh": 0.41,
            "shank": 0.43,
            "hat": 0.52,
            "foot": 0.26,
            "ankle_height": 0.07,
            "heel": 0.06,
        },
    )
    spec = full_system_spec(subject)
    q = np.zeros((50, len(spec.coordinate_names)))
    q[:, 1] = 0.41 + 0.43 + 0.07  # standing: soles on the floor y = 0
    L = landmarks_from_coordinates(spec, q)
    got = segment_lengths_from_static(L)
    assert got == pytest.approx(dict(subject.segment_lengths), abs=EXACT)
    assert segment_lengths_from_static(L, floor=0.0)["ankle_height"] == pytest.approx(0.07, abs=EXACT)
    assert foot_offsets_from_static(L) == pytest.approx({"l": 0.0, "r": 0.0}, abs=EXACT)
    # a heel marker 2 cm higher than the toe marker: its offset, and the foot length along the sole stays 0.26
    L["heel_r"] = L["heel_r"] + [0.0, 0.02, 0.0]
    off = foot_offsets_from_static(L)["r"]
    assert off == pytest.approx(-np.arctan2(0.02, 0.26), abs=EXACT)
    assert segment_lengths_from_static(
        {k: v for k, v in L.items() if k.endswith("_r")}, foot_offset={"r": off}
    )["foot"] == pytest.approx(0.26, abs=EXACT)


def test_segment_length_variation_is_the_max_deviation():
    spec = _spec("thigh", "right")
    L = landmarks_from_coordinates(spec, _random_q(spec, n=100))
    assert max(segment_length_variation(L).values()) < EXACT
    L["knee_r"] = L["knee_r"].copy()
    L["knee_r"][10, 1] -= 0.03  # one frame 3 cm too low along a thigh pointing roughly down
    var = segment_length_variation(L)
    assert 0.02 < var["hip_r-knee_r"] < 0.031 and var["hip_l-knee_l"] < EXACT


def test_coordinates_module_imports_no_io_cli_or_plotting():
    code = (
        "import sys\nimport mocap_id.kinematics.coordinates, mocap_id.kinematics.markers\n"
        "bad = [m for m in ('ezc3d', 'typer', 'matplotlib', 'mocap_id.io', 'mocap_id.cli')\n"
        "       if m in sys.modules]\n"
        "print('BAD=' + ','.join(bad))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "BAD=", r.stdout


# ------------------------------------------------------------------------------------------------------------
# real files


def test_gait_c3d_gives_a_plausible_gait_pattern(shared_data):
    from mocap_id.io.c3d import read_c3d
    from mocap_id.io.maps import load_marker_map
    from mocap_id.kinematics.frame import sagittal_frame_of
    from mocap_id.kinematics.markers import landmarks, usable_frames

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trial = read_c3d(shared_data / "gait-c3d" / "Gait.c3d")
    pig = load_marker_map("plugin_gait")
    sl = usable_frames(trial.markers, pig)
    L = landmarks(
        {k: v[sl] for k, v in trial.markers.items()}, pig, frame=sagittal_frame_of(trial), source=trial.source
    )
    spec = _spec("thigh", "right")
    jc = coordinates_from_landmarks(L, spec, foot_offset=pig.foot_offset, source=trial.source)
    deg = {c: np.degrees(jc.column(c)) for c in jc.names if c not in ("base_x", "base_y")}
    for s in "lr":
        # knee flexion of walking: ~0° near heel strike, ~60° in swing. -5°: hyperextension within marker
        # error
        assert -5.0 < deg[f"knee_{s}"].min() < 5.0 and 50.0 < deg[f"knee_{s}"].max() < 75.0
        assert -35.0 < deg[f"hip_{s}"].min() < -10.0 and 15.0 < deg[f"hip_{s}"].max() < 40.0
        assert -30.0 < deg[f"ankle_{s}"].min() < -5.0 and 5.0 < deg[f"ankle_{s}"].max() < 30.0
    assert np.all(np.abs(deg["base_rz"]) < 15.0)  # trunk near upright
    # no wrapping jumps: <= 10°/frame at 100 Hz is 1000°/s, twice the fastest knee in gait and far from 360°
    for c, v in deg.items():
        assert np.abs(np.diff(v)).max() < 10.0, c
    np.testing.assert_allclose(jc.column("socket_rz"), 0.0)
    assert jc.column("base_x")[-1] - jc.column("base_x")[0] > 2.5  # walked ~2.8 m forward in world x
    assert max(jc.length_variation.values()) < 0.03  # skin motion: a few cm at most


@pytest.fixture(scope="module")
def leg2d_angles(shared_data):
    """leg2d landmarks filtered per cut-off; ours mapped to leg2d's conventions."""
    import scipy.io

    from mocap_id.io.delimited import read_delimited
    from mocap_id.io.maps import load_marker_map
    from mocap_id.kinematics import differentiate
    from mocap_id.kinematics.frame import sagittal_frame_of
    from mocap_id.kinematics.markers import GapFilledWarning, landmarks

    folder = shared_data / "leg2d-winter-method"
    trial = read_delimited(folder / "rawdata.txt", "leg2d")
    mm = load_marker_map("leg2d")
    with pytest.warns(GapFilledWarning):  # RSHO, RGTRO, RLEK, RLM have 1-4 frame gaps
        L = landmarks(trial.markers, mm, frame=sagittal_frame_of(trial), source=trial.source)
    spec = full_system_spec(able_bodied_subject(1.75, 67.2, socket=VirtualSocket("right", "hip")))
    ref = scipy.io.loadmat(folder / "refresults.mat")["refresults"]

    def angles(cutoff_hz):
        Lf = {
            k: differentiate(trial.time, v, method="butterworth", cutoff_hz=cutoff_hz).position
            for k, v in L.items()
        }
        jc = coordinates_from_landmarks(Lf, spec, legs=("r",), foot_offset=mm.foot_offset)
        # leg2d's conventions: hip flexion + and knee flexion + are ours; its ankle is + in PLANTARflexion and
        # is
        # the relative angle of the heel-MT5 line to the shank line, -90° when they are perpendicular:
        # ankle_leg2d = -(phi_foot - (phi_shank - pi/2)) = -ankle_ours - pi/2, foot offset 0 (heel at MT5
        # height).
        ours = np.column_stack([jc.column("hip_r"), jc.column("knee_r"), -jc.column("ankle_r") - np.pi / 2])
        return np.degrees(np.abs(ours - ref[:, :3]))

    return angles


def test_leg2d_angles_with_the_documented_6hz_filter(leg2d_angles):
    """At the documented 6 Hz (Winter-corrected, 2nd order both ways) our angles agree with refresults to
    0.57° / 1.80° / 2.58° (hip / knee / ankle), RMS 0.19° / 0.49° / 0.65°. The differences do not come from
    our filter: a throw-away re-implementation of leg2d's own filter (myfiltfilt.m, not kept) at 6 Hz was off
    by as much (2.5° at the ankle), and they vanish at an effective ~4 Hz cut-off (next test), so
    refresults.mat was evidently produced with more smoothing than the 6 Hz its test script states. Bounds:
    the observed maxima + ~10 %; a sign or offset error would be >= 10°."""
    err = leg2d_angles(6.0)
    assert np.all(err.max(axis=0) < [0.65, 2.0, 2.85])
    assert np.all(np.sqrt((err**2).mean(axis=0)) < [0.25, 0.6, 0.75])


def test_leg2d_angles_match_refresults_at_an_effective_4hz_cutoff(leg2d_angles):
    """The cut-off that reproduces refresults: interior frames (10-290) to 0.08° / 0.10° / 0.08° (hip / knee /
    ankle) — what remains is leg2d's filter (zero initial state, no prewarping, gaps interpolated after
    filtering) vs ours (odd reflection padding, prewarped bilinear, gaps filled before): 0.15° bound. The
    first and last 10 frames differ by up to 0.5° from those edge treatments: 0.6° bound."""
    err = leg2d_angles(4.0)
    assert np.all(err[10:-10].max(axis=0) < 0.15)
    assert np.all(err.max(axis=0) < 0.6)
