"""Reading TOML files, with errors that name the file (the only TOML reader of the project)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from mocap_id.errors import InputFileError, MissingFileError


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file, raising :class:`MocapIdError` subclasses that name the file."""
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"{what} file '{p}' does not exist")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{what} file '{p}' is not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{what} file '{p}' cannot be read: {exc}") from None
