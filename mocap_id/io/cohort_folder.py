"""Reading a batch output folder for the cohort report: ``batch_summary.json``, ``cohort.csv``,
``cohort_cycles.csv`` and each successful trial's ``summary.json`` (which side is prosthetic), as
:class:`CohortData`. ``mocap_id.report.cohort`` renders it; ``mocap_id.app.batch`` writes the folder.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from mocap_id.errors import InputFileError
from mocap_id.io.result_folder import read_json_document

_SIDE_NAME = {"l": "left", "r": "right"}


@dataclass(frozen=True)
class TrialSide:
    """Which side of one trial is the prosthetic one (``None`` if the summary does not say)."""

    prosthetic: str | None
    able_bodied: bool
    subject: Mapping[str, Any] = field(default_factory=dict)

    def role(self, s: str) -> str:
        """'prosthetic' / 'intact', or 'virtual socket side' / 'other side' for an able-bodied subject."""
        if self.prosthetic is None:
            return _SIDE_NAME.get(s, s)
        if s == self.prosthetic:
            return "virtual socket side" if self.able_bodied else "prosthetic"
        return "other side" if self.able_bodied else "intact"

    @property
    def intact(self) -> str:
        """The other side, ``"l"`` or ``"r"`` (``"l"`` when the prosthetic side is unknown)."""
        return "r" if self.prosthetic == "l" else "l"

    @property
    def prosthetic_or_right(self) -> str:
        """The prosthetic side, ``"r"`` when unknown."""
        return self.prosthetic or "r"


@dataclass(frozen=True)
class CohortData:
    """What a cohort report shows: the batch record, ``cohort.csv``, ``cohort_cycles.csv`` and per-trial sides.

    Attributes
    ----------
    folder : Path
        The batch output folder.
    batch : Mapping
        ``batch_summary.json`` (or :meth:`mocap_id.app.batch.BatchSummary.to_dict`).
    table : DataFrame
        ``cohort.csv`` (one row per successful trial; ``subject_id`` and ``trial`` as strings).
    cycles : DataFrame
        ``cohort_cycles.csv``.
    sides : Mapping
        ``(subject_id, trial stem) -> TrialSide`` for every successful trial.
    """

    folder: Path
    batch: Mapping[str, Any]
    table: pd.DataFrame
    cycles: pd.DataFrame
    sides: Mapping[tuple[str, str], TrialSide]

    @property
    def records(self) -> list[Mapping[str, Any]]:
        """The trial records of ``batch``."""
        return [t for t in self.batch.get("trials", []) if isinstance(t, Mapping)]

    @property
    def failures(self) -> list[Mapping[str, Any]]:
        """The records of the failed trials."""
        return [t for t in self.records if t.get("status") == "failed"]

    @property
    def subjects(self) -> list[str]:
        """Subject ids in manifest order (every subject of the batch, failed or not)."""
        return list(dict.fromkeys(str(t.get("subject_id")) for t in self.records))

    def side(self, sid: str, trial: str) -> TrialSide:
        """The :class:`TrialSide` of a trial (side unknown if it has none)."""
        return self.sides.get((sid, trial), TrialSide(None, False))


def _read_csv(path: Path, what: str) -> pd.DataFrame:
    if not path.is_file():
        raise InputFileError(f"'{path.parent}' has no {path.name} ({what}); it is written when 'mocap-id batch' "
                             "finishes — rerun the batch (with --resume to keep the finished trials)")
    try:
        return pd.read_csv(path, dtype={"subject_id": str, "trial": str})
    except (OSError, ValueError) as exc:
        raise InputFileError(f"cannot read '{path}': {exc}") from None


def load_cohort(folder: str | os.PathLike, batch: Mapping[str, Any] | None = None) -> CohortData:
    """Read a batch output folder (``batch_summary.json`` unless ``batch`` is given, ``cohort.csv``,
    ``cohort_cycles.csv`` and the successful trials' ``summary.json``)."""
    root = Path(folder)
    if batch is None:
        p = root / "batch_summary.json"
        batch = read_json_document(p, f"'{root}' is not a batch output folder: no batch_summary.json (expected "
                                      "the folder that 'mocap-id batch' wrote)")
        if not isinstance(batch, Mapping) or not isinstance(batch.get("trials"), list):
            raise InputFileError(f"'{p}' is not a batch record (no list of trials)")
    table_ = _read_csv(root / "cohort.csv", "the cohort table")
    cycles = _read_csv(root / "cohort_cycles.csv", "the cohort's gait cycles")
    sides: dict[tuple[str, str], TrialSide] = {}
    for t in batch.get("trials", []):
        if not isinstance(t, Mapping) or t.get("status") != "ok":
            continue
        try:
            s = json.loads((root / str(t.get("out")) / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            s = {}
        ps = next((j[-1] for j in s.get("subsystem_joints") or () if j.endswith(("_l", "_r"))), None)
        sides[(str(t.get("subject_id")), str(t.get("stem")))] = TrialSide(
            prosthetic=ps, able_bodied=s.get("prosthesis") is None, subject=s.get("subject") or {})
    return CohortData(folder=root, batch=batch, table=table_, cycles=cycles, sides=sides)
