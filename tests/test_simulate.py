"""Hybrid simulation (mocap_id.simulate): physics identities, not snapshots (docs/ARCHITECTURE.md §Habits).

Controllers here are test fixtures written for the purpose: zero input, a joint PD that holds a pose, and a
computed-torque tracker of a hand-made step (it uses the flow's context, as a feedback-linearizing law would).
The hand step is *not* a physical gait — the contact monitor says so — it only moves the swing foot through
the ground plane in a known way.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from mocap_id.dynamics.constrained import constrained_terms, kkt_forward_dynamics, mass_matrix
from mocap_id.simulate import (
    UNGATED,
    Anchor,
    DomainFlow,
    FlowContext,
    GaitSection,
    Gate,
    anchor_at,
    consistent_state,
    constraint_residual,
    contact_validity,
    domain,
    domain_jacobian,
    fd_jacobian,
    fixed_point,
    flow,
    guard_touchdown,
    impact_map,
    integrate_domain,
    next_domain,
    nontrivial_eigenvalues,
    simulate,
    sole_pose,
    swing_ahead,
)
from mocap_id.simulate.guard import SwingFoot, touchdown_event
from mocap_id.simulate.impact import level_anchor


# ------------------------------------------------------------------------------------------------ controllers
# One call form (mocap_id.simulate.domains.Controller): every controller takes ``context``; those that do not
# need it ignore it.
def zero_input(t, q, v, d, context=None):
    return np.zeros(6)


class HoldPose:
    """Joint PD on the actuated coordinates toward their values in ``q_ref`` (N·m/rad, N·m·s/rad)."""

    def __init__(self, rm, q_ref, kp=300.0, kd=30.0):
        self.act, self.q_ref, self.kp, self.kd = rm.actuated, np.asarray(q_ref)[rm.actuated].copy(), kp, kd

    def __call__(self, t, q, v, d, context=None):
        return self.kp * (self.q_ref - q[self.act]) - self.kd * v[self.act]


class HandStep:
    """Computed-torque tracking of a hand-made step, phase = time since the domain began (``context.t_start``).

    Stance leg: hip sweeps +θ → −θ, knee fixed, ankle keeps the trunk upright; swing leg: hip −θ → +θ, knee
    ``k0 + K sin²(π s/T)``, ankle keeps the swing sole level. With exact initial conditions the actuated joints
    follow the reference to integration error, so the swing-sole height along the run is known in advance.
    """

    def __init__(self, models, T=0.6, theta=0.3, knee_stance=0.8, k0=0.8, bump=0.6, kp=400.0, kd=40.0):
        self.models, self.rm = models, models.full
        self.T, self.th, self.ks, self.k0, self.K, self.kp, self.kd = T, theta, knee_stance, k0, bump, kp, kd

    def targets(self, s, d):
        T, th, w = self.T, self.th, np.pi / self.T
        done = s >= T
        s = min(max(s, 0.0), T)
        hs, dhs = th - 2 * th * s / T, -2 * th / T
        as_, das = -hs + self.ks, -dhs
        hw, dhw = -th + 2 * th * s / T, 2 * th / T
        kw = self.k0 + self.K * np.sin(w * s) ** 2
        dkw, ddkw = self.K * w * np.sin(2 * w * s), 2 * self.K * w * w * np.cos(2 * w * s)
        aw, daw = kw - hw, dkw - dhw
        n = self.rm.nv
        q, v, a = np.zeros(n), np.zeros(n), np.zeros(n)
        st = self.rm.indices([f"{j}_{d.stance_side}" for j in ("hip", "knee", "ankle")])
        sw = self.rm.indices([f"{j}_{d.swing_side}" for j in ("hip", "knee", "ankle")])
        q[st], q[sw] = (hs, self.ks, as_), (hw, kw, aw)
        if not done:
            v[st], v[sw] = (dhs, 0.0, das), (dhw, dkw, daw)
            a[sw] = (0.0, ddkw, ddkw)
        return q, v, a

    def __call__(self, t, q, v, d, context=None):  # needs the flow's context
        qr, vr, ar = self.targets(t - context.t_start, d)
        A = self.rm.actuated
        a_des = ar[A] + self.kd * (vr[A] - v[A]) + self.kp * (qr[A] - q[A])
        return np.linalg.solve(context.qdd_u[A], a_des - context.qdd_0[A])  # θ̈_A = q̈₀ + G u  ⇒  u

    def state(self, s, d, anchor):
        qr, vr, _ = self.targets(s, d)
        return consistent_state(self.models, d, anchor, qr, vr)

    def swing_height(self, s, d, anchor, ground_y=0.0):
        return sole_pose(self.rm, self.state(s, d, anchor)[:12], d.swing_side)[1] - ground_y


def _random_state(models, d, rng, anchor=None):
    rm = models.full
    q = rng.normal(size=rm.nv) * 0.2
    v = rng.normal(size=rm.nv)
    a = anchor if anchor is not None else anchor_at(models, d, q)
    return consistent_state(models, d, a, q, v), a


def _energy(rm, x):
    data = rm.data()
    return pin.computeKineticEnergy(rm.model, data, x[:12], x[12:]) + pin.computePotentialEnergy(rm.model, data,
                                                                                                 x[:12])


# ------------------------------------------------------------------------------------------------ domains/flow
def test_domains_follow_the_prosthesis_side(models):
    pt, pw = domain(models, "pt"), domain(models, "pw")
    assert models.side == "r"
    assert (pt.stance_side, pt.swing_side, pw.stance_side, pw.swing_side) == ("r", "l", "l", "r")
    assert next_domain(models, pt) == pw and next_domain(models, pw) == pt
    assert domain(models, "flight").n_constraints == 3 and pt.n_constraints == 6
    with pytest.raises(ValueError):
        domain(models, "ds")


@pytest.mark.parametrize("name", ["pt", "pw"])
def test_flow_matches_the_independent_kkt_solve(models, name):
    # Without stabilisation the flow must equal dynamics.constrained's Schur-complement terms solved by its own
    # KKT routine; both are exact algebra on the same D, H, J: agreement to rounding (1e-9 relative).
    rng = np.random.default_rng(3)
    d = domain(models, name)
    q = rng.normal(size=12) * 0.3
    v = rng.normal(size=12)
    u = rng.normal(size=6) * 20
    a = anchor_at(models, d, q)
    xd = flow(models, d, a, np.r_[q, v], u, baumgarte=0.0)
    qdd, F = kkt_forward_dynamics(constrained_terms(models.full, q, v, d.stance_side), u)
    assert np.allclose(xd[:12], v, rtol=0, atol=0)
    assert np.max(np.abs(xd[12:] - qdd)) <= 1e-9 * max(1.0, np.max(np.abs(qdd)))
    ctx = DomainFlow(models, d, a, baumgarte=0.0).context(0.0, q, v)
    assert np.max(np.abs(ctx.F(u) - F)) <= 1e-9 * np.max(np.abs(F))
    # the residual is zero at the anchored pose; the socket rows are the socket coordinates themselves
    h = constraint_residual(models, d, a, q)
    assert np.max(np.abs(h[:3])) < 1e-15 and np.array_equal(h[3:], q[models.full.group("f")])


def test_context_terms_are_the_ones_the_flow_applies(models):
    # With Baumgarte on and a state off the constraint, the context's ConstrainedTerms (Jdot_v = enforced bias)
    # must reproduce exactly the θ̈ and F the flow uses, so a controller reading λ_f, λ_g sees the real F_f.
    rng = np.random.default_rng(4)
    d = domain(models, "pw")
    q = rng.normal(size=12) * 0.3
    v = rng.normal(size=12)
    u = rng.normal(size=6) * 20
    a = Anchor(*(anchor_at(models, d, q).as_array() + [1e-3, -2e-3, 3e-3]))
    ctx = DomainFlow(models, d, a, baumgarte=10.0).context(0.0, q, v)
    qdd, F = kkt_forward_dynamics(ctx.terms, u)
    assert np.max(np.abs(ctx.qdd(u) - qdd)) <= 1e-10 * np.max(np.abs(qdd))
    assert np.max(np.abs(ctx.terms.qdd(u) - qdd)) <= 1e-10 * np.max(np.abs(qdd))
    assert np.max(np.abs(ctx.F(u) - F)) <= 1e-10 * np.max(np.abs(F))
    # the enforced constraint acceleration: J θ̈ = −(J̇θ̇ + 2ω Jθ̇ + ω² h)
    J, Jdv = domain_jacobian(models, d, q, v)
    assert np.allclose(ctx.h[:3], [-1e-3, 2e-3, -3e-3], atol=1e-15)
    assert np.max(np.abs(J @ qdd + Jdv + 20.0 * (J @ v) + 100.0 * ctx.h)) < 1e-9


def test_every_controller_is_handed_the_flow_context(models):
    # One call form: the integrator and the recorder call controller(t, q, v, domain, context=ctx) with the flow's
    # context of that very state (the one whose dynamics it integrates).
    seen = []

    def probe(t, q, v, d, context=None):
        seen.append((t, d, context))
        return np.zeros(6)

    rm = models.full
    x = np.zeros(2 * rm.nv)
    fl = domain(models, "flight")
    integrate_domain(models, probe, fl, None, x, (0.0, 0.01))
    assert seen and all(isinstance(c, FlowContext) and c.t == t and c.domain == d == fl for t, d, c in seen)
    seen.clear()
    d = domain(models, "pt")
    rng = np.random.default_rng(2)
    x0, _ = _random_state(models, d, rng)
    simulate(models, probe, x0, d, steps=1, max_step_time=0.01)
    assert seen and all(isinstance(c, FlowContext) and c.domain == d for _, _, c in seen)


# ------------------------------------------------------------------------------------------------ (a) energy
def test_energy_is_conserved_in_flight_with_zero_input(models):
    # Flight: only the socket rows, zero input, gravity. The socket constraint is ideal and scleronomic, so
    # total mechanical energy is exactly constant; what is left is integration error, which must be
    # rtol-driven. Bound: |ΔE| ≤ rtol · max KE (seen ~1e-3 of it at rtol 1e-8) and it must shrink when rtol does.
    rm = models.full
    rng = np.random.default_rng(1)
    q = rng.normal(size=12) * 0.3
    v = rng.normal(size=12) * 4.0
    q[rm.group("f")] = v[rm.group("f")] = 0.0
    fl = domain(models, "flight")
    drift = {}
    for rtol in (1e-8, 1e-10):
        sol = integrate_domain(models, zero_input, fl, None, np.r_[q, v], (0.0, 1.0), rtol=rtol, atol=rtol * 1e-2,
                               max_dt=np.inf)  # step size left to the error control, so rtol is what matters
        assert sol.status == 0
        E = np.array([_energy(rm, x) for x in sol.y.T])
        KE = np.array([pin.computeKineticEnergy(rm.model, rm.data(), x[:12], x[12:]) for x in sol.y.T])
        assert KE.max() - KE.min() > 1000.0  # ~3.5 kJ of potential energy really turns into kinetic energy
        drift[rtol] = np.max(np.abs(E - E[0]))
        assert drift[rtol] <= rtol * KE.max(), (rtol, drift[rtol])
        assert np.max(np.abs(sol.y[rm.group("f")])) < 1e-12  # the socket stays shut
    assert drift[1e-10] < drift[1e-8] / 10.0


# ------------------------------------------------------------------------------------------------ (b) impact
def _touchdown_state(models, tilt=0.0):
    """A pre-impact pt state of the hand step near its touchdown (swing foot ahead, moving down), with the
    swing foot rotated by ``tilt`` (rad) through its ankle."""
    g = HandStep(models, k0=0.8, bump=0.6)
    d = domain(models, "pt")
    x = g.state(0.42, d, Anchor(0.0, 0.0, 0.0))
    x[models.full.index["ankle_l"]] += tilt
    return x, d


def test_impact_map_properties(models):
    rm = models.full
    x, d = _touchdown_state(models, tilt=3e-3)
    q, vm = x[:12], x[12:]
    post = next_domain(models, d)
    imp = impact_map(models, post, q, vm)
    J, _ = domain_jacobian(models, post, q, vm)
    D = mass_matrix(rm, rm.data(), q)
    # the new stance foot (x, y, angle) and the socket are at rest after the impact: exact algebra, 1e-12 of |v|
    assert np.max(np.abs(J @ imp.v_plus)) <= 1e-12 * np.max(np.abs(vm))
    # the velocity jump is the constraint impulse; relative to the momentum scale, rounding only (1e-10)
    assert np.max(np.abs(D @ (imp.v_plus - vm) - J.T @ imp.impulse)) <= 1e-10 * np.max(np.abs(D @ vm))
    # a plastic impact absorbs energy; this one hits the ground at ~0.6 m/s, so it must lose a real amount
    assert imp.kinetic_energy_plus < imp.kinetic_energy_minus and imp.energy_loss > 1.0
    assert np.array_equal(imp.q, q) and imp.domain == post
    # a landing visibly off level (3 mrad) keeps its landed angle, so the constraint holds exactly at q⁺ = q⁻
    assert abs(imp.anchor.angle - 3e-3) < 1e-3
    assert np.max(np.abs(constraint_residual(models, post, imp.anchor, q)[:3])) < 1e-15
    # a level landing (tilt within LEVEL_LANDING_TOL_RAD) is held exactly level: flat ground
    a = anchor_at(models, post, q)
    assert level_anchor(Anchor(a.x, a.y, 5e-7)).angle == 0.0 and level_anchor(a).angle == a.angle


def test_impact_map_holds_a_level_landing_flat_on_the_ground(models):
    """The ground is flat: a foot that lands level to within LEVEL_LANDING_TOL_RAD is anchored at angle 0 by the
    impact map itself, not at its landed angle. Without it, the tilt survives the whole next step (an unstable
    direction of the two-step map on the shipped gait, |λ| = 1.84), which only a 100-step run would show."""
    x, d = _touchdown_state(models, tilt=0.0)
    q, vm = x[:12], x[12:]
    post = next_domain(models, d)
    landed = anchor_at(models, post, q)
    tilt = 5e-7 - landed.angle  # land 0.5 µrad off level, inside the tolerance
    q = q.copy()
    q[models.full.index["ankle_l"]] += tilt
    assert 0 < abs(anchor_at(models, post, q).angle) <= 1e-6
    assert impact_map(models, post, q, vm).anchor.angle == 0.0


def _momentum_about(rm, q, v, c):
    data = rm.data()
    pin.computeCentroidalMomentum(rm.model, data, q, v)
    p, L, com = data.hg.linear[:2].copy(), data.hg.angular[2], data.com[0][:2]
    r = com - c
    return p, L + r[0] * p[1] - r[1] * p[0]


def test_flat_foot_impact_does_not_conserve_angular_momentum_about_the_contact(models):
    # A point-foot impact would conserve angular momentum about the contact point; a flat foot's impulse carries
    # a moment Λ_Mz, and the change of angular momentum about the sole point is exactly that moment (the socket
    # impulses are internal). Someone "fixing" the map to conserve it would break both assertions.
    rm = models.full
    x, d = _touchdown_state(models)
    q, vm = x[:12], x[12:]
    post = next_domain(models, d)
    imp = impact_map(models, post, q, vm)
    c = sole_pose(rm, q, post.stance_side)[:2]
    p0, L0 = _momentum_about(rm, q, vm, c)
    p1, L1 = _momentum_about(rm, q, imp.v_plus, c)
    assert np.max(np.abs((p1 - p0) - imp.impulse[:2])) <= 1e-10 * np.max(np.abs(p0))
    assert abs((L1 - L0) - imp.impulse[2]) <= 1e-10 * abs(L0)
    # not conserved: the change (~1.4 % of L here, 0.6 N·m·s) is 10⁸ times the rounding level of the identity
    assert abs(L1 - L0) > 1e-3 * abs(L0) and abs(imp.impulse[2]) > 0.1
    # the same impact with a point foot (drop the angle row) does conserve it — the check can tell them apart
    J, _ = domain_jacobian(models, post, q, vm)
    Jp = J[[0, 1, 3, 4, 5]]
    D = mass_matrix(rm, rm.data(), q)
    K = np.block([[D, -Jp.T], [Jp, np.zeros((5, 5))]])
    v_point = np.linalg.solve(K, np.r_[D @ vm, np.zeros(5)])[:12]
    assert abs(_momentum_about(rm, q, v_point, c)[1] - L0) <= 1e-10 * abs(L0)


def test_impact_with_a_compatible_velocity_changes_nothing(models):
    # If the landing foot already has zero velocity the impact is the identity, with zero impulse.
    rng = np.random.default_rng(7)
    post = domain(models, "pw")
    x, _ = _random_state(models, post, rng)
    imp = impact_map(models, post, x[:12], x[12:])
    assert np.max(np.abs(imp.v_plus - x[12:])) < 1e-12 and np.max(np.abs(imp.impulse)) < 1e-9
    assert abs(imp.energy_loss) < 1e-10


# ------------------------------------------------------------------------------------------------ (c) drift
def test_constrained_flow_keeps_the_constraint(models):
    # pt, a PD holding a crouched pose, 1 s. Bound max|h| ≤ 1e-9 m/rad: the index-1 formulation drifts only
    # by integration error (atol 1e-10 on positions and velocities; seen ~1e-15), 1000× below the default
    # drift_bound (1e-6) that stops a run.
    rm, I = models.full, models.full.index
    q = np.zeros(12)
    q[[I["hip_r"], I["knee_r"], I["ankle_r"], I["hip_l"], I["knee_l"]]] = 0.2, 0.3, 0.1, -0.3, 0.5
    v = np.zeros(12)
    v[I["hip_l"]] = 1.0
    d, a = domain(models, "pt"), Anchor(0.0, 0.0, 0.0)
    x0 = consistent_state(models, d, a, q, v)
    for omega in (0.0, 10.0):
        sol = integrate_domain(models, HoldPose(rm, x0[:12]), d, a, x0, (0.0, 1.0), baumgarte=omega)
        h = np.array([constraint_residual(models, d, a, x[:12]) for x in sol.y.T])
        assert np.max(np.abs(h)) <= 1e-9
        assert np.ptp(sol.y[I["hip_l"]]) > 0.05  # the swing leg really moved


def test_baumgarte_drives_a_violated_constraint_back_as_stated(models):
    # ḣ = Jθ̇ and ḧ = Jθ̈ + J̇θ̇ hold exactly, and the flow enforces Jθ̈ + J̇θ̇ = −2ωJθ̇ − ω²h, so every component
    # of h must follow h₀(1 + ωt)e^(−ωt) from ḣ₀ = 0, whatever the controller does; with ω = 0 it must stay at
    # h₀. Agreement to 1e-8 (integration error on a 1e-3 signal at rtol 1e-8).
    rm, I = models.full, models.full.index
    d = domain(models, "pt")
    a = Anchor(0.0, 0.0, 0.0)
    q = np.zeros(12)
    q[[I["knee_r"], I["hip_l"], I["knee_l"]]] = 0.3, -0.3, 0.5
    x = consistent_state(models, d, a, q, np.zeros(12))
    q, v = x[:12].copy(), x[12:].copy()
    q[I["base_y"]] += 1e-3
    q[I["socket_x"]] += 1e-3
    v[I["hip_l"]] = 1.0
    J, _ = domain_jacobian(models, d, q, v)
    v -= np.linalg.pinv(J) @ (J @ v)  # ḣ₀ = 0
    h0 = constraint_residual(models, d, a, q)
    assert np.max(np.abs(h0)) > 9e-4
    ts = np.linspace(0.0, 0.5, 6)
    for omega in (10.0, 0.0):
        sol = integrate_domain(models, HoldPose(rm, q), d, a, np.r_[q, v], (0.0, 0.5), baumgarte=omega, t_eval=ts)
        h = np.array([constraint_residual(models, d, a, y[:12]) for y in sol.y.T])
        expect = h0[None, :] * ((1 + omega * ts) * np.exp(-omega * ts))[:, None]
        assert np.max(np.abs(h - expect)) < 1e-8, omega


# ------------------------------------------------------------------------------------------------ (d) guard
@pytest.fixture(scope="module")
def gate_case(models):
    """Hand step whose swing sole starts 1 mm above the ground moving down (as after an impact), dips below it
    behind the stance foot, rises, and comes down ahead; crossing times from the reference by root finding."""
    d, a = domain(models, "pt"), Anchor(0.0, 0.0, 0.0)
    g = HandStep(models, bump=1.0)

    def h_start(k0):
        g.k0 = k0
        return g.swing_height(0.0, d, a) - 1e-3

    g.k0 = brentq(h_start, 0.0, 0.8, xtol=1e-14)
    h = lambda s: g.swing_height(s, d, a)
    times = {"early": brentq(h, 1e-6, 0.02, xtol=1e-14),
             "gate": brentq(lambda s: h(s) - Gate().clearance, 0.03, 0.15, xtol=1e-14),
             "touchdown": brentq(h, 0.3, 0.45, xtol=1e-14)}
    return g, d, a, times


def test_guard_fires_at_the_crossing_not_before_the_gate(models, gate_case):
    # Tolerance 1e-9 s: solve_ivp locates the root on its dense output to ~4 machine epsilons, and with exact
    # initial conditions the tracked trajectory equals the reference to integration error (seen ~1e-14 s).
    g, d, a, times = gate_case
    res = simulate(models, g, g.state(0.0, d, a), d, steps=1)
    step = res.steps[0]
    assert res.status == "completed" and step.end == "touchdown"
    assert abs(step.t_end - times["touchdown"]) < 1e-9
    assert abs(step.segments[0].t[-1] - times["gate"]) < 1e-9  # the gate opened at the clearance crossing
    assert times["early"] < times["gate"] < step.t_end  # the early crossing was inside the closed gate
    x_end = np.r_[step.q[-1], step.v[-1]]
    assert abs(guard_touchdown(models, d, x_end, res.ground_y)) < 1e-12
    assert SwingFoot(models, d, 0.0).height_rate(x_end) < -0.1  # a real downward crossing, not tangential
    assert swing_ahead(models, d, x_end) > 0.05
    # the contact monitor reports the dip under the floor that the gate let pass
    assert step.contact.n_penetration > 0 and step.contact.min_clearance < -1e-3


def test_an_ungated_guard_fires_right_after_the_start(models, gate_case):
    # Without the gate the first downward crossing (behind the stance foot, 2.6 ms in) ends the domain: that is
    # what gating prevents; the run stops with a status instead of inventing a touchdown.
    g, d, a, times = gate_case
    res = simulate(models, g, g.state(0.0, d, a), d, steps=1, gate=UNGATED)
    assert res.status == "touchdown_behind" and "behind" in res.message
    assert abs(res.steps[0].t_end - times["early"]) < 1e-9


def test_touchdown_event_is_terminal_and_downward(models):
    ev = touchdown_event(SwingFoot(models, domain(models, "pw"), 0.0))
    assert ev.terminal is True and ev.direction == -1.0


def test_gate_min_time_delays_the_guard(models, gate_case):
    g, d, a, times = gate_case
    res = simulate(models, g, g.state(0.0, d, a), d, steps=1, gate=Gate(clearance=None, min_time=0.05))
    assert res.status == "completed" and abs(res.steps[0].t_end - times["touchdown"]) < 1e-9
    assert abs(res.steps[0].segments[0].t[-1] - 0.05) < 1e-12


# ------------------------------------------------------------------------------------------------ (e) contact
def test_contact_monitor_flags_constructed_violations(models):
    rm, I = models.full, models.full.index
    d = domain(models, "pt")
    q = np.zeros(12)
    q[[I["hip_l"], I["knee_l"], I["ankle_l"]]] = 0.3, 1.0, 0.7  # swing foot level, 0.13 m up
    x = consistent_state(models, d, Anchor(0.0, 0.0, 0.0), q, np.zeros(12))
    Q = np.repeat(x[None, :12], 5, axis=0)
    heel, toe = sole_pose(rm, Q[0], "r")[0] - 0.05, 0.15  # the AMPRO3 sole runs from x = −0.05 to 0.15 m
    F = np.array([[50.0, 500.0, 500.0 * 0.05, 0, 0, 0],    # valid: COP 0.05 m ahead of the sole point
                  [0.0, -20.0, 0.0, 0, 0, 0],              # the ground pulls: tension
                  [0.0, 500.0, 500.0 * 0.30, 0, 0, 0],     # COP 0.30 m ahead: beyond the toe by 0.15 m
                  [400.0, 500.0, 0.0, 0, 0, 0],            # |Ft|/Fn = 0.8 > 0.6
                  [-10.0, 500.0, -500.0 * 0.04, 0, 0, 0]])  # valid: COP 0.04 m behind, inside the heel
    r = contact_validity(models, d, Q, F, ground_y=0.0)
    assert (r.n_tension, r.n_cop_outside, r.n_slip, r.n_penetration) == (1, 1, 1, 0)
    assert r.n_invalid == 3 and not r.ok
    assert np.isclose(r.heel_x[0], heel) and np.isclose(r.toe_x[0], toe)
    assert np.isclose(r.min_cop_margin, toe - 0.30) and np.isclose(r.max_friction_ratio, 0.8)
    assert r.min_normal_force == -20.0 and np.isnan(r.cop_x[1])
    assert np.isclose(r.cop_x[4], -0.04)
    # a level swing foot with the ground put 2 cm above its sole: flagged as penetration at every sample
    Q2 = Q.copy()
    Q2[:, [I["hip_l"], I["knee_l"], I["ankle_l"]]] = 0.0
    ground = sole_pose(rm, Q2[0], "l")[1] + 0.02
    r2 = contact_validity(models, d, Q2, F, ground_y=ground)
    assert r2.n_penetration == 5 and np.isclose(r2.min_clearance, -0.02, atol=1e-12)


# ------------------------------------------------------------------------------------------------ hybrid loop
@pytest.fixture(scope="module")
def walk(models):
    g = HandStep(models)
    d = domain(models, "pt")
    x0 = g.state(0.0, d, Anchor(0.0, 0.0, 0.0))
    return g, simulate(models, g, x0, d, steps=4)


def test_hybrid_run_alternates_domains_through_impacts(models, walk):
    _, res = walk
    assert res.status == "completed" and res.n_steps == 4
    assert [s.domain.name for s in res.steps] == ["pt", "pw", "pt", "pw"]
    assert res.final_domain.name == "pt"
    for prev, nxt in zip(res.steps, res.steps[1:]):
        imp = prev.impact
        assert nxt.t_start == prev.t_end and nxt.anchor == imp.anchor  # anchored at the landed pose
        assert np.array_equal(nxt.q[0], imp.q) and np.array_equal(nxt.v[0], imp.v_plus)
        J, _ = domain_jacobian(models, nxt.domain, imp.q, imp.v_plus)
        assert np.max(np.abs(J @ imp.v_plus)) < 1e-10
        assert imp.energy_loss > 0.0
        assert nxt.anchor.x > prev.anchor.x + 0.05  # it moves forward
    assert res.max_drift < 1e-9  # stated bound of test (c)


def test_recorded_wrench_is_the_constraint_force(models, walk):
    # The recorded F at a sample equals an independent KKT solve at the recorded state (Baumgarte terms there
    # are ~ω²·1e-12: far below 1e-6 N).
    g, res = walk
    step = res.steps[1]
    k = len(step.t) // 2
    q, v, u = step.q[k], step.v[k], step.u[k]
    _, F = kkt_forward_dynamics(constrained_terms(models.full, q, v, step.domain.stance_side), u)
    assert np.max(np.abs(step.F[k] - F)) < 1e-6
    # u is what the controller returns there
    ctx = DomainFlow(models, step.domain, step.anchor, t_start=step.t_start).context(step.t[k], q, v)
    assert np.max(np.abs(g(step.t[k], q, v, step.domain, context=ctx) - u)) < 1e-9


def test_contact_violations_are_reported_not_hidden(models, walk):
    # The two-sided constraint lets the hand step "walk" with the centre of pressure far outside the sole; the
    # monitor must say so, with the numbers recomputable from the recorded wrench.
    _, res = walk
    step = res.steps[0]
    c = step.contact
    assert c.n_samples == len(step.t) and c.n_cop_outside > 0 and c.min_cop_margin < -0.1
    k = int(np.nanargmin(c.cop_margin))
    p = sole_pose(models.full, step.q[k], step.domain.stance_side)
    assert np.isclose(c.cop_x[k], p[0] + step.F[k, 2] / step.F[k, 1])


def test_runs_end_with_a_status_not_an_exception(models):
    rm, I = models.full, models.full.index
    d, a = domain(models, "pt"), Anchor(0.0, 0.0, 0.0)
    q = np.zeros(12)
    q[[I["knee_r"], I["hip_l"], I["knee_l"]]] = 0.3, -0.3, 0.6
    x0 = consistent_state(models, d, a, q, np.zeros(12))
    # the swing foot is held in the air and never rises through the gate's clearance: timeout
    res = simulate(models, HoldPose(rm, x0[:12]), x0, d, steps=3, max_step_time=0.2)
    assert res.status == "step_timeout"
    assert abs(res.steps[0].t_end - 0.2) < 1e-12 and res.n_steps == 0
    # a socket velocity that violates the constraint, no stabilisation: |h| = 0.01 t passes 1e-6 at t = 1e-4 s
    x1 = x0.copy()
    x1[12 + I["socket_x"]] = 0.01
    res = simulate(models, HoldPose(rm, x0[:12]), x1, d, steps=1, baumgarte=0.0, drift_bound=1e-6)
    assert res.status == "drift_exceeded" and abs(res.steps[0].t_end - 1e-4) < 1e-9
    # a start already beyond the bound
    x2 = x0.copy()
    x2[I["socket_y"]] = 1e-3
    assert simulate(models, zero_input, x2, d, steps=1).status == "drift_exceeded"
    # a torque far too large: the velocities pass their bound
    big = lambda t, q, v, dd, context=None: np.full(6, 5e3)
    res = simulate(models, big, x0, d, steps=1, velocity_bound=50.0)
    assert res.status == "blow_up" and np.max(np.abs(res.steps[0].v[-1])) == pytest.approx(50.0, rel=1e-6)
    with pytest.raises(ValueError):
        simulate(models, lambda t, q, v, dd, context=None: np.zeros(5), x0, d, steps=1)


# ------------------------------------------------------------------------------------------------ (f) Poincaré
def _toy():
    """P(z) = z* + T (B w + 0.3 [w₁², w₀ w₁]), w = Tᵀ(z − z*): image in the plane through z* spanned by the
    orthonormal columns of T, so ∂P/∂z(z*) = T B Tᵀ has eigenvalues eig(B) = {0.5 ± 0.3i} and one exact 0."""
    zs = np.array([0.3, -1.2, 2.0])
    T = np.linalg.qr(np.array([[1.0, 0.2], [0.3, -1.0], [0.5, 0.4]]))[0]
    B = np.array([[0.5, 0.3], [-0.3, 0.5]])
    normal = np.cross(T[:, 0], T[:, 1])

    def P(z):
        w = T.T @ (z - zs)
        return zs + T @ (B @ w + 0.3 * np.array([w[1] ** 2, w[0] * w[1]]))

    return P, zs, normal, np.array([0.5 + 0.3j, 0.5 - 0.3j])


def test_fd_jacobian_on_a_known_function():
    f = lambda z: np.array([np.sin(z[0]) * z[1], z[1] ** 3, np.exp(z[0])])
    z = np.array([0.4, 1.3])
    exact = np.array([[np.cos(0.4) * 1.3, np.sin(0.4)], [0.0, 3 * 1.3 ** 2], [np.exp(0.4), 0.0]])
    assert np.max(np.abs(fd_jacobian(f, z) - exact)) < 1e-9  # central, h = 1e-6: O(h²) + O(1e-16/h)
    assert np.max(np.abs(fd_jacobian(f, z, central=False) - exact)) < 1e-5  # forward: O(h)


def test_poincare_tools_on_a_toy_map():
    P, zs, normal, eig = _toy()
    fp = fixed_point(P, zs + np.array([0.3, 0.2, -0.25]), tol=1e-13, image_normals=lambda z: normal[None, :])
    assert fp.converged and np.max(np.abs(fp.z - zs)) < 1e-12
    assert fp.iterations <= 8 and fp.history[0] > 0.1
    # the non-trivial eigenvalues are eig(B) (central differences on a quadratic map: exact to ~1e-9)
    assert fp.eigenvalues.size == 2
    assert np.max(np.abs(np.sort_complex(fp.eigenvalues) - np.sort_complex(eig))) < 1e-8
    assert fp.spectral_radius == pytest.approx(abs(eig[0]), abs=1e-8) and fp.spectral_radius < 1.0
    # without the normals the structural zero is still there, next to the same pair
    full = nontrivial_eigenvalues(fp.jacobian)
    assert full.size == 3 and abs(full[-1]) < 1e-8


def test_fixed_point_with_a_neutral_direction():
    # A map with a family of fixed points (eigenvalue 1 along e₂) has a singular Newton matrix; the
    # least-squares step still converges onto the family and the eigenvalue 1 is reported.
    def P(z):
        return np.array([0.5 * z[0] + 0.1 * z[0] ** 2 + 0.2, -0.2 * z[1], z[2]])

    fp = fixed_point(P, np.array([1.0, 0.5, 7.0]), tol=1e-12)
    z0 = (0.5 - np.sqrt(0.25 - 0.08)) / 0.2  # root of 0.1 z² − 0.5 z + 0.2 near 0.44
    assert fp.converged and abs(fp.z[0] - z0) < 1e-12 and abs(fp.z[1]) < 1e-12 and fp.z[2] == pytest.approx(7.0)
    assert np.max(np.abs(np.abs(fp.eigenvalues) - np.array([1.0, 0.5 + 0.2 * z0, 0.2]))) < 1e-8


def test_gait_section_round_trip(models):
    rng = np.random.default_rng(11)
    for name in ("pt", "pw"):
        d = domain(models, name)
        sec = GaitSection(models, d, ground_y=0.0)
        z = np.r_[rng.normal(size=7) * 0.2, rng.normal(size=6)]
        x = sec.from_coords(z)
        q, v = x[:12], x[12:]
        # flat ground: the stance foot is level, so base_rz is solved and z[0] is not kept; the joints are
        assert np.max(np.abs(sec.to_coords(x)[1:] - z[1:])) < 1e-14
        assert np.max(np.abs(sole_pose(models.full, q, d.stance_side))) < 1e-14  # sole at (0, ground), level
        assert np.max(np.abs(sec.from_coords(sec.to_coords(x)) - x)) < 1e-12  # consistent states round-trip
        J, _ = domain_jacobian(models, d, q, v)
        assert np.max(np.abs(J @ v)) < 1e-12 and np.all(q[models.full.group("f")] == 0.0)
        shifted = x.copy()
        shifted[0] += 3.7
        assert np.array_equal(sec.to_coords(shifted), sec.to_coords(x))  # translation along x is factored out
        assert sec.image_normals(z).shape == (1, 13)
