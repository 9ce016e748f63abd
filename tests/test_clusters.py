"""Cluster landmarks (issue 16 item 3): the rigid fit, the functional centre, calibration on a static trial and the
rebuild in every frame, the map schema, automatic map choice, role-based axis detection and the planar global IK —
each against a construction whose answer is known exactly."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.io.maps import choose_marker_map, marker_map_from_mapping
from mocap_id.kinematics.calibration import calibrate
from mocap_id.kinematics.clusters import rigid_fit, score_centre
from mocap_id.kinematics.frame import detect_sagittal_frame
from mocap_id.kinematics.markers import landmarks

RNG = np.random.default_rng(16)
#: Exact constructions in double precision: 1e-9 m leaves room for the SVD's rounding on 0.1 m shapes.
EXACT_M = 1e-9


def _cluster(m: int = 4) -> np.ndarray:
    return RNG.normal(size=(m, 3)) * 0.08


def _move(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.einsum("nij,mj->nmi", R, points) + t[:, None, :]


def test_rigid_fit_recovers_a_known_pose_and_never_reflects():
    a = _cluster()
    R = Rotation.random(20, random_state=3).as_matrix()
    t = RNG.normal(size=(20, 3))
    b = _move(a, R, t)
    b[5, 2] = np.nan  # a frame missing one marker uses the other three
    Rf, tf, rms = rigid_fit(a, b)
    assert np.abs(Rf - R).max() < EXACT_M and np.abs(tf - t).max() < EXACT_M and np.nanmax(rms) < EXACT_M
    # the mirror image of a cluster is best matched by a reflection; the fit must still return a rotation
    Rm, _, rms_m = rigid_fit(a, (a * [1, 1, -1])[None])
    assert np.linalg.det(Rm[0]) == pytest.approx(1.0) and rms_m[0] > 1e-3


def test_rigid_fit_weights_pull_the_fit_to_the_trusted_marker():
    a = _cluster()
    b = a.copy()
    b[0] += [0.01, 0, 0]  # one marker slid 1 cm (skin motion)
    err = []
    for w in (None, np.array([1.0, 1.0, 1.0, 100.0])):
        R, t, _ = rigid_fit(a, b[None], w)
        err.append(np.linalg.norm(R[0] @ a[3] + t[0] - b[3]))
    assert err[1] < 0.1 * err[0]  # the heavily weighted marker is matched ten times closer


def test_score_recovers_a_ball_joint_centre():
    # a "pelvis" moving about, a "thigh" rotating about a centre fixed in both (three axes of rotation)
    n = 60
    pelvis, thigh = _cluster(), _cluster() + [0, -0.3, 0]
    centre_p = np.array([0.05, -0.1, 0.08])
    Rp = Rotation.from_rotvec(RNG.normal(size=(n, 3)) * 0.1).as_matrix()
    tp = RNG.normal(size=(n, 3))
    Rrel = Rotation.from_rotvec(RNG.normal(size=(n, 3)) * 0.5).as_matrix()
    Rc = np.einsum("nij,njk->nik", Rp, Rrel)
    centre_world = np.einsum("nij,j->ni", Rp, centre_p) + tp
    tc = centre_world - np.einsum("nij,j->ni", Rc, centre_p)  # the thigh's reference shares the centre
    c_p, c_c, rms = score_centre(pelvis, _move(pelvis, Rp, tp), thigh, _move(thigh, Rc, tc))
    assert np.abs(c_p - centre_p).max() < 1e-8 and np.abs(c_c - centre_p).max() < 1e-8 and rms < 1e-8


def test_score_refuses_a_joint_that_does_not_move():
    a, b = _cluster(), _cluster()
    still = np.repeat(a[None], 30, axis=0)
    with pytest.raises(DataQualityError, match="does not rotate"):
        score_centre(a, still, b, np.repeat(b[None], 30, axis=0))


_MAP = {
    "name": "t",
    "clusters": {"thigh_r": ["T1", "T2", "T3"], "pelvis": ["P1", "P2", "P3"]},
    "kinematics": {"method": "global_ik", "weights": {"T1": 2.0}},
    "landmarks": {
        "knee_r": {"cluster": "thigh_r", "static": ["KL", "KM"]},
        "hip_r": {"cluster": "pelvis", "method": "score", "child": "thigh_r"},
        "heel_r": {"cluster": "thigh_r", "static": "KL", "to_floor": True},
    },
}


def test_a_cluster_point_is_located_on_the_static_trial_and_rebuilt_in_every_frame():
    mm = marker_map_from_mapping(_MAP)
    shape = {"T1": [0.05, 0.45, 0.02], "T2": [-0.03, 0.55, 0.04], "T3": [0.0, 0.65, -0.05]}
    knee = np.array([0.0, 0.5, 0.0])
    static = {k: np.tile(v, (10, 1)) for k, v in shape.items()}
    static["KL"] = np.tile(knee + [0, 0, 0.05], (10, 1))  # epicondyles either side of the centre
    static["KM"] = np.tile(knee - [0, 0, 0.05], (10, 1))
    cal = calibrate(static, mm, names=["knee_r", "heel_r"])
    assert np.allclose(cal["knee_r"].point, knee) and cal["heel_r"].point[1] == 0.0
    assert cal["knee_r"].weights == (2.0, 1.0, 1.0)  # the map's weights go into the rigid fit
    n = 15
    R = Rotation.random(n, random_state=5).as_matrix()
    t = RNG.normal(size=(n, 3))
    moving = {k: np.einsum("nij,j->ni", R, np.array(v)) + t for k, v in shape.items()}
    got = landmarks(moving, mm, names=["knee_r"], calibration=cal)["knee_r"]
    assert np.abs(got - (np.einsum("nij,j->ni", R, knee) + t)).max() < EXACT_M
    with pytest.raises(MissingFieldError, match="needs a static trial"):
        landmarks(moving, mm, names=["knee_r"])
    with pytest.raises(MissingFieldError, match="static trial"):
        calibrate(None, mm, names=["knee_r"])


@pytest.mark.parametrize("change, message", [
    ({"landmarks": {"knee_r": {"cluster": "shin", "static": "K"}}}, "must name a cluster of \\[clusters\\]"),
    ({"clusters": {"thigh_r": ["T1", "T2"]}, "landmarks": {"knee_r": {"cluster": "thigh_r", "static": "K"}}},
     "3 or more distinct markers"),
    ({"landmarks": {"knee_r": {"cluster": "thigh_r"}}}, "needs 'static'"),
    ({"clusters": {**_MAP["clusters"], "arm": ["A", "B", "C"]}}, "unknown segment"),
    ({"roles": {"hand": ["A"]}}, "unknown role"),
    ({"kinematics": {"method": "magic"}}, "kinematics must be one of"),
    ({"kinematics": {"weights": {"T1": -1}}}, "must be a number >= 0"),
])
def test_bad_cluster_maps_are_refused_with_the_field(change, message):
    d = {**_MAP, **change}
    with pytest.raises(ValidationError, match=message):
        marker_map_from_mapping(d)


_NEEDED = ["shoulder"] + [f"{a}_{s}" for s in "lr" for a in ("hip", "knee", "ankle", "heel", "toe")]


def test_the_shipped_map_is_chosen_from_the_labels():
    walk = ["R.ASIS", "L.ASIS", "R.PSIS", "L.PSIS", "S2", "R.TH1", "R.TH2", "R.TH3", "R.Knee", "L.TH1", "L.TH2",
            "L.TH3", "L.TH4", "L.Knee", "R.SH1", "R.SH2", "R.SH3", "R.SH4", "R.Ankle", "L.SH1", "L.SH2", "L.SH3",
            "L.Ankle", "R.Heel", "R.MT5", "R.Toe", "L.Heel", "L.MT5", "L.Toe", "R.Shoulder", "L.Shoulder", "R.Clavicle",
            "L.Clavicle"]
    m, why = choose_marker_map(walk, _NEEDED)
    assert m.name == "opensim_walk" and why["why"].startswith(f"all {len(walk)} required labels present")
    assert "static trial" in why["why"]
    # the global IK fits every cluster: a trial without the thigh clusters does not match the map
    m, why = choose_marker_map([x for x in walk if ".TH" not in x], _NEEDED)
    assert m.name != "opensim_walk" and why["tried"]["opensim_walk"].startswith("lacks 7 label(s)")
    pig = ["RASI", "LASI", "RPSI", "LPSI", "RKNE", "LKNE", "RANK", "LANK", "RHEE", "LHEE", "RTOE", "LTOE", "C7"]
    m, why = choose_marker_map(["Subj:" + x for x in pig], _NEEDED)  # a Vicon subject prefix is no obstacle
    assert m.name == "plugin_gait" and why["why"].startswith("all 13 required labels present")
    m, why = choose_marker_map(["A", "B"], _NEEDED)
    assert m.name == "plugin_gait" and "no shipped map matches" in why["why"] and "lacks" in why["tried"]["opensim_run"]
    assert "does not define" in why["tried"]["leg2d"]  # one leg only: not a candidate for two


def _standing(labels: dict[str, tuple[float, float, float]], n: int = 20) -> dict[str, np.ndarray]:
    """A static trial in a Z-up lab, the subject facing -y: world (forward, up, right) -> lab (x, y, z)."""
    out = {}
    for k, (fwd, up, right) in labels.items():
        p = np.array([right, -fwd, up])  # world z (right) = x (forward) x y (up): lab -y x +z = +x
        out[k] = np.tile(p, (n, 1)) + RNG.normal(size=(n, 3)) * 1e-4
    return out


def test_axes_are_detected_from_the_maps_roles_not_label_spellings():
    # labels no default list knows; the map says which are pelvis front/back, heels and toes
    labels = {"Q1": (0.1, 0.95, 0.12), "Q2": (0.1, 0.95, -0.12), "Q3": (-0.08, 1.0, 0.0),
              "Z1": (-0.05, 0.05, 0.1), "Z2": (0.18, 0.03, 0.1), "Z3": (-0.05, 0.05, -0.1), "Z4": (0.18, 0.03, -0.1),
              "U1": (0.0, 1.45, 0.15), "U2": (0.0, 1.45, -0.15)}
    markers = _standing(labels)
    with pytest.raises(DataQualityError):
        detect_sagittal_frame(markers, vertical="z")
    roles = {"pelvis": ["Q1", "Q2", "Q3"], "pelvis_anterior": ["Q1", "Q2"], "pelvis_posterior": ["Q3"],
             "feet": ["Z1", "Z2", "Z3", "Z4"], "heel": ["Z1", "Z3"], "toe": ["Z2", "Z4"], "upper": ["U1", "U2"]}
    f = detect_sagittal_frame(markers, roles=roles)
    assert f.vertical_axis == "+z" and f.forward_axis == "-y"
    assert f.evidence["roles_from_marker_map"]


def test_planar_global_ik_recovers_known_coordinates(models):
    from mocap_id.kinematics import planar_ik

    model = models.full
    tree, idx = model.tree, model.index
    free = [idx[c] for c in ("base_x", "base_y", "base_rz")] + [
        idx[f"{j}_{s}"] for s in "lr" for j in ("hip", "knee", "ankle") if f"{j}_{s}" in idx]
    n = 12
    q = np.zeros((n, len(model.names)))
    q[:, free] = RNG.normal(size=(n, len(free))) * 0.3
    q[:, idx["base_y"]] += 0.9
    # three markers on each body, at known places in its frame
    bodies = {f"M{k}_{j}": idx[j] for j in ("base_rz", *[model.names[i] for i in free[3:]]) for k in range(3)}
    placed = {m: (j, RNG.normal(size=2) * 0.1) for m, j in bodies.items()}
    z = np.zeros_like(q)
    from mocap_id.dynamics.planar import forward_kinematics

    kin = forward_kinematics(tree, q, z, z)
    data = {m: kin.point(j, local) for m, (j, local) in placed.items()}
    q0 = q.copy()
    q0[:, free] += RNG.normal(size=(n, len(free))) * 0.05  # a start a few degrees off, as segment angles are
    res = planar_ik.solve(tree, q0, data, placed, {}, free)
    assert np.abs(res.q[:, free] - q[:, free]).max() < 1e-8 and res.rms_m.max() < 1e-9
    # place_markers finds the same places back from the true pose
    again = planar_ik.place_markers(tree, q, data, bodies)
    assert max(np.abs(again[m][1] - placed[m][1]).max() for m in placed) < EXACT_M


def test_length_source_names_each_source():
    from mocap_id.app.marker_route import length_source

    s = length_source({"thigh": 0.4, "foot": 0.26}, "static trial S.trc", {"thigh": 0.41, "shank": 0.42})
    assert s == ("subject file (thigh, shank); static trial S.trc (foot); height fractions (hat, ankle_height, "
                 "heel)")


def test_the_hip_knee_ankle_toe_map_puts_the_heel_behind_the_ankle():
    from mocap_id.io.maps import load_marker_map
    from mocap_id.kinematics.frame import SagittalFrame

    mm = load_marker_map("leg2d_hkat")
    n = 5
    pts = {"HIP": [0.0, 0.9, 0.0], "KNEE": [0.05, 0.5, 0.0], "ANKLE": [0.0, 0.08, 0.0], "TOE": [0.2, 0.02, 0.0]}
    mk = {k: np.tile(v, (n, 1)) for k, v in pts.items()}
    lm = landmarks(mk, mm, frame=SagittalFrame.world())
    d = np.array(pts["ANKLE"]) - np.array(pts["TOE"])
    assert np.allclose(lm["heel_r"][0], np.array(pts["ANKLE"]) + 0.05 * d / np.linalg.norm(d))
    assert np.allclose(lm["shoulder"][0], [0.0, 1.4, 0.0])
    m, why = choose_marker_map(list(pts), ["shoulder", "hip_r", "knee_r", "ankle_r", "heel_r", "toe_r"])
    assert m.name == "leg2d_hkat" and why["why"].startswith("all 4 required labels present")


def test_a_given_map_keeps_its_own_message_and_an_amputee_is_told_about_side_none():
    from mocap_id.app.pipeline import analyze_trial
    from mocap_id.io.settings import AnalysisSettings
    from mocap_id.io.trial import Trial

    tr = Trial(source="other.c3d", time=np.arange(20) / 100.0,
               markers={"r asis": np.ones((20, 3)), "l asis": np.ones((20, 3))})
    with pytest.raises(MissingFieldError) as info:  # the default subject is the paper's amputee
        analyze_trial(tr, None, settings=AnalysisSettings(marker_map="plugin_gait_prosthesis"))
    msg = str(info.value)
    assert msg.startswith("marker map 'plugin_gait_prosthesis'") and "side = \"none\"" in msg
    with pytest.raises(MissingFieldError, match="no shipped marker map matches"):
        analyze_trial(tr, None)
