"""Gait events: foot strikes and foot offs from three sources, merged with a precedence.

docs/THEORY.md §Pipeline item 5. Events come from three sources, merged with a configurable precedence
(default ``file > plate > kinematics``), and every event keeps its source:

``"file"`` (:func:`map_file_events`)
    Events stored in the trial: labels such as ``"Foot Strike"`` / ``"Foot Off"`` with contexts ``"Left"`` /
    ``"Right"`` (Vicon/C3D style), or side-prefixed labels such as ``"LHS"``, ``"RTO"``, ``"LFS"``, ``"RFO"``
    (Qualisys style). Events that cannot be mapped (other labels, no side, conflicting side) are kept aside
    with the reason.
``"plate"`` (:func:`events_from_plates`, :func:`events_from_load`)
    Threshold crossings of the per-foot vertical load (20 N): foot strike at the rising crossing, foot off at
    the falling one, linearly interpolated between the two bracketing analog samples (sub-frame time).
    Crossings at the ends of the record (loaded at the first or last sample) are not events.
``"kinematics"`` (:func:`events_from_kinematics`)
    By default the coordinate method of Zeni, Richards & Higginson (2008): foot strike at the maxima of the
    heel's forward position relative to the pelvis, foot off at the minima of the toe's; sub-frame times from
    the vertex of the parabola through the extremum and its two neighbours. Zeni et al. found 98 % of
    overground events within two frames (60 Hz) of the force-plate events. Alternative: the sagittal-speed
    thresholds of Ghoussayni et al. (2004), ``method="velocity"``.

Time conventions: all times in s on the trial's clock; sides ``"l"``/``"r"``; kinds ``"strike"``/``"off"``.
Strides, support domains, spatiotemporal parameters and per-stride normalization, built from these events, are
in :mod:`mocap_id.kinematics.gait_cycles`. Every function here is pure (numpy, scipy, pandas); the math core reads
no files.

References
----------
Zeni JA Jr, Richards JG, Higginson JS (2008). Two simple methods for determining gait events during treadmill
and overground walking using kinematic data. Gait & Posture 27(4):710-714. doi:10.1016/j.gaitpost.2007.07.007

Ghoussayni S, Stevens C, Durham S, Ewins D (2004). Assessment and validation of a simple automated method for
the detection of gait events and intervals. Gait & Posture 20(3):266-272.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from mocap_id._validate import positive_number
from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.plates import DEFAULTS as PLATE_DEFAULTS
from mocap_id.kinematics.plates import (
    SIDES,
    FootLandmarks,
    FootLoads,
    loaded_intervals,
)

__all__ = [
    "STRIKE",
    "OFF",
    "SOURCES",
    "DEFAULT_PRECEDENCE",
    "GaitEventWarning",
    "GaitEvent",
    "UnmappedEvent",
    "GaitEvents",
    "map_file_events",
    "events_from_load",
    "events_from_plates",
    "events_from_kinematics",
    "KINEMATIC_METHODS",
    "merge_events",
]

STRIKE, OFF = "strike", "off"
SOURCES = ("file", "plate", "kinematics")
DEFAULT_PRECEDENCE = ("file", "plate", "kinematics")
_SIDE_NAME = {"l": "left", "r": "right"}


class GaitEventWarning(UserWarning):
    """Gait events that are inconsistent or insufficient (a stride without a foot off, no complete stride,
    two strikes in a row); the affected strides are left out."""


@dataclass(frozen=True)
class GaitEvent:
    """One foot strike or foot off.

    Attributes
    ----------
    time : float
        s.
    side : str
        "l" or "r".
    kind : str
        "strike" or "off".
    source : str
        "file", "plate" or "kinematics".
    label : str
        The file's label, or how the event was detected.
    """

    time: float
    side: str
    kind: str
    source: str
    label: str = ""


@dataclass(frozen=True)
class UnmappedEvent:
    """A file event that is not a foot strike or foot off of a known side, kept aside.

    Attributes
    ----------
    label, context : str
        As in the file.
    time : float
        s.
    reason : str
    """

    label: str
    context: str
    time: float
    reason: str


@dataclass(frozen=True)
class GaitEvents:
    """A set of gait events in time order, with their sources.

    Attributes
    ----------
    events : tuple of GaitEvent
        Sorted by time.
    unknown : tuple of UnmappedEvent
        File events that were not mapped.
    dropped : tuple of GaitEvent
        Events left out by :func:`merge_events` (a higher-precedence source had the same event, or keeping
        it would break the strike/off alternation).
    precedence : tuple of str
        Source order used when merging.
    """

    events: tuple[GaitEvent, ...]
    unknown: tuple[UnmappedEvent, ...] = ()
    dropped: tuple[GaitEvent, ...] = ()
    precedence: tuple[str, ...] = DEFAULT_PRECEDENCE

    def of(self, side: str, kind: str | None = None) -> tuple[GaitEvent, ...]:
        """Events of one side (and kind), in time order."""
        return tuple(e for e in self.events if e.side == side and (kind is None or e.kind == kind))

    def to_frame(self) -> pd.DataFrame:
        """One row per event: ``time_s``, ``side``, ``kind``, ``source``, ``label``."""
        return pd.DataFrame([(e.time, e.side, e.kind, e.source, e.label) for e in self.events],
                            columns=["time_s", "side", "kind", "source", "label"])



# ------------------------------------------------------------------------------------------------------------
# checks


def _side(side: Any, what: str = "side") -> str:
    if side not in SIDES:
        raise ValidationError(f"{what} must be one of {SIDES}, got {side!r}")
    return side


_positive = positive_number  # the shared check (mocap_id._validate)


def _time(t: Any, what: str = "time") -> np.ndarray:
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 2:
        raise ValidationError(f"{what}: expected a 1-D array of at least 2 time stamps in s, got shape "
                              f"{np.shape(t)}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise DataQualityError(f"{what}: time stamps must be finite and strictly increasing")
    return tt


def _events(events: GaitEvents | Iterable[GaitEvent]) -> tuple[GaitEvent, ...]:
    evs = events.events if isinstance(events, GaitEvents) else tuple(events)
    for e in evs:
        if not isinstance(e, GaitEvent):
            raise ValidationError(f"expected GaitEvent items (map file events with map_file_events), got "
                                  f"{type(e).__name__}: {e!r}")
        if e.side not in SIDES or e.kind not in (STRIKE, OFF) or not math.isfinite(e.time):
            raise ValidationError(f"bad gait event {e!r}: side must be in {SIDES}, kind 'strike' or 'off', "
                                  f"time finite")
    return tuple(sorted(evs, key=lambda e: (e.time, e.side, e.kind)))


# ------------------------------------------------------------------------------------------------------------
# file events

_KINDS = {
    "foot strike": STRIKE, "heel strike": STRIKE, "foot contact": STRIKE, "initial contact": STRIKE,
    "heel contact": STRIKE, "strike": STRIKE, "hs": STRIKE, "fs": STRIKE, "ic": STRIKE, "fc": STRIKE,
    "foot off": OFF, "toe off": OFF, "off": OFF, "to": OFF, "fo": OFF,
}
_SIDE_WORDS = {"left": "l", "l": "l", "right": "r", "r": "r"}
_PREFIX = re.compile(r"^(left|right|l|r)\s*(.+)$")
_SUFFIX = re.compile(r"^(.+?)\s*(left|right|l|r)$")


def _norm(text: str) -> str:
    return " ".join(re.sub(r"[_\-.:]+", " ", str(text).strip().lower()).split())


def _parse_label(label: str, context: str) -> tuple[str | None, str | None, str]:
    """(side, kind, reason-if-unmapped) of a file event."""
    lab, ctx = _norm(label), _norm(context)
    ctx_side = _SIDE_WORDS.get(ctx)
    kind, lab_side = _KINDS.get(lab), None
    if kind is None:
        for pattern, side_group, kind_group in ((_PREFIX, 1, 2), (_SUFFIX, 2, 1)):
            m = pattern.match(lab)
            if m and m.group(kind_group).strip() in _KINDS:
                kind, lab_side = _KINDS[m.group(kind_group).strip()], _SIDE_WORDS[m.group(side_group)]
                break
    if kind is None:
        return None, None, f"label {label!r} is not a foot strike or foot off"
    if lab_side and ctx_side and lab_side != ctx_side:
        return None, None, f"label {label!r} says {_SIDE_NAME[lab_side]} but context {context!r} says " \
                           f"{_SIDE_NAME[ctx_side]}"
    side = lab_side or ctx_side
    if side is None:
        return None, None, f"no side in label {label!r} or context {context!r}"
    return side, kind, ""


def map_file_events(events: Iterable[Any]) -> GaitEvents:
    """Map a trial's stored events (objects with ``label``, ``context`` and ``time``, e.g.
    ``mocap_id.io.trial.Event``) to foot strikes and foot offs.

    Recognized kinds (case, blanks, ``_`` and ``-`` ignored): foot strike = "Foot Strike", "Heel Strike",
    "Foot Contact", "Initial Contact", "HS", "FS", "IC"; foot off = "Foot Off", "Toe Off", "TO", "FO". The
    side comes from the context ("Left"/"Right"/"L"/"R") or a prefix/suffix of the label ("LHS", "RTO",
    "Left Foot Strike", "HS_R").

    Returns
    -------
    GaitEvents
        ``events`` with source "file" and the original label; ``unknown`` the rest, with the reason.

    Examples
    --------
    >>> from types import SimpleNamespace as E
    >>> ev = map_file_events([E(label="LHS", context="", time=3.59), E(label="Foot Off", context="Right",
    ...                        time=3.685), E(label="Event", context="General", time=4.0)])
    >>> [(e.side, e.kind, e.time) for e in ev.events], ev.unknown[0].reason
    ([('l', 'strike', 3.59), ('r', 'off', 3.685)], "label 'Event' is not a foot strike or foot off")
    """
    mapped, unknown = [], []
    for e in events:
        for attr in ("label", "time"):
            if not hasattr(e, attr):
                raise MissingFieldError(f"file event {e!r}: needs 'label', 'context' and 'time'; '{attr}' is "
                                        f"missing")
        label, context = str(e.label), str(getattr(e, "context", "") or "")
        try:
            t = float(e.time)
        except (TypeError, ValueError):
            t = float("nan")
        if not math.isfinite(t):
            unknown.append(UnmappedEvent(label, context, t, f"time {e.time!r} is not a finite number of s"))
            continue
        side, kind, reason = _parse_label(label, context)
        if side is None:
            unknown.append(UnmappedEvent(label, context, t, reason))
        else:
            mapped.append(GaitEvent(t, side, kind, "file", label if not context else f"{label} ({context})"))
    return GaitEvents(_events(mapped), tuple(unknown))


# ------------------------------------------------------------------------------------------------------------
# plate events


def events_from_load(
    time: Any,
    fy: Any,
    side: str,
    *,
    threshold_N: float = PLATE_DEFAULTS["threshold_N"],
    min_duration_s: float = PLATE_DEFAULTS["min_duration_s"],
    min_gap_s: float = PLATE_DEFAULTS["min_gap_s"],
) -> GaitEvents:
    """Foot strikes and foot offs from one foot's vertical load: threshold crossings (module docstring).

    Parameters
    ----------
    time : array_like, shape (n,)
        s.
    fy : array_like, shape (n,)
        Vertical ground reaction on the foot, N (e.g. the analog-rate sum of its plates).
    side : str
        "l" or "r".
    threshold_N, min_duration_s, min_gap_s : float
        As :func:`mocap_id.kinematics.plates.loaded_intervals`.

    Returns
    -------
    GaitEvents
        Source "plate"; no event where the load is already above the threshold at the first sample or still
        above it at the last.
    """
    side = _side(side)
    out = []
    for iv in loaded_intervals(time, fy, threshold_N=threshold_N, min_duration_s=min_duration_s,
                               min_gap_s=min_gap_s):
        if not iv.truncated_start:
            out.append(GaitEvent(iv.start, side, STRIKE, "plate", f"rising {threshold_N:g} N crossing"))
        if not iv.truncated_end:
            out.append(GaitEvent(iv.end, side, OFF, "plate", f"falling {threshold_N:g} N crossing"))
    return GaitEvents(_events(out))


def events_from_plates(loads: FootLoads) -> GaitEvents:
    """Foot strikes and offs from the plate contacts of :func:`~mocap_id.kinematics.plates.assign_plates`.

    Each foot contact (the union of the plate intervals assigned to the foot) gives a strike at its rising
    threshold crossing and an off at its falling one, at the analog rate and interpolated between samples.
    Contacts truncated by the record give no event at the truncated end; shared and unassigned intervals give
    none (which foot it was is unknown).
    """
    if not isinstance(loads, FootLoads):
        raise ValidationError(f"expected the FootLoads of assign_plates, got {type(loads).__name__}")
    per_plate = loads.settings.get("plate_thresholds_N") or {}
    default = loads.settings.get("threshold_N", PLATE_DEFAULTS["threshold_N"])
    out = []
    for side, contacts in loads.contacts.items():
        for c in contacts:
            plates = "+".join(c.plates)
            # the plates' own thresholds (fitted to their noise, or the setting), the largest when several
            thr = max((per_plate[p] for p in c.plates if p in per_plate), default=default)
            if not c.truncated_start:
                out.append(GaitEvent(c.start, side, STRIKE, "plate", f"{plates} rising {thr:.3g} N crossing"))
            if not c.truncated_end:
                out.append(GaitEvent(c.end, side, OFF, "plate", f"{plates} falling {thr:.3g} N crossing"))
    return GaitEvents(_events(out))


# ------------------------------------------------------------------------------------------------------------
# kinematic events (Zeni et al. 2008)


def _vertex(t: np.ndarray, x: np.ndarray, i: int) -> float:
    """Time of the extremum of the parabola through samples i-1, i, i+1 (non-uniform steps allowed)."""
    t0, t1, t2 = t[i - 1], t[i], t[i + 1]
    x0, x1, x2 = x[i - 1], x[i], x[i + 1]
    d1 = (x1 - x0) / (t1 - t0)
    d2 = (x2 - x1) / (t2 - t1)
    curv = (d2 - d1) / (t2 - t0)  # half the second derivative
    if curv == 0:
        return float(t1)
    tv = 0.5 * (t0 + t1) - d1 / (2 * curv)
    return float(min(max(tv, t0), t2))


def _extrema(t: np.ndarray, x: np.ndarray, prominence: float, distance: int) -> list[float]:
    """Sub-frame times of the maxima of ``x`` (NaN gaps split the search; no extremum at a run's ends)."""
    out: list[float] = []
    finite = np.isfinite(x)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], finite.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a < 3:
            continue
        peaks, _ = find_peaks(x[a:b], prominence=prominence, distance=distance)
        out.extend(_vertex(t[a:b], x[a:b], int(i)) for i in peaks)
    return out


KINEMATIC_METHODS = ("zeni", "velocity")


def _sagittal_speed(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(n,) speed of a sagittal landmark (n, 2), m/s, central differences on the time stamps."""
    return np.hypot(*np.gradient(x, t, axis=0).T)


def events_from_kinematics(
    time: Any,
    feet: Mapping[str, FootLandmarks],
    pelvis_x: Any | None = None,
    *,
    method: str = "zeni",
    min_prominence_m: float = 0.05,
    min_separation_s: float = 0.4,
    speed_threshold_m_s: float = 0.5,
) -> GaitEvents:
    """Foot strikes and foot offs from foot (and pelvis) kinematics.

    ``method="zeni"`` (default; Zeni et al. 2008, coordinate method)
        Foot strike at the maxima of ``heel_x − pelvis_x``, foot off at the minima of ``toe_x − pelvis_x``
        (x forward, the direction of progression); times refined between frames by the parabola through the
        extremum and its neighbours. Needs ``pelvis_x``.
    ``method="velocity"`` (Ghoussayni et al. 2004, sagittal-speed thresholds)
        Foot strike when the heel's sagittal speed falls below ``speed_threshold_m_s`` (0.5 m/s, theirs), foot
        off when the toe's rises above it; linear interpolation between frames. Slow periods shorter than
        0.05 s and fast blips shorter than 0.02 s are ignored (as plate intervals).

    Parameters
    ----------
    time : array_like, shape (n,)
        Marker time stamps, s.
    feet : mapping side -> FootLandmarks
        Heel and toe (n, 2), m, sagittal frame.
    pelvis_x : array_like, shape (n,), optional
        Forward position of a pelvis reference (sacrum marker, pelvis centre or hip joint centre), m.
    method : {"zeni", "velocity"}
    min_prominence_m : float
        m ("zeni"). Extrema less prominent than this are ignored (in walking the heel and toe swing ±0.2–0.4 m
        about the pelvis; marker noise is millimetres).
    min_separation_s : float
        s ("zeni"). Shortest time between two events of the same side and kind (less than a stride).
    speed_threshold_m_s : float
        m/s ("velocity").

    Returns
    -------
    GaitEvents
        Source "kinematics". No event at the ends of the record or of a marker gap.

    References
    ----------
    Ghoussayni S, Stevens C, Durham S, Ewins D (2004). Assessment and validation of a simple automated method
    for the detection of gait events and intervals. Gait & Posture 20(3):266-272.
    """
    t = _time(time, "events_from_kinematics: time")
    n = t.size
    if method not in KINEMATIC_METHODS:
        raise ValidationError(f"method must be one of {KINEMATIC_METHODS}, got {method!r}")
    px = None
    if pelvis_x is not None:
        px = np.asarray(pelvis_x, dtype=float)
        if px.shape != (n,):
            raise ValidationError(f"pelvis_x: expected shape ({n},), got {px.shape}")
    if method == "zeni" and px is None:
        raise MissingFieldError("method='zeni' needs pelvis_x (forward position of the pelvis, m); give it, "
                                "or use method='velocity'")
    prom = _positive(min_prominence_m, "min_prominence_m", "m")
    sep = _positive(min_separation_s, "min_separation_s", "s")
    thr = _positive(speed_threshold_m_s, "speed_threshold_m_s", "m/s")
    distance = max(1, int(round(sep / float(np.median(np.diff(t))))))
    out = []
    for side, lm in feet.items():
        _side(side, "feet side")
        heel, toe = np.asarray(lm.heel, dtype=float), np.asarray(lm.toe, dtype=float)
        if heel.shape != (n, 2) or toe.shape != (n, 2):
            raise ValidationError(f"feet['{side}']: heel and toe must have shape ({n}, 2), got {heel.shape} "
                                  f"and {toe.shape}")
        if method == "zeni":
            for tt in _extrema(t, heel[:, 0] - px, prom, distance):
                out.append(GaitEvent(tt, side, STRIKE, "kinematics", "max heel x - pelvis x (Zeni 2008)"))
            for tt in _extrema(t, -(toe[:, 0] - px), prom, distance):
                out.append(GaitEvent(tt, side, OFF, "kinematics", "min toe x - pelvis x (Zeni 2008)"))
            continue
        slow = {"heel": thr - _sagittal_speed(t, heel), "toe": thr - _sagittal_speed(t, toe)}
        for iv in loaded_intervals(t, slow["heel"], threshold_N=0.0, min_duration_s=0.05, min_gap_s=0.02):
            if not iv.truncated_start:
                out.append(GaitEvent(iv.start, side, STRIKE, "kinematics",
                                     f"heel speed below {thr:g} m/s (Ghoussayni 2004)"))
        for iv in loaded_intervals(t, slow["toe"], threshold_N=0.0, min_duration_s=0.05, min_gap_s=0.02):
            if not iv.truncated_end:
                out.append(GaitEvent(iv.end, side, OFF, "kinematics",
                                     f"toe speed above {thr:g} m/s (Ghoussayni 2004)"))
    return GaitEvents(_events(out))


# ------------------------------------------------------------------------------------------------------------
# merging


def merge_events(
    *sets: GaitEvents | Iterable[GaitEvent],
    precedence: Sequence[str] = DEFAULT_PRECEDENCE,
    match_window_s: float = 0.25,
) -> GaitEvents:
    """Merge events from several sources with a precedence.

    Sources are taken in ``precedence`` order. An event is kept unless an already kept event of the same side
    and kind lies within ``match_window_s`` (the same physical event seen by a better source). Events of a
    source not in ``precedence`` are dropped (``precedence=("file",)`` uses the file only). Then, per side,
    where two consecutive events have the same kind (two strikes without a foot off between), the one from
    the lower-precedence source is dropped; if both come from the same source both are kept (and
    :func:`~mocap_id.kinematics.gait_cycles.strides` warns).

    Parameters
    ----------
    *sets : GaitEvents or iterables of GaitEvent
    precedence : sequence of str
        A permutation of a subset of :data:`SOURCES`; default ``("file", "plate", "kinematics")``.
    match_window_s : float
        s. Default 0.25 s: far more than the disagreement of two sources on one event (tens of ms), less than
        half a stride (the next event of the same side and kind).

    Returns
    -------
    GaitEvents
        Kept events (each with its source), the dropped ones, the file events that were not mapped.
    """
    prec = tuple(precedence)
    if not prec or len(set(prec)) != len(prec) or any(p not in SOURCES for p in prec):
        raise ValidationError(f"precedence must list distinct sources from {SOURCES}, got {precedence!r}")
    window = _positive(match_window_s, "match_window_s", "s")
    unknown: list[UnmappedEvent] = []
    pool: list[GaitEvent] = []
    for s in sets:
        if isinstance(s, GaitEvents):
            unknown.extend(s.unknown)
        pool.extend(_events(s))
    rank = {src: i for i, src in enumerate(prec)}
    kept: list[GaitEvent] = []
    dropped = [e for e in pool if e.source not in rank]
    for src in prec:
        for e in (e for e in pool if e.source == src):
            if any(k.side == e.side and k.kind == e.kind and abs(k.time - e.time) <= window for k in kept):
                dropped.append(e)
            else:
                kept.append(e)
    changed = True
    while changed:
        changed = False
        for side in SIDES:
            seq = sorted((e for e in kept if e.side == side), key=lambda e: e.time)
            for a, b in zip(seq, seq[1:]):
                if a.kind == b.kind and rank[a.source] != rank[b.source]:
                    worse = a if rank[a.source] > rank[b.source] else b
                    kept.remove(worse)
                    dropped.append(worse)
                    changed = True
                    break
    return GaitEvents(_events(kept), tuple(unknown), _events(dropped), prec)
