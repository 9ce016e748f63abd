"""Parallel speed-up of ``mocap_id.app.batch.run_batch``: the same trials with 1 and with 2 worker processes
(docs/FORMATS.md §Benchmarks).

Not a test. Run ``python benchmarks/batch.py [--trials N ...]`` (default: 40 and then 160 copies of the embedded
sample Gait.c3d, spread over 4 subjects, in a temporary folder). The last line of stdout is
``speedup_2_workers=<x> speedup_2_workers_160=<z>`` (``%.4g``; with ``--trials N`` alone just
``speedup_2_workers=<x>`` for that N): wall time of the 1-worker batch / wall time of the 2-worker batch, both
measured in this run on the same manifest, each including its pool start-up (worker interpreters importing
pinocchio and spawning their ezc3d reader) and the cohort report, which a user pays too, after an untimed warm-up
batch (so that neither run pays this process's own first imports). Goal ≥ 1.7 on 2 cores (issue 14: on 160
trials, where the pool start-up is a small share); the script exits 0 whether or not it is met. The two
batches' numeric tables are compared byte for byte so that a fast but wrong run cannot look good.

stderr shows where the time goes (Amdahl): the pool start-up and the first trial, the trials, and the cohort tables
and report after the last trial (drawn partly in the pool with 2 workers), and the most 2 workers could give with
a report that took no time, from the measured start-up and trial work.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from mocap_id import sample
from mocap_id.app.batch import run_batch


def make_manifest(root: Path, n: int, n_subjects: int = 4) -> Path:
    data = sample.path("Gait.c3d").read_bytes()
    lines = []
    for s in range(n_subjects):
        sid = f"S{s + 1:02d}"
        (root / sid).mkdir(parents=True)
        for k in range(s, n, n_subjects):
            (root / sid / f"walk{k + 1:03d}.c3d").write_bytes(data)
        lines += ["[[subjects]]", f'id = "{sid}"', f"height_m = {1.60 + 0.05 * s:.2f}",
                  f"mass_kg = {58.0 + 4.0 * s:.1f}", 'sex = "average"', 'side = "none"', f'trials = ["{sid}/*.c3d"]',
                  ""]
    m = root / "manifest.toml"
    m.write_text("\n".join(lines), encoding="utf-8")
    return m


def tables(out: Path) -> dict[str, bytes]:
    files = sorted(out.glob("*/*/tables/*.csv")) + [out / "cohort.csv"]
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in files}


def pair(root: Path, n: int) -> tuple[float, bool]:
    """The 1-worker and the 2-worker batch of ``n`` trials; returns (speed-up, identical tables)."""
    m = make_manifest(root / f"n{n}", max(1, n))
    wall, phases = {}, {}
    for w in (1, 2):
        done: list[float] = []
        t0 = time.perf_counter()
        b = run_batch(m, root / f"n{n}" / f"out{w}", workers=w,
                      progress=lambda r, k, total: done.append(time.perf_counter()))
        end = time.perf_counter()
        wall[w] = end - t0
        work = sum(r.seconds or 0.0 for r in b.records)  # each trial's own time in its worker
        phases[w] = {"first": done[0] - t0, "last": done[-1] - t0, "tail": end - done[-1], "work": work}
        c = b.counts
        print(f"trials={n} workers={w}: {c['ok']} ok, {c['failed']} failed in {wall[w]:.2f} s: first trial done at "
              f"{done[0] - t0:.2f} s (pool start-up + one trial), last at {done[-1] - t0:.2f} s, then "
              f"{end - done[-1]:.2f} s for the cohort tables and report; trials' own time {work:.2f} s",
              file=sys.stderr)
    same = tables(root / f"n{n}" / "out1") == tables(root / f"n{n}" / "out2")
    # Amdahl: the pool start-up (worker interpreters importing scipy, pandas, pinocchio) is paid once in
    # either run; even a free cohort report and perfect scaling of the trials give at most this ratio
    p1 = phases[1]
    startup = max(0.0, min(phases[1]["first"], phases[2]["first"]) - p1["work"] / max(1, len(b.records)))
    bound = (startup + p1["work"]) / (startup + p1["work"] / 2)
    print(f"trials={n}: pool start-up ~{startup:.2f} s against {p1['work']:.2f} s of trial work: at most "
          f"{bound:.3g} with 2 workers even if the cohort report took no time; trials alone: "
          f"{(p1['last'] - p1['first']) / max(1e-9, phases[2]['last'] - phases[2]['first']):.3g}x, "
          f"cohort tables and report: {p1['tail']:.2f} s -> {phases[2]['tail']:.2f} s", file=sys.stderr)
    shutil.rmtree(root / f"n{n}", ignore_errors=True)
    return wall[1] / wall[2], same


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=None, help="number of trials (copies of the sample); default: "
                    "the 40-trial pair, then the 160-trial pair")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="mocap_id_batch_bench_"))
    try:
        # untimed: whichever run came first would otherwise also pay this process's first imports (pandas,
        # matplotlib) and font caches; each timed run still starts its own pool, as a user's batch does
        (root / "warm").mkdir()
        run_batch(make_manifest(root / "warm", 4), root / "warm" / "out", workers=1)
        sizes = [args.trials] if args.trials is not None else [40, 160]
        got = {n: pair(root, n) for n in sizes}
        print(f"cpus={os.cpu_count()} " + " ".join(f"trials={n} identical_tables={same}"
                                                  for n, (_, same) in got.items()))
        if args.trials is not None:
            print(f"speedup_2_workers={got[args.trials][0]:.4g}")
        else:
            print(f"speedup_2_workers={got[40][0]:.4g} speedup_2_workers_160={got[160][0]:.4g}")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
