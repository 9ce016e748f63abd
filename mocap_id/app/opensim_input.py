"""The OpenSim side of the analysis front half: plates assigned to feet as an ExternalLoads file says, and which
coordinate map fits an IK file.

Apart from :mod:`mocap_id.app.pipeline` so that the pipeline keeps to the analysis; both are used by its
``_prepare`` / ``_prepare_ik`` and :func:`~mocap_id.app.pipeline.analyze_ik`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mocap_id.io.settings import AnalysisSettings
from mocap_id.kinematics.plates import FootLandmarks, PlateSignal, assign_plates


def assign_loads(plates: list[PlateSignal], feet: Mapping[str, FootLandmarks], time: np.ndarray,
                  settings: AnalysisSettings, file_md: Mapping[str, Any]):
    """Plates to feet: by the COP (:func:`assign_plates`), or — when an ExternalLoads file said which foot each
    force set is applied to (``plate_feet`` with ``plate_feet_source``) — to that foot, as OpenSim applies it.

    Parameters
    ----------
    plates : list of PlateSignal
        Sagittal plate loads, named like the force sets.
    feet : mapping side -> FootLandmarks
        Heel and toe per leg at the marker (or IK) frames.
    time : ndarray, shape (n,)
        s, the frames' time stamps.
    settings : AnalysisSettings
        For the load threshold.
    file_md : mapping
        The ground-reaction trial's metadata (``plate_feet``, ``plate_feet_source`` from
        :func:`mocap_id.io.external_loads.apply_external_loads`).

    Returns
    -------
    FootLoads
        As :func:`~mocap_id.kinematics.plates.assign_plates`; with an ExternalLoads file each interval's
        ``reason`` names the file and ``settings["assignment"]`` says the sets were assigned by it.
    """
    plate_feet = dict(file_md.get("plate_feet") or {}) if file_md.get("plate_feet_source") else {}
    if not plate_feet:
        return assign_plates(plates, feet, time, threshold_N=settings.plate_threshold_N)
    from mocap_id.kinematics.plates import SIDES, FootLoads

    side_of = {"right": "r", "left": "l"}
    by_side: dict[str, list[PlateSignal]] = {}
    for pl in plates:
        s = side_of[plate_feet[pl.name]]
        if s in feet:
            by_side.setdefault(s, []).append(pl)
    # one foot at a time, so each set can only go to its own foot (a tolerance no COP can exceed)
    parts = {s: assign_plates(ps, {s: feet[s]}, time, threshold_N=settings.plate_threshold_N, tolerance_m=1e9)
             for s, ps in by_side.items()}
    if not parts:
        return assign_plates([], feet, time, threshold_N=settings.plate_threshold_N)
    any_part = next(iter(parts.values()))
    n = np.asarray(time).size
    loads = {s: (parts[s] if s in parts else any_part).loads[s] for s in SIDES}
    contacts = {s: (parts[s].contacts[s] if s in parts else ()) for s in SIDES}
    src = Path(str(file_md["plate_feet_source"])).name

    def by_file(a):
        if a.side in SIDES:
            d = a.distance_r_m if a.side == "r" else a.distance_l_m
            return replace(a, reason=f"ExternalLoads {src}: set {a.plate!r} on the {plate_feet[a.plate]} foot "
                                     f"(median COP distance to its sole {d:.3f} m)")
        return replace(a, reason=f"{a.reason} (set {a.plate!r} of ExternalLoads {src})")

    assignments = tuple(sorted((by_file(a) for part in parts.values() for a in part.assignments),
                               key=lambda a: (a.start, a.plate)))
    shared = np.zeros(n, bool)
    unassigned = np.zeros(n, bool)
    for part in parts.values():
        shared |= part.shared
        unassigned |= part.unassigned
    st = {**dict(any_part.settings), "plates": [pl.name for pl in plates],
          "assignment": f"by the ExternalLoads file {file_md['plate_feet_source']} (each force set on the foot "
                        "it is applied to)", "plate_feet": plate_feet,
          "plate_thresholds_N": {k: v for part in parts.values() for k, v in part.settings["plate_thresholds_N"].items()},
          "plate_noise": {k: v for part in parts.values() for k, v in part.settings["plate_noise"].items()}}
    st.pop("tolerance_m", None)
    return FootLoads(any_part.time, loads, assignments, contacts, shared, unassigned, st)


def ik_coordinate_map(path: str | Path) -> tuple[str, str]:
    """Which shipped coordinate map fits an IK file, and why.

    Parameters
    ----------
    path : str or Path
        An OpenSim coordinates ``.mot``/``.sto``.

    Returns
    -------
    map : str
        ``"opensim_rajagopal"`` (a ``knee_angle_*_beta`` column, or knee angles mostly positive: + in flexion)
        or ``"opensim_gait2392"`` (+ in extension, or no knee columns).
    why : str
        The reason, for the results' metadata.
    """
    from mocap_id.io.opensim import read_sto

    _, _, cols = read_sto(path)
    if any(c in cols for c in ("knee_angle_r_beta", "knee_angle_l_beta")):
        return "opensim_rajagopal", "a knee_angle_*_beta column (Rajagopal 2016 family: knee angle + in flexion)"
    knees = [np.asarray(cols[c], float) for c in ("knee_angle_r", "knee_angle_l") if c in cols]
    vals = np.concatenate(knees) if knees else np.zeros(0)
    vals = vals[np.isfinite(vals)]
    if vals.size and float(np.median(vals)) > 0:
        return "opensim_rajagopal", "knee_angle_* mostly positive (knee angle + in flexion)"
    return "opensim_gait2392", ("knee_angle_* mostly negative (gait2392: + in extension)" if vals.size
                                else "no knee_angle columns; the default gait2392 map")


def is_ik_file(path: str | Path) -> bool:
    """Whether a ``.mot``/``.sto`` file holds joint coordinates (an IK result) rather than ground reactions.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    bool
        False when any column is a ``ground_force`` column.
    """
    from mocap_id.io.opensim import read_sto

    _, _, cols = read_sto(path)
    return not any("ground_force" in c for c in cols)
