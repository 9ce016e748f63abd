"""Gait from data (issue 4 item 4): Bézier outputs fitted to one stride of the bundled able-bodied trial
``Gait.c3d`` mapped onto the amputee model, with exact flat-foot touchdown end conditions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mocap_id.app.sample_gait import fit_sample_gait, sample_stride
from mocap_id.control import Gait, gait_state, stance_side
from mocap_id.control.bezier import bezier
from mocap_id.control.fit import fit_gait, level_stance_foot

# Rounding level of the end conditions: the coefficients come from one small KKT solve (cond ~1e3) and a
# linear derivation; positions are sums of ~1 m lever arms, so 1e-10 m / rad leaves a 1e5 margin over eps.
EXACT = 1e-10
# Fit RMS bounds (rad). Measured on this stride: ≤ 0.014 rad for the four fitted joint outputs in both domains;
# the swing ankle is derived from the fitted swing-foot pitch and absorbs the flat-foot end conditions (the
# real foot leaves the ground toe-down, the model's leaves it flat): 0.115 rad (pt), 0.037 rad (pw). Bounds at
# ~1.5x the measured values, so a wrong mapping (e.g. a sign, or the legs swapped: > 0.3 rad) fails.
RMS_JOINTS = 0.02
RMS_SWING_ANKLE = 0.17


@pytest.fixture(scope="module")
def stride():
    return sample_stride()


@pytest.fixture(scope="module")
def fit(models, stride):
    return fit_sample_gait(models.full, stride)


def test_the_sample_gives_one_stride_in_two_domains(stride):
    ev = stride.events
    assert ev["strike_pros"] < ev["strike_intact"] < ev["next_strike_pros"]
    for d, (t0, t1) in (("pt", ("strike_pros", "strike_intact")), ("pw", ("strike_intact", "next_strike_pros"))):
        t, q = getattr(stride, d)
        assert t[0] == ev[t0] and t[-1] == ev[t1]
        assert q.shape == (t.size, 12) and t.size > 40  # 100 Hz over ~0.45 s
        assert np.all(np.isfinite(q))


def test_fit_reproduces_the_data(fit):
    for d in ("pt", "pw"):
        f = getattr(fit, d)
        for name in ("stance_calf", "stance_hip", "nonstance_hip", "nonstance_knee"):
            assert f.rms[name] <= RMS_JOINTS, (d, name, f.rms[name])
        assert f.rms["nonstance_ankle"] <= RMS_SWING_ANKLE, (d, f.rms)
        # the reported residuals are the Bézier outputs at the data's phases (not vacuous)
        g = fit.gait.domain(d)
        np.testing.assert_allclose(f.fitted, bezier(g.alpha, f.tau), atol=1e-12)
        assert np.all(np.diff(f.tau) > 0) and -0.2 < f.tau[0] < 0.2 and 0.8 < f.tau[-1] < 1.2


def _sole(rm, q, side):
    data = rm.data()
    pin.framesForwardKinematics(rm.model, data, q)
    M = data.oMf[rm.frame_id[f"foot_{side}_sole"]]
    return M.translation[:2], np.arctan2(M.rotation[1, 0], M.rotation[0, 0])


def test_end_conditions_hold_exactly(models, fit):
    full = models.full
    for d in ("pt", "pw"):
        f = getattr(fit, d)
        s = stance_side(full, d)
        w = "l" if s == "r" else "r"
        q1, _ = gait_state(models, d, fit.gait, 1.0)
        p, phi = _sole(full, q1, w)
        assert abs(phi) < EXACT  # swing sole level at touchdown
        assert abs(p[1]) < EXACT and abs(p[0] - f.step_length) < EXACT  # on the ground at the step length
        assert 0.5 < f.step_length < 0.9  # the data's ~0.7 m step
        # q⁺ = q⁻ at the impact: the next domain starts at τ = 0 in the same configuration
        other = "pw" if d == "pt" else "pt"
        q0, _ = gait_state(models, other, fit.gait, 0.0, x_sole=f.step_length)
        idx = [full.index[n] for n in full.names if not n.startswith("socket")]
        np.testing.assert_allclose(q0[idx], q1[idx], atol=EXACT)


def test_touchdown_is_downward_not_tangential(models, fit):
    full = models.full
    data = full.data()
    for d in ("pt", "pw"):
        w = "l" if stance_side(full, d) == "r" else "r"
        q, v = gait_state(models, d, fit.gait, 1.0)
        pin.forwardKinematics(full.model, data, q, v)
        vel = pin.getFrameVelocity(full.model, data, full.frame_id[f"foot_{w}_sole"], pin.LOCAL_WORLD_ALIGNED)
        assert vel.linear[1] < -0.1  # m/s: a clear crossing for the guard (lesson 7)


def test_gait_round_trips_through_plain_dicts(fit):
    g = fit.gait
    assert Gait.from_dict(g.to_dict()) == g
    assert "Gait.c3d" in g.notes
    for d in ("pt", "pw"):
        dg = g.domain(d)
        assert 0.8 < dg.v_hip < 2.0 and dg.p_minus > dg.p_plus


def test_levelling_keeps_every_other_segment(models, stride):
    full = models.full
    _, q = stride.pt
    ql = level_stance_foot(full, q[:3], "pt")
    changed = [n for i, n in enumerate(full.names) if not np.allclose(ql[:, i], q[:3, i])]
    assert set(changed) <= {"ankle_r", "socket_x", "socket_y", "socket_rz"}
    for k in range(3):
        assert abs(_sole(full, ql[k], "r")[1]) < 1e-12


def test_fit_gait_rejects_bad_samples(models, stride):
    with pytest.raises(Exception):
        fit_gait(models.full, {"pt": stride.pt})
    t, q = stride.pt
    with pytest.raises(Exception):
        fit_gait(models.full, {"pt": (t[:5], q[:5]), "pw": stride.pw})
