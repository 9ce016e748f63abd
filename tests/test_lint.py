"""The habits as tooling: ruff's pyflakes, import-order and (numpy-convention) docstring rules, configured in
pyproject.toml, hold for the whole repository. ruff is in the test extra, so a missing ruff fails here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."],
                       cwd=REPO, capture_output=True, text=True, encoding="utf-8", timeout=300)
    assert "No module named ruff" not in r.stderr, "ruff is not installed: pip install -e '.[test]'"
    assert r.returncode == 0, r.stdout + r.stderr
