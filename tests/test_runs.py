"""Closed-loop runs 1 (full-system law) and 2 (human law + separable ū_s, loop closed exactly) on the gait fitted
to Gait.c3d (issue 4 item 5): completion, the pointwise theorem bound (docs/FORMATS.md §Tolerances row 3),
run 1 vs run 2 states, the ε decay of the output errors, and the contact / torque-limit report of a fitted
flat-foot gait."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_id.control import BOUND_THEOREM_NM, evaluate_outputs, output_map
from mocap_id.simulate.runs import TORQUE_LIMIT_NM, run, state_difference

STEPS = 4
# Integrator: simulate's defaults, DOP853 with rtol 1e-8, atol 1e-10. The two runs' right-hand sides agree to
# ~1e-12 relative (the same algebra closed two ways), so their states differ only by how rounding moves the
# adaptive steps: bounded by the accumulated local error, ~rtol·|x| (|x| ≲ 10 rad/s) per step over a few hundred
# steps. Measured 7.5e-9; bound 1e-6.
RTOL = 1e-8
STATE_BOUND = 1e-6
# Output decay: y1(t) = y1(0)e^{−εt}, y2(t) = y2(0)(1 + εt)e^{−εt} (ẏ2(0) = 0) hold exactly in closed loop,
# so the recorded outputs differ from them by integration error only: rtol·|y| ≈ 1e-8 · 0.05 = 5e-10; measured
# ≤ 1e-12. Bound 1e-9. Using ε − 1 instead changes the curves by > 1e-3.
DECAY_BOUND = 1e-9


@pytest.fixture(scope="module")
def gait(fitted_gait):
    return fitted_gait


@pytest.fixture(scope="module")
def run1(models, gait):
    return run(models, gait, "full", steps=STEPS, rtol=RTOL)


@pytest.fixture(scope="module")
def run2(models, gait):
    return run(models, gait, "theorem", steps=STEPS, rtol=RTOL)


def test_run1_completes_its_steps(run1):
    assert run1.sim.status == "completed", run1.sim.message
    assert run1.steps_completed == STEPS
    assert [s.domain for s in run1.summaries] == ["pt", "pw", "pt", "pw"]
    assert all(0.2 < s.duration < 1.0 for s in run1.summaries)
    assert 0.6 < run1.summaries[0].length < 0.8  # the fitted ~0.7 m step
    assert run1.sim.max_drift < 1e-8


def test_run2_theorem_difference_is_pointwise_tiny(run2):
    assert run2.sim.status == "completed", run2.sim.message
    log = run2.theorem_log
    assert log.shape[0] >= run2.sim.n_evaluations  # every evaluation (integrator and recorder) is logged
    assert set(run2.theorem_log_domains) == {"pt", "pw"}
    assert run2.theorem_max_abs_Nm <= BOUND_THEOREM_NM
    assert _torques_are_large(run2)  # not vacuous: the torques compared are hundreds of N·m


def _torques_are_large(r) -> bool:
    return max(r.max_abs_torque().values()) > 100.0


def test_runs_1_and_2_agree_to_the_integrator_tolerance(run1, run2):
    diff = state_difference(run1.sim, run2.sim)
    assert set(diff) == {"pt", "pw"}
    assert max(diff.values()) <= STATE_BOUND, diff
    for a, b in zip(run1.sim.steps, run2.sim.steps):
        assert abs(a.t_end - b.t_end) < 1e-6


@pytest.mark.parametrize("domain", ["pt", "pw"])
def test_output_errors_decay_at_rate_eps(models, gait, domain):
    dy = np.array([0.05, 0.02, -0.03, 0.03, 0.05, -0.04])
    r = run(models, gait, "full", steps=1, domain0=domain, tau0=0.1, y_offset=dy, rtol=RTOL)
    s = r.sim.steps[0]
    assert s.end == "touchdown"
    om = output_map(models.full, domain)
    Y = np.array([evaluate_outputs(om, gait.domain(domain), models.full, q, v).y for q, v in zip(s.q, s.v)])
    t = s.t - s.t[0]

    def law(e):
        return np.column_stack([dy[0] * np.exp(-e * t)] + [dy[k] * (1 + e * t) * np.exp(-e * t) for k in range(1, 6)])

    assert t[-1] > 0.3
    assert np.abs(Y - law(gait.eps)).max() <= DECAY_BOUND
    assert np.abs(Y - law(gait.eps - 1.0)).max() > 1e-3


def test_the_fitted_flat_foot_gait_violates_contact_validity_and_says_so(run1):
    v = run1.contact_violations()
    # docs/THEORY.md §Pitfalls 9: a constant hip-velocity target on a flat foot drives the CoP out of the sole
    assert v["n_cop_outside"] > 0
    total = sum(s.contact.n_cop_outside for s in run1.sim.steps)
    assert v["n_cop_outside"] == total
    over = run1.torque_exceedances()
    assert set(over) == {"hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r"}
    assert over["ankle_r"] == sum(int(np.count_nonzero(np.abs(s.u[:, -1]) > TORQUE_LIMIT_NM))
                                  for s in run1.sim.steps)


def test_impact_jumps_are_reported(run1):
    s0 = run1.summaries[0]
    # q⁺ = q⁻ and the fit's start values equal the previous touchdown: y2 continuous at the first impact
    assert np.abs(s0.y2_jump).max() < 1e-9
    # not impact invariant: the plastic impact changes the velocities (|ẏ2| jumps of rad/s)
    assert np.abs(s0.y2_dot_jump).max() > 0.5


# Model 2 (docs/THEORY.md §Simulation; paper Fig. 6): the human 24.9 kg heavier, the human law on Model 2's
# true dynamics, ū_s from the unchanged subsystem model. Inside every domain the prosthesis outputs follow the
# closed-loop ε law from their post-impact values to integration error (same bound as the decay test, measured
# ≤ 2e-10 in both models, the 4th step's larger values included); their RMS over the run stays at Model 1's
# level (measured within 25 % per output, the difference coming from the human-dependent impact transients,
# not from ū_s).
def test_model2_prosthesis_tracking_stays_at_model1_level(models, gait, run2):
    from mocap_id.simulate.runs import human_mass, model2, separable_tracking

    m2, factor = model2(models)
    assert factor == pytest.approx((human_mass(models) + 24.9) / human_mass(models))
    assert human_mass(m2) == pytest.approx(human_mass(models) + 24.9)
    assert m2.sub is models.sub  # ū_s sees the same subsystem model
    r2 = run(m2, gait, "theorem", steps=STEPS, rtol=RTOL)
    assert r2.sim.status == "completed", r2.sim.message
    assert r2.theorem_max_abs_Nm <= BOUND_THEOREM_NM
    t1 = separable_tracking(models, gait, run2.sim)
    t2 = separable_tracking(m2, gait, r2.sim)
    assert t1.max_law_deviation <= 1e-9 and t2.max_law_deviation <= 1e-9
    for d in ("pt", "pw"):
        a, b = t1.rms_by_domain()[d], t2.rms_by_domain()[d]
        assert np.all(b <= 1.25 * a + 1e-3), (d, a, b)
    # not vacuous: Model 2 really is different physics (same initial state, different human torques)
    np.testing.assert_array_equal(r2.x0, run2.x0)
    assert np.abs(r2.sim.steps[0].u[0, :4] - run2.sim.steps[0].u[0, :4]).max() > 10.0


# Run 3 (paper Fig. 5): the prosthesis subsystem alone, integrated from run 1's state at each step start under
# ū_s, driven by run 1's recorded socket signals, F_f and 𝒯 (dense output). Both integrations use rtol 1e-8 /
# atol 1e-10 on the same smooth solution, so the subsystem states agree to the integrators' accumulated error:
# measured 4.3e-11 (pt) and 7.5e-12 (pw) on states of magnitude ≤ 10; bound 1e-7 (atol · 1e3 steps).
REPLAY_BOUND = 1e-7


def test_subsystem_alone_reproduces_run1(models, gait, run1):
    from mocap_id.simulate.runs import replay_subsystem

    rr = replay_subsystem(models, gait, run1, steps=2, rtol=RTOL)
    assert rr.domains == ("pt", "pw")
    assert set(rr.max_abs_diff) == {"pt", "pw"}
    assert max(rr.max_abs_diff.values()) <= REPLAY_BOUND, rr.max_abs_diff
    for xs, xr, s in zip(rr.x_sub, rr.x_ref, run1.sim.steps):
        assert xs.shape == (s.t.size, 10) and xr.shape == xs.shape
        assert np.ptp(xr[:, 3]) > 0.1  # the prosthesis knee really moves (rad): not a trivial comparison
