"""In-memory motion-capture trial: what a reader returns, in the file's own lab axes but SI units.

Readers (``mocap_id.io.c3d``, ``mocap_id.io.opensim``, ``mocap_id.io.delimited``) convert units once, here at
the I/O edge, and record what the file said in :attr:`Trial.metadata`. Axis conventions are *not* changed by
readers: the lab → sagittal-frame mapping is a separate, reported step (``mocap_id.kinematics.frame``).

Arrays are time-first, ``(n_samples, 3)`` for 3-D vectors. Missing marker samples are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np


@dataclass(frozen=True)
class Event:
    """A gait event read from a file or detected.

    Attributes
    ----------
    label : str
        e.g. ``"Foot Strike"``, ``"Foot Off"``, or a file label such as ``"LHS"``.
    context : str
        Side as written in the file, e.g. ``"Left"``, ``"Right"`` or ``""``.
    time : float
        Seconds, on the trial's time axis.
    source : str
        ``"file"``, ``"plate"`` or ``"kinematics"``.
    """

    label: str
    context: str
    time: float
    source: str = "file"


@dataclass(frozen=True)
class ForcePlate:
    """Ground reaction measured by one force platform, in the lab frame, SI units.

    ``force`` is the force **on the body standing on the plate, exerted by the ground** (the reaction), i.e.
    the negative of what the plate itself measures; ``cop`` is the centre of pressure on the plate surface
    (NaN where the plate is unloaded, |F_vertical| below ``threshold_N``); ``free_moment`` is the moment about
    the COP, on the body (only its component normal to the plate is non-zero for a standard plate).

    Attributes
    ----------
    name : str
    time : ndarray, shape (n,)
        Seconds.
    force : ndarray, shape (n, 3)
        N.
    cop : ndarray, shape (n, 3)
        m.
    free_moment : ndarray, shape (n, 3)
        N·m.
    plate_type : int or None
        C3D FORCE_PLATFORM:TYPE (1-4), None for plates read from text files.
    corners : ndarray, shape (4, 3), or None
        m, lab frame.
    threshold_N : float
        Load below which the COP is undefined (NaN).
    """

    name: str
    time: np.ndarray
    force: np.ndarray
    cop: np.ndarray
    free_moment: np.ndarray
    plate_type: int | None = None
    corners: np.ndarray | None = None
    threshold_N: float = 20.0

    @property
    def rate(self) -> float:
        """Sampling rate in Hz (from the median time step)."""
        return float(1.0 / np.median(np.diff(self.time))) if self.time.size > 1 else float("nan")


@dataclass(frozen=True)
class Trial:
    """A motion-capture trial as read from disk.

    Attributes
    ----------
    source : str
        Path (or label) it came from; used in every error message.
    time : ndarray, shape (n,)
        Seconds, time stamps of the marker frames (may be non-uniform for text files).
    markers : Mapping[str, ndarray of shape (n, 3)]
        Marker positions in metres, lab frame, NaN where missing.
    analog_time : ndarray, shape (m,)
        Seconds, time stamps of the analog samples (empty if none).
    analogs : Mapping[str, ndarray of shape (m,)]
        Scaled analog channels in the units listed in ``analog_units`` (converted to SI where the unit is known).
    analog_units : Mapping[str, str]
    force_plates : tuple of ForcePlate
    events : tuple of Event
    coordinates : Mapping[str, ndarray of shape (n,)]
        Joint coordinates read directly (an OpenSim IK file), in rad / m, named as in the file or mapped.
    metadata : Mapping[str, Any]
        What the file said: units, rates, plate types and origins, vertical axis hints, first/last frame, ...
    """

    source: str
    time: np.ndarray
    markers: Mapping[str, np.ndarray] = field(default_factory=dict)
    analog_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    analogs: Mapping[str, np.ndarray] = field(default_factory=dict)
    analog_units: Mapping[str, str] = field(default_factory=dict)
    force_plates: tuple[ForcePlate, ...] = ()
    events: tuple[Event, ...] = ()
    coordinates: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of marker frames."""
        return int(self.time.shape[0])

    @property
    def rate(self) -> float:
        """Marker frame rate in Hz (from the median time step)."""
        return float(1.0 / np.median(np.diff(self.time))) if self.time.size > 1 else float("nan")
