"""Gait files: a :class:`~mocap_id.control.gait.Gait` as TOML, with where it came from and how valid it is.

Layout::

    format = "mocap-id gait"
    schema_version = 1
    [gait]            # Gait.to_dict(): degree, eps_1_s, notes, outputs, [gait.pt], [gait.pw]
    [provenance]      # software version, subject and prosthesis used, command settings (optional)
    [design]          # the optimizer's constraint report (optional; GaitOptimization.report())

Only ``[gait]`` is read back into the controller; the other tables are for people (and the report).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mocap_id._plain import plain
from mocap_id.control.gait import Gait
from mocap_id.errors import InputFileError, MocapIdError
from mocap_id.io.atomic import atomic_write_text
from mocap_id.io.toml import read_toml

FORMAT = "mocap-id gait"
SCHEMA_VERSION = 1


def write_gait(path: str | Path, gait: Gait, *, provenance: dict | None = None,
               design: dict | None = None) -> Path:
    """Write ``gait`` (and optional provenance and design report tables) atomically to ``path``."""
    import tomli_w

    doc = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "gait": gait.to_dict()}
    if provenance:
        doc["provenance"] = provenance
    if design:
        doc["design"] = design
    return atomic_write_text(path, tomli_w.dumps(plain(doc, toml=True)), what="gait file")


def read_gait_document(path: str | Path) -> dict[str, Any]:
    """The whole gait file as a dict (after checking its format line)."""
    p = Path(path)
    if p.suffix.lower() != ".toml":
        raise InputFileError(f"gait file '{p}' must be a .toml file (got '{p.suffix or 'no extension'}')")
    doc = read_toml(p, "gait")
    fmt = doc.get("format")
    if fmt is not None and fmt != FORMAT:
        raise InputFileError(f"gait file '{p}': format is {fmt!r}, expected {FORMAT!r}")
    if "gait" not in doc:
        raise InputFileError(f"gait file '{p}' has no [gait] table (the layout is in docs/FORMATS.md §Gait file)")
    return doc


def read_gait(path: str | Path) -> Gait:
    """Read the ``[gait]`` table of a gait file; errors name the file and the field."""
    doc = read_gait_document(path)
    try:
        return Gait.from_dict(doc["gait"], source=f"gait file '{path}' [gait]")
    except MocapIdError:
        raise
    except (TypeError, ValueError) as exc:  # a malformed number deep inside a table
        raise InputFileError(f"gait file '{path}' [gait]: {exc}") from None
