"""A results folder read back (CSV tables and ``summary.json``, as :func:`mocap_id.io.results.write_results`
writes them) as something the report renderers accept: re-rendering without recomputing (``mocap-id report``).

>>> # doctest: +SKIP
>>> from mocap_id.io.result_folder import load_results
>>> from mocap_id.report import render_reports
>>> render_reports(load_results("reports/Gait"), "reports/Gait")
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from mocap_id.errors import InputFileError


@dataclass(frozen=True)
class SavedProsthesis:
    """A prosthesis-only result read back from its folder: ``tables()`` and ``summary()`` as written."""

    folder: Path
    _tables: dict = field(repr=False)
    _summary: dict = field(repr=False)

    def tables(self) -> dict[str, pd.DataFrame]:
        """The tables as read (a new dict)."""
        return dict(self._tables)

    def summary(self) -> dict[str, Any]:
        """``summary.json`` as read (a new dict)."""
        return dict(self._summary)

    @property
    def trial(self) -> str:
        """Source of the trial (the folder name when the summary does not say)."""
        return str(self._summary.get("trial", self.folder.name))

    @property
    def metadata(self) -> dict[str, Any]:
        """``summary.json`` as read."""
        return self._summary

    @property
    def subsystem_joints(self) -> tuple[str, ...]:
        """Prosthesis (subsystem) joint names, from the summary or the ``subsystem_torques`` columns."""
        joints = self._summary.get("subsystem_joints")
        if joints:
            return tuple(joints)
        sub = self._tables.get("subsystem_torques")
        return tuple(sub.columns) if sub is not None else ()

    @property
    def source(self) -> str:
        """Which sensor gave the foot load (``"?"`` when the summary does not say)."""
        return str(self._summary.get("subsystem_source", "?"))


@dataclass(frozen=True)
class SavedAnalysis(SavedProsthesis):
    """A full analysis read back from its folder (it has the full system's ``torques`` table)."""

    full: None = None  # marks a full analysis for the report's page list; the dynamics are not reloaded

    @property
    def names(self) -> tuple[str, ...]:
        """Full-system coordinate names (the ``kinematics`` columns without ``_vel`` / ``_acc``)."""
        kin = self._tables["kinematics"]
        return tuple(c for c in kin.columns if not c.endswith(("_vel", "_acc")))


def read_json_document(path: Path, missing: str) -> Any:
    """Parse the JSON file ``path`` that a folder written by mocap_id must hold; :class:`InputFileError` with
    ``missing`` when it is absent, or naming the file when it cannot be read or parsed."""
    if not path.is_file():
        raise InputFileError(missing)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputFileError(f"cannot read '{path}': {exc}") from None


def load_results(folder: str | Path) -> SavedProsthesis:
    """Read ``<folder>/summary.json`` and ``<folder>/tables/*.csv`` (written with the ``csv`` format)."""
    root = Path(folder)
    summary = read_json_document(root / "summary.json", f"'{root}' is not a results folder: no summary.json "
                                 "(expected the folder that 'mocap-id analyze' wrote)")
    csvs = sorted((root / "tables").glob("*.csv"))
    if not csvs:
        raise InputFileError(f"results folder '{root}' has no tables/*.csv (re-rendering needs the csv format)")
    tables = {p.stem: pd.read_csv(p, index_col=0) for p in csvs}
    cls = SavedAnalysis if "torques" in tables else SavedProsthesis
    return cls(folder=root, _tables=tables, _summary=summary)
