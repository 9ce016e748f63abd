"""Documented examples run and say what the docs claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_sensitivity_example_shows_the_papers_argument():
    r = subprocess.run([sys.executable, str(REPO / "docs" / "examples" / "sensitivity.py")], capture_output=True,
                       text=True, encoding="utf-8", timeout=120)
    assert r.returncode == 0, r.stderr
    rows = re.findall(r"stance\s+([0-9.e+-]+) N·m\s+swing ([0-9.e+-]+) N·m \| subsystem\s+stance ([0-9.e+-]+)\s+"
                      r"swing ([0-9.e+-]+)", r.stdout)
    assert len(rows) == 2, r.stdout
    for full_st, full_sw, sub_st, sub_sw in rows:
        assert float(full_st) > 1.0  # the wrong human model shows in prosthesis stance
        assert float(full_sw) <= 1e-9 and float(sub_st) <= 1e-9 and float(sub_sw) <= 1e-9  # docs/FORMATS.md §Tolerances row 1


@pytest.mark.slow
def test_api_tour_runs_and_reports_the_identities(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "docs" / "examples" / "api_tour.py"), str(tmp_path)],
                       capture_output=True, text=True, encoding="utf-8", timeout=900)
    assert r.returncode == 0, r.stderr
    assert "model check: passed" in r.stdout
    eq = float(re.search(r"equivalence on 50 random states: ([0-9.e+-]+)", r.stdout).group(1))
    assert eq <= 1e-9  # docs/FORMATS.md §Tolerances row 1
    assert "contact violations 0" in r.stdout and (tmp_path / "simulate" / "summary.json").is_file()
