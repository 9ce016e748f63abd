"""Write an analysis result folder atomically: tables (CSV, optionally Parquet), OpenSim ``.sto`` of the torques,
and ``summary.json`` last.

Everything is written into a temporary sibling folder which then replaces the target in one rename, so a crash
or Ctrl-C never leaves a half-written folder that looks complete (a stale temporary folder starts with ``.`` and
holds no ``summary.json`` until the very end). Folder layout (schema ``SCHEMA_VERSION`` of the pipeline)::

    <out>/summary.json                   metadata, settings, detected axes/units/plates, equivalence, peaks
    <out>/tables/<name>.csv              one row per frame (index time_s) unless said otherwise
    <out>/torques.sto                    full-system net joint moments, OpenSim Storage (N·m, signs as in NOTATION)
    <out>/subsystem_torques.sto          the subsystem's ū
    <out>/report.html                    self-contained offline report (format "html")
    <out>/report.pdf                     the same as PDF pages (format "pdf")
    <out>/<trial-stem>.c3d               the input C3D with the results added as points (format "c3d")

The C3D export follows the labels and units of Vicon Nexus's Plug-in Gait outputs, so that tools written for
them (pyCGM2, Polygon, Mokka, btk/ezc3d scripts) can read it: ``LHipAngles`` ... ``RAnkleAngles`` (deg),
``LHipMoment`` ... (N·mm/kg), ``LHipPower`` ... (W/kg), listed in POINT:ANGLES / MOMENTS / POWERS with
POINT:ANGLE_UNITS "deg", MOMENT_UNITS "Nmm", POWER_UNITS "W" (Nexus's unit strings; its values, like ours, are
per kg of body mass). Sagittal plane only: component X holds the flexion/extension value (Nexus's first
component), Y and Z are 0 — except powers, whose total Nexus keeps in Z: our (sagittal = total) power is in both
X and Z. Signs follow Nexus, not docs/NOTATION.md §Conventions, where they differ: angles are the same (hip
and knee flexion +, ankle dorsiflexion +), **moments are negated**: Nexus's X moment is + for hip extensor,
knee extensor and ankle plantarflexor internal moments, the torques of docs/NOTATION.md are + flexor /
dorsiflexor. Powers are the same in both (+ generation). The subsystem's ū is added as
``<Side><Joint>MomentSubsystem`` (same units and signs). Frames outside the analyzed range, and NaN values,
are written with residual -1. The group MOCAP_ID records the signs, units, body mass and software version.
When the file already has points of these names (a Nexus file with Plug-in Gait outputs), every added label
gets the suffix ``_mocap_id`` (pyCGM2's label-suffix style) and the originals are kept.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mocap_id.errors import ValidationError
from mocap_id.io.atomic import atomic_folder

if TYPE_CHECKING:  # numpy only where the C3D export needs it: checking formats stays light
    import numpy as np

#: Formats of a results folder: tables and copies written here, reports rendered by ``mocap_id.report``.
TABLE_FORMATS = ("csv", "parquet", "sto", "c3d")
REPORT_FORMATS = ("html", "pdf")
FORMATS = ("csv", "parquet", "sto", "html", "pdf", "c3d")

#: docs/NOTATION.md coordinate -> Nexus label stem of the joint
_NEXUS_JOINTS = {f"{j}_{s}": f"{s.upper()}{j.capitalize()}" for s in ("l", "r") for j in ("hip", "knee", "ankle")}
#: Nexus's X moment is + extensor (hip, knee) / plantarflexor (ankle): the negative of the torques of
#: docs/NOTATION.md
_NEXUS_MOMENT_SIGN = -1.0
C3D_SIGNS = (
    ("angles: X = the docs/NOTATION.md coordinate in deg (hip flexion +, knee flexion +, ankle dorsiflexion +), "
     "as in Nexus"),
    ("moments: X = -(docs/NOTATION.md torque) in N.mm/kg: + hip extensor, + knee extensor, + ankle plantarflexor "
     "internal moment, as in Nexus (mocap_id tables: + flexor / dorsiflexor)"),
    "powers: X = Z = torque x angular velocity in W/kg, + generation (Nexus keeps the total power in Z)",
    "the other components are 0: sagittal plane only")


def check_output_folder(path: str | Path) -> Path:
    """Check, before any work, that a results folder can be written at ``path``: a folder or nothing there.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Path

    Raises
    ------
    InputFileError
        ``path`` exists as a file (it is never replaced or hidden), or its parent exists as a file.
    """
    from mocap_id.io.atomic import check_not_a_file

    p = Path(path)
    check_not_a_file(p)
    for parent in p.parents:
        if parent.exists():
            check_not_a_file(parent, "output folder's parent")
            break
    return p


def check_formats(formats: Iterable[str], result: Any | None = None) -> list[str]:
    """The requested output formats, lower-cased; :class:`ValidationError` for an unknown one, or for ``c3d`` when
    ``result`` was not computed from a C3D file."""
    fmts = [f.strip().lower() for f in formats]
    bad = sorted(set(fmts) - set(FORMATS))
    if bad:
        raise ValidationError(f"unknown output format(s) {', '.join(bad)}; expected some of "
                              f"{', '.join(FORMATS)}")
    if "c3d" in fmts and result is not None:
        check_c3d_source(result)
    return fmts


def write_results(result: Any, out_dir: str | Path, formats: Iterable[str] = ("csv", "sto")) -> Path:
    """Write ``result`` (an ``AnalysisResult`` or ``ProsthesisResult``) to ``out_dir``; returns the folder.

    The table formats only (``TABLE_FORMATS``): writing files never renders a report. A results folder with
    reports is written by ``mocap_id.app.analyze.write_results_and_reports``, which calls
    :func:`write_result_files`, the renderer and :func:`write_summary` in turn.
    """
    fmts = check_formats(formats, result)
    reports = [f for f in fmts if f in REPORT_FORMATS]
    if reports:
        raise ValidationError(f"write_results writes tables only, not {', '.join(reports)} reports: use "
                              "mocap_id.app.analyze.write_results_and_reports for a folder with reports")
    out = Path(out_dir)
    with atomic_folder(out) as tmp:
        write_result_files(result, tmp, fmts)
        write_summary(result, tmp)
    return out


def write_result_files(result: Any, folder: Path, formats: Iterable[str]) -> None:
    """Write ``result``'s tables (``csv``, ``parquet``), ``.sto`` torques and C3D copy into ``folder`` (a results
    folder being written; ``summary.json`` comes last, from :func:`write_summary`)."""
    fmts = list(formats)
    tables = result.tables()
    (folder / "tables").mkdir()
    if "csv" in fmts:
        for name, df in tables.items():
            df.to_csv(folder / "tables" / f"{name}.csv", float_format="%.10g")
    if "parquet" in fmts:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ValidationError("Parquet output needs the 'pyarrow' package (pip install pyarrow)") from None
        for name, df in tables.items():
            df.to_parquet(folder / "tables" / f"{name}.parquet")
    if "sto" in fmts:
        from mocap_id.io.opensim import write_sto

        for name in ("torques", "subsystem_torques"):
            if name in tables:
                df = tables[name]
                write_sto(folder / f"{name}.sto", df.index.to_numpy(),
                          {f"{c}_moment": df[c].to_numpy() for c in df.columns}, name=name)
    if "c3d" in fmts:
        write_results_c3d(result, folder / f"{Path(str(result.trial)).stem}.c3d")


def write_summary(result: Any, folder: Path) -> Path:
    """Write ``<folder>/summary.json`` (strict JSON: no NaN); the last file of a results folder."""
    path = folder / "summary.json"
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(result.summary(), fh, indent=2, allow_nan=False)
    return path


def check_c3d_source(result: Any) -> Path:
    """The C3D file ``result`` was computed from, or :class:`ValidationError` when its trial was not a C3D file.

    The C3D export is a copy of the input file with the results added; a TRC marker file or OpenSim IK input
    has no C3D to copy (its analogs, plates and events are not in mocap_id's hands), so it is refused rather
    than half-made.
    """
    file_md = dict(result.metadata.get("file", {}) or {})
    src = Path(str(file_md.get("file") or result.trial))
    fmt = str(file_md.get("format", "")).upper()
    if fmt != "C3D" or src.suffix.lower() != ".c3d":
        what = fmt or (src.suffix.lstrip(".").upper() or "not a file")
        raise ValidationError(f"output format c3d needs a C3D trial: it writes a copy of the input C3D with the "
                              f"results added, and '{result.trial}' is {what}; use csv, sto or parquet for "
                              f"TRC or IK input")
    return src


def c3d_points(result: Any) -> tuple[dict[str, np.ndarray], dict[str, str], dict[str, list[str]]]:
    """The results as Nexus-style C3D points on the *file's* frames: ``(points, descriptions, groups)``.

    ``points[label]`` is (n_file_frames, 3) in deg, N·mm/kg or W/kg with Nexus's signs (module docstring), NaN
    outside the analyzed frames; ``groups`` maps ANGLES / MOMENTS / POWERS to their labels.
    """
    import numpy as np

    md = result.metadata
    frames = md["analyzed_frames"]
    first, count, total = int(frames["first"]), int(frames["count"]), int(frames["of"])
    mass = float(md["subject"]["mass_kg"])
    names = list(result.names)
    points: dict[str, np.ndarray] = {}
    desc: dict[str, str] = {}
    groups: dict[str, list[str]] = {"ANGLES": [], "MOMENTS": [], "POWERS": []}

    def put(label: str, group: str, x: np.ndarray, text: str, z_too: bool = False) -> None:
        arr = np.full((total, 3), np.nan)
        x = np.asarray(x, dtype=float)
        arr[first:first + count, 0] = x
        arr[first:first + count, 1] = np.where(np.isfinite(x), 0.0, np.nan)
        arr[first:first + count, 2] = x if z_too else np.where(np.isfinite(x), 0.0, np.nan)
        points[label] = arr
        desc[label] = text
        groups[group].append(label)

    for j, stem in _NEXUS_JOINTS.items():
        if j in names:
            put(f"{stem}Angles", "ANGLES", np.degrees(result.q[:, names.index(j)]),
                f"{j} angle, deg (X; + flexion / dorsiflexion)")
    full = getattr(result, "full", None)
    if full is not None:
        # the result's torque(): NaN (residual -1) in the frames whose kinetics are invalid (docs/FORMATS.md
        # §Frame status), as in the result tables
        torque = getattr(result, "torque", full.torque)
        for j, stem in _NEXUS_JOINTS.items():
            if j in full.actuated:
                put(f"{stem}Moment", "MOMENTS", _NEXUS_MOMENT_SIGN * torque(j) * 1000.0 / mass,
                    f"{j} net internal moment, N.mm/kg (X; + extensor / plantarflexor, Nexus signs)")
        for j, stem in _NEXUS_JOINTS.items():
            if j in full.actuated and j in names:
                power = torque(j) * result.v[:, names.index(j)] / mass
                put(f"{stem}Power", "POWERS", power, f"{j} power, W/kg (X and Z; + generation)", z_too=True)
    sub = getattr(result, "sub", None)
    if sub is not None:
        for i, j in enumerate(sub.names):
            if j in _NEXUS_JOINTS:
                ok = result.joint_valid(j) if hasattr(result, "joint_valid") else True
                put(f"{_NEXUS_JOINTS[j]}MomentSubsystem", "MOMENTS",
                    _NEXUS_MOMENT_SIGN * np.where(ok, np.asarray(sub.u_bar)[:, i], np.nan) * 1000.0 / mass,
                    f"{j} subsystem torque u_bar, N.mm/kg (X; Nexus signs)")
    return points, desc, groups


def write_results_c3d(result: Any, dest: str | Path) -> Path:
    """Write the input C3D of ``result`` with its angles, moments and powers added as points (module docstring),
    atomically, to ``dest``."""
    from mocap_id._version import __version__
    from mocap_id.io.c3d import write_c3d_with_points

    src = check_c3d_source(result)
    file_md = result.metadata["file"]
    points, desc, groups = c3d_points(result)
    existing = set(file_md.get("point_labels_as_written") or [])
    if existing & set(points):  # e.g. a Nexus file that already holds Plug-in Gait outputs: keep them
        rename = {lab: f"{lab}_mocap_id" for lab in points}
        points = {rename[k]: v for k, v in points.items()}
        desc = {rename[k]: v for k, v in desc.items()}
        groups = {g: [rename[k] for k in labs] for g, labs in groups.items()}
    mass = float(result.metadata["subject"]["mass_kg"])
    fr = result.metadata["analyzed_frames"]
    k0, k1 = int(fr["first"]) + 1, int(fr["first"]) + int(fr["count"])
    params = [("POINT", g, labs, "append") for g, labs in groups.items() if labs]
    params += [("POINT", "ANGLE_UNITS", ["deg"], "set"), ("POINT", "MOMENT_UNITS", ["Nmm"], "set"),
               ("POINT", "POWER_UNITS", ["W"], "set"),
               ("MOCAP_ID", "SIGNS", list(C3D_SIGNS), "replace"),
               ("MOCAP_ID", "UNITS", ["angles deg", ("moments N.mm per kg of body mass (POINT:MOMENT_UNITS Nmm, "
                                                     "per kg as in Nexus)"), "powers W per kg (POINT:POWER_UNITS W)"], "replace"),
               ("MOCAP_ID", "BODY_MASS_KG", [f"{mass:.6g}"], "replace"),
               ("MOCAP_ID", "VERSION", [f"mocap_id {__version__}"], "replace"),
               ("MOCAP_ID", "FRAMES", [(f"analyzed frames {k0}-{k1} of the file (counted from 1); the others "
                                        "have residual -1")], "replace")]
    n_points = int(file_md.get("n_points", len(existing)))
    return write_c3d_with_points(src, dest, points, descriptions=desc, parameters=params,
                                 expected_frames=int(result.metadata["analyzed_frames"]["of"]),
                                 expected_points=n_points)
