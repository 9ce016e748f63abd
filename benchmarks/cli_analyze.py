"""Cost of the reports in ``mocap-id analyze`` (docs/FORMATS.md §Benchmarks; issue 14): the default run (tables,
HTML and PDF) on the Gait sample against the same run with ``--format csv``, both as fresh processes.

Not a test. Run ``python benchmarks/cli_analyze.py [--repeats N]`` (default 5). Each repeat runs the pair back to
back (in alternating order, so that neither always gets the warmer file cache or the calmer moment); the ratio
is the median of the paired ratios. The last stdout line is ``ratio_report_vs_tables=<x> seconds_default=<s>``
(``%.4g``; s: the median wall time of the default run, seconds). Goal: x ≤ 2.0. Exits 0 whatever the ratio.
stderr shows the medians of both runs and each run's own stage times (read, analysis, write) from ``--json``.

``--figures`` adds, in this process, where the report's time goes: per figure of the Gait report the seconds to
build it, to save it as the HTML's PNG and as a PDF page (median of ``--repeats``), and matplotlib's floor — a
blank A4 figure saved both ways — so that what drawing costs, and what is left to cut, has numbers.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _cli import mocap_id_exe  # benchmarks/_cli.py, beside this script

from mocap_id import sample


def _run(exe: str, out: Path, extra: list[str]) -> tuple[float, dict]:
    cmd = [exe, "analyze", str(sample.path("Gait.c3d")), "--subject", str(sample.path("gait_subject.toml")),
           "--out", str(out), "--json", "-q", *extra]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {p.stderr.strip()[-500:]}")
    return wall, json.loads(p.stdout)["trials"][0]["seconds"]


def _figure_costs(repeats: int) -> None:
    """Per-figure build / PNG / PDF seconds of the Gait report, and a blank page's, to stderr (medians)."""
    import io
    import warnings

    from mocap_id.app.pipeline import analyze_file
    from mocap_id.report.figures import figure_list, new_figure, png_bytes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyze_file(sample.path("Gait.c3d"), sample.path("gait_subject.toml"))
    T = res.tables()

    def timed(fn) -> float:
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t

    rows = {}
    for key, _, fn in [("blank page", "", lambda r, T: new_figure())] + list(figure_list(res)):
        b, p, d = [], [], []
        for _ in range(repeats):
            holder = {}
            b.append(timed(lambda: holder.setdefault("f", fn(res, T))))
            p.append(timed(lambda: png_bytes(holder["f"])))
            d.append(timed(lambda: holder["f"].savefig(io.BytesIO(), format="pdf")))
        rows[key] = tuple(statistics.median(x) for x in (b, p, d))
    print(f"{'figure':14s} build_s  png_s  pdf_s", file=sys.stderr)
    for key, (b, p, d) in rows.items():
        print(f"{key:14s} {b:7.3f} {p:6.3f} {d:6.3f}", file=sys.stderr)
    figs = [v for k, v in rows.items() if k != "blank page"]
    print(f"{'all figures':14s} {sum(v[0] for v in figs):7.3f} {sum(v[1] for v in figs):6.3f} "
          f"{sum(v[2] for v in figs):6.3f}", file=sys.stderr)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--figures", action="store_true", help="also time each report figure in this process")
    args = ap.parse_args()
    if args.figures:
        _figure_costs(args.repeats)
    exe = mocap_id_exe()
    if exe is None:
        print("mocap-id is not installed (pip install -e .)")
        print("ratio_report_vs_tables=nan seconds_default=nan")
        return 0
    root = Path(tempfile.mkdtemp(prefix="mocap_id_analyze_bench_"))
    try:
        _run(exe, root / "warm", [])  # untimed: font cache, file cache
        ratios, walls = [], {"default": [], "csv": []}
        stages = {"default": [], "csv": []}
        for i in range(args.repeats):
            order = ("default", "csv") if i % 2 == 0 else ("csv", "default")
            got = {}
            for kind in order:
                w, sec = _run(exe, root / f"{kind}{i}", [] if kind == "default" else ["--format", "csv"])
                got[kind] = w
                walls[kind].append(w)
                stages[kind].append(sec)
            ratios.append(got["default"] / got["csv"])
        for kind in ("default", "csv"):
            med = {k: statistics.median(s[k] for s in stages[kind]) for k in ("read", "analysis", "write")}
            print(f"{kind}: median wall {statistics.median(walls[kind]):.2f} s (runs "
                  f"{', '.join(f'{w:.2f}' for w in walls[kind])}); stages read {med['read']:.2f} s, analysis "
                  f"{med['analysis']:.2f} s, write {med['write']:.2f} s", file=sys.stderr)
        print(f"ratio_report_vs_tables={statistics.median(ratios):.4g} "
              f"seconds_default={statistics.median(walls['default']):.4g}")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
