"""PDF report through matplotlib's ``PdfPages``, one A4-landscape page per item of :func:`pdf_pages`.

The page list is fixed by the result's type (text pages shrink their font to fit rather than spill over), so
a reader, and the tests, know how many pages to expect."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from matplotlib.figure import Figure

from mocap_id.report import content
from mocap_id.report.figures import PDF_RASTER_DPI, figure_list, new_figure, rasterize_dense

TEXT_PAGES_ANALYSIS = (("title", "Trial, settings and what was detected"), ("notes", "Notes"),
                       ("spatiotemporal", "Spatiotemporal parameters, symmetry and peak torques"))
TEXT_PAGES_PROSTHESIS = (("title", "Trial, settings and what was detected"), ("notes", "Notes"))


def pdf_pages(result: Any) -> list[str]:
    """Titles of the PDF's pages, in order (one entry per page)."""
    text = TEXT_PAGES_ANALYSIS if hasattr(result, "full") else TEXT_PAGES_PROSTHESIS
    return [t for _, t in text] + [t for _, t, _ in figure_list(result)]


_W_PT, _H_PT = 11.69 * 72, 8.27 * 72
_MARGIN_PT = 36.0


def _rows_page(title: str, sections: Sequence[tuple[str | None, Sequence[tuple[str, str]]]],
               footer: str = "", label_w: float = 190.0) -> Figure:
    """A page of (label, value) rows in two columns, values wrapped; the font shrinks until everything fits."""
    fig = new_figure()
    fig.set_layout_engine(None)
    usable_h = _H_PT - 2 * _MARGIN_PT - 40
    value_w = _W_PT - 2 * _MARGIN_PT - label_w
    for fs in (9.0, 8.5, 8.0, 7.5, 7.0, 6.5, 6.0, 5.5, 5.0, 4.5):
        width = max(20, int(value_w / (0.56 * fs)))
        lwidth = max(3, int((label_w - 8) / (0.62 * fs)))  # bold labels are wider
        lines: list[tuple[str, str, bool]] = []
        for head, rows in sections:
            if head:
                lines.append((head, "", True))
            for k, v in rows:
                wrapped = textwrap.wrap(str(v), width) or [""]
                kw = textwrap.wrap(str(k), lwidth) or [""]
                n = max(len(wrapped), len(kw))
                wrapped += [""] * (n - len(wrapped))
                kw += [""] * (n - len(kw))
                lines += [(kk, w, False) for kk, w in zip(kw, wrapped)]
        if len(lines) * fs * 1.4 <= usable_h:
            break
    fig.text(0.5, 1 - _MARGIN_PT / _H_PT, title, ha="center", va="top", fontsize=14, weight="bold")
    y = _H_PT - _MARGIN_PT - 34
    for k, v, is_head in lines:
        if is_head:
            fig.text(_MARGIN_PT / _W_PT, y / _H_PT, k, fontsize=fs + 1.5, weight="bold", va="top")
        else:
            fig.text(_MARGIN_PT / _W_PT, y / _H_PT, k, fontsize=fs, weight="bold", va="top")
            fig.text((_MARGIN_PT + label_w) / _W_PT, y / _H_PT, v, fontsize=fs, va="top")
        y -= fs * 1.4
    if footer:
        fig.text(0.5, _MARGIN_PT / 2 / _H_PT, footer, ha="center", va="bottom", fontsize=7, color="0.35")
    return fig


def _notes_page(summary: Mapping[str, Any]) -> Figure:
    notes = content.notes(summary) or ["No notes."]
    return _rows_page("Notes", [(None, [(f"{i + 1}.", n) for i, n in enumerate(notes)])], label_w=24.0)


def _title_page(result: Any, summary: Mapping[str, Any]) -> Figure:
    secs = [("Trial, settings and what was detected", content.title_block(result, summary))]
    kn = content.key_numbers(summary)
    if kn:
        secs.append(("Key numbers", kn))
    name = Path(str(summary.get("trial", getattr(result, "trial", "trial")))).name
    return _rows_page(f"mocap_id report: {name}  (sagittal plane only)", secs,
                      footer="Signs (docs/NOTATION.md): hip/knee + flexion, ankle + dorsiflexion; torques are internal net "
                             "joint moments, + flexor / + dorsiflexor; power = torque × angular velocity.")


def _table(ax, header, rows, fontsize: float = 8.5, col_widths=None, bbox=None) -> None:
    """A table on ``ax`` (axis hidden): bold grey header, first column left-aligned; ``bbox`` (axes fraction
    ``(x, y, w, h)``) fixes where it goes instead of the font-based row height."""
    ax.set_axis_off()
    tb = ax.table(cellText=rows, colLabels=header, loc="upper center", cellLoc="center", colLoc="center",
                  colWidths=col_widths, bbox=bbox)
    tb.auto_set_font_size(False)
    tb.set_fontsize(fontsize)
    if bbox is None:
        tb.scale(1.0, 1.35)
    for (r, c), cell in tb.get_celld().items():
        if r == 0:
            cell.set_facecolor("#eeeeee")
            cell.set_text_props(weight="bold")
        if c == 0 and r > 0:
            cell.set_text_props(ha="left")
            cell._loc = "left"


def _spatiotemporal_page(result: Any, summary: Mapping[str, Any], T: Mapping[str, pd.DataFrame]) -> Figure:
    fig = new_figure()
    fig.set_layout_engine(None)
    fig.text(0.5, 1 - _MARGIN_PT / _H_PT, "Spatiotemporal parameters and symmetry", ha="center", va="top",
             fontsize=14, weight="bold")
    st = content.spatiotemporal_rows(result, T)
    ax = fig.add_axes((0.04, 0.42, 0.92, 0.48))
    if st:
        header, rows = st
        header = header[:4] + ["symmetry index SI %", header[5][0].lower() + header[5][1:]]  # "ratio a/b"
        _table(ax, header, rows, col_widths=[0.15, 0.1, 0.2, 0.2, 0.17, 0.18])
        fig.text(0.04, 0.595, content.SI_NOTE, fontsize=8, va="top", color="0.3")
    else:
        ax.set_axis_off()
        ax.text(0.5, 0.8, "No complete stride: no spatiotemporal parameters.", ha="center", fontsize=11)
    fig.text(0.5, 0.52, "Peak torques (full system)", ha="center", va="top", fontsize=12, weight="bold")
    pk = content.peak_rows(summary)
    ax2 = fig.add_axes((0.2, 0.12, 0.6, 0.37))
    if pk:
        _table(ax2, ["joint", "max N·m", "min N·m", "max N·m/kg", "min N·m/kg"], pk, fontsize=8.5)
        note = content.peak_note(summary)
        if note:
            fig.text(0.5, 0.1, textwrap.fill(note, 130), ha="center", va="top", fontsize=7.5, color="0.3")
    else:
        ax2.set_axis_off()
    return fig


def build_pages(result: Any, T: Mapping[str, pd.DataFrame] | None = None,
                summary: Mapping[str, Any] | None = None, figures: Sequence[Figure] | None = None):
    """Yield the PDF's page figures in :func:`pdf_pages` order (``figures``: already built report figures)."""
    summary = result.summary() if summary is None else summary
    T = result.tables() if T is None else T
    yield _title_page(result, summary)
    yield _notes_page(summary)
    if hasattr(result, "full"):
        yield _spatiotemporal_page(result, summary, T)
    if figures is None:
        for _, _, fn in figure_list(result):
            yield fn(result, T)
    else:
        yield from figures


#: rcParams of a page drawn in the PDF standard fonts (Helvetica, Courier: every PDF reader has them, nothing
#: is embedded). ASCII '-' for negative tick labels: U+2212 is not in their encoding.
CORE_FONTS_RC = {"pdf.use14corefonts": True, "axes.unicode_minus": False}
#: The standard fonts' text encoding (matplotlib's Type-1 path writes cp1252, any other character as '?').
CORE_FONTS_ENCODING = "cp1252"


#: Typographic characters outside that encoding with an exact plain spelling, used on standard-font pages.
CORE_FONTS_SPELLING = str.maketrans({"\u2212": "-", "\u2264": "<=", "\u2265": ">=", "\u2192": "->"})


def core_fonts_can_draw(fig: Figure) -> bool:
    """Whether every text of ``fig``, spelled with :data:`CORE_FONTS_SPELLING`, is in
    :data:`CORE_FONTS_ENCODING` (tick labels are formatted at draw time: numbers, or mathtext, which is drawn
    with embedded fonts either way)."""
    try:
        for t in drawn_texts(fig):
            t.get_text().translate(CORE_FONTS_SPELLING).encode(CORE_FONTS_ENCODING)
    except UnicodeEncodeError:
        return False
    return True


def drawn_texts(artist: Any):
    """Every :class:`matplotlib.text.Text` under ``artist`` that a draw can show (depth first).

    Like ``artist.findobj(Text)``, but it does not descend into an axis that is not drawn (``set_axis_off``):
    asking such an axis for its children makes matplotlib create its ticks, which a draw never would —
    measured 4.5 s of the 32 s a 40-trial cohort PDF took, for its table pages.

    Parameters
    ----------
    artist : matplotlib.artist.Artist
        A figure, axes or any artist.

    Yields
    ------
    matplotlib.text.Text
    """
    from matplotlib.axis import Axis
    from matplotlib.text import Text

    stack = [artist]
    while stack:
        a = stack.pop()
        if isinstance(a, Text):
            yield a
        if isinstance(a, Axis) and not (a.get_visible() and a.axes is not None and a.axes.axison):
            continue
        stack.extend(reversed(a.get_children()))


def _spell_for_core_fonts(fig: Figure) -> None:
    for t in drawn_texts(fig):
        s = t.get_text()
        if s.translate(CORE_FONTS_SPELLING) != s:
            t.set_text(s.translate(CORE_FONTS_SPELLING))


class _WeightNameFilter:
    """Drops matplotlib's "Failed to find font weight normal for Helvetica, now using medium" (the standard
    fonts' AFM files call their regular weight "Medium"; the regular face is the one used, as intended)."""

    @staticmethod
    def filter(record) -> bool:
        return not str(record.msg).startswith("findfont: Failed to find font weight")


def write_pdf(pages, path: Path, title: str, *, core_fonts: bool = False, expected: int | None = None) -> int:
    """Write the page figures ``pages`` (an iterable, consumed one at a time) to the PDF ``path``; returns the
    number of pages. ``expected``: the length of the report's page list; another count is a programming error
    (``RuntimeError``), never a PDF that silently lacks pages.

    ``core_fonts``: draw each page whose text :func:`core_fonts_can_draw` in the PDF standard fonts instead of
    embedding DejaVu glyph subsets — for text-heavy pages (the cohort report's tables) ~3x faster to write and
    half the file. Such a page spells U+2212 minus, ≤, ≥ and → as ``-``, ``<=``, ``>=``, ``->`` (the figure's
    texts are changed); a page with any other character outside the encoding (ū, Greek, CJK, ...) keeps the
    embedded fonts, so nothing is ever drawn as '?'."""
    import logging

    import matplotlib as mpl
    from matplotlib.backends.backend_pdf import PdfPages

    n = 0
    log = logging.getLogger("matplotlib.font_manager")
    if core_fonts:  # for the whole file: the fonts are looked up again when it is closed
        log.addFilter(_WeightNameFilter)
    try:
        with PdfPages(path, metadata={"Title": title, "Creator": "mocap_id"}) as pdf:
            for fig in pages:
                rasterize_dense(fig)  # a high-rate trial's long curves as an image, not as vector paths
                if core_fonts and core_fonts_can_draw(fig):
                    _spell_for_core_fonts(fig)
                    with mpl.rc_context(CORE_FONTS_RC):
                        pdf.savefig(fig, dpi=PDF_RASTER_DPI)
                else:
                    pdf.savefig(fig, dpi=PDF_RASTER_DPI)
                n += 1
    finally:
        log.removeFilter(_WeightNameFilter)
    if expected is not None and n != expected:
        raise RuntimeError(f"PDF '{title}' has {n} pages, its page list says {expected}")
    return n


def render_pdf(result: Any, path: str | os.PathLike, *, T: Mapping[str, pd.DataFrame] | None = None,
               summary: Mapping[str, Any] | None = None, figures: Sequence[Figure] | None = None) -> Path:
    """Write the PDF report of ``result`` (``AnalysisResult`` or ``ProsthesisResult``) to ``path``: the pages
    :func:`pdf_pages` lists (``T``, ``summary``, ``figures``: already computed, as for :func:`build_pages`).
    Written atomically (:func:`mocap_id.io.atomic.atomic_write`); returns the path. Pages whose text the PDF
    standard fonts can draw use them (:func:`write_pdf`'s ``core_fonts``: nothing embedded, measured ~0.1-0.3 s
    less for Gait.c3d's report); the others (ū, θ) embed DejaVu as before."""
    from mocap_id.io.atomic import atomic_write

    def write(tmp: str) -> None:
        write_pdf(build_pages(result, T, summary, figures), Path(tmp),
                  f"mocap_id report: {Path(str(result.trial)).name}", expected=len(pdf_pages(result)),
                  core_fonts=True)

    return atomic_write(path, write, "PDF report", suffix=".pdf")
