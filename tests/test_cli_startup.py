"""Start-up of the CLI (issue 14): a mistyped input is answered before the science is imported.

Timing is a benchmark (``benchmarks/cli_startup.py``); these tests check what would make it slow or wrong: each bad
input gives one line on stderr and exit 1, and the error path never imports numpy, scipy, pandas, matplotlib or
pinocchio (together about a second of start-up on 2 cores).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mocap_id import sample

HEAVY = ("numpy", "scipy", "pandas", "matplotlib", "pinocchio", "ezc3d")

_PROBE = """
import sys
from mocap_id.cli.app import main
rc = main(sys.argv[1:])
heavy = sorted(m for m in {heavy!r} if m in sys.modules)
print("RC", rc, "HEAVY", ",".join(heavy) or "-")
"""


def _run(args: list[str], cwd: Path) -> tuple[int, str, str]:
    p = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), *args], cwd=cwd, capture_output=True,
                       text=True, timeout=120)
    last = p.stdout.strip().splitlines()[-1]
    _, rc, _, heavy = last.split()
    return int(rc), heavy, p.stderr


GAIT = str(sample.path("Gait.c3d"))


@pytest.mark.parametrize("args, needle", [
    (["analyze", "no_such_trial.c3d"], "trial file 'no_such_trial.c3d' does not exist"),
    (["analyze", "notes.txt"], "unknown format '.txt'"),
    (["analyze", "ik.mot"], "trial file 'ik.mot' does not exist"),  # an IK .mot is a trial, checked like one
    (["analyze", GAIT, "--format", "csv,xyz"], "unknown output format(s) xyz"),
    (["analyze", GAIT, "--subject", "nobody.toml"], "subject file 'nobody.toml' does not exist"),
    (["analyze", GAIT, "--prosthesis", "leg9"], "prosthesis 'leg9' is neither a shipped name"),
    (["analyze", GAIT, "--settings", "none.toml"], "settings file 'none.toml' does not exist"),
    (["analyze", GAIT, "--static", "static.c3d"], "static trial 'static.c3d' does not exist"),
    (["analyze", GAIT, "--markers", "map.toml"], "marker map 'map.toml' does not exist"),
    (["analyze", GAIT, "--derivative", "spline"], "derivative must be one of window, butterworth, savgol"),
])
def test_bad_input_is_one_line_exit_1_without_the_science(tmp_path, args, needle):
    (tmp_path / "notes.txt").write_text("not a trial", encoding="utf-8")
    rc, heavy, err = _run(args, tmp_path)
    assert rc == 1
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("mocap-id: error: ") and needle in lines[0], err
    assert heavy == "-", f"the error path imported {heavy}"
    assert not (tmp_path / "reports").exists()


def test_model_show_does_not_load_pinocchio(tmp_path):
    """``model show`` prints the specs (segments, masses, inertias); building the Pinocchio models it does not
    need cost ~0.2 s of its start-up."""
    probe = ("import sys; from mocap_id.cli.app import main; rc = main(['model', 'show', '--json']); "
             "print('PIN', 'pinocchio' in sys.modules, file=sys.stderr); sys.exit(rc)")
    p = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "PIN False" in p.stderr
    import json

    d = json.loads(p.stdout)
    assert len(d["coordinates"]) == 12 and d["segments"] and d["total_mass_kg"] > 0
