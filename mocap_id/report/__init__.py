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

__all__ = ["REPORT_FILES", "pdf_pages", "render_html", "render_pdf", "render_reports"]

#: The file each report format writes inside a results folder.
REPORT_FILES = {"html": "report.html", "pdf": "report.pdf"}


def render_reports(result: Any, folder: str | os.PathLike, formats: Iterable[str] = ("html", "pdf"),
                   *, dpi: int = 80) -> dict[str, Path]:
    """Write ``report.html`` and/or ``report.pdf`` of ``result`` into ``folder``, building each figure once for
    both (a PNG for the page, a vector page for the PDF)."""
    from mocap_id.io.atomic import atomic_write_text
    from mocap_id.report.figures import figure_list, png_bytes

    fmts = [f for f in formats if f in REPORT_FILES]
    out: dict[str, Path] = {}
    if not fmts:
        return out
    folder = Path(folder)
    T, summary = result.tables(), result.summary()
    figs = [fn(result, T) for _, _, fn in figure_list(result)]
    if "html" in fmts:
        images = [png_bytes(f, dpi=dpi) for f in figs]
        out["html"] = atomic_write_text(folder / REPORT_FILES["html"],
                                        html_string(result, dpi=dpi, tables=T, summary=summary, images=images),
                                        "HTML report")
    if "pdf" in fmts:
        out["pdf"] = render_pdf(result, folder / REPORT_FILES["pdf"], T=T, summary=summary, figures=figs)
    return out
