"""From a motion-capture trial to torques both ways: ``analyze_trial(trial, subject, prosthesis, settings)``.

Steps (docs/THEORY.md §Pipeline), each recorded in the result's metadata:

1. **Sagittal frame**: detect the lab's vertical axis and direction of progression (or take the overrides).
2. **Landmarks** from the marker map — given, or the shipped map whose labels the trial has — (gaps ≤ ``max_gap``
   frames interpolated with a warning), trimmed to the frames where every needed marker is seen; a map's cluster
   landmarks are located on the static trial and rebuilt in every frame (``marker_route``).
3. **Segment lengths**: the subject file's, else from a static trial when given, else from the trial's own
   landmarks (mean distances), else height fractions (docs/FORMATS.md §Defaults); then the models are built.
4. **Joint coordinates** q in the model's order and docs/NOTATION.md signs (per-segment angles, or the map's
   planar global IK); **derivatives** on the real time
   stamps (default: the paper's 0.05 s window-averaged accelerations).
5. **Ground reactions**: plates projected to the sagittal plane, assigned to the feet (COP near the sole,
   20 N threshold), resampled to the marker rate (impulse-conserving block averages) and then filtered exactly
   like the kinematics (consistent filtering prevents spiky moments at heel strike).
6. **Events** (file > plates > kinematics), strides, per-frame domains.
7. **Inverse dynamics**: the full system with the measured ground reactions, and contact constraints for a foot
   that is in stance with no plate under it (double support without plates: weighted minimum norm); the
   equivalent subsystem fed the full system's socket kinematics and F_f (the equivalence, exact); where the trial
   has a load cell, the subsystem again fed the *measured* F_f (a consistency check, never exact).
8. **Spatiotemporal parameters**, intact-vs-prosthetic symmetry, strides normalized to 0–100 %.

``analyze_prosthesis`` is the prosthesis-only analysis: socket kinematics from socket markers plus the
prosthesis GRF or a load cell, no human model — what a prosthesis with on-board sensors sees.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mocap_id._version import __version__
from mocap_id.app import marker_route as route
from mocap_id.app.opensim_input import assign_loads, ik_coordinate_map, is_ik_file
from mocap_id.app.result import SCHEMA_VERSION, AnalysisResult, ProsthesisResult
from mocap_id.app.validity import frame_status_counts, frame_validity, warn_invalid
from mocap_id.dynamics.inverse import PlanarWrench, SubsystemID, equivalence, subsystem_id
from mocap_id.errors import DataQualityError, MissingFieldError, ValidationError
from mocap_id.io.definitions import resolve_prosthesis, resolve_subject
from mocap_id.io.settings import AnalysisSettings
from mocap_id.io.trial import Trial
from mocap_id.kinematics import markers
from mocap_id.kinematics.coordinates import coordinates_from_landmarks, segment_lengths_from_static
from mocap_id.kinematics.defaults import DERIVATIVE_DEFAULTS, PLATE_DEFAULTS
from mocap_id.kinematics.derivatives import differentiate, smooth_like
from mocap_id.kinematics.events import (
    events_from_kinematics,
    events_from_plates,
    map_file_events,
    merge_events,
)
from mocap_id.kinematics.frame import SagittalFrame, detect_sagittal_frame
from mocap_id.kinematics.gait_cycles import domains, spatiotemporal, strides
from mocap_id.kinematics.plates import FootLandmarks, PlateSignal, bin_index, block_edges
from mocap_id.kinematics.residual_analysis import fitted_derivative_options
from mocap_id.model.build import SystemModels, build_models
from mocap_id.model.prosthesis import Prosthesis
from mocap_id.model.subject import Subject

LOAD_CELL_CHANNELS = ("SOCKET_FX", "SOCKET_FY", "SOCKET_MZ")


# ---------------------------------------------------------------------------------------------------------------


def _needed_landmarks(subj: Subject, legs: tuple[str, ...]) -> list[str]:
    names = ["shoulder"]
    for s in legs:
        names += [f"hip_{s}", f"knee_{s}", f"ankle_{s}", f"heel_{s}", f"toe_{s}"]
    if subj.is_amputee:
        s = "r" if subj.side == "right" else "l"
        names = [n for n in names if n not in (f"knee_{s}", f"ankle_{s}", f"heel_{s}", f"toe_{s}")]
        names += [f"socket_{s}", f"socket_axis_{s}", f"pknee_{s}", f"pankle_{s}", f"pheel_{s}", f"ptoe_{s}"]
    return names


def _lengths(landmarks: Mapping[str, np.ndarray], subj: Subject) -> dict[str, float]:
    """Segment lengths from (static or dynamic) landmarks, for the intact legs."""
    try:
        return dict(segment_lengths_from_static(landmarks))
    except (MissingFieldError, DataQualityError, ValidationError):
        return {}


def foot_near_floor(foot: FootLandmarks, margin_m: float = 0.05) -> np.ndarray:
    """Frames in which the lower of heel and toe is within ``margin_m`` of its lowest height in the trial."""
    low = np.minimum(foot.heel[:, 1], foot.toe[:, 1])
    return low <= np.nanmin(low) + margin_m


def _unwrap_angles(q: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    q = q.copy()
    for i, n in enumerate(names):
        if not n.endswith(("_x", "_y")):
            q[:, i] = np.unwrap(q[:, i])
    return q


def _differentiate_trial(time: np.ndarray, q: np.ndarray, settings):
    """:func:`differentiate` with the settings' options, ``"fitted"`` ones fitted to this trial's coordinates
    (Winter's residual analysis; docs/FORMATS.md §Defaults "derivatives"), the fit recorded in the settings."""
    opts, fit = fitted_derivative_options(time, q, settings.derivative, settings.derivative_options())
    derivatives = differentiate(time, q, method=settings.derivative, **opts)
    if fit is not None:
        derivatives.settings["fitted"] = fit
    else:
        derivatives.settings["fitted"] = "no: the value given in the settings"
    return derivatives


def _options_used(deriv_settings: Mapping[str, Any]) -> dict[str, Any]:
    """The options (numbers) a trial's kinematics were differentiated with, from their recorded settings."""
    return {k: deriv_settings[k] for k in DERIVATIVE_DEFAULTS[deriv_settings["method"]] if k in deriv_settings}


def _cop_threshold(settings: AnalysisSettings) -> float:
    """N: below this a filtered marker-rate load is given at the origin, not at a COP (the explicit plate
    threshold, else the fixed level of docs/FORMATS.md §Defaults: a fitted threshold of a few N suits the
    analog contact detection, not the COP of a smoothed load)."""
    v = settings.plate_threshold_N
    return float(v) if isinstance(v, (int, float)) else float(PLATE_DEFAULTS["cop_threshold_N"])


def _sagittal_plates(trial: Trial, frame: SagittalFrame) -> list[PlateSignal]:
    out = []
    for p in trial.force_plates:
        F = frame.to_world(p.force)
        P = frame.to_world(p.cop)
        M = frame.to_world(p.free_moment)
        # The free moment of a level plate is about the vertical axis: it has no sagittal (z) component.
        out.append(PlateSignal(name=p.name, time=p.time, force=F[:, :2], cop=P[:, :2], moment=M[:, 2]))
    return out


#: Fraction of the vertical ground-reaction peak the smoothing may remove before a warning (impacts).
_PEAK_LOSS_WARN = 0.10


def _warn_if_peak_smoothed(t: np.ndarray, fy: np.ndarray, fy_smoothed: np.ndarray,
                           settings: Mapping[str, Any]) -> None:
    """Warn, with the numbers, when the filter removes more than 10 % of a foot's vertical peak (an impact the
    kinematics' filter cannot follow; docs/FORMATS.md §Defaults "derivatives")."""
    if fy.size == 0 or not np.isfinite(fy).any():
        return
    k = int(np.nanargmax(fy))
    peak, kept = float(fy[k]), float(np.nanmax(fy_smoothed))
    if peak > 0 and (peak - kept) > _PEAK_LOSS_WARN * peak:
        what = ", ".join(f"{n} = {settings[n]:.4g}" for n in ("window_s", "cutoff_hz", "savgol_window_s")
                         if isinstance(settings.get(n), (int, float)))
        warnings.warn(f"the {settings.get('method')} filter ({what}) lowers a foot's vertical ground-reaction "
                      f"peak from {peak:.0f} N (t = {t[k]:.3f} s, at the marker rate) to {kept:.0f} N "
                      f"({100 * (peak - kept) / peak:.0f} % removed): the kinetics near that impact are "
                      "smoothed alike; a shorter window or higher cut-off keeps more of it", stacklevel=3)


def _filter_load(t: np.ndarray, w: PlanarWrench, settings: Mapping[str, Any], threshold_N: float,
                 smooth: bool = True) -> PlanarWrench:
    """Filter a foot's marker-rate load exactly like the kinematics, keeping all of it.

    Force and moment about the world origin are smoothed (both are continuous through contact on and off). The
    smoothed load is kept wherever it is non-zero — also in the frames just before a strike and after a
    foot-off into which the filter spreads it — because cutting it there would undo the consistent filtering
    (the kinematics are smoothed through the impact too). Where the smoothed vertical force exceeds
    ``threshold_N`` the wrench is expressed at its COP on the sole line (zero free moment); below it the same
    wrench is given at the world origin with its moment (a COP of a tiny force is ill-conditioned).
    ``smooth=False`` (settings ``filter_ground_reactions = false``) keeps the marker-rate load as it is, as
    OpenSim's inverse dynamics does (it filters the coordinates only).
    """
    has = np.isfinite(w.point).all(axis=1)
    F = np.where(has[:, None], np.nan_to_num(w.force), 0.0)
    P = np.where(has[:, None], np.nan_to_num(w.point), 0.0)
    Mo = np.where(has, np.nan_to_num(w.moment) + P[:, 0] * F[:, 1] - P[:, 1] * F[:, 0], 0.0)
    y_surface = float(np.median(w.point[has, 1])) if has.any() else 0.0
    if smooth:
        Fs = smooth_like(t, F, settings).values
        Ms = smooth_like(t, Mo, settings).values
        _warn_if_peak_smoothed(t, F[:, 1], Fs[:, 1], settings)
    else:
        Fs, Ms = F.copy(), Mo.copy()
    cop_ok = Fs[:, 1] > threshold_N
    point = np.zeros((t.size, 2))
    moment = Ms.copy()
    # moment about the origin of a force at (x, y_s) with zero free moment: Mo = x Fy − y_s Fx
    point[cop_ok, 0] = (Ms[cop_ok] + y_surface * Fs[cop_ok, 0]) / Fs[cop_ok, 1]
    point[cop_ok, 1] = y_surface
    moment[cop_ok] = 0.0
    none = np.abs(Fs).sum(axis=1) + np.abs(Ms) == 0.0
    point[none] = np.nan
    return PlanarWrench(Fs, point, moment)


def _without(w: PlanarWrench, frames: np.ndarray) -> PlanarWrench:
    """The load with ``frames`` removed (set unloaded): a plate shared by both feet gives no per-foot split."""
    keep = ~frames
    return PlanarWrench(w.force * keep[:, None], np.where(keep[:, None], w.point, np.nan), w.moment * keep)


@dataclass(frozen=True)
class _Prepared:
    """The shared front half of the analyses: kinematics, loads, events (internal)."""

    subject: Subject
    prosthesis: Prosthesis | None
    models: SystemModels
    settings: AnalysisSettings
    frame: SagittalFrame
    frames: slice
    time: np.ndarray
    landmarks: Mapping[str, np.ndarray]
    coords: Any
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    deriv_settings: Mapping[str, Any]
    feet: Mapping[str, Any]
    foot_loads: Any
    grf: Mapping[str, PlanarWrench]
    events: Any
    domains: Any
    legs: tuple[str, ...]
    marker_map: Any
    length_source: str
    map_details: Mapping[str, Any]


def _plate_loads(source: Trial, frame: SagittalFrame, feet: Mapping[str, FootLandmarks], time: np.ndarray,
                 deriv_settings: Mapping[str, Any], settings: AnalysisSettings, legs: tuple[str, ...]):
    """The plates of ``source`` assigned to the feet (:func:`~mocap_id.app.opensim_input.assign_loads`) and each
    foot's plate load at the marker frames ``time`` (s), filtered like the kinematics unless the settings say not.

    Returns
    -------
    tuple
        (FootLoads or None without plates, dict side → PlanarWrench; empty without plates).
    """
    plates = _sagittal_plates(source, frame)
    if not plates:
        return None, {}
    foot_loads = assign_loads(plates, feet, time, settings, source.metadata)
    grf = {s: _filter_load(time, _without(foot_loads.loads[s], foot_loads.shared), deriv_settings,
                           _cop_threshold(settings), settings.filter_ground_reactions) for s in legs}
    return foot_loads, grf


def _subject_lengths(subj: Subject) -> dict[str, float]:
    """The lengths the subject file gives, m: [segment_lengths] and the absolute segments' length_m."""
    return {**dict(subj.segment_lengths), **{k: sv.length_m for k, sv in subj.segments.items()}}


def _prepare(trial: Trial, subject, prosthesis, settings, static: Trial | None,
             legs: tuple[str, ...] = ("l", "r")) -> _Prepared:
    settings = settings or AnalysisSettings()
    subj = resolve_subject(subject)
    pros = resolve_prosthesis(subj, prosthesis)
    src = trial.source
    if not trial.markers:
        raise MissingFieldError(f"trial '{src}' has no marker (point) data: kinematics cannot be computed "
                                "(a file of rotations or analogs only?)")
    if trial.n_frames < 5:
        raise DataQualityError(f"trial '{src}' has {trial.n_frames} frame(s); at least 5 are needed to "
                               "differentiate")
    needed = _needed_landmarks(subj, legs)
    one_leg_optional = {"shoulder"} if len(legs) == 1 else set()  # one leg: a trunk marker is optional
    mmap, map_choice = route.select_marker_map(trial, settings.marker_map,
                                               [n for n in needed if n not in one_leg_optional], subj.is_amputee)
    needed = [n for n in needed if n not in one_leg_optional or n in mmap.landmarks]
    lacking = [n for n in needed if n not in mmap.landmarks]
    if lacking:
        what = ("the socket and prosthesis landmarks of an amputee subject" if subj.is_amputee
                else "the landmarks of the model")
        legs_here = sorted({n[-1] for n in mmap.landmarks if n[-2:] in ("_l", "_r")})
        if not subj.is_amputee and len(legs) == 2 and len(legs_here) == 1:
            hint = (f"The map has one leg ({legs_here[0]}): analyze it with --legs {legs_here[0]} (the subsystem "
                    "below the subject's virtual socket on that leg)")
        elif subj.is_amputee:
            hint = ("For an able-bodied trial give a subject with side = \"none\" (--subject); for a "
                    "human-prosthesis trial give a marker map that places the socket and prosthesis markers "
                    "(--markers FILE.toml)")
        else:
            hint = "Give a marker map that places them (--markers FILE.toml), or --legs r|l for a one-leg trial"
        raise MissingFieldError(
            f"marker map '{mmap.name}' ({mmap.source}) does not define {what}: {', '.join(lacking)}. {hint}")
    rate = trial.rate
    # Resolve the map first (a missing marker is the clearest error), and keep the frames where every needed
    # marker is seen (markers often appear late and vanish early in a volume).
    try:
        frames = markers.usable_frames(trial.markers, mmap, names=needed)
    except MissingFieldError as err:
        exc = err
        if "tried" in map_choice and map_choice["map"] == mmap.name and "no shipped map" in map_choice["why"]:
            exc = MissingFieldError(route.no_match_message(trial, map_choice))
        if subj.is_amputee and any(n.startswith("socket") for n in needed):
            raise MissingFieldError(f"{exc}. The subject is an amputee (its socket and prosthesis markers are "
                                    "needed); for an able-bodied trial give a subject with side = \"none\" "
                                    "(--subject)") from None
        raise exc from None
    roles = mmap.role_labels()
    frame = detect_sagittal_frame(trial.markers, vertical=settings.vertical, forward=settings.forward,
                                  hints=trial.metadata, rate=rate, roles=roles)
    if frame.progression_reverses:
        warnings.warn(f"trial '{src}': the walking direction reverses (frames {list(frame.reversal_frames)}); "
                      "the sagittal frame fits one direction only: analyze each pass separately", stacklevel=3)
    time = np.asarray(trial.time[frames], float)
    if time.size < 5:
        raise DataQualityError(f"trial '{src}': only {time.size} frame(s) have every marker the model needs "
                               f"({', '.join(mmap.marker_names(needed))})")
    markers_in_frames = {k: np.asarray(v)[frames] for k, v in trial.markers.items()}
    sframe = route.static_frame(static, frame, roles) if static is not None else None
    cal = route.calibration(markers_in_frames, static, mmap, needed, frame, sframe)
    landmarks = markers.landmarks(markers_in_frames, mmap, names=needed, frame=frame, max_gap=settings.max_gap,
                                  rate=rate, source=src, calibration=cal)

    # segment lengths: subject file > static trial > this trial's markers > height fractions (docs/FORMATS.md
    # §Defaults)
    measured: dict[str, float] = {}
    measured_from = "no marker lengths"
    if static is not None:
        static_lms = route.static_landmarks(static, mmap, needed, sframe, cal, settings.max_gap)
        measured, measured_from = _lengths(static_lms, subj), f"static trial {static.source}"
    elif settings.lengths_from_markers:
        measured, measured_from = _lengths(landmarks, subj), "this trial's markers (mean landmark distances)"
    # absolute segment parameters carry their own lengths, like [segment_lengths]
    measured = {k: v for k, v in measured.items() if k in route.MEASURED_LENGTHS and k not in subj.segments}
    if subj.is_amputee:  # the amputated side's geometry comes from the prosthesis file
        measured.pop("shank", None)
    length_source = route.length_source(measured, measured_from, _subject_lengths(subj))
    if measured:
        subj = replace(subj, segment_lengths={**measured, **dict(subj.segment_lengths)})
    models = build_models(subj, pros)
    joint_coordinates = coordinates_from_landmarks(landmarks, models.full, legs=legs,
                                                   foot_offset=dict(mmap.foot_offset), source=src)
    kin_method = {"method": "segment_angles", "why": "each segment's angle from two of its landmarks"}
    if mmap.kinematics == "global_ik":
        if subj.is_amputee or len(legs) != 2:
            kin_method["why"] = ("the map asks for global IK, which covers two human legs only: per-segment angles "
                                 "used")
        else:
            joint_coordinates, kin_method = route.global_ik(
                models.full, joint_coordinates, markers_in_frames, frame, static,
                static_lms if static is not None else None, sframe, mmap, legs, settings.max_gap)
    names = models.full.names
    if len(legs) == 2:
        q = _unwrap_angles(np.asarray(joint_coordinates.q, float), names)
    else:  # single leg: only the subsystem coordinates exist
        q = _unwrap_angles(np.asarray(joint_coordinates.subsystem_q, float),
                           tuple(joint_coordinates.subsystem_names))
    derivatives = _differentiate_trial(time, q, settings)
    q, v, a = (np.asarray(derivatives.position), np.asarray(derivatives.velocity),
               np.asarray(derivatives.acceleration))
    time = np.asarray(derivatives.time)  # the nominal rate's exact stamps if the file's are them rounded

    side = models.side
    amp = subj.is_amputee

    def foot_landmark(kind: str, s: str) -> np.ndarray:
        return landmarks[f"p{kind}_{s}" if amp and s == side else f"{kind}_{s}"][:, :2]

    feet = {s: FootLandmarks(heel=foot_landmark("heel", s), toe=foot_landmark("toe", s), ankle=None) for s in legs}
    foot_loads, grf = _plate_loads(trial, frame, feet, time, derivatives.settings, settings, legs)
    sets = []
    if "file" in settings.event_precedence and trial.events:
        sets.append(map_file_events(trial.events))
    if "plate" in settings.event_precedence and foot_loads is not None:
        sets.append(events_from_plates(foot_loads))
    hip = landmarks.get(f"hip_{side}", landmarks.get(f"hip_{legs[0]}"))
    if "kinematics" in settings.event_precedence:
        sets.append(events_from_kinematics(time, feet, hip[:, 0], method=settings.kinematic_events))
    events = merge_events(*sets, precedence=settings.event_precedence)
    dom = domains(time, events, side) if len(legs) == 2 else None
    return _Prepared(subject=subj, prosthesis=pros, models=models, settings=settings, frame=frame, frames=frames,
                     time=time, landmarks=landmarks, coords=joint_coordinates, q=q, v=v, a=a,
                     deriv_settings=dict(derivatives.settings), feet=feet, foot_loads=foot_loads, grf=grf,
                     events=events, domains=dom, legs=legs, marker_map=mmap, length_source=length_source,
                     map_details={"choice": map_choice, "calibration": route.calibration_metadata(cal),
                                  "kinematics": kin_method})


def _feet_from_q(models: SystemModels, q: np.ndarray, legs: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Heel and toe of each foot (n, 2) by forward kinematics of the model."""
    from mocap_id.dynamics.planar import forward_kinematics

    z = np.zeros_like(q)
    kin = forward_kinematics(models.full.tree, q, z, z)
    out = {}
    for s in legs:
        for k in ("heel", "toe"):
            out[f"{k}_{s}"] = kin.point(*models.full.tree.frames[f"foot_{s}_{k}"])
    out[f"hip_{models.side}"] = kin.origin(models.full.index["base_rz"])
    return out


def _prepare_ik(coords_trial: Trial, grf_trial: Trial | None, subject, prosthesis, settings,
                coordinate_map: str, legs: tuple[str, ...] = ("l", "r")) -> _Prepared:
    """The front half from OpenSim IK coordinates (already SI and renamed by ``read_mot``) and a GRF file:
    OpenSim's ground frame is taken as the lab frame (x forward, y up unless the settings override it)."""
    from mocap_id.kinematics.ik import coordinates_from_ik

    settings = settings or AnalysisSettings()
    subj = resolve_subject(subject)
    pros = resolve_prosthesis(subj, prosthesis)
    src = coords_trial.source
    if coords_trial.n_frames < 5:
        raise DataQualityError(f"IK file '{src}' has {coords_trial.n_frames} frame(s); at least 5 are needed")
    models = build_models(subj, pros)
    family = coordinate_map if coordinate_map in ("opensim_gait2392", "opensim_rajagopal") else "opensim_gait2392"
    osim = dict(subj.opensim)
    if "hip_offset_m" in osim:  # a subject from a scaled .osim: its own hip centre and segment axes
        offset, note = tuple(osim["hip_offset_m"]), f"the scaled model's ({osim.get('model_file', '.osim')})"
        axes = dict(osim.get("axis_offsets_rad", {}))
    else:
        from mocap_id.kinematics.ik import scaled_hip_offset

        offset, note = scaled_hip_offset(family, subj.height_m)
        axes = {}
    joint_coordinates = coordinates_from_ik(dict(coords_trial.coordinates), models.full, hip_offset_m=offset,
                                            legs=legs, source=src, axis_offsets=axes, hip_offset_note=note)
    time = np.asarray(coords_trial.time, float)
    names = models.full.names
    q = _unwrap_angles(np.asarray(joint_coordinates.q, float), names)
    derivatives = _differentiate_trial(time, q, settings)
    q, v, a = (np.asarray(derivatives.position), np.asarray(derivatives.velocity),
               np.asarray(derivatives.acceleration))
    time = np.asarray(derivatives.time)  # the nominal rate's exact stamps if the file's are them rounded
    frame = SagittalFrame.from_axes(vertical=settings.vertical or "+y", forward=settings.forward or "+x",
                                    method={"vertical": "OpenSim ground frame (y up) or the settings override",
                                            "forward": "OpenSim ground frame (x forward) or the settings override"})
    landmarks = _feet_from_q(models, q, legs)
    feet = {s: FootLandmarks(heel=landmarks[f"heel_{s}"], toe=landmarks[f"toe_{s}"], ankle=None) for s in legs}
    foot_loads, grf = None, {}
    if grf_trial is not None and grf_trial.force_plates:
        foot_loads, grf = _plate_loads(grf_trial, frame, feet, time, derivatives.settings, settings, legs)
    sets = []
    if "plate" in settings.event_precedence and foot_loads is not None:
        sets.append(events_from_plates(foot_loads))
    if "kinematics" in settings.event_precedence:
        sets.append(events_from_kinematics(time, feet, landmarks[f"hip_{models.side}"][:, 0],
                                           method=settings.kinematic_events))
    events = merge_events(*sets, precedence=settings.event_precedence)
    dom = domains(time, events, models.side)

    class _NoMap:  # IK input has no marker map
        name, source = "none (OpenSim IK coordinates)", coordinate_map

        @staticmethod
        def describe():
            return {}

    return _Prepared(subject=subj, prosthesis=pros, models=models, settings=settings, frame=frame,
                     frames=slice(0, time.size), time=time, landmarks=landmarks, coords=joint_coordinates, q=q, v=v,
                     a=a, deriv_settings=dict(derivatives.settings), feet=feet, foot_loads=foot_loads, grf=grf,
                     events=events, domains=dom, legs=legs, marker_map=_NoMap(),
                     length_source=("the OpenSim model's joint locations" if subj.opensim else
                                    route.length_source({}, "", _subject_lengths(subj))
                                    + " (an IK file carries no segment lengths)"), map_details={})


def analyze_ik(ik_path: str | Path, grf_path: str | Path | None = None, subject=None, prosthesis=None,
               settings: AnalysisSettings | None = None, *,
               coordinate_map: str = "opensim_gait2392", loads: str | Path | None = None,
               time_range: tuple[float, float] | None = None) -> AnalysisResult:
    """Analyze joint coordinates straight from an OpenSim IK file (``.mot``/``.sto``) with an optional GRF file.

    ``coordinate_map`` names how OpenSim's columns become the model's coordinates ("opensim_gait2392": knee +
    in extension, flipped; "opensim_rajagopal": knee + in flexion; "auto": the Rajagopal map when the file has
    a ``knee_angle_*_beta`` column or its knee angles are mostly positive, else gait2392 — the choice and why are
    in ``metadata["file"]["coordinate_map_choice"]``) and which pelvis-to-hip offset is used; a TOML path gives
    your own map (the gait2392 hip offset is then assumed). ``loads`` is the OpenSim ExternalLoads XML that says
    which GRF column set acts on which foot (without it the sets are assigned by their COP). ``time_range``
    (t0, t1) s analyzes only those frames, like the ``time_range`` of OpenSim's ID setup."""
    from mocap_id.io.external_loads import grf_summary, read_ground_reactions
    from mocap_id.io.opensim import read_mot

    choice = None
    if coordinate_map == "auto":
        coordinate_map, why = ik_coordinate_map(ik_path)
        choice = {"map": coordinate_map, "why": why}
    coords = read_mot(ik_path, coordinate_map=coordinate_map)
    if choice is not None:
        coords = replace(coords, metadata={**dict(coords.metadata), "coordinate_map_choice": choice})
    if time_range is not None:
        from mocap_id.io.time_range import clip_time_range

        coords = clip_time_range(coords, *time_range)
    grf = read_ground_reactions(grf_path, loads) if grf_path is not None else None
    if grf is not None and coords.time.size and grf.time.size and (
            grf.time[-1] < coords.time[0] or grf.time[0] > coords.time[-1]):
        raise ValidationError(f"ground reactions '{grf.source}' ({grf.time[0]:.3f}-{grf.time[-1]:.3f} s) and IK "
                              f"file '{coords.source}' ({coords.time[0]:.3f}-{coords.time[-1]:.3f} s) do not "
                              "overlap in time; both must share one clock")
    prepared = _prepare_ik(coords, grf, subject, prosthesis, settings, coordinate_map)
    merged = replace(coords, force_plates=grf.force_plates if grf is not None else (),
                     metadata={**dict(coords.metadata), "grf_file": None if grf is None else grf_summary(grf)})
    return _analyze_prepared(merged, prepared)


def _metadata(trial: Trial, prepared: _Prepared, **extra: Any) -> dict[str, Any]:
    settings, foot_loads = prepared.settings, prepared.foot_loads
    return {
        "schema_version": SCHEMA_VERSION, "software": {"name": "mocap_id", "version": __version__},
        "trial": trial.source,
        "analyzed_frames": {"first": int(prepared.frames.start or 0), "count": int(prepared.time.size),
                            "of": int(trial.n_frames),
                            "t0_s": float(prepared.time[0]), "t1_s": float(prepared.time[-1])},
        "file": dict(trial.metadata),
        "sagittal_frame": prepared.frame.to_dict(), "sagittal_plane_only": True,
        "subject": prepared.subject.to_dict(),
        "prosthesis": None if prepared.prosthesis is None else prepared.prosthesis.to_dict(),
        "model": prepared.models.full.spec.name, "model_metadata": dict(prepared.models.full.spec.metadata),
        "segment_lengths_source": prepared.length_source,
        "segment_lengths_m": dict(prepared.models.full.spec.metadata["lengths_m"]),
        "marker_map": {"name": prepared.marker_map.name, "source": prepared.marker_map.source,
                       "landmarks": prepared.marker_map.describe(), **prepared.map_details},
        "kinematics": {"layout": prepared.coords.layout, "socket": prepared.coords.socket,
                       "length_variation_m": dict(prepared.coords.length_variation),
                       "notes": list(prepared.coords.notes)},
        "derivatives": dict(prepared.deriv_settings),
        "ground_reactions": {"plates": [p.name for p in trial.force_plates],
                             "assignment": (foot_loads.to_frame().to_dict("records") if foot_loads is not None
                                            else []),
                             "filtering": "resampled to the marker rate by impulse-conserving block averages, "
                                          + ("then filtered exactly like the kinematics (see 'derivatives')"
                                             if settings.filter_ground_reactions else
                                             "not filtered (settings filter_ground_reactions = false, as "
                                             "OpenSim's inverse dynamics does)"),
                             "threshold_N": (dict(foot_loads.settings["plate_thresholds_N"])
                                             if foot_loads is not None else {}),
                             "threshold_setting": settings.plate_threshold_N,
                             "plate_noise": dict(foot_loads.settings["plate_noise"]) if foot_loads is not None
                             else {},
                             "cop_threshold_N": _cop_threshold(settings)},
        "events": {"sources": sorted({e.source for e in prepared.events.events}),
                   "count": len(prepared.events.events)},
        "settings": settings.to_dict(),
        "notes": list(prepared.models.full.spec.metadata.get("notes", [])),
        **extra,
    }


def analyze_trial(trial: Trial, subject: Subject | str | Path | None = None,
                  prosthesis: Prosthesis | str | Path | None = None, settings: AnalysisSettings | None = None,
                  *, static: Trial | None = None) -> AnalysisResult:
    """Analyze one trial (module docstring). ``subject`` defaults to the paper's subject; for an able-bodied
    trial pass a subject with ``side = "none"`` (a virtual socket, default right mid-thigh)."""
    return _analyze_prepared(trial, _prepare(trial, subject, prosthesis, settings, static))


def transition_share(time: np.ndarray, events: Any, domains: Any, legs: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Per-foot load share over double support, after the smooth transition assumption (Ren, Jones & Howard 2008,
    J Biomech 41:2750-2759, doi:10.1016/j.jbiomech.2008.06.001): across each double-support interval the
    trailing foot's share of the load falls from 1 to 0 along a cosine ramp, 0.5 (1 + cos(π r)) with r the
    fraction of the interval elapsed, and the leading foot takes the rest. Outside double support (and where the
    trailing foot cannot be told from the events) both shares are 0.5, which single support does not use."""
    n = time.size
    share = {s: np.full(n, 0.5) for s in legs}
    ds = np.asarray(domains.label) == "double support"
    if len(legs) != 2 or not ds.any():
        return share
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ds.astype(int), [0]])))
    dt = float(np.median(np.diff(time))) if n > 1 else 0.0
    for k0, k1 in zip(edges[::2], edges[1::2] - 1):
        ta, tb = time[k0] - 0.5 * dt, time[k1] + 0.5 * dt
        offs = {s: [e.time for e in events.of(s, "off") if ta - 2 * dt <= e.time <= tb + 2 * dt] for s in legs}
        trailing = [s for s in legs if offs[s]]
        if len(trailing) != 1:
            continue
        tr = trailing[0]
        ld = legs[0] if tr == legs[1] else legs[1]
        t_off = offs[tr][0]
        strikes = [e.time for e in events.of(ld, "strike") if ta - 2 * dt <= e.time <= tb + 2 * dt]
        t_on = strikes[0] if strikes else ta
        span = max(t_off - t_on, dt)
        r = np.clip((time[k0:k1 + 1] - t_on) / span, 0.0, 1.0)
        s_tr = 0.5 * (1.0 + np.cos(np.pi * r))
        share[tr][k0:k1 + 1] = np.clip(s_tr, 1e-6, 1.0)
        share[ld][k0:k1 + 1] = np.clip(1.0 - s_tr, 1e-6, 1.0)
    return share


def _analyze_prepared(trial: Trial, prepared: _Prepared) -> AnalysisResult:
    """The shared back half: contact masks, both inverse dynamics, load cell, strides, tables."""
    models, time, q, v, a = prepared.models, prepared.time, prepared.q, prepared.v, prepared.a
    side, legs, dom = models.side, prepared.legs, prepared.domains
    contact, loads = {}, {}
    for s in legs:
        stance = np.asarray(dom.state[s]) == "stance"
        if prepared.foot_loads is not None:
            # both feet on one plate: the split is unknown, so a foot down there is contact-constrained
            stance = stance | (prepared.foot_loads.shared & foot_near_floor(prepared.feet[s]))
            on_plate = prepared.foot_loads.loaded(s) & ~prepared.foot_loads.shared
        else:
            on_plate = np.zeros(time.size, bool)
        contact[s] = stance & ~on_plate
        if s in prepared.grf:  # in contact-constrained frames the solved wrench is the whole load
            loads[s] = _without(prepared.grf[s], contact[s])
    share = transition_share(time, prepared.events, dom, legs)
    off_plates = prepared.settings.ground_reactions_off_plates
    full, sub = equivalence(models, q, v, a, loads=loads, contact={s: c for s, c in contact.items() if c.any()},
                            share=share, off_plates=off_plates)
    foot_loads = prepared.foot_loads
    solved_label = "estimated" if off_plates == "estimate" else "contact constraint"
    support = {s: np.where(foot_loads.loaded(s) & ~contact[s] if foot_loads is not None else False, "plate",
                           np.where(contact[s], solved_label, "swing")) for s in legs}
    status, validity = frame_validity(prepared, full, contact, support)
    ok = {s: np.char.equal(status[s].astype(str), "valid") for s in legs}
    s_names = models.sub.names[3:]
    s_idx = models.full.indices(s_names)
    eq = {n: float(np.abs(full.tau[ok[side], s_idx[i]] - sub.u_bar[ok[side], i]).max(initial=0.0))
          for i, n in enumerate(s_names)}
    warn_invalid(trial.source, time, status)

    # load cell (measured F_f, socket axes) → the subsystem fed the measured wrench
    sub_lc, lc_diff, lc_meta = None, None, None
    lc = _load_cell(trial, prepared.frames, time, prepared.deriv_settings)
    if lc is not None:
        F_socket, lc_meta = lc
        F_world = _socket_to_world(F_socket, full.socket.pose[:, 2])
        stance_p = np.asarray(dom.state[side]) == "stance"
        sub_lc = subsystem_id(models.sub, full.socket, q[:, s_idx], v[:, s_idx], a[:, s_idx], F_f_world=F_world,
                              stance=stance_p)
        lc_diff = {n: float(np.abs(sub_lc.u_bar[ok[side], i] - full.tau[ok[side], s_idx[i]]).max(initial=0.0))
                   for i, n in enumerate(s_names)}

    strides_by_side = {s: strides(prepared.events, s) for s in legs}
    try:
        spt = spatiotemporal(prepared.events, prepared.feet, time, pelvis_x=prepared.landmarks[f"hip_{side}"][:, 0],
                             prosthesis_side=side, able_bodied=not prepared.subject.is_amputee,
                             treadmill="treadmill" in str(prepared.frame.method.get("forward", "")),
                             belt_speed_m_s=prepared.settings.treadmill_speed_m_s)
    except (ValidationError, DataQualityError) as exc:
        warnings.warn(f"trial '{trial.source}': no spatiotemporal parameters: {exc}", stacklevel=2)
        spt = None
    md = _metadata(trial, prepared, contact_constraints={s: int(c.sum()) for s, c in contact.items()},
                   contact_validity=validity,
                   inverse_dynamics=dict(full.method), load_cell=lc_meta, subsystem_joints=list(s_names),
                   support={s: {k: int((support[s] == k).sum()) for k in ("plate", solved_label, "swing")}
                            for s in legs},
                   frame_status=frame_status_counts(support, status),
                   ground_reactions_off_plates=_off_plates_metadata(off_plates, models))
    return AnalysisResult(trial=trial.source, time=time, names=models.full.names, q=q, v=v, a=a, full=full,
                          sub=sub, sub_load_cell=sub_lc, grf=prepared.grf, contact=contact, events=prepared.events,
                          domains=dom,
                          strides=strides_by_side, spatiotemporal=spt, subsystem_joints=tuple(s_names),
                          equivalence_max_abs_Nm=eq, load_cell_torque_diff_max_abs_Nm=lc_diff, metadata=md,
                          support=support, frame_status=status)


def analyze_prosthesis(trial: Trial, subject: Subject | str | Path | None = None,
                       prosthesis: Prosthesis | str | Path | None = None,
                       settings: AnalysisSettings | None = None, *, legs: tuple[str, ...] | None = None,
                       static: Trial | None = None) -> ProsthesisResult:
    """Prosthesis-only analysis (docs/THEORY.md §Subtree equivalence): the equivalent subsystem driven by the
    socket's pose from markers (differentiated like any coordinate) and either the prosthesis foot's measured
    ground reaction (→ ū and F_f, **no human model at all**) or a socket load cell (→ ū and the foot
    reaction).

    ``legs`` restricts the landmarks to one leg (e.g. ``("r",)`` for a single-leg trial such as leg2d with a
    virtual socket at the hip: the subsystem is then the whole leg)."""
    subj = resolve_subject(subject)
    side = "r" if (subj.socket.side == "right") else "l"
    prepared = _prepare(trial, subj, prosthesis, settings, static, legs=legs or ("l", "r"))
    models = prepared.models
    joint_coordinates = prepared.coords
    if len(prepared.legs) == 2:
        sub_names = tuple(joint_coordinates.subsystem_names)
        q_sub = _unwrap_angles(np.asarray(joint_coordinates.subsystem_q, float), sub_names)
        derivatives = differentiate(prepared.time, q_sub, method=prepared.settings.derivative,
                                    **_options_used(prepared.deriv_settings))  # the full system's filter
        q, v, a = (np.asarray(derivatives.position), np.asarray(derivatives.velocity),
                   np.asarray(derivatives.acceleration))
    else:
        sub_names, q, v, a = tuple(joint_coordinates.subsystem_names), prepared.q, prepared.v, prepared.a
    from mocap_id.dynamics.inverse import SocketKinematics

    sock = SocketKinematics(q[:, :3], v[:, :3], a[:, :3])
    lc = _load_cell(trial, prepared.frames, prepared.time, prepared.deriv_settings)
    n = prepared.time.size
    foot_loads = prepared.foot_loads
    plate_on = (foot_loads.loaded(side) & ~foot_loads.shared) if foot_loads is not None else np.zeros(n, bool)
    if not plate_on.any() and lc is None:
        raise MissingFieldError(f"trial '{trial.source}': the prosthesis-only analysis needs the prosthesis foot's "
                                "ground reaction (a force plate under it) or a socket load cell "
                                f"({', '.join(LOAD_CELL_CHANNELS)}); neither was found")
    if prepared.domains is not None:
        stance = np.asarray(prepared.domains.state[side]) == "stance"
    else:  # single leg: no second foot to find events with, so stance is what the sensors say
        stance = plate_on | (foot_near_floor(prepared.feet[side]) if lc is not None else False)
    stance = stance | plate_on
    # per frame: the plate where the foot is on one; the load cell elsewhere; in swing nothing acts on the foot
    zero = PlanarWrench(np.zeros((n, 2)), np.full((n, 2), np.nan), np.zeros(n))
    # the plate's filtered wrench is kept whole (also the filter's spill just before a strike and after a foot-off:
    # cutting it would undo the consistent filtering); ``plate_on`` only decides which sensor a frame uses
    grf = prepared.grf[side] if side in prepared.grf else zero
    by_grf = subsystem_id(models.sub, sock, q[:, 3:], v[:, 3:], a[:, 3:], grf=grf)
    source = np.where(plate_on, "plate", np.where(stance, "no sensor", "swing"))
    sub = by_grf
    if lc is not None:
        F_w = _socket_to_world(lc[0], q[:, 2])
        by_lc = subsystem_id(models.sub, sock, q[:, 3:], v[:, 3:], a[:, 3:], F_f_world=F_w,
                             stance=stance & ~plate_on)
        use_lc = ~plate_on
        source = np.where(use_lc, "load cell", source)
        sub = _merge_subsystem(use_lc, by_lc, by_grf)
    unknown = source == "no sensor"
    if unknown.any():  # a stance with neither a plate nor a load cell: the foot load is unknown — say so
        sub = replace(sub, u_bar=np.where(unknown[:, None], np.nan, sub.u_bar),
                      F_f_world=np.where(unknown[:, None], np.nan, sub.F_f_world),
                      F_f_socket=np.where(unknown[:, None], np.nan, sub.F_f_socket))
        warnings.warn(f"trial '{trial.source}': {int(unknown.sum())} stance frame(s) of the prosthesis foot have "
                      "neither a plate nor a load cell; their torques are NaN", stacklevel=2)
    counts = {k: int((source == k).sum()) for k in ("plate", "load cell", "swing", "no sensor")}
    source_text = ", ".join(f"{k}: {v} frames" for k, v in counts.items() if v)
    md = _metadata(trial, prepared, analysis="prosthesis only (equivalent subsystem, no human model)",
                   subsystem_source=counts, load_cell=None if lc is None else lc[1])
    return ProsthesisResult(trial=trial.source, time=prepared.time, names=sub_names, q=q, v=v, a=a, sub=sub,
                            source=source_text, events=prepared.events, metadata=md, frame_source=source)


def _off_plates_metadata(off_plates: str, models: SystemModels) -> dict[str, Any]:
    """How feet with no plate under them got their load (``summary.json`` ``ground_reactions_off_plates``)."""
    from mocap_id.dynamics import ground_estimate as ge

    if off_plates == "contact_constraints":
        return {"method": "contact_constraints",
                "what": "the paper's two-sided flat-foot contact constraints: the solved wrench zeroes the base "
                        "rows; frames where it pulls or leaves the foot are invalid"}
    return {"method": "estimate",
            "what": "heel and toe forces of each unmeasured stance foot (the model's sole points), normal force "
                    ">= 0, inside the friction cone, fitted to the base rows of the full-system inverse dynamics "
                    "by non-negative least squares; double support shared by the smooth-transition assumption "
                    "(Ren, Jones & Howard 2008); what they cannot explain stays in the base residual",
            "friction_coefficient": ge.FRICTION_COEFFICIENT, "moment_length_m": ge.MOMENT_LENGTH_M,
            "share_weight": ge.SHARE_WEIGHT, "effort_weight": ge.EFFORT_WEIGHT,
            "invalid_when": {"residual_force_fraction_of_body_weight": ge.RESIDUAL_FORCE_FRACTION,
                             "residual_moment_fraction_of_body_weight_x_com_height": ge.RESIDUAL_MOMENT_FRACTION,
                             "source": "Hicks et al. 2015, J Biomech Eng 137:020905, doi:10.1115/1.4029304"}}


def _merge_subsystem(mask: np.ndarray, a: SubsystemID, b: SubsystemID) -> SubsystemID:
    """Per frame: ``a`` where ``mask``, else ``b``."""
    m2 = mask[:, None]
    return SubsystemID(names=a.names, u_bar=np.where(m2, a.u_bar, b.u_bar),
                       F_f_world=np.where(m2, a.F_f_world, b.F_f_world),
                       F_f_socket=np.where(m2, a.F_f_socket, b.F_f_socket),
                       foot=PlanarWrench(np.where(m2, a.foot.force, b.foot.force),
                                         np.where(m2, a.foot.point, b.foot.point),
                                         np.where(mask, a.foot.moment, b.foot.moment)),
                       residual=np.where(m2, a.residual, b.residual), mode=np.where(mask, a.mode, b.mode))


def _socket_to_world(F_socket: np.ndarray, phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.column_stack([c * F_socket[:, 0] - s * F_socket[:, 1], s * F_socket[:, 0] + c * F_socket[:, 1],
                            F_socket[:, 2]])


def _load_cell(trial: Trial, frames: slice, time: np.ndarray, deriv_settings: Mapping[str, Any]):
    """The socket load cell (docs/FORMATS.md §Sensor channels) at the marker rate, block-averaged then
    filtered like the kinematics: (n, 3) in socket axes (Fx anterior, Fy along the pylon, Mz), and what the
    file said."""
    ch = dict(trial.analogs)
    if not all(c in ch for c in LOAD_CELL_CHANNELS):
        return None
    ta = np.asarray(trial.analog_time, float)
    raw = np.column_stack([np.asarray(ch[c], float) for c in LOAD_CELL_CHANNELS])
    # the plates' bins (centred on the marker frames, half-open, edge samples to the upper bin): both analog
    # signals are resampled alike
    k_of = bin_index(ta, block_edges(time))
    inside = (k_of >= 0) & (k_of < time.size)
    count = np.bincount(k_of[inside], minlength=time.size)
    if (count == 0).any():
        k = int(np.argmax(count == 0))
        raise DataQualityError(f"trial '{trial.source}': no load-cell sample near t = {time[k]:.4f} s "
                               "(analog and marker time bases do not overlap)")
    out = np.column_stack([np.bincount(k_of[inside], weights=raw[inside, c], minlength=time.size) / count
                           for c in range(3)])
    out = smooth_like(time, out, deriv_settings).values
    units = {c: trial.analog_units.get(c, "") for c in LOAD_CELL_CHANNELS}
    return out, {"channels": list(LOAD_CELL_CHANNELS), "units_in_file": units,
                 "frame": "socket (x anterior, y along the pylon)",
                 "resampling": "block average per marker frame, then the kinematics' filter"}


def read_trial(path: str | Path, *, spec: str | None = None, channel_map: str | None = None,
               allow_truncated: bool = False) -> Trial:
    """Read a trial by its suffix: .c3d (ezc3d, guarded; ``allow_truncated`` reads the frames a cut file
    holds), .trc (OpenSim markers), or delimited text with a ``spec`` (e.g. "leg2d"). An OpenSim ``.mot``/``.sto``
    is refused with the route that reads it (:func:`analyze_ik`, or ``--grf`` for ground reactions)."""
    p = Path(path)
    suf = p.suffix.lower()
    if suf == ".c3d":
        from mocap_id.io.c3d import read_c3d

        return read_c3d(p, channel_map=channel_map, allow_truncated=allow_truncated)
    if suf == ".trc":
        from mocap_id.io.opensim import read_trc

        return read_trc(p)
    if suf in (".mot", ".sto") and spec is None:
        from mocap_id.errors import InputFileError

        if p.is_file() and not is_ik_file(p):
            raise InputFileError(f"'{p}' holds ground reactions (ground_force_* columns), not a trial: give it with "
                                 "--grf next to the trial (a .trc, or an IK .mot)")
        raise InputFileError(f"'{p}' is an OpenSim coordinates file: analyze it with analyze_ik (the CLI's "
                             "'mocap-id analyze IK.mot --grf GRF.mot' does)")
    if spec is not None:
        from mocap_id.io.delimited import read_delimited

        return read_delimited(p, spec)
    from mocap_id.errors import InputFileError

    if not p.exists():
        from mocap_id.errors import MissingFileError

        raise MissingFileError(f"trial file '{p}' does not exist")
    raise InputFileError(f"trial file '{p}': unknown format '{suf}' (expected .c3d, .trc, or an OpenSim IK .mot/.sto; "
                         "or give a delimited-text spec)")


def analyze_file(path: str | Path, subject: Subject | str | Path | None = None,
                 prosthesis: Prosthesis | str | Path | None = None, settings: AnalysisSettings | None = None, *,
                 static: str | Path | None = None, spec: str | None = None, grf: str | Path | None = None,
                 loads: str | Path | None = None, legs: str | None = None) -> AnalysisResult | ProsthesisResult:
    """Read a trial (and an optional static trial) from disk and :func:`analyze_trial` it. An OpenSim IK
    coordinates ``.mot``/``.sto`` goes to :func:`analyze_ik`; ``grf`` (OpenSim ground reactions) and ``loads``
    (its ExternalLoads XML) give the ground reactions of a TRC or IK trial. ``legs`` (``"both"``, ``"r"``,
    ``"l"``; default the settings' ``legs``): a one-leg marker trial is analyzed as the equivalent subsystem of
    that leg (:func:`analyze_prosthesis`), which returns a :class:`ProsthesisResult`."""
    settings = settings or AnalysisSettings()
    leg = settings.legs if legs is None else legs
    if leg not in ("both", "r", "l"):
        raise ValidationError(f"trial '{path}': legs must be one of both, r, l; got {leg!r}")
    if Path(path).suffix.lower() in (".mot", ".sto") and spec is None:
        if leg != "both":
            raise ValidationError(f"trial '{path}': legs = \"{leg}\" applies to marker trials; an IK coordinates file "
                                  "is analyzed with both legs (its pelvis gives the trunk)")
        if static is not None:
            raise ValidationError(f"trial '{path}' is an IK coordinates file: a static trial ({static}) applies to "
                                  "marker trials only; its segment lengths come from the subject")
        return analyze_ik(path, grf, subject, prosthesis, settings, coordinate_map="auto", loads=loads)
    trial = read_trial(path, spec=spec, channel_map=settings.channel_map)
    if grf is not None:
        from mocap_id.io.external_loads import read_ground_reactions, with_ground_reactions

        trial = with_ground_reactions(trial, read_ground_reactions(grf, loads))
    elif loads is not None:
        raise ValidationError(f"trial '{path}': an ExternalLoads file ({loads}) needs its ground-reaction file (grf)")
    static_trial = read_trial(static, spec=spec, channel_map=settings.channel_map) if static is not None else None
    if leg != "both":
        subj = resolve_subject(subject)
        check_one_leg(subj, leg)
        return analyze_prosthesis(trial, subj, prosthesis, replace(settings, legs=leg), static=static_trial,
                                  legs=(leg,))
    return analyze_trial(trial, subject, prosthesis, settings, static=static_trial)


def check_one_leg(subject: Subject, leg: str) -> None:
    """A one-leg trial (``leg`` ``"r"`` or ``"l"``) is analyzed as the subsystem below the socket of that leg: the
    subject's socket (amputated side, or virtual socket) must be on it.

    Raises
    ------
    ValidationError
        The socket is on the other leg; the message names the subject and the fix.
    """
    sock = "r" if subject.socket.side == "right" else "l"
    if sock != leg:
        what = (f"the amputated side is {subject.side}" if subject.is_amputee else
                f"its virtual socket is on the {subject.socket.side} leg")
        raise ValidationError(f"--legs {leg}: a one-leg trial is analyzed as the subsystem below the socket of that "
                              f"leg, but {what} (subject {subject.source}); set the subject's [virtual_socket] side "
                              f"(segment = \"hip\" for the whole leg) or use --legs {sock}")
