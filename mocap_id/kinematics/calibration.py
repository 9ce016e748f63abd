"""Calibration of a marker map's cluster landmarks (:class:`mocap_id.kinematics.markers.ClusterLandmark`): each
point located on the static trial (or functionally, over the moving trial) and expressed in its cluster's reference
shape, ready for :func:`mocap_id.kinematics.clusters.rebuild` in every frame (docs/FORMATS.md §Marker maps)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from mocap_id._lists import cut
from mocap_id.errors import DataQualityError, MissingFieldError
from mocap_id.kinematics.clusters import ClusterFit, median_shape, rigid_fit, score_centre
from mocap_id.kinematics.defaults import MAX_GAP_FRAMES
from mocap_id.kinematics.frame import SagittalFrame
from mocap_id.kinematics.markers import (
    ClusterLandmark,
    MarkerMap,
    _find,
    _lookup,
    _select,
    landmarks,
    usable_frames,
)

__all__ = ["calibrate"]


def _labelled(markers: Mapping[str, Any], wanted: Sequence[str], what: str) -> dict[str, np.ndarray]:
    table = _lookup(markers)
    found = {m: _find(m, markers, table) for m in wanted}
    lacking = [m for m, f in found.items() if f is None]
    if lacking:
        more = f", ... ({len(lacking) - 8} more)" if len(lacking) > 8 else ""
        raise MissingFieldError(f"{what} lacks marker(s) {', '.join(lacking[:8])}{more}")
    return {m: np.asarray(markers[f], dtype=float) for m, f in found.items()}  # type: ignore[index]


def calibrate(
    static_markers: Mapping[str, Any] | None,
    marker_map: MarkerMap,
    *,
    names: Sequence[str] | None = None,
    frame: SagittalFrame | None = None,
    trial_markers: Mapping[str, Any] | None = None,
    trial_frame: SagittalFrame | None = None,
    static_source: str = "",
    max_gap: int = MAX_GAP_FRAMES,
) -> dict[str, ClusterFit]:
    """Locate the map's cluster landmarks in their clusters.

    Parameters
    ----------
    static_markers : Mapping[str, array_like of shape (n, 3)], optional
        The static trial's markers (lab axes, m); required for ``method = "static"`` points.
    marker_map : MarkerMap
    names : sequence of str, optional
        Landmarks wanted (default all); landmarks that are not cluster points are skipped.
    frame : SagittalFrame, optional
        The static trial's lab → world rotation (needed by static formulas with offsets and by ``to_floor``).
    trial_markers, trial_frame : optional
        The moving trial (lab axes) and its frame, for functional (``"score"``) centres.

    Returns
    -------
    dict[str, ClusterFit]
        Per cluster landmark, the cluster's reference shape and the point, world axes of the static trial.

    Raises
    ------
    MissingFieldError
        No static trial for a static point, or a marker absent from it.
    DataQualityError
        A collinear cluster, a marker never seen, too little movement for a functional centre.
    """
    sel = _select(names, marker_map)
    wf = frame or SagittalFrame.world()
    out: dict[str, ClusterFit] = {}
    for lm in sel:
        d = marker_map.landmarks[lm]
        if not isinstance(d, ClusterLandmark):
            continue
        what = f"static trial {static_source}" if static_source else "the static trial"
        if d.method == "score":
            if trial_markers is None:
                raise MissingFieldError(f"landmark {lm}: a functional (SCoRE) centre needs the moving trial")
            tf = trial_frame or SagittalFrame.world()
            par = {k: tf.to_world(v) for k, v in _labelled(trial_markers, d.markers, "the trial").items()}
            chi = {k: tf.to_world(v) for k, v in _labelled(trial_markers, d.child_markers, "the trial").items()}
            if static_markers is not None:
                ref_p = median_shape({k: wf.to_world(v) for k, v in _labelled(static_markers, d.markers, what)
                                      .items()}, d.markers, d.cluster, what)
                ref_c = median_shape({k: wf.to_world(v) for k, v in _labelled(static_markers, d.child_markers,
                                                                               what).items()},
                                     d.child_markers, d.child, what)
            else:  # the first frame that sees every marker of both clusters is the reference shape
                P = np.stack([par[m] for m in d.markers], 1)
                C = np.stack([chi[m] for m in d.child_markers], 1)
                full = np.flatnonzero(np.isfinite(P).all((1, 2)) & np.isfinite(C).all((1, 2)))
                if full.size == 0:
                    raise DataQualityError(f"landmark {lm}: no frame sees both clusters whole")
                ref_p, ref_c = P[full[0]], C[full[0]]
            c_p, _, rms = score_centre(ref_p, np.stack([par[m] for m in d.markers], 1), ref_c,
                                       np.stack([chi[m] for m in d.child_markers], 1))
            out[lm] = ClusterFit(d.cluster, d.markers, ref_p, c_p,
                                 f"SCoRE functional centre against cluster {d.child} over the trial "
                                 f"(RMS mismatch {1000 * rms:.1f} mm)", float("nan"))
            continue
        if static_markers is None:
            raise MissingFieldError(f"marker map '{marker_map.name}': landmark {lm} is {d.describe()}: give the "
                                    "static trial (--static FILE)")
        cl = {k: wf.to_world(v) for k, v in _labelled(static_markers, d.markers, f"{what} (cluster "
                                                                                   f"{d.cluster})").items()}
        ref = median_shape(cl, d.markers, d.cluster, what)
        assert d.static is not None
        table = _lookup(static_markers)
        absent = [m for p in d.static.points() if not any(all(_find(x, static_markers, table) for x in alt)
                                                          for alt in p.alternatives)
                  for m in p.alternatives[0] if _find(m, static_markers, table) is None]
        if absent:
            raise MissingFieldError(
                f"marker map '{marker_map.name}': landmark {lm} is located on the static trial at "
                f"{d.static.describe()}, but {what} lacks {cut(dict.fromkeys(absent), 6)} (it has "
                f"{len(static_markers)} markers: {cut(static_markers, 8)}); give the static trial that has them")
        one = MarkerMap(name=f"{marker_map.name} static {lm}", landmarks={lm: d.static}, source=marker_map.source)
        crop = usable_frames(static_markers, one)
        sm = {k: np.asarray(v)[crop] for k, v in static_markers.items()}
        p = landmarks(sm, one, frame=wf, max_gap=max_gap, source=static_source)[lm]
        point = np.median(p, axis=0)
        if d.to_floor:
            point[1] = 0.0
        w = tuple(float(marker_map.ik_weights.get(m, 1.0)) for m in d.markers)
        _, _, rms = rigid_fit(ref, np.stack([cl[m] for m in d.markers], 1), np.array(w))
        out[lm] = ClusterFit(d.cluster, d.markers, ref, point,
                             f"{d.describe()} ({what})", float(np.nanmedian(rms)), w)
    return out
