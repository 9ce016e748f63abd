"""The zero-dynamics manifold evaluation (mocap_id.control.manifold) against the per-state machinery it replaces:
gait_state for (q, v), the KKT forward dynamics for (a, λ), and the outputs themselves."""

import numpy as np
import pytest

from mocap_id.control.manifold import manifold_trajectory
from mocap_id.control.outputs import evaluate_outputs, output_map
from mocap_id.control.states import gait_state
from mocap_id.dynamics.constrained import constrained_terms, kkt_forward_dynamics


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_manifold_states_match_gait_state_and_forward_dynamics(models, fitted_gait, domain):
    tau = np.linspace(-0.1, 1.1, 13)  # outside [0, 1] too: τ is never clamped
    tr = manifold_trajectory(models, fitted_gait, domain, tau)
    full = models.full
    om = output_map(full, domain)
    for k, t in enumerate(tau):
        q, v = gait_state(models, domain, fitted_gait, t)
        # same formulas, different order of operations: rounding of ~1 m lever arms
        np.testing.assert_allclose(tr.q[k], q, atol=1e-12)
        np.testing.assert_allclose(tr.v[k], v, atol=1e-12)
        terms = constrained_terms(full, tr.q[k], tr.v[k], tr.stance_side)
        a, lam = kkt_forward_dynamics(terms, tr.u[k])
        # the torques from inverse dynamics drive the constrained forward dynamics to exactly the manifold's
        # acceleration; the solved stance wrench is the KKT multiplier (N, rounding of ~1e3 N forces)
        np.testing.assert_allclose(a, tr.a[k], atol=1e-10)
        np.testing.assert_allclose(lam[:3], tr.ground_sole[k], atol=1e-8)
        ov = evaluate_outputs(om, fitted_gait.domain(domain), full, tr.q[k], tr.v[k])
        assert np.max(np.abs(ov.y)) < 1e-12 and np.max(np.abs(ov.y_dot[1:])) < 1e-12
    # base rows of the inverse dynamics vanish (the stance wrench is solved from them)
    assert np.max(np.abs(tr.tau_gen[:, :3])) < 1e-9
    # the stance sole stays put, flat, at the origin
    assert np.allclose(tr.heel_x, tr.heel_x[0]) and np.allclose(tr.toe_x, tr.toe_x[0])
    g = fitted_gait.domain(domain)
    np.testing.assert_allclose(tr.time, tau * g.phase_span / g.v_hip)


def test_centre_of_pressure_is_the_sole_moment_over_the_normal_force(models, fitted_gait):
    tr = manifold_trajectory(models, fitted_gait, "pt", np.linspace(0.2, 0.8, 5))
    Fx, Fy, M = tr.ground_sole.T
    np.testing.assert_allclose(tr.cop_x, 0.0 + M / Fy, atol=1e-12)


def test_batched_manifold_trajectories_equal_the_single_ones(models, fitted_gait):
    """manifold_trajectories (all gaits in one vectorized pass, what the optimizer's Jacobian uses) gives each
    gait's manifold_trajectory."""
    from dataclasses import replace

    from mocap_id.control.manifold import manifold_trajectories

    tau = np.linspace(0.0, 1.0, 7)
    g = fitted_gait.pt
    gs = [replace(g, alpha=g.alpha + 0.01 * k, p_plus=g.p_plus + 0.002 * k, v_hip=g.v_hip + 0.05 * k)
          for k in range(3)]
    for tr, gk in zip(manifold_trajectories(models, gs, "pt", tau), gs):
        ref = manifold_trajectory(models, gk, "pt", tau)
        for name in ("q", "v", "a", "tau_gen", "ground_sole", "socket_world", "swing_points", "time"):
            # rounding of the batched Bernstein evaluation (einsum vs matrix product): ~1e-12 of |u| ~ 100 N·m
            np.testing.assert_allclose(getattr(tr, name), getattr(ref, name), rtol=0, atol=1e-9)
