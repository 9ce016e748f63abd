"""Fast tests that kill mutants benchmarks/mutation.py found alive in the dynamics modules: each asserts an
independent value (a documented rule or a hand-computed answer), not the code's own output."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_id.dynamics.inverse import full_system_id
from mocap_id.io.definitions import load_models
from mocap_id.synthetic.trials import synthetic_trial


def test_double_support_estimate_splits_the_vertical_load_by_the_given_shares():
    """With both feet off the plates the estimate's documented rule pulls the vertical load toward the
    smooth-transition shares, Fy_l / (Fy_l + Fy_r) → s_l / (s_l + s_r) (docs/FORMATS.md §Settings,
    ``ground_reactions_off_plates = "estimate"``; a soft row, weighted 1e-2 against the dynamics). On the model's
    own motion, shares 0.8 / 0.2 must give the left foot a larger part of the vertical load than 0.2 / 0.8 in
    every double-support frame, reach 80 % within 0.01 where the dynamics allow it, and 20 % the other way."""
    st = synthetic_trial(load_models())
    both = st.stance["l"] & st.stance["r"]
    contact = {s: both for s in ("l", "r")}
    frac = {}
    for sl in (0.8, 0.2):
        share = {"l": np.where(both, sl, 1.0), "r": np.where(both, 1.0 - sl, 1.0)}
        es = full_system_id(st.models.full, st.q, st.v, st.a, contact=contact, share=share, off_plates="estimate")
        fl, fr = es.contact["l"].force[both, 1], es.contact["r"].force[both, 1]
        frac[sl] = fl / (fl + fr)
    assert both.sum() > 20
    assert np.all(frac[0.8] >= frac[0.2] - 1e-9) and np.median(frac[0.8] - frac[0.2]) > 0.1
    assert np.min(np.abs(frac[0.8] - 0.8)) < 0.01 and np.min(np.abs(frac[0.2] - 0.2)) < 0.01


def test_a_wrenchs_moment_about_a_point_is_the_free_moment_plus_r_cross_f():
    """M_O = M + (P − O) × F, by hand: F = (3, 4) N at P = (1, 2) m with a 0.5 N·m free moment, about
    O = (−1, 1) m: 0.5 + (2·4 − 1·3) = 5.5 N·m. Bound 1e-12: exact in binary up to rounding."""
    from mocap_id.dynamics.inverse import PlanarWrench

    w = PlanarWrench(np.array([[3.0, 4.0]]), np.array([[1.0, 2.0]]), np.array([0.5]))
    assert w.moment_about(np.array([[-1.0, 1.0]]))[0] == pytest.approx(5.5, abs=1e-12)


@pytest.mark.parametrize("extra", [-1, 1])
def test_subsystem_id_refuses_socket_kinematics_of_another_length(extra):
    """Socket kinematics of n ± 1 frames against joint states of n frames is refused, naming both counts (a
    longer socket record is as wrong as a shorter one)."""
    from mocap_id.dynamics.inverse import socket_kinematics, subsystem_id
    from mocap_id.errors import ValidationError

    m = load_models()
    n = 5
    z = np.zeros((n + extra, 12))
    sock = socket_kinematics(m.full, z, z, z)
    with pytest.raises(ValidationError, match=f"socket kinematics have {n + extra} frames, joint states {n}"):
        subsystem_id(m.sub, sock, np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), F_f_world=np.zeros((n, 3)))


def test_contact_constraint_solve_in_double_support_explains_the_base_and_gives_the_true_total_load():
    """The paper's two-sided contact solve with both feet on the ground (weighted minimum norm by the shares): the
    floating base's rows are explained exactly (zero residual), and the two feet together carry the simulated
    total ground reaction — Newton on the whole body, whatever the split. Bounds: 1e-9 of body weight (rounding);
    1e-6 N on the total (the same motion that generated the truth)."""
    st = synthetic_trial(load_models())
    both = st.stance["l"] & st.stance["r"]
    contact = {s: both for s in ("l", "r")}
    share = {"l": np.where(both, 0.7, 1.0), "r": np.where(both, 0.3, 1.0)}
    cc = full_system_id(st.models.full, st.q, st.v, st.a, contact=contact, share=share)
    W = st.models.full.spec.total_mass * st.models.full.spec.gravity
    assert both.sum() > 20
    assert np.abs(cc.residual[both]).max() <= 1e-9 * W
    total = cc.contact["l"].force[both] + cc.contact["r"].force[both]
    truth = st.contact["l"].force[both] + st.contact["r"].force[both]
    assert np.abs(total - truth).max() <= 1e-6
    assert np.all(cc.contact["l"].force[both, 1] > 0) and np.all(cc.contact["r"].force[both, 1] > 0)


def test_the_estimates_reported_cop_and_force_reproduce_its_torques_in_pinocchio():
    """The estimate reports each unmeasured foot's load as a force at a centre of pressure with no free moment
    (the point of the heel–toe segment about which the heel and toe forces have no moment). Applied in that form
    to Pinocchio's RNEA (an independent engine), it must give the estimate's own joint torques: a COP off that
    point would move every torque of the leg by |ΔCOP| × Fy. Bound 1e-8 N·m: two engines, rounding."""
    import pinocchio as pin

    st = synthetic_trial(load_models())
    rm = st.models.full
    contact = {s: st.stance[s] for s in ("l", "r")}
    es = full_system_id(rm, st.q, st.v, st.a, contact=contact, off_plates="estimate")
    data = rm.data()
    act = [rm.names.index(j) for j in es.actuated]
    for k in range(0, st.time.size, 7):
        pin.forwardKinematics(rm.model, data, st.q[k])
        fext = pin.StdVec_Force()
        for _ in range(rm.model.njoints):
            fext.append(pin.Force.Zero())
        for s in ("l", "r"):
            w = es.contact[s]
            if not contact[s][k]:
                continue
            F, P, M = w.force[k], np.nan_to_num(w.point[k]), w.moment[k]
            j = rm.joint_id[f"ankle_{s}"]
            fext[j] = data.oMi[j].actInv(pin.Force(np.array([F[0], F[1], 0.0]),
                                                   np.array([0.0, 0.0, P[0] * F[1] - P[1] * F[0] + M])))
        tau = pin.rnea(rm.model, data, st.q[k], st.v[k], st.a[k], fext)
        assert np.abs(tau[act] - es.u[k]).max() <= 1e-8, k
