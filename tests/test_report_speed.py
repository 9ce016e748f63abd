"""The reports' speed-ups keep the reports whole (issue 14): drawing the HTML in a forked child gives the same page
as drawing it here, a child that fails is replaced by a serial render, and the trial PDF sets in the standard fonts
only the pages they can draw. Timing itself is ``benchmarks/cli_analyze.py``."""

from __future__ import annotations

import os
import warnings

import pytest

import mocap_id.report as rep
import mocap_id.sample as S
from mocap_id.app.pipeline import analyze_file

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="forking renderer is POSIX only")


@pytest.fixture(scope="module")
def result():
    with warnings.catch_warnings():  # Gait.c3d's known FP2 baseline warning (it is in the report's notes)
        warnings.simplefilter("ignore")
        return analyze_file(S.path("Gait.c3d"), S.path("gait_subject.toml"))


def test_forked_html_equals_serial_html(result, tmp_path, monkeypatch):
    forks = []
    real_fork = rep._fork
    monkeypatch.setattr(rep, "can_fork_renderer", lambda: True)
    monkeypatch.setattr(rep, "_fork", lambda work: forks.append(1) or real_fork(work))
    par = rep.render_reports(result, (tmp_path / "par").mkdir() or tmp_path / "par", parallel=True)
    ser = rep.render_reports(result, (tmp_path / "ser").mkdir() or tmp_path / "ser", parallel=False)
    assert forks == [1]
    assert list(par) == list(ser) == ["html", "pdf"]
    assert par["html"].read_bytes() == ser["html"].read_bytes()
    assert par["pdf"].stat().st_size > 0


def test_failed_child_falls_back_to_a_serial_render(result, tmp_path, monkeypatch):
    def failing_fork(work):  # a child that dies before writing anything
        pid = os.fork()
        if pid == 0:
            os._exit(3)
        return pid

    monkeypatch.setattr(rep, "can_fork_renderer", lambda: True)
    monkeypatch.setattr(rep, "_fork", failing_fork)
    out = rep.render_reports(result, tmp_path, parallel=True)
    assert out["html"].is_file() and b"<html" in out["html"].read_bytes()[:500].lower()


def test_no_fork_with_a_foreign_thread(monkeypatch):
    import threading

    stop = threading.Event()
    t = threading.Thread(target=stop.wait, name="someone-elses-thread", daemon=True)
    t.start()
    try:
        assert not rep.can_fork_renderer()
    finally:
        stop.set()
        t.join()


def test_drawn_texts_are_the_texts_a_draw_shows(result):
    """drawn_texts skips only hidden axes (whose ticks a draw never creates): on every figure of the trial
    report it finds every non-empty text findobj finds, so the standard-font check misses no character."""
    from matplotlib.text import Text

    from mocap_id.report.figures import figure_list
    from mocap_id.report.pdf_report import build_pages, drawn_texts

    T = result.tables()
    for fig in [fn(result, T) for _, _, fn in figure_list(result)] + list(build_pages(result, T, figures=[])):
        mine = set(map(id, drawn_texts(fig)))
        for t in fig.findobj(Text):
            visible_axis = all(a.axison for a in fig.axes if t in a.findobj(Text)) if t.get_text() else True
            if t.get_text() and visible_axis:
                assert id(t) in mine, t.get_text()
