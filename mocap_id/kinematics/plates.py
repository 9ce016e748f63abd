"""Force plates → feet: loaded intervals, assignment to a foot, resampling to the marker time base.

docs/THEORY.md §Pipeline item 5 ("assign force plates to feet: COP near the foot, threshold ~20 N").
Everything here is already in the **sagittal world frame** (docs/NOTATION.md §Conventions: x forward, y up; a
plate's force is the force *on the body by the ground*, its COP lies on the plate surface, its free moment is
about +z), each plate at its own analog rate and time stamps, the foot landmarks at the marker rate. This
module is part of the math core: numpy only, no I/O.

Three steps, one entry point :func:`assign_plates`:

1. **Loaded intervals** (:func:`loaded_intervals`) of each plate: runs where the vertical force exceeds
   ``threshold_N`` — a number, or ``"fitted"`` (the analysis default): per plate, a multiple of its own unloaded
   noise (:func:`noise_threshold`), so that a quiet 10 kHz plate keeps the first and last milliseconds of a
   contact that a fixed 20 N would cut. Noise is handled by hysteresis *in time*: dips below the threshold shorter than
   ``min_gap_s`` are bridged and runs shorter than ``min_duration_s`` are dropped — except runs cut by the
   record's first or last sample (partial contacts: a plate loaded for the last 0.03 s of a trial is a contact
   the recording ended in, and is kept when at least two samples exceed the threshold). Interval ends are the
   threshold crossings, linearly interpolated between the two analog samples that bracket them (sub-sample
   time); an interval already loaded at the first (or still loaded at the last) sample is marked truncated.
2. **Assignment** of each interval to the foot whose sole — the heel–toe segment of its landmarks,
   interpolated to the analog time stamps — is nearest the COP: the median over the interval of the
   COP-to-segment distance, accepted within ``tolerance_m`` (0.15 m: half a foot length beyond the heel or toe
   marker, more than the COP ever leaves the sole, less than a step). An interval is **shared** (both feet on
   the plate at once; not assigned, the frames flagged so the pipeline uses contact constraints there) when,
   for at least ``shared_min_s``,

   * both soles are within ``tolerance_m`` of the COP while both feet are stationary (slowest of heel and toe
     slower than ``still_speed_m_s``), e.g. standing on one plate; or
   * the COP lies *between* the feet (x behind the front sole and ahead of the rear one, farther than
     ``tolerance_m`` from both) while both are stationary; or
   * the COP is near one foot only for a while and near the other foot only for a while, within one loaded
     interval (a single continuous load cannot move from one foot to the other unless both are on the plate).

   Stationary is required because a swing foot passes over the stance foot in the sagittal projection.
   Otherwise, an interval farther than ``tolerance_m`` from every sole is **unassigned** (its load is dropped,
   the frames are flagged).
3. **Resampling** to the marker time base by **block averaging**: each analog sample belongs to the marker
   frame whose centred bin ``[t_k - Δ⁻/2, t_k + Δ⁺/2)`` contains it (Δ the neighbouring marker steps, so the
   average is centred on the marker time stamp: no half-frame lag); force and moment about the world origin
   are averaged over the bin (samples outside the foot's assigned intervals count as zero), so the linear and
   angular impulses over fully covered bins are exactly those of the analog data. The point is the
   vertical-force-weighted mean COP of the loaded samples in the bin; the free moment is what makes the
   averaged wrench's moment about the origin equal the average. Several plates under one foot are summed the
   same way. Bins without any loaded sample of the foot have a NaN point (no load) and zero force and moment.
   Bins at the ends of the trial hold only the analog samples there are (C3D analogs start at the first
   frame's time, so the first bin holds about half a frame). To filter the loads consistently with
   kinematics (docs/THEORY.md §Pipeline item 4), apply ``smooth_like`` to the marker-rate force and moment
   about a fixed point.

Foot contacts for gait events (:attr:`FootLoads.contacts`) are, per foot, the union of its assigned intervals
(a foot rolling from one plate to the next keeps one contact); their ends are the sub-sample threshold
crossings above.

The projection is sagittal: two plates side by side across the walkway (an instrumented treadmill) cannot be
told apart here; that needs the medio-lateral coordinate and is out of scope, as is a prosthesis load cell or
an insole.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from mocap_id.dynamics.inverse import PlanarWrench
from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.kinematics.defaults import FITTED, PLATE_DEFAULTS, PLATE_NOISE_DEFAULTS

__all__ = [
    "SIDES",
    "DEFAULTS",
    "PlateSignal",
    "FootLandmarks",
    "LoadedInterval",
    "PlateAssignment",
    "Contact",
    "FootLoads",
    "PlateAssignmentWarning",
    "loaded_intervals",
    "noise_threshold",
    "sole_distance",
    "assign_plates",
    "block_edges",
]

#: Foot sides, as in the rest of the package ("l", "r").
SIDES = ("l", "r")

#: Defaults of :func:`assign_plates` (recorded in :attr:`FootLoads.settings`; :mod:`mocap_id.kinematics.defaults`).
DEFAULTS: Mapping[str, float] = PLATE_DEFAULTS


class PlateAssignmentWarning(UserWarning):
    """A loaded plate interval could not be given to one foot (shared by both feet, or no foot near it)."""


@dataclass(frozen=True)
class PlateSignal:
    """One force plate's load on the body, sagittal world frame, at the analog rate.

    Any object with these attributes is accepted by :func:`assign_plates` (``free_moment`` is accepted as a
    synonym of ``moment``).

    Attributes
    ----------
    name : str
    time : ndarray, shape (n_a,)
        s, strictly increasing, on the same clock as the marker time stamps.
    force : ndarray, shape (n_a, 2)
        (Fx, Fy) on the body by the ground, N; y up.
    cop : ndarray, shape (n_a, 2)
        Centre of pressure (x, y), m; NaN where the plate is unloaded.
    moment : ndarray, shape (n_a,)
        Free moment about +z at the COP, N·m.
    """

    name: str
    time: np.ndarray
    force: np.ndarray
    cop: np.ndarray
    moment: np.ndarray


@dataclass(frozen=True)
class FootLandmarks:
    """Sagittal landmarks of one foot at the marker rate, m, NaN where missing.

    Attributes
    ----------
    heel, toe : ndarray, shape (n, 2)
        Heel and toe (x, y); the sole is the heel–toe segment. For a marker set without a toe marker, a
        metatarsal head marker (or the mean of two) serves.
    ankle : ndarray, shape (n, 2), optional
        Ankle (x, y); not needed for assignment, kept for the callers that use it.
    """

    heel: np.ndarray
    toe: np.ndarray
    ankle: np.ndarray | None = None


@dataclass(frozen=True)
class LoadedInterval:
    """A run of one plate above the load threshold.

    Attributes
    ----------
    plate : str
    start, end : float
        s, threshold crossings (sub-sample, linear interpolation); the first/last sample time if truncated.
    first, last : int
        Indices of the first and last analog samples of the interval (inclusive).
    truncated_start, truncated_end : bool
        Loaded at the first / still loaded at the last sample of the record (no crossing there).
    peak_N : float
        Largest vertical force in the interval, N.
    """

    plate: str
    start: float
    end: float
    first: int
    last: int
    truncated_start: bool
    truncated_end: bool
    peak_N: float

    @property
    def duration(self) -> float:
        """s."""
        return self.end - self.start


@dataclass(frozen=True)
class PlateAssignment:
    """What one loaded interval was given to, and why (for the results metadata).

    Attributes
    ----------
    plate : str
    start, end : float
        s, as :class:`LoadedInterval`.
    side : str
        "l", "r", "shared" (both feet on the plate: not assigned) or "unassigned" (no foot near the COP).
    distance_l_m, distance_r_m : float
        Median COP-to-sole distance over the interval, m (NaN where the foot has no landmarks there or was
        not given).
    reason : str
        One sentence: which rule decided.
    truncated_start, truncated_end : bool
    peak_N : float
    """

    plate: str
    start: float
    end: float
    side: str
    distance_l_m: float
    distance_r_m: float
    reason: str
    truncated_start: bool = False
    truncated_end: bool = False
    peak_N: float = float("nan")


@dataclass(frozen=True)
class Contact:
    """One foot's contact with the plates: the union of the intervals assigned to it.

    Attributes
    ----------
    side : str
    start, end : float
        s, sub-sample threshold crossings.
    truncated_start, truncated_end : bool
        The contact began before / ended after the record (no strike / no foot off there).
    plates : tuple of str
        Plates that carried it.
    """

    side: str
    start: float
    end: float
    truncated_start: bool
    truncated_end: bool
    plates: tuple[str, ...]


@dataclass(frozen=True)
class FootLoads:
    """Per-foot ground reactions at the marker rate, and how the plates were assigned.

    Attributes
    ----------
    time : ndarray, shape (n,)
        s, the marker time stamps.
    loads : Mapping[str, PlanarWrench]
        Side ("l", "r") → wrench on the foot by the ground, world axes: force (n, 2) N, point (n, 2) m (the
        COP; NaN where the foot carries no plate load), free moment (n,) N·m. Both sides are always present.
    assignments : tuple of PlateAssignment
        Every loaded interval of every plate, in time order.
    contacts : Mapping[str, tuple of Contact]
        Side → its contacts, in time order.
    shared : ndarray of bool, shape (n,)
        Frames whose bin holds a loaded sample of a *shared* interval: both feet on one plate, load split
        unknown; the pipeline must use contact constraints there.
    unassigned : ndarray of bool, shape (n,)
        Frames whose bin holds a loaded sample of an unassigned interval (its load was dropped).
    settings : dict
        What was done (thresholds, tolerance, resampling), JSON-serialisable.
    """

    time: np.ndarray
    loads: Mapping[str, PlanarWrench]
    assignments: tuple[PlateAssignment, ...]
    contacts: Mapping[str, tuple[Contact, ...]]
    shared: np.ndarray
    unassigned: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)

    def loaded(self, side: str) -> np.ndarray:
        """(n,) bool: frames where ``side`` carries a measured plate load."""
        return np.isfinite(self.loads[side].point[:, 0])

    def to_frame(self) -> pd.DataFrame:
        """The assignment report, one row per loaded interval.

        Columns: ``plate``, ``start_s``, ``end_s``, ``side``, ``distance_l_m``, ``distance_r_m``, ``peak_N``,
        ``truncated_start``, ``truncated_end``, ``reason``.
        """
        cols = ["plate", "start_s", "end_s", "side", "distance_l_m", "distance_r_m", "peak_N",
                "truncated_start", "truncated_end", "reason"]
        rows = [(a.plate, a.start, a.end, a.side, a.distance_l_m, a.distance_r_m, a.peak_N,
                 a.truncated_start, a.truncated_end, a.reason) for a in self.assignments]
        return pd.DataFrame(rows, columns=cols)


# ------------------------------------------------------------------------------------------------------------
# checks


def _number(value: Any, name: str, unit: str, *, positive: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"{name} must be a number in {unit}, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        need = "> 0" if positive else ">= 0"
        raise ValidationError(f"{name} must be a finite number {need} in {unit}, got {value!r}")
    return v


def _check_time(t: Any, what: str) -> np.ndarray:
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 2:
        raise ValidationError(f"{what}: expected a 1-D array of at least 2 time stamps in s, got shape "
                              f"{np.shape(t)}")
    if not np.all(np.isfinite(tt)):
        raise DataQualityError(f"{what}: time stamps must be finite, {int(np.sum(~np.isfinite(tt)))} are not")
    steps = np.diff(tt)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        raise DataQualityError(f"{what}: time stamps must be strictly increasing; t[{i}] = {tt[i]:.6g} s is "
                               f"followed by t[{i + 1}] = {tt[i + 1]:.6g} s")
    return tt


def _check_array(x: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ValidationError(f"{what}: expected shape {shape}, got {a.shape}")
    return a


def _check_plate(p: Any) -> PlateSignal:
    for attr in ("name", "time", "force", "cop"):
        if not hasattr(p, attr):
            raise MissingFieldError(f"force plate {p!r}: needs attributes name, time, force (n, 2), "
                                    f"cop (n, 2) and moment (n,); '{attr}' is missing")
    mom = getattr(p, "moment", getattr(p, "free_moment", None))
    if mom is None:
        raise MissingFieldError(f"force plate '{p.name}': needs a 'moment' (or 'free_moment') array (n,)")
    name = str(p.name)
    t = _check_time(p.time, f"force plate '{name}'")
    n = t.size
    force = _check_array(p.force, (n, 2), f"force plate '{name}' force (sagittal Fx, Fy)")
    cop = _check_array(p.cop, (n, 2), f"force plate '{name}' cop (sagittal x, y)")
    moment = _check_array(mom, (n,), f"force plate '{name}' free moment about +z")
    return PlateSignal(name, t, force, cop, moment)


def _check_feet(feet: Mapping[str, Any], n: int) -> dict[str, FootLandmarks]:
    if not isinstance(feet, Mapping) or not feet:
        raise ValidationError(f"feet: expected a mapping side -> FootLandmarks with sides in {SIDES}, got "
                              f"{feet!r}")
    out = {}
    for side, lm in feet.items():
        if side not in SIDES:
            raise ValidationError(f"feet: side must be one of {SIDES}, got {side!r}")
        for attr in ("heel", "toe"):
            if not hasattr(lm, attr):
                raise MissingFieldError(f"feet['{side}']: needs heel and toe landmarks (n, 2); '{attr}' "
                                        f"is missing")
        heel = _check_array(lm.heel, (n, 2), f"feet['{side}'].heel")
        toe = _check_array(lm.toe, (n, 2), f"feet['{side}'].toe")
        ankle = getattr(lm, "ankle", None)
        ankle = None if ankle is None else _check_array(ankle, (n, 2), f"feet['{side}'].ankle")
        out[side] = FootLandmarks(heel, toe, ankle)
    return out


# ------------------------------------------------------------------------------------------------------------
# building blocks


def _crossing(t: np.ndarray, f: np.ndarray, i: int, level: float) -> float:
    """Time where ``f`` crosses ``level`` between samples i and i + 1 (linear interpolation)."""
    f0, f1 = f[i], f[i + 1]
    if not (np.isfinite(f0) and np.isfinite(f1)) or f1 == f0:
        return float(0.5 * (t[i] + t[i + 1]))
    u = min(max((level - f0) / (f1 - f0), 0.0), 1.0)
    return float(t[i] + u * (t[i + 1] - t[i]))


def loaded_intervals(
    time: Any,
    fy: Any,
    *,
    threshold_N: float = DEFAULTS["threshold_N"],
    min_duration_s: float = DEFAULTS["min_duration_s"],
    min_gap_s: float = DEFAULTS["min_gap_s"],
    name: str = "",
) -> tuple[LoadedInterval, ...]:
    """Intervals where a vertical force exceeds a threshold, with hysteresis in time.

    Parameters
    ----------
    time : array_like, shape (n,)
        s, strictly increasing.
    fy : array_like, shape (n,)
        Vertical force on the body, N (NaN samples count as unloaded).
    threshold_N : float
        N. Loaded means ``fy > threshold_N``.
    min_duration_s : float
        s. Shorter runs (after bridging) are dropped as noise, unless the record's first or last sample is in
        the run (a partial contact cut by the recording; kept with two or more samples above the threshold).
    min_gap_s : float
        s. Runs separated by less than this (crossing to crossing) are merged.
    name : str
        Plate name stored in the intervals.

    Returns
    -------
    tuple of LoadedInterval
        In time order. ``start``/``end`` are the threshold crossings interpolated linearly between the two
        bracketing samples: exact for a force that is linear there, otherwise within a fraction of a sample.

    Examples
    --------
    A ramp that crosses 20 N a quarter of the way between two 1-ms samples:

    >>> import numpy as np
    >>> t = np.arange(200) * 1e-3
    >>> f = np.clip((t - 0.0500) * 1e5, 0, 500) * (t < 0.15)   # 20 N at t = 0.0502 s
    >>> iv = loaded_intervals(t, f)[0]
    >>> round(iv.start, 6), iv.truncated_start
    (0.0502, False)
    """
    t = _check_time(time, "loaded_intervals")
    f = _check_array(fy, (t.size,), "loaded_intervals: vertical force")
    thr = _number(threshold_N, "threshold_N", "N")
    min_dur = _number(min_duration_s, "min_duration_s", "s")
    min_gap = _number(min_gap_s, "min_gap_s", "s")
    on = np.nan_to_num(f, nan=-np.inf) > thr
    if not on.any():
        return ()
    d = np.diff(on.astype(np.int8))
    firsts = list(np.flatnonzero(d == 1) + 1)
    lasts = list(np.flatnonzero(d == -1))
    if on[0]:
        firsts.insert(0, 0)
    if on[-1]:
        lasts.append(t.size - 1)
    runs = []
    for i0, i1 in zip(firsts, lasts):
        start = float(t[0]) if i0 == 0 else _crossing(t, f, i0 - 1, thr)
        end = float(t[-1]) if i1 == t.size - 1 else _crossing(t, f, i1, thr)
        runs.append([i0, i1, start, end])
    merged = [runs[0]]
    for r in runs[1:]:
        if r[2] - merged[-1][3] < min_gap:
            merged[-1][1], merged[-1][3] = r[1], r[3]
        else:
            merged.append(r)
    out = []
    for i0, i1, start, end in merged:
        cut = i0 == 0 or i1 == t.size - 1
        # A run cut by the record's start or end is a partial contact, not noise: its duration says nothing
        # about how long the contact lasted, so the minimum-duration rule does not apply to it (it needs two
        # samples above the threshold, so that a single noisy end sample is not a contact).
        if (end - start < min_dur and not cut) or (cut and i1 == i0):
            continue
        out.append(LoadedInterval(name, start, end, int(i0), int(i1), bool(i0 == 0), bool(i1 == t.size - 1),
                                  float(np.nanmax(f[i0:i1 + 1]))))
    return tuple(out)


def _near(mask: np.ndarray, m: int) -> np.ndarray:
    """(n,) bool: within ``m`` samples of a True sample of ``mask`` (a dilation, by cumulative sums)."""
    c = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])
    idx = np.arange(mask.size)
    return (c[np.minimum(idx + m + 1, mask.size)] - c[np.maximum(idx - m, 0)]) > 0


def noise_threshold(
    time: Any,
    fy: Any,
    *,
    k: float = PLATE_NOISE_DEFAULTS["k"],
    floor_N: float = PLATE_NOISE_DEFAULTS["floor_N"],
    ceiling_N: float = PLATE_NOISE_DEFAULTS["ceiling_N"],
    margin_s: float = PLATE_NOISE_DEFAULTS["margin_s"],
    min_unloaded_s: float = PLATE_NOISE_DEFAULTS["min_unloaded_s"],
    fallback_N: float = DEFAULTS["threshold_N"],
) -> dict[str, Any]:
    """A plate's load threshold from its own unloaded noise (docs/FORMATS.md §Defaults "plate threshold").

    The clearly unloaded samples are those farther than ``margin_s`` from any sample above ``ceiling_N`` (a
    loading ramp from the ceiling to zero is shorter). Over them the baseline is the median and the noise the
    robust standard deviation 1.4826·MAD (the median absolute deviation; unbiased for Gaussian noise and blind
    to the few loaded samples that may remain). The threshold is ``baseline + k·noise`` clipped to
    [``floor_N``, ``ceiling_N``].

    Parameters
    ----------
    time : array_like, shape (n,)
        s, strictly increasing.
    fy : array_like, shape (n,)
        Vertical force on the body, N; NaN samples are ignored.
    k, floor_N, ceiling_N, margin_s, min_unloaded_s : float
        Multiple of the noise, N, N, s, s (:data:`mocap_id.kinematics.defaults.PLATE_NOISE_DEFAULTS`).
    fallback_N : float
        N, used when fewer than ``min_unloaded_s`` of samples are clearly unloaded (a plate loaded throughout).

    Returns
    -------
    dict
        ``threshold_N``, ``noise_N`` (robust SD), ``baseline_N`` (median), ``unloaded_samples`` (count),
        ``source`` ("noise", "floor", "ceiling" or "fallback") and ``note`` (one sentence or "").

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(20000) * 1e-4
    >>> fy = np.random.default_rng(0).normal(0.0, 0.5, t.size) + 700.0 * ((t > 0.5) & (t < 1.2))
    >>> d = noise_threshold(t, fy)
    >>> round(d["noise_N"], 1), round(d["threshold_N"], 1), d["source"]
    (0.5, 2.5, 'noise')
    """
    t = _check_time(time, "noise_threshold")
    f = _check_array(fy, (t.size,), "noise_threshold: vertical force")
    kk = _number(k, "k", "noise multiples")
    lo, hi = _number(floor_N, "floor_N", "N"), _number(ceiling_N, "ceiling_N", "N")
    if lo > hi:
        raise ValidationError(f"noise_threshold: floor_N ({lo:g} N) must not exceed ceiling_N ({hi:g} N)")
    dt = float(np.median(np.diff(t)))
    finite = np.isfinite(f)
    loaded = finite & (np.nan_to_num(f) > hi)
    quiet = finite & ~_near(loaded, int(math.ceil(_number(margin_s, "margin_s", "s") / dt)))
    count = int(np.count_nonzero(quiet))
    if count * dt < _number(min_unloaded_s, "min_unloaded_s", "s") or count < 3:
        return {"threshold_N": float(fallback_N), "noise_N": float("nan"), "baseline_N": float("nan"),
                "unloaded_samples": count, "source": "fallback",
                "note": f"fewer than {min_unloaded_s:g} s of clearly unloaded samples: the fixed "
                        f"{fallback_N:g} N is used"}
    base = float(np.median(f[quiet]))
    noise = 1.4826 * float(np.median(np.abs(f[quiet] - base)))
    raw = base + kk * noise
    thr = min(max(raw, lo), hi)
    source = "floor" if raw < lo else "ceiling" if raw > hi else "noise"
    note = (f"unloaded noise {noise:.2f} N around {base:.2f} N would need {raw:.1f} N: clipped to the ceiling "
            f"{hi:g} N (a noisy or offset plate; its unloaded samples may still read as contacts)"
            if source == "ceiling" else "")
    return {"threshold_N": float(thr), "noise_N": noise, "baseline_N": base, "unloaded_samples": count,
            "source": source, "note": note}


def sole_distance(point: np.ndarray, heel: np.ndarray, toe: np.ndarray) -> np.ndarray:
    """Distance from points to the heel–toe segments, m.

    Parameters
    ----------
    point, heel, toe : ndarray, shape (m, 2)
        m. NaN anywhere in a row gives NaN.

    Returns
    -------
    ndarray, shape (m,)
        Euclidean distance from ``point`` to the closest point of the segment ``heel``–``toe``.
    """
    ab = toe - heel
    L2 = np.sum(ab * ab, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.sum((point - heel) * ab, axis=1) / np.where(L2 > 0, L2, 1.0)
    u = np.clip(u, 0.0, 1.0)
    closest = heel + u[:, None] * ab
    return np.hypot(point[:, 0] - closest[:, 0], point[:, 1] - closest[:, 1])


def _interp_rows(t_new: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation of (n, k) ``x`` at ``t_new``; NaN beyond one step outside ``t``'s span."""
    out = np.column_stack([np.interp(t_new, t, x[:, j]) for j in range(x.shape[1])])
    step = float(np.median(np.diff(t)))
    out[(t_new < t[0] - step) | (t_new > t[-1] + step)] = np.nan
    return out


def _sole_speed(time: np.ndarray, lm: FootLandmarks) -> np.ndarray:
    """(n,) slower of heel and toe speeds, m/s (central differences on the time stamps)."""
    speeds = [np.hypot(*np.gradient(x, time, axis=0).T) for x in (lm.heel, lm.toe)]
    return np.fmin(speeds[0], speeds[1])


def block_edges(time: np.ndarray) -> np.ndarray:
    """Bin edges (n + 1,) centred on the marker time stamps: midpoints between frames, and half a step
    beyond the first and last frames."""
    t = np.asarray(time, dtype=float)
    mid = 0.5 * (t[1:] + t[:-1])
    return np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])


def bin_index(t_analog: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Public form of the marker-frame binning of analog samples (see :func:`_bin_index`); every analog signal
    resampled to the marker rate (plates, load cell, IMU) uses it, so they are binned alike."""
    return _bin_index(np.asarray(t_analog, dtype=float), np.asarray(edges, dtype=float))


def _bin_index(t_analog: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Marker-frame index of each analog sample (−1 or n where outside the bins). Bins are half-open
    ``[e_k, e_k+1)``; samples within a millionth of an analog step below an edge go to the upper bin, so that
    rounding of time stamps that fall on an edge cannot move a sample between bins."""
    step = float(np.median(np.diff(t_analog))) if t_analog.size > 1 else 0.0
    return np.searchsorted(edges, t_analog + 1e-6 * step, side="right") - 1


def _duration(mask: np.ndarray, dt: float) -> float:
    return float(np.count_nonzero(mask)) * dt


def _classify(iv: LoadedInterval, plate: PlateSignal, time: np.ndarray, feet: dict[str, FootLandmarks],
              speed: dict[str, np.ndarray], opt: Mapping[str, float]) -> PlateAssignment:
    """Decide the side of one loaded interval (module docstring, step 2)."""
    sl = slice(iv.first, iv.last + 1)
    ta, cop = plate.time[sl], plate.cop[sl]
    good = np.all(np.isfinite(cop), axis=1)
    dt = float(np.median(np.diff(plate.time)))
    tol, still_v, need = opt["tolerance_m"], opt["still_speed_m_s"], opt["shared_min_s"]
    dist: dict[str, np.ndarray] = {}
    still: dict[str, np.ndarray] = {}
    ext: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side, lm in feet.items():
        heel = _interp_rows(ta, time, lm.heel)
        toe = _interp_rows(ta, time, lm.toe)
        dist[side] = sole_distance(cop, heel, toe)
        still[side] = np.interp(ta, time, speed[side]) < still_v
        ext[side] = (np.fmin(heel[:, 0], toe[:, 0]), np.fmax(heel[:, 0], toe[:, 0]))
    med = {}
    for side in SIDES:
        d = dist.get(side)
        ok = None if d is None else d[good & np.isfinite(d)]
        med[side] = float(np.median(ok)) if ok is not None and ok.size else float("nan")

    def result(side: str, reason: str) -> PlateAssignment:
        return PlateAssignment(iv.plate, iv.start, iv.end, side, med["l"], med["r"], reason,
                               iv.truncated_start, iv.truncated_end, iv.peak_N)

    if len(feet) == 2:
        dl, dr = dist["l"], dist["r"]
        known = good & np.isfinite(dl) & np.isfinite(dr)
        near_l, near_r = known & (dl <= tol), known & (dr <= tol)
        both_still = still["l"] & still["r"]
        both_near = near_l & near_r & both_still
        if _duration(both_near, dt) >= need:
            return result("shared", f"both soles within {tol:g} m of the COP while both feet were stationary "
                                    f"for {_duration(both_near, dt):.3f} s")
        x = cop[:, 0]
        lo_l, hi_l = ext["l"]
        lo_r, hi_r = ext["r"]
        with np.errstate(invalid="ignore"):
            between = ((hi_l < x) & (x < lo_r)) | ((hi_r < x) & (x < lo_l))
        between &= known & ~near_l & ~near_r & both_still
        if _duration(between, dt) >= need:
            return result("shared", f"COP between the feet, farther than {tol:g} m from both soles, while "
                                    f"both were stationary, for {_duration(between, dt):.3f} s")
        only_l, only_r = near_l & ~near_r, near_r & ~near_l
        if _duration(only_l, dt) >= need and _duration(only_r, dt) >= need:
            return result("shared", f"the COP moved from one foot to the other during one loaded interval "
                                    f"(near l only {_duration(only_l, dt):.3f} s, near r only "
                                    f"{_duration(only_r, dt):.3f} s)")
    finite = {s: d for s, d in med.items() if np.isfinite(d)}
    if not finite:
        return result("unassigned", "no foot landmarks during the interval")
    best = min(finite, key=finite.get)
    if finite[best] > tol:
        return result("unassigned", f"COP farther than the tolerance {tol:g} m from every sole (nearest: "
                                    f"{best} at {finite[best]:.3f} m)")
    return result(best, f"nearest sole, median COP distance {finite[best]:.3f} m <= {tol:g} m")


def _union(side: str, intervals: list[tuple[LoadedInterval, PlateAssignment]], min_gap: float
           ) -> tuple[Contact, ...]:
    """Contacts of one foot: union of its intervals (overlapping or closer than ``min_gap``)."""
    items = sorted(intervals, key=lambda p: p[0].start)
    out: list[list[Any]] = []
    for iv, _ in items:
        if out and iv.start - out[-1][1] < min_gap:
            cur = out[-1]
            if iv.end >= cur[1]:
                cur[1], cur[3] = iv.end, iv.truncated_end
            if iv.plate not in cur[4]:
                cur[4].append(iv.plate)
        else:
            out.append([iv.start, iv.end, iv.truncated_start, iv.truncated_end, [iv.plate]])
    return tuple(Contact(side, s, e, ts, te, tuple(p)) for s, e, ts, te, p in out)


def _fill_cop(cop: np.ndarray) -> np.ndarray:
    """Fill non-finite COP rows inside an interval by linear interpolation over the sample index."""
    good = np.all(np.isfinite(cop), axis=1)
    if good.all() or not good.any():
        return cop
    idx = np.arange(cop.shape[0])
    return np.column_stack([np.interp(idx, idx[good], cop[good, j]) for j in range(2)])


# ------------------------------------------------------------------------------------------------------------
# entry point


def assign_plates(
    plates: Sequence[Any],
    feet: Mapping[str, FootLandmarks],
    time: Any,
    *,
    threshold_N: float | str = DEFAULTS["threshold_N"],
    min_duration_s: float = DEFAULTS["min_duration_s"],
    min_gap_s: float = DEFAULTS["min_gap_s"],
    tolerance_m: float = DEFAULTS["tolerance_m"],
    still_speed_m_s: float = DEFAULTS["still_speed_m_s"],
    shared_min_s: float = DEFAULTS["shared_min_s"],
) -> FootLoads:
    """Assign force-plate loads to the feet and resample them to the marker time base (module docstring).

    Parameters
    ----------
    plates : sequence of PlateSignal (or objects with its attributes)
        Sagittal plate loads at their analog rate. A plate whose force is non-finite everywhere is skipped
        with a warning; non-finite samples of the others count as unloaded.
    feet : mapping side -> FootLandmarks
        "l" and/or "r", landmarks (n, 2) at the marker time stamps.
    time : array_like, shape (n,)
        Marker time stamps, s, strictly increasing, same clock as the plates.
    threshold_N : float or "fitted"
        N, the load threshold of every plate; ``"fitted"``: each plate's own, from its unloaded noise
        (:func:`noise_threshold`). Recorded per plate in ``settings["plate_thresholds_N"]`` (and the noise in
        ``settings["plate_noise"]``).
    min_duration_s, min_gap_s : float
        Loaded intervals (:func:`loaded_intervals`): s, s.
    tolerance_m : float
        m. Largest median COP-to-sole distance for an assignment; also the "near" distance of the shared
        tests.
    still_speed_m_s : float
        m/s. A foot is stationary when the slower of its heel and toe is slower than this.
    shared_min_s : float
        s. How long the evidence of two feet on one plate must last.

    Returns
    -------
    FootLoads
        Per side a :class:`~mocap_id.dynamics.inverse.PlanarWrench` at the marker rate (block averages), the
        assignment report, per-foot contacts, shared/unassigned frame flags and the settings.

    Raises
    ------
    ValidationError
        Bad shapes, sides or option values.
    MissingFieldError
        A plate or foot lacks a required attribute.
    DataQualityError
        Non-finite or non-increasing time stamps.

    Warns
    -----
    PlateAssignmentWarning
        For each shared or unassigned interval, and for plates that are unusable.
    """
    t = _check_time(time, "marker time")
    n = t.size
    feet_ = _check_feet(feet, n)
    fitted = isinstance(threshold_N, str) and threshold_N == FITTED
    opt = {
        "threshold_N": FITTED if fitted else _number(threshold_N, "threshold_N", "N (or \"fitted\")"),
        "min_duration_s": _number(min_duration_s, "min_duration_s", "s"),
        "min_gap_s": _number(min_gap_s, "min_gap_s", "s"),
        "tolerance_m": _number(tolerance_m, "tolerance_m", "m", positive=True),
        "still_speed_m_s": _number(still_speed_m_s, "still_speed_m_s", "m/s", positive=True),
        "shared_min_s": _number(shared_min_s, "shared_min_s", "s"),
    }
    if isinstance(plates, (str, bytes)) or not isinstance(plates, Sequence):
        raise ValidationError(f"plates: expected a sequence of plate signals, got {type(plates).__name__}")
    checked = [_check_plate(p) for p in plates]
    names = [p.name for p in checked]
    if len(set(names)) != len(names):
        raise ValidationError(f"plates: names must be unique, got {names}")
    speed = {s: _sole_speed(t, lm) for s, lm in feet_.items()}
    edges = block_edges(t)

    # Per side and plate, bin sums of Fx, Fy, Mo (about the world origin), Fy*px, Fy*py, and loaded counts.
    sums = {s: np.zeros((n, 5)) for s in SIDES}
    loaded_count = {s: np.zeros(n, dtype=np.int64) for s in SIDES}
    shared = np.zeros(n, dtype=bool)
    unassigned = np.zeros(n, dtype=bool)
    pairs: list[tuple[LoadedInterval, PlateAssignment]] = []
    notes: list[str] = []
    dropped_outside = 0
    thresholds: dict[str, float] = {}
    noise: dict[str, dict[str, Any]] = {}
    for plate in checked:
        fy = plate.force[:, 1]
        if not np.any(np.isfinite(fy)):
            notes.append(f"force plate '{plate.name}' has no finite force sample; skipped")
            continue
        k = _bin_index(plate.time, edges)
        inside = (k >= 0) & (k < n)
        counts = np.bincount(k[inside], minlength=n).astype(float)
        fy_ok = np.where(np.isfinite(plate.force).all(1), fy, np.nan)
        if fitted:
            noise[plate.name] = noise_threshold(plate.time, fy_ok)
            if noise[plate.name]["note"]:
                notes.append(f"force plate '{plate.name}' threshold: {noise[plate.name]['note']}")
            thresholds[plate.name] = noise[plate.name]["threshold_N"]
        else:
            thresholds[plate.name] = float(opt["threshold_N"])
        intervals = loaded_intervals(plate.time, fy_ok,
                                     threshold_N=thresholds[plate.name], min_duration_s=opt["min_duration_s"],
                                     min_gap_s=opt["min_gap_s"], name=plate.name)
        for iv in intervals:
            a = _classify(iv, plate, t, feet_, speed, opt)
            pairs.append((iv, a))
            sl = slice(iv.first, iv.last + 1)
            ki, ok = k[sl], inside[sl]
            dropped_outside += int(np.count_nonzero(~ok))
            if a.side in ("shared", "unassigned"):
                flag = shared if a.side == "shared" else unassigned
                flag[ki[ok]] = True
                continue
            F = np.nan_to_num(plate.force[sl])
            p = _fill_cop(plate.cop[sl])
            if not np.all(np.isfinite(p)):  # no COP at all in the interval: the load cannot be placed
                notes.append(f"force plate '{plate.name}' {iv.start:.3f}-{iv.end:.3f} s: no COP; dropped")
                unassigned[ki[ok]] = True
                continue
            m = np.nan_to_num(plate.moment[sl])
            Mo = m + p[:, 0] * F[:, 1] - p[:, 1] * F[:, 0]
            ch = np.column_stack([F[:, 0], F[:, 1], Mo, F[:, 1] * p[:, 0], F[:, 1] * p[:, 1]])
            # Mean over the bin's samples of this plate: the sum of the interval's samples / the bin count.
            for j in range(5):
                sums[a.side][:, j] += np.bincount(ki[ok], weights=ch[ok, j], minlength=n) / np.where(
                    counts > 0, counts, 1.0)
            loaded_count[a.side] += np.bincount(ki[ok], minlength=n)

    loads: dict[str, PlanarWrench] = {}
    for side in SIDES:
        S = sums[side]
        has = loaded_count[side] > 0
        force = np.where(has[:, None], S[:, :2], 0.0)
        point = np.full((n, 2), np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            wy = np.where(S[:, 1] > 0, S[:, 1], np.nan)
            point[has] = S[has, 3:5] / wy[has, None]
        has &= np.all(np.isfinite(point), axis=1)
        point[~has] = np.nan
        force[~has] = 0.0
        moment = np.where(has, S[:, 2] - (point[:, 0] * force[:, 1] - point[:, 1] * force[:, 0]), 0.0)
        loads[side] = PlanarWrench(force=force, point=point, moment=moment)

    pairs.sort(key=lambda pa: (pa[0].start, pa[0].plate))
    contacts = {s: _union(s, [pa for pa in pairs if pa[1].side == s], opt["min_gap_s"]) for s in SIDES}
    for iv, a in pairs:
        if a.side in ("shared", "unassigned"):
            what = ("shared by both feet: not assigned; those frames need contact constraints"
                    if a.side == "shared" else "not assigned to a foot; its load is dropped")
            notes.append(f"force plate '{a.plate}' loaded {a.start:.3f}-{a.end:.3f} s is {what} ({a.reason})")
    for note in notes:
        warnings.warn(note, PlateAssignmentWarning, stacklevel=2)
    for iv, a in pairs:
        if (iv.truncated_start or iv.truncated_end) and a.side in SIDES:
            cut = " and ".join(w for w, c in (("start", iv.truncated_start), ("end", iv.truncated_end)) if c)
            notes.append(f"force plate '{a.plate}' loaded {a.start:.3f}-{a.end:.3f} s is a contact cut by the "
                         f"recording's {cut}: kept as a partial contact (no foot event at the cut)")
    settings = {
        **opt,
        "plate_thresholds_N": thresholds,
        "plate_noise": noise,
        "resampling": "block average over bins centred on the marker time stamps (midpoints between frames); "
                      "force and moment about the world origin averaged, point = vertical-force-weighted COP",
        "assignment": "median COP distance to the heel-toe segment of each foot, within tolerance_m",
        "plates": names,
        "loaded_samples_outside_marker_bins": dropped_outside,
        "notes": notes,
    }
    return FootLoads(t, loads, tuple(a for _, a in pairs), contacts, shared, unassigned, settings)
