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


# --------------------------------------------------------------------------- the trial report

import re  # noqa: E402
import warnings  # noqa: E402
from html import unescape  # noqa: E402

import pytest  # noqa: E402

import mocap_id.sample as S  # noqa: E402
from mocap_id.app.pipeline import analyze_file  # noqa: E402
from mocap_id.report import render_reports  # noqa: E402
from mocap_id.report.figures import fig_fig1  # noqa: E402

REPRS = ("None", "nan", "mass_kg", "StudySettings", "True", "False", "['")


@pytest.fixture(scope="module", params=["Gait.c3d", "amputee_sim.c3d"])
def rendered(request, tmp_path_factory):
    subject = {"Gait.c3d": "gait_subject.toml", "amputee_sim.c3d": "amputee_sim_subject.toml"}[request.param]
    with warnings.catch_warnings():  # Gait.c3d's known FP2 baseline warning (it is in the report's notes)
        warnings.simplefilter("ignore")
        res = analyze_file(S.path(request.param), S.path(subject))
    folder = tmp_path_factory.mktemp("details")
    paths = render_reports(res, folder)
    from pypdf import PdfReader

    html = paths["html"].read_text(encoding="utf-8")
    html = re.sub(r'src="data:[^"]*"', "", html)
    text = " ".join(unescape(re.sub(r"<style.*?</style>|<[^>]+>", " ", html, flags=re.S)).split())
    reader = PdfReader(paths["pdf"])
    pdf_text = " ".join(" ".join((p.extract_text() or "").split()) for p in reader.pages)
    return res, text, pdf_text, reader


def test_no_python_reprs_or_raw_nan_in_the_report(rendered):
    _, text, pdf_text, _ = rendered
    for name, t in (("html", text), ("pdf", pdf_text)):
        for word in REPRS:
            assert not re.search(rf"(?<![\w.]){re.escape(word)}(?![\w])", t), (name, word)
    # an unset marker_map says what is used instead (the map chosen from the labels, named in its own row)
    assert "marker_map: the shipped map whose labels the trial has" in text
    assert "event_precedence: file > plate > kinematics" in text


def test_the_report_names_the_marker_map_and_why(rendered):
    """The provenance block says which marker map placed the landmarks and why it was chosen, as summary.json
    records it, and how the joint angles were obtained."""
    res, text, pdf_text, _ = rendered
    mm = res.metadata["marker_map"]
    row = f"Marker map {mm['name']} ({mm['choice']['why']})"
    assert " ".join(row.split()) in text
    assert f"Joint angles {mm['kinematics']['method']}" in text


def test_prosthesis_reads_as_a_name_and_a_mass(rendered):
    res, text, _, _ = rendered
    if res.metadata.get("prosthesis") is None:
        pytest.skip("able-bodied: no prosthesis")
    assert "AMPRO3-informed, 6.34 kg" in text


def test_symmetry_indices_are_rounded(rendered):
    res, text, _, _ = rendered
    from mocap_id.report import content

    st = content.spatiotemporal_rows(res, res.tables())
    assert st is not None
    for row in st[1]:
        si, ratio = row[-2], row[-1]
        assert si == "–" or re.fullmatch(r"-?\d+\.\d\d", si), row
        assert ratio == "–" or re.fullmatch(r"\d+\.\d\d\d", ratio), row
    assert not re.search(r"\d\.\d+e-0\d", text.split("Spatiotemporal", 1)[1].split("Peak", 1)[0])
    assert content.symmetry_text(4.73e-06) == "0.00" and content.symmetry_text(-1e-9) == "0.00"
    assert content.symmetry_text(float("nan")) == "–"


def test_every_pdf_page_is_a4_landscape(rendered):
    _, _, _, reader = rendered
    for k, p in enumerate(reader.pages):
        w, h = float(p.mediabox.width), float(p.mediabox.height)
        # A4 landscape is 841.89 x 595.28 pt; matplotlib writes the figure size 11.69 x 8.27 in x 72
        assert (w, h) == pytest.approx((841.68, 595.44), abs=0.5), (k, w, h)


def test_fig1_legend_names_the_whole_system_right(rendered):
    res, _, _, _ = rendered
    fig = fig_fig1(res, res.tables())
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    labels += [ln.get_label() for ax in fig.axes for ln in ax.get_lines()]
    full = [lab for lab in labels if lab.startswith("full system")]
    assert full
    if res.metadata.get("prosthesis") is None:
        assert all("whole body" in lab and "prosthesis" not in lab for lab in full), full
    else:
        assert all("human + prosthesis" in lab for lab in full), full


def test_model_check_json_explains_every_unbounded_metric():
    from mocap_id.app.models import check_model

    d = check_model(n_states=3).to_dict()
    metrics = [k for k, v in d.items() if k.endswith(("_max", "_Nm", "_N")) and isinstance(v, float)]
    assert "g3_block_constrained_rel_max" in metrics
    for k in metrics:
        assert k in d["bounds"] or k in d["unbounded"], k
    assert "no bound" in d["unbounded"]["g3_block_constrained_rel_max"]
