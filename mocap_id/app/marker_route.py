"""The marker route's front half between reading a trial and joint coordinates: which marker map (given, or the
shipped one whose labels the trial has), the sagittal frames of the trial and its static trial from the map's
body roles, the calibration of cluster landmarks on the static trial, and where the segment lengths came from
(docs/FORMATS.md §Marker maps)."""

from __future__ import annotations

import warnings
from typing import Any, Mapping, Sequence

import numpy as np

from mocap_id._lists import cut
from mocap_id.errors import DataQualityError, MissingFieldError
from mocap_id.io.maps import choose_marker_map, load_marker_map
from mocap_id.io.trial import Trial
from mocap_id.kinematics import markers
from mocap_id.kinematics.calibration import calibrate
from mocap_id.kinematics.clusters import ClusterFit
from mocap_id.kinematics.frame import FrameWarning, SagittalFrame, detect_sagittal_frame
from mocap_id.kinematics.markers import MarkerMap

__all__ = ["length_source", "select_marker_map", "static_landmarks"]

#: Segment lengths the marker route measures (Subject.segment_lengths keys).
MEASURED_LENGTHS = ("thigh", "shank", "hat", "foot", "ankle_height", "heel")


def select_marker_map(trial: Trial, given: str | None, needed: Sequence[str], amputee: bool
                      ) -> tuple[MarkerMap, dict[str, Any]]:
    """The map given (``--markers``), else the shipped map whose labels the trial has (see
    :func:`mocap_id.io.maps.choose_marker_map`), else the Plug-in-Gait map for the error message."""
    if given is not None:
        m = load_marker_map(given)
        return m, {"map": m.name, "why": f"given ({given})"}
    return choose_marker_map(trial.markers, list(needed),
                             default="plugin_gait_prosthesis" if amputee else "plugin_gait")


def no_match_message(trial: Trial, choice: Mapping[str, Any]) -> str:
    """One line for a trial whose labels no shipped map has: the closest maps and what they lack, the trial's
    labels (shortened), and what to give."""
    tried = [(n, w) for n, w in choice.get("tried", {}).items() if w.startswith("lacks")]
    tried.sort(key=lambda nw: (int(nw[1].split()[1]), len(nw[0])))
    seen: dict[str, str] = {}
    for n, w in tried:  # maps that lack the same labels are said once
        seen.setdefault(w, n)
    near = "; ".join(f"{n} {w}" for w, n in list(seen.items())[:2])
    return (f"no shipped marker map matches the labels of trial '{trial.source}' ({len(trial.markers)} markers: "
            f"{cut(trial.markers, 8)}); closest: {near}. Give a marker map for this marker set (--markers "
            "FILE.toml; docs/FORMATS.md §Marker map): joint centres from markers, or fixed in marker clusters and "
            "located on a static trial (--static)")


def static_frame(static: Trial, frame: SagittalFrame, roles: Mapping[str, Sequence[str]]) -> SagittalFrame:
    """The static trial's sagittal frame: the trial's vertical axis, the direction the subject faces on the static
    trial (its pelvis, trunk and feet cues; the walking trial's forward axis when they say nothing)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FrameWarning)
            return detect_sagittal_frame(static.markers, vertical=frame.vertical_axis, roles=roles,
                                         hints=static.metadata, rate=static.rate)
    except DataQualityError:
        return detect_sagittal_frame(static.markers, vertical=frame.vertical_axis, forward=frame.forward_axis,
                                     roles=roles)


def calibration(trial_markers: Mapping[str, Any], static: Trial | None, mmap: MarkerMap, needed: Sequence[str],
                frame: SagittalFrame, sframe: SagittalFrame | None) -> dict[str, ClusterFit]:
    """The map's cluster landmarks located on the static trial (or functionally over the trial)."""
    if not any(isinstance(mmap.landmarks[n], markers.ClusterLandmark) for n in needed):
        return {}
    if static is None and mmap.requires_static:
        cl = [n for n in needed if isinstance(mmap.landmarks[n], markers.ClusterLandmark)]
        raise MissingFieldError(f"marker map '{mmap.name}' places {', '.join(cl[:4])}"
                                f"{' … and %d more' % (len(cl) - 4) if len(cl) > 4 else ''} in marker clusters from "
                                "a static trial: give the static trial (--static FILE)")
    return calibrate(None if static is None else static.markers, mmap, names=needed, frame=sframe,
                     trial_markers=trial_markers, trial_frame=frame,
                     static_source="" if static is None else static.source)


def static_landmarks(static: Trial, mmap: MarkerMap, needed: Sequence[str], sframe: SagittalFrame,
                     cal: Mapping[str, ClusterFit], max_gap: int) -> dict[str, np.ndarray]:
    """The model's landmarks on the static trial (world axes of the static trial), over the frames that see
    every marker they need."""
    frames = markers.usable_frames(static.markers, mmap, names=needed)
    sm = {k: np.asarray(v)[frames] for k, v in static.markers.items()}
    return markers.landmarks(sm, mmap, names=needed, frame=sframe, max_gap=max_gap, rate=static.rate,
                             source=static.source, calibration=cal)


def length_source(measured: Mapping[str, float], measured_from: str, subject_lengths: Mapping[str, float]) -> str:
    """Where each segment length came from, as one line: the subject file's lengths win over measured ones,
    measured ones over height fractions."""
    own = [k for k in MEASURED_LENGTHS if k in subject_lengths]
    meas = [k for k in MEASURED_LENGTHS if k in measured and k not in subject_lengths]
    rest = [k for k in MEASURED_LENGTHS if k not in own and k not in meas]
    parts = []
    if own:
        parts.append(f"subject file ({', '.join(own)})")
    if meas:
        parts.append(f"{measured_from} ({', '.join(meas)})")
    if rest:
        parts.append(f"height fractions ({', '.join(rest)})")
    return "; ".join(parts)


def calibration_metadata(cal: Mapping[str, ClusterFit]) -> dict[str, Any]:
    """Per cluster landmark: how it was located and the static trial's marker RMS about the cluster's shape."""
    return {k: {"how": f.how, "cluster_markers": list(f.labels),
                "static_cluster_rms_mm": None if not np.isfinite(f.static_rms_m) else round(1000 * f.static_rms_m, 2)}
            for k, f in cal.items()}


def _sagittal_markers(trial_markers: Mapping[str, Any], labels: Sequence[str], frame: SagittalFrame,
                      max_gap: int) -> dict[str, np.ndarray]:
    """Map labels → (n, 2) world sagittal positions, short gaps filled (the landmarks' pass already warned)."""
    table = markers._lookup(trial_markers)
    out = {}
    for m in labels:
        lab = markers._find(m, trial_markers, table)
        if lab is None:
            raise MissingFieldError(f"global IK: marker {m} is not in the trial")
        x = frame.to_world(np.asarray(trial_markers[lab], float))
        problems, _, filled = markers._fill(x, m, max_gap, None, "", "cubic")
        out[m] = (filled if not problems else x)[:, :2]
    return out


def global_ik(model: Any, joint_coordinates: Any, trial_markers: Mapping[str, Any], frame: SagittalFrame,
              static: Trial | None, static_lms: Mapping[str, np.ndarray] | None, sframe: SagittalFrame | None,
              mmap: MarkerMap, legs: Sequence[str], max_gap: int) -> tuple[Any, dict[str, Any]]:
    """The map's planar global IK (:mod:`mocap_id.kinematics.planar_ik`): cluster markers placed on their segments
    with the model posed on the static trial (on this trial's per-segment angles without one), then fitted in
    every frame. Returns the joint coordinates with ``q``, the socket pose and the subsystem coordinates replaced,
    and what was done."""
    from dataclasses import replace

    from mocap_id.dynamics.planar import forward_kinematics
    from mocap_id.kinematics import planar_ik
    from mocap_id.kinematics.coordinates import coordinates_from_landmarks

    tree, index = model.tree, model.index
    bodies: dict[str, int] = {}
    for seg, labels in mmap.clusters.items():
        joint = planar_ik.segment_joint(seg)
        # the model's HAT is one rigid body: its pitch follows the trunk's markers when the map has them (where its
        # mass is), the hip centres (base x, y, held) carry the pelvis' — with both on the HAT, the lumbar spine's
        # flexion would tilt the trunk's mass with the pelvis and pull the hip centre
        if seg == "pelvis" and "trunk" in mmap.clusters:
            continue
        if joint in index and (seg == "trunk" or seg[-1] in legs):
            bodies.update({m: index[joint] for m in labels})
    q0 = np.asarray(joint_coordinates.q, float)
    data = _sagittal_markers(trial_markers, list(bodies), frame, max_gap)
    if mmap.ik_placement == "static" and static is not None and static_lms is not None and sframe is not None:
        frames = markers.usable_frames(static.markers, mmap, names=list(static_lms))
        sm = {k: np.asarray(v)[frames] for k, v in static.markers.items()}
        qs = coordinates_from_landmarks(static_lms, model, legs=tuple(legs), foot_offset=dict(mmap.foot_offset),
                                        source=static.source).q
        placed = planar_ik.place_markers(tree, np.asarray(qs, float), _sagittal_markers(sm, list(bodies), sframe,
                                                                                        max_gap), bodies)
        placed_on = f"static trial {static.source}"
    else:
        placed = planar_ik.place_markers(tree, q0, data, bodies)
        placed_on = ("this trial's per-segment angles (the markers' median place on each segment; the static "
                     "pose's out-of-plane rotations would misplace their sagittal projections)")
    held = ("base_x", "base_y") if "trunk" in mmap.clusters else ()
    free = [index[c] for c in ("base_x", "base_y", "base_rz") if c not in held] + [
        index[f"{j}_{s}"] for s in legs for j in ("hip", "knee", "ankle") if f"{j}_{s}" in index]
    res = planar_ik.solve(tree, q0, data, placed, mmap.ik_weights, free)
    z = np.zeros_like(res.q)
    kin = forward_kinematics(tree, res.q, z, z)
    jc = joint_coordinates
    new = {"q": res.q}
    if "socket" in tree.frames:
        j, local = tree.frames["socket"]
        sock = np.column_stack([kin.point(j, local), kin.th[j]])
        rest = [n for n in jc.subsystem_names[3:]]
        if all(n in index for n in rest):
            new["socket_world"] = sock
            new["subsystem_q"] = np.column_stack([sock, res.q[:, [index[n] for n in rest]]])
    worst = sorted(res.max_m.items(), key=lambda kv: -kv[1])[:3]
    meta = {"method": "global_ik",
            "why": f"marker map '{mmap.name}' asks for it (kinematics.method = \"global_ik\")",
            "markers": len(res.markers), "placed_on": placed_on, "iterations": res.iterations,
            "rms_residual_mm": {"median": round(1000 * float(np.median(res.rms_m)), 2),
                                "max": round(1000 * float(np.max(res.rms_m)), 2)},
            "largest_marker_residual_mm": {m: round(1000 * v, 1) for m, v in worst}}
    return replace(jc, **new), meta
