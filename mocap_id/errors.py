"""Error hierarchy of mocap_id.

Every problem with a user's data or files is raised once, at the public boundary, as a subclass of
:class:`MocapIdError` that says *what* was wrong, *where* (file, field, frames) and *what was expected*.
The CLI turns any :class:`MocapIdError` into a one-line message and exit
code 1 (docs/FORMATS.md §Command line). Subclasses also derive from the matching built-in (``ValueError``,
``KeyError``, ``FileNotFoundError``) so that generic ``except ValueError`` code keeps working.
"""

from __future__ import annotations


class MocapIdError(Exception):
    """Base class of every error mocap_id raises on bad input."""

    def __str__(self) -> str:  # KeyError would otherwise wrap the message in quotes
        return str(self.args[0]) if self.args else self.__class__.__name__


class InputFileError(MocapIdError, ValueError):
    """A file is missing, unreadable, truncated or not of the expected format."""


class MissingFileError(InputFileError, FileNotFoundError):
    """A file named by the user does not exist."""


class ValidationError(MocapIdError, ValueError):
    """A value in a definition (subject, prosthesis, table, settings) is out of range or inconsistent."""


class MissingFieldError(MocapIdError, KeyError):
    """A required field, column, marker or channel is absent."""


class DataQualityError(MocapIdError, ValueError):
    """Recorded data cannot be used as asked (gaps too long, all-NaN markers, rates that do not match)."""


def where(source: object | None) -> str:
    """Format a source (path or label) for an error message: ``" in 'file.toml'"`` or ``""``."""
    return f" in '{source}'" if source else ""
