"""Gait optimization cost and validity (docs/FORMATS.md §Benchmarks; issue 6).

Not a test. Run ``python benchmarks/gait_optimize.py [--speed V] [--start FILE] [--steps N] [--max-iter K]``.
The last line of stdout is ``ratio_vs_step_sim=<x> max_violation=<v> seconds=<s>`` (``%.4g``; s = the
optimization's own wall time); the script exits 0 whether or not the goals (max_violation <= 1e-6, x <= 120) are
met.

(A) :func:`mocap_id.gaitopt.optimize_gait` for the default subject and prosthesis at ``V`` m/s (default 0.6),
    from the gait fitted to the embedded Gait.c3d stride (the real job; ``--start`` takes a gait file instead).
(B) The optimized gait re-simulated for ``N`` steps (default 10) under the closed-loop full-system controller
    (:func:`mocap_id.simulate.runs.run`, rtol 1e-8): one step's wall time is the unit, measured in this run.

``ratio_vs_step_sim`` = (A) / (one step of B). ``max_violation`` = the largest violation, normalized by each
constraint's own scale (mocap_id.gaitopt.check_simulation), at every integrator output sample of (B), at the
physical limits; 0 when feasible. An infeasible optimization prints its message and reports the violation of
its closest gait without simulating it (``max_violation`` from the optimizer's dense check).
"""

from __future__ import annotations

import argparse
import time
import warnings


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=0.6)
    ap.add_argument("--start", default=None, help="gait TOML to start from (default: the data fit)")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--max-iter", type=int, default=300)
    args = ap.parse_args()

    from mocap_id.app.sample_gait import fit_sample_gait
    from mocap_id.gaitopt import GaitRequest, check_simulation, optimize_gait
    from mocap_id.io.definitions import load_models
    from mocap_id.io.gait_file import read_gait
    from mocap_id.simulate.runs import run

    models = load_models()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = fit_sample_gait(models.full).gait if args.start is None else read_gait(args.start)
    t0 = time.perf_counter()
    d = optimize_gait(models, start, request=GaitRequest(speed_m_s=args.speed, max_iter=args.max_iter))
    t_opt = time.perf_counter() - t0
    print(f"optimization: {d.status}: {d.message}")
    print(f"  {d.iterations} SLSQP iterations, {d.evaluations} gait evaluations, {t_opt:.1f} s; "
          f"dense-check max violation {d.max_violation:.3g}; binding: {', '.join(d.binding) or 'none'}")
    if not d.feasible:
        print(f"ratio_vs_step_sim=nan max_violation={d.max_violation:.4g} seconds={t_opt:.4g}")
        return 0
    t1 = time.perf_counter()
    r = run(models, d.gait, "full", steps=args.steps)
    t_sim = time.perf_counter() - t1
    per_step = t_sim / max(r.steps_completed, 1)
    chk = check_simulation(models, r.sim)
    print(f"re-simulation: {r.steps_completed}/{args.steps} steps in {t_sim:.1f} s ({per_step:.2f} s/step); "
          f"contact violations {r.contact_violations()}; smallest margin {chk['smallest_margin']}")
    print(f"ratio_vs_step_sim={t_opt / per_step:.4g} max_violation={chk['max_violation']:.4g} seconds={t_opt:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
