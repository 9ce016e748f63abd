"""The simulation study's report (report.html, report.pdf): self-contained (every src/href inline or an in-page
anchor, every image decodes), the key numbers are the study's, the PDF has the pages its page list promises,
nothing temporary is left in the folder, and a study with its optional parts skipped still renders every page.
Where poppler is installed the PDF is rasterized and every page checked to have ink.

One short study (2 steps, 1 replayed step, no Poincaré map) is built once for the module (~30 s on a loaded
2-core machine)."""

from __future__ import annotations

import base64
import dataclasses
import io
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _html import assert_self_contained, parse_html, pdf_page_count  # tests/_html.py

from mocap_id.report.simulation import (
    SIMULATION_FIGURES,
    render_simulation_report,
    simulation_pdf_pages,
)
from mocap_id.simulate.study import report_data


@pytest.fixture(scope="module")
def setup():
    from mocap_id import sample
    from mocap_id.io.definitions import load_models
    from mocap_id.simulate.study import StudySettings, run_study

    models = load_models()
    if sample.path("gait_optimized.toml").is_file():
        from mocap_id.io.gait_file import read_gait

        gait = read_gait(sample.path("gait_optimized.toml"))
    else:  # the shipped optimized gait is not there yet: the fitted one (the optimizer's start)
        from mocap_id.app.sample_gait import fit_sample_gait

        gait = fit_sample_gait(models.full).gait
    study = run_study(models, gait, StudySettings(steps=2, replay_steps=1, poincare=False))
    return models, gait, study


@pytest.fixture(scope="module")
def report(setup, tmp_path_factory):
    models, gait, study = setup
    out = tmp_path_factory.mktemp("simreport") / "simulate"  # not existing yet: the renderer creates it
    return out, render_simulation_report(study, models, gait, out, data=report_data(study, models, gait))


_parse = parse_html
_pdf_page_count = pdf_page_count


def test_writes_both_atomically(report):
    out, paths = report
    assert paths == {"html": out / "report.html", "pdf": out / "report.pdf"}
    assert sorted(x.name for x in out.iterdir()) == ["report.html", "report.pdf"]  # no temporary file left


def test_html_is_self_contained_and_images_decode(report):
    from PIL import Image

    _, paths = report
    text = paths["html"].read_text(encoding="utf-8")
    p = _parse(text)
    imgs = [v for tag, k, v in p.refs if tag == "img"]
    assert len(imgs) == len(SIMULATION_FIGURES) == 7
    assert_self_contained(text, p, inline="data:image/png;base64,")
    for v in imgs:  # every embedded image decodes, a whole A4-landscape figure at 80 dpi
        im = Image.open(io.BytesIO(base64.b64decode(v.split(",", 1)[1], validate=True)))
        im.load()
        assert im.format == "PNG" and im.size == (935, 661)


def test_html_states_the_key_numbers(setup, report):
    models, _, study = setup
    text = " ".join(_parse(report[1]["html"].read_text(encoding="utf-8")).text)
    s = study.summary()
    assert "sagittal plane only" in text.lower()
    assert f"{s['theorem_max_abs_Nm']:.3e} N·m" in text and "≤ 1e-09 N·m" in text
    for d, v in s["run1_run2_state_max_abs"].items():
        assert f"run 1 vs run 2 state max |Δx|, {d}" in text and f"{v:.3e}" in text
    assert f"requested {study.settings.steps}; completed run 1 {study.run1.steps_completed}" in text
    assert models.full.spec.name in text
    from mocap_id._version import __version__

    assert f"mocap_id {__version__}" in text
    for a, t, _ in SIMULATION_FIGURES:
        assert t in text


def test_pdf_has_the_page_list(report):
    pages = simulation_pdf_pages()
    assert len(pages) == 9 and pages[2].startswith("Fig. 4") and pages[4].startswith("Fig. 6")
    assert _pdf_page_count(report[1]["pdf"]) == len(pages)


def test_missing_parts_still_render_every_page(setup, tmp_path):
    """run 3/4/5 and the fixed point skipped (or failed): each figure says so; an eigenvalue plot from a made-up
    FixedPoint exercises the stable/unstable panel without the minutes the Poincaré map takes."""
    from mocap_id.simulate.poincare import FixedPoint

    models, gait, study = setup
    bare = dataclasses.replace(study, run4=None, run5=None, replay=None, fixed_point=None, model2_factor=None,
                               tracking={"run2": study.tracking["run2"]}, poincare_error="did not converge")
    paths = render_simulation_report(bare, models, gait, tmp_path / "bare", data=report_data(bare, models, gait))
    assert _pdf_page_count(paths["pdf"]) == len(simulation_pdf_pages())
    text = " ".join(_parse(paths["html"].read_text(encoding="utf-8")).text)
    assert "3 not run" in text and "4 not run" in text and "5 not run" in text
    fp = FixedPoint(z=np.zeros(3), residual=1e-10, converged=True, iterations=2, history=(1e-3, 1e-10),
                    jacobian=np.zeros((3, 3)), eigenvalues=np.array([0.5 + 0.3j, 0.5 - 0.3j, -0.2]))
    settings = dataclasses.replace(study.settings, poincare=True)
    with_fp = dataclasses.replace(bare, fixed_point=fp, poincare_error=None, settings=settings)
    paths = render_simulation_report(with_fp, models, gait, tmp_path / "fp", formats=("html",),
                                     data=report_data(with_fp, models, gait))
    assert set(paths) == {"html"}
    text = " ".join(_parse(paths["html"].read_text(encoding="utf-8")).text)
    assert "Poincaré map: max |λ| (non-trivial)" in text and f"{abs(0.5 + 0.3j):.4g}" in text and "stable" in text


def _ink(png: Path) -> float:
    from PIL import Image

    a = np.asarray(Image.open(png).convert("L"), float)
    return float(np.mean(a < 200))


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="pdftoppm (poppler-utils) is not installed")
def test_pdf_rasterizes(report, tmp_path):
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(report[1]["pdf"]), str(tmp_path / "pg")], check=True,
                   timeout=120, capture_output=True)
    pngs = sorted(tmp_path.glob("pg-*.png"))
    assert len(pngs) == len(simulation_pdf_pages())
    for png in pngs:  # every page has ink (text pages > 0.5 %)
        assert _ink(png) > 0.005, png.name


# --------------------------------------------------------------------------- issue 14: what a reader sees


def _ctx(setup):
    from mocap_id.report.simulation import _Ctx

    models, gait, study = setup
    return _Ctx(study, models, gait, report_data(study, models, gait))


def test_skipped_poincare_page_says_so_and_how_to_run_it(setup):
    from matplotlib.text import Text

    from mocap_id.report.simulation import fig_poincare

    fig = fig_poincare(_ctx(setup))
    text = " ".join(t.get_text() for t in fig.findobj(Text))
    assert "skipped" in text and "--no-poincare" in text and "mocap-id simulate" in text
    assert "StudySettings" not in text
    assert not fig.axes  # no empty eigenvalue planes


def test_fig6_titles_fit_and_off_scale_samples_are_not_drawn(setup):
    from mocap_id.report.simulation import fig6_tracking

    fig = fig6_tracking(_ctx(setup))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    for ax in fig.axes:
        box = ax.title.get_window_extent(renderer)
        # the title inside the page, to a pixel (anti-aliasing rounds extents outward)
        assert box.x0 >= page.x0 - 1 and box.x1 <= page.x1 + 1, ax.get_title()
        lo, hi = ax.get_ylim()
        for line in ax.get_lines():
            y = np.asarray(line.get_ydata(), float)
            y = y[np.isfinite(y)]
            assert y.size == 0 or (y.min() >= lo and y.max() <= hi), "a curve leaves its axis"


def test_sampled_sensor_page_gives_the_verdict_next_to_the_plot(setup, tmp_path):
    """The sensor page draws what the sweep computed (a made-up sweep here: the report only reads) and says its
    verdict in words, in the HTML next to the figure."""
    from mocap_id.report.simulation import _Ctx, fig_realistic
    from mocap_id.simulate.sensors import sweep_verdict

    models, gait, study = setup
    per = {"1000": {"max_abs_dev_Nm": 8.0, "max_abs_dev_by_domain": {"pt": 1.5, "pw": 8.0}, "impact_hold_max_Nm": 90.0,
                    "max_deflection": [0.003, 0.004, 0.04], "max_spring_force": [800.0, 750.0, 160.0],
                    "status": "completed", "steps_completed": 2}}
    sweep = {"target_Nm": 10.0, "max_abs_dev_Nm": {"1000": 8.0}, "rate_needed_hz": {"stiff": 1000.0},
             "ends": {"stiff": {"socket": {"k_x_N_m": 2e5, "k_rz_Nm_rad": 2000.0}, "rates": per}}}
    sweep["verdict"] = sweep_verdict(sweep)
    assert "1000 Hz is the lowest rate run that keeps it within 10 N·m" in sweep["verdict"]
    data = report_data(study, models, gait)
    fig = fig_realistic(_Ctx(study, models, gait, data, sweep))
    ax = fig.axes[0]
    assert any(abs(ln.get_ydata()[0] - 120.0) < 1e-12 for ln in ax.get_lines() if len(ln.get_ydata()) == 2)
    paths = render_simulation_report(study, models, gait, tmp_path / "s", formats=("html",), data=data,
                                     realistic=sweep)
    text = " ".join(_parse(paths["html"].read_text(encoding="utf-8")).text)
    assert "Verdict." in text and "lowest rate run" in text
