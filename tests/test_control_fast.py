"""The controllers' fast internal path (:class:`mocap_id.control.workspace.ControlWorkspace`, used by runs 1 and 2)
against the public, validated laws (:func:`full_system_law`, :func:`theorem_mode_inputs`), with and without the
flow's context, and its per-model caches (nominal model vs the paper's Model 2).

Tolerance (docs/FORMATS.md §Tolerances row 3 is the physical bound, ≤ 1e-9 N·m): the two paths do the same
algebra in a different order (``computeAllTerms`` vs ``crba``/``nonLinearEffects``, one product association,
no condition numbers), so they differ by rounding amplified by cond(A) ≲ 1e4: ~1e-16 · 1e4 · max|u|. Measured
≤ 5e-14 · max|u| (8.7e-11 N·m at |u| ≈ 2e3 N·m on the random states below, which carry large output errors);
bound 1e-12 · max|u|, and never above the 1e-9 N·m of docs/FORMATS.md §Tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest

from mocap_id.control.affine import affine_dynamics
from mocap_id.control.bezier import BezierDerivatives, bernstein_basis, bezier_derivatives
from mocap_id.control.full_system import full_system_law
from mocap_id.control.states import stance_side
from mocap_id.control.theorem_mode import theorem_mode_inputs
from mocap_id.control.theorems import BOUND_THEOREM_NM, random_gait_state
from mocap_id.control.workspace import ControlWorkspace
from mocap_id.dynamics.constrained import constrained_terms
from mocap_id.simulate.domains import Anchor, DomainFlow, anchor_at, domain
from mocap_id.simulate.runs import FullSystemController, TheoremModeController, model2

REL = 1e-12
N_STATES = 8


@pytest.fixture(scope="module")
def gait(optimized_gait):
    return optimized_gait


def _close(u, ref):
    err = float(np.abs(np.asarray(u) - np.asarray(ref)).max())
    bound = min(REL * max(1.0, float(np.abs(ref).max())), BOUND_THEOREM_NM)
    return err <= bound, (err, bound)


@pytest.mark.parametrize("name", ["pt", "pw"])
def test_fast_path_equals_validated_laws_on_random_states(models, gait, name):
    rng = np.random.default_rng(11)
    d = domain(models, name)
    run1, run2 = FullSystemController(models, gait), TheoremModeController(models, gait)
    for _ in range(N_STATES):
        q, v = random_gait_state(models, name, gait, rng)
        ref1 = full_system_law(models.full, q, v, name, gait).u
        ref2 = theorem_mode_inputs(models, q, v, name, gait)
        ok, info = _close(run1(0.0, q, v, d), ref1)
        assert ok, info
        ok, info = _close(run2(0.0, q, v, d), ref2.u)
        assert ok, info
        # the logged theorem difference is the validated one to the same rounding
        assert abs(run2.log[-1][2] - ref2.max_abs_diff_Nm) <= REL * float(np.abs(ref2.u).max())
        # and the controllers' validated entry points are the public functions
        np.testing.assert_array_equal(run1.validated(0.0, q, v, d), ref1)
        np.testing.assert_array_equal(run2.validated(0.0, q, v, d), ref2.u)


@pytest.mark.parametrize("name", ["pt", "pw"])
def test_context_path_ignores_the_baumgarte_term(models, gait, name):
    """With the flow's context the controllers reuse its KKT factorization but its Baumgarte-free columns: an
    anchor 2 mm / 5 mrad off the state (h ≠ 0, so the flow's own drift differs) leaves u unchanged."""
    rng = np.random.default_rng(5)
    d = domain(models, name)
    run1, run2 = FullSystemController(models, gait), TheoremModeController(models, gait)
    for _ in range(N_STATES // 2):
        q, v = random_gait_state(models, name, gait, rng)
        a = anchor_at(models, d, q)
        off = Anchor(a.x + 2e-3, a.y - 2e-3, a.angle + 5e-3)
        ctx = DomainFlow(models, d, off, baumgarte=10.0).context(0.0, q, v)
        assert np.abs(ctx.qdd_0 - ctx.qdd_free).max() > 1e-3  # the Baumgarte term is really there
        for ctrl, ref in ((run1, full_system_law(models.full, q, v, name, gait).u),
                          (run2, theorem_mode_inputs(models, q, v, name, gait).u)):
            u_ctx = ctrl(0.0, q, v, d, context=ctx)
            ok, info = _close(u_ctx, ref)
            assert ok, info
            ok, info = _close(u_ctx, ctrl(0.0, q, v, d, context=None))
            assert ok, info


@pytest.mark.parametrize("name", ["pt", "pw"])
def test_flow_context_free_columns_are_eq17_without_baumgarte(models, gait, name):
    rng = np.random.default_rng(2)
    d = domain(models, name)
    q, v = random_gait_state(models, name, gait, rng)
    a = anchor_at(models, d, q)
    ctx = DomainFlow(models, d, Anchor(a.x + 1e-3, a.y, a.angle)).context(0.0, q, v)
    a0, G, F0, F_G = affine_dynamics(constrained_terms(models.full, q, v, stance_side(models.full, name)))
    S = ctx.kkt_free
    n = models.full.nv
    for got, ref in ((S[:n, 0], a0), (S[:n, 1:], G), (S[n:, 0], F0), (S[n:, 1:], F_G)):
        # KKT solution of the same system built by two Pinocchio call paths; ~1e-13 relative seen
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * max(1.0, float(np.abs(ref).max())))
    np.testing.assert_array_equal(ctx.qdd_free, S[:n, 0])
    np.testing.assert_array_equal(ctx.qdd_u, S[:n, 1:])


def test_workspaces_do_not_leak_between_nominal_model_and_model2(models, gait):
    m2, factor = model2(models)
    assert factor > 1.2
    rng = np.random.default_rng(3)
    for name in ("pt", "pw"):
        d = domain(models, name)
        q, v = random_gait_state(models, name, gait, rng)
        nom, heavy = TheoremModeController(models, gait), TheoremModeController(m2, gait)
        f_nom, f_heavy = FullSystemController(models, gait), FullSystemController(m2, gait)
        # interleaved: each controller's workspace stays its own
        outs = [(nom(0, q, v, d), models, "theorem"), (heavy(0, q, v, d), m2, "theorem"),
                (f_nom(0, q, v, d), models, "full"), (f_heavy(0, q, v, d), m2, "full"),
                (nom(0, q, v, d), models, "theorem")]
        for u, ms, kind in outs:
            ref = (theorem_mode_inputs(ms, q, v, name, gait).u if kind == "theorem"
                   else full_system_law(ms.full, q, v, name, gait).u)
            ok, info = _close(u, ref)
            assert ok, (name, kind, info)
        assert np.abs(outs[0][0] - outs[1][0]).max() > 1.0  # 24.9 kg heavier human: different torques
        assert heavy.workspace(name).models is m2 and nom.workspace(name).models is models
        # a workspace computes the law of the model set it was built for (so it must never be shared): the
        # nominal workspace at this state gives the nominal torques, not Model 2's
        u_wrong = ControlWorkspace(models, name, gait).theorem_mode(q, v)[0]
        assert np.abs(u_wrong - outs[1][0]).max() > 1.0


def test_bezier_derivatives_fast_evaluator_matches_basis_route(gait):
    alpha = gait.domain("pt").alpha
    M = alpha.shape[1] - 1
    ev = BezierDerivatives(alpha)
    for tau in (-0.1, 0.0, 0.37, 1.0, 1.1):
        got = ev.at(tau)
        pub = bezier_derivatives(alpha, tau)
        for r in range(3):
            ref = bernstein_basis(tau, M, r) @ alpha.T
            scale = max(1.0, float(np.abs(ref).max()))
            np.testing.assert_allclose(got[r], ref, rtol=0, atol=1e-13 * scale)
            np.testing.assert_allclose(pub[r], ref, rtol=0, atol=1e-13 * scale)
    # 1-D α and array τ keep their shapes
    y, d1, d2 = bezier_derivatives(alpha[0], np.array([0.2, 0.4]))
    assert y.shape == d1.shape == d2.shape == (2,)
    assert np.shape(bezier_derivatives(alpha[0], 0.3)[0]) == ()


def test_per_model_caches_are_per_model_object(models):
    """output_map and the socket angle row are cached against the model object: Model 2 gets its own entries
    (equal in value here, since Model 2 only scales masses), and each equals a fresh build."""
    from mocap_id.control.outputs import _output_map, output_map
    from mocap_id.dynamics.inverse import socket_angle_row, socket_kinematics

    m2, _ = model2(models)
    for name in ("pt", "pw"):
        a, b = output_map(models.full, name), output_map(m2.full, name)
        assert a is output_map(models.full, name) and b is output_map(m2.full, name) and a is not b
        assert a == _output_map(models.full, name) and b == _output_map(m2.full, name)
    th0, row = socket_angle_row(m2.full)
    assert socket_angle_row(m2.full)[1] is row and socket_angle_row(models.full)[1] is not row
    rng = np.random.default_rng(0)
    q = rng.normal(0.0, 0.5, (1, m2.full.nv))
    z = np.zeros_like(q)
    assert th0 + q[0] @ row == pytest.approx(socket_kinematics(m2.full, q, z, z).pose[0, 2], abs=1e-14)
