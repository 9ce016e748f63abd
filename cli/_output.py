"""How much a command prints: ``--quiet`` / ``--verbose`` (``-q`` / ``-v``), reusable by every command.

Three levels (docs/FORMATS.md §Command line: stdout carries the result, everything else goes to stderr, so
``--json`` keeps stdout to exactly one JSON object at every level):

- **quiet**: errors only (they are printed by :func:`mocap_id.cli.app.main`, one line, exit 1). No result text,
  no warnings, no progress bar; with ``--json`` still the one JSON object on stdout.
- **normal** (default): the one-line result summary per trial on stdout; each warning as one line on stderr
  (``mocap-id: warning: ...``); a progress bar on stderr for work over several items, only when stderr is a
  terminal.
- **verbose**: also what was detected and decided (axes, units, plates, filter, tables, events, timings per
  stage) as ``mocap-id: ...`` lines on stderr as each item finishes. These lines replace the progress bar.

A command takes the two options and runs its body inside an :class:`Output`::

    @app.command("thing")
    def thing_cmd(..., quiet: bool = QuietOpt, verbose: bool = VerboseOpt) -> None:
        with Output.open(quiet, verbose) as out:   # usage error (exit 2) if both are given
            ...
            out.result(outcome.to_text())

Only ``typer``/``click`` and the standard library are imported here, so ``mocap-id --help`` stays fast.
"""

from __future__ import annotations

import shutil
import sys
import warnings
from contextlib import contextmanager
from typing import Callable, Iterator

import typer

QUIET, NORMAL, VERBOSE = 0, 1, 2

QuietOpt = typer.Option(False, "--quiet", "-q", help="Print only errors (with --json, still the one JSON object "
                        "on stdout): no summary, warnings or progress bar.")
VerboseOpt = typer.Option(False, "--verbose", "-v", help="Also print what was detected and decided (axes, units, "
                          "plates, filter, tables, events, timings per stage) on stderr.")


def one_line(message: object) -> str:
    """``message`` as a single line (newlines and runs of blanks folded into one space)."""
    return " ".join(str(message).split())


def warning_line(message: object) -> str:
    """How every warning is printed: ``mocap-id: warning: <message on one line>``."""
    return f"mocap-id: warning: {one_line(message)}"


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A :data:`warnings.showwarning` replacement: one line on stderr, no source location."""
    typer.echo(warning_line(message), err=True)


class Output:
    """Where and how much a command prints (see the module docstring for the three levels).

    Use ``with Output.open(quiet, verbose) as out:`` around a command's body: :meth:`open` checks the flags, and
    inside the block Python warnings go through :meth:`warning`; the previous handler is restored on leaving it
    (which matters when the app runs in-process, e.g. under ``typer.testing.CliRunner``).
    """

    def __init__(self, level: int = NORMAL, *, as_json: bool = False) -> None:
        self.level = level
        self.as_json = as_json
        self._bar = None
        self._previous_showwarning = None

    @classmethod
    def open(cls, quiet: bool = False, verbose: bool = False, *, as_json: bool = False) -> "Output":
        """The output of a command given its ``--quiet`` / ``--verbose`` flags (both: a usage error, exit 2)."""
        if quiet and verbose:
            # BadParameter is a click UsageError: click prints the usage line and
            # exits 2 (docs/FORMATS.md §Command line)
            raise typer.BadParameter("cannot be used together", param_hint="'--quiet' / '--verbose'")
        return cls(QUIET if quiet else VERBOSE if verbose else NORMAL, as_json=as_json)

    def __enter__(self) -> "Output":
        self._previous_showwarning = warnings.showwarning

        def _show(message, category, filename, lineno, file=None, line=None):
            self.warning(message)

        warnings.showwarning = _show
        return self

    def __exit__(self, *exc) -> None:
        warnings.showwarning = self._previous_showwarning

    @property
    def quiet(self) -> bool:
        return self.level <= QUIET

    @property
    def verbose(self) -> bool:
        return self.level >= VERBOSE

    # ------------------------------------------------------------------ stdout: the result
    def result(self, text: str) -> None:
        """The result summary on stdout (not when quiet; not with ``--json``, which prints the object instead)."""
        if not self.quiet and not self.as_json and text:
            typer.echo(text)

    # ------------------------------------------------------------------ stderr: everything else
    def warning(self, message: object) -> None:
        if not self.quiet:
            self._err(warning_line(message))

    def detail(self, text: str) -> None:
        """A line of what was detected or decided (verbose only)."""
        if self.verbose:
            self._err(f"mocap-id: {one_line(text)}")

    def details(self, lines) -> None:
        for line in lines:
            self.detail(line)

    def _err(self, line: str) -> None:
        bar = self._bar
        if bar is not None:  # wipe the bar's line, print, redraw it (plain \r and blanks: ASCII, no escapes)
            width = max(1, shutil.get_terminal_size((80, 20)).columns - 1)
            sys.stderr.write("\r" + " " * width + "\r")
            sys.stderr.flush()
        typer.echo(line, err=True)
        if bar is not None:
            if hasattr(bar, "_last_line"):  # click skips a redraw of an unchanged line; this one was wiped
                bar._last_line = None
            bar.render_progress()

    @contextmanager
    def progress(self, total: int | None, label: str = "trials") -> Iterator[Callable[..., None]]:
        """A progress bar on stderr for ``total`` items (``None``: not known yet, set it with ``advance``); yields
        ``advance(n=1, total=None)``.

        Drawn only at the normal level, when stderr is a terminal and there is more than one item (or their number
        is not known yet); otherwise ``advance`` does nothing. The bar is click's (ASCII ``#`` and ``-``), never on
        stdout.
        """
        show = self.level == NORMAL and (total is None or total > 1) and _isatty(sys.stderr)
        if not show:
            yield lambda n=1, total=None: None
            return
        bar = typer.progressbar(length=total or 1, label=label, file=sys.stderr)
        bar.render_progress()
        self._bar = bar

        def advance(n: int = 1, total: int | None = None) -> None:
            if total is not None:
                bar.length = total
            bar.update(n)

        try:
            yield advance
        finally:
            self._bar = None
            bar.render_finish()


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
