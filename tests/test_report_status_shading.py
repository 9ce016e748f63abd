"""Report figures shade the frames whose ground reaction was estimated off the plates and the invalid frames
(issue 12 item 2), with a legend entry; read from the figures' artists, not their pixels."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mocap_id.sample as S
from mocap_id.app.pipeline import analyze_file
from mocap_id.report.figures import figure_list


@pytest.fixture(scope="module")
def gait():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the sample's label and off-plate warnings are tested elsewhere
        res = analyze_file(S.path("Gait.c3d"), S.path("gait_subject.toml"))
    T = res.tables()
    figs = {key: fn(res, T) for key, _, fn in figure_list(res)}
    return res, T, figs


def _runs(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """The frame runs of ``mask`` as spans covering each frame's sample interval (half a step either side)."""
    dt = float(np.median(np.diff(t)))
    out, k = [], 0
    while k < mask.size:
        if mask[k]:
            j = k
            while j + 1 < mask.size and mask[j + 1]:
                j += 1
            out.append((t[k] - dt / 2, t[j] + dt / 2))
            k = j + 1
        else:
            k += 1
    return out


def _expected(res, side: str) -> dict[str, list[tuple[float, float]]]:
    """From the result's own per-frame arrays (not the report's reading of the table)."""
    t = np.asarray(res.time, float)
    status = np.asarray(res.frame_status[side]).astype(str)
    support = np.asarray(res.support[side]).astype(str)
    invalid = status != "valid"
    estimated = np.isin(support, ("estimated", "contact constraint")) & ~invalid
    return {"estimated": _runs(estimated, t), "invalid": _runs(invalid, t)}


def _spans(ax, gid: str) -> list[tuple[float, float]]:
    out = []
    for c in ax.collections:
        if c.get_gid() == gid:
            for p in c.get_paths():
                x = p.vertices[:, 0]
                out.append((float(x.min()), float(x.max())))
    return sorted(out)


@pytest.mark.parametrize("key", ["torques", "powers", "grf", "residuals", "fig1", "socket"])
def test_shaded_spans_are_the_estimated_and_invalid_frame_runs(gait, key):
    res, T, figs = gait
    fig = figs[key]
    ps = next(j[-1] for j in res.subsystem_joints if j.endswith(("_l", "_r")))
    sides = {"fig1": (ps,), "socket": (ps,)}.get(key, ("l", "r"))
    panels = [ax for ax in fig.axes if ax.lines]
    assert panels
    for s in ("l", "r"):
        exp = _expected(res, s)
        assert exp["estimated"] and exp["invalid"], "Gait.c3d has both on each side: the test needs them"
        for ax in panels:
            if key == "grf":  # one row per foot (its y label names it), shaded for that foot only
                sides = ("l",) if ax.get_ylabel().startswith("left") else ("r",)
            for kind in ("estimated", "invalid"):
                got = _spans(ax, f"{kind}_{s}")
                if s in sides:
                    # 1e-9 s: the same arithmetic on the same time stamps (float64 rounding only)
                    np.testing.assert_allclose(got, exp[kind], atol=1e-9, err_msg=f"{key} {kind}_{s}")
                else:
                    assert got == [], f"{key}: side {s} does not load these torques, nothing shaded for it"
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any("estimated off the plates" in lab for lab in labels), labels
    assert any("invalid frames: torques not reported" in lab for lab in labels), labels


def test_angles_are_not_shaded_they_do_not_depend_on_the_ground_reaction(gait):
    _, _, figs = gait
    assert not [c for ax in figs["angles"].axes for c in ax.collections if str(c.get_gid()).startswith(
        ("estimated_", "invalid_"))]


def test_the_shading_is_one_artist_per_side_and_kind_not_one_per_run(gait):
    _, _, figs = gait
    ax = figs["torques"].axes[0]
    gids = [c.get_gid() for c in ax.collections if c.get_gid()]
    assert sorted(g for g in gids if g != "events") == sorted({"estimated_l", "estimated_r", "invalid_l",
                                                                "invalid_r"})
    assert gids.count("events") == 2  # the event lines likewise: one collection for strikes, one for offs


def test_dense_lines_are_rasterized_in_the_pdf_only(tmp_path):
    """A 10 kHz trial's curves (tens of thousands of points) go into the PDF as an image, the short ones as
    vectors; the PNG is drawn the same either way."""
    from mocap_id.report.figures import DENSE_LINE_POINTS, new_figure, png_bytes, rasterize_dense
    from mocap_id.report.pdf_report import write_pdf

    def page():
        fig = new_figure()
        ax = fig.add_subplot()
        t = np.linspace(0, 1, 4 * DENSE_LINE_POINTS)
        ax.plot(t, np.sin(40 * t), label="dense")
        ax.plot(t[::100], np.cos(40 * t[::100]), label="short")
        return fig

    fig = page()
    before = png_bytes(fig)
    assert rasterize_dense(fig) == 1
    dense, short = fig.axes[0].get_lines()
    assert dense.get_rasterized() and not short.get_rasterized()
    assert png_bytes(fig) == before  # Agg draws raster anyway: identical bytes
    write_pdf([page()], tmp_path / "r.pdf", "t")
    assert b"/Subtype /Image" in (tmp_path / "r.pdf").read_bytes()  # the dense curve became an image
