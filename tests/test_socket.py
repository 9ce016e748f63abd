"""The compliant socket (:mod:`mocap_id.simulate.socket`) and the sampled controller on it
(:class:`mocap_id.simulate.sensors.CompliantSampledController`): statics, energy, the load cell, Theorem 2 with
F_f a state, and the hold error's order in the sample period.

Tolerances: the static test iterates a fixed point to 1e-12 m and then compares accelerations computed by two
KKT solves of cond ~1e4 (~1e-16 · 1e4 · |θ̈| ≲ 1e-10); the energy test is bounded by the integrator
(rtol 1e-10 over 0.2 s: a relative energy error ≲ 1e-7 of the ~600 J total); Theorem 2 by docs/FORMATS.md
§Tolerances row 3 (1e-9 N·m).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from mocap_id.control.theorems import BOUND_THEOREM_NM
from mocap_id.simulate.domains import DomainFlow, anchor_at, domain
from mocap_id.simulate.sensors import preload_from_rigid, run_compliant
from mocap_id.simulate.socket import CompliantFlow, SocketCompliance, compliance, range_ends


@pytest.fixture(scope="module")
def gait(optimized_gait):
    return optimized_gait


def test_parameters_are_checked_and_damping_follows_the_damping_ratio(models):
    with pytest.raises(ValueError, match="stiffness"):
        SocketCompliance(stiffness=[1.0, 0.0, 1.0], damping=[0.0, 0.0, 0.0])
    ends = range_ends(models)
    assert ends["soft"].stiffness[0] == 20e3 and ends["stiff"].stiffness[2] == 2000.0
    a, b = compliance(models, 1e5, 1e3, damping_ratio=0.2), compliance(models, 4e5, 1e3, damping_ratio=0.2)
    # c = 2ζ√(k m): four times the stiffness, twice the damping
    assert b.damping[0] == pytest.approx(2.0 * a.damping[0], rel=1e-12)


@pytest.mark.parametrize("name", ["pt", "pw"])
def test_static_deflection_is_load_over_stiffness(models, gait, name):
    # at rest (q̇ = 0), a socket deflected by θ_f = −K⁻¹ F_f — F_f the wrench the rigid socket carries at that
    # configuration — stays at rest (θ̈_f = 0) and the whole system accelerates as the rigid one does
    from mocap_id.control.states import gait_state

    d = domain(models, name)
    sk = compliance(models, 5e4, 500.0)
    q, _ = gait_state(models, name, gait, 0.4)
    v = np.zeros_like(q)
    sock = models.full.group("f")
    u = np.array([10.0, -5.0, 3.0, 8.0, -12.0, 6.0])
    th = np.zeros(3)
    for _ in range(60):
        qq = q.copy()
        qq[sock] = th
        anchor = anchor_at(models, d, qq)
        rigid = DomainFlow(models, d, anchor, baumgarte=0.0).context(0.0, qq, v)
        new = sk.static_deflection(rigid.F(u)[3:6])
        if np.max(np.abs(new - th)) < 1e-12:
            break
        th = new
    comp = CompliantFlow(models, d, anchor, sk, baumgarte=0.0).context(0.0, qq, v)
    qdd_c, qdd_r = comp.qdd(u), rigid.qdd(u)
    assert np.max(np.abs(qdd_c[sock])) < 1e-9 * np.max(np.abs(qdd_r))
    assert np.max(np.abs(qdd_c - qdd_r)) < 1e-9 * np.max(np.abs(qdd_r))
    # and the load cell reads the spring: K θ_f = −F_f
    assert np.allclose(comp.F(u)[3:6], -sk.stiffness * th, rtol=0, atol=1e-9)


def _energy(models, sk, x):
    model, data = models.full.model, models.full.model.createData()
    n = models.full.nv
    q, v = x[:n], x[n:]
    th = q[models.full.group("f")]
    return (pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)
            + 0.5 * float(th @ (sk.stiffness * th)))


@pytest.mark.parametrize("zeta", [0.0, 0.3])
def test_energy_is_conserved_without_damping_and_decays_with_it(models, gait, zeta):
    # u = 0, Baumgarte off, the stance foot fixed (workless): total energy changes only by the socket damper
    x0, anchor = preload_from_rigid(models, gait, compliance(models, 5e4, 500.0), "pw")
    sk = compliance(models, 5e4, 500.0, damping_ratio=zeta)
    n = models.full.nv
    x0 = x0.copy()
    x0[n + models.full.group("f")] = [0.05, -0.08, 0.4]  # set the socket moving
    flow = CompliantFlow(models, domain(models, "pw"), anchor, sk, baumgarte=0.0)
    sol = solve_ivp(lambda t, x: flow.rhs(t, x, lambda *a, **k: np.zeros(6)), (0.0, 0.2), x0, method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=np.linspace(0.0, 0.2, 41))
    E = np.array([_energy(models, sk, x) for x in sol.y.T])
    scale = abs(E[0]) + 1.0
    if zeta == 0.0:
        assert np.max(np.abs(E - E[0])) < 1e-7 * scale
    else:
        assert np.all(np.diff(E) < 1e-7 * scale)  # never gains energy
        assert E[-1] < E[0] - 1e-3  # and the damper takes a visible share


def test_sampled_run_load_cell_theorem_and_hold_order(models, gait):
    # a stiff socket, 0.3 s of pt (ends by the step time limit, which is the point: a short run)
    sk = range_ends(models)["stiff"]
    runs = {r: run_compliant(models, gait, sk, r, steps=1, max_step_time=0.3) for r in (1000.0, 2000.0)}
    r1 = runs[1000.0]
    st = r1.sim.steps[0]
    sock = models.full.group("f")
    # the load cell (recorded socket wrench) is the spring–damper force of the state, at every output sample
    assert np.allclose(st.F[:, 3:6], sk.force(st.q[:, sock], st.v[:, sock]), rtol=1e-12, atol=1e-9)
    # and the controller's reading (world axes) has its magnitude
    Fs = np.array([s.F_f for s in r1.samples])
    assert np.all(np.isfinite(Fs)) and np.max(np.abs(Fs[:, 2])) > 0.0
    # Theorem 2 with F_f a state: the prosthesis rows of the full-system law on the compliant plant equal the
    # subsystem law fed the load cell, pointwise at every sample
    assert max(s.theorem_diff for s in r1.samples) <= BOUND_THEOREM_NM
    # a zero-order hold lags the exact torque by about T·|dū/dt|: doubling the rate about halves the deviation
    d1, d2 = runs[1000.0].max_dev_Nm, runs[2000.0].max_dev_Nm
    assert 0.3 * d1 < d2 < 0.7 * d1, (d1, d2)
    # and every deviation is the difference of two consecutive held values, far inside the device limit
    assert 0.0 < d2 < d1 < 120.0
