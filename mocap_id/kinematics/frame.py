"""Lab frame → sagittal plane: detect the vertical axis and the direction of progression
(docs/THEORY.md §Pipeline item 2, docs/NOTATION.md §Conventions).

Labs differ: Z-up or Y-up, walking along ±X or ±Y. :func:`detect_sagittal_frame` finds both axes from the
markers themselves and says how (``SagittalFrame.method``), so a report can show it and a user can override it
(``vertical="z"``, ``forward="-x"``). The result maps lab coordinates to the docs/NOTATION.md world axes: x
forward (direction of progression), y up, z = x × y (to the walker's right). The lab origin is kept; only the
axes are relabelled, so the mapping is a signed permutation and exact in floating point.

Evidence, strongest first (each step records what it measured in ``SagittalFrame.evidence``):

Vertical axis
    1. *Labelled body markers*: pelvis markers (ASIS/PSIS/sacrum/trochanters) sit ~0.8-1.0 m above foot
       markers (heel/toe/metatarsals/malleoli); upper-body markers (C7, shoulders, sternum, head) ~1.2-1.6 m
       above the feet and ~0.3-0.6 m above the pelvis. The per-frame difference of group means, its median
       over frames, must be large along one lab axis (0.2-2.0 m) and at least twice as large as along the
       other two.
    2. *Unlabelled markers*: the axis along which the marker cloud is tallest in every frame (median extent
       >= 0.8 m and 1.3 x the next), signed so that the lowest markers (the feet) lie near the floor
       (within -0.15..0.35 m of the lab origin); the plates' upward normal
       (``hints["axis_hints"]["plate_up"]``) breaks a tie.
Direction of progression
    1. *Net displacement* of the pelvis (per-marker frame-to-frame displacements averaged over the pelvis
       markers present in both frames, so a marker dropping out does not move the "pelvis"), along the
       horizontal axis with the larger excursion, when it is at least ``min_progression_m`` (0.3 m). A trial
       that turns around (``progression_reverses``) takes the direction of its longest pass.
    2. *Swing velocity* (treadmill, no net progression): the feet move forward fast in swing and backward
       slowly in stance, so the fastest 15 % of foot-marker velocities (relative to the pelvis) point forward.
    3. *Facing* (static trials): ASIS ahead of PSIS/sacrum, sternum ahead of C7, toes ahead of heels.

Planar trials (``hints["planar"]`` true, markers with z = 0 as :func:`mocap_id.io.delimited.read_delimited`
returns them) use the axes the reader declared (``hints["vertical_axis"]``, ``hints["forward_axis"]``; default
y up, +x forward).
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from mocap_id.errors import DataQualityError, ValidationError

__all__ = [
    "DEFAULT_FEET",
    "DEFAULT_PELVIS",
    "DEFAULT_UPPER",
    "FrameWarning",
    "SagittalFrame",
    "detect_sagittal_frame",
    "sagittal_frame_of",
]

_AXES = "xyz"


class FrameWarning(UserWarning):
    """The sagittal frame was found, but the evidence is weak or contradictory (diagonal walking, a pelvis
    that faces one way and moves the other, a progression that reverses)."""


# Marker labels are compared after normalisation: the part after the last ':' (Vicon's "Subject:RASI"),
# lower case, letters and digits only ("r asis" -> "rasis", "L_IAS" -> "lias").
_PELVIS_ANTERIOR = ("rasi", "lasi", "rasis", "lasis", "asisr", "asisl", "rias", "lias")
_PELVIS_POSTERIOR = (
    "rpsi",
    "lpsi",
    "rpsis",
    "lpsis",
    "psisr",
    "psisl",
    "rips",
    "lips",
    "sacr",
    "vsac",
    "sacrum",
    "sacral",
)
_PELVIS_OTHER = ("rgtro", "lgtro", "rgt", "lgt", "rtroc", "ltroc", "rftc", "lftc")
_UPPER_ANTERIOR = ("clav", "strn", "ster", "xiph", "ij", "px", "snj", "sxs", "sternum")
_UPPER_POSTERIOR = ("c7", "cv7", "t1", "t8", "t10", "tv8", "tv10")
_UPPER_OTHER = (
    "rsho",
    "lsho",
    "rshould",
    "lshould",
    "rshoulder",
    "lshoulder",
    "rsaj",
    "lsaj",
    "racr",
    "lacr",
    "rfhd",
    "lfhd",
    "rbhd",
    "lbhd",
    "rhdf",
    "lhdf",
    "rhdb",
    "lhdb",
)
_FEET_HEEL = ("rhee", "lhee", "rheel", "lheel", "rfcc", "lfcc", "rcal", "lcal")
_FEET_TOE = (
    "rtoe",
    "ltoe",
    "rmet",
    "lmet",
    "rmt1",
    "lmt1",
    "rmt2",
    "lmt2",
    "rmt5",
    "lmt5",
    "rfm1",
    "lfm1",
    "rfm2",
    "lfm2",
    "rfm5",
    "lfm5",
)
_FEET_OTHER = (
    "rank",
    "lank",
    "rmal",
    "lmal",
    "rmall",
    "lmall",
    "rlm",
    "llm",
    "rfal",
    "lfal",
    "rtam",
    "ltam",
    "rfoo",
    "lfoo",
)

#: Normalised labels taken as pelvis markers (about hip height).
DEFAULT_PELVIS: tuple[str, ...] = _PELVIS_ANTERIOR + _PELVIS_POSTERIOR + _PELVIS_OTHER
#: Normalised labels taken as upper-body markers (trunk, shoulders, head).
DEFAULT_UPPER: tuple[str, ...] = _UPPER_ANTERIOR + _UPPER_POSTERIOR + _UPPER_OTHER
#: Normalised labels taken as foot markers (near the floor).
DEFAULT_FEET: tuple[str, ...] = _FEET_HEEL + _FEET_TOE + _FEET_OTHER

# Plausible median height of group A above group B (m), per pair, for the labelled vertical evidence.
_HEIGHT_RANGES = {
    ("pelvis", "feet"): (0.3, 1.5),
    ("upper", "feet"): (0.6, 2.0),
    ("upper", "pelvis"): (0.2, 1.0),
}


def normalize_label(label: str) -> str:
    """``"Daphnee:ASISr"`` → ``"asisr"``; ``"r asis"`` → ``"rasis"``; ``"L_IAS"`` → ``"lias"``."""
    return re.sub(r"[^0-9a-z]", "", label.rsplit(":", 1)[-1].lower())


def _parse_axis(text: Any, what: str) -> tuple[int, int]:
    """``"z"``, ``"+Z"``, ``"-y"`` → (axis index, sign)."""
    if not isinstance(text, str) or not re.fullmatch(r"\s*[+-]?\s*[xyzXYZ]\s*", text):
        raise ValidationError(f"{what} must be a lab axis such as 'z', '+y' or '-x'; got {text!r}")
    t = text.replace(" ", "")
    sign = -1 if t.startswith("-") else 1
    return _AXES.index(t[-1].lower()), sign


def _axis_name(k: int, sign: int) -> str:
    return ("+" if sign > 0 else "-") + _AXES[k]


def _nanmean(a: np.ndarray, axis: int) -> np.ndarray:
    """np.nanmean without the all-NaN RuntimeWarning (all-NaN slices give NaN)."""
    finite = np.isfinite(a)
    count = finite.sum(axis=axis)
    total = np.where(finite, a, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _nanmedian(a: np.ndarray, axis: int = 0) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(a, axis=axis)


@dataclass(frozen=True)
class SagittalFrame:
    """Lab → world axes (docs/NOTATION.md §Conventions: x forward, y up, z = x × y), and how they were found.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        Rotation with ``world = R @ lab``; rows are the lab-frame unit vectors of world x, y, z. A signed
        permutation with det +1.
    vertical_axis, forward_axis : str
        Lab axes that became world y and world x, e.g. ``"+z"``, ``"-x"``.
    method : Mapping[str, str]
        ``{"vertical": ..., "forward": ...}``: the evidence used, in words (for reports).
    progression_reverses : bool
        True when the pelvis' forward velocity changes sign persistently (the subject turns around); the
        pipeline should analyse each pass separately.
    reversal_frames : tuple of int
        0-based frame indices (rows of the marker arrays) where it changes sign.
    evidence : Mapping[str, Any]
        The numbers behind ``method`` (m, m/s), JSON-serialisable.
    """

    R: np.ndarray
    vertical_axis: str
    forward_axis: str
    method: Mapping[str, str]
    progression_reverses: bool = False
    reversal_frames: tuple[int, ...] = ()
    evidence: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        R = np.array(self.R, dtype=float)
        if (
            R.shape != (3, 3)
            or not np.array_equal(np.abs(R).sum(0), np.ones(3))
            or not np.array_equal(np.abs(R).sum(1), np.ones(3))
            or not np.all(np.isin(R, (-1.0, 0.0, 1.0)))
            or round(float(np.linalg.det(R))) != 1
        ):
            raise ValidationError(
                f"SagittalFrame.R must be a signed permutation with det +1, got {R.tolist()}"
            )
        R.flags.writeable = False
        object.__setattr__(self, "R", R)
        # world[:, i] = sign[i] * lab[:, perm[i]]: exact, and NaN-safe (a matmul would spread NaN across
        # axes).
        object.__setattr__(self, "_perm", tuple(int(np.flatnonzero(R[i])[0]) for i in range(3)))
        object.__setattr__(self, "_sign", tuple(float(R[i, self._perm[i]]) for i in range(3)))

    @classmethod
    def from_axes(
        cls, vertical: str, forward: str, method: Mapping[str, str] | None = None, **kw: Any
    ) -> "SagittalFrame":
        """The frame with lab axis ``vertical`` as world y and ``forward`` as world x (``"+z"``,
        ``"-x"``...)."""
        kv, sv = _parse_axis(vertical, "vertical")
        kf, sf = _parse_axis(forward, "forward")
        if kv == kf:
            raise ValidationError(
                f"forward axis {forward!r} must be perpendicular to the vertical axis {vertical!r}"
            )
        f = np.zeros(3)
        u = np.zeros(3)
        f[kf], u[kv] = sf, sv
        R = np.vstack([f, u, np.cross(f, u)])
        return cls(
            R=R,
            vertical_axis=_axis_name(kv, sv),
            forward_axis=_axis_name(kf, sf),
            method=dict(method or {"vertical": "given", "forward": "given"}),
            **kw,
        )

    @classmethod
    def world(cls) -> "SagittalFrame":
        """The identity: data already in world axes (x forward, y up)."""
        return cls.from_axes(
            "+y", "+x", {"vertical": "data already in world axes", "forward": "data already in world axes"}
        )

    def to_world(self, points: Any) -> np.ndarray:
        """Lab → world for positions, COPs, forces and moments (no translation).

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Lab coordinates (m, N, N·m); NaN stays NaN in its own sample only.

        Returns
        -------
        ndarray, shape (..., 3)
            World x (forward), y (up), z (right).
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValidationError(f"to_world expects (..., 3) lab vectors, got shape {p.shape}")
        return np.stack([self._sign[i] * p[..., self._perm[i]] for i in range(3)], axis=-1)

    def to_sagittal(self, points: Any) -> np.ndarray:
        """Lab (..., 3) → world sagittal (..., 2): (forward, up). For forces: (Fx, Fy)."""
        return self.to_world(points)[..., :2]

    def to_lab(self, points: Any) -> np.ndarray:
        """World (..., 3) → lab (..., 3), the inverse of :meth:`to_world`."""
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValidationError(f"to_lab expects (..., 3) world vectors, got shape {p.shape}")
        out = np.empty_like(p)
        for i in range(3):
            out[..., self._perm[i]] = self._sign[i] * p[..., i]
        return out

    def markers_to_world(self, markers: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Every marker (n, 3) of ``markers`` in world axes."""
        return {k: self.to_world(v) for k, v in markers.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary for result metadata."""
        return {
            "vertical_axis": self.vertical_axis,
            "forward_axis": self.forward_axis,
            "R_lab_to_world": self.R.astype(int).tolist(),
            "method": dict(self.method),
            "progression_reverses": self.progression_reverses,
            "reversal_frames": list(self.reversal_frames),
            "evidence": dict(self.evidence),
        }


# ------------------------------------------------------------------------------------------------------------
# detection


@dataclass
class _Groups:
    labels: dict[str, list[str]]
    arrays: dict[str, np.ndarray]  # group -> (m, n, 3)


def _stack(markers: Mapping[str, np.ndarray], names: Sequence[str], n: int) -> np.ndarray:
    if not names:
        return np.full((0, n, 3), np.nan)
    return np.stack([np.asarray(markers[k], dtype=float) for k in names])


def _groups(
    markers: Mapping[str, np.ndarray],
    n: int,
    pelvis: Sequence[str],
    feet: Sequence[str],
    upper: Sequence[str],
    sub: Mapping[str, Sequence[str]] | None = None,
) -> _Groups:
    sets = {
        "pelvis": {normalize_label(x) for x in pelvis},
        "feet": {normalize_label(x) for x in feet},
        "upper": {normalize_label(x) for x in upper},
        "pelvis_anterior": set(_PELVIS_ANTERIOR),
        "pelvis_posterior": set(_PELVIS_POSTERIOR),
        "upper_anterior": set(_UPPER_ANTERIOR),
        "upper_posterior": set(_UPPER_POSTERIOR),
        "heel": set(_FEET_HEEL),
        "toe": set(_FEET_TOE),
    }
    for part, parent in (
        ("pelvis_anterior", "pelvis"),
        ("pelvis_posterior", "pelvis"),
        ("upper_anterior", "upper"),
        ("upper_posterior", "upper"),
        ("heel", "feet"),
        ("toe", "feet"),
    ):
        sets[part] &= sets[parent]
    for k, labels in (sub or {}).items():  # a marker map's roles replace the label spellings
        sets[k] = {normalize_label(x) for x in labels}
    valid = [k for k, v in markers.items() if np.isfinite(np.asarray(v, dtype=float)).any()]
    labels = {g: [k for k in valid if normalize_label(k) in s] for g, s in sets.items()}
    labels["all"] = valid
    return _Groups(labels=labels, arrays={g: _stack(markers, v, n) for g, v in labels.items()})


def _short(labels: Sequence[str], k: int = 6) -> str:
    return ", ".join(labels[:k]) + (f" (+{len(labels) - k})" if len(labels) > k else "")


def _vertical_from_labels(g: _Groups, evidence: dict) -> tuple[int, int, str] | None:
    tried = []
    for hi, lo in _HEIGHT_RANGES:
        A, B = g.arrays[hi], g.arrays[lo]
        if A.shape[0] == 0 or B.shape[0] == 0:
            continue
        d = _nanmean(A, 0) - _nanmean(B, 0)  # (n, 3)
        med = _nanmedian(d[np.isfinite(d).all(1)], 0) if np.isfinite(d).all(1).any() else np.full(3, np.nan)
        if not np.isfinite(med).all():
            continue
        k = int(np.argmax(np.abs(med)))
        rest = max(abs(med[j]) for j in range(3) if j != k)
        lo_m, hi_m = _HEIGHT_RANGES[(hi, lo)]
        key = f"{hi}_above_{lo}_m"
        evidence[key] = [round(float(x), 4) for x in med]
        if lo_m <= abs(med[k]) <= hi_m and abs(med[k]) >= 2.0 * rest:
            sign = 1 if med[k] > 0 else -1
            text = (
                f"{hi} markers ({_short(g.labels[hi])}) are {abs(med[k]):.2f} m above {lo} markers "
                f"({_short(g.labels[lo])}) along {_axis_name(k, sign)} (median over frames; "
                f"{rest:.2f} m at most along the other axes)"
            )
            return k, sign, text
        tried.append(f"{hi} vs {lo}: {np.round(med, 2).tolist()} m")
    if tried:
        evidence["vertical_labels_rejected"] = tried
    return None


def _plate_up(hints: Mapping[str, Any] | None) -> tuple[int, int] | None:
    ax = (hints or {}).get("axis_hints") or {}
    ups = ax.get("plate_up") if isinstance(ax, Mapping) else None
    if ups and len(set(ups)) == 1:
        try:
            return _parse_axis(str(ups[0]), "plate_up")
        except ValidationError:
            return None
    return None


def _vertical_from_cloud(g: _Groups, hints: Mapping[str, Any] | None, evidence: dict) -> tuple[int, int, str]:
    P = g.arrays["all"]  # (m, n, 3)
    if P.shape[0] < 3:
        raise DataQualityError(
            f"cannot detect the vertical axis: only {P.shape[0]} markers have valid samples; "
            "pass vertical='z' (or 'y', '-x', ...)"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        enough = np.isfinite(P).all(2).sum(0) >= 3
        top, bottom = np.nanmax(P[:, enough], axis=0), np.nanmin(P[:, enough], axis=0)  # (n', 3)
    ext = _nanmedian(top - bottom, 0)
    order = np.argsort(ext)[::-1]
    k = int(order[0])
    evidence["cloud_extent_m"] = [round(float(x), 4) for x in ext]
    if not (ext[k] >= 0.8 and ext[k] >= 1.3 * ext[order[1]]):
        raise DataQualityError(
            f"cannot detect the vertical axis: no body-part labels recognised and the marker "
            f"cloud's median extent per frame ({np.round(ext, 2).tolist()} m along x, y, z) "
            "has no clearly tallest axis; pass vertical='z' (or 'y', ...)"
        )
    low_plus = float(_nanmedian(bottom[:, k]))
    low_minus = float(-_nanmedian(top[:, k]))
    evidence["lowest_marker_m"] = {"+": round(low_plus, 4), "-": round(low_minus, 4)}
    near = [s for s, low in ((1, low_plus), (-1, low_minus)) if -0.15 <= low <= 0.35]
    if len(near) == 1:
        s = near[0]
        return (
            k,
            s,
            (
                f"no body-part labels recognised: the marker cloud is tallest along {_AXES[k]} "
                f"({ext[k]:.2f} m median extent per frame) and its lowest markers are "
                f"{(low_plus if s > 0 else low_minus):.2f} m from the floor along {_axis_name(k, s)}"
            ),
        )
    pu = _plate_up(hints)
    if pu is not None and pu[0] == k:
        return (
            k,
            pu[1],
            (
                f"no body-part labels recognised: the marker cloud is tallest along {_AXES[k]} "
                f"({ext[k]:.2f} m); its sign from the force plates' upward normal ({_axis_name(*pu)})"
            ),
        )
    raise DataQualityError(
        f"cannot detect the sign of the vertical axis {_AXES[k]}: no body-part labels "
        f"recognised and neither end of the marker cloud is near the floor (lowest markers "
        f"at {low_plus:.2f} m along +{_AXES[k]}, {low_minus:.2f} m along -{_AXES[k]}); "
        f"pass vertical='+{_AXES[k]}' or '-{_AXES[k]}'"
    )


def _mean_step(A: np.ndarray) -> np.ndarray:
    """(m, n, 3) marker positions → (n-1, 3) frame-to-frame displacement averaged over markers valid in both
    frames (0 where none is)."""
    if A.shape[0] == 0:
        return np.zeros((0, 3))
    step = _nanmean(np.diff(A, axis=1), 0)
    return np.where(np.isfinite(step), step, 0.0)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where ``mask`` is true."""
    m = np.concatenate([[False], mask, [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _reversals(
    step: np.ndarray, rate: float, min_speed: float, min_duration_s: float
) -> tuple[list[int], list]:
    """Frames where the smoothed velocity (m/s) of a 1-D displacement series changes sign persistently, and
    the persistent runs as (start, stop, sign)."""
    v = step * rate
    w = max(1, int(round(0.25 * rate)) | 1)
    if v.size >= w:
        v = np.convolve(v, np.ones(w) / w, mode="same")
    need = max(2, int(round(min_duration_s * rate)))
    runs = []
    for sign in (1, -1):
        for a, b in _runs(sign * v >= min_speed):
            if b - a >= need:
                runs.append((int(a), int(b), sign))
    runs.sort()
    frames = []
    for (a0, b0, s0), (a1, b1, s1) in zip(runs, runs[1:]):
        if s0 != s1:
            seg = v[b0 - 1 : a1 + 1]
            cross = np.flatnonzero(np.diff(np.sign(seg)) != 0)
            frames.append(int(b0 - 1 + (cross[0] + 1 if cross.size else (a1 - b0 + 1) // 2)))
    return frames, runs


def _facing(g: _Groups, horizontal: Sequence[int], evidence: dict) -> list[tuple[str, int, int, float]]:
    """Static 'which way does the body face' cues: (cue, axis, sign, magnitude m)."""
    out = []
    for cue, front, back in (
        ("pelvis", "pelvis_anterior", "pelvis_posterior"),
        ("trunk", "upper_anterior", "upper_posterior"),
        ("feet", "toe", "heel"),
    ):
        A, B = g.arrays[front], g.arrays[back]
        if A.shape[0] == 0 or B.shape[0] == 0:
            continue
        d = _nanmean(A, 0) - _nanmean(B, 0)
        ok = np.isfinite(d).all(1)
        if not ok.any():
            continue
        med = _nanmedian(d[ok], 0)
        h = [(abs(med[k]), k) for k in horizontal]
        h.sort(reverse=True)
        evidence[f"facing_{cue}_m"] = [round(float(x), 4) for x in med]
        if h[0][0] >= 0.05 and h[0][0] >= 1.5 * h[1][0]:
            k = h[0][1]
            out.append(
                (
                    f"{cue}: {front.replace('_', ' ')} markers ({_short(g.labels[front], 4)}) "
                    f"{h[0][0]:.2f} m ahead of {back.replace('_', ' ')} markers "
                    f"({_short(g.labels[back], 4)})",
                    k,
                    1 if med[k] > 0 else -1,
                    float(h[0][0]),
                )
            )
    return out


def detect_sagittal_frame(
    markers: Mapping[str, Any],
    *,
    vertical: str | None = None,
    forward: str | None = None,
    hints: Mapping[str, Any] | None = None,
    pelvis: Sequence[str] = DEFAULT_PELVIS,
    feet: Sequence[str] = DEFAULT_FEET,
    upper: Sequence[str] = DEFAULT_UPPER,
    rate: float | None = None,
    roles: Mapping[str, Sequence[str]] | None = None,
    min_progression_m: float = 0.3,
    min_walking_speed: float = 0.2,
    min_pass_s: float = 0.5,
) -> SagittalFrame:
    """Detect the lab's vertical axis and direction of progression (see the module docstring for the
    evidence).

    Parameters
    ----------
    markers : Mapping[str, array_like of shape (n, 3)]
        Marker positions in the lab frame, m, NaN where missing (``Trial.markers``).
    vertical, forward : str, optional
        Overrides, lab axes such as ``"z"``, ``"+y"``, ``"-x"``. The other one is still detected.
    hints : Mapping, optional
        ``Trial.metadata``: ``planar`` with ``vertical_axis``/``forward_axis`` (declared axes of a planar text
        file), ``axis_hints.plate_up`` (the plates' upward normal: a tie-breaker only), ``point_rate_Hz``.
    pelvis, feet, upper : sequence of str
        Labels (compared normalised: part after ':', lower case, alphanumerics) of pelvis-level, foot and
        upper-body markers. Defaults cover Plug-in Gait, Qualisys/ISB-style, BTS and leg2d labels.
    rate : float, optional
        Marker frame rate, Hz (default ``hints["point_rate_Hz"]``; 100 Hz assumed, and said, if neither).
    roles : Mapping[str, sequence of str], optional
        Labels per body role from a marker map (:meth:`mocap_id.kinematics.markers.MarkerMap.role_labels`):
        ``pelvis``, ``feet``, ``upper`` replace the corresponding label lists; ``pelvis_anterior``,
        ``pelvis_posterior``, ``heel``, ``toe`` the facing cues. Roles it does not give keep the defaults.
    min_progression_m : float
        m. Net pelvis displacement below which the trial counts as treadmill/static.
    min_walking_speed : float
        m/s. Smoothed pelvis speed above which a frame counts as walking for reversal detection.
    min_pass_s : float
        s. A walking direction must persist this long to count as a pass (reversal detection).

    Returns
    -------
    SagittalFrame

    Raises
    ------
    ValidationError
        Bad override strings, or ``forward`` parallel to ``vertical``.
    DataQualityError
        The evidence is insufficient (too few markers, a static trial with no facing cue): the message says
        which override to pass.

    Warns
    -----
    FrameWarning
        Walking more than 20° off the detected axis, a facing cue that contradicts the progression, or a
        progression that reverses.
    """
    hints = hints or {}
    arrays = {k: np.asarray(v, dtype=float) for k, v in markers.items()}
    for k, v in arrays.items():
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValidationError(f"marker {k!r} must be an (n, 3) array, got shape {v.shape}")
    ns = {v.shape[0] for v in arrays.values()}
    if len(ns) > 1:
        raise ValidationError(f"markers have different numbers of frames: {sorted(ns)}")
    n = ns.pop() if ns else 0
    evidence: dict[str, Any] = {}
    method: dict[str, str] = {}

    if hints.get("planar") and (vertical is None or forward is None):
        v_decl = str(hints.get("vertical_axis", "y"))
        f_decl = str(hints.get("forward_axis", "x"))
        why = (
            f"planar trial: the reader declared {f_decl.upper()} forward and {v_decl.upper()} up "
            "(markers have z = 0)"
        )
        frame = SagittalFrame.from_axes(
            vertical or v_decl,
            forward or f_decl,
            {"vertical": "given" if vertical else why, "forward": "given" if forward else why},
        )
        return _with_reversals(
            frame, arrays, n, pelvis, feet, upper, rate, hints, min_walking_speed, min_pass_s, evidence
        )

    roles = dict(roles or {})
    if roles:
        evidence["roles_from_marker_map"] = sorted(roles)
    pelvis = roles.pop("pelvis", pelvis)
    feet = roles.pop("feet", feet)
    upper = roles.pop("upper", upper)
    if roles:  # the facing cues' sub-groups must lie in their parent groups
        for k, parent in (("pelvis_anterior", pelvis), ("pelvis_posterior", pelvis), ("heel", feet), ("toe", feet)):
            if k in roles:
                parent = tuple(parent) + tuple(roles[k])
                if k.startswith("pelvis"):
                    pelvis = parent
                else:
                    feet = parent
    g = _groups(arrays, n, pelvis, feet, upper, roles)
    evidence["labels"] = {k: g.labels[k] for k in ("pelvis", "feet", "upper")}
    if vertical is not None:
        kv, sv = _parse_axis(vertical, "vertical")
        method["vertical"] = "given"
    else:
        found = _vertical_from_labels(g, evidence)
        if found is None:
            found = _vertical_from_cloud(g, hints, evidence)
        kv, sv, method["vertical"] = found
    pu = _plate_up(hints)
    if pu is not None:
        evidence["plate_up"] = _axis_name(*pu)
    horizontal = [k for k in range(3) if k != kv]

    rate_hz, rate_note = _rate(rate, hints)
    reversal_frames: list[int] = []
    if forward is not None:
        kf, sf = _parse_axis(forward, "forward")
        if kf == kv:
            raise ValidationError(
                f"forward axis {forward!r} must be perpendicular to the vertical axis {_axis_name(kv, sv)}"
            )
        method["forward"] = "given"
    else:
        kf, sf, method["forward"], reversal_frames = _forward(
            g, horizontal, rate_hz, rate_note, min_progression_m, min_walking_speed, min_pass_s, evidence
        )
    frame = SagittalFrame.from_axes(_axis_name(kv, sv), _axis_name(kf, sf), method)
    if forward is not None:
        return _with_reversals(
            frame, arrays, n, pelvis, feet, upper, rate, hints, min_walking_speed, min_pass_s, evidence
        )
    if reversal_frames:
        warnings.warn(
            f"the progression reverses at frame(s) {', '.join(map(str, reversal_frames))} (the subject "
            "turns around): analyse each pass separately",
            FrameWarning,
            stacklevel=2,
        )
    return SagittalFrame(
        R=frame.R,
        vertical_axis=frame.vertical_axis,
        forward_axis=frame.forward_axis,
        method=method,
        progression_reverses=bool(reversal_frames),
        reversal_frames=tuple(reversal_frames),
        evidence=evidence,
    )


def _rate(rate: float | None, hints: Mapping[str, Any]) -> tuple[float, str]:
    r = rate if rate is not None else hints.get("point_rate_Hz")
    if r is None or not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        if rate is not None:
            raise ValidationError(f"rate must be a positive number of Hz, got {rate!r}")
        return 100.0, " (frame rate unknown: 100 Hz assumed for the velocity thresholds)"
    return float(r), ""


def _forward(
    g: _Groups,
    horizontal: list[int],
    rate: float,
    rate_note: str,
    min_progression: float,
    min_speed: float,
    min_pass_s: float,
    evidence: dict,
) -> tuple[int, int, str, list[int]]:
    base = next((k for k in ("pelvis", "upper", "all") if g.arrays[k].shape[0]), "all")
    step = _mean_step(g.arrays[base])  # (n-1, 3) m/frame
    path = np.cumsum(step, axis=0) if step.size else np.zeros((1, 3))
    excursion = {k: float(np.ptp(path[:, k])) if path.size else 0.0 for k in horizontal}
    net = {k: float(path[-1, k]) if path.size else 0.0 for k in horizontal}
    evidence["progression_group"] = base
    evidence["net_displacement_m"] = {_AXES[k]: round(net[k], 4) for k in horizontal}
    evidence["excursion_m"] = {_AXES[k]: round(excursion[k], 4) for k in horizontal}
    who = f"{base} markers ({_short(g.labels[base])})" if base != "all" else "all markers (no pelvis labels)"
    facing = _facing(g, horizontal, evidence)

    kf = max(horizontal, key=lambda k: excursion[k])
    other = [k for k in horizontal if k != kf][0]
    reversal_frames: list[int] = []
    choice: tuple[int, str] | None = None
    if excursion[kf] >= min_progression:
        reversal_frames, runs = _reversals(step[:, kf], rate, min_speed, min_pass_s)
        if reversal_frames:
            a, b, s = max(runs, key=lambda r: r[1] - r[0])
            choice = (
                s,
                f"{who} move along {_axis_name(kf, s)} in the longest pass (frames {a}-{b}); the "
                f"progression reverses at frame(s) {', '.join(map(str, reversal_frames))}{rate_note}",
            )
        elif abs(net[kf]) >= min_progression:
            s = 1 if net[kf] > 0 else -1
            choice = (
                s,
                f"net displacement of {who}: {net[kf]:+.2f} m along {_AXES[kf]} "
                f"({net[other]:+.2f} m along {_AXES[other]})",
            )
            off = math.degrees(math.atan2(abs(net[other]), abs(net[kf])))
            evidence["progression_off_axis_deg"] = round(off, 2)
            if off > 20.0:
                warnings.warn(
                    f"the walk is {off:.0f}° off the lab's {_AXES[kf]} axis (net displacement "
                    f"{net[kf]:+.2f} m along {_AXES[kf]}, {net[other]:+.2f} m along {_AXES[other]}): "
                    "the sagittal projection foreshortens it",
                    FrameWarning,
                    stacklevel=3,
                )
    if choice is None:
        swing = _swing(g, horizontal, rate, evidence)
        if swing is not None:
            kf, s, text = swing
            choice = (
                s,
                text + rate_note + f"; net pelvis displacement {net[kf]:+.2f} m < {min_progression} m "
                "(treadmill or walking on the spot)",
            )
    if choice is None and facing:
        cue, kf, s, _ = facing[0]
        choice = (
            s,
            f"facing ({cue}); no progression (net displacement "
            f"{max(abs(x) for x in net.values()):.2f} m) and no swing",
        )
    if choice is None:
        raise DataQualityError(
            "cannot detect the direction of progression: net pelvis displacement "
            f"{ {_AXES[k]: round(net[k], 3) for k in horizontal} } m is below "
            f"{min_progression} m, no foot markers swing, and no labelled markers show which way "
            "the body faces; pass forward='+x' (or '-x', '+y', '-y')"
        )
    s, text = choice
    for cue, k, sign, mag in facing:
        if k == kf and sign != s:
            warnings.warn(
                f"the body faces {_axis_name(k, sign)} ({cue}) but the progression is "
                f"{_axis_name(kf, s)}: walking backward, or mislabelled markers?",
                FrameWarning,
                stacklevel=3,
            )
            evidence["facing_contradicts_progression"] = True
    return kf, s, text, reversal_frames


def _swing(g: _Groups, horizontal: list[int], rate: float, evidence: dict) -> tuple[int, int, str] | None:
    group = "feet" if g.arrays["feet"].shape[0] else "all"
    F = g.arrays[group]
    if F.shape[0] == 0 or F.shape[1] < 3:
        return None
    v = np.diff(F, axis=1) * rate  # (m, n-1, 3) m/s
    if g.arrays["pelvis"].shape[0]:
        v = v - _mean_step(g.arrays["pelvis"])[None] * rate
    best = None
    for k in horizontal:
        vk = v[..., k][np.isfinite(v[..., k])]
        if vk.size < 10:
            continue
        p95 = float(np.quantile(np.abs(vk), 0.95))
        top = vk[np.abs(vk) >= np.quantile(np.abs(vk), 0.85)]
        m = float(top.mean())
        evidence.setdefault("swing_velocity", {})[_AXES[k]] = {
            "p95_abs_m_s": round(p95, 4),
            "mean_fastest15pct_m_s": round(m, 4),
        }
        if best is None or p95 > best[1]:
            best = (k, p95, m)
    if best is None:
        return None
    k, p95, m = best
    if p95 < 0.3 or abs(m) < 0.3 * p95:
        return None
    s = 1 if m > 0 else -1
    who = f"foot markers ({_short(g.labels['feet'])})" if group == "feet" else "all markers (no foot labels)"
    return (
        k,
        s,
        (
            f"swing velocity: the fastest 15 % of {who} velocities relative to the pelvis average "
            f"{m:+.2f} m/s along {_AXES[k]} (95th percentile of |v| {p95:.2f} m/s)"
        ),
    )


def _with_reversals(
    frame: SagittalFrame, arrays, n, pelvis, feet, upper, rate, hints, min_speed, min_pass_s, evidence
) -> SagittalFrame:
    """Reversal check along an already known forward axis (overrides, planar trials)."""
    g = _groups(arrays, n, pelvis, feet, upper)
    base = next((k for k in ("pelvis", "upper", "all") if g.arrays[k].shape[0]), "all")
    step = _mean_step(g.arrays[base])
    frames: list[int] = []
    if step.size:
        fwd = frame.to_world(step)[:, 0]
        if np.ptp(np.cumsum(fwd)) > 0:
            frames, _ = _reversals(fwd, _rate(rate, hints)[0], min_speed, min_pass_s)
    if frames:
        warnings.warn(
            f"the progression reverses at frame(s) {', '.join(map(str, frames))} (the subject turns "
            "around): analyse each pass separately",
            FrameWarning,
            stacklevel=3,
        )
    return SagittalFrame(
        R=frame.R,
        vertical_axis=frame.vertical_axis,
        forward_axis=frame.forward_axis,
        method=frame.method,
        progression_reverses=bool(frames),
        reversal_frames=tuple(frames),
        evidence=evidence,
    )


def sagittal_frame_of(trial: Any, **kw: Any) -> SagittalFrame:
    """:func:`detect_sagittal_frame` on a :class:`~mocap_id.io.trial.Trial` (its markers, metadata as hints
    and frame rate); keyword arguments are passed on."""
    kw.setdefault("hints", getattr(trial, "metadata", None))
    rate = getattr(trial, "rate", None)
    if "rate" not in kw and isinstance(rate, float) and math.isfinite(rate) and rate > 0:
        kw["rate"] = rate
    return detect_sagittal_frame(trial.markers, **kw)
