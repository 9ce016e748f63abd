"""Analysis settings: :class:`AnalysisSettings` (re-exported by :mod:`mocap_id.app.pipeline`), and reading them from
a TOML file (``mocap-id analyze --settings F``) whose keys are its fields, e.g.::

    derivative = "butterworth"   # window | butterworth | savgol
    cutoff_hz = 6.0
    marker_map = "plugin_gait"
    plate_threshold_N = "fitted"  # or a number in N for every plate
    vertical = "+z"              # optional overrides of the detected lab axes

A plain dataclass with no numerical imports, so that a batch's main process (which only hands the settings to
its workers) does not load scipy and pinocchio.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from mocap_id._validate import reject_unknown
from mocap_id.errors import ValidationError
from mocap_id.io.toml import read_toml
from mocap_id.kinematics.defaults import (
    DERIVATIVE_DEFAULTS,
    DERIVATIVE_METHODS,
    FITTED,
    MAX_GAP_FRAMES,
)

#: Choices of ``ground_reactions_off_plates`` (the first is the default).
GROUND_REACTIONS_OFF_PLATES = ("estimate", "contact_constraints")
#: Choices of ``legs`` (``--legs``): both legs, or the right or the left one only.
LEGS = ("both", "r", "l")


@dataclass(frozen=True)
class AnalysisSettings:
    """How a trial is analyzed (every value lands in the result's metadata).

    Attributes
    ----------
    derivative : {"window", "butterworth", "savgol"}
        "window": the paper's central differences with accelerations averaged over ``window_s`` (default);
        "butterworth": zero-lag 2nd order run both ways, Winter-corrected, ``cutoff_hz``;
        "savgol": Savitzky–Golay over ``savgol_window_s`` with ``savgol_order``.
    window_s, cutoff_hz : float or "fitted"
        s and Hz. ``"fitted"`` (default): fitted to the trial by Winter's residual analysis (docs/FORMATS.md
        §Defaults "derivatives"); a number is used as given (``window_s = 0.05`` is the paper's fixed window).
    savgol_window_s, savgol_order : float, int
    plate_threshold_N : float or "fitted"
        N, vertical load below which a plate is unloaded. ``"fitted"`` (default): each plate's own, a multiple of
        its unloaded noise (docs/FORMATS.md §Defaults "plate threshold"); a number is used for every plate
        (``20.0`` is the usual fixed value).
    max_gap : int
        Longest marker gap (frames) that is interpolated; longer gaps are refused.
    marker_map : str or None
        Shipped map name (:func:`mocap_id.io.maps.shipped_marker_maps`) or a TOML path. None (default): the
        shipped map whose labels the trial has (:func:`mocap_id.io.maps.choose_marker_map`), else "plugin_gait" for
        an able-bodied subject, "plugin_gait_prosthesis" (its labels plus socket and prosthesis markers) for an
        amputee, since "plugin_gait" has no socket landmarks.
    vertical, forward : str or None
        Overrides of the detected lab axes, e.g. "+z", "-x".
    event_precedence : tuple of str
        Which event sources win: "file", "plate", "kinematics".
    kinematic_events : {"zeni", "velocity"}
    lengths_from_markers : bool
        Take segment lengths from the trial's own landmarks when no static trial is given
        (docs/FORMATS.md §Defaults).
    channel_map : str or None
        TOML file renaming the docs/FORMATS.md §Sensor channels for this lab.
    ground_reactions_off_plates : {"estimate", "contact_constraints"}
        How a foot in stance that no plate measures gets its ground reaction (docs/FORMATS.md §Settings):
        "estimate" (default) — heel and toe forces, pushing and inside the friction cone, fitted to the
        whole-body dynamics (mocap_id.dynamics.ground_estimate); "contact_constraints" — the paper's two-sided
        flat-foot constraint solve, exact for model-consistent (simulated) trials.
    trial_timeout_s : float
        ``mocap-id batch`` only: wall time, s, after which a trial still running is stopped (its worker process
        killed and replaced) and recorded as failed (``TrialTimeout``). Generous by default (600 s; a trial
        of a few thousand frames takes seconds), so that only a hung trial reaches it. Not part of the resume key:
        it never changes a result.
    treadmill_speed_m_s : float or None
        m/s, belt speed of a trial detected as treadmill: lengths and speeds add the belt's travel. None
        (default): on a treadmill they are not applicable (NaN); overground trials ignore it.
    legs : {"both", "r", "l"}
        Legs with markers (``mocap-id analyze --legs``). One leg (a hip–knee–ankle–toe trial): only the
        equivalent subsystem of that leg can be analyzed (the full system needs both legs and the trunk), so the
        analysis is the prosthesis-only one, with the (virtual) socket on that leg.
    filter_ground_reactions : bool
        True (default): the plates' loads, resampled to the marker rate, are filtered exactly like the
        kinematics (consistent filtering: an impact is smoothed in both or in neither). False: resampled only, as
        OpenSim's InverseDynamicsTool does (it low-passes the coordinates, not the external loads); used to
        reproduce OpenSim's moments (docs/VALIDATION.md).
    """

    derivative: str = DERIVATIVE_METHODS[0]
    window_s: float | str = FITTED
    cutoff_hz: float | str = FITTED
    savgol_window_s: float = DERIVATIVE_DEFAULTS["savgol"]["savgol_window_s"]
    savgol_order: int = DERIVATIVE_DEFAULTS["savgol"]["savgol_order"]
    plate_threshold_N: float | str = FITTED
    max_gap: int = MAX_GAP_FRAMES
    marker_map: str | None = None
    vertical: str | None = None
    forward: str | None = None
    event_precedence: tuple[str, ...] = ("file", "plate", "kinematics")
    kinematic_events: str = "zeni"
    lengths_from_markers: bool = True
    channel_map: str | None = None
    ground_reactions_off_plates: str = "estimate"
    trial_timeout_s: float = 600.0
    treadmill_speed_m_s: float | None = None
    legs: str = "both"
    filter_ground_reactions: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.filter_ground_reactions, bool):
            raise ValidationError("settings: filter_ground_reactions must be true or false, got "
                                  f"{self.filter_ground_reactions!r}")
        if self.legs not in LEGS:
            raise ValidationError(f"settings: legs must be one of {', '.join(LEGS)}; got {self.legs!r}")
        if self.derivative not in DERIVATIVE_METHODS:
            raise ValidationError(f"settings: derivative must be one of {', '.join(DERIVATIVE_METHODS)}; "
                                  f"got {self.derivative!r}")
        for k in ("window_s", "cutoff_hz", "savgol_window_s", "plate_threshold_N", "trial_timeout_s"):
            v = getattr(self, k)
            fittable = k in ("window_s", "cutoff_hz", "plate_threshold_N")
            if fittable and v == FITTED:
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                alt = ' or "fitted"' if fittable else ""
                raise ValidationError(f"settings: {k} must be a positive number{alt}, got {v!r}")
        v = self.treadmill_speed_m_s
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValidationError(f"settings: treadmill_speed_m_s must be a number >= 0 m/s, got {v!r}")
        if not (isinstance(self.max_gap, int) and self.max_gap >= 0):
            raise ValidationError(f"settings: max_gap must be a non-negative integer, got {self.max_gap!r}")
        if self.ground_reactions_off_plates not in GROUND_REACTIONS_OFF_PLATES:
            raise ValidationError("settings: ground_reactions_off_plates must be one of "
                                  f"{', '.join(GROUND_REACTIONS_OFF_PLATES)}; got {self.ground_reactions_off_plates!r}")
        bad = set(self.event_precedence) - {"file", "plate", "kinematics"}
        if bad:
            raise ValidationError(f"settings: unknown event source(s) {sorted(bad)} in event_precedence")

    def derivative_options(self) -> dict[str, Any]:
        """The chosen derivative method's options, by the names the settings and the method share (the
        settings fields that are not options of the method, such as ``order``, keep the method's default)."""
        return {k: getattr(self, k) for k in DERIVATIVE_DEFAULTS[self.derivative] if hasattr(self, k)}

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (TOML-ready) of the fields."""
        d = asdict(self)
        d["event_precedence"] = list(self.event_precedence)
        return d


def settings_from_mapping(d: Mapping[str, Any], source: str = "mapping", base: Any = None):
    """The :class:`AnalysisSettings` of a mapping of its fields, over ``base`` (else the defaults); a
    ``.toml`` marker map is resolved relative to ``source``'s folder."""
    names = {f.name for f in fields(AnalysisSettings)}
    reject_unknown(d, names, source)
    kw = dict(d)
    if "event_precedence" in kw:
        kw["event_precedence"] = tuple(kw["event_precedence"])
    if "marker_map" in kw and (str(kw["marker_map"]).endswith(".toml")):
        kw["marker_map"] = str((Path(source).parent / kw["marker_map"]).resolve())
    try:
        from dataclasses import replace

        return replace(base, **kw) if base is not None else AnalysisSettings(**kw)
    except TypeError as exc:
        raise ValidationError(f"{source}: {exc}") from None


def load_settings(path: str | Path | None, base: Any = None):
    """Read settings from TOML; ``None`` gives the defaults (or ``base``)."""
    if path is None:
        return base or AnalysisSettings()
    return settings_from_mapping(read_toml(path, "settings"), source=str(path), base=base)
