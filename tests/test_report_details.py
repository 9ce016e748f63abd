"""Report details a reader sees (issue 14), each checked on the rendered text of the page: the cohort PDF keeps
a long failure message whole across its line wraps."""

from __future__ import annotations

import io

from matplotlib.text import Text

from mocap_id.report import cohort
from mocap_id.report.pdf_report import write_pdf

LONG = ("marker map 'plugin_gait_prosthesis': 2 marker(s) missing: RSKT, RSKD (socket_r needs RSKT; socket_axis_r "
        "needs RSKD). Available markers: RSHO, ROFF, RELB, RWRI, LSHO, LELB, LWRI, RASI, LASI, VSAC, RTHI, RKNE, "
        "RSHA, RANK, RHEE, RTOE, LTHI, LKNE, LSHA, LANK, LHEE, LTOE. Give a marker map for this marker set "
        "(--markers FILE.toml) and the END")


def _page_text(fig) -> str:
    """Every word drawn on the page, in drawing order (the table is one text artist per row)."""
    return " ".join(w for t in fig.findobj(Text) for w in t.get_text().split())


def test_cohort_pdf_keeps_a_long_failure_message_whole():
    rows = [["S01", "walk1", "InputFileError", LONG, "/data/S01/walk1.c3d"]]
    page = cohort._table_page("Failed trials", cohort.FAILURE_HEADER[:4], cohort._short_failures(rows))
    assert " ".join(LONG.split()) in _page_text(page)
    buf = io.BytesIO()
    write_pdf([page], buf, "t", core_fonts=True)  # and it draws: the message lines are in the PDF's text
    from pypdf import PdfReader

    text = " ".join(PdfReader(io.BytesIO(buf.getvalue())).pages[0].extract_text().split())
    for word in ("RSKT,", "socket_axis_r", "LTOE.", "(--markers", "END"):
        assert word in text, word
