"""Strides, support domains, spatiotemporal parameters and per-stride normalization, from gait events.

docs/THEORY.md §Pipeline item 5. The events (:mod:`mocap_id.kinematics.events`, each with its source) are cut
into strides, foot strike to the next foot strike of the same side with one foot off between
(:func:`strides`); per-frame support labels and the paper's two hybrid domains (:func:`domains`);
spatiotemporal parameters per stride, their mean ± SD per side and the intact-vs-prosthesis symmetry index of
Robinson et al. (1987) (:func:`spatiotemporal`, :func:`symmetry_index`); and signals resampled to 0–100 % of
each stride (:func:`normalize_strides`).

Time conventions: stance of a foot is ``[strike, off)``, swing ``[off, next strike)``. All times in s on the
trial's clock; sides ``"l"``/``"r"``. Every function here is pure (numpy, pandas); the math core reads no files.

References
----------
Robinson RO, Herzog W, Nigg BM (1987). Use of force platform variables to quantify the effects of chiropractic
manipulation on gait symmetry. J Manipulative Physiol Ther 10(4):172-176 (PMID 2958572).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from mocap_id.errors import DataQualityError, ValidationError
from mocap_id.kinematics.events import (
    _SIDE_NAME,
    OFF,
    STRIKE,
    GaitEvent,
    GaitEvents,
    GaitEventWarning,
    _events,
    _side,
    _time,
)
from mocap_id.kinematics.plates import SIDES, FootLandmarks

__all__ = [
    "PARAMETERS",
    "Stride",
    "Domains",
    "Spatiotemporal",
    "NormalizedStrides",
    "strides",
    "domains",
    "spatiotemporal",
    "symmetry_index",
    "normalize_strides",
]

_OTHER = {"l": "r", "r": "l"}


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
        """Number of excluded strides."""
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
        :class:`~mocap_id.kinematics.events.GaitEventWarning`, and so is the absence of any complete stride.
        True: those raise :class:`~mocap_id.errors.DataQualityError`.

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
    treadmill: bool = False,
    belt_speed_m_s: float | None = None,
    able_bodied: bool = False,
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
    treadmill : bool
        The trial is on a treadmill (no net progression; :func:`mocap_id.kinematics.frame.detect_sagittal_frame`
        says so). The lab displacements then miss the belt's: with ``belt_speed_m_s`` the belt's travel
        ``v (t_b - t_a)`` is added to every length and pelvis progression (so speed is the belt speed plus the
        subject's drift); without it speeds and lengths are NaN (not applicable), said in ``settings``.
    belt_speed_m_s : float, optional
        m/s, the belt speed (the ``treadmill_speed_m_s`` setting); used only with ``treadmill``.
    able_bodied : bool
        Label the symmetry table's side columns ``left`` / ``right`` instead of intact / prosthesis. The
        orientation stays the per-trial and cohort reports' (the other side first, the virtual-socket side
        ``prosthesis_side`` second: SI = 2 (X_other - X_socket) / (X_other + X_socket) x 100 %, ratio
        socket / other), said in ``settings["symmetry_index"]`` with the side names; left first if no side is
        given.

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
    if able_bodied and p is None:
        p = "r"  # no virtual-socket side given: left (first) against right
    belt = 0.0
    if treadmill:
        if belt_speed_m_s is None:
            belt = float("nan")  # lengths and speeds not applicable: the belt's travel is unknown
        elif not (isinstance(belt_speed_m_s, (int, float)) and np.isfinite(belt_speed_m_s) and belt_speed_m_s >= 0):
            raise ValidationError(f"belt_speed_m_s must be a finite number >= 0 m/s, got {belt_speed_m_s!r}")
        else:
            belt = float(belt_speed_m_s)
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
            stride_len = _at(t, heel[side], t2) - _at(t, heel[side], t0) + belt * (t2 - t0)
            step_len = _at(t, heel[side], t2) - _at(t, heel[c], tc) + belt * (t2 - tc) if inside else float("nan")
            ds = _overlap(t0, t1, iv_c) if (lo_c <= t0 and t1 <= hi_c) else float("nan")
            rows.append({
                "side": side, "stride": k, "strike_s": t0, "off_s": t1, "next_strike_s": t2,
                "speed_m_s": stride_len / T,
                "speed_pelvis_m_s": ((_at(t, px, t2) - _at(t, px, t0)) / T + belt if px is not None
                                     else float("nan")),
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
    names = {"l": "left", "r": "right"}
    first, second = (names[_OTHER[p]], names[p]) if able_bodied and p else ("intact", "prosthesis")
    sym_cols = [first, second, "si_pct", "ratio", "unit"]
    if p is None:
        symmetry = pd.DataFrame(columns=sym_cols, index=pd.Index([], name="parameter"))
    else:
        i = _OTHER[p]
        xi = np.array([summary.loc[(nm, i), "mean"] for nm in PARAMETERS], dtype=float)
        xp = np.array([summary.loc[(nm, p), "mean"] for nm in PARAMETERS], dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(xi != 0, xp / np.where(xi != 0, xi, 1.0), np.nan)
        symmetry = pd.DataFrame({first: xi, second: xp, "si_pct": symmetry_index(xi, xp),
                                 "ratio": ratio, "unit": list(PARAMETERS.values())},
                                index=pd.Index(list(PARAMETERS), name="parameter"))
    settings = {
        "stride": "foot strike to the next foot strike of the same side, one foot off between",
        "step": "the contralateral strike inside the stride to the stride's closing strike",
        "lengths": "heel x at the strikes, linear interpolation at the event times",
        "cadence": "120 / stride time (two steps per stride), steps/min",
        "double_support": "time both feet are in stance during the stride's stance, % of the stride",
        "symmetry_index": (f"Robinson et al. 1987: 2 (X_{first} - X_{second}) / (X_{first} + X_{second}) x 100 %, "
                           "on the side means"),
        "prosthesis_side": None if able_bodied else p,
        "progression": ("overground: lengths from the heel's lab displacement" if not treadmill else
                        f"treadmill: the belt's travel at {belt:g} m/s added to every length" if np.isfinite(belt)
                        else "treadmill without a belt speed (treadmill_speed_m_s): speeds, stride and step "
                             "lengths not applicable (NaN)"),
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
