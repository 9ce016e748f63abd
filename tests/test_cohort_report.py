"""The cohort report of a batch (cohort.html, cohort.pdf): self-contained (every src/href inline or an in-page
anchor, every image decodes), names every trial and each failure's recorded error, prints cohort.csv's numbers,
the PDF has the pages its page list promises; re-rendered by `mocap-id report BATCH_OUT`; a report that cannot be
rendered does not lose the batch. Where poppler / Chromium are installed, the PDF is rasterized and the HTML
screenshotted (and checked to be not blank)."""

from __future__ import annotations

import base64
import io
import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _html import HTMLCollector, assert_self_contained, parse_html, pdf_page_count  # tests/_html.py
from test_batch import SUBJECTS, make_batch  # the batch tests' sample-copy layout and manifest

from mocap_id.app.batch import run_batch, write_cohort_report
from mocap_id.io.cohort_folder import load_cohort
from mocap_id.report.cohort import COHORT_FIGURES, cohort_pdf_pages

_CLI = Path(sys.executable).parent / "mocap-id"

# S01 (virtual socket right thigh) two trials, S02 (virtual socket left shank) one trial and a truncated file
TEXT = SUBJECTS.replace('"S02/walk1.c3d", "S02/walk2.c3d", "S02/walk3.c3d"', '"S02/walk1.c3d", "S02/broken.c3d"')
TEXT = TEXT.split('[[subjects]]\nid = "S03"')[0]
LAYOUT = {"S01": ["walk1", "walk2"], "S02": ["walk1", "broken"]}
JOINTS = [f"{k}_{s}" for s in "lr" for k in ("hip", "knee", "ankle")]


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    root = tmp_path_factory.mktemp("cohort")
    m = make_batch(root, LAYOUT, ("S02/broken",), text=TEXT)
    summary = run_batch(m, root / "out", workers=2)
    return root / "out", summary


_Collect = HTMLCollector


def _parse(path: Path) -> HTMLCollector:
    return parse_html(path.read_text(encoding="utf-8"))


_pdf_page_count = pdf_page_count


def _rows(p: _Collect, table: str) -> list[dict[str, str]]:
    header, *rows = p.tables[f"table-{table}"]
    return [dict(zip(header, r)) for r in rows]


def test_batch_writes_the_cohort_report_and_points_to_it(batch):
    out, b = batch
    assert (out / "cohort.html").is_file() and (out / "cohort.pdf").is_file()
    assert b.cohort["report"] == {"html": "cohort.html", "pdf": "cohort.pdf"}
    rec = json.loads((out / "batch_summary.json").read_text(encoding="utf-8"))
    assert rec["cohort"]["report"] == {"html": "cohort.html", "pdf": "cohort.pdf"}
    assert f"cohort report: {out / 'cohort.html'}, {out / 'cohort.pdf'}" in b.to_text()
    # written atomically: no temporary file left beside them
    assert sorted(x.name for x in out.iterdir() if x.is_file()) == [
        "batch_summary.csv", "batch_summary.json", "cohort.csv", "cohort.html", "cohort.pdf", "cohort_cycles.csv"]


def test_cohort_html_is_self_contained(batch):
    out, _ = batch
    text = (out / "cohort.html").read_text(encoding="utf-8")
    p = _parse(out / "cohort.html")
    imgs = [v for tag, k, v in p.refs if tag == "img"]
    assert len(imgs) == len(COHORT_FIGURES) == 3
    assert_self_contained(text, p, inline="data:image/png;base64,")
    from PIL import Image

    for v in imgs:  # every embedded image decodes, and is a whole A4-landscape figure at 80 dpi
        im = Image.open(io.BytesIO(base64.b64decode(v.split(",", 1)[1], validate=True)))
        im.load()
        assert im.format == "PNG" and im.size == (935, 661)


def test_cohort_html_names_every_trial_and_the_failure(batch):
    out, b = batch
    p = _parse(out / "cohort.html")
    text = " ".join(p.text)
    trials = _rows(p, "trials")
    assert [(r["subject"], r["trial"]) for r in trials] == [(x.subject_id, x.stem) for x in b.records]
    (f,) = b.failures
    assert f.error_type == "InputFileError" and "truncated" in f.error_message
    (row,) = _rows(p, "failed")
    assert (row["subject"], row["trial"], row["error"], row["message"]) == ("S02", "broken", f.error_type,
                                                                            f.error_message)
    assert "4 trials: 3 ok (3 computed, 0 reused), 1 failed" in text
    assert str(b.manifest) in text and "Settings" in text and "cutoff_hz = fitted" in text  # the default (issue 12 item 4)
    assert "Sagittal plane only" in text
    # each axis's sign convention, as in the per-trial report (the curves are PNGs: their captions and the
    # table notes say it in text)
    assert "+ flexor (hip, knee), + dorsiflexor (ankle)" in text and "+ flexion" in text


def test_cohort_html_tables_equal_cohort_csv(batch):
    out, _ = batch
    p = _parse(out / "cohort.html")
    df = pd.read_csv(out / "cohort.csv", dtype={"subject_id": str, "trial": str})
    assert list(zip(df["subject_id"], df["trial"])) == [("S01", "walk1"), ("S01", "walk2"), ("S02", "walk1")]

    peaks = {(r["subject"], r["trial"], r["joint"]): r for r in _rows(p, "peaks-trial")}
    assert len(peaks) == 3 * 6
    for _, c in df.iterrows():
        for j in JOINTS:
            r = peaks[(c["subject_id"], c["trial"], j)]
            # a peak on a frame whose foot load was estimated off the plates is marked, as in the trial report
            assert [r["max N·m"], r["min N·m"], r["max N·m/kg"], r["min N·m/kg"]] == [
                f"{c[f'{j}_{k}']:.4g}" + (" (est.)" if c[f"{j}_{k.split('_')[0]}_from_estimated"] else "")
                for k in ("max_Nm", "min_Nm", "max_Nm_per_kg", "min_Nm_per_kg")]
    assert df[[f"{j}_{k}_from_estimated" for j in JOINTS for k in ("max", "min")]].to_numpy().any(), \
        "the sample trials have peaks on estimated frames: the marks are exercised"
    # per subject: the mean over the subject's trials of the measured peaks; estimated ones left out and counted
    subj = {(r["subject"], r["joint"]): r for r in _rows(p, "peaks-subject")}
    for sid, g in df.groupby("subject_id"):
        for j in JOINTS:
            est = g[f"{j}_max_from_estimated"].to_numpy(bool)
            n_est = max(int(est.sum()), int(g[f"{j}_min_from_estimated"].to_numpy(bool).sum()))
            assert subj[(sid, j)]["trials"] == str(len(g)) + (f" ({n_est} est.)" if n_est else "")
            x = g[f"{j}_max_Nm_per_kg"]
            want = f"{x.mean():.4g} (est.)" if est.all() else f"{x[~est].mean():.4g}"
            assert subj[(sid, j)]["mean max N·m/kg"] == want
    # roles: S01's virtual socket is on the right, S02's on the left
    assert peaks[("S01", "walk1", "knee_r")]["side"] == "virtual socket side"
    assert peaks[("S02", "walk1", "knee_r")]["side"] == "other side"

    eq = {(r["subject"], r["trial"]): r for r in _rows(p, "equivalence-table")}
    for _, c in df.iterrows():
        r = eq[(c["subject_id"], c["trial"])]
        assert r["max |u_s − ū| N·m"] == f"{c['equivalence_max_abs_Nm']:.3e}"
        assert r["≤ 1e-09 N·m"] == "yes"  # docs/FORMATS.md §Tolerances: the equivalence holds in every trial
        for col in [k for k in df.columns if k.startswith("equivalence_") and k != "equivalence_max_abs_Nm"]:
            j = col[len("equivalence_"):-len("_max_abs_Nm")]
            want = "–" if pd.isna(c[col]) else f"{c[col]:.3e}"
            assert r[f"{j} N·m"] == want

    st = {(r["subject"], r["trial"], r["parameter"]): r for r in _rows(p, "spatiotemporal-trial")}
    prosthetic = {"S01": "r", "S02": "l"}
    for _, c in df.iterrows():
        ps = prosthetic[c["subject_id"]]
        ins = "l" if ps == "r" else "r"
        for key, label in (("speed_m_s", "Walking speed"), ("stride_length_m", "Stride length"),
                           ("double_support_pct", "Double support")):
            r = st[(c["subject_id"], c["trial"], label)]
            assert r["intact (other side)"] == f"{c[f'{key}_{ins}_mean']:.3g}"
            assert r["prosthetic (virtual socket side)"] == f"{c[f'{key}_{ps}_mean']:.3g}"
            assert r["SI %"] == f"{c[f'{key}_si_pct'] + 0.0:.2f}"  # to 0.01 %: below that it is symmetric
            # the symmetry index is intact vs prosthetic, as docs/FORMATS.md §Result tables and the per-trial
            # report define it
            i, q = c[f"{key}_{ins}_mean"], c[f"{key}_{ps}_mean"]
            assert c[f"{key}_si_pct"] == pytest.approx(100 * (i - q) / ((i + q) / 2), rel=1e-6)


def test_cohort_pdf_has_the_page_list(batch):
    out, _ = batch
    pages = cohort_pdf_pages(load_cohort(out))
    # title, trials, failures, peaks per subject, peaks per trial, equivalence table and plot, spatiotemporal per
    # subject, per trial (27 rows > ROWS_PER_PAGE = 26: two pages), curves of the prosthetic and intact sides
    assert len(pages) == 12, pages
    assert pages[-2].startswith("Per gait cycle, prosthetic") and "(2 of 2)" in pages[-3]
    pdf = out / "cohort.pdf"
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert _pdf_page_count(pdf) == len(pages)


def test_curves_pool_the_strides_of_a_subject(batch):
    """S01's two trials are the same file: pooled over both, the mean is the trial's and the SD zero."""
    from mocap_id.report.cohort import curve_data

    out, _ = batch
    data = load_cohort(out)
    curves = curve_data(data, prosthetic=True)
    assert set(curves) == {"S01", "S02"} and curves["S01"]["side"] == "r" and curves["S02"]["side"] == "l"
    C = data.cycles.query("subject_id == 'S01' and trial == 'walk1' and side == 'r'")
    m, sd = curves["S01"]["knee_torque"]
    np.testing.assert_allclose(m, C["knee_r_torque_mean"].to_numpy() / 64.0, rtol=1e-12)  # N·m/kg, 64 kg
    assert curves["S01"]["n"] == 2 * int(C["n_strides"].iloc[0])
    np.testing.assert_allclose(sd, 0.0, atol=1e-12)  # identical strides (the trials are copies)
    ma, _ = curves["S01"]["knee_angle"]
    np.testing.assert_allclose(ma, np.degrees(C["knee_r_angle_mean"].to_numpy()), rtol=1e-12)


def test_report_command_rerenders_the_cohort_report(batch, tmp_path):
    out, _ = batch
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    (copy / "cohort.html").unlink()
    (copy / "cohort.pdf").unlink()
    r = subprocess.run([str(_CLI), "report", str(copy)], capture_output=True, text=True, timeout=300,
                       check=False, encoding="utf-8")
    assert r.returncode == 0, r.stderr
    assert "cohort.html" in r.stdout and "cohort.pdf" in r.stdout
    assert _pdf_page_count(copy / "cohort.pdf") == 12

    def text(p: Path) -> list[str]:
        return [t for t in _parse(p).text if t.strip() and not re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d", t)]

    # the same report from the files on disk as from the batch in memory (paths aside)
    strip = lambda xs: [x.replace(str(copy), str(out)) for x in xs]
    assert strip(text(copy / "cohort.html")) == text(out / "cohort.html")


def test_a_report_that_cannot_be_rendered_does_not_lose_the_batch(batch, monkeypatch):
    from mocap_id.report import cohort

    out, b = batch

    def boom(*a, **k):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(cohort, "render_cohort_reports", boom)
    with pytest.warns(UserWarning, match="cohort report .* was not written: RuntimeError: renderer crashed"):
        got = write_cohort_report(out, b.to_dict(), ["html"])
    assert got == {"report_error": "RuntimeError: renderer crashed"}


def test_a_batch_where_every_trial_fails_still_reports(tmp_path):
    text = SUBJECTS.split('[[subjects]]\nid = "S02"')[0].replace('"S01/*.c3d"', '"S01/broken.c3d"')
    m = make_batch(tmp_path, {"S01": ["broken"]}, ("S01/broken",), text=text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to plot is no reason for a warning
        b = run_batch(m, tmp_path / "out", workers=1)
    assert b.counts["failed"] == 1 and b.cohort["report"]["html"] == "cohort.html"
    p = _parse(tmp_path / "out" / "cohort.html")
    text_ = " ".join(p.text)
    assert "truncated" in text_ and "No successful trial" in text_
    assert _pdf_page_count(tmp_path / "out" / "cohort.pdf") == len(cohort_pdf_pages(load_cohort(tmp_path / "out")))


def _not_blank(png: Path) -> float:
    from PIL import Image

    a = np.asarray(Image.open(png).convert("L"), float)
    return float(np.mean(a < 200))


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="pdftoppm (poppler-utils) is not installed")
def test_cohort_pdf_rasterizes(batch, tmp_path):
    out, _ = batch
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(out / "cohort.pdf"), str(tmp_path / "pg")], check=True,
                   timeout=120, capture_output=True)
    pngs = sorted(tmp_path.glob("pg-*.png"))
    assert len(pngs) == 12
    for png in pngs:  # every page has ink (a one-row table page is the sparsest: > 0.3 % at 40 dpi)
        assert _not_blank(png) > 0.003, png.name


@pytest.mark.skipif(not any(shutil.which(c) for c in ("chromium", "chromium-browser", "google-chrome")),
                    reason="no headless Chromium installed (chromium / chromium-browser / google-chrome)")
def test_cohort_html_screenshot(batch, tmp_path):
    out, _ = batch
    exe = next(shutil.which(c) for c in ("chromium", "chromium-browser", "google-chrome") if shutil.which(c))
    shot = tmp_path / "shot.png"
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--host-resolver-rules=MAP * ~NOTFOUND",  # any external fetch would fail, not hang
           "--window-size=1200,3000", "--hide-scrollbars", f"--screenshot={shot}", (out / "cohort.html").as_uri()]
    subprocess.run(cmd, check=True, timeout=120, capture_output=True)
    assert shot.exists() and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _not_blank(shot) > 0.02


# --------------------------------------------------------------------------------------------- PDF in the pool


def _pdf_text(pdf: Path) -> list[str]:
    """Each page's text, the report date (minutes) blanked."""
    from pypdf import PdfReader

    return [re.sub(r"\d{4}-\d\d-\d\d \d\d:\d\d", "DATE", p.extract_text()) for p in PdfReader(pdf).pages]


def test_pdf_drawn_in_a_pool_equals_the_pdf_drawn_alone(batch, tmp_path):
    """Table pages drawn by worker processes, figure pages here, put in order: the same pages, in the same order,
    with the same text as the PDF drawn in one process; nothing left beside it. Three runs of table pages over
    two workers, so that one worker draws two and the order of completion differs from the page order."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from mocap_id.report.cohort import pdf_page_split, render_cohort_reports

    out, b = batch
    alone, pooled = tmp_path / "alone", tmp_path / "pooled"
    for d in (alone, pooled):
        shutil.copytree(out, d)
    render_cohort_reports(alone, ["pdf"], batch=b.to_dict())
    assert len(pdf_page_split(load_cohort(pooled), 3)[1]) == 3
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as ex:
        got = render_cohort_reports(pooled, ["html", "pdf"], batch=b.to_dict(), executor=ex, parts=3)
    assert got == {"html": pooled / "cohort.html", "pdf": pooled / "cohort.pdf"}
    a, p = _pdf_text(alone / "cohort.pdf"), _pdf_text(pooled / "cohort.pdf")
    assert len(p) == len(cohort_pdf_pages(load_cohort(pooled))) == 12
    assert p == a
    assert "Per gait cycle, intact" in p[-1] and "Per gait cycle, prosthetic" in p[-2] and "Trials" in p[1]
    assert sorted(x.name for x in pooled.iterdir() if x.name.startswith(".")) == []
    from pypdf import PdfReader

    assert PdfReader(pooled / "cohort.pdf").metadata["/Title"] == "mocap_id cohort report: manifest.toml"


def test_pdf_page_split_puts_each_page_in_one_part(batch):
    """The figure pages apart (drawn where the HTML's figures are built), the table pages in contiguous runs
    whose lengths differ by at most one; together every page exactly once."""
    from mocap_id.report.cohort import pdf_page_split

    data = load_cohort(batch[0])
    titles = cohort_pdf_pages(data)
    figs = {t for _, t, _ in COHORT_FIGURES}
    for parts in (1, 2, 3, 5, len(titles), len(titles) + 4):
        fig_pages, runs = pdf_page_split(data, parts)
        assert [titles[k] for k in fig_pages] == [t for t in titles if t in figs] and len(fig_pages) == 3
        tables = [k for k in range(len(titles)) if k not in fig_pages]
        assert len(runs) == min(parts, len(tables)) and all(runs)
        assert [k for r in runs for k in r] == tables  # in page order, each once
        assert max(map(len, runs)) - min(map(len, runs)) <= 1


class _FailingPool:
    """An executor whose second page range fails after the first is written."""

    def __init__(self):
        self.calls = 0

    def submit(self, fn, *args):
        from concurrent.futures import Future

        self.calls += 1
        f = Future()
        if self.calls == 2:
            f.set_exception(MemoryError("worker ran out of memory"))
        else:
            f.set_result(fn(*args))
        return f


def test_a_failing_page_range_leaves_the_earlier_pdf_and_no_part_files(batch, tmp_path):
    from mocap_id.report.cohort import render_cohort_reports

    out, b = batch
    d = tmp_path / "out"
    shutil.copytree(out, d)
    before = (d / "cohort.pdf").read_bytes()
    with pytest.raises(MemoryError, match="out of memory"):
        render_cohort_reports(d, ["pdf"], batch=b.to_dict(), executor=_FailingPool(), parts=2)
    assert (d / "cohort.pdf").read_bytes() == before
    assert [x.name for x in d.iterdir() if x.name.startswith(".")] == []
    # in a batch the failure is recorded, never raised
    with pytest.warns(UserWarning, match="was not written: MemoryError: worker ran out of memory"):
        got = write_cohort_report(d, b.to_dict(), ["pdf"], executor=_FailingPool(), parts=2)
    assert got == {"report_error": "MemoryError: worker ran out of memory"}
