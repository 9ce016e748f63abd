"""Documented examples run and say what the docs claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_sensitivity_example_shows_the_papers_argument():
    r = subprocess.run([sys.executable, str(REPO / "docs" / "examples" / "sensitivity.py")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = re.findall(r"stance\s+([0-9.e+-]+) N·m\s+swing ([0-9.e+-]+) N·m \| subsystem\s+stance ([0-9.e+-]+)\s+"
                      r"swing ([0-9.e+-]+)", r.stdout)
    assert len(rows) == 2, r.stdout
    for full_st, full_sw, sub_st, sub_sw in rows:
        assert float(full_st) > 1.0  # the wrong human model shows in prosthesis stance
        assert float(full_sw) <= 1e-9 and float(sub_st) <= 1e-9 and float(sub_sw) <= 1e-9  # SPEC §9 row 1
