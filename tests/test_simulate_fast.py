"""The fused closed-loop right-hand side (:mod:`mocap_id.simulate.fused`, compiled kernels of
:mod:`mocap_id.control.kernels`) against the reference path (``DomainFlow.rhs`` with the run controllers), and
Theorem 2 through it.

Tolerances: the two paths do the same algebra (KKT solve, row-equilibrated LU with partial pivoting, the loop
solve) in a different summation order, so they differ by rounding amplified by the conditioning of the KKT
matrix and of the decoupling matrices (cond ≲ 1e4, docs/THEORY.md §Pitfalls 11): ~1e-16 · 1e4 · scale. The
bound is 1e-11 relative to max|ẋ| (measured ≲ 1e-14) and, for u, the controllers' own 1e-12 · max|u|
(tests/test_control_fast.py). Theorem 2's bound is docs/FORMATS.md §Tolerances row 3 (1e-9 N·m).
"""

from __future__ import annotations

import numpy as np
import pytest

from mocap_id.control.theorems import BOUND_THEOREM_NM, random_gait_state
from mocap_id.simulate import fused
from mocap_id.simulate.domains import DomainFlow, anchor_at, domain
from mocap_id.simulate.runs import FullSystemController, TheoremModeController, run

pytestmark = pytest.mark.skipif(not fused.available(), reason="numba (the 'fast' extra) is not installed")

REL_XDOT = 1e-11


@pytest.fixture(scope="module")
def gait(optimized_gait):
    return optimized_gait


@pytest.mark.parametrize("name", ["pt", "pw"])
@pytest.mark.parametrize("kind", ["full", "theorem"])
def test_fused_rhs_equals_reference_path(models, gait, name, kind):
    rng = np.random.default_rng(5)
    d = domain(models, name)
    C = FullSystemController if kind == "full" else TheoremModeController
    for _ in range(4):
        q, v = random_gait_state(models, name, gait, rng)
        q = q.copy()
        q[models.full.index["base_x"]] += rng.uniform(-5.0, 50.0)  # far along the walkway: from-anchor frame
        x = np.concatenate([q, v])
        anchor = anchor_at(models, d, q)
        flow = DomainFlow(models, d, anchor)
        ref_ctrl, ctrl = C(models, gait), C(models, gait)
        ref = flow.rhs(0.3, x, ref_ctrl)
        f = ctrl.fused_rhs(d, anchor, flow.omega)
        got = f(0.3, x)
        assert np.abs(got - ref).max() <= REL_XDOT * np.abs(ref).max()
        ctx = flow.context(0.3, q, v)  # base_x from the anchor, as both paths evaluate
        u_ref = ref_ctrl(0.3, ctx.q, ctx.v, d, context=ctx)
        assert np.abs(f.last_u - u_ref).max() <= 1e-12 * max(1.0, np.abs(u_ref).max())
        if kind == "theorem":
            # the theorem difference logged by the fused path is Theorem 2's, at a state on the manifold
            assert ctrl.log[-1][1] == name
            assert ctrl.log[-1][2] <= BOUND_THEOREM_NM


def test_fused_run_matches_reference_run(models, gait):
    # one step of run 2 both ways: the same torques, states and theorem difference (the integrator sees ẋ equal
    # to rounding, so its accepted steps agree; the bound is the run's atol scale, 1e-10, times a margin)
    a = run(models, gait, "theorem", steps=1)
    b = run(models, gait, "theorem", steps=1, fused=False)
    assert a.sim.ok and b.sim.ok
    sa, sb = a.sim.steps[0], b.sim.steps[0]
    assert sa.t.shape == sb.t.shape
    assert np.abs(sa.q - sb.q).max() < 1e-8
    assert np.abs(sa.u - sb.u).max() < 1e-6 * np.abs(sb.u).max()
    assert a.theorem_max_abs_Nm <= BOUND_THEOREM_NM
    # the same evaluations, plus the one per domain at which the simulator checks the fused path against the
    # reference path (hybrid._Runner.fun)
    assert len(a.theorem_log) == len(b.theorem_log) + len(a.sim.steps)


def test_a_fused_rhs_that_disagrees_with_the_flow_is_dropped(models, gait):
    # a controller offering a wrong fused evaluation (here: ẋ off by a constant) gets the reference path, so a
    # domain the kernels do not implement can never run on them by mistake
    class Wrong(FullSystemController):
        def fused_rhs(self, d, anchor, baumgarte):
            f = fused.FusedRHS(self.workspace(d.name), d, anchor, baumgarte, theorem=False)

            class Off:
                n_evaluations = 0

                def __call__(self, t, x):
                    return f(t, x) + 1.0

            return Off()

    from mocap_id.simulate.runs import run as run_

    a = run_(models, gait, Wrong(models, gait), steps=1)
    b = run_(models, gait, "full", steps=1, fused=False)
    assert a.sim.ok and np.abs(a.sim.steps[0].q - b.sim.steps[0].q).max() < 1e-8


def test_controllers_without_fused_domains_fall_back(models, gait):
    # flight has no fused kernel: the reference path runs
    ctrl = FullSystemController(models, gait)
    assert ctrl.fused_rhs(domain(models, "flight"), None, 10.0) is None
