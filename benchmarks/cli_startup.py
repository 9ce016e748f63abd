"""Start-up cost of the CLI (docs/FORMATS.md §Benchmarks; issues 5 and 14): ``mocap-id --help`` and an error exit
(``mocap-id analyze`` of a file that does not exist) against ``python -c pass``, all as fresh processes in this
run, interleaved so that a load spike hits each alike. Not a test. The last stdout line is
``ratio_vs_python=<x> ratio_error_exit_vs_python=<y>`` (``%.4g``, medians over repeats); exits 0 whatever the
ratios. Goals: both ≤ 10 (lazy imports: --help must not load pinocchio, numpy or pandas; analyze checks its
inputs before importing the science). ``model show`` is timed too (goal ≤ 0.5 s, on stderr).

Run: ``python benchmarks/cli_startup.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _cli import mocap_id_exe  # benchmarks/_cli.py, beside this script


def _once(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t


def _time(cmd: list[str], repeats: int) -> float:
    return statistics.median(_once(cmd) for _ in range(repeats))


def _interleaved(cmds: dict[str, list[str]], repeats: int) -> dict[str, float]:
    """Median wall time of each command, the commands run in turn ``repeats`` times (s)."""
    times: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(repeats):
        for k, cmd in cmds.items():
            times[k].append(_once(cmd))
    return {k: statistics.median(v) for k, v in times.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    exe = mocap_id_exe()
    if exe is None:
        print("mocap-id is not installed (pip install -e .)")
        print("ratio_vs_python=nan ratio_error_exit_vs_python=nan")
        return 0
    missing = str(Path(tempfile.gettempdir()) / "mocap_id_no_such_trial.c3d")
    cmds = {"python": [sys.executable, "-c", "pass"], "help": [exe, "--help"],
            "error": [exe, "analyze", missing], "model_show": [exe, "model", "show"]}
    for cmd in cmds.values():  # warm the file cache
        _once(cmd)
    t = _interleaved(cmds, args.repeats)
    print(f"python -c pass: {t['python'] * 1e3:.1f} ms; mocap-id --help: {t['help'] * 1e3:.1f} ms; analyze of a "
          f"missing file: {t['error'] * 1e3:.1f} ms; model show: {t['model_show'] * 1e3:.1f} ms "
          f"(medians of {args.repeats})")
    print(f"ratio_vs_python={t['help'] / t['python']:.4g} "
          f"ratio_error_exit_vs_python={t['error'] / t['python']:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
