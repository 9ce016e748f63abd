"""Numbers users read, pinned by an independent value (physics, a second engine, a published table), in fast tests
that need no data from outside the repository.

Each test names the bug it is there to catch: a plate's free moment taken from the wrong axis, the socket wrench
rotated the wrong way into socket axes, a segment's centre of mass measured from the wrong end, and (in
``tests/test_simulate.py``) the flat-ground anchor dropped from the impact map.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from mocap_id.app.pipeline import analyze_trial
from mocap_id.io.definitions import load_models
from mocap_id.io.settings import AnalysisSettings
from mocap_id.synthetic.trials import synthetic_trial


@pytest.fixture(scope="module")
def walk():
    """A model-consistent synthetic trial of the default amputee (Z-up lab walking along +X; two plates whose
    free moment is zero) and its analysis."""
    st = synthetic_trial(load_models())
    settings = AnalysisSettings(marker_map=st.marker_map)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyze_trial(st.trial, None, None, settings)
    return st, settings, res


def test_a_plates_free_moment_about_the_vertical_changes_no_sagittal_torque(walk):
    """A force plate's free moment acts about the plate normal, i.e. the lab's vertical (the C3D plate's Tz):
    it has no component about the medio-lateral axis, so no sagittal joint torque may change when it is added.
    Taking the sagittal moment from the vertical component instead added 2.9-5.4 N·m to every leg torque of
    Gait.c3d. Bound: the two analyses differ only by rounding (1e-9 N·m, docs/FORMATS.md §Tolerances row 1)."""
    st, settings, res = walk
    plates = []
    for p in st.trial.force_plates:
        free = np.zeros_like(p.force)
        free[:, 2] = 8.0 * np.sin(2 * np.pi * 1.3 * p.time)  # lab +Z is up in this trial: a vertical free moment
        plates.append(replace(p, free_moment=free))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        twisted = analyze_trial(replace(st.trial, force_plates=tuple(plates)), None, None, settings)
    assert np.max(np.abs(twisted.full.u - res.full.u)) <= 1e-9
    assert np.max(np.abs(twisted.sub.u_bar - res.sub.u_bar)) <= 1e-9


def _socket_frame(models, q):
    """World angle (rad) of the socket frame, from Pinocchio's forward kinematics — an engine independent of the
    planar recursion the analysis uses."""
    rm = models.full
    data = rm.data()
    pin.framesForwardKinematics(rm.model, data, q)
    R = data.oMf[rm.frame_id["socket"]].rotation
    return float(np.arctan2(R[1, 0], R[0, 0]))


def test_socket_wrench_in_socket_axes_is_the_world_wrench_rotated_into_the_socket(walk):
    """``tables/socket_wrench.csv``: Fx/Fy_socket are F_f's components along the socket's own axes (x anterior,
    y up the pylon; docs/NOTATION.md §Conventions), i.e. Rᵀ(φ) F_world with φ the socket frame's world angle
    from Pinocchio's forward kinematics; Mz is the same in both. A wrong-way rotation (R instead of Rᵀ) is off
    by 2φ, tens of newtons at the thigh's ±0.4 rad. Bound 1e-9 N: rotation of ~700 N forces, rounding only."""
    st, settings, res = walk
    models = load_models()
    T = res.tables()["socket_wrench"]
    phi = np.array([_socket_frame(models, q) for q in res.q])
    Fx, Fy = T["Fx_world_N"].to_numpy(), T["Fy_world_N"].to_numpy()
    c, s = np.cos(phi), np.sin(phi)
    assert np.ptp(phi) > 0.3  # the thigh swings: a rotation error could not hide
    assert np.max(np.abs(T["Fx_socket_N"].to_numpy() - (c * Fx + s * Fy))) <= 1e-9
    assert np.max(np.abs(T["Fy_socket_N"].to_numpy() - (-s * Fx + c * Fy))) <= 1e-9
    assert np.array_equal(T["Mz_socket_Nm"].to_numpy(), T["Mz_Nm"].to_numpy())
    # the subsystem rotates the F_f it is fed into socket axes itself (what a prosthesis-only analysis writes to
    # the same table): the same rotation, from its own base pose
    Fs = res.sub.F_f_socket
    Fw = res.sub.F_f_world
    assert np.max(np.abs(Fs[:, 0] - (c * Fw[:, 0] + s * Fw[:, 1]))) <= 1e-9
    assert np.max(np.abs(Fs[:, 1] - (-s * Fw[:, 0] + c * Fw[:, 1]))) <= 1e-9


def test_socket_force_is_newtons_second_law_on_the_prosthesis(walk):
    """The forces on the prosthesis are gravity, the ground's (as the analysis applied it: the filtered plate
    load, or the contact-solved load where it solved one) and the socket's, so F_f = m (a_com − g) − F_ground, with the prosthesis
    subtree's mass and COM acceleration from Pinocchio at the analyzed q, v, a. Pins the world components and
    their sign (by the residual limb on the prosthesis: it holds the swinging prosthesis up). Bound 1e-6 N:
    two engines on the same inputs, rounding of forces up to ~900 N."""
    st, settings, res = walk
    rm = load_models().full
    jid = rm.joint_id["socket_x"]
    data = rm.data()
    g = np.array([0.0, -rm.spec.gravity])
    # where the foot is contact-solved its solved load replaces the plate's (a filtered plate load can reach into
    # the frame before a strike); elsewhere the filtered plate load, zero in swing
    solved = res.full.contact["r"].force
    ground = np.where(np.isnan(solved), res.grf["r"].force, solved)
    expect = []
    for q, v, a in zip(res.q, res.v, res.a):
        pin.centerOfMass(rm.model, data, q, v, a, True)
        # a subtree's COM acceleration is stored in its root joint's frame (the whole body's, data.acom[0], in
        # the world's): rotate it into world axes
        acom = data.oMi[jid].rotation @ data.acom[jid]
        expect.append(data.mass[jid] * (acom[:2] - g))
    got = res.tables()["socket_wrench"][["Fx_world_N", "Fy_world_N"]].to_numpy()
    assert np.max(np.abs(got - (np.array(expect) - ground))) <= 1e-6
    swing = np.asarray(res.support["r"]) == "swing"
    assert swing.sum() > 20 and np.all(got[swing, 1] > 0)  # in swing the socket holds the prosthesis up


@pytest.mark.parametrize("joint, segment, com_from_proximal", [
    # Plagenhoef, Evans & Abdelnour (1983), female: thigh COM 42.8 %, shank 41.9 % of the segment length from
    # the proximal joint (the paper's subject is female; docs/FORMATS.md §Defaults)
    ("hip_l", "thigh", 0.428), ("knee_l", "shank", 0.419)])
def test_a_limb_segments_com_sits_at_its_published_fraction_from_the_proximal_joint(joint, segment,
                                                                                    com_from_proximal):
    """The default model's thigh and shank: the COM lies on the segment's axis, ``fraction × length`` below its
    proximal joint (limbs hang along −y at zero angles). Measured from the distal end instead it would sit at
    0.572 / 0.581 of the length: 6 cm off on a 0.42 m thigh. Bound 1e-12 m: the model stores these products."""
    rm = load_models().full
    spec = rm.spec
    L = spec.metadata["lengths_m"][segment]
    body = next(j.body for j in spec.joints if j.name == joint)
    assert body.com[0] == pytest.approx(0.0, abs=1e-12)
    assert body.com[1] == pytest.approx(-com_from_proximal * L, abs=1e-12)
    # the same point in Pinocchio's model (the inertia the dynamics use), in the joint frame
    inertia = rm.model.inertias[rm.joint_id[joint]]
    assert inertia.lever[1] == pytest.approx(-com_from_proximal * L, abs=1e-12)
