"""Cost of the walking simulation (docs/FORMATS.md §Benchmarks): 100 steps of runs 1 and 2, and one
closed-loop dynamics evaluation of run 2 against one bare ``pinocchio.aba`` on the same model and state.

Not a test. Run ``python benchmarks/simulate.py [--steps N] [--batch B] [--batches K] [--profile]``. The last
line of stdout is ``seconds_100_steps=<s> ratio_vs_aba=<x>`` (``%.4g``); the script exits 0 whether or not the
goal (ratio_vs_aba <= 10) is met.

Gait: the shipped optimized gait (``data/sample/gait_optimized.toml``, :func:`mocap_id.io.gait_file.read_gait`); if it
is absent, the gait fitted to the sample stride (:func:`mocap_id.app.sample_gait.fit_sample_gait`, the optimizer's
starting point), with a printed note. Model: the default (paper subject, right transfemoral, AMPRO3-informed).

seconds_100_steps — wall time (the process CPU time is printed before it) of ``runs.run(models, gait, "full", steps=N)`` plus ``run(..., "theorem",
    steps=N)`` (solve_ivp DOP853, rtol 1e-8, the runs' defaults), scaled to 100 steps when ``--steps N`` is
    smaller (printed as "extrapolated"); each run's own time and right-hand-side evaluation count are printed.
ratio_vs_aba — (A) / (B), each per call, the minimum over ``K`` batches of ``B`` calls (the median is printed
    too; the batches of A and B alternate), averaged over one pt and one pw state of the gait (phase 0.5 of each domain, on the constraint
    manifold):
    (A) one right-hand-side evaluation of run 2 exactly as the integrator makes it: with the ``fast`` extra
        (numba) the fused evaluation ``TheoremModeController.fused_rhs(...)(t, x)`` (``simulate.fused``: the two
        ``computeAllTerms`` of the full model and the subsystem, then one compiled kernel doing the flow's KKT
        solve with 1 + 1 + 6 right-hand sides — the Baumgarte drift, the plain J̇q̇ drift the controllers use,
        the inputs —, the full-system law, the subsystem law ū_s from ``models.sub``, the affine F_f/τ̈ loop and
        the theorem log entry); without it the reference path ``DomainFlow.rhs(t, x, TheoremModeController)``
        (the flow's context handed to ``ControlWorkspace.theorem_mode``), which is timed and printed in both
        cases.
    (B) one ``pinocchio.aba(model, data, q, v, tau)`` on ``models.full.model`` at the same (q, v), tau = 0,
        data preallocated: the unconstrained forward dynamics alone, the floor of any simulation step. Its cost
        does not depend on the domain, so the fastest batch at either state is the one baseline.
With ``--profile`` (or when the goal is not met) a cProfile of 200 run-2 evaluations is printed (top functions by
cumulative time, per call in µs).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from pathlib import Path

import numpy as np

GOAL_VS_ABA = 10.0


def _interleaved(fa, fb, batch_a: int, batch_b: int, batches: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """Per-call times of ``fa`` and ``fb``, batches alternating (so both see the same load on a shared
    machine): ((min, median) of fa, (min, median) of fb) over ``batches`` batches each, s."""
    fa(), fb()  # first-call costs (imports, caches) are not timed
    ta, tb = [], []
    for _ in range(batches):
        for fn, n, out in ((fa, batch_a, ta), (fb, batch_b, tb)):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out.append((time.perf_counter() - t0) / n)
    return (min(ta), statistics.median(ta)), (min(tb), statistics.median(tb))


def _profile(fn, calls: int) -> str:
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(calls):
        fn()
    pr.disable()
    st = pstats.Stats(pr, stream=io.StringIO())
    rows = []
    for (file, line, name), (_, ncalls, tt, ct, _) in st.stats.items():  # type: ignore[attr-defined]
        where = f"{Path(file).name}:{line}({name})" if file != "~" else name
        rows.append((ct, tt, ncalls, where))
    rows.sort(reverse=True)
    lines = [f"{'cum us/eval':>12} {'own us/eval':>12} {'calls/eval':>10}  function"]
    lines += [f"{1e6 * ct / calls:12.1f} {1e6 * tt / calls:12.1f} {n / calls:10.1f}  {what}"
              for ct, tt, n, what in rows[:30]]
    return "\n".join(lines)


def _gait(models):
    from mocap_id import sample

    p = sample.path("gait_optimized.toml")
    if p.is_file():
        from mocap_id.io.gait_file import read_gait

        return read_gait(p), f"shipped optimized gait ({p.name})"
    from mocap_id.app.sample_gait import fit_sample_gait

    print(f"note: {p.name} is not shipped yet; using the gait fitted to the sample stride instead")
    return fit_sample_gait(models.full).gait, "fitted sample gait (gait_optimized.toml absent)"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100, help="steps of runs 1 and 2 (default 100; fewer: the time "
                                                           "is extrapolated to 100)")
    ap.add_argument("--batch", type=int, default=200, help="calls per timed batch (default 200)")
    ap.add_argument("--batches", type=int, default=7, help="timed batches, the minimum is kept (default 7)")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of run 2's evaluation even if the "
                                                           "goal is met")
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")

    import pinocchio as pin

    from mocap_id.control.states import gait_state
    from mocap_id.io.definitions import load_models
    from mocap_id.simulate.domains import DomainFlow, anchor_at, domain
    from mocap_id.simulate.runs import TheoremModeController, run

    models = load_models()
    gait, which = _gait(models)
    full = models.full
    print(f"model '{full.spec.name}' ({full.nv} coordinates), {which}")

    # --- 100 steps of runs 1 and 2
    secs, cpu = {}, {}
    for label in ("full", "theorem"):
        t0, c0 = time.perf_counter(), time.process_time()
        r = run(models, gait, label, steps=args.steps)
        secs[label] = time.perf_counter() - t0
        cpu[label] = time.process_time() - c0
        extra = f", theorem max |u_s - u_bar_s| {r.theorem_max_abs_Nm:.2e} N·m" if label == "theorem" else ""
        print(f"run {'1' if label == 'full' else '2'} ({label}): {r.steps_completed}/{args.steps} steps "
              f"({r.sim.status}), {secs[label]:.2f} s, {r.sim.n_evaluations} rhs evaluations "
              f"({1e3 * secs[label] / max(r.sim.n_evaluations, 1):.2f} ms each incl. recording){extra}")
    scale = 100.0 / args.steps
    seconds_100 = scale * (secs["full"] + secs["theorem"])
    print(f"runs 1 + 2: {secs['full'] + secs['theorem']:.2f} s for {args.steps} steps"
          + (f"; extrapolated to 100 steps: {seconds_100:.1f} s" if args.steps != 100 else "")
          + f" (process CPU time {scale * (cpu['full'] + cpu['theorem']):.1f} s per 100 steps: on a shared machine the"
          " wall time also counts the other processes)")

    # --- one closed-loop evaluation of run 2 vs one bare aba, same model and state
    model, data = full.model, full.model.createData()
    tau = np.zeros(full.nv)
    a_times, b_times, evals = {}, [], []
    for name in ("pt", "pw"):
        d = domain(models, name)
        q, v = gait_state(models, name, gait, 0.5)
        x = np.concatenate([q, v])
        flow = DomainFlow(models, d, anchor_at(models, d, q))
        ctrl = TheoremModeController(models, gait)
        fused = ctrl.fused_rhs(d, flow.anchor, flow.omega)

        def reference(flow=flow, ctrl=ctrl, x=x):
            return flow.rhs(0.1, x, ctrl)

        def ours(fused=fused, x=x, reference=reference):
            # as the integrator calls it (hybrid._Runner.fun)
            return fused(0.1, x) if fused is not None else reference()

        def bare(q=q, v=v):
            return pin.aba(model, data, q, v, tau)

        a, b = _interleaved(ours, bare, args.batch, args.batch * 20, args.batches)
        if fused is not None:
            ref, _ = _interleaved(reference, bare, args.batch // 4 + 1, 1, args.batches)
            print(f"{name}: reference path (DomainFlow.rhs + controller) {1e6 * ref[0]:.1f} us")
        else:
            print("note: numba is not installed (pip install 'mocap-id[fast]'): timing the reference path")
        ctrl.log.clear()
        a_times[name] = a
        b_times.append(b)
        evals.append((name, ours))
        print(f"{name}: (A) run-2 rhs {1e6 * a[0]:.1f} us (median {1e6 * a[1]:.1f}); (B) pin.aba at this state "
              f"{1e6 * b[0]:.2f} us (median {1e6 * b[1]:.2f})")
    # aba's cost does not depend on the domain: one baseline, the fastest seen at either state
    base = min(b[0] for b in b_times)
    ratios = {k: a[0] / base for k, a in a_times.items()}
    ratio = float(np.mean(list(ratios.values())))
    print(f"ratio (A)/(B) with (B) = {1e6 * base:.2f} us: " + ", ".join(f"{k} {r:.4g}" for k, r in ratios.items()))
    print(f"goal: ratio_vs_aba <= {GOAL_VS_ABA:g} {'met' if ratio <= GOAL_VS_ABA else 'NOT met'} "
          f"(mean of pt and pw: {ratio:.4g})")
    if args.profile or ratio > GOAL_VS_ABA:
        for name, fn in evals:
            print(f"cProfile of 200 run-2 evaluations in {name}:")
            print(_profile(fn, 200))
    sys.stdout.flush()
    print(f"seconds_100_steps={seconds_100:.4g} ratio_vs_aba={ratio:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
