"""Atomic file writes: write to a temporary file in the target folder, flush it to disk, then ``os.replace``
it onto the target — so a crash or Ctrl-C never leaves a half-written file under the final name, and an earlier
file of that name stays intact until the new one is complete."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable

from mocap_id.errors import MissingFileError


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], what: str, suffix: str = ".tmp") -> Path:
    """Call ``write(tmp)`` with a temporary path in ``path``'s folder, fsync it, then replace ``path``.

    ``suffix`` lets writers that insist on an extension (ezc3d appends ``.c3d`` otherwise) have it. The folder must
    exist (:class:`MissingFileError` naming it otherwise); the temporary file is removed on any failure.
    """
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise MissingFileError(f"cannot write {what} '{p}': folder '{folder}' does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=folder)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return p


def atomic_write_text(path: str | os.PathLike, text: str, what: str = "file") -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) atomically; see :func:`atomic_write`."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)

    return atomic_write(path, write, what)
