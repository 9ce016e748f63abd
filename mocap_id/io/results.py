"""Write an analysis result folder atomically: tables (CSV, optionally Parquet), OpenSim ``.sto`` of the torques,
and ``summary.json`` last.

Everything is written into a temporary sibling folder which then replaces the target in one rename, so a crash
or Ctrl-C never leaves a half-written folder that looks complete (a stale temporary folder starts with ``.`` and
holds no ``summary.json`` until the very end). Folder layout (schema ``SCHEMA_VERSION`` of the pipeline)::

    <out>/summary.json                   metadata, settings, detected axes/units/plates, equivalence, peaks
    <out>/tables/<name>.csv              one row per frame (index time_s) unless said otherwise
    <out>/torques.sto                    full-system net joint moments, OpenSim Storage (N·m, SPEC §6 signs)
    <out>/subsystem_torques.sto          the subsystem's ū
    <out>/report.html                    self-contained offline report (format "html")
    <out>/report.pdf                     the same as PDF pages (format "pdf")
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mocap_id.errors import InputFileError, ValidationError

FORMATS = ("csv", "parquet", "sto", "html", "pdf")


def write_results(result: Any, out_dir: str | Path, formats: Iterable[str] = ("csv", "sto")) -> Path:
    """Write ``result`` (an ``AnalysisResult`` or ``ProsthesisResult``) to ``out_dir``; returns the folder."""
    fmts = [f.strip().lower() for f in formats]
    bad = sorted(set(fmts) - set(FORMATS) - {"c3d"})
    if bad:
        raise ValidationError(f"unknown output format(s) {', '.join(bad)}; expected some of "
                              f"{', '.join(FORMATS)}")
    unsupported = sorted(set(fmts) & {"c3d"})
    if unsupported:
        raise ValidationError(f"output format(s) {', '.join(unsupported)} are not available yet (C3D export comes "
                              "with the reporting work); use csv, parquet, sto, html or pdf")
    out = Path(out_dir)
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"cannot create output folder '{parent}': {exc}") from None
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    try:
        tables = result.tables()
        (tmp / "tables").mkdir()
        if "csv" in fmts:
            for name, df in tables.items():
                df.to_csv(tmp / "tables" / f"{name}.csv", float_format="%.10g")
        if "parquet" in fmts:
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ValidationError("Parquet output needs the 'pyarrow' package (pip install pyarrow)") from None
            for name, df in tables.items():
                df.to_parquet(tmp / "tables" / f"{name}.parquet")
        if "sto" in fmts:
            from mocap_id.io.opensim import write_sto

            for name in ("torques", "subsystem_torques"):
                if name in tables:
                    df = tables[name]
                    write_sto(tmp / f"{name}.sto", df.index.to_numpy(),
                              {f"{c}_moment": df[c].to_numpy() for c in df.columns}, name=name)
        if "html" in fmts or "pdf" in fmts:  # rendered into the temporary folder, before the final rename
            from mocap_id.report import render_reports

            render_reports(result, tmp, [f for f in fmts if f in ("html", "pdf")])
        with open(tmp / "summary.json", "w", encoding="utf-8") as fh:
            json.dump(result.summary(), fh, indent=2, allow_nan=False)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _replace_dir(src: Path, dst: Path) -> None:
    """Move ``src`` to ``dst`` replacing any existing folder, with at most one rename visible at a time."""
    if dst.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{dst.name}.old-", dir=dst.parent))
        old.rmdir()
        os.replace(dst, old)
        os.replace(src, dst)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(src, dst)
