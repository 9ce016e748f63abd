"""OpenSim's own Scale → IK → ID on the Rajagopal et al. (2016) example data (OpenSim's example models), run with
the test extra's ``opensim`` wheel in a subprocess, as the data's upstream pipeline does — the reference the tool's
moments are compared with (docs/VALIDATION.md).

The upstream ID setup reads RRA-adjusted kinematics and model, which the example does not include; the reference
here is the ID of the IK result on the scaled model with the ExternalLoads file, the coordinates low-pass filtered
at 6 Hz (the OpenSim documentation's default for gait), inside the setup's time range."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

#: ID time ranges of the upstream setups (ID/id_setup_*.xml), s.
ID_TIME_RANGE = {"walk": (0.45, 1.8), "run": (0.832, 1.546)}
#: Subject height (m) and mass (kg) of the upstream scale setups.
SUBJECT = {"walk": (1.829, 85.0668), "run": (1.800, 72.840)}
#: Static trial per motion.
STATIC = {"walk": "static_walk_1.trc", "run": "static_run.trc"}
#: Low-pass cut-off for the IK coordinates in ID, Hz.
ID_LOWPASS_HZ = 6.0

_SCRIPT = textwrap.dedent("""
    import os, sys
    import opensim as osim
    base, which, lowpass = sys.argv[1], sys.argv[2], float(sys.argv[3])
    os.chdir(os.path.join(base, "Scale"))
    if which == "walk":
        osim.ScaleTool("scale_setup_walk_scaleOnly.xml").run()
        osim.ScaleTool("scale_setup_walk.xml").run()
    else:
        osim.ScaleTool("scale_setup_run.xml").run()
    os.chdir(os.path.join(base, "IK"))
    os.makedirs("results_" + which, exist_ok=True)
    osim.InverseKinematicsTool("ik_setup_" + which + ".xml").run()
    os.chdir(os.path.join(base, "ID"))
    tool = osim.InverseDynamicsTool("id_setup_" + which + ".xml")
    tool.setModelFileName(os.path.join(base, "Scale", "subject_scaled_" + which + ".osim"))
    tool.setCoordinatesFileName(os.path.join(base, "IK", "results_" + which, "ik_output_" + which + ".mot"))
    tool.setLowpassCutoffFrequency(lowpass)
    tool.setResultsDir(os.path.join(base, "ID", "results_" + which))
    tool.setOutputGenForceFileName("inverse_dynamics.sto")
    tool.run()
""")


def run_pipeline(raj: Path, base: Path, which: str) -> dict[str, Path]:
    """OpenSim Scale → IK → ID for ``which`` ("walk" or "run") in a copy of the data under ``base``.

    Tests do not call this directly: the session fixture ``opensim_ref`` (tests/conftest.py) runs it once per trial
    per test session and every module shares the result (the pipeline takes minutes; nothing downstream writes
    into ``base``).

    Returns
    -------
    dict
        ``ik`` (IK coordinates .mot), ``model`` (scaled .osim) and ``id`` (the generalized forces .sto, N·m).
    """
    pytest.importorskip("opensim")
    if not base.exists():
        for sub in ("ExpData", "IK", "ID", "Scale", "Model"):
            shutil.copytree(raj / sub, base / sub)
        for f in base.rglob("*"):
            f.chmod(0o755 if f.is_dir() else 0o644)
        shutil.copy(raj / "Model" / "Rajagopal2016.osim", base / "generic_unscaled.osim")
    r = subprocess.run([sys.executable, "-c", _SCRIPT, str(base), which, str(ID_LOWPASS_HZ)], capture_output=True,
                       text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    return {"ik": base / "IK" / f"results_{which}" / f"ik_output_{which}.mot",
            "model": base / "Scale" / f"subject_scaled_{which}.osim",
            "id": base / "ID" / f"results_{which}" / "inverse_dynamics.sto"}


def read_id(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """OpenSim's ID output: time (s) and the sagittal moments per joint of the project's names (N·m; the project's
    signs: hip and knee flexor +, ankle dorsiflexor +; Rajagopal's knee_angle is + in flexion)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    cols = lines[k + 1].split("\t")
    data = np.array([[float(x) for x in ln.split("\t")] for ln in lines[k + 2:] if ln.strip()])
    col = {c.strip(): data[:, i] for i, c in enumerate(cols)}
    out = {}
    for s in "lr":
        out[f"hip_{s}"] = col[f"hip_flexion_{s}_moment"]
        out[f"knee_{s}"] = col[f"knee_angle_{s}_moment"]
        out[f"ankle_{s}"] = col[f"ankle_angle_{s}_moment"]
    return col["time"], out


def compare(t_ref: np.ndarray, ref: dict[str, np.ndarray], t: np.ndarray, tau: dict[str, np.ndarray],
            time_range: tuple[float, float]) -> dict[str, dict[str, float]]:
    """Pearson r and RMS difference as % of the reference's peak |moment|, per joint, inside ``time_range``, the
    tool's moments interpolated to the reference's time stamps (frames where the tool reports NaN left out:
    ``frames`` of the ``inside`` reference frames were compared)."""
    inside = (t_ref >= time_range[0] - 1e-9) & (t_ref <= time_range[1] + 1e-9)
    out = {}
    for j, r in ref.items():
        y = np.interp(t_ref[inside], t, tau[j], left=np.nan, right=np.nan)
        x = r[inside]
        ok = np.isfinite(y)
        x, y = x[ok], y[ok]
        rr = float(np.corrcoef(x, y)[0, 1])
        rms = float(np.sqrt(np.mean((y - x) ** 2)) / np.max(np.abs(x)) * 100)
        out[j] = {"r": rr, "rms_pct": rms, "frames": int(ok.sum()), "inside": int(inside.sum())}
    return out
