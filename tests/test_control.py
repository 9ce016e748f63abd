"""Walking controllers (paper Sec. IV-B/C): Bézier algebra, outputs in this project's conventions, the
full-system law's closed-loop error dynamics, Theorems 1 and 2 (docs/FORMATS.md §Tolerances row 3), the F_f–u
loop, and the subsystem law's independence from the human model."""

from __future__ import annotations

import doctest

import numpy as np
import pinocchio as pin
import pytest
from variants import models as variant_models

import mocap_id.control.bezier as bezier_module
from mocap_id.control import (
    BOUND_THEOREM_NM,
    BezierEquality,
    DomainGait,
    Gait,
    PhaseSignal,
    SubsystemInputs,
    bernstein_basis,
    bezier_derivatives,
    delta_p_hip,
    evaluate_outputs,
    fit_bezier,
    full_system_law,
    gait_state,
    output_map,
    phase_from_state,
    random_consistent_state,
    random_gait_state,
    separable_form_law,
    stance_side,
    subsystem_inputs_from_full,
    subsystem_law,
    theorem1_max_abs_Nm,
    theorem2_max_abs_Nm,
    theorem_mode_inputs,
    theorem_report,
)
from mocap_id.control.bezier import bezier
from mocap_id.control.states import _place_stance_foot
from mocap_id.dynamics.constrained import constrained_terms, kkt_forward_dynamics
from mocap_id.dynamics.inverse import socket_kinematics
from mocap_id.dynamics.subsystem_constrained import subsystem_kkt_forward_dynamics, subsystem_terms
from mocap_id.errors import ValidationError
from mocap_id.model.build import SystemModels, build
from mocap_id.model.spec import subsystem_spec

DEFAULT = "right-ampro3"
LEFT = "left-ampro3"


def walking_gait(full, degree: int = 6, v_hip: float = 1.0) -> Gait:
    """A plausible hand-made gait (not impact invariant; enough for identities): stance shank from 0.22 rad
    back to 0.22 rad forward, upright trunk, swing knee peaking at 1 rad. Fitted with :func:`fit_bezier`, so it
    also exercises the fit; δp± follow from the stance-leg lengths of the model."""
    t = np.linspace(0.0, 1.0, 41)
    doms = {}
    for d in ("pt", "pw"):
        om = output_map(full, d)
        Ls, Lt = om.shank_length, om.thigh_length
        calf = -0.22 + 0.44 * t
        knee = 0.08 + 0.06 * np.sin(np.pi * t)
        y2 = np.column_stack([calf, knee - calf, -0.25 + 0.6 * (3 * t ** 2 - 2 * t ** 3),
                              0.1 + 0.9 * np.sin(np.pi * t), 0.08 * np.sin(np.pi * t)])
        dp = (Ls + Lt) * calf - Lt * knee
        doms[d] = DomainGait(fit_bezier(t, y2, degree), v_hip, float(dp[0]), float(dp[-1]))
    return Gait(doms["pt"], doms["pw"], degree=degree, notes="tests/test_control.py hand-made gait")


@pytest.fixture(scope="module")
def m() -> SystemModels:
    return variant_models(DEFAULT)


@pytest.fixture(scope="module")
def gait(m) -> Gait:
    return walking_gait(m.full)


# ---------------------------------------------------------------------------------------------------------------
# Bézier


def test_bezier_derivatives_match_central_differences_inside_and_outside_the_unit_interval():
    """Central differences with h = 1e-5: truncation h²/6·|y'''| ≤ 1e-10·6³·|α| and rounding ε|y|/h ~ 1e-11,
    so 1e-7 (relative to max|α|) is a loose bound that any wrong derivative factor (O(1)) breaks."""
    rng = np.random.default_rng(0)
    for M in (1, 2, 5, 6, 9):
        a = rng.normal(size=(5, M + 1))
        t = np.linspace(-0.3, 1.3, 17)  # never clamped: the polynomial continues outside [0, 1]
        h = 1e-5
        y, d1, d2 = bezier_derivatives(a, t)
        assert y.shape == d1.shape == d2.shape == (17, 5)
        fd1 = (bezier(a, t + h) - bezier(a, t - h)) / (2 * h)
        fd2 = (bezier(a, t + h, 1) - bezier(a, t - h, 1)) / (2 * h)
        scale = np.abs(a).max() * M ** 3
        assert np.abs(fd1 - d1).max() <= 1e-7 * scale
        assert np.abs(fd2 - d2).max() <= 1e-7 * scale
        # known end values: y(0) = α₀, y(1) = α_M, y'(0) = M(α₁ − α₀), y''(1) = M(M−1)(α_M − 2α_{M−1} + α_{M−2})
        assert np.allclose(bezier(a, 0.0), a[:, 0], atol=1e-14) and np.allclose(bezier(a, 1.0), a[:, -1], atol=1e-14)
        assert np.allclose(bezier(a, 0.0, 1), M * (a[:, 1] - a[:, 0]), atol=1e-12)
        if M >= 2:
            assert np.allclose(bezier(a, 1.0, 2), M * (M - 1) * (a[:, -1] - 2 * a[:, -2] + a[:, -3]), atol=1e-11)
        assert np.all(bezier(a, 0.4, M + 1) == 0.0)


def test_bezier_shapes_and_doctest():
    a = np.arange(7.0)
    assert np.ndim(bezier(a, 0.3)) == 0 and bezier(a, [0.1, 0.2]).shape == (2,)
    assert bezier(np.vstack([a, a]), 0.3).shape == (2,)
    assert bernstein_basis([0.1, 0.5], 6).sum(axis=1) == pytest.approx([1.0, 1.0], abs=1e-15)  # partition of unity
    # α_k = k/M reproduces the line τ (linear precision of the Bernstein basis): a polynomial identity
    assert bezier(np.arange(7.0) / 6, np.array([-0.5, 0.25, 2.0])) == pytest.approx([-0.5, 0.25, 2.0], abs=1e-14)
    assert doctest.testmod(bezier_module).failed == 0


def test_fit_reproduces_a_polynomial_exactly_and_honours_equalities():
    """A degree-≤M polynomial is in the Bézier space: the fit recovers it to rounding (Φ has condition ~1e2
    on 30 samples: 1e-11)."""
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 1, 30))
    a_true = rng.normal(size=(3, 7))
    a_fit = fit_bezier(t, bezier(a_true, t), 6)
    assert np.abs(a_fit - a_true).max() <= 1e-11
    # a monomial-form cubic, fitted with degree 6, then evaluated away from the samples
    p = lambda x: 1.0 + 2.0 * x - 3.0 * x ** 3
    a = fit_bezier(t, p(t), 6)
    x = np.linspace(-0.2, 1.2, 11)
    assert np.abs(bezier(a, x) - p(x)).max() <= 1e-11
    # noisy data with exact end conditions: value and slope at τ = 1 hold to rounding, NaN leaves one free
    y = bezier(a_true, t) + 0.05 * rng.normal(size=(30, 3))
    eq = [BezierEquality(1.0, 0, [0.3, -0.2, 0.1]), BezierEquality(1.0, 1, [0.0, np.nan, 2.0])]
    a_c = fit_bezier(t, y, 6, eq)
    assert bezier(a_c, 1.0) == pytest.approx([0.3, -0.2, 0.1], abs=1e-12)
    assert bezier(a_c, 1.0, 1)[[0, 2]] == pytest.approx([0.0, 2.0], abs=1e-11)
    assert abs(bezier(a_c, 1.0, 1)[1]) > 1e-3  # the unconstrained slope is not forced to anything
    # constraints cost residual: the constrained fit is no better than the free one
    free = fit_bezier(t, y, 6)
    assert np.sum((bezier(a_c, t) - y) ** 2) >= np.sum((bezier(free, t) - y) ** 2)


def test_fit_rejects_underdetermined_and_bad_input():
    with pytest.raises(ValidationError, match="no unique solution"):
        fit_bezier([0.0, 0.5, 1.0], [1.0, 2.0, 3.0], 6)
    with pytest.raises(ValidationError, match="no unique solution"):  # two identical conditions
        fit_bezier(np.linspace(0, 1, 20), np.zeros(20), 3, [BezierEquality(1.0, 0, 0.0)] * 2)
    with pytest.raises(ValidationError):
        fit_bezier([0.0, 1.0], np.zeros((3, 2)), 1)
    with pytest.raises(ValidationError):
        bezier(np.zeros((5, 1)), 0.5)
    with pytest.raises(ValidationError):
        bezier(np.zeros(4), np.nan)


# ---------------------------------------------------------------------------------------------------------------
# Gait


def test_gait_dict_round_trip_is_plain_and_exact(gait):
    d = gait.to_dict()

    def plain(x):
        if isinstance(x, dict):
            return all(isinstance(k, str) and plain(v) for k, v in x.items())
        if isinstance(x, list):
            return all(plain(v) for v in x)
        return type(x) in (int, float, str)

    assert plain(d)  # TOML-writable: no numpy scalars or arrays
    g2 = Gait.from_dict(d)
    assert g2 == gait and g2.to_dict() == d
    assert np.array_equal(g2.pw.alpha, gait.pw.alpha) and g2.eps == 10.0 and g2.degree == 6
    assert not gait.pt.alpha.flags.writeable


def test_gait_rejects_bad_values(gait):
    a = gait.pt.alpha
    with pytest.raises(ValidationError, match="shape"):
        DomainGait(a[:4], 1.0, -0.2, 0.2)
    with pytest.raises(ValidationError, match="differ"):
        DomainGait(a, 1.0, 0.1, 0.1)
    with pytest.raises(ValidationError, match="degree"):
        Gait(DomainGait(a[:, :6], 1.0, -0.2, 0.2), gait.pw)  # degree 5 alpha with the default degree 6
    with pytest.raises(ValidationError, match="eps"):
        Gait(gait.pt, gait.pw, eps=0.0)
    with pytest.raises(ValidationError, match="finite"):
        DomainGait(a, float("nan"), -0.2, 0.2)
    d = gait.to_dict()
    with pytest.raises(ValidationError, match="unknown"):
        Gait.from_dict({**d, "epsilon": 3})
    with pytest.raises(ValidationError, match="outputs"):
        Gait.from_dict({**d, "outputs": list(reversed(d["outputs"]))})
    bad = {**d, "pw": {**d["pw"], "p_minus_m": d["pw"]["p_plus_m"]}}
    with pytest.raises(ValidationError, match=r"\[pw\].*differ"):
        Gait.from_dict(bad)
    bad = {**d, "pt": {**d["pt"], "alpha_rad": d["pt"]["alpha_rad"][:3]}}
    with pytest.raises(ValidationError, match="shape"):
        Gait.from_dict(bad)


# ---------------------------------------------------------------------------------------------------------------
# Outputs


def test_output_maps_follow_the_domains(m):
    pt, pw = output_map(m.full, "pt"), output_map(m.full, "pw")
    assert pt.stance == ("hip_r", "knee_r", "ankle_r") and pt.nonstance == ("hip_l", "knee_l", "ankle_l")
    assert pw.stance == ("hip_l", "knee_l", "ankle_l") and pw.nonstance == ("hip_r", "knee_r", "ankle_r")
    L = m.full.spec.metadata["lengths_m"]
    assert pw.shank_length == pytest.approx(L["shank"], abs=1e-12)
    assert pw.thigh_length == pytest.approx(L["thigh"], abs=1e-12)
    # pt: prosthesis shank (knee→ankle) and residual hip → prosthesis knee
    assert pt.shank_length == pytest.approx(0.42, abs=1e-12)
    assert pt.thigh_length == pytest.approx(L["thigh"], abs=1e-12)  # AMPRO3 knee "auto": where the intact knee is
    assert pt.separable_names == ("hip_velocity", "stance_calf")
    assert pw.separable_names == ("nonstance_knee", "nonstance_ankle")
    left = output_map(variant_models(LEFT).full, "pt")
    assert left.stance == ("hip_l", "knee_l", "ankle_l")
    with pytest.raises(ValidationError, match="knee and ankle"):
        output_map(variant_models("able-hip").full, "pt")
    with pytest.raises(ValidationError, match="domain"):
        output_map(m.full, "stance")


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_linearized_hip_position_is_the_first_order_forward_hip_offset(m, domain):
    """δp_hip = (L_s + L_t) θ_sa − L_t θ_sk must be the first-order forward offset of the hip over the stance
    ankle, with the stance foot flat (exact: L_s sin θ_sa + L_t sin(θ_sa − θ_sk)). At angles of 0.01 rad the
    linearization error is O(θ³) ~ 1e-7 m; a flipped sign or swapped length would be O(θ) ~ 1e-2 m."""
    full = m.full
    om = output_map(full, domain)
    side = stance_side(full, domain)
    rng = np.random.default_rng(3)
    data = full.data()
    for _ in range(5):
        q, _ = random_consistent_state(m, domain, rng)
        q[full.indices(om.stance)] = rng.uniform(-0.01, 0.01, 3)  # small stance-leg angles
        q = _place_stance_foot(full, q, side)
        pin.forwardKinematics(full.model, data, q)
        hip = data.oMi[full.joint_id[om.stance[0]]].translation
        ankle = data.oMi[full.joint_id[om.stance[2]]].translation
        assert abs((hip[0] - ankle[0]) - delta_p_hip(om, full, q)) <= 1e-6


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_gait_state_has_the_requested_output_errors(m, gait, domain):
    """gait_state inverts the output definitions: y and ẏ2 at the state equal the requested offsets, the
    phase is the requested τ, and the state is consistent (stance sole at rest, socket still). Rounding only:
    1e-12."""
    rng = np.random.default_rng(4)
    g = gait.domain(domain)
    om = output_map(m.full, domain)
    for tau in (-0.05, 0.3, 0.9, 1.05):
        dy, dyd = rng.normal(0, 0.05, 6), rng.normal(0, 0.3, 5)
        q, v = gait_state(m, domain, gait, tau, dy, dyd)
        vals = evaluate_outputs(om, g, m.full, q, v)
        assert vals.y == pytest.approx(dy, abs=1e-12)
        assert vals.y_dot[1:] == pytest.approx(dyd, abs=1e-12) and np.isnan(vals.y_dot[0])
        assert vals.phase.tau == pytest.approx(tau, abs=1e-12)
        t = constrained_terms(m.full, q, v, stance_side(m.full, domain))
        assert np.abs(t.J @ v).max() <= 1e-12
        assert np.abs(q[m.full.group("f")]).max() == 0.0


# ---------------------------------------------------------------------------------------------------------------
# Full-system law: closed-loop error dynamics


def _closed_loop_residuals(m, gait, domain, q, v, phase):
    """Apply the full law's u in the independent KKT forward dynamics and return (ẏ1 + ε y1,
    ÿ2 + 2ε ẏ2 + ε² y2) computed from the resulting θ̈ and the outputs' Jacobians."""
    full = m.full
    om = output_map(full, domain)
    g = gait.domain(domain)
    eps = gait.eps
    law = full_system_law(full, q, v, domain, gait, phase=phase)
    qdd, _ = kkt_forward_dynamics(constrained_terms(full, q, v, stance_side(full, domain)), law.u)
    if phase is None:  # τ from the state: τ̈ from the θ̈ that u produced
        tau, td, tdd = phase_from_state(om, g, full, q, v, qdd)
        phase_used = PhaseSignal(tau, td, tdd)
    else:
        phase_used = phase
    vals = evaluate_outputs(om, g, full, q, v, phase_used)
    y1, y2, y2dot = vals.y[0], vals.y[1:], vals.y_dot[1:]
    _, d1, d2 = bezier_derivatives(g.alpha, phase_used.tau)
    y1dot = om.hip_row(full) @ qdd
    y2ddot = om.y2_jacobian(full) @ qdd - (d2 * phase_used.tau_dot ** 2 + d1 * phase_used.tau_ddot)
    return y1dot + eps * y1, y2ddot + 2 * eps * y2dot + eps ** 2 * y2, law


@pytest.mark.parametrize("domain,measured", [("pt", False), ("pw", True), ("pw", False)])
def test_full_law_gives_critically_damped_error_dynamics(m, gait, domain, measured):
    """ẏ1 = −ε y1 and ÿ2 = −2ε ẏ2 − ε² y2 after u drives the KKT dynamics. Terms are O(10–100) rad/s²; the
    law and the KKT solve each round at ~cond(KKT)·ε_mach ~ 1e-12 relative, so 1e-8 is a wide bound that a
    sign error in μ, a missing τ̈ term or a wrong frame (all O(1)) cannot meet."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(8):
        q, v = random_gait_state(m, domain, gait, rng)
        phase = None
        if measured:  # a measured 𝒯 that need not match the state at all
            phase = PhaseSignal(rng.uniform(0, 1), rng.normal(2.5, 0.5), rng.normal(0, 3))
        r1, r2, law = _closed_loop_residuals(m, gait, domain, q, v, phase)
        worst = max(worst, abs(r1), np.abs(r2).max())
        assert np.abs(law.mu).max() > 0.1  # the states are off the gait: the check is not 0 = 0
    assert worst <= 1e-8


def test_pt_law_depends_on_tau_ddot_through_A(m, gait):
    """In pt τ̈ = ∂τ/∂θ θ̈ depends on u. Ignoring that (treating ÿ2ᵈ's τ̈ term as 0) breaks the error dynamics
    by O(1) rad/s², so folding τ̈ into A is what the closed-loop test above verifies."""
    q, v = random_gait_state(m, "pt", gait, np.random.default_rng(5))
    om = output_map(m.full, "pt")
    tau, td, _ = phase_from_state(om, gait.pt, m.full, q, v)
    naive = PhaseSignal(tau, td, 0.0)
    _, r2, _ = _closed_loop_residuals(m, gait, "pt", q, v, None)
    law_naive = full_system_law(m.full, q, v, "pt", gait, phase=naive)
    qdd, _ = kkt_forward_dynamics(law_naive.terms, law_naive.u)
    true_tdd = phase_from_state(om, gait.pt, m.full, q, v, qdd)[2]
    assert abs(true_tdd) > 0.05  # the naive law makes τ̈ ≠ 0 …
    vals = evaluate_outputs(om, gait.pt, m.full, q, v, PhaseSignal(tau, td, true_tdd))
    _, d1, d2 = bezier_derivatives(gait.pt.alpha, tau)
    y2ddot = om.y2_jacobian(m.full) @ qdd - (d2 * td ** 2 + d1 * true_tdd)
    bad = y2ddot + 2 * gait.eps * vals.y_dot[1:] + gait.eps ** 2 * vals.y[1:]
    assert np.abs(bad).max() > 1e-2 and np.abs(r2).max() <= 1e-8  # … and its error dynamics are off


def test_row_scaling_conditions_A(m, gait):
    """cond(A) ~ 5e3–4e4 (m/s² next to rad/s² rows, docs/THEORY.md §Pitfalls 11); row equilibration lowers it
    at least 5× (seen ~20–60×) without changing u (same solution within
    docs/FORMATS.md §Tolerances row 3, 1e-9 N·m)."""
    rng = np.random.default_rng(6)
    for domain in ("pt", "pw"):
        q, v = random_gait_state(m, domain, gait, rng)
        law = full_system_law(m.full, q, v, domain, gait)
        assert law.cond_A > 1e3 and law.cond_A_scaled < law.cond_A / 5
        u_plain = np.linalg.solve(law.A, -(law.L_f - law.desired - law.mu))
        assert np.abs(u_plain - law.u).max() <= BOUND_THEOREM_NM


# ---------------------------------------------------------------------------------------------------------------
# Theorems 1 and 2


@pytest.mark.parametrize("variant", [DEFAULT, LEFT])
def test_theorems_1_and_2_hold_in_both_domains(variant):
    """docs/FORMATS.md §Tolerances row 3: u_s(x) = u_ssc(x) (Theorem 1) and u_s(x) = ū_s(T(x)) (Theorem 2) to
    ≤ 1e-9 N·m on random consistent states near the gait, both domains (seen: ~1e-12)."""
    mm = variant_models(variant)
    g = walking_gait(mm.full)
    r = theorem_report(mm, g, n_states=15, seed=2)
    assert max(r.theorem1_max_abs_Nm.values()) <= BOUND_THEOREM_NM, r
    assert max(r.theorem2_max_abs_Nm.values()) <= BOUND_THEOREM_NM, r
    assert max(r.theorem_mode_max_abs_Nm.values()) <= BOUND_THEOREM_NM, r
    assert theorem1_max_abs_Nm(mm, g, n_states=4, seed=3) <= BOUND_THEOREM_NM
    assert theorem2_max_abs_Nm(mm, g, n_states=4, seed=3) <= BOUND_THEOREM_NM


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_theorems_hold_far_from_the_gait_too(m, gait, domain):
    """Gait-independent random states (torques up to ~1e4 N·m): the identities are algebraic, so the same
    1e-9 N·m bound holds (seen ≤ 6e-11)."""
    rng = np.random.default_rng(8)
    om = output_map(m.full, domain)
    for _ in range(10):
        q, v = random_consistent_state(m, domain, rng)
        law = full_system_law(m.full, q, v, domain, gait)
        phase = None
        if domain == "pw":
            tau, td, tdd = phase_from_state(om, gait.pw, m.full, q, v, law.qdd)
            phase = PhaseSignal(tau, td, tdd)
            law = full_system_law(m.full, q, v, domain, gait, phase=phase)
        X = subsystem_inputs_from_full(m.full, q, v, law.F_f_world)
        assert np.abs(subsystem_law(m.sub, om, gait, X, phase).u_bar - law.u_s).max() <= BOUND_THEOREM_NM
        assert np.abs(separable_form_law(m.full, q, v, domain, gait, law.F, phase) - law.u_s).max() \
            <= BOUND_THEOREM_NM


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_theorem_checks_are_not_vacuous(m, gait, domain):
    """The subsystem law at a wrong socket wrench, or the separable form at a wrong constraint wrench, misses
    u_s by far more than the bound: the identities carry information."""
    q, v = random_gait_state(m, domain, gait, np.random.default_rng(9))
    om = output_map(m.full, domain)
    law = full_system_law(m.full, q, v, domain, gait)
    phase = None
    if domain == "pw":
        tau, td, tdd = phase_from_state(om, gait.pw, m.full, q, v, law.qdd)
        phase = PhaseSignal(tau, td, tdd)
    X_wrong = subsystem_inputs_from_full(m.full, q, v, law.F_f_world * 1.05)
    assert np.abs(subsystem_law(m.sub, om, gait, X_wrong, phase).u_bar - law.u_s).max() > 0.1
    F_at_zero = law.terms.lambda_f  # the constraint wrench of u = 0, not of u(x)
    assert np.abs(separable_form_law(m.full, q, v, domain, gait, F_at_zero, phase) - law.u_s).max() > 0.1


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_subsystem_dynamics_reproduce_the_full_prosthesis_motion(m, gait, domain):
    """Condition (T2) numerically: the subsystem's free-base dynamics, driven by the full system's F_f and u_s,
    give the full system's θ̈_s and the socket's classical acceleration, and in pt its eliminated foot reaction
    equals the full system's (rounding: 1e-9 in rad/s², m/s², N)."""
    rng = np.random.default_rng(10)
    full, sub = m.full, m.sub
    for _ in range(4):
        q, v = random_gait_state(m, domain, gait, rng)
        law = full_system_law(full, q, v, domain, gait)
        qdd, F = kkt_forward_dynamics(law.terms, law.u)
        X = subsystem_inputs_from_full(full, q, v, law.F_f_world)
        st = subsystem_terms(sub, X.q_bar, X.v_bar, stance=(domain == "pt"))
        qbdd = st.qdd(law.u_s, X.F_f)
        qbdd_kkt, Fbar = subsystem_kkt_forward_dynamics(st, law.u_s, X.F_f)
        acc = socket_kinematics(full, q, v, qdd).acceleration[0]
        assert np.abs(qbdd[3:] - qdd[full.group("s")]).max() <= 1e-9
        assert np.abs(qbdd[:3] - acc).max() <= 1e-9
        assert np.abs(qbdd - qbdd_kkt).max() <= 1e-9
        if domain == "pt":
            assert np.abs(st.foot_reaction(law.u_s, X.F_f) - F[:3]).max() <= 1e-8  # forces ~1e2–1e3 N
            assert np.abs(Fbar - F[:3]).max() <= 1e-8


# ---------------------------------------------------------------------------------------------------------------
# Closing the F_f–u loop


@pytest.mark.parametrize("domain,measured", [("pt", False), ("pw", False), ("pw", True)])
def test_theorem_mode_closes_the_loop_exactly(m, gait, domain, measured):
    """u_r, ū_s, F_f (and τ̈) from one linear solve equal the full-system law
    (docs/FORMATS.md §Tolerances row 3: 1e-9 N·m; in pt the F_f–ū loop gain has an eigenvalue ≈ 0.995, which
    amplifies rounding ~200×: seen ≤ 1.2e-10); F_f is what the full dynamics produce under that u, and in pw
    τ̈ is the one the motion produces."""
    rng = np.random.default_rng(12)
    full = m.full
    om = output_map(full, domain)
    for _ in range(6):
        q, v = random_gait_state(m, domain, gait, rng)
        T = PhaseSignal(rng.uniform(0, 1), 2.5, rng.normal(0, 3)) if measured else None
        tm = theorem_mode_inputs(m, q, v, domain, gait, T)
        assert tm.max_abs_diff_Nm <= BOUND_THEOREM_NM
        law = full_system_law(full, q, v, domain, gait, phase=T)
        assert np.abs(tm.u - law.u).max() <= BOUND_THEOREM_NM
        assert np.abs(tm.F_f - law.F_f_world).max() <= 1e-8  # N; forces ~1e2–1e3 N
        qdd, _ = kkt_forward_dynamics(law.terms, tm.u)
        if domain == "pw" and not measured:
            assert tm.tau_ddot == pytest.approx(phase_from_state(om, gait.pw, full, q, v, qdd)[2], abs=1e-9)
        if measured:
            assert tm.tau_ddot == T.tau_ddot
        if domain == "pt":
            assert np.isnan(tm.tau_ddot)


# ---------------------------------------------------------------------------------------------------------------
# The subsystem law knows nothing of the human


def test_subsystem_law_is_unchanged_by_the_human_model(m, gait):
    """Every human segment mass and inertia × 1.38: the subsystem (built from the scaled full model) is the
    same prosthesis, and at fixed 𝒳 its law returns the same ū to the last bit. The full system's prosthesis
    torques at the same state change by newton-metres in pt (the human matters there, through the foot load
    and F_f), and Theorem 2 / the closed loop still hold for the heavier model with its own F_f."""
    scaled_full = build(m.full.spec.with_scaled_human(1.38))
    heavy = SystemModels(full=scaled_full, sub=build(subsystem_spec(scaled_full.spec)))
    assert heavy.sub.names == m.sub.names == ("socket_world_x", "socket_world_y", "socket_world_rz", "knee_r",
                                              "ankle_r")
    rng = np.random.default_rng(13)
    for domain in ("pt", "pw"):
        om = output_map(m.full, domain)
        om_heavy = output_map(heavy.full, domain)
        assert om_heavy == om  # output constants are geometry, not mass
        q, v = random_gait_state(m, domain, gait, rng)
        law = full_system_law(m.full, q, v, domain, gait)
        law_heavy = full_system_law(heavy.full, q, v, domain, gait)
        # Both laws prescribe the same θ̈ (fully actuated: θ̈ is fixed by the outputs and the constraints).
        assert np.abs(law_heavy.qdd - law.qdd).max() <= 1e-9
        if domain == "pt":  # the heavier human loads the prosthesis foot differently: F_f and u_s change
            assert np.abs(law_heavy.u_s - law.u_s).max() > 1.0
            assert np.abs(law_heavy.F_f_world - law.F_f_world).max() > 10.0
        else:  # a swinging prosthesis with prescribed motion carries no other load: F_f and u_s do not change
            assert np.abs(law_heavy.u_s - law.u_s).max() <= BOUND_THEOREM_NM
        phase = None if domain == "pt" else PhaseSignal(0.4, 2.5, 1.0)
        X = subsystem_inputs_from_full(m.full, q, v, law.F_f_world)
        u1 = subsystem_law(m.sub, om, gait, X, phase).u_bar
        u2 = subsystem_law(heavy.sub, om_heavy, gait, X, phase).u_bar
        assert np.array_equal(u1, u2)
        tm = theorem_mode_inputs(heavy, q, v, domain, gait)
        assert tm.max_abs_diff_Nm <= BOUND_THEOREM_NM


def test_subsystem_law_affine_form_and_inputs(m, gait):
    """ū = c + K_F F_f + k_τ τ̈ exactly (the law is affine in F_f and τ̈: 1e-10 N·m at F_f ~1e3 N)."""
    rng = np.random.default_rng(14)
    q, v = random_gait_state(m, "pw", gait, rng)
    om = output_map(m.full, "pw")
    X = subsystem_inputs_from_full(m.full, q, v, rng.normal(0, 300, 3))
    T = PhaseSignal(0.5, 2.4, -1.5)
    sl = subsystem_law(m.sub, om, gait, X, T)
    F2 = rng.normal(0, 300, 3)
    X2 = SubsystemInputs(X.socket_pose, X.socket_velocity, X.q_s, X.v_s, F2)
    direct = subsystem_law(m.sub, om, gait, X2, PhaseSignal(0.5, 2.4, 4.0)).u_bar
    assert np.abs(sl.at(F2, 4.0) - direct).max() <= 1e-10
    assert np.abs(sl.k_tau).max() > 0.0
    sl_pt = subsystem_law(m.sub, output_map(m.full, "pt"), gait, X)
    assert np.all(sl_pt.k_tau == 0.0) and sl_pt.F_bar.shape == (3,)


def test_bad_inputs_raise_validation_errors(m, gait):
    q, v = random_gait_state(m, "pw", gait, np.random.default_rng(15))
    om = output_map(m.full, "pw")
    X = subsystem_inputs_from_full(m.full, q, v, np.zeros(3))
    with pytest.raises(ValidationError, match="measured phase"):
        subsystem_law(m.sub, om, gait, X)
    with pytest.raises(ValidationError, match="𝒯"):
        separable_form_law(m.full, q, v, "pw", gait, np.zeros(6))  # τ_pw from the human leg is not separable
    with pytest.raises(ValidationError, match="domain"):
        full_system_law(m.full, q, v, "swing", gait)
    with pytest.raises(ValidationError, match="shape"):
        full_system_law(m.full, q[:10], v, "pt", gait)
    with pytest.raises(ValidationError, match="F_f"):
        SubsystemInputs(X.socket_pose, X.socket_velocity, X.q_s, X.v_s, np.zeros(2))
    with pytest.raises(ValidationError, match="finite"):
        PhaseSignal(np.nan, 0.0, 0.0)
