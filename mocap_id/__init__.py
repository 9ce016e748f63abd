"""mocap_id: joint torques from human-prosthesis motion capture, full system and equivalent subsystem.

Implements Gehlhar, Reher & Ames, "Control of Separable Subsystems with Application to Prostheses"
(arXiv:1909.03102): the prosthesis torques computed from the whole human+prosthesis model equal those computed
from the prosthesis alone, given the socket's pose, velocity, acceleration and interaction wrench.
Sagittal plane only. SI units everywhere (m, kg, s, rad, N, N·m).
"""

from mocap_id._version import __version__
from mocap_id.errors import (
    DataQualityError,
    InputFileError,
    MissingFieldError,
    MissingFileError,
    MocapIdError,
    ValidationError,
)

__all__ = [
    "__version__",
    "MocapIdError",
    "InputFileError",
    "MissingFileError",
    "ValidationError",
    "MissingFieldError",
    "DataQualityError",
]
