"""Realistic (sampled-sensor) mode of the prosthesis controller (issue 4 item 3): ū_s digital at f_s with a
zero-order hold and a load cell / phase signal one sample late, the human law continuous. Checks: the hold is
exact between samples and the integration pieces end on the sample grid; u_r is the continuous full-system law;
in pw the held torque approaches theorem mode as f_s grows, within a bound from the loop gain; in pt the
one-sample loop has a gain ≈ 1 (why the realistic mode there needs a much higher rate)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from mocap_id.control.affine import _input_split
from mocap_id.control.full_system import full_system_law
from mocap_id.control.states import gait_state
from mocap_id.simulate.domains import DomainFlow, anchor_at, domain
from mocap_id.simulate.runs import run
from mocap_id.simulate.sensors import SampledSensorController, compare_to_theorem, run_sampled

# RK45: the sample intervals (0.5–4 ms) are one or two steps each, and 6 evaluations a step instead of DOP853's
# 12 (+3 for its dense output) keep the file short; rtol stays 1e-8.
SIM = {"method": "RK45", "rtol": 1e-8, "atol": 1e-10}
# pw from τ = 0, integrated for HORIZON s (no touchdown: the run ends with "step_timeout", which is what a fixed
# horizon means here; the theorem-mode reference gets the same horizon).
HORIZON = 0.1
RATES = (250.0, 500.0, 1000.0, 2000.0)


@pytest.fixture(scope="module")
def gait(fitted_gait):
    return fitted_gait


@pytest.fixture(scope="module")
def reference(models, gait):
    return run(models, gait, "theorem", steps=1, domain0="pw", max_step_time=HORIZON, **SIM)


@pytest.fixture(scope="module")
def sampled(models, gait):
    return {r: run_sampled(models, gait, r, 1, domain0="pw", max_step_time=HORIZON, **SIM) for r in RATES}


def test_prosthesis_torque_is_held_between_samples(models, gait):
    rate = 500.0
    T = 1.0 / rate
    sr = run_sampled(models, gait, rate, 1, domain0="pw", max_step_time=0.02, output_dt=T / 7, **SIM)
    step = sr.run.sim.steps[0]
    _, pos_s = _input_split(models.full)
    ts = sr.t_samples
    assert np.allclose(ts, ts[0] + T * np.arange(ts.size), rtol=0, atol=1e-12)  # one clock
    k = np.searchsorted(ts, step.t + 1e-12, side="right") - 1
    held = sr.u_s_bar[k]
    # the recorded (replayed) prosthesis torque is the held value at every output sample, bit for bit
    assert np.array_equal(step.u[:, pos_s], held)
    assert np.all(np.bincount(k) >= 6)  # several output samples inside every interval: the hold is observed
    assert np.min(np.max(np.abs(np.diff(sr.u_s_bar, axis=0)), axis=1)) > 1e-6  # and it does change at t_k
    # every solve_ivp piece lies inside one sample interval (the hold never sits inside an adaptive step)
    for seg in step.segments:
        i = np.searchsorted(ts, seg.t[0] + 1e-12, side="right") - 1
        assert seg.t[-1] <= ts[i] + T + 1e-12


def test_human_torques_are_the_continuous_law(models, gait, sampled):
    sr = sampled[500.0]
    step = sr.run.sim.steps[0]
    pos_r, _ = _input_split(models.full)
    ur = np.array([full_system_law(models.full, q, v, "pw", gait).u_r for q, v in zip(step.q, step.v)])
    # the controller evaluates the law on the flow's constrained terms, whose constraint bias carries the
    # Baumgarte terms (ω² h + 2ω J q̇ at the run's drift ≲ 1e-10): measured ≲ 1e-8 N·m; bound 1e-6 N·m against
    # torques of tens of N·m
    assert np.max(np.abs(step.u[:, pos_r] - ur)) < 1e-6
    assert np.max(np.abs(ur)) > 10.0


def test_realistic_mode_approaches_theorem_mode(models, gait, reference, sampled):
    du = [compare_to_theorem(models, gait, sampled[r], reference)["pw"] for r in RATES]
    assert all(b < a for a, b in pairwise(du)), du  # monotone in the rate
    # Bound: per sample the loop maps the error e → L e (ρ(L) = ρ ≤ ~0.9 in pw) while the exact torque moves by
    # |u̇*| T, so the fresh torque lags by ≈ |u̇*| T ρ/(1 − ρ) and the held one by |u̇*| T more: |Δu| ≲ |u̇*| T/(1 − ρ).
    # |u̇*| from the reference run's recorded torques (finite differences); ×2 for the state difference the lag
    # itself causes.
    s = reference.sim.steps[0]
    _, pos_s = _input_split(models.full)
    udot = np.max(np.abs(np.diff(s.u[:, pos_s], axis=0)) / np.diff(s.t)[:, None])
    rho = max(np.max(sampled[r].loop_gain) for r in RATES)
    assert rho < 0.95
    bound = 2.0 * udot / RATES[-1] / (1.0 - rho)
    assert du[-1] < bound, (du, bound)
    assert du[0] / du[-1] > 4.0  # roughly first order in T (8× the rate)
    for r in RATES:
        assert sampled[r].run.sim.status == "step_timeout"  # ran the whole horizon, no blow-up


def test_pt_loop_gain_is_near_one(models, gait):
    # In pt the prosthesis is a closed chain between the ground and the (≈ 15× heavier) human: a torque change
    # mostly changes F_f, which the subsystem law answers with nearly the same change again, ρ(L) ≈ 0.995 (math
    # notes; the earlier session's 0.995). The one-sample loop then converges like 0.995^k — 200 samples.
    rho = []
    for tau in (0.2, 0.5, 0.8):
        q, v = gait_state(models, "pt", gait, tau)
        d = domain(models, "pt")
        f = DomainFlow(models, d, anchor_at(models, d, q))
        c = SampledSensorController(models, gait, 1000.0)
        c.sample(0.0, q, v, d, context=f.context(0.0, q, v))
        s = c.samples[0]
        rho.append(s.loop_gain)
        # started from the exact loop solution ("theorem" initial), the first sample reproduces it
        assert np.max(np.abs(s.u_s_bar - s.u_s_exact)) < 1e-8
        assert np.max(np.abs(s.u_s_exact - full_system_law(models.full, q, v, "pt", gait).u_s)) < 1e-8
    assert 0.99 < min(rho) and max(rho) < 1.0, rho
