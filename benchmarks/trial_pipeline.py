"""Cost of analyzing one C3D trial end to end against reading it bare with ezc3d
(docs/FORMATS.md §Benchmarks).

Not a test. Run ``python benchmarks/trial_pipeline.py [--seconds S] [--repeats R] [--profile]``. The last line of
stdout is ``ratio_vs_read=<x>`` (``%.4g``); the script exits 0 whether or not the goal (ratio_vs_read <= 3) is met.

Trial: :func:`mocap_id.synthetic.trials.synthetic_trial` of the default model (paper subject, right transfemoral,
AMPRO3-informed prosthesis), ``S`` = 10 s at 100 Hz, analogs at 1000 Hz, two type-2 force plates under two
footfalls, the load-cell channels of docs/FORMATS.md §Sensor channels, Plug-in-Gait-style markers (map
``plugin_gait_prosthesis``: the shipped ``plugin_gait`` has no socket or prosthesis markers), written with
:func:`mocap_id.io.c3d.write_c3d` to a temporary folder.

(A) ours — ``analyze_file(path, settings=AnalysisSettings(marker_map="plugin_gait_prosthesis"))``: the guarded
    load (header/parameter pre-pass, ezc3d in the persistent reader worker, conversion to an SI Trial), sagittal
    frame, landmarks, model build, coordinates, derivatives (the paper's window method), plate assignment and
    filtering, events and domains, full-system and subsystem inverse dynamics, the load-cell subsystem,
    strides and spatiotemporal parameters. The reader worker is started with
    :func:`mocap_id.io.c3d.warm_up_reader` and one untimed ``analyze_file`` runs first, so neither the worker's
    start (~0.15 s, once per process) nor first-call imports are timed.
(B) bare ezc3d — ``ezc3d.c3d(path, extract_forceplat_data=True)`` in this process: parsing only, no checks, no
    isolation, no unit conversion, nothing computed.

Each is the minimum over ``R`` runs; ratio = A / B. With ``--profile`` (or when the goal is not met) a cProfile of
one ``analyze_file`` is printed (top functions by cumulative time, ms).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
import warnings
from pathlib import Path

GOAL = 3.0


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _profile(fn) -> str:
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    out = io.StringIO()
    st = pstats.Stats(pr, stream=out)
    st.sort_stats("cumulative")
    rows = []
    for (file, line, name), (_, ncalls, tt, ct, _) in st.stats.items():  # type: ignore[attr-defined]
        if "mocap_id" in file or "ezc3d" in file or name in ("acquire", "get"):
            rows.append((ct, tt, ncalls, f"{Path(file).name}:{line}({name})"))
    rows.sort(reverse=True)
    lines = [f"{'cum ms':>9} {'own ms':>9} {'calls':>7}  function"]
    lines += [f"{1e3 * ct:9.1f} {1e3 * tt:9.1f} {n:7d}  {what}" for ct, tt, n, what in rows[:25]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="trial length, s (default 10)")
    p.add_argument("--repeats", type=int, default=7, help="timed runs of each, the minimum is kept (default 7)")
    p.add_argument("--profile", action="store_true", help="print a cProfile of analyze_file even if the goal is met")
    args = p.parse_args(argv)

    import ezc3d

    from mocap_id.app.pipeline import analyze_file, analyze_trial
    from mocap_id.io.c3d import read_c3d, warm_up_reader, write_c3d
    from mocap_id.io.definitions import load_models
    from mocap_id.io.settings import AnalysisSettings
    from mocap_id.synthetic.trials import synthetic_trial

    warnings.simplefilter("ignore")  # plate assignment and gap notes are not what is measured here
    warm_up_reader()
    st = synthetic_trial(load_models(), duration_s=args.seconds, rate_hz=100.0, analog_rate_hz=1000.0, plates=2)
    settings = AnalysisSettings(marker_map=st.marker_map)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_c3d(Path(tmp) / "synthetic_10s.c3d", st.trial)
        size_kb = path.stat().st_size / 1024
        res = analyze_file(path, None, None, settings)  # untimed: the worker is up, imports are done
        t_a = _best(lambda: analyze_file(path, None, None, settings), args.repeats)
        t_b = _best(lambda: ezc3d.c3d(str(path), extract_forceplat_data=True), args.repeats)
        # where (A) goes, coarsely: the guarded read alone, and the analysis of the trial already in memory
        t_read = _best(lambda: read_c3d(path), args.repeats)
        trial = read_c3d(path)
        t_an = _best(lambda: analyze_trial(trial, None, None, settings), args.repeats)
        ratio = t_a / t_b
        print(f"trial: {st.time.size} frames at 100 Hz, {st.analog_time.size} analog samples at 1000 Hz, "
              f"{len(st.trial.markers)} markers, {len(st.trial.force_plates)} plates, load cell; "
              f"{size_kb:.0f} kB")
        print(f"check: equivalence max |u_s - u_bar| = {max(res.equivalence_max_abs_Nm.values()):.2e} N·m, "
              f"frames analyzed {res.time.size}")
        print(f"(A) analyze_file: {1e3 * t_a:.1f} ms (min of {args.repeats}; reader worker warmed up first)")
        print(f"    of which read_c3d alone {1e3 * t_read:.1f} ms, analyze_trial of the read trial "
              f"{1e3 * t_an:.1f} ms")
        print(f"(B) bare ezc3d.c3d(path, extract_forceplat_data=True): {1e3 * t_b:.1f} ms (min of {args.repeats})")
        print(f"goal: ratio_vs_read <= {GOAL:g} {'met' if ratio <= GOAL else 'NOT met'}")
        if args.profile or ratio > GOAL:
            print("cProfile of one analyze_file (mocap_id and ezc3d functions, and waits on the reader worker):")
            print(_profile(lambda: analyze_file(path, None, None, settings)))
    sys.stdout.flush()
    print(f"ratio_vs_read={ratio:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
