"""Report figures: one function per figure, each reading a result's tables/summary and returning a matplotlib
``Figure`` (never recomputing dynamics, docs/ARCHITECTURE.md: ``report`` only reads).

Figures are built on ``matplotlib.figure.Figure`` with an explicit Agg canvas, never through ``pyplot``: nothing
global is switched (a notebook's backend is left alone) and nothing needs a display. The same figures feed the
HTML report (PNG, base64) and the PDF (vector pages).

Sign conventions (docs/NOTATION.md §Conventions) are written on every axis: "+ flexion" / "+ dorsiflexion" for
angles, "+ flexor" / "+ dorsiflexor" moment for torques, "+ generation" for powers.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

#: Lower display bound of the log-scale equivalence plot: exact zeros (|u_s − ū| = 0 in floating point) cannot be
#: drawn on a log axis, so they are drawn at this floor and the caption says so.
LOG_FLOOR_NM = 1e-17
#: The bound docs/FORMATS.md §Tolerances states for the equivalence (every ``equivalence_max_abs_Nm`` value ≤
#: this).
EQUIVALENCE_BOUND_NM = 1e-9

PAGE_SIZE_IN = (11.69, 8.27)  # A4 landscape
SIDE_COLORS = {"l": "#1f77b4", "r": "#d62728"}
SUPPORT_COLORS = {"plate": "#2ca02c", "estimated": "#ff7f0e", "contact constraint": "#ff7f0e", "swing": "#dddddd"}
#: Background of the frames whose ground reaction was estimated off the plates (per side, in the side's colour)
#: and of the invalid frames (torques not reported; grey hatch), in every time plot (:func:`status_spans`).
ESTIMATED_ALPHA = 0.10
INVALID_STYLE = {"facecolor": "none", "edgecolor": "0.45", "hatch": "////", "lw": 0}

JOINT_KINDS = ("hip", "knee", "ankle")
ANGLE_SIGN = {"hip": "+ flexion", "knee": "+ flexion", "ankle": "+ dorsiflexion"}
TORQUE_SIGN = {"hip": "+ flexor moment", "knee": "+ flexor moment", "ankle": "+ dorsiflexor moment"}
POWER_SIGN = "+ generation"


#: Fixed margins (figure fractions) of an A4-landscape figure page. Fixed, not constrained layout: solving the
#: constrained layout cost about as much as drawing the figure (measured: 1.0 s of 2.4 s for the ten figures of
#: Gait.c3d), and these pages all have the same few shapes.
MARGINS = {"left": 0.085, "right": 0.985, "top": 0.925, "bottom": 0.12, "hspace": 0.14, "wspace": 0.2}


def new_figure(size: tuple[float, float] = PAGE_SIZE_IN, **margins: float) -> Figure:
    """A figure on its own Agg canvas (no pyplot) with :data:`MARGINS`, updated by ``margins``."""
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(**{**MARGINS, **margins})
    return fig


def set_title(ax, text: str, **kw: Any) -> None:
    """``ax.set_title`` at the fixed height y = 1 (+ the usual pad): matplotlib's automatic title position measures
    the axis' tick labels at every draw of every titled panel (measured: ~13 % of the report's drawing time) to
    lift a title over top tick labels, which these figures never have."""
    ax.set_title(text, y=1.0, **kw)


#: Lines with more points than this are rasterized in the PDF (:func:`rasterize_dense`): a 10 kHz trial's curves
#: hold tens of thousands of points each, which as vector paths make the page slow to write and to display,
#: while at print size they are no sharper than a 150-dpi image of them.
DENSE_LINE_POINTS = 5000
#: Resolution of the rasterized parts of a PDF page, dots per inch.
PDF_RASTER_DPI = 150


def rasterize_dense(fig: Figure, points: int = DENSE_LINE_POINTS) -> int:
    """Mark the lines of ``fig`` with more than ``points`` vertices as rasterized (vector outputs draw them as
    an image at the save resolution; the PNG is unaffected); returns how many were marked."""
    n = 0
    for ax in fig.axes:
        for line in ax.get_lines():
            if len(line.get_xdata(orig=False)) > points:
                line.set_rasterized(True)
                n += 1
    return n


def png_bytes(fig: Figure, dpi: int = 80) -> bytes:
    """``fig`` as PNG bytes at ``dpi``."""
    buf = io.BytesIO()
    # zlib level 1: a third of level 6's encoding time for ~15 % more bytes (measured on Gait.c3d's figures)
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    return buf.getvalue()


# --------------------------------------------------------------------------------------------------- helpers


def prosthesis_side(result: Any) -> str | None:
    """'l' or 'r': the side of the subsystem joints (prosthesis, or virtual socket when able-bodied)."""
    for j in getattr(result, "subsystem_joints", ()) or getattr(result.sub, "names", ()):
        if j.endswith(("_l", "_r")):
            return j[-1]
    return None


def side_label(result: Any, s: str) -> str:
    """Side ``s`` (``"l"`` / ``"r"``) named with its role, e.g. ``"right (prosthesis)"``."""
    ps = prosthesis_side(result)
    name = {"l": "left", "r": "right"}.get(s, s)
    if ps is None:
        return name
    able = getattr(result, "metadata", {}).get("prosthesis") is None
    if s == ps:
        return f"{name} ({'virtual socket side' if able else 'prosthesis'})"
    return f"{name} ({'other side' if able else 'intact'})"


def _kind(joint: str) -> str:
    return joint.rsplit("_", 1)[0]


def _events_lines(ax, events: pd.DataFrame) -> None:
    """Foot strikes (solid) and offs (dotted) as full-height lines in the side's colour: one LineCollection per
    kind, not one Line2D per event (drawing ~20 events x 3 panels x 2 outputs as separate artists cost a tenth of
    the report's drawing time)."""
    if events is None or events.empty:
        return
    t = events["time_s"].to_numpy(float)
    side = events["side"].astype(str).to_numpy()
    kind = events["kind"].astype(str).to_numpy()
    for strike in (True, False):
        k = (kind == "strike") == strike
        if k.any():
            ax.add_collection(LineCollection([[(x, 0.0), (x, 1.0)] for x in t[k]],
                                             colors=[SIDE_COLORS.get(s, "k") for s in side[k]], linewidths=0.6,
                                             linestyles="-" if strike else ":", alpha=0.6,
                                             transform=ax.get_xaxis_transform(), gid="events"), autolim=False)


def _no_data(fig: Figure, title: str, why: str) -> Figure:
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.text(0.5, 0.5, why, ha="center", va="center", fontsize=12, wrap=True)
    fig.suptitle(title)
    return fig


def status_spans(T: Mapping[str, pd.DataFrame], side: str) -> dict[str, list[tuple[float, float]]]:
    """Time spans (s) of ``side``'s frames whose load was estimated off the plates (valid ones) and of its invalid
    frames, from ``tables/frame_status`` (:mod:`mocap_id.app.validity`): each run of frames [a, b] spans
    ``t[a] − Δ/2`` to ``t[b] + Δ/2`` (Δ the median step), so a run covers its frames' whole sample intervals.

    Returns
    -------
    dict
        ``"estimated"`` and ``"invalid"`` → list of (t0, t1); empty without a frame-status table.
    """
    out: dict[str, list[tuple[float, float]]] = {"estimated": [], "invalid": []}
    F = T.get("frame_status")
    if F is None or f"load_{side}" not in F:
        return out
    t = F.index.to_numpy(dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    invalid = F[f"status_{side}"].to_numpy().astype(str) != "valid"
    estimated = np.isin(F[f"load_{side}"].to_numpy().astype(str), ("estimated", "contact constraint")) & ~invalid
    for key, mask in (("estimated", estimated), ("invalid", invalid)):
        d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1):
            out[key].append((float(t[a] - dt / 2), float(t[b] + dt / 2)))
    return out


def _shade_status(ax, T: Mapping[str, pd.DataFrame], sides=("l", "r")) -> None:
    """Shade ``sides``' estimated (side colour) and invalid (grey hatch) frames over the whole height of ``ax``:
    one collection per side and kind (``gid`` ``"estimated_l"``, ``"invalid_r"``, …), not one patch per run."""
    for s in sides:
        spans = status_spans(T, s)
        for key, style in (("estimated", {"facecolor": SIDE_COLORS[s], "alpha": ESTIMATED_ALPHA, "lw": 0}),
                           ("invalid", INVALID_STYLE)):
            if spans[key]:
                verts = [[(a, 0.0), (b, 0.0), (b, 1.0), (a, 1.0)] for a, b in spans[key]]
                ax.add_collection(PolyCollection(verts, transform=ax.get_xaxis_transform(), zorder=0.5,
                                                 gid=f"{key}_{s}", **style), autolim=False)


def _status_handles(T: Mapping[str, pd.DataFrame], sides=("l", "r"), result: Any = None) -> list[tuple[Any, str]]:
    """Legend entries (handle, label) for the shading :func:`_shade_status` drew (only kinds present)."""
    out = []
    for s in sides:
        if status_spans(T, s)["estimated"]:
            name = side_label(result, s) if result is not None else s
            out.append((Patch(facecolor=SIDE_COLORS[s], alpha=ESTIMATED_ALPHA * 2.5, lw=0),
                        f"{name}: load estimated off the plates"))
    if any(status_spans(T, s)["invalid"] for s in sides):
        out.append((Patch(**{**INVALID_STYLE, "lw": 0.5}), "invalid frames: torques not reported"))
    return out


# --------------------------------------------------------------------------------------------------- figures


def fig_over_time(result: Any, T: Mapping[str, pd.DataFrame], what: str) -> Figure:
    """Joint angles (deg), torques (N·m) or powers (W) over time, one panel per joint kind, both sides."""
    fig = new_figure()
    axes = fig.subplots(3, 1, sharex=True)
    t = np.asarray(T["kinematics"].index)
    names = list(getattr(result, "names", ()))
    for ax, kind in zip(axes, JOINT_KINDS):
        unit, sign = {"angle": ("deg", ANGLE_SIGN[kind]), "torque": ("N·m", TORQUE_SIGN[kind]),
                      "power": ("W", POWER_SIGN)}[what]
        for s in ("l", "r"):
            j = f"{kind}_{s}"
            if what == "angle":
                if j not in names:
                    continue
                y = np.degrees(T["kinematics"][j].to_numpy())
            else:
                table = T["torques" if what == "torque" else "powers"]
                if j not in table:
                    continue
                y = table[j].to_numpy()
            ax.plot(t, y, color=SIDE_COLORS[s], lw=1.3, label=side_label(result, s))
        if what != "angle":  # kinetics depend on the ground reaction; angles (the markers) do not
            _shade_status(ax, T)
        _events_lines(ax, T.get("events"))
        ax.axhline(0, color="0.6", lw=0.5)
        ax.set_ylabel(f"{kind} [{unit}]\n{sign}", fontsize=9)
        ax.grid(alpha=0.3)
    _outside_legend(fig, axes, events=True, extra=None if what == "angle" else _status_handles(T, result=result))
    axes[-1].set_xlabel("time [s]")
    title = {"angle": "Joint angles over time", "torque": "Joint torques (net internal moments, full system) "
             "over time", "power": "Joint powers over time (torque × angular velocity)"}[what]
    fig.suptitle(title)
    return fig


def fig_cycles(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """Per gait cycle (0–100 %, foot strike to foot strike): mean ± SD over strides per side."""
    fig = new_figure(wspace=0.3, hspace=0.12, top=0.91)
    sides = [s for s in ("l", "r") if f"cycles_{s}" in T]
    if not sides:
        return _no_data(fig, "Per gait cycle", "No complete stride (foot strike to foot strike of the same foot) "
                                               "in this trial: no per-cycle curves.")
    axes = fig.subplots(3, 3, sharex=True)
    for s in sides:
        C = T[f"cycles_{s}"]
        n = int(C["n_strides"].iloc[0])
        p = C.index.to_numpy()
        for r, kind in enumerate(JOINT_KINDS):
            j = f"{kind}_{s}"
            for c, (q, scale) in enumerate((("angle", 180 / np.pi), ("torque", 1.0), ("power", 1.0))):
                ax = axes[r, c]
                col = f"{j}_{q}_mean"
                if col not in C:
                    continue
                m = C[col].to_numpy() * scale
                sd = C[f"{j}_{q}_sd"].to_numpy() * scale
                lab = f"{side_label(result, s)}, n = {n} stride{'s' if n != 1 else ''}"
                if n < 2:
                    lab += " (no SD)"
                ax.plot(p, m, color=SIDE_COLORS[s], lw=1.3, label=lab)
                if n >= 2 and np.isfinite(sd).any():
                    ax.fill_between(p, m - sd, m + sd, color=SIDE_COLORS[s], alpha=0.2, lw=0)
    for r, kind in enumerate(JOINT_KINDS):
        for c, (q, unit, sign) in enumerate((("angle", "deg", ANGLE_SIGN[kind]), ("torque", "N·m", TORQUE_SIGN[kind]),
                                              ("power", "W", POWER_SIGN))):
            ax = axes[r, c]
            ax.axhline(0, color="0.6", lw=0.5)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{kind} {q} [{unit}]\n{sign}", fontsize=8)
            ax.tick_params(labelsize=8)
            if r == 0:
                set_title(ax, q, fontsize=10)
            if r == 2:
                ax.set_xlabel("gait cycle [%]")
            ax.set_xlim(0, 100)
    _outside_legend(fig, [axes[0, 0]])
    fig.suptitle("Per gait cycle: mean ± SD band over strides (0 % = foot strike)")
    return fig


def fig_ground_reactions(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """Per foot: Fx and Fy on the foot by the ground; measured (plate) solid, contact-solved dashed."""
    fig = new_figure(wspace=0.18, hspace=0.1, top=0.91, left=0.09)
    G = T["ground_reactions"]
    D = T["domains"]
    t = G.index.to_numpy()
    sides = [s for s in ("l", "r") if f"{s}_Fy_N" in G or f"{s}_contact_Fy_N" in G]
    if not sides:
        return _no_data(fig, "Ground reactions", "No ground reaction in this result.")
    axes = fig.subplots(len(sides), 2, sharex=True, squeeze=False)
    how = str(getattr(result, "metadata", {}).get("settings", {}).get("ground_reactions_off_plates", "estimate"))
    solved = ("solved from contact constraints (computed, not measured)" if how == "contact_constraints"
              else "estimated off the plates (computed, not measured)")
    for i, s in enumerate(sides):
        sup = D.get(f"support_{s}")
        on_plate = (sup.to_numpy() == "plate") if sup is not None else np.ones(t.size, bool)
        for c, comp in enumerate(("Fx", "Fy")):
            ax = axes[i, c]
            if f"{s}_{comp}_N" in G:
                y = G[f"{s}_{comp}_N"].to_numpy().astype(float)
                ax.plot(t, np.where(on_plate, y, np.nan), color=SIDE_COLORS[s], lw=1.5, label="measured by the force plate (solid, side colour)")
                ax.plot(t, np.where(on_plate, np.nan, y), color=SIDE_COLORS[s], lw=0.6, alpha=0.4,
                        label="plate reading outside the foot's assigned plate contact (not used)")
            if f"{s}_contact_{comp}_N" in G:
                ax.plot(t, G[f"{s}_contact_{comp}_N"].to_numpy(), color="k", lw=1.3, ls="--", label=solved)
            if sup is not None:  # plate and swing here; estimated and invalid frames by _shade_status
                lab = sup.to_numpy().astype(str)
                _shade_support(ax, t, np.where(np.isin(lab, ("estimated", "contact constraint")), "", lab))
            _shade_status(ax, T, (s,))
            ax.axhline(0, color="0.6", lw=0.5)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{side_label(result, s)}\n{comp} [N] ({'+ forward' if comp == 'Fx' else '+ up'})",
                          fontsize=8)
            if i == 0:
                set_title(ax, f"{comp} ({'horizontal' if comp == 'Fx' else 'vertical'})", fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    _outside_legend(fig, axes.ravel(), extra=_status_handles(T, sides, result))
    fig.suptitle("Ground reactions on each foot (world axes); background: plate (green), estimated off the "
                 "plates (side colour), invalid (hatched), swing (grey)", fontsize=11)
    return fig


def _outside_legend(fig: Figure, axes, events: bool = False, fontsize: int = 8,
                    extra: list[tuple[Any, str]] | None = None) -> None:
    """One figure legend below the panels with every distinct label of ``axes``; with ``events`` also the
    meaning of the vertical event lines; ``extra`` (handle, label) pairs at the end (the status shading)."""
    handles, labels = [], []
    if events:
        handles += [Line2D([], [], color="0.4", lw=0.8), Line2D([], [], color="0.4", lw=0.8, ls=":")]
        labels += ["foot strike (vertical line, side colour)", "foot off (dotted)"]
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    for h, lab in extra or ():
        handles.append(h)
        labels.append(lab)
    # columns that fit the page's width: ~130 characters of 8-pt text beside the handles, fewer at larger sizes
    longest = max((len(lab) for lab in labels), default=1) + 6
    ncols = max(1, min(len(labels), 4, int(130 * 8 / fontsize) // longest))
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0), fontsize=fontsize, ncols=ncols)


def _runs(labels: np.ndarray):
    start = 0
    for k in range(1, labels.size + 1):
        if k == labels.size or labels[k] != labels[start]:
            yield start, k - 1, labels[start]
            start = k


def _shade_support(ax, t: np.ndarray, labels: np.ndarray) -> None:
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    for a, b, lab in _runs(labels):
        ax.axvspan(t[a] - dt / 2, t[b] + dt / 2, color=SUPPORT_COLORS.get(str(lab), "white"), alpha=0.12, lw=0)


def fig_fig1(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """The paper's Fig. 1: the subsystem joints' torques, full system u_s vs subsystem ū, overlaid."""
    fig = new_figure()
    S = T["subsystem_torques"]
    joints = list(S.columns)
    axes = fig.subplots(len(joints), 1, sharex=True, squeeze=False)[:, 0]
    t = S.index.to_numpy()
    LC = T.get("subsystem_torques_load_cell")
    able = getattr(result, "metadata", {}).get("prosthesis") is None  # a virtual socket: there is no prosthesis
    whole = "whole body" if able else "human + prosthesis"
    ps = tuple(x for x in (prosthesis_side(result),) if x)  # the subsystem joints' torques depend on its foot
    for ax, j in zip(axes, joints):
        if "torques" in T and j in T["torques"]:
            ax.plot(t, T["torques"][j].to_numpy(), color="#1f77b4", lw=3.0, alpha=0.6,
                    label=f"full system $u_s$ ({whole})")
        ax.plot(t, S[j].to_numpy(), color="k", lw=1.1, ls="--", label=r"subsystem $\bar u$ (fed $F_f$)")
        if LC is not None and j in LC:
            ax.plot(t, LC[j].to_numpy(), color="#9467bd", lw=1.0, label=r"subsystem $\bar u$ (load-cell $F_f$)")
        _shade_status(ax, T, ps)
        _events_lines(ax, T.get("events"))
        ax.axhline(0, color="0.6", lw=0.5)
        ax.grid(alpha=0.3)
        ax.set_ylabel(f"{j} [N·m]\n{TORQUE_SIGN.get(_kind(j), '')}", fontsize=9)
    _outside_legend(fig, axes, events=True, fontsize=9, extra=_status_handles(T, ps, result))
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Fig. 1 (Gehlhar, Reher & Ames): subsystem joint torques, full system vs equivalent subsystem")
    return fig


def fig_equivalence(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """|u_s − ū| per subsystem joint on a log axis, with the 1e-9 N·m bound."""
    fig = new_figure(bottom=0.08, top=0.9)
    ax = fig.add_subplot()
    E = T["equivalence"]
    t = E.index.to_numpy()
    n_zero = 0
    for k, j in enumerate(E.columns):
        e = np.abs(E[j].to_numpy())
        n_zero += int(np.sum(e == 0))
        ax.semilogy(t, np.maximum(e, LOG_FLOOR_NM), lw=1.2, color=f"C{k}",
                    label=f"{j}: max {np.nanmax(e):.3g} N·m")
    ax.axhline(EQUIVALENCE_BOUND_NM, color="k", ls="--", lw=1.0, label=f"bound {EQUIVALENCE_BOUND_NM:g} N·m")
    ax.set_ylim(LOG_FLOOR_NM / 3, 1e-6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$|u_s - \bar u|$ [N·m] (log)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9, loc="upper right")
    set_title(ax, f"exact zeros ({n_zero} samples) drawn at {LOG_FLOOR_NM:g} N·m", fontsize=9)
    fig.suptitle("Equivalence error: full-system torques minus subsystem torques (subsystem fed the full "
                 "system's F_f)")
    return fig


def fig_socket_wrench(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """F_f, the wrench by the residual limb on the prosthesis at the socket origin, world and socket axes."""
    fig = new_figure(hspace=0.2, top=0.91, left=0.075, wspace=0.14)
    W = T["socket_wrench"]
    t = W.index.to_numpy()
    axes = fig.subplots(2, 2, sharex=True)
    ax = axes[0, 0]
    ax.plot(t, W["Fx_world_N"], label="Fx (+ forward)")
    ax.plot(t, W["Fy_world_N"], label="Fy (+ up)")
    set_title(ax, "force, world axes", fontsize=10)
    ax.set_ylabel("[N]")
    ax = axes[0, 1]
    ax.plot(t, W["Fx_socket_N"], label="Fx socket (+ anterior)")
    ax.plot(t, W["Fy_socket_N"], label="Fy socket (along the pylon)")
    set_title(ax, "force, socket axes", fontsize=10)
    ax = axes[1, 0]
    ax.plot(t, W["Mz_Nm"], color="C2", label="Mz (about +z)")
    set_title(ax, "moment, world", fontsize=10)
    ax.set_ylabel("[N·m]")
    ax = axes[1, 1]
    ax.plot(t, W["Mz_socket_Nm"], color="C2", label="Mz socket")
    set_title(ax, "moment, socket frame", fontsize=10)
    ps = tuple(x for x in (prosthesis_side(result),) if x)  # F_f depends on the prosthesis foot's load only
    for ax in axes.ravel():
        _shade_status(ax, T, ps)
        _events_lines(ax, T.get("events"))
        ax.axhline(0, color="0.6", lw=0.5)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    _outside_legend(fig, axes.ravel(), events=True, extra=_status_handles(T, ps, result))
    fig.suptitle("Socket wrench $F_f$ (by the residual limb on the prosthesis, at the socket origin)")
    return fig


def fig_residuals(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """Base residuals: the generalized force the floating base would need (ideally zero)."""
    fig = new_figure(top=0.89)
    R = T["residuals"]
    t = R.index.to_numpy()
    axes = fig.subplots(3, 1, sharex=True)
    for ax, (c, lab) in zip(axes, (("Fx_N", "Fx [N]"), ("Fy_N", "Fy [N]"), ("Mz_Nm", "Mz [N·m]"))):
        y = R[c].to_numpy()
        _shade_status(ax, T)
        ax.plot(t, y, color="C3", lw=1.2)
        ax.set_ylabel(lab)
        set_title(ax, f"max |{c.split('_')[0]}| = {np.nanmax(np.abs(y)):.3g}", fontsize=9, loc="right")
        _events_lines(ax, T.get("events"))
        ax.axhline(0, color="0.6", lw=0.5)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    _outside_legend(fig, axes, events=True, extra=_status_handles(T, result=result))
    fig.suptitle("Base residuals (floating-base generalized force not explained by the ground reactions)\n"
                 "shaded: a foot's load estimated off the plates, chosen to explain the residual (contact "
                 "constraints: zero by construction there); hatched: invalid frames", fontsize=11)
    return fig


def fig_support(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """Timeline: per foot, frames loaded from a plate, solved with contact constraints, or in swing; domains."""
    # A4 like every other page (a short figure made the PDF's last page 841 x 302 pt): the timeline on the upper
    # half, the frame counts per foot and source below it
    fig = new_figure(left=0.17, right=0.98, top=0.9, bottom=0.56)
    ax = fig.add_subplot()
    D = T["domains"]
    t = D.index.to_numpy()
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    rows = [c for c in ("support_l", "support_r") if c in D] + ["domain"]
    span = float(t[-1] - t[0] + dt)
    seen = {}
    for y, c in enumerate(rows):
        for a, b, lab in _runs(D[c].to_numpy().astype(str)):
            if c == "domain":
                color = {"double support": "#8c564b"}.get(lab, "#c5b0d5" if "stance" in lab else "#f7b6d2")
            else:
                color = SUPPORT_COLORS.get(lab, "white")
            ax.barh(y, t[b] - t[a] + dt, left=t[a] - dt / 2, color=color, edgecolor="white", height=0.7,
                    label=None if lab in seen else lab)
            seen[lab] = True
            if (t[b] - t[a] + dt) > len(lab) * span / 120:
                ax.text((t[a] + t[b]) / 2, y, lab, ha="center", va="center", fontsize=7)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([side_label(result, c[-1]) if c.startswith("support_") else "domain" for c in rows])
    ax.set_xlabel("time [s]")
    ax.invert_yaxis()
    ax.grid(alpha=0.3, axis="x")
    ax.set_xlim(t[0] - dt, t[-1] + dt)
    fig.legend(loc="upper center", bbox_to_anchor=(0.5, 0.47), ncols=len(seen), fontsize=8)
    fig.suptitle("Where each foot's load came from: force plate, estimated off the plates (or contact "
                 "constraint) or swing; and the hybrid-system domain")
    y = 0.38
    fig.text(0.17, y, "Frames per load source and per domain", fontsize=10, weight="bold", va="top")
    for c in rows:
        y -= 0.035
        counts = D[c].astype(str).value_counts()
        name = side_label(result, c[-1]) if c.startswith("support_") else "domain"
        fig.text(0.17, y, f"{name}: " + ", ".join(f"{lab} {n} ({100 * n / len(D):.0f} %)"
                                                    for lab, n in counts.items()), fontsize=9, va="top")
    return fig


def fig_prosthesis_only(result: Any, T: Mapping[str, pd.DataFrame]) -> Figure:
    """ProsthesisResult: subsystem torques ū over time."""
    fig = new_figure()
    S = T["subsystem_torques"]
    axes = fig.subplots(len(S.columns), 1, sharex=True, squeeze=False)[:, 0]
    for ax, j in zip(axes, S.columns):
        ax.plot(S.index, S[j], color="k", lw=1.2)
        _events_lines(ax, T.get("events"))
        ax.axhline(0, color="0.6", lw=0.5)
        ax.grid(alpha=0.3)
        ax.set_ylabel(f"{j} [N·m]\n{TORQUE_SIGN.get(_kind(j), '')}", fontsize=9)
    axes[-1].set_xlabel("time [s]")
    _outside_legend(fig, axes, events=True)
    fig.suptitle(f"Prosthesis-only analysis: subsystem torques ū (F_f from {getattr(result, 'source', '?')})")
    return fig


FigureFn = Callable[[Any, Mapping[str, pd.DataFrame]], Figure]

#: (anchor, section title, builder) for a full analysis, in report order.
ANALYSIS_FIGURES: tuple[tuple[str, str, FigureFn], ...] = (
    ("angles", "Joint angles over time", lambda r, T: fig_over_time(r, T, "angle")),
    ("torques", "Joint torques over time", lambda r, T: fig_over_time(r, T, "torque")),
    ("cycles", "Per gait cycle (mean ± SD over strides)", fig_cycles),
    ("grf", "Ground reactions", fig_ground_reactions),
    ("fig1", "Fig. 1: full system vs subsystem torques", fig_fig1),
    ("equivalence", "Equivalence error (log scale)", fig_equivalence),
    ("socket", "Socket wrench", fig_socket_wrench),
    ("residuals", "Base residuals", fig_residuals),
    ("powers", "Joint powers", lambda r, T: fig_over_time(r, T, "power")),
    ("support", "Plates and contact constraints per frame", fig_support),
)

PROSTHESIS_FIGURES: tuple[tuple[str, str, FigureFn], ...] = (
    ("subsystem", "Subsystem torques", fig_prosthesis_only),
    ("socket", "Socket wrench", fig_socket_wrench),
)


def figure_list(result: Any) -> tuple[tuple[str, str, FigureFn], ...]:
    """(key, title, figure function) of each figure of the result's report, full or prosthesis-only."""
    return ANALYSIS_FIGURES if hasattr(result, "full") else PROSTHESIS_FIGURES
