"""Start-up cost of the CLI (docs/FORMATS.md §Benchmarks; issue 5): ``mocap-id --help`` against
``python -c pass``, both as fresh processes in this run. Not a test. The last stdout line is
``ratio_vs_python=<x>`` (``%.4g``, median over repeats); exits 0 whatever the ratio. Goal: ≤ 10 (lazy imports:
--help must not load pinocchio, numpy or pandas).

Run: ``python benchmarks/cli_startup.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _time(cmd: list[str], repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    exe = Path(sys.executable).parent / "mocap-id"
    exe = str(exe) if exe.exists() else shutil.which("mocap-id")
    base = _time([sys.executable, "-c", "pass"], args.repeats)
    if exe is None:
        print("mocap-id is not installed (pip install -e .)")
        print("ratio_vs_python=nan")
        return 0
    _time([exe, "--help"], 2)  # warm the file cache
    cli = _time([exe, "--help"], args.repeats)
    print(f"python -c pass: {base * 1e3:.1f} ms; mocap-id --help: {cli * 1e3:.1f} ms (median of {args.repeats})")
    print(f"ratio_vs_python={cli / base:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
