"""Lab → sagittal frame detection (docs/THEORY.md §Pipeline item 2, docs/NOTATION.md §Conventions): real files
with Z-up and Y-up labs walking ±X, a planar text trial, treadmill and static fallbacks, reversals, and
synthetic relabellings of one real trial to every lab orientation, which the detected frame must undo exactly
(a signed permutation: no rounding at all)."""

from __future__ import annotations

import itertools
import subprocess
import sys
import warnings

import numpy as np
import pytest

from mocap_id.errors import DataQualityError, ValidationError
from mocap_id.kinematics.frame import FrameWarning, SagittalFrame, detect_sagittal_frame, sagittal_frame_of


def _read_c3d(path):
    from mocap_id.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter(
            "ignore"
        )  # the reader's own C3DWarnings (plate origins, EMG units) are not tested here
        return read_c3d(path)


@pytest.fixture(scope="module")
def gait(shared_data):
    return _read_c3d(shared_data / "gait-c3d" / "Gait.c3d")


@pytest.fixture(scope="module")
def qualisys(shared_data):
    return _read_c3d(shared_data / "c3d-vendor-corpus" / "Qualisys.c3d")


@pytest.fixture(scope="module")
def bts(shared_data):
    return _read_c3d(shared_data / "c3d-vendor-corpus" / "BTS.c3d")


@pytest.fixture(scope="module")
def leg2d(shared_data):
    from mocap_id.io.delimited import read_delimited

    return read_delimited(shared_data / "leg2d-winter-method" / "rawdata.txt", "leg2d")


def _median_world(frame, markers, label):
    return np.nanmedian(frame.to_world(markers[label]), axis=0)


# ------------------------------------------------------------------------------------------------------------
# real files


@pytest.mark.parametrize(
    "name, vertical, forward, right, left",
    [
        ("gait", "+z", "-x", "RASI", "LASI"),  # Motion Analysis: Z up, the subject walks towards -X
        ("bts", "+y", "+x", "r asis", "l asis"),  # BTS: Y up
        ("qualisys", "+z", "+x", "R_IAS", "L_IAS"),  # Qualisys: Z up
    ],
)
def test_real_c3d_files_detected_and_walker_faces_world_x(request, name, vertical, forward, right, left):
    trial = request.getfixturevalue(name)
    frame = sagittal_frame_of(trial)
    assert (frame.vertical_axis, frame.forward_axis) == (vertical, forward)
    assert "pelvis markers" in frame.method["vertical"] and "feet markers" in frame.method["vertical"]
    assert frame.method["forward"].startswith("net displacement of pelvis markers")
    assert not frame.progression_reverses and frame.reversal_frames == ()
    w = frame.markers_to_world(trial.markers)
    # world z = x × y points to the walker's right: the right ASIS is on the +z side of the left one
    # (docs/NOTATION.md §Conventions)
    assert _median_world(frame, trial.markers, right)[2] > _median_world(frame, trial.markers, left)[2] + 0.15
    # the pelvis moves forward (+x) overall and sits ~0.8-1 m above the floor (world y)
    pel = w[right]
    ok = np.isfinite(pel).all(1)
    assert pel[ok][-1, 0] - pel[ok][0, 0] > 2.0
    assert 0.7 < np.median(pel[ok, 1]) < 1.1


@pytest.mark.parametrize("name", ["gait", "bts", "qualisys"])
def test_ground_reactions_and_cops_in_world_axes(request, name):
    """Force on the body by the ground points up (world +y) in stance and the COP lies on the floor (world y ≈
    0), through the same to_world used for markers."""
    trial = request.getfixturevalue(name)
    frame = sagittal_frame_of(trial)
    loaded = 0
    for plate in trial.force_plates:
        F, C = frame.to_world(plate.force), frame.to_world(plate.cop)
        on = np.isfinite(C).all(1)
        if not on.any():
            continue
        loaded += 1
        assert np.median(F[on, 1]) > 400.0  # N: body weight order, pushing up
        # 6 mm: COPs are on the plate surface, which is the lab floor within the plates' mounting (BTS: 5.3
        # mm)
        assert np.max(np.abs(C[on, 1])) < 0.006
        np.testing.assert_array_equal(frame.to_sagittal(plate.force)[on], F[on, :2])
    assert loaded >= 2


def test_leg2d_planar_trial_uses_the_readers_axes(leg2d):
    frame = sagittal_frame_of(leg2d)
    assert (frame.vertical_axis, frame.forward_axis) == ("+y", "+x")
    assert "planar trial" in frame.method["vertical"]
    np.testing.assert_array_equal(frame.R, np.eye(3))
    w = frame.to_world(leg2d.markers["RMT5"])
    np.testing.assert_array_equal(w[:, 2], 0.0)  # planar: z stays 0


def test_leg2d_without_hints_is_a_treadmill_found_by_swing_velocity(leg2d):
    """The same file detected from its markers alone: RGTRO (pelvis level) above RHEE/RMT5/RLM along +y; no
    net progression (treadmill), so the forward sign comes from the feet's swing."""
    frame = detect_sagittal_frame(leg2d.markers, rate=100.0)
    assert (frame.vertical_axis, frame.forward_axis) == ("+y", "+x")
    assert frame.method["forward"].startswith("swing velocity")
    assert abs(frame.evidence["net_displacement_m"]["x"]) < 0.3


def test_static_trial_faces_by_pelvis_markers(shared_data):
    trial = _read_c3d(shared_data / "c3d-vendor-corpus" / "FP_Type1.c3d")
    frame = sagittal_frame_of(trial)
    assert (frame.vertical_axis, frame.forward_axis) == ("+y", "-x")
    assert frame.method["forward"].startswith("facing (pelvis")


# ------------------------------------------------------------------------------------------------------------
# synthetic relabellings of a real trial


def _relabel(frame_true: SagittalFrame, world: dict) -> dict:
    return {k: frame_true.to_lab(v) for k, v in world.items()}


def _all_proper_orientations():
    out = []
    for v, f in itertools.permutations(range(3), 2):
        for sv, sf in itertools.product((1, -1), repeat=2):
            out.append((("+" if sv > 0 else "-") + "xyz"[v], ("+" if sf > 0 else "-") + "xyz"[f]))
    return out


EIGHT_LABS = [(v, f) for v in ("+z", "+y") for f in ("+x", "-x", "+y", "-y", "+z", "-z") if v[1] != f[1]]


@pytest.mark.parametrize("vertical, forward", EIGHT_LABS)
def test_every_lab_orientation_is_undone_exactly(qualisys, vertical, forward):
    """Qualisys (Z up, +X) moved to world axes and relabelled as a lab with ``vertical`` up, walking
    ``forward``."""
    world = sagittal_frame_of(qualisys).markers_to_world(qualisys.markers)
    true = SagittalFrame.from_axes(vertical, forward)
    lab = _relabel(true, world)
    frame = detect_sagittal_frame(lab, rate=qualisys.rate)
    np.testing.assert_array_equal(frame.R, true.R)
    assert (frame.vertical_axis, frame.forward_axis) == (vertical, forward)
    for k in ("R_IAS", "L_FCC", "CV7"):
        np.testing.assert_array_equal(frame.to_world(lab[k]), world[k])  # exact: a signed permutation


@pytest.mark.parametrize("vertical, forward", EIGHT_LABS)
def test_every_lab_orientation_without_labels(qualisys, vertical, forward):
    """Labels hidden (M0, M1, ...): the tallest axis of the cloud, signed by the floor, and the markers'
    centroid progression."""
    world = sagittal_frame_of(qualisys).markers_to_world(qualisys.markers)
    true = SagittalFrame.from_axes(vertical, forward)
    lab = {f"M{i}": v for i, v in enumerate(_relabel(true, world).values())}
    frame = detect_sagittal_frame(lab, rate=qualisys.rate)
    np.testing.assert_array_equal(frame.R, true.R)
    assert frame.method["vertical"].startswith("no body-part labels")


@pytest.mark.parametrize("vertical, forward", _all_proper_orientations())
def test_all_24_orientations_with_labels(gait, vertical, forward):
    """With labels even a 'down' vertical axis is found (pelvis above feet), for all 24 proper rotations."""
    world = sagittal_frame_of(gait).markers_to_world(gait.markers)
    true = SagittalFrame.from_axes(vertical, forward)
    frame = detect_sagittal_frame(_relabel(true, world), rate=gait.rate)
    np.testing.assert_array_equal(frame.R, true.R)


def test_treadmill_fallback_on_a_real_trial(qualisys):
    """Qualisys with the pelvis' forward progression subtracted from every marker: a treadmill trial."""
    frame = sagittal_frame_of(qualisys)
    world = frame.markers_to_world(qualisys.markers)
    pelvis = np.mean([world[k] for k in ("R_IAS", "L_IAS", "R_IPS", "L_IPS")], axis=0)
    shift = np.zeros_like(pelvis)
    shift[:, 0] = pelvis[:, 0] - pelvis[0, 0]
    tread = {k: frame.to_lab(v - shift) for k, v in world.items()}
    found = detect_sagittal_frame(tread, rate=qualisys.rate)
    assert (found.vertical_axis, found.forward_axis) == ("+z", "+x")
    assert found.method["forward"].startswith("swing velocity")


def test_a_trial_that_turns_around_is_flagged(qualisys):
    """The trial followed by itself played backwards: the pelvis velocity changes sign once, at the join."""
    m = {k: np.vstack([v, v[::-1]]) for k, v in qualisys.markers.items()}
    n = qualisys.n_frames
    with pytest.warns(FrameWarning, match="reverses"):
        frame = detect_sagittal_frame(m, rate=qualisys.rate)
    assert frame.progression_reverses
    assert len(frame.reversal_frames) == 1
    # 0.15 s at 200 Hz: the 0.25 s smoothing window blurs where the (instantaneous) turn shows
    assert abs(frame.reversal_frames[0] - n) <= 30
    assert frame.forward_axis in ("+x", "-x")


def test_walking_backwards_contradicts_facing(qualisys):
    """Time-reversed: the pelvis moves -X while the ASIS stay ahead of the PSIS in +X."""
    m = {k: v[::-1] for k, v in qualisys.markers.items()}
    with pytest.warns(FrameWarning, match="faces"):
        frame = detect_sagittal_frame(m, rate=qualisys.rate)
    assert frame.forward_axis == "-x"
    assert frame.evidence["facing_contradicts_progression"]


def test_diagonal_walk_warns(qualisys):
    world = sagittal_frame_of(qualisys).markers_to_world(qualisys.markers)
    a = np.radians(30.0)
    rot = np.array(
        [[np.cos(a), 0.0, -np.sin(a)], [0.0, 1.0, 0.0], [np.sin(a), 0.0, np.cos(a)]]
    )  # about world y
    lab = {k: SagittalFrame.from_axes("+z", "+x").to_lab(v @ rot.T) for k, v in world.items()}
    with pytest.warns(FrameWarning, match="30° off"):
        frame = detect_sagittal_frame(lab, rate=qualisys.rate)
    assert frame.evidence["progression_off_axis_deg"] == pytest.approx(30.0, abs=1.0)  # 1°: pelvis sway


# ------------------------------------------------------------------------------------------------------------
# overrides, frame algebra, bad input


def test_overrides(gait):
    f = detect_sagittal_frame(gait.markers, vertical="Z", forward="-x")
    assert (f.vertical_axis, f.forward_axis) == ("+z", "-x") and f.method == {
        "vertical": "given",
        "forward": "given",
    }
    f = detect_sagittal_frame(gait.markers, vertical="z")  # forward still detected
    assert f.forward_axis == "-x" and f.method["vertical"] == "given"
    with pytest.raises(ValidationError, match="perpendicular"):
        detect_sagittal_frame(gait.markers, vertical="z", forward="-z")
    with pytest.raises(ValidationError, match="lab axis"):
        detect_sagittal_frame(gait.markers, vertical="up")


def test_frame_algebra():
    f = SagittalFrame.from_axes("+y", "-z")  # a Y-up lab walking towards -Z
    np.testing.assert_array_equal(f.to_world([0, 0, -1]), [1, 0, 0])  # forward
    np.testing.assert_array_equal(f.to_world([0, 1, 0]), [0, 1, 0])  # up
    np.testing.assert_array_equal(f.R[2], np.cross(f.R[0], f.R[1]))  # z = x × y
    assert round(np.linalg.det(f.R)) == 1
    p = np.array([[1.0, 2.0, 3.0], [np.nan, np.nan, np.nan]])
    np.testing.assert_array_equal(f.to_lab(f.to_world(p)), p)
    np.testing.assert_array_equal(f.to_world(p)[0], f.R @ p[0])
    assert f.to_sagittal(p).shape == (2, 2)
    with pytest.raises(ValidationError):
        SagittalFrame(R=np.diag([1.0, 1.0, -1.0]), vertical_axis="+y", forward_axis="+x", method={})


def test_not_enough_evidence():
    rng = np.random.default_rng(1)
    static = {f"M{i}": np.tile(rng.normal(size=3) * 0.1, (100, 1)) for i in range(3)}
    with pytest.raises(DataQualityError, match="pass vertical="):
        detect_sagittal_frame(static)
    with pytest.raises(DataQualityError, match="pass forward="):
        detect_sagittal_frame(static, vertical="z")


def test_frame_module_imports_no_io_or_toml():
    """docs/ARCHITECTURE.md: the math core imports no file I/O, CLI or plotting, and reads no TOML."""
    code = (
        "import sys\nimport mocap_id.kinematics.frame\n"
        "bad = [m for m in ('ezc3d', 'typer', 'matplotlib', 'mocap_id.io', 'tomllib', 'mocap_id._toml') "
        "if m in sys.modules]\n"
        "print('BAD=' + ','.join(bad))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "BAD=", r.stdout
