"""Kinematics: markers -> sagittal frame -> joint coordinates; filtering and differentiation; force plates to
feet; gait events, strides, domains and spatiotemporal parameters. Math core: no file I/O, CLI or plotting."""

from mocap_id.kinematics.coordinates import (
    JointCoordinates,
    coordinates_from_landmarks,
    landmarks_from_coordinates,
    segment_lengths_from_static,
)
from mocap_id.kinematics.derivatives import (
    Derivatives,
    Smoothed,
    central_differences,
    differentiate,
    smooth_like,
    window_average,
    winter_correction,
    zero_lag_butterworth,
)
from mocap_id.kinematics.events import (
    GaitEvent,
    GaitEvents,
    events_from_kinematics,
    events_from_plates,
    map_file_events,
    merge_events,
)
from mocap_id.kinematics.frame import SagittalFrame, detect_sagittal_frame
from mocap_id.kinematics.ik import coordinates_from_ik
from mocap_id.kinematics.markers import MarkerMap, landmarks
from mocap_id.kinematics.plates import FootLandmarks, FootLoads, PlateSignal, assign_plates

# The public function ``strides`` shadows its submodule as an attribute of this package: reach the module by
# ``from mocap_id.kinematics.strides import ...``, not ``from mocap_id.kinematics import strides``.
from mocap_id.kinematics.strides import (
    domains,
    normalize_strides,
    spatiotemporal,
    strides,
    symmetry_index,
)

__all__ = [
    "Derivatives", "Smoothed", "central_differences", "differentiate", "smooth_like", "window_average",
    "winter_correction", "zero_lag_butterworth",
    "SagittalFrame", "detect_sagittal_frame", "MarkerMap", "landmarks",
    "JointCoordinates", "coordinates_from_landmarks", "coordinates_from_ik", "landmarks_from_coordinates", "segment_lengths_from_static",
    "FootLandmarks", "FootLoads", "PlateSignal", "assign_plates",
    "GaitEvent", "GaitEvents", "domains", "events_from_kinematics", "events_from_plates", "map_file_events",
    "merge_events", "normalize_strides", "spatiotemporal", "strides", "symmetry_index",
]
