"""The vectorized planar recursion against Pinocchio, frame by frame
(docs/FORMATS.md §Tolerances row "independent engines": a different implementation of the same recursion in
double precision, ≤ 1e-8; seen ~1e-12)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from variants import VARIANTS, models

from mocap_id.dynamics.planar import BodyWrench, forward_kinematics, point_wrench_generalized, rnea

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
BOUND = 1e-8


def _pin_force(oMi, F, P, M):
    t = oMi.translation
    mz = M + (P[0] - t[0]) * F[1] - (P[1] - t[1]) * F[0]
    return pin.Force(oMi.rotation.T @ np.array([F[0], F[1], 0.0]), oMi.rotation.T @ np.array([0.0, 0.0, mz]))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("which", ["full", "sub"])
def test_planar_rnea_equals_pinocchio_rnea(variant, which):
    rm = getattr(models(variant), which)
    rng = np.random.default_rng(11)
    n, nv = 40, rm.nv
    q, v, a = rng.normal(size=(3, n, nv))
    side = rm.spec.side
    foot = rm.index[f"ankle_{side}"]
    F, P, M = rng.normal(0, 300, (n, 2)), rng.normal(0, 1, (n, 2)), rng.normal(0, 5, n)
    kin = forward_kinematics(rm.tree, q, v, a)
    tau, fj, mj = rnea(rm.tree, kin, [BodyWrench(foot, F, P, M)])
    d = rm.data()
    jid = rm.joint_id[f"ankle_{side}"]
    for k in range(n):
        pin.forwardKinematics(rm.model, d, q[k], v[k], a[k])
        fext = pin.StdVec_Force()
        for _ in range(rm.model.njoints):
            fext.append(pin.Force.Zero())
        fext[jid] = _pin_force(d.oMi[jid], F[k], P[k], M[k])
        ref = pin.rnea(rm.model, d, q[k], v[k], a[k], fext)
        np.testing.assert_allclose(tau[k], ref, atol=BOUND)
        # transmitted joint wrench: Pinocchio's data.f is the same spatial force, in the joint frame
        fw = d.oMi[jid].act(d.f[jid])
        np.testing.assert_allclose(fj[k, rm.index[f"ankle_{side}"]], fw.linear[:2], atol=BOUND)


@pytest.mark.parametrize("variant", ["right-ampro3", "able-shank"])
def test_frame_kinematics_and_wrench_jacobian_equal_pinocchio(variant):
    rm = models(variant).full
    rng = np.random.default_rng(12)
    n = 30
    q, v, a = rng.normal(size=(3, n, 12))
    kin = forward_kinematics(rm.tree, q, v, a)
    d = rm.data()
    for name in ("socket", "foot_l_sole", "foot_r_toe", "shoulder"):
        j, loc = rm.tree.frames[name]
        pose, vel, acc = kin.frame_state(j, loc)
        fid = rm.frame_id[name]
        for k in range(n):
            pin.forwardKinematics(rm.model, d, q[k], v[k], a[k])
            Mf = pin.updateFramePlacement(rm.model, d, fid)
            np.testing.assert_allclose(pose[k, :2], Mf.translation[:2], atol=1e-12)
            vf = pin.getFrameVelocity(rm.model, d, fid, LWA)
            np.testing.assert_allclose(vel[k], [vf.linear[0], vf.linear[1], vf.angular[2]], atol=1e-11)
            af = pin.getFrameClassicalAcceleration(rm.model, d, fid, LWA)
            np.testing.assert_allclose(acc[k], [af.linear[0], af.linear[1], af.angular[2]], atol=1e-10)
    # Jᵀ W of a wrench at the sole equals Pinocchio's frame Jacobian transposed times W
    j, loc = rm.tree.frames["foot_l_sole"]
    W = rng.normal(0, 100, (n, 3))
    P = kin.point(j, loc)
    g = point_wrench_generalized(rm.tree, kin, j, W[:, :2], P, W[:, 2])
    for k in range(n):
        pin.computeJointJacobians(rm.model, d, q[k])
        pin.updateFramePlacements(rm.model, d)
        J = pin.getFrameJacobian(rm.model, d, rm.frame_id["foot_l_sole"], LWA)[[0, 1, 5], :]
        np.testing.assert_allclose(g[k], J.T @ W[k], atol=1e-10)
