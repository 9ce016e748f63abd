"""Kinematics: markers -> sagittal frame -> joint coordinates; filtering; differentiation."""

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

__all__ = [
    "Derivatives",
    "Smoothed",
    "central_differences",
    "differentiate",
    "smooth_like",
    "window_average",
    "winter_correction",
    "zero_lag_butterworth",
]
