"""What the CLI benchmarks share: the installed ``mocap-id`` console script beside this interpreter."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path


def mocap_id_exe() -> str | None:
    """Path of the ``mocap-id`` console script of this interpreter's environment (else on PATH), or None."""
    beside = Path(sys.executable).parent / "mocap-id"
    return str(beside) if beside.exists() else shutil.which("mocap-id")
