"""Reports: the HTML is self-contained (parses, every src/href is a data: URI or an in-page anchor, nothing
external), says what it must (sections, the summary's numbers, the notes, "sagittal plane only"); the PDF has the
pages its page list promises; write_results_and_reports renders both inside its atomic temporary folder. Where poppler /
Chromium are installed, the PDF is rasterized and the HTML screenshotted (and checked to be not blank)."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from _html import HTMLCollector, assert_self_contained, parse_html, pdf_page_count  # tests/_html.py

import mocap_id.sample as S
from mocap_id.app.analyze import write_results_and_reports
from mocap_id.app.pipeline import analyze_file, analyze_prosthesis, read_trial
from mocap_id.io.results import write_results
from mocap_id.report import pdf_pages, render_html, render_pdf, render_reports
from mocap_id.report.figures import figure_list

REQUIRED_SECTIONS = ("title-block", "key-numbers", "notes", "spatiotemporal", "peaks", "angles", "torques",
                     "cycles", "grf", "fig1", "equivalence", "socket", "residuals", "powers", "support")


@pytest.fixture(scope="module")
def result():
    with warnings.catch_warnings():  # Gait.c3d's known FP2 baseline warning (it is in the report's notes)
        warnings.simplefilter("ignore")
        return analyze_file(S.path("Gait.c3d"), S.path("gait_subject.toml"))


@pytest.fixture(scope="module")
def reports(result, tmp_path_factory):
    """The two public renderers, each alone (write_results_and_reports' combined path is tested below)."""
    folder = tmp_path_factory.mktemp("report")
    paths = {"html": render_html(result, folder / "report.html"), "pdf": render_pdf(result, folder / "report.pdf")}
    assert sorted(x.name for x in folder.iterdir()) == ["report.html", "report.pdf"]  # no partial file left
    return paths


_Collect = HTMLCollector


def _parse(path: Path) -> HTMLCollector:
    return parse_html(path.read_text(encoding="utf-8"))


def test_html_is_self_contained(reports):
    text = reports["html"].read_text(encoding="utf-8")
    p = _parse(reports["html"])
    assert p.refs, "the report has images and links"
    assert_self_contained(text, p)  # nothing that a browser would fetch


def test_html_images_are_pngs(reports, result):
    p = _parse(reports["html"])
    imgs = [v for tag, k, v in p.refs if tag == "img"]
    assert len(imgs) == len(figure_list(result))
    for v in imgs:
        head, b64 = v.split(",", 1)
        assert head == "data:image/png;base64"
        assert base64.b64decode(b64)[:8] == b"\x89PNG\r\n\x1a\n"


def test_html_says_what_it_must(reports, result):
    p = _parse(reports["html"])
    text = " ".join(p.text)
    for sec in REQUIRED_SECTIONS:
        assert sec in p.ids, f"section #{sec} missing"
    s = result.summary()
    for j, v in s["equivalence_max_abs_Nm"].items():  # the numbers of summary.json, as printed
        assert f"{v:.3e} N·m" in text and j in text
    for j, pk in s["peak_torques"].items():
        assert f"{pk['max_Nm']:.4g}" in text
    assert "Sagittal plane only" in text and "SAGITTAL PLANE ONLY" in text
    assert "Erdmann" in text and "winter2009 instead" in text  # Winter radii stand in for Erdmann's
    fr = s["sagittal_frame"]
    assert f"vertical {fr['vertical_axis']}, forward {fr['forward_axis']}" in text
    assert "FP1" in text and "FP2" in text and "foot r" in text and "foot l" in text  # plates and assignment
    assert f"method {s['derivatives']['method']}" in text
    assert "mocap_id 0" in text or s["software"]["version"] in text
    # the spatiotemporal table with the symmetry index of every clinical parameter
    T = result.tables()
    speed = T["spatiotemporal_summary"].query("parameter == 'speed_m_s'")
    for m in speed["mean"]:
        assert f"{m:.3g}" in text
    for row in ("Walking speed", "Cadence", "Step length", "Stride length", "Stance", "Swing", "Double support"):
        assert row in text
    for si in T["symmetry"].query("parameter in ['speed_m_s', 'double_support_pct']")["si_pct"]:
        assert f"{si:.2f}" in text  # symmetry indices to 0.01 % (content.symmetry_text)
    # an able-bodied trial's symmetry columns name the sides (virtual socket right): left − right, right/left
    assert "Symmetry index SI % (left − right)/mean" in text and "Ratio right/left" in text
    assert "+ flexion" in text and "+ dorsiflexion" in text and "+ flexor" in text


_pdf_page_count = pdf_page_count


def test_pdf_has_the_page_list(reports, result):
    pdf = reports["pdf"]
    assert pdf.read_bytes()[:5] == b"%PDF-"
    pages = pdf_pages(result)
    assert len(pages) == 13 and pages[0].startswith("Trial") and "Fig. 1" in " ".join(pages)
    assert _pdf_page_count(pdf) == len(pages)
    assert not list(pdf.parent.glob("*.partial"))


def test_prosthesis_only_report(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pr = analyze_prosthesis(read_trial(S.path("Gait.c3d")), S.path("gait_subject.toml"))
    paths = render_reports(pr, tmp_path)
    assert _pdf_page_count(paths["pdf"]) == len(pdf_pages(pr)) == 4
    p = _parse(paths["html"])
    assert all(v.startswith(("data:", "#")) for _, _, v in p.refs)
    assert "Sagittal plane only" in " ".join(p.text)


def test_write_results_renders_reports_atomically(result, tmp_path, monkeypatch):
    out = write_results_and_reports(result, tmp_path / "trial", ("csv", "html", "pdf"))
    names = {x.name for x in out.iterdir()}
    assert {"report.html", "report.pdf", "summary.json", "tables"} <= names
    assert json.loads((out / "summary.json").read_text())["equivalence_max_abs_Nm"]
    assert _pdf_page_count(out / "report.pdf") == len(pdf_pages(result))
    # a renderer that fails leaves the previous complete folder and no partial one behind
    import mocap_id.report as rep

    def boom(*a, **k):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(rep, "render_reports", boom)
    before = (out / "report.html").read_bytes()
    with pytest.raises(RuntimeError, match="renderer crashed"):
        write_results_and_reports(result, tmp_path / "trial", ("csv", "html"))
    assert (out / "report.html").read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["trial"]


def test_report_import_leaves_matplotlib_alone():
    """No pyplot, no backend switch: a notebook's backend survives importing and using the report package."""
    code = ("import sys, mocap_id.report, mocap_id.report.figures as f; fig = f.new_figure(); f.png_bytes(fig); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def _not_blank(png: Path) -> float:
    """Fraction of pixels that are not near-white."""
    from PIL import Image

    a = np.asarray(Image.open(png).convert("L"), float)
    return float(np.mean(a < 200))


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="pdftoppm (poppler-utils) is not installed")
def test_pdf_rasterizes(reports, result, tmp_path):
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(reports["pdf"]), str(tmp_path / "pg")], check=True,
                   timeout=120, capture_output=True)
    pngs = sorted(tmp_path.glob("pg-*.png"))
    assert len(pngs) == len(pdf_pages(result))
    for png in pngs:  # every page has ink: text pages > 0.5 %, figure pages more (5 % at 40 dpi)
        assert _not_blank(png) > 0.005, png.name


@pytest.mark.skipif(not any(shutil.which(c) for c in ("chromium", "chromium-browser", "google-chrome")),
                    reason="no headless Chromium installed (chromium / chromium-browser / google-chrome)")
def test_html_screenshot(reports, tmp_path):
    exe = next(shutil.which(c) for c in ("chromium", "chromium-browser", "google-chrome") if shutil.which(c))
    shot = tmp_path / "shot.png"
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--host-resolver-rules=MAP * ~NOTFOUND",  # any external fetch would fail, not hang
           "--window-size=1200,3000", "--hide-scrollbars", f"--screenshot={shot}", reports["html"].as_uri()]
    subprocess.run(cmd, check=True, timeout=120, capture_output=True)
    assert shot.exists() and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _not_blank(shot) > 0.02


def test_rerender_from_a_results_folder(result, tmp_path):
    """`mocap-id report RESULTS_DIR`: the CSV tables + summary.json give the same report text as the result."""
    from mocap_id.errors import InputFileError
    from mocap_id.io.result_folder import load_results
    from mocap_id.report import html_string

    out = write_results(result, tmp_path / "trial", formats=("csv",))
    saved = load_results(out)
    assert pdf_pages(saved) == pdf_pages(result)

    def text(h: str) -> list[str]:
        p = _Collect()
        p.feed(h)
        return [t for t in p.text if t.strip() and not re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d", t)]

    assert text(html_string(saved)) == text(html_string(result))
    paths = render_reports(saved, out)
    assert _pdf_page_count(paths["pdf"]) == len(pdf_pages(result))
    with pytest.raises(InputFileError, match="no summary.json"):
        load_results(tmp_path)


# --------------------------------------------------------------------------------------------- standard fonts


def _page_fonts(pdf) -> list[set[str]]:
    """The fonts each page's content selects (``/Fk size Tf``; matplotlib shares one font dictionary between
    all pages, so the page resources cannot tell)."""
    import re as _re

    from pypdf import PdfReader

    out = []
    for page in PdfReader(pdf).pages:
        fonts = page["/Resources"].get_object()["/Font"].get_object()
        used = set(_re.findall(rb"/(\w+) [\d.]+ Tf", page.get_contents().get_data()))
        out.append({str(fonts["/" + u.decode()].get_object()["/BaseFont"]).lstrip("/") for u in used})
    return out


def test_write_pdf_draws_encodable_pages_in_the_standard_fonts(tmp_path, caplog):
    """core_fonts: a page whose text is cp1252 once U+2212 and ≤ are spelled '-' and '<=' uses Helvetica and
    Courier, nothing embedded, and says '-' (not '?'); a page with ū keeps the embedded DejaVu fonts and its
    text; matplotlib's weight-name warning about the standard fonts is not shown."""
    import logging

    from pypdf import PdfReader

    from mocap_id.report.figures import new_figure
    from mocap_id.report.pdf_report import write_pdf

    def page(*texts):
        fig = new_figure()
        for k, t in enumerate(texts):
            fig.text(0.1, 0.8 - 0.1 * k, t, family="monospace" if k else "sans-serif")
        ax = fig.add_axes((0.1, 0.1, 0.5, 0.4))
        ax.plot([-2.0, 1.0], [-1.0, 3.0])  # negative tick labels: drawn with an ASCII '-' on a standard-font page
        return fig

    pdf = tmp_path / "p.pdf"
    with caplog.at_level(logging.INFO, logger="matplotlib.font_manager"):
        n = write_pdf([page("SI = 100 · (a − b) / mean", "x ≤ 1e-09 N·m, ± 5 %"), page("|u_s − ū| N·m")], pdf,
                      "t", core_fonts=True)
    assert n == 2
    fonts = _page_fonts(pdf)
    assert fonts[0] and fonts[0] <= {"Helvetica", "Helvetica-Bold", "Courier", "Courier-Bold"}, fonts[0]
    assert any("DejaVu" in f for f in fonts[1]), fonts[1]
    text = [p.extract_text() for p in PdfReader(pdf).pages]
    assert "SI = 100 · (a - b) / mean" in text[0] and "x <= 1e-09 N·m, ± 5 %" in text[0]
    assert "?" not in text[0] and "−" not in text[0] and "-2" in text[0]
    assert not [r for r in caplog.records if "findfont" in r.getMessage()]
    # without core_fonts every page embeds its fonts (the trial and simulation reports)
    write_pdf([page("a − b")], tmp_path / "q.pdf", "t")
    assert all("DejaVu" in f for f in _page_fonts(tmp_path / "q.pdf")[0])


def test_peak_table_says_which_peaks_stand_on_estimated_frames(result, reports):
    """Gait.c3d's off-plate stances are estimated: the peak table marks the peaks that fall there and says how
    many frames per side were measured, estimated, swing or invalid — the report alone must not pass an estimate
    off as a measurement. A joint with no valid frame (null peak) says so instead of breaking the report."""
    from mocap_id.report import content

    s = result.summary()
    text = " ".join(_parse(reports["html"]).text)
    fs = s["frame_status"]["l"]
    assert f"left {fs['plate']} / {fs['estimated']} / {fs['swing']} / {fs['invalid']}" in text
    marked = [(j, k) for j, p in s["peak_torques"].items() for k in ("max", "min") if p[f"{k}_from_estimated"]]
    assert marked  # on Gait.c3d some peaks do fall on estimated frames
    for j, k in marked:
        assert f"{s['peak_torques'][j][f'{k}_Nm']:.4g}{content.ESTIMATED_MARK}" in text
    rows = content.peak_rows({"peak_torques": {"hip_l": None}})
    assert rows == [("hip_l", "not computed (no valid frame)", "–", "–", "–")]
