"""OpenSim IK coordinates → model coordinates (docs/THEORY.md §Pipeline item 3,
docs/NOTATION.md §Conventions): exact synthetic round trips through an independent inverse mapping for every
layout and side, the pelvis_tilt / hip / knee / ankle senses against OpenSim's own forward kinematics on a
code-built gait2392-like model, a real round trip through a .mot file in degrees read with the shipped
gait2392 map, single-leg trials and the errors for missing columns."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.io.definitions import load_prosthesis
from mocap_id.io.opensim import read_mot, write_mot
from mocap_id.kinematics.ik import HIP_OFFSETS_M, coordinates_from_ik
from mocap_id.model.spec import full_system_spec, subsystem_spec
from mocap_id.model.subject import Subject, VirtualSocket, able_bodied_subject

try:
    import opensim  # type: ignore[import-not-found]

    opensim.Logger.removeFileSink()  # otherwise OpenSim writes opensim.log into the current directory
    opensim.Logger.setLevelString("warn")
except ImportError:  # pragma: no cover - depends on the environment
    opensim = None

needs_opensim = pytest.mark.skipif(
    opensim is None, reason="opensim Python package not importable; the OpenSim sign cross-check is skipped"
)

# Sums, differences and one 2x2 rotation of numbers of order 1 rad / 1 m: rounding only (~1e-16 each).
EXACT = 1e-12


def _spec(kind: str, side: str):
    if kind == "amputee":
        return full_system_spec(Subject(side=side), load_prosthesis(None))
    return full_system_spec(able_bodied_subject(1.75, 70.0, socket=VirtualSocket(side, kind, 0.4)))


LAYOUTS = [(k, s) for k in ("amputee", "hip", "thigh", "shank") for s in ("right", "left")]


def _random_q(spec, n=200, seed=0):
    """Random configurations within physiological ranges (rad, m); socket coordinates 0."""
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


def _opensim_columns(spec, q, *, hip_offset, pelvis_tilt, lumbar, mapped=True, foot_offset=None):
    """The inverse mapping, written independently of the code under test: model q → the columns an OpenSim
    IK would give for the same pose. The pelvis/lumbar split of the HAT pitch is free: ``pelvis_tilt`` is
    given and the lumbar extension is the rest. ``mapped``: project names (hip_r, knee_r flexion +), as
    read_mot returns them; else OpenSim gait2392 file names (hip_flexion_r, knee_angle_r extension +)."""
    col = {c: q[:, i] for i, c in enumerate(spec.coordinate_names)}
    dx, dy = hip_offset
    t = np.broadcast_to(np.asarray(pelvis_tilt, dtype=float), (q.shape[0],)).copy()
    out = {
        # pelvis origin = hip centre − R(t)·offset
        "pelvis_tx": col["base_x"] - (np.cos(t) * dx - np.sin(t) * dy),
        "pelvis_ty": col["base_y"] - (np.sin(t) * dx + np.cos(t) * dy),
        "pelvis_tilt": t,
    }
    if lumbar:
        out["lumbar_extension"] = col["base_rz"] - t
    lumb = out.get("lumbar_extension", 0.0)
    for s in ("l", "r"):
        hip = col[f"hip_{s}"] + lumb  # OpenSim's hip flexion is relative to the pelvis
        ankle = col[f"ankle_{s}"] + (foot_offset or {}).get(s, 0.0)
        if mapped:
            out.update({f"hip_{s}": hip, f"knee_{s}": col[f"knee_{s}"], f"ankle_{s}": ankle})
        else:
            out.update(
                {f"hip_flexion_{s}": hip, f"knee_angle_{s}": -col[f"knee_{s}"], f"ankle_angle_{s}": ankle}
            )
    # out-of-plane columns an IK file also has; the mapping must ignore them
    out["pelvis_tz"] = np.full(q.shape[0], 0.02)
    out["hip_adduction_r"] = np.full(q.shape[0], 0.05)
    return out


# ------------------------------------------------------------------------------------------------------------
# exact round trips


@pytest.mark.parametrize("kind, side", LAYOUTS)
def test_synthetic_round_trip_is_exact(kind, side):
    spec = _spec(kind, side)
    q = _random_q(spec)
    tilt = np.random.default_rng(1).uniform(-0.3, 0.3, q.shape[0])  # lumbar = base_rz − tilt: both non-zero
    offset = HIP_OFFSETS_M["opensim_gait2392"]
    cols = _opensim_columns(spec, q, hip_offset=offset, pelvis_tilt=tilt, lumbar=True)
    assert np.ptp(cols["lumbar_extension"]) > 0.5 and np.ptp(tilt) > 0.5  # both parts of the HAT pitch move
    jc = coordinates_from_ik(cols, spec, hip_offset_m=offset)
    assert jc.names == spec.coordinate_names
    np.testing.assert_allclose(jc.q, q, rtol=0, atol=EXACT)
    assert jc.missing == ()
    assert jc.layout == ("human-prosthesis" if kind == "amputee" else "virtual-socket")
    for c in spec.coordinate_names:
        if c.startswith("socket_"):
            assert np.all(jc.column(c) == 0.0)
    # the offset matters: without it the base would be the pelvis origin, 9.6 cm away
    off = coordinates_from_ik(cols, spec, hip_offset_m=(0.0, 0.0))
    i = spec.coordinate_names.index("base_y")
    assert np.min(np.abs(off.q[:, i] - q[:, i])) > 0.03
    # and the subsystem coordinates follow: socket world pose from the same q as the landmark path
    assert jc.subsystem_names == subsystem_spec(spec).coordinate_names
    assert np.isfinite(jc.subsystem_q).all()


@pytest.mark.parametrize("kind, side", LAYOUTS)
def test_socket_world_pose_matches_pinocchio(kind, side):
    import pinocchio as pin

    from mocap_id.model.build import build

    spec = _spec(kind, side)
    rm = build(spec)
    q = _random_q(spec, n=20, seed=3)
    cols = _opensim_columns(spec, q, hip_offset=(-0.05, -0.08), pelvis_tilt=0.1, lumbar=True)
    jc = coordinates_from_ik(cols, rm, hip_offset_m=(-0.05, -0.08))
    data = rm.model.createData()
    for k in range(q.shape[0]):
        pin.framesForwardKinematics(rm.model, data, q[k])
        M = data.oMf[rm.frame_id["socket"]]
        th = np.arctan2(M.rotation[1, 0], M.rotation[0, 0])
        np.testing.assert_allclose(jc.socket_world[k], [M.translation[0], M.translation[1], th], atol=EXACT)


def test_rajagopal_offset_by_name_and_no_lumbar():
    spec = _spec("amputee", "right")
    q = _random_q(spec, n=50, seed=5)
    i_rz = spec.coordinate_names.index("base_rz")
    # no lumbar column: the pelvis carries the whole HAT pitch
    cols = _opensim_columns(
        spec, q, hip_offset=HIP_OFFSETS_M["opensim_rajagopal"], pelvis_tilt=q[:, i_rz], lumbar=False
    )
    jc = coordinates_from_ik(cols, spec, hip_offset_m="opensim_rajagopal")
    np.testing.assert_allclose(jc.q, q, rtol=0, atol=EXACT)
    assert any("no lumbar column" in n and "HAT moves with the pelvis" in n for n in jc.notes)
    assert any("opensim_rajagopal default" in n for n in jc.notes)
    assert any("pelvis_tz" in n and "hip_adduction_r" in n for n in jc.notes)  # what was not used is said
    with pytest.raises(ValidationError, match="opensim_gait2392"):
        coordinates_from_ik(cols, spec, hip_offset_m="gait2392")


def test_lumbar_columns_are_summed_and_foot_offset_is_subtracted():
    spec = _spec("thigh", "right")
    q = _random_q(spec, n=30, seed=7)
    cols = _opensim_columns(
        spec, q, hip_offset=(-0.07, -0.066), pelvis_tilt=-0.2, lumbar=True, foot_offset={"l": 0.1, "r": -0.05}
    )
    # a two-joint spine: the extension split between two columns sums to the same HAT pitch
    cols["L5_S1_ext"] = 0.3 * cols["lumbar_extension"]
    cols["L4_L5_ext"] = 0.7 * cols.pop("lumbar_extension")
    jc = coordinates_from_ik(
        cols,
        spec,
        hip_offset_m=(-0.07, -0.066),
        lumbar=("L5_S1_ext", "L4_L5_ext"),
        foot_angle_offset={"l": 0.1, "r": -0.05},
    )
    np.testing.assert_allclose(jc.q, q, rtol=0, atol=EXACT)
    assert jc.foot_offset == {"l": 0.1, "r": -0.05}
    # without the offsets the ankles are off by exactly them (a known bias, not noise)
    raw = coordinates_from_ik(cols, spec, hip_offset_m=(-0.07, -0.066), lumbar=("L5_S1_ext", "L4_L5_ext"))
    for s, a in (("l", 0.1), ("r", -0.05)):
        i = spec.coordinate_names.index(f"ankle_{s}")
        np.testing.assert_allclose(raw.q[:, i] - q[:, i], a, atol=EXACT)
    with pytest.raises(ValidationError, match="foot_angle_offset"):
        coordinates_from_ik(cols, spec, foot_angle_offset={"prosthesis_r": 0.1})


# ------------------------------------------------------------------------------------------------------------
# hand-built signs (no OpenSim needed)


def test_signs_on_hand_built_values():
    """pelvis_tilt + and lumbar_extension + lean the HAT back (base_rz +); with the thigh fixed in the world
    (pelvis_tilt + hip_flexion constant) a lumbar extension is hip extension relative to the HAT; the hip
    centre sits below and behind the pelvis origin."""
    spec = _spec("hip", "right")
    one = np.ones(1)
    base = {
        "pelvis_tx": 0 * one,
        "pelvis_ty": 0.9 * one,
        "pelvis_tilt": 0 * one,
        "lumbar_extension": 0 * one,
        "hip_r": 0 * one,
        "knee_r": 0 * one,
        "ankle_r": 0 * one,
    }

    def q(**kw):
        jc = coordinates_from_ik({**base, **{k: v * one for k, v in kw.items()}}, spec, legs=("r",))
        return {c: float(jc.column(c)[0]) for c in jc.names}

    z = q()
    assert z["base_x"] == pytest.approx(-0.0707) and z["base_y"] == pytest.approx(0.9 - 0.0661)
    assert q(pelvis_tilt=0.2)["base_rz"] == pytest.approx(0.2)
    assert q(lumbar_extension=0.2)["base_rz"] == pytest.approx(0.2)
    assert q(lumbar_extension=0.2)["hip_r"] == pytest.approx(-0.2)
    # posterior pelvis tilt (+) swings the hips, below the origin, forward: x grows by ~0.0661·sin
    assert q(pelvis_tilt=0.2)["base_x"] > z["base_x"]


# ------------------------------------------------------------------------------------------------------------
# OpenSim's own forward kinematics


def _custom_joint(name, parent, location, child, coords):
    """A CustomJoint like gait2392's: rotations about z, x, y then translations along parent x, y, z;
    ``coords`` maps a transform-axis index to a coordinate name (identity function), others are fixed."""
    st = opensim.SpatialTransform()
    axes = [(0, 0, 1), (1, 0, 0), (0, 1, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    for i, a in enumerate(axes):
        t = st.updTransformAxis(i)
        t.setAxis(opensim.Vec3(*a))
        if i in coords:
            names = opensim.ArrayStr()
            names.append(coords[i])
            t.setCoordinateNames(names)
            f = opensim.LinearFunction(1.0, 0.0)
        else:
            f = opensim.Constant(0.0)
        f.thisown = False  # the transform axis owns it (a Python-owned function is freed twice: segfault)
        t.setFunction(f)
    zero = opensim.Vec3(0)
    return opensim.CustomJoint(name, parent, opensim.Vec3(*location), zero, child, zero, zero, st)


def _gait2392_like_model():
    """Pelvis on a ground_pelvis CustomJoint (pelvis_tilt about ground z, then pelvis_tx/_ty), torso on a
    lumbar_extension joint, both legs with hip_flexion (at gait2392's hip locations), knee_angle (+ in
    extension about +z, as gait2392's) and ankle_angle, all about +z. Knee and ankle axes are simplified to
    z and fixed points; only the senses and the hip geometry are under test."""
    m = opensim.Model()
    inertia = opensim.Inertia(0.1, 0.1, 0.1)
    zero = opensim.Vec3(0)
    bodies = {
        n: opensim.Body(n, 1.0, zero, inertia)
        for n in ("pelvis", "torso", "femur_r", "tibia_r", "calcn_r", "femur_l", "tibia_l", "calcn_l")
    }
    for b in bodies.values():
        m.addBody(b)
    m.addJoint(
        _custom_joint(
            "ground_pelvis",
            m.getGround(),
            (0, 0, 0),
            bodies["pelvis"],
            {0: "pelvis_tilt", 3: "pelvis_tx", 4: "pelvis_ty"},
        )
    )
    m.addJoint(
        _custom_joint(
            "back", bodies["pelvis"], (-0.1007, 0.0815, 0), bodies["torso"], {0: "lumbar_extension"}
        )
    )
    for s, zs in (("r", 1.0), ("l", -1.0)):
        m.addJoint(
            _custom_joint(
                f"hip_{s}",
                bodies["pelvis"],
                (-0.0707, -0.0661, zs * 0.0835),
                bodies[f"femur_{s}"],
                {0: f"hip_flexion_{s}"},
            )
        )
        m.addJoint(
            _custom_joint(
                f"knee_{s}", bodies[f"femur_{s}"], (0, -0.4, 0), bodies[f"tibia_{s}"], {0: f"knee_angle_{s}"}
            )
        )
        m.addJoint(
            _custom_joint(
                f"ankle_{s}",
                bodies[f"tibia_{s}"],
                (0, -0.43, 0),
                bodies[f"calcn_{s}"],
                {0: f"ankle_angle_{s}"},
            )
        )
    return m, bodies


@needs_opensim
def test_senses_match_opensim_forward_kinematics(tmp_path):
    """OpenSim places the bodies for IK-style coordinate values; the landmarks its FK gives must have the
    world angles our mapped q says: base = the hip centre (both hips, same x-y), HAT pitch = the torso's
    +y axis (atan2(−dx, dy), 0 upright, + back), thigh = base_rz + hip, shank = thigh − knee (flexion +), foot
    (a level heel → toe line) = shank + ankle (dorsiflexion +). Coordinates go through a .mot in degrees and
    read_mot's default gait2392 map, so the map's knee sign is tested too."""
    model, b = _gait2392_like_model()
    state = model.initSystem()
    cs = model.getCoordinateSet()
    rng = np.random.default_rng(11)
    n = 40
    vals = {
        "pelvis_tx": rng.uniform(-1, 3, n),
        "pelvis_ty": rng.uniform(0.8, 1.0, n),
        "pelvis_tilt": rng.uniform(-0.4, 0.4, n),
        "lumbar_extension": rng.uniform(-0.4, 0.4, n),
    }
    for s in ("r", "l"):
        vals[f"hip_flexion_{s}"] = rng.uniform(-0.5, 1.2, n)
        vals[f"knee_angle_{s}"] = rng.uniform(-1.4, 0.0, n)  # gait2392: + in extension
        vals[f"ankle_angle_{s}"] = rng.uniform(-0.6, 0.4, n)
    path = write_mot(tmp_path / "ik.mot", np.arange(n) / 100.0, vals, in_degrees=True)
    trial = read_mot(path)
    spec = _spec("thigh", "right")
    jc = coordinates_from_ik(trial.coordinates, spec)

    def station(body, p):
        v = b[body].findStationLocationInGround(state, opensim.Vec3(*p))
        return np.array([v.get(0), v.get(1), v.get(2)])

    for k in range(n):
        for name, v in vals.items():
            cs.get(name).setValue(state, float(v[k]), False)
        model.assemble(state)
        model.realizePosition(state)
        got = {c: float(jc.column(c)[k]) for c in jc.names}
        hip_r, hip_l = station("femur_r", (0, 0, 0)), station("femur_l", (0, 0, 0))
        np.testing.assert_allclose(hip_r[:2], hip_l[:2], atol=EXACT)  # one sagittal hip point
        np.testing.assert_allclose([got["base_x"], got["base_y"]], hip_r[:2], atol=EXACT)
        d = station("torso", (0, 0.5, 0)) - station("torso", (0, 0, 0))
        assert np.arctan2(-d[0], d[1]) == pytest.approx(got["base_rz"], abs=EXACT)
        for s in ("r", "l"):
            knee, ankle = station(f"femur_{s}", (0, -0.4, 0)), station(f"tibia_{s}", (0, -0.43, 0))
            hip = station(f"femur_{s}", (0, 0, 0))
            phi_thigh = np.arctan2(knee[0] - hip[0], -(knee[1] - hip[1]))
            phi_shank = np.arctan2(ankle[0] - knee[0], -(ankle[1] - knee[1]))
            toe, heel = station(f"calcn_{s}", (0.15, -0.05, 0)), station(f"calcn_{s}", (-0.05, -0.05, 0))
            phi_foot = np.arctan2(toe[1] - heel[1], toe[0] - heel[0])
            assert phi_thigh - got["base_rz"] == pytest.approx(got[f"hip_{s}"], abs=EXACT)
            assert phi_thigh - phi_shank == pytest.approx(got[f"knee_{s}"], abs=EXACT)
            assert phi_foot - phi_shank == pytest.approx(got[f"ankle_{s}"], abs=EXACT)
    # and the sense in one line: OpenSim's positive pelvis_tilt moves the torso's top backward (−x), i.e. it
    # is a rotation about +z (to the subject's right), like base_rz
    for name in vals:
        cs.get(name).setValue(state, 0.0, False)
    cs.get("pelvis_tilt").setValue(state, 0.3, False)
    model.realizePosition(state)
    assert (station("torso", (0, 0.5, 0)) - station("torso", (0, 0, 0)))[0] < 0


# ------------------------------------------------------------------------------------------------------------
# a real file round trip


def test_mot_file_round_trip_in_degrees_with_the_gait2392_map(tmp_path):
    spec = _spec("amputee", "right")
    q = _random_q(spec, n=120, seed=13)
    t = np.arange(q.shape[0]) / 100.0
    tilt = 0.15 * np.sin(2 * np.pi * t)
    cols = _opensim_columns(
        spec, q, hip_offset=HIP_OFFSETS_M["opensim_gait2392"], pelvis_tilt=tilt, lumbar=True, mapped=False
    )
    path = write_mot(tmp_path / "walk_ik.mot", t, cols, in_degrees=True)
    assert "inDegrees=yes" in path.read_text()
    trial = read_mot(path)  # default map: gait2392 (knee_angle flipped)
    jc = coordinates_from_ik(trial.coordinates, spec, source=str(path))
    # degrees written with repr() and read back: one multiplication by pi/180 each way, ~1e-16 relative
    np.testing.assert_allclose(jc.q, q, rtol=0, atol=EXACT)
    assert jc.layout == "human-prosthesis"


# ------------------------------------------------------------------------------------------------------------
# single leg, missing and bad columns


def test_single_leg_lists_what_is_missing():
    spec = _spec("hip", "right")
    q = _random_q(spec, n=40)
    cols = _opensim_columns(spec, q, hip_offset=(-0.0707, -0.0661), pelvis_tilt=0.0, lumbar=True)
    cols = {k: v for k, v in cols.items() if not k.endswith("_l")}
    with pytest.raises(MissingFieldError) as e:
        coordinates_from_ik(cols, spec)
    msg = str(e.value)
    assert "hip_l, knee_l, ankle_l (needed by hip_l, knee_l, ankle_l)" in msg and "legs=('r',)" in msg
    assert "available: pelvis_tx, pelvis_ty, pelvis_tilt, lumbar_extension, hip_r" in msg
    jc = coordinates_from_ik(cols, spec, legs=("r",))
    assert jc.layout == "single-leg" and jc.missing == ("hip_l", "knee_l", "ankle_l")
    for i, c in enumerate(jc.names):
        if c in jc.missing:
            assert np.isnan(jc.q[:, i]).all()
        else:
            np.testing.assert_allclose(jc.q[:, i], q[:, i], atol=EXACT)
    assert np.isfinite(jc.subsystem_q).all()  # the socket side is complete: so is the subsystem
    assert any("NaN, not estimated" in n for n in jc.notes)
    # the other leg: the socket (right hip) side is missing, so the subsystem is NaN — not invented
    left = {
        k: v
        for k, v in _opensim_columns(
            spec, q, hip_offset=(-0.0707, -0.0661), pelvis_tilt=0.0, lumbar=True
        ).items()
        if not k.endswith("_r")
    }
    jl = coordinates_from_ik(left, spec, legs=("l",))
    assert np.isnan(jl.subsystem_q[:, 3:]).all() and np.isfinite(jl.socket_world).all()


def test_missing_pelvis_columns_are_named_with_the_available_ones():
    spec = _spec("amputee", "right")
    cols = _opensim_columns(spec, _random_q(spec, n=5), hip_offset=(0, 0), pelvis_tilt=0.0, lumbar=True)
    del cols["pelvis_ty"], cols["pelvis_tilt"]
    with pytest.raises(MissingFieldError) as e:
        coordinates_from_ik(cols, spec, source="walk01_ik.mot")
    msg = str(e.value)
    assert "walk01_ik.mot" in msg and "pelvis_ty, pelvis_tilt (needed by base_x, base_y, base_rz)" in msg
    assert "available: pelvis_tx, lumbar_extension" in msg
    assert isinstance(e.value, KeyError)  # generic handlers keep working


def test_unmapped_opensim_names_get_a_hint_about_the_coordinate_map():
    spec = _spec("thigh", "left")
    cols = _opensim_columns(
        spec, _random_q(spec, n=5), hip_offset=(0, 0), pelvis_tilt=0.0, lumbar=True, mapped=False
    )
    with pytest.raises(MissingFieldError, match="read_mot and a coordinate map"):
        coordinates_from_ik(cols, spec)


def test_bad_values_are_refused():
    spec = _spec("thigh", "right")
    q = _random_q(spec, n=10)
    cols = _opensim_columns(spec, q, hip_offset=(0, 0), pelvis_tilt=0.0, lumbar=True)
    nan = dict(cols, knee_r=np.where(np.arange(10) == 4, np.nan, cols["knee_r"]))
    with pytest.raises(DataQualityError, match=r"knee_r .* 1 frame\(s\) \(first 4, last 4\)"):
        coordinates_from_ik(nan, spec)
    with pytest.raises(ValidationError, match="different numbers of frames"):
        coordinates_from_ik(dict(cols, hip_l=cols["hip_l"][:5]), spec)
    with pytest.raises(ValidationError, match=r"\(n,\) array"):
        coordinates_from_ik(dict(cols, ankle_r=cols["ankle_r"][:, None]), spec)
    with pytest.raises(ValidationError, match="hip_offset_m"):
        coordinates_from_ik(cols, spec, hip_offset_m=(0.1,))
    with pytest.raises(ValidationError, match="legs"):
        coordinates_from_ik(cols, spec, legs=("x",))


def test_a_subject_facing_away_from_x_is_warned_about():
    spec = _spec("thigh", "right")
    q = _random_q(spec, n=10)
    cols = _opensim_columns(spec, q, hip_offset=(0, 0), pelvis_tilt=0.0, lumbar=True)
    # walking along −x: IK gives pelvis_rotation around ±180°, which a plain median would call 0
    facing_back = np.where(np.arange(10) % 2 == 0, np.radians(179.0), np.radians(-179.0))
    with pytest.warns(UserWarning, match="does not face OpenSim's"):
        coordinates_from_ik(dict(cols, pelvis_rotation=facing_back), spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ordinary pelvis rotation during gait (±10°): no warning
        coordinates_from_ik(dict(cols, pelvis_rotation=np.radians(10.0) * np.sin(np.arange(10.0))), spec)
    with pytest.raises(ValidationError, match=r"read_mot\(...\).coordinates"):
        coordinates_from_ik(list(cols.items()), spec)
