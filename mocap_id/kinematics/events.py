"""Gait events, strides, support domains, spatiotemporal parameters and per-stride normalization.

SPEC §3 item 5. Events come from three sources, merged with a configurable precedence (default
``file > plate > kinematics``), and every event keeps its source:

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

Time conventions: stance of a foot is ``[strike, off)``, swing ``[off, next strike)``. All times in s on the
trial's clock; sides ``"l"``/``"r"``; kinds ``"strike"``/``"off"``. Every function here is pure (numpy, scipy,
pandas); the math core reads no files.

References
----------
Zeni JA Jr, Richards JG, Higginson JS (2008). Two simple methods for determining gait events during treadmill
and overground walking using kinematic data. Gait & Posture 27(4):710-714. doi:10.1016/j.gaitpost.2007.07.007

Ghoussayni S, Stevens C, Durham S, Ewins D (2004). Assessment and validation of a simple automated method for
the detection of gait events and intervals. Gait & Posture 20(3):266-272.

Robinson RO, Herzog W, Nigg BM (1987). Use of force platform variables to quantify the effects of chiropractic
manipulation on gait symmetry. J Manipulative Physiol Ther 10(4):172-176 (PMID 2958572).
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from mocap_id._validate import positive_number
from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.plates import (
    DEFAULTS as PLATE_DEFAULTS,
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
    "PARAMETERS",
    "GaitEventWarning",
    "GaitEvent",
    "UnmappedEvent",
    "GaitEvents",
    "Stride",
    "Domains",
    "Spatiotemporal",
    "NormalizedStrides",
    "map_file_events",
    "events_from_load",
    "events_from_plates",
    "events_from_kinematics",
    "KINEMATIC_METHODS",
    "merge_events",
    "strides",
    "domains",
    "spatiotemporal",
    "symmetry_index",
    "normalize_strides",
]

STRIKE, OFF = "strike", "off"
SOURCES = ("file", "plate", "kinematics")
DEFAULT_PRECEDENCE = ("file", "plate", "kinematics")
_OTHER = {"l": "r", "r": "l"}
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


@dataclass(frozen=True)
class Stride:
    """Foot strike to the next foot strike of the same side, with the foot off inside it.

    Attributes
    ----------
    side : str
    strike, off, next_strike : float
        s.
    sources : tuple of str
        Sources of the three events.
    """

    side: str
    strike: float
    off: float
    next_strike: float
    sources: tuple[str, str, str] = ("", "", "")

    @property
    def duration(self) -> float:
        """Stride time, s."""
        return self.next_strike - self.strike

    @property
    def stance_time(self) -> float:
        """s."""
        return self.off - self.strike

    @property
    def swing_time(self) -> float:
        """s."""
        return self.next_strike - self.off


@dataclass(frozen=True)
class Domains:
    """Per-frame support state.

    Attributes
    ----------
    time : ndarray, shape (n,)
        s.
    prosthesis_side : str
        "l" or "r" (the side of the virtual socket for an able-bodied trial).
    label : ndarray of str, shape (n,)
        "double support" (both feet in stance), "prosthesis stance" (prosthesis single support),
        "prosthesis swing" (intact single support), "flight" (neither foot on the ground) or "unknown".
    intact_label : ndarray of str, shape (n,)
        The same seen from the intact side: "double support", "intact stance", "intact swing", "flight",
        "unknown".
    domain : ndarray of str, shape (n,)
        The paper's two hybrid domains: "prosthesis stance" (double support included), "prosthesis swing",
        "unknown".
    state : Mapping[str, ndarray of str]
        Side → "stance" / "swing" / "unknown" per frame.
    """

    time: np.ndarray
    prosthesis_side: str
    label: np.ndarray
    intact_label: np.ndarray
    domain: np.ndarray
    state: Mapping[str, np.ndarray]

    def to_frame(self) -> pd.DataFrame:
        """Columns ``time_s``, ``label``, ``intact_label``, ``domain``, ``state_l``, ``state_r``."""
        return pd.DataFrame({"time_s": self.time, "label": self.label, "intact_label": self.intact_label,
                             "domain": self.domain, "state_l": self.state["l"], "state_r": self.state["r"]})


#: Spatiotemporal parameters: column of :attr:`Spatiotemporal.per_stride` → unit.
PARAMETERS: Mapping[str, str] = {
    "speed_m_s": "m/s",
    "speed_pelvis_m_s": "m/s",
    "cadence_steps_min": "steps/min",
    "stride_time_s": "s",
    "step_time_s": "s",
    "stance_time_s": "s",
    "swing_time_s": "s",
    "stride_length_m": "m",
    "step_length_m": "m",
    "stance_pct": "%",
    "swing_pct": "%",
    "double_support_pct": "%",
}


@dataclass(frozen=True)
class Spatiotemporal:
    """Spatiotemporal parameters per stride, their mean ± SD per side, and intact-vs-prosthesis symmetry.

    Attributes
    ----------
    per_stride : DataFrame
        One row per stride: ``side``, ``strike_s``, ``off_s``, ``next_strike_s``, then the
        :data:`PARAMETERS` columns (NaN where a parameter cannot be computed for that stride).
    summary : DataFrame
        Index (``parameter``, ``side``); columns ``mean``, ``sd`` (sample SD, ddof = 1; NaN for fewer than two
        strides), ``n`` (strides with a finite value), ``unit``.
    symmetry : DataFrame
        Index ``parameter``; columns ``intact``, ``prosthesis`` (the side means), ``si_pct`` (Robinson et al.
        1987: 2 (X_intact − X_pros) / (X_intact + X_pros) × 100 %), ``ratio`` (X_pros / X_intact), ``unit``.
        Empty when no prosthesis side was given.
    settings : dict
        Definitions used, JSON-serialisable.
    """

    per_stride: pd.DataFrame
    summary: pd.DataFrame
    symmetry: pd.DataFrame
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class NormalizedStrides:
    """Signals resampled to 0–100 % of the gait cycle.

    Attributes
    ----------
    percent : ndarray, shape (101,)
        0, 1, ..., 100 % of the cycle.
    values : ndarray, shape (101, k, n_strides)
        Units of the signal.
    strides : tuple of Stride
        The strides used (third axis of ``values``).
    excluded : tuple of Stride
        Strides left out because they are not entirely within the signal's time span (partial strides at
        the trial ends).
    """

    percent: np.ndarray
    values: np.ndarray
    strides: tuple[Stride, ...]
    excluded: tuple[Stride, ...] = ()

    @property
    def n_excluded(self) -> int:
        return len(self.excluded)

    def mean(self) -> np.ndarray:
        """(101, k) mean over strides."""
        return self.values.mean(axis=2)

    def sd(self) -> np.ndarray:
        """(101, k) sample standard deviation over strides (ddof = 1); NaN with a single stride."""
        if self.values.shape[2] < 2:
            return np.full(self.values.shape[:2], np.nan)
        return self.values.std(axis=2, ddof=1)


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
    thr = loads.settings.get("threshold_N", PLATE_DEFAULTS["threshold_N"])
    out = []
    for side, contacts in loads.contacts.items():
        for c in contacts:
            plates = "+".join(c.plates)
            if not c.truncated_start:
                out.append(GaitEvent(c.start, side, STRIKE, "plate", f"{plates} rising {thr:g} N crossing"))
            if not c.truncated_end:
                out.append(GaitEvent(c.end, side, OFF, "plate", f"{plates} falling {thr:g} N crossing"))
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
    :func:`strides` warns).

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


# ------------------------------------------------------------------------------------------------------------
# strides and domains


def _problem(message: str, strict: bool) -> None:
    if strict:
        raise DataQualityError(message)
    warnings.warn(message, GaitEventWarning, stacklevel=3)


def strides(events: GaitEvents | Iterable[GaitEvent], side: str, *,
            strict: bool = False) -> tuple[Stride, ...]:
    """Strides of one side: each foot strike to the next foot strike of that side, with exactly one foot off
    of that side between them.

    Parameters
    ----------
    events : GaitEvents or iterable of GaitEvent
        Any order; sorted by time here.
    side : str
        "l" or "r".
    strict : bool
        False (default): a stride with no foot off or with several is left out with a
        :class:`GaitEventWarning`, and so is the absence of any complete stride. True: those raise
        :class:`~mocap_id.errors.DataQualityError`.

    Returns
    -------
    tuple of Stride
        In time order (possibly empty, with a warning).
    """
    side = _side(side)
    evs = [e for e in _events(events) if e.side == side]
    strikes = [e for e in evs if e.kind == STRIKE]
    offs = [e for e in evs if e.kind == OFF]
    out = []
    for a, b in zip(strikes, strikes[1:]):
        inside = [o for o in offs if a.time < o.time < b.time]
        if len(inside) != 1:
            what = "no foot off" if not inside else (f"{len(inside)} foot offs (at "
                                                     f"{', '.join(f'{o.time:.3f}' for o in inside)} s)")
            _problem(f"{_SIDE_NAME[side]} stride {a.time:.3f}-{b.time:.3f} s has {what} of that side "
                     f"between its foot strikes; it is left out (events out of order or missing)", strict)
            continue
        o = inside[0]
        out.append(Stride(side, a.time, o.time, b.time, (a.source, o.source, b.source)))
    if not out:
        _problem(f"no complete {_SIDE_NAME[side]} stride: needs two {_SIDE_NAME[side]} foot strikes with one "
                 f"foot off between them; got {len(strikes)} strike(s) and {len(offs)} foot off(s)", strict)
    return tuple(out)


def _side_state(evs: Sequence[GaitEvent], extrapolate: bool) -> tuple[list[tuple[float, float]],
                                                                       tuple[float, float]]:
    """Stance pieces ``[start, end)`` of one side and the span ``[lo, hi]`` where its state is known.

    Between the first and the last event the state is the one the last event at or before the time set
    (strike → stance, off → swing). With ``extrapolate``, the state before the first event is the opposite of
    that event's (a foot off ends a stance) and the state after the last event is that event's, each for the
    shortest duration of that phase observed on this side (never longer: after it the foot may have changed
    phase unseen); without an observed duration, or without ``extrapolate``, it is unknown there.
    """
    if not evs:
        return [], (math.inf, -math.inf)
    stance_d = [b.time - a.time for a, b in zip(evs, evs[1:]) if a.kind == STRIKE and b.kind == OFF]
    swing_d = [b.time - a.time for a, b in zip(evs, evs[1:]) if a.kind == OFF and b.kind == STRIKE]
    first, last = evs[0], evs[-1]
    lo, hi = first.time, last.time
    if extrapolate:
        before = stance_d if first.kind == OFF else swing_d
        after = stance_d if last.kind == STRIKE else swing_d
        lo = first.time - min(before) if before else lo
        hi = last.time + min(after) if after else hi
    pieces = [(lo, first.time)] if first.kind == OFF and lo < first.time else []
    ends = [e.time for e in evs[1:]] + [hi]
    pieces += [(e.time, end) for e, end in zip(evs, ends) if e.kind == STRIKE and end > e.time]
    return pieces, (lo, hi)


def _state_per_frame(t: np.ndarray, evs: Sequence[GaitEvent], extrapolate: bool) -> np.ndarray:
    """(n,) "stance" / "swing" / "unknown" of one side (rules of :func:`_side_state`)."""
    out = np.full(t.shape, "unknown", dtype=object)
    if not evs:
        return out.astype(str)
    _, (lo, hi) = _side_state(evs, extrapolate)
    times = np.array([e.time for e in evs])
    after = np.array(["stance" if e.kind == STRIKE else "swing" for e in evs], dtype=object)
    idx = np.searchsorted(times, t, side="right") - 1
    before = "stance" if evs[0].kind == OFF else "swing"
    state = np.where(idx >= 0, after[np.clip(idx, 0, None)], before)
    known = (t >= lo) & ((t <= times[-1]) | (t < hi))
    out[known] = state[known]
    return out.astype(str)


def domains(time: Any, events: GaitEvents | Iterable[GaitEvent], prosthesis_side: str, *,
            extrapolate: bool = True) -> Domains:
    """Per-frame support labels from gait events.

    Parameters
    ----------
    time : array_like, shape (n,)
        s, frame time stamps.
    events : GaitEvents or iterable of GaitEvent
    prosthesis_side : str
        "l" or "r".
    extrapolate : bool
        Before the first and after the last event of a side, keep the implied state for the shortest observed
        duration of that phase (default); False: unknown there.

    Returns
    -------
    Domains
        A frame at an event's time already has the new state (stance ``[strike, off)``).
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1:
        raise ValidationError(f"time: expected a 1-D array of s, got shape {t.shape}")
    p = _side(prosthesis_side, "prosthesis_side")
    evs = _events(events)
    state = {side: _state_per_frame(t, [e for e in evs if e.side == side], extrapolate) for side in SIDES}
    i = _OTHER[p]
    ps, is_ = state[p], state[i]
    unknown = (ps == "unknown") | (is_ == "unknown")
    both = (ps == "stance") & (is_ == "stance")
    flight = (ps == "swing") & (is_ == "swing")

    def labels(own: np.ndarray, name: str) -> np.ndarray:
        lab = np.where(own == "stance", f"{name} stance", f"{name} swing").astype(object)
        lab[both], lab[flight], lab[unknown] = "double support", "flight", "unknown"
        return lab.astype(str)

    domain = np.where(ps == "stance", "prosthesis stance",
                      np.where(ps == "swing", "prosthesis swing", "unknown")).astype(str)
    return Domains(t, p, labels(ps, "prosthesis"), labels(is_, "intact"), domain, state)


# ------------------------------------------------------------------------------------------------------------
# spatiotemporal parameters


def symmetry_index(intact: Any, prosthesis: Any) -> np.ndarray:
    """Robinson et al. (1987) symmetry index, %: ``2 (X_intact − X_pros) / (X_intact + X_pros) × 100``.

    0 for perfect symmetry; positive when the intact side's value is larger. NaN where the sum is 0.

    >>> round(float(symmetry_index(0.6, 0.5)), 6)
    18.181818
    """
    xi, xp = np.asarray(intact, dtype=float), np.asarray(prosthesis, dtype=float)
    s = xi + xp
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(s != 0, 200.0 * (xi - xp) / np.where(s != 0, s, 1.0), np.nan)


def _at(t: np.ndarray, x: np.ndarray, when: float) -> float:
    """Linear interpolation of (n,) ``x`` at one time; NaN outside ``t``'s span."""
    if not (t[0] <= when <= t[-1]):
        return float("nan")
    return float(np.interp(when, t, x))


def _overlap(a: float, b: float, intervals: Sequence[tuple[float, float]]) -> float:
    return float(sum(max(0.0, min(b, e) - max(a, s)) for s, e in intervals))


def spatiotemporal(
    events: GaitEvents | Iterable[GaitEvent],
    feet: Mapping[str, FootLandmarks],
    time: Any,
    *,
    pelvis_x: Any | None = None,
    prosthesis_side: str | None = None,
    strict: bool = False,
) -> Spatiotemporal:
    """Spatiotemporal parameters per stride, mean ± SD per side, and symmetry.

    Definitions (per stride of side s, strike ``t0``, foot off ``t1``, next strike ``t2``; c the other side):

    - stride time ``t2 − t0``; stance ``t1 − t0``, swing ``t2 − t1`` (s and % of the stride);
    - step time ``t2 − tc``, ``tc`` the c strike inside the stride (the step that ends the stride);
    - stride length ``heel_s.x(t2) − heel_s.x(t0)``; step length ``heel_s.x(t2) − heel_c.x(tc)`` (m: heel x at
      consecutive strikes, interpolated linearly at the event times);
    - speed ``stride length / stride time``; and, with ``pelvis_x``, the pelvis progression over the stride
      divided by the stride time;
    - cadence ``120 / stride time`` steps/min (two steps per stride);
    - double support: time in ``[t0, t1)`` during which c is in stance too (c's stance from its events, as in
      :func:`domains`), % of the stride; NaN where c's state is not known over the whole stance.

    Parameters
    ----------
    events : GaitEvents or iterable of GaitEvent
    feet : mapping side -> FootLandmarks
        Heel (n, 2) at least, sagittal frame, m.
    time : array_like, shape (n,)
        Marker time stamps, s.
    pelvis_x : array_like, shape (n,), optional
        Forward position of the pelvis or hip, m.
    prosthesis_side : {"l", "r"}, optional
        Needed for the symmetry table (empty otherwise).
    strict : bool
        Passed to :func:`strides`.

    Returns
    -------
    Spatiotemporal

    Raises
    ------
    DataQualityError
        No complete stride on either side.
    """
    t = _time(time, "spatiotemporal: time")
    n = t.size
    evs = _events(events)
    heel: dict[str, np.ndarray] = {}
    for side in SIDES:
        if side in feet:
            h = np.asarray(feet[side].heel, dtype=float)
            if h.shape != (n, 2):
                raise ValidationError(f"feet['{side}'].heel: expected shape ({n}, 2), got {h.shape}")
            heel[side] = h[:, 0]
        else:
            heel[side] = np.full(n, np.nan)
    px = None
    if pelvis_x is not None:
        px = np.asarray(pelvis_x, dtype=float)
        if px.shape != (n,):
            raise ValidationError(f"pelvis_x: expected shape ({n},), got {px.shape}")
    p = None if prosthesis_side is None else _side(prosthesis_side, "prosthesis_side")
    stance_of = {s: _side_state([e for e in evs if e.side == s], True) for s in SIDES}
    rows = []
    for side in SIDES:
        c = _OTHER[side]
        c_strikes = [e.time for e in evs if e.side == c and e.kind == STRIKE]
        iv_c, (lo_c, hi_c) = stance_of[c]
        for k, st in enumerate(strides(evs, side, strict=strict)):
            t0, t1, t2 = st.strike, st.off, st.next_strike
            inside = [x for x in c_strikes if t0 < x < t2]
            tc = inside[-1] if inside else float("nan")
            T = st.duration
            stride_len = _at(t, heel[side], t2) - _at(t, heel[side], t0)
            step_len = _at(t, heel[side], t2) - _at(t, heel[c], tc) if inside else float("nan")
            ds = _overlap(t0, t1, iv_c) if (lo_c <= t0 and t1 <= hi_c) else float("nan")
            rows.append({
                "side": side, "stride": k, "strike_s": t0, "off_s": t1, "next_strike_s": t2,
                "speed_m_s": stride_len / T,
                "speed_pelvis_m_s": (_at(t, px, t2) - _at(t, px, t0)) / T if px is not None else float("nan"),
                "cadence_steps_min": 120.0 / T,
                "stride_time_s": T,
                "step_time_s": t2 - tc,
                "stance_time_s": st.stance_time,
                "swing_time_s": st.swing_time,
                "stride_length_m": stride_len,
                "step_length_m": step_len,
                "stance_pct": 100.0 * st.stance_time / T,
                "swing_pct": 100.0 * st.swing_time / T,
                "double_support_pct": 100.0 * ds / T,
            })
    if not rows:
        raise DataQualityError("spatiotemporal parameters need at least one complete stride (strike, foot "
                               f"off, strike of one side); the {len(evs)} event(s) given make none")
    per = pd.DataFrame(rows, columns=["side", "stride", "strike_s", "off_s", "next_strike_s", *PARAMETERS])
    summ = []
    for name, unit in PARAMETERS.items():
        for side in SIDES:
            v = per.loc[per["side"] == side, name].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            summ.append({"parameter": name, "side": side, "mean": float(v.mean()) if v.size else float("nan"),
                         "sd": float(v.std(ddof=1)) if v.size > 1 else float("nan"), "n": int(v.size),
                         "unit": unit})
    summary = pd.DataFrame(summ).set_index(["parameter", "side"])
    sym_cols = ["intact", "prosthesis", "si_pct", "ratio", "unit"]
    if p is None:
        symmetry = pd.DataFrame(columns=sym_cols, index=pd.Index([], name="parameter"))
    else:
        i = _OTHER[p]
        xi = np.array([summary.loc[(nm, i), "mean"] for nm in PARAMETERS], dtype=float)
        xp = np.array([summary.loc[(nm, p), "mean"] for nm in PARAMETERS], dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(xi != 0, xp / np.where(xi != 0, xi, 1.0), np.nan)
        symmetry = pd.DataFrame({"intact": xi, "prosthesis": xp, "si_pct": symmetry_index(xi, xp),
                                 "ratio": ratio, "unit": list(PARAMETERS.values())},
                                index=pd.Index(list(PARAMETERS), name="parameter"))
    settings = {
        "stride": "foot strike to the next foot strike of the same side, one foot off between",
        "step": "the contralateral strike inside the stride to the stride's closing strike",
        "lengths": "heel x at the strikes, linear interpolation at the event times",
        "cadence": "120 / stride time (two steps per stride), steps/min",
        "double_support": "time both feet are in stance during the stride's stance, % of the stride",
        "symmetry_index": "Robinson et al. 1987: 2 (X_intact - X_pros) / (X_intact + X_pros) x 100 %, "
                          "on the side means",
        "prosthesis_side": p,
    }
    return Spatiotemporal(per, summary, symmetry, settings)


# ------------------------------------------------------------------------------------------------------------
# normalization


def normalize_strides(time: Any, signal: Any, strides_: Sequence[Stride]) -> NormalizedStrides:
    """Resample a signal to 0–100 % of each stride (101 points, linear interpolation).

    Parameters
    ----------
    time : array_like, shape (n,)
        s.
    signal : array_like, shape (n,) or (n, k)
        Time-first; NaN samples propagate to the points interpolated from them.
    strides_ : sequence of Stride

    Returns
    -------
    NormalizedStrides
        ``values`` (101, k, n_strides). Strides not entirely inside ``[time[0], time[-1]]`` are excluded
        and listed in ``excluded``.

    Raises
    ------
    DataQualityError
        No stride lies within the signal's time span.
    """
    t = _time(time, "normalize_strides: time")
    x = np.asarray(signal, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] != t.size:
        raise ValidationError(f"signal: expected shape ({t.size},) or ({t.size}, k), got {np.shape(signal)}")
    for s in strides_:
        if not isinstance(s, Stride):
            raise ValidationError(f"strides_: expected Stride items (from strides()), got {type(s).__name__}")
    used = tuple(s for s in strides_ if t[0] <= s.strike and s.next_strike <= t[-1])
    excluded = tuple(s for s in strides_ if s not in used)
    if not used:
        raise DataQualityError(f"no stride lies within the signal's time span {t[0]:.3f}-{t[-1]:.3f} s "
                               f"({len(excluded)} stride(s) given, all partial or outside)")
    pct = np.linspace(0.0, 100.0, 101)
    out = np.empty((101, x.shape[1], len(used)))
    for j, s in enumerate(used):
        tg = s.strike + (s.next_strike - s.strike) * pct / 100.0
        tg[-1] = s.next_strike
        for col in range(x.shape[1]):
            out[:, col, j] = np.interp(tg, t, x[:, col])
    return NormalizedStrides(pct, out, used, excluded)
