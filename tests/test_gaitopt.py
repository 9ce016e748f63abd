"""Gait optimization (issue 6): the shipped optimized gait is physically valid on its manifold *and* when
re-simulated under the closed-loop controllers; an infeasible request says so and names what binds; gait files
round-trip."""

import numpy as np
import pytest

from mocap_id import sample
from mocap_id.errors import InputFileError, MocapIdError
from mocap_id.gaitopt import GaitLimits, GaitRequest, check_simulation, evaluate_design, optimize_gait
from mocap_id.gaitopt.optimize import FEASIBILITY_TOL
from mocap_id.io.gait_file import read_gait, read_gait_document, write_gait
from mocap_id.simulate.runs import run


@pytest.fixture(scope="module")
def gait():
    return read_gait(sample.path("gait_optimized.toml"))


@pytest.fixture(scope="module")
def resim(models, gait):
    # 4 steps = two full cycles from the designed post-impact state (the 100-step run is the slow test below)
    return run(models, gait, "full", steps=4)


def test_shipped_gait_holds_every_constraint_on_a_dense_phase_grid(models, gait):
    ev = evaluate_design(models, gait)  # 801 phases per domain, physical limits, no design margins
    assert ev.max_violation <= FEASIBILITY_TOL, sorted(ev.groups(), key=lambda g: -g.violation)[:3]
    # the equalities: PHZD / periodicity of the pw -> pt impact, flat touchdowns (normalized, so 1e-6 of a rad)
    assert np.max(np.abs(ev.eq())) <= FEASIBILITY_TOL
    # and the design is the default subject's walk: both steps forward, both domains take time
    assert min(ev.step_lengths_m.values()) > 0.1 and min(ev.durations_s.values()) > 0.2


def test_shipped_gait_re_simulated_keeps_contact_and_limits_at_every_sample(models, resim):
    assert resim.steps_completed == 4
    assert resim.contact_violations() == {"n_tension": 0, "n_slip": 0, "n_cop_outside": 0, "n_penetration": 0}
    chk = check_simulation(models, resim.sim)
    assert chk["max_violation"] == 0.0, chk["smallest_margin"]
    assert chk["groups"]["cop"] > 0 and chk["groups"]["normal_force"] > 0


def test_shipped_gait_is_hybrid_invariant_in_closed_loop(resim):
    # y2 and ẏ2 are continuous across both impacts to integration accuracy (rtol 1e-8 over ~1 s steps);
    # a data-fitted gait jumps by ~2 rad/s (docs/THEORY.md §Pitfalls 10)
    for s in resim.summaries:
        assert np.max(np.abs(s.y2_jump)) < 1e-6 and np.max(np.abs(s.y2_dot_jump)) < 1e-5


@pytest.mark.slow
def test_shipped_gait_hundred_steps(models, gait):
    r = run(models, gait, "full", steps=100)
    assert r.steps_completed == 100
    assert check_simulation(models, r.sim)["max_violation"] == 0.0


def test_an_infeasible_speed_is_reported_with_its_binding_constraints(models, gait):
    # 2.5 m/s on a 0.2 m flat prosthetic foot with a constant hip-velocity target cannot keep the COP in the sole
    d = optimize_gait(models, gait, request=GaitRequest(speed_m_s=2.5, max_iter=15, grid=11))
    assert not d.feasible and d.status == "infeasible"
    assert "no gait met every constraint" in d.message and d.binding and d.binding[0] in d.message
    assert d.max_violation > FEASIBILITY_TOL
    assert all(b in {g.name for g in d.constraints} for b in d.binding)


def test_a_feasible_start_stays_feasible(models, gait):
    # warm start from the shipped optimum with a coarse grid: phase 1 is already feasible; after phase 2 and
    # the grid refinement the dense check (801 phases, physical limits) must still hold
    d = optimize_gait(models, gait, request=GaitRequest(speed_m_s=None, max_iter=5, grid=21))
    assert d.feasible, d.message
    assert d.max_violation <= FEASIBILITY_TOL


def test_gait_file_round_trip_and_bad_files(tmp_path, gait):
    p = write_gait(tmp_path / "g.toml", gait, provenance={"source": "test"}, design={"status": "optimal"})
    assert read_gait(p) == gait
    doc = read_gait_document(p)
    assert doc["provenance"]["source"] == "test" and doc["schema_version"] == 1
    with pytest.raises(InputFileError, match="must be a .toml"):
        read_gait(tmp_path / "g.json")
    (tmp_path / "bad.toml").write_text('format = "mocap-id gait"\n[gait]\ndegree = 6\n')
    with pytest.raises(MocapIdError, match="bad.toml"):
        read_gait(tmp_path / "bad.toml")
    (tmp_path / "other.toml").write_text('format = "something else"\n[gait]\n')
    with pytest.raises(InputFileError, match="format"):
        read_gait(tmp_path / "other.toml")


def test_limits_are_validated():
    with pytest.raises(MocapIdError, match="prosthesis_torque_Nm"):
        GaitLimits(prosthesis_torque_Nm=-1.0)
    with pytest.raises(MocapIdError, match="lo < hi"):
        GaitLimits(prosthesis_knee_deg=(10.0, 5.0))
    with pytest.raises(MocapIdError, match="cost"):
        GaitRequest(cost="speed")


def test_batched_jacobian_equals_one_by_one_differences(models, gait):
    """The optimizer's forward-difference Jacobian (every perturbed gait in one batched evaluation) equals the
    same differences taken one evaluation at a time."""
    from mocap_id.gaitopt.optimize import _Cache, _Problem

    p = _Problem(models, gait, GaitLimits(), GaitRequest(), gait)
    c = _Cache(p, slack=False)
    x = p.x0
    J = c.jac(x)
    f0 = c._f(x)[1]
    for i in (0, 17, 35, 40, x.size - 1):  # pt and pw Bézier columns, δp⁺/v_hip, pw's δp⁻
        h = 1e-7 * max(1.0, abs(x[i]))
        xx = x.copy()
        xx[i] += h
        # the two paths differ by rounding (~1e-13 in a value), amplified by 1/h = 1e7 in a difference
        np.testing.assert_allclose(J[:, i], (c._f(xx)[1] - f0) / h, rtol=0, atol=1e-5)


@pytest.mark.parametrize("request_kw,limits_kw", [({}, {}), (
    {"speed_m_s": 0.7, "cost": "cot"}, {"socket_axial_N": 900.0, "socket_moment_Nm": 80.0})])
def test_batched_constraint_vectors_equal_the_labelled_evaluation(models, gait, request_kw, limits_kw):
    """mocap_id.gaitopt.batched repeats the labelled blocks of _Problem.evaluate for many gaits at once: same
    layout and values (every optional block switched on in the second case)."""
    from mocap_id.gaitopt.batched import constraint_vectors
    from mocap_id.gaitopt.optimize import _Problem

    p = _Problem(models, gait, GaitLimits(**limits_kw), GaitRequest(**request_kw), gait)
    rng = np.random.default_rng(2)
    X = p.x0 + rng.normal(0.0, 1e-3, (3, p.x0.size))
    V = constraint_vectors(p, X)
    for x, v in zip(X, V):
        e = p.evaluate(x)
        ref = np.concatenate([[e.cost], e.eq(), e.ineq()])
        assert v.shape == ref.shape
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-11)  # rounding of a batched vs a single pass
