"""Multi-contact feet (mocap_id.simulate.multicontact, mocap_id.control.multicontact): constraint rows, flow,
guards at the right events, impact maps, the Theorems pointwise on every domain type, short runs.

Controllers here: the shipped gait's separable law on every domain (MultiContactController), and a joint PD
that holds a pose plus a ramped stance-ankle torque (a test fixture written to make the heel lift).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from mocap_id import sample
from mocap_id.control.multicontact import MultiContactController, multicontact_law, theorem_difference
from mocap_id.control.states import gait_state
from mocap_id.dynamics.constrained import mass_matrix
from mocap_id.io.gait_file import read_gait
from mocap_id.simulate.multicontact import (
    Anchors,
    ContactDomain,
    MultiContactFlow,
    MultiContactSettings,
    along_run,
    anchors_at,
    contact_jacobian,
    gait_metrics,
    impact,
    point_positions,
    simulate_multicontact,
    strikes,
)
from mocap_id.simulate.runs import run


@pytest.fixture(scope="module")
def gait():
    return read_gait(sample.path("gait_optimized.toml"))


@pytest.fixture(scope="module")
def heel_first(gait):
    """The shipped gait with the swing ankle 0.01 rad more dorsiflexed at the end of swing: the heel lands
    first, so the run passes through heel, flat and toe domains."""
    def tilt(g):
        a = g.alpha.copy()
        a[4, -2:] += 0.01
        return replace(g, alpha=a)
    return replace(gait, pt=tilt(gait.pt), pw=tilt(gait.pw))


def _start(models, gait, tau=0.0):
    q0, v0 = gait_state(models, "pt", gait, tau)
    return np.concatenate([q0, v0])


def test_domain_rows_and_validation():
    d = ContactDomain("flat", "heel", "r")
    # flat: heel x, y + toe y (toe x is implied by the rigid foot); heel: heel x, y; + 3 socket rows
    assert d.rows == (("l", "heel", 0), ("l", "heel", 1), ("l", "toe", 1), ("r", "heel", 0), ("r", "heel", 1))
    assert d.n_constraints == 8 and d.double_support
    assert d.with_points("r", {"heel", "toe"}).r == "flat"
    with pytest.raises(ValueError, match="at least one foot"):
        ContactDomain("swing", "swing", "l")
    with pytest.raises(ValueError, match="foot phase"):
        ContactDomain("heal", "flat", "l")


def _random_state(models, rng, gait):
    x = _start(models, gait, rng.uniform(0.1, 0.9))
    n = models.full.nv
    x[n:] += rng.normal(0.0, 0.3, n)
    return x[:n], x[n:]


ALL_DOMAINS = [ContactDomain(a, b, s) for a, b, s in [
    ("swing", "heel", "r"), ("swing", "flat", "r"), ("swing", "toe", "r"),
    ("heel", "swing", "l"), ("flat", "swing", "l"), ("toe", "swing", "l"),
    ("heel", "toe", "l"), ("toe", "heel", "r"), ("flat", "toe", "l"), ("toe", "flat", "r"),
    ("heel", "flat", "l"), ("flat", "flat", "r")]]


@pytest.mark.parametrize("d", ALL_DOMAINS, ids=lambda d: f"{d.name} step {d.step_side}")
def test_flow_satisfies_the_constraint_accelerations_and_the_kkt(models, gait, d):
    rng = np.random.default_rng(3)
    q, v = _random_state(models, rng, gait)
    flow = MultiContactFlow(models, d, anchors_at(models, d, q), baumgarte=0.0)
    ctx = flow.context(0.0, q, v)
    u = rng.normal(0.0, 30.0, 6)
    qdd, F = ctx.qdd(u), ctx.F(u)
    J, Jdv, _ = contact_jacobian(models, d, q, v)
    D = mass_matrix(models.full, models.full.data(), q)
    H = pin.nonLinearEffects(models.full.model, models.full.data(), q, v)
    # both residuals are rounding of a 12 + n_c KKT solve with |D| ~ 10 kg m², |F| ~ 1e3 N
    np.testing.assert_allclose(J @ qdd + Jdv, 0.0, atol=1e-9)
    np.testing.assert_allclose(D @ qdd + H - models.full.B @ u - J.T @ F, 0.0, atol=1e-8)


@pytest.mark.parametrize("d", ALL_DOMAINS, ids=lambda d: f"{d.name} step {d.step_side}")
def test_theorem_is_exact_pointwise_on_every_domain(models, gait, d):
    """Theorems 1-2 on every contact domain: the subsystem law from 𝒳 (socket pose, velocity, prosthesis
    joints, F_f) and the prosthesis foot's own contacts gives the full law's prosthesis torques."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(4):
        q, v = _random_state(models, rng, gait)
        ctx = MultiContactFlow(models, d, anchors_at(models, d, q)).context(0.0, q, v)
        law = multicontact_law(models, gait, q, v, d, ctx)
        # over-actuated double support enforces fewer outputs, never fewer than the two separable ones
        assert len(law.rows) == min(6, 12 - d.n_constraints)
        worst = max(worst, theorem_difference(models, gait, q, v, d, ctx) / max(1.0, np.abs(law.u).max()))
    # relative to |u|: these random states are far off any gait (the double-support ones need |u| up to 1e5 N·m),
    # and rounding of two small KKT solves scales with |u| (~1e-14 relative); the absolute 1e-9 N·m bound of
    # the issue is checked on the states of a run (test_heel_first_run_...)
    assert worst <= 1e-12


def test_theorem_fails_if_the_subsystem_ignores_its_own_foot_contact(models, gait):
    """The check has teeth: the prosthesis foot's contact set does enter the subsystem law."""
    from mocap_id.control.multicontact import gait_domain, subsystem_contact_law
    from mocap_id.control.subsystem import subsystem_inputs_from_full

    d = ContactDomain("swing", "heel", "r")
    q, v = _random_state(models, np.random.default_rng(5), gait)
    ctx = MultiContactFlow(models, d, anchors_at(models, d, q)).context(0.0, q, v)
    law = multicontact_law(models, gait, q, v, d, ctx)
    X = subsystem_inputs_from_full(models.full, q, v, law.F_f_world)
    wrong = subsystem_contact_law(models, gait, gait_domain(models, d), X, set(), None)
    assert np.max(np.abs(wrong - law.u[-2:])) > 1.0  # N·m: a foot taken for airborne is visibly wrong


def _impact_case(models, gait):
    """The shipped gait's state just before the intact foot lands (tilted 0.02 rad toe-up: the heel strikes)."""
    r = run(models, gait, "full", steps=1)
    s = r.sim.steps[0]
    q, v = s.q[-1].copy(), s.v[-1].copy()
    return q, v


def test_impact_map_properties(models, gait):
    q, v = _impact_case(models, gait)
    pre = ContactDomain("swing", "flat", "r")
    anchors = anchors_at(models, pre, q)
    imp = impact(models, pre, anchors, q, v, [("l", "heel")], 0.0)
    d = imp.domain
    J, _, _ = contact_jacobian(models, d, q, imp.v_plus)
    D = mass_matrix(models.full, models.full.data(), q)
    # post-impact constraint velocities vanish at every post-impact contact (striking and kept)
    np.testing.assert_allclose(J @ imp.v_plus, 0.0, atol=1e-10)
    # D(q̇⁺ − q̇⁻) = Jᵀ Λ, and the generalized momentum along every motion the constraints allow is conserved
    np.testing.assert_allclose(D @ (imp.v_plus - imp.v_minus), J.T @ imp.impulse, atol=1e-9)
    N = np.linalg.svd(J)[2][J.shape[0]:].T  # null space of J
    np.testing.assert_allclose(N.T @ D @ imp.v_plus, N.T @ D @ imp.v_minus, atol=1e-9)
    assert imp.kinetic_energy_plus <= imp.kinetic_energy_minus + 1e-12
    # pushing impulses only: every ground row's normal impulse ≥ 0 after the active-set resolution
    iy = [i for i, r in enumerate(d.rows) if r[2] == 1]
    assert np.all(imp.impulse[iy] >= 0.0)


def test_a_pulling_contact_is_released_and_then_moves_up(models, gait):
    q, v = _impact_case(models, gait)
    pre = ContactDomain("swing", "flat", "r")
    imp = impact(models, pre, anchors_at(models, pre, q), q, v, [("l", "heel")], 0.0)
    assert imp.released  # the shipped gait lifts the trailing foot at the touchdown
    rm = models.full
    data = rm.data()
    pin.forwardKinematics(rm.model, data, q, imp.v_plus)
    for s, p in imp.released:
        vy = pin.getFrameVelocity(rm.model, data, rm.frame_id[f"foot_{s}_{p}"], pin.LOCAL_WORLD_ALIGNED).linear[1]
        # a released point does not go into the ground (it was held at rest to the flow's ~1e-10 m/s drift)
        assert vy >= -1e-8


def test_point_impact_conserves_angular_momentum_about_the_strike_point(models, gait):
    """A single heel with every other contact released is a point impact: no impulsive moment about it."""
    q, v = _impact_case(models, gait)
    pre = ContactDomain("swing", "toe", "r")
    anchors = anchors_at(models, pre, q)
    d = ContactDomain("heel", "swing", "l")
    from mocap_id.simulate.multicontact import plastic_impact
    vp, _ = plastic_impact(models, d, q, v)
    c = point_positions(models, q)[("l", "heel")]
    rm = models.full
    data = rm.data()

    def L(vel):
        pin.computeCentroidalMomentum(rm.model, data, q, vel)
        com = pin.centerOfMass(rm.model, data, q)
        h = data.hg
        return h.angular[2] + (com[0] - c[0]) * h.linear[1] - (com[1] - c[1]) * h.linear[0]
    assert anchors.at  # the pre-domain's anchors exist (unused by the point impact)
    assert abs(L(vp) - L(v)) < 1e-9 * max(1.0, abs(L(v)))  # rounding of one KKT solve


@pytest.fixture(scope="module")
def heel_run(models, heel_first):
    ctrl = MultiContactController(models, heel_first)
    return simulate_multicontact(models, ctrl, _start(models, heel_first), ContactDomain("swing", "flat", "r"),
                                 footsteps=2)


def test_heel_first_run_passes_heel_flat_and_toe_domains_without_contact_violation(models, heel_first, heel_run):
    res = heel_run
    assert res.status == "completed" and res.footsteps == 2
    names = [r.domain.phase("l") for r in res.domains]
    assert {"heel", "flat"} <= set(names)
    assert res.contact_violations() == {"tension": 0, "slip": 0, "penetration": 0}
    th = along_run(models, res, lambda q, v, d, c: theorem_difference(models, heel_first, q, v, d, c), every=5)
    assert th.max() <= 1e-9  # the pointwise bound, on every domain the run passed through


def test_guards_fire_at_their_events(models, heel_run):
    rm = models.full
    data = rm.data()
    kinds = set()
    for rec in heel_run.domains:
        if rec.end == "strike":
            s, p = rec.event
            pin.forwardKinematics(rm.model, data, rec.q[-1], rec.v[-1])
            fid = rm.frame_id[f"foot_{s}_{p}"]
            y = pin.updateFramePlacement(rm.model, data, fid).translation[1] - heel_run.ground_y
            vy = pin.getFrameVelocity(rm.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear[1]
            assert abs(y) < 1e-9 and vy < 0.0  # the zero crossing, moving down (event location ~1e-12 m)
            kinds.add(f"{p} strike")
        elif rec.end == "lift":
            s, p = rec.event
            i = rec.domain.rows.index((s, p, 1))
            assert abs(rec.F[-1, i]) < 1e-6  # N: the normal force's zero crossing
            assert np.all(rec.F[:-1, i] > 0.0)
            kinds.add(f"{p} lift")
    assert {"heel strike", "toe strike", "toe lift"} <= kinds


def test_heel_lift_guard_fires_where_the_heel_force_vanishes(models, gait):
    full = models.full
    x0 = _start(models, gait, 0.5)
    q0 = x0[:full.nv]
    act = full.actuated
    ia = list(act).index(full.index[f"ankle_{models.side}"])

    def ctrl(t, q, v, d, context=None):
        u = -400.0 * (q[act] - q0[act]) - 40.0 * v[act]  # hold the pose (test fixture)
        u[ia] -= 1500.0 * t  # ramped plantarflexion torque: the heel unloads
        return u
    res = simulate_multicontact(models, ctrl, x0, ContactDomain("swing", "flat", models.side), footsteps=1,
                                stop=lambda r: r.end == "lift" and r.event[1] == "heel",
                                settings=MultiContactSettings(max_domain_time=1.0))
    last = res.domains[-1]
    assert res.status == "stopped" and last.event == (models.side, "heel")
    i = last.domain.rows.index((models.side, "heel", 1))
    assert abs(last.F[-1, i]) < 1e-6 and last.F[0, i] > 0.0


def test_flat_gait_reproduces_the_flat_foot_simulation(models, gait):
    """With the flat-landing shipped gait the multi-contact model lands both points together and releases the
    trailing foot: the same hybrid trajectory as the flat-foot model."""
    res = simulate_multicontact(models, MultiContactController(models, gait), _start(models, gait),
                                ContactDomain("swing", "flat", "r"), footsteps=2)
    flat = run(models, gait, "full", steps=2)
    assert [r.domain.name for r in res.domains] == ["l:swing r:flat", "l:flat r:swing"]
    t_mc = [r.t[-1] for r in res.domains]
    t_ff = [s.t[-1] for s in flat.sim.steps]
    # same events to integration accuracy (rtol 1e-8 over ~1 s; the constraint rows differ in form only)
    np.testing.assert_allclose(t_mc, t_ff, atol=1e-7)
    assert res.contact_violations() == {"tension": 0, "slip": 0, "penetration": 0}


def test_anchors_keep_the_held_points(models, gait):
    x = _start(models, gait)
    d = ContactDomain("swing", "flat", "r")
    a = anchors_at(models, d, x[:12])
    b = anchors_at(models, d.with_points("l", {"heel"}), x[:12], keep=a, ground_y=0.0)
    assert b.at[("r", "heel")] == a.at[("r", "heel")] and b.at[("l", "heel")][1] == 0.0
    assert isinstance(b, Anchors)


def test_gait_metrics_count_cycles_double_support_and_cadence(models, gait):
    res = simulate_multicontact(models, MultiContactController(models, gait), _start(models, gait),
                                ContactDomain("swing", "flat", "r"), footsteps=4)
    st = strikes(res)
    assert [s for _, s in st] == ["l", "r", "l", "r"]
    g = gait_metrics(models, res)
    t = {s: [tt for tt, ss in st if ss == s] for s in "lr"}
    for s in "lr":
        assert g[s]["n_cycles"] == 1
        T = t[s][1] - t[s][0]
        assert g[s]["cadence_steps_min"] == pytest.approx(120.0 / T, rel=1e-12)
        assert g[s]["double_support_pct"] == 0.0  # the flat gait releases the trailing foot at every touchdown
        # on a periodic gait the pelvis advances one stride per cycle: the landed heel's advance between the
        # side's strikes (the gait is periodic to ~1e-9 after the designed start)
        x = [point_positions(models, r.q[-1])[(s, "heel")][0] for r in res.domains
             if r.end == "strike" and r.event[0] == s]
        assert g[s]["speed_m_s"] == pytest.approx((x[1] - x[0]) / T, rel=1e-6)


@pytest.mark.slow
def test_flat_gait_walks_100_footsteps_on_multicontact_feet(models, gait):
    res = simulate_multicontact(models, MultiContactController(models, gait), _start(models, gait),
                                ContactDomain("swing", "flat", "r"), footsteps=100)
    assert res.status == "completed" and res.footsteps == 100
    assert res.contact_violations() == {"tension": 0, "slip": 0, "penetration": 0}
    th = along_run(models, res, lambda q, v, d, c: theorem_difference(models, gait, q, v, d, c), every=25)
    assert th.max() <= 1e-9  # the pointwise bound


def test_trailing_foot_unloading_keeps_contacts_valid_and_the_theorem_exact(models, heel_first):
    """Force outputs in double support (the trailing foot's ground forces ramped to zero): four heel-first
    footsteps with no contact violation, the trailing foot lifting by its guard, the Theorem exact."""
    ctrl = MultiContactController(models, heel_first, unload_time=0.1)
    res = simulate_multicontact(models, ctrl, _start(models, heel_first), ContactDomain("swing", "flat", "r"),
                                footsteps=4)
    assert res.status == "completed" and res.footsteps == 4
    assert res.contact_violations() == {"tension": 0, "slip": 0, "penetration": 0}
    ds = [r for r in res.domains if r.domain.double_support]
    assert ds and all(r.end == "lift" and r.event[0] != r.domain.step_side for r in ds)
    th = along_run(models, res, lambda q, v, d, c: theorem_difference(models, heel_first, q, v, d, c), every=5)
    assert th.max() <= 1e-9  # force outputs do not touch the separable rows


def test_unload_time_must_be_positive(models, gait):
    with pytest.raises(ValueError, match="unload_time"):
        MultiContactController(models, gait, unload_time=0.0)
