"""Model construction: names and order (docs/NOTATION.md §Conventions), mass bookkeeping
(docs/FORMATS.md §Defaults), frame conventions, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from variants import VARIANTS, models

from mocap_id import MocapIdError
from mocap_id.errors import MissingFieldError, MissingFileError, ValidationError
from mocap_id.io.definitions import load_models, load_prosthesis, load_prosthesis_urdf, load_subject
from mocap_id.model.build import build_models
from mocap_id.model.rigid import PlanarInertia
from mocap_id.model.spec import full_system_spec, human_segments, split_segment
from mocap_id.model.subject import Subject, VirtualSocket
from mocap_id.model.urdf import prosthesis_to_urdf, spec_to_urdf

RIGHT = ("base_x", "base_y", "base_rz", "hip_l", "knee_l", "ankle_l", "hip_r", "socket_x", "socket_y",
         "socket_rz", "knee_r", "ankle_r")


def test_default_model_has_the_papers_twelve_coordinates_in_order():
    m = load_models()
    assert m.full.names == RIGHT
    assert m.full.spec.group_names("f") == ("socket_x", "socket_y", "socket_rz")
    assert m.full.spec.group_names("s") == ("knee_r", "ankle_r")
    assert m.sub.names == ("socket_world_x", "socket_world_y", "socket_world_rz", "knee_r", "ankle_r")
    assert m.full.model.nq == m.full.model.nv == 12
    # actuated: every revolute joint except the socket
    assert [m.full.names[i] for i in m.full.actuated] == ["hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r"]


def test_left_amputee_mirrors_the_names():
    m = models("left-ampro3")
    assert m.full.names == ("base_x", "base_y", "base_rz", "hip_r", "knee_r", "ankle_r", "hip_l", "socket_x",
                            "socket_y", "socket_rz", "knee_l", "ankle_l")


@pytest.mark.parametrize("variant", VARIANTS)
def test_assembled_mass_equals_subject_mass(variant):
    m = models(variant)
    subj = m.full.spec.metadata["subject"]
    # Pinocchio's own total mass of the assembled tree, not our bookkeeping: rounding only.
    assert pin.computeTotalMass(m.full.model) == pytest.approx(subj["mass_kg"], rel=1e-12)


def test_amputee_mass_bookkeeping_follows_spec8():
    subj, pros = Subject(), load_prosthesis("ampro3")
    hs = human_segments(subj, pros)
    assert hs.mass_human_kg == pytest.approx(65.8 - pros.mass, rel=1e-12)
    assert hs.mass_intact_kg == pytest.approx(hs.mass_human_kg / (1 - hs.fraction_lost), rel=1e-12)
    # the intact thigh is the table fraction of the intact-body estimate; the residual is half of it
    spec = full_system_spec(subj, pros, hs)
    assert spec.joint("hip_r").body.mass == pytest.approx(0.5 * hs.thigh.mass, rel=1e-12)
    assert spec.joint("hip_l").body.mass == pytest.approx(hs.thigh.mass, rel=1e-12)


def test_zero_configuration_geometry_and_signs():
    """docs/NOTATION.md §Conventions: at zero the limbs hang straight and the soles are level; hip flexion
    moves the knee forward, knee flexion moves the ankle back, ankle dorsiflexion raises the toe."""
    m = load_models()
    rm = m.full
    d = rm.data()

    def frame(q, name):
        pin.framesForwardKinematics(rm.model, d, q)
        return d.oMf[rm.frame_id[name]]

    q0 = np.zeros(12)
    L = rm.spec.metadata["lengths_m"]
    heel = frame(q0, "foot_l_heel").translation.copy()  # pin.Data is scratch: copy what you keep
    toe = frame(q0, "foot_l_toe").translation.copy()
    assert heel[1] == pytest.approx(toe[1], abs=1e-15)  # sole level
    assert heel[1] == pytest.approx(-(L["thigh"] + L["shank"] + L["ankle_height"]), abs=1e-12)
    knee0 = d.oMi[rm.joint_id["knee_l"]].translation.copy()
    q = q0.copy(); q[rm.index["hip_l"]] = 0.3
    assert frame(q, "foot_l_sole").translation[0] > 0 and d.oMi[rm.joint_id["knee_l"]].translation[0] > knee0[0]
    q = q0.copy(); q[rm.index["knee_l"]] = 0.3
    frame(q, "foot_l_sole")
    assert d.oMi[rm.joint_id["ankle_l"]].translation[0] < 0  # ankle swings back: knee flexion +
    q = q0.copy(); q[rm.index["ankle_l"]] = 0.3
    assert frame(q, "foot_l_toe").translation[1] > toe[1]  # toe up: dorsiflexion +
    q = q0.copy(); q[rm.index["knee_r"]] = 0.3
    pin.framesForwardKinematics(rm.model, d, q)
    assert d.oMi[rm.joint_id["ankle_r"]].translation[0] < 0  # prosthesis knee also flexion +


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9])
def test_split_segment_composite_equals_the_original(fraction):
    body = PlanarInertia(7.0, (0.0, -0.43 * 0.42), 7.0 * (0.323 * 0.42) ** 2)
    prox, dist = split_segment(body, 0.42, fraction)
    rejoined = PlanarInertia.combine([prox, dist.moved((0.0, -fraction * 0.42))])
    assert rejoined.mass == pytest.approx(body.mass, rel=1e-14)
    assert rejoined.com == pytest.approx(body.com, abs=1e-15)
    assert rejoined.izz == pytest.approx(body.izz, rel=1e-12)


def test_virtual_socket_does_not_change_the_able_bodied_dynamics():
    """A virtual socket held at zero splits a segment without changing anything: the joint torques of the
    thigh- and shank-socket models equal those of the hip-socket (unsplit) model on the same motion."""
    ref, th, sh = models("able-hip"), models("able-thigh"), models("able-shank")
    joints = ("base_x", "base_y", "base_rz", "hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r")
    rng = np.random.default_rng(3)
    for _ in range(20):
        vals = {k: rng.normal(size=3) for k in joints}
        taus = []
        for m in (ref, th, sh):
            q, v, a = (np.zeros(12) for _ in range(3))
            for k in joints:
                i = m.full.index[k]
                q[i], v[i], a[i] = vals[k]
            t = pin.rnea(m.full.model, m.full.data(), q, v, a)
            taus.append(np.array([t[m.full.index[k]] for k in joints]))
        # same dynamics, different tree: rounding only
        np.testing.assert_allclose(taus[1], taus[0], atol=1e-10)
        np.testing.assert_allclose(taus[2], taus[0], atol=1e-10)


def test_full_model_urdf_export_reads_back_to_the_same_dynamics(tmp_path):
    m = load_models()
    path = tmp_path / "full.urdf"
    path.write_text(spec_to_urdf(m.full.spec))
    back = pin.buildModelFromUrdf(str(path))
    back.gravity = m.full.model.gravity  # URDF carries no gravity
    assert tuple(back.names)[1:] == m.full.names
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, v, a = rng.normal(size=(3, 12))
        np.testing.assert_allclose(pin.rnea(back, back.createData(), q, v, a),
                                   pin.rnea(m.full.model, m.full.data(), q, v, a), atol=1e-10)


def test_prosthesis_urdf_round_trip(tmp_path):
    p = load_prosthesis("osl-v2")
    path = tmp_path / "osl.urdf"
    path.write_text(prosthesis_to_urdf(p))
    back = load_prosthesis_urdf(path)
    for a, b in ((back.socket, p.socket), (back.shank, p.shank), (back.foot, p.foot)):
        assert a.mass == pytest.approx(b.mass, rel=1e-12) and a.izz == pytest.approx(b.izz, rel=1e-12)
        assert a.com == pytest.approx(b.com, abs=1e-12)
    assert back.knee == pytest.approx(p.knee) and back.ankle == pytest.approx(p.ankle)
    assert back.heel == pytest.approx(p.heel) and back.toe == pytest.approx(p.toe)


def test_prosthesis_urdf_with_an_out_of_plane_axis_is_refused(tmp_path):
    text = prosthesis_to_urdf(load_prosthesis("osl-v2")).replace('<axis xyz="0 0 -1"/>', '<axis xyz="1 0 0"/>')
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ValidationError, match="knee.*revolute about ±z"):
        load_prosthesis_urdf(path)


def test_shipped_prostheses_load_with_sources_and_marked_estimates():
    a = load_prosthesis("ampro3")
    assert a.shank.mass == 4.42 and a.foot.mass == 1.02  # verified numbers of Zhao et al. 2016
    assert a.field_status("shank.mass") == "verified" and a.field_status("shank.com") == "estimate"
    assert a.limits.knee_torque_Nm == 120 and a.limits.knee_range_rad == pytest.approx((0, math.radians(74)))
    o = load_prosthesis("osl-v2")
    assert o.mass == pytest.approx(5.3775, abs=1e-9)  # the public spec says 5.4 kg
    assert o.toe[0] - o.heel[0] == pytest.approx(0.23)


# ---------------------------------------------------------------------------------------------- bad input

def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD_SUBJECT = 'height_m = 1.7\nmass_kg = 70\nsex = "male"\nside = "left"\n'


@pytest.mark.parametrize("text, exc, pattern", [
    ('height_m = 1.7\nmass_kg = 0\nsex = "male"\nside = "left"\n', ValidationError, "mass_kg.*> 0"),
    ('height_m = -1.7\nmass_kg = 70\nsex = "male"\nside = "left"\n', ValidationError, "height_m.*> 0"),
    ('height_m = 170\nmass_kg = 70\nsex = "male"\nside = "left"\n', ValidationError, "height_m.*cm"),
    ('height_m = 1.7\nmass_kg = 70\nsex = "robot"\nside = "left"\n', ValidationError, "'sex' must be one of"),
    ('height_m = 1.7\nmass_kg = 70\nsex = "male"\n', MissingFieldError, "'side' is missing.*none for an able"),
    ('height_m = 1.7\nmass_kg = 70\nsex = "male"\nside = "middle"\n', ValidationError, "side"),
    ('mass_kg = 70\nsex = "male"\n', MissingFieldError, "height_m.*missing"),
    ('height_m = 1.7\nmass_kg = "heavy"\nsex = "male"\n', ValidationError, "mass_kg.*must be a number"),
    ('height_m = 1.7\nmass_kg = 70\nsex = "male"\nweight = 3\n', ValidationError, "unknown field.*weight"),
    ('height_m = 1.7\nmass_kg = 70\nsex = "male"\nside = "left"\nresidual_fraction = 1.2\n', ValidationError,
     "residual_fraction"),
    ('height_m = 1.7\nmass_kg = 70\n[[[', Exception, "not valid TOML"),
])
def test_bad_subject_files_name_the_file_and_field(tmp_path, text, exc, pattern):
    p = _write(tmp_path, "subj.toml", text)
    with pytest.raises(MocapIdError, match=pattern) as info:
        load_subject(p)
    assert isinstance(info.value, exc)
    assert "subj.toml" in str(info.value)


def test_good_subject_file_loads(tmp_path):
    s = load_subject(_write(tmp_path, "s.toml", GOOD_SUBJECT + "[segment_lengths]\nthigh = 0.41\n"))
    assert s.side == "left" and s.segment_lengths["thigh"] == 0.41
    m = load_models(s)
    assert m.full.spec.metadata["lengths_m"]["thigh"] == 0.41


def test_missing_subject_file():
    with pytest.raises(MissingFileError, match="does not exist"):
        load_subject("/nonexistent/subject.toml")


PROS = (load_prosthesis.__module__ and """
name = "test"
[socket]
mass = 1.0
com = [0.0, -0.05]
izz = 0.004
knee = [0.0, -0.2]
[shank]
mass = 3.0
com = [0.0, -0.15]
izz = 0.04
ankle = [0.0, -0.4]
[foot]
mass = 1.0
com = [0.05, -0.05]
izz = 0.004
heel = [-0.05, -0.08]
toe = [0.15, -0.08]
""")


@pytest.mark.parametrize("edit, exc, pattern", [
    (lambda t: t.replace("mass = 3.0\n", ""), MissingFieldError, r"\[shank\].*'mass' is missing"),
    (lambda t: t.replace("izz = 0.04", "izz = -0.04"), ValidationError, r"\[shank\].*izz.*> 0"),
    (lambda t: t.replace("izz = 0.04", "izz = 4e-9"), ValidationError, "non-physical"),
    (lambda t: t.replace("mass = 3.0", "mass = 0"), ValidationError, r"\[shank\].*mass.*> 0"),
    (lambda t: t.replace("ankle = [0.0, -0.4]", "ankle = [0.0]"), ValidationError, "two finite numbers"),
    (lambda t: t.replace("toe = [0.15, -0.08]", "toe = [0.15, -0.07]"), ValidationError, "same height"),
    (lambda t: t.replace("[foot]", "[feet]"), ValidationError, r"unknown field.*feet"),
    (lambda t: t.replace("[foot]", "[limits]\n[foot]").split("[foot]")[0], MissingFieldError,
     r"\[foot\] is missing"),
])
def test_bad_prosthesis_files_name_the_file_and_field(tmp_path, edit, exc, pattern):
    p = _write(tmp_path, "pros.toml", edit(PROS))
    with pytest.raises(exc, match=pattern) as info:
        load_prosthesis(p)
    assert "pros.toml" in str(info.value)


def test_good_prosthesis_file_and_unknown_name(tmp_path):
    assert load_prosthesis(_write(tmp_path, "p.toml", PROS)).mass == pytest.approx(5.0)
    with pytest.raises(MissingFileError, match="neither a shipped name"):
        load_prosthesis("ampro4")


def test_virtual_socket_requires_an_able_bodied_subject():
    with pytest.raises(ValidationError, match="virtual socket is for able-bodied"):
        Subject(side="right", virtual_socket=VirtualSocket())


def test_subject_tables_choose_the_segment_set(tmp_path):
    s = load_subject(_write(tmp_path, "w.toml", GOOD_SUBJECT + '[tables]\npreset = "winter2009"\n'))
    m = load_models(s)
    # Winter's thigh is 0.100 of body mass (Plagenhoef male: 0.105)
    hs = m.full.spec.metadata["segment_table"]
    assert "winter2009" in str(hs)
    with pytest.raises(ValidationError, match=r"\[tables\]: unknown field.*mass_tabel"):
        load_subject(_write(tmp_path, "x.toml", GOOD_SUBJECT + '[tables]\nmass_tabel = "winter2009"\n'))


def test_user_table_path_is_relative_to_the_subject_file(tmp_path):
    from importlib import resources

    src = (resources.files("mocap_id.anthropometry") / "data" / "winter2009.csv").read_text(encoding="utf-8")
    (tmp_path / "mine.csv").write_text(src)
    s = load_subject(_write(tmp_path, "u.toml", GOOD_SUBJECT + '[tables]\nuser_table = "mine.csv"\n'))
    assert Path(s.tables["user_table"]) == tmp_path / "mine.csv"
    assert load_models(s).full.spec.total_mass == pytest.approx(70.0, rel=1e-12)


def test_building_an_amputee_model_without_a_prosthesis_says_how_to_get_one():
    with pytest.raises(ValidationError, match="needs a prosthesis.*load_prosthesis"):
        build_models(Subject())
