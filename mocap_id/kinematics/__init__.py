"""Kinematics: markers -> sagittal frame -> joint coordinates; filtering and differentiation; force plates to
feet; gait events, strides, domains and spatiotemporal parameters. Math core: no file I/O, CLI or plotting.

The names below load on first use, so that importing one light module of this floor (its defaults, say) does not
import scipy with the rest.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "JointCoordinates": "coordinates", "coordinates_from_landmarks": "coordinates",
    "landmarks_from_coordinates": "coordinates", "segment_lengths_from_static": "coordinates",
    "Derivatives": "derivatives", "Smoothed": "derivatives", "central_differences": "derivatives",
    "differentiate": "derivatives", "smooth_like": "derivatives", "window_average": "derivatives",
    "winter_correction": "derivatives", "zero_lag_butterworth": "derivatives",
    "GaitEvent": "events", "GaitEvents": "events", "events_from_kinematics": "events",
    "events_from_plates": "events", "map_file_events": "events", "merge_events": "events",
    "SagittalFrame": "frame", "detect_sagittal_frame": "frame",
    "coordinates_from_ik": "ik",
    "MarkerMap": "markers", "landmarks": "markers",
    "FootLandmarks": "plates", "FootLoads": "plates", "PlateSignal": "plates", "assign_plates": "plates",
    "domains": "gait_cycles", "normalize_strides": "gait_cycles", "spatiotemporal": "gait_cycles",
    "strides": "gait_cycles", "symmetry_index": "gait_cycles",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'mocap_id.kinematics' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"mocap_id.kinematics.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
