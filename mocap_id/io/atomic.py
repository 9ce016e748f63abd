"""Atomic file writes: write to a temporary file in the target folder, flush it to disk, then ``os.replace``
it onto the target — so a crash or Ctrl-C never leaves a half-written file under the final name, and an earlier
file of that name stays intact until the new one is complete. :func:`atomic_folder` does the same for a whole
results folder.

``tempfile`` creates its files 0600 and folders 0700 (private to the user); the results get the permissions any
new file would have (0666 / 0777 less the umask), so that a lab's shared folder stays readable."""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

from mocap_id.errors import InputFileError, MissingFileError

_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    with _UMASK_LOCK:  # reading it means setting it: no other thread of ours creates files meanwhile
        m = os.umask(0o022)
        os.umask(m)
    return m


def _as_new(path: str | os.PathLike, folder: bool = False) -> None:
    """Give ``path`` the mode a plainly created file (folder) would have; best effort (a file system that
    refuses chmod, e.g. some network shares, keeps its own permissions, and the result is still written)."""
    try:
        os.chmod(path, (0o777 if folder else 0o666) & ~_umask())
    except OSError:
        pass


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], what: str, suffix: str = ".tmp", *,
                 fsync: bool = True) -> Path:
    """Call ``write(tmp)`` with a temporary path in ``path``'s folder, fsync it, then replace ``path``.

    ``suffix`` lets writers that insist on an extension (ezc3d appends ``.c3d`` otherwise) have it. The folder must
    exist (:class:`MissingFileError` naming it otherwise); the temporary file is removed on any failure.
    ``fsync=False`` for a record rewritten often whose loss in a power cut costs only a recomputation (the batch
    summary): the rename still makes it whole or absent after a crash of the program.
    """
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise MissingFileError(f"cannot write {what} '{p}': folder '{folder}' does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=folder)
    os.close(fd)
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        _as_new(tmp)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return p


def atomic_write_text(path: str | os.PathLike, text: str, what: str = "file", *, fsync: bool = True) -> Path:
    r"""Write ``text`` (UTF-8, ``\n`` line ends) atomically; see :func:`atomic_write`."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)

    return atomic_write(path, write, what, fsync=fsync)


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM (delivered when the block ends) so that a rename pair is never cut in half."""
    import signal

    held = {signal.SIGINT, signal.SIGTERM}
    can = hasattr(signal, "pthread_sigmask")
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held) if can else None
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextmanager
def _sigterm_as_exit() -> Iterator[None]:
    """In the main thread, turn SIGTERM into ``SystemExit(143)`` for the block, so that the cleanup of
    :func:`atomic_folder` runs (Python's default for SIGTERM ends the process without running ``finally``)."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _exit(signum, frame):
        raise SystemExit(128 + signum)

    try:
        previous = signal.signal(signal.SIGTERM, _exit)
    except (ValueError, OSError):  # not allowed here (an embedded interpreter): keep the default
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def check_not_a_file(path: str | os.PathLike, what: str = "output folder") -> None:
    """Refuse an output folder path that exists as something other than a folder (a file is never replaced).

    Parameters
    ----------
    path : str or path-like
    what : str
        The noun for the message.

    Raises
    ------
    InputFileError
        ``path`` exists and is not a folder.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputFileError(f"{what} '{p}' exists and is a file, not a folder; it is left untouched: move it away "
                             "or give another --out")


@contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary sibling folder of ``path`` to write into; when the block ends without an error it replaces
    ``path`` (an earlier folder of that name stays intact until then, and at most one rename is visible at a time);
    on any error, Ctrl-C and SIGTERM included, it is removed. The parent folder is created if needed
    (:class:`InputFileError` naming it when it cannot be); a ``path`` that exists as a file is an
    :class:`InputFileError` and the file is left untouched. The swap of an earlier folder for the new one runs with
    SIGINT/SIGTERM held, so neither a ``.partial-`` nor an ``.old-`` folder is left behind by them."""
    dst = Path(path)
    check_not_a_file(dst)
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"cannot create output folder '{dst.parent}': {exc}") from None
    with _sigterm_as_exit():
        with _signals_held():
            tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.partial-", dir=dst.parent))
        try:
            _as_new(tmp, folder=True)
            yield tmp
            with _signals_held():
                check_not_a_file(dst)
                if dst.exists():
                    old = Path(tempfile.mkdtemp(prefix=f".{dst.name}.old-", dir=dst.parent))
                    old.rmdir()
                    os.replace(dst, old)
                    os.replace(tmp, dst)
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.replace(tmp, dst)
        except BaseException:
            with _signals_held():
                shutil.rmtree(tmp, ignore_errors=True)
            raise
