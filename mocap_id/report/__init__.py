"""Reports of an analysis result: a self-contained offline HTML page and a PDF (matplotlib ``PdfPages``).

Reads result types only (``tables()``, ``summary()`` and the result's arrays) and never recomputes dynamics
(docs/ARCHITECTURE.md: ``report`` only reads). Figures are drawn on an explicit Agg canvas without ``pyplot``, so
no display is needed and no global matplotlib backend is switched.

Public API
----------
render_html(result, path)
    ``report.html``: inline CSS, figures as base64 PNG, no script, no external URL.
render_pdf(result, path)
    ``report.pdf``: the pages :func:`pdf_pages` lists.
render_reports(result, folder, formats=("html", "pdf"))
    Both from one set of figures (what ``write_results`` calls); returns the written paths.
pdf_pages(result)
    Titles of the PDF's pages, in order.

A results folder read back by :func:`mocap_id.io.result_folder.load_results` is something the renderers accept,
to re-render without recomputing (``mocap-id report RESULTS_DIR``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mocap_id.report.html_report import html_string, render_html
from mocap_id.report.pdf_report import pdf_pages, render_pdf

__all__ = ["REPORT_FILES", "can_fork_renderer", "pdf_pages", "render_html", "render_pdf", "render_reports"]

#: Threads of this package that may be running when :func:`render_reports` forks (see :func:`can_fork_renderer`).
FORK_SAFE_THREADS = frozenset({"mocap_id-c3d-reader"})
#: The file each report format writes inside a results folder.
REPORT_FILES = {"html": "report.html", "pdf": "report.pdf"}


def can_fork_renderer() -> bool:
    """Whether :func:`render_reports` may draw the HTML figures in a forked child process.

    True when the platform forks (POSIX), at least two CPUs are available to this process, the 1-minute load
    average leaves one of them idle, and no other thread is
    running (a fork copies only the calling thread: a lock held by another one, say in a notebook, could never be
    released in the child) but the C3D reader's pipe pump (:data:`FORK_SAFE_THREADS`), which only reads its own
    pipe, a stream the child never touches.
    """
    import threading

    if not hasattr(os, "fork"):
        return False
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    others = [t for t in threading.enumerate() if t is not threading.current_thread()]
    try:  # a second process only helps when a CPU is idle (measured: on a saturated 2-core machine it was slower)
        idle = os.getloadavg()[0] <= cpus - 1
    except OSError:
        idle = True
    return cpus >= 2 and idle and all(t.name in FORK_SAFE_THREADS for t in others)


def render_reports(result: Any, folder: str | os.PathLike, formats: Iterable[str] = ("html", "pdf"),
                   *, dpi: int = 80, parallel: bool = False) -> dict[str, Path]:
    """Write ``report.html`` and/or ``report.pdf`` of ``result`` into ``folder``, building each figure once for
    both (a PNG for the page, a vector page for the PDF).

    Parameters
    ----------
    result : AnalysisResult or ProsthesisResult or a results folder read back
        What to render.
    folder : path-like
        The results folder to write into.
    formats : iterable of {"html", "pdf"}
        Which reports.
    dpi : int
        Resolution of the HTML page's PNG figures (dots per inch; the figures are A4 landscape, 11.69 x 8.27 in).
    parallel : bool
        With both reports and :func:`can_fork_renderer`, draw the HTML's PNGs in a forked child while this process
        writes the PDF: matplotlib draws every figure once per output (about 0.1-0.2 s each on 2 cores, measured
        in ``benchmarks/cli_analyze.py``) and the two outputs share nothing after the figures are built, so the
        wall time is the longer of the two instead of their sum. If the child fails, the HTML is rendered here,
        serially, and any error is raised from here. ``mocap-id analyze`` sets it; a batch worker does not (the
        pool already keeps the CPUs busy).

    Returns
    -------
    dict of str to Path
        The written report files by format.
    """
    from mocap_id.io.atomic import atomic_write_text
    from mocap_id.report.figures import figure_list, png_bytes

    fmts = [f for f in formats if f in REPORT_FILES]
    out: dict[str, Path] = {}
    if not fmts:
        return out
    folder = Path(folder)
    T, summary = result.tables(), result.summary()
    figs = [fn(result, T) for _, _, fn in figure_list(result)]

    def write_html() -> Path:
        images = [png_bytes(f, dpi=dpi) for f in figs]
        return atomic_write_text(folder / REPORT_FILES["html"],
                                 html_string(result, dpi=dpi, tables=T, summary=summary, images=images),
                                 "HTML report")

    child = 0
    if parallel and "html" in fmts and "pdf" in fmts and can_fork_renderer():
        child = _fork(write_html)
    elif "html" in fmts:
        out["html"] = write_html()
    if "pdf" in fmts:
        try:
            out["pdf"] = render_pdf(result, folder / REPORT_FILES["pdf"], T=T, summary=summary, figures=figs)
        except BaseException:
            if child:
                os.waitpid(child, 0)
            raise
    if child:
        _, status = os.waitpid(child, 0)
        target = folder / REPORT_FILES["html"]
        out["html"] = target if status == 0 and target.is_file() else write_html()
        out = {f: out[f] for f in fmts}
    return out


def _fork(work) -> int:
    """Run ``work()`` in a forked child process; returns the child's pid (exit status 0 when ``work`` returned).

    The child leaves with ``os._exit``: it never unwinds into the caller's stack (whose atomic folder it must not
    remove), runs no ``atexit`` handler and flushes no buffer it inherited.
    """
    pid = os.fork()
    if pid:
        return pid
    code = 1
    try:
        work()
        code = 0
    except BaseException:  # the parent renders again and reports the error
        pass
    finally:
        os._exit(code)
    return 0  # pragma: no cover  (never reached)
