"""OpenSim files: TRC markers, MOT/STO coordinates and ground reactions, and writers for all three.

Readers return a :class:`~mocap_id.io.trial.Trial` in SI units (m, rad, N, N·m) and the file's own lab axes
(OpenSim: x forward, y up, z right — the project's axes too, docs/NOTATION.md §Conventions). What the file
said (units, ``inDegrees``, header keys, frame numbers) is kept in ``Trial.metadata``. Writers produce files
in SI units, written atomically (a temporary file in the same folder, then :func:`os.replace`), that
``opensim.TimeSeriesTable`` / ``opensim.TimeSeriesTableVec3`` read back with the same values (checked in
``tests/test_opensim_io.py``).

Formats, as this package reads and writes them:

TRC (marker positions, tab-separated)
    line 1 ``PathFileType  4  (X/Y/Z)  <file name>``; line 2 header keys (``DataRate CameraRate NumFrames
    NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames``); line 3 one value per key; line 4
    ``Frame#  Time  <marker>  ""  ""  <marker> ...``; line 5 ``""  ""  X1 Y1 Z1 X2 ...``; then (after optional
    blank lines) one row per frame: frame number, time in s, 3 coordinates per marker in ``Units``. An empty
    cell or ``NaN`` is a missing sample. The writer writes ``NaN`` (OpenSim 4.6 refuses rows whose *trailing*
    cells are empty).
MOT / STO (OpenSim Storage, version 1)
    a free first line (the table's name), ``key=value`` lines (``version``, ``nRows``, ``nColumns`` counting
    the time column, ``inDegrees=yes|no``, anything else), a line ``endheader``, a tab-separated line of
    column labels starting with ``time``, then one row per sample.

Coordinate conventions are mapped explicitly here, at the I/O edge (docs/NOTATION.md §Foreign conventions):
see :func:`read_mot` and the shipped maps ``specs/opensim_gait2392.toml`` and
``specs/opensim_rajagopal.toml``.

Modules: :mod:`~mocap_id.io.opensim.trc` (reading TRC), :mod:`~mocap_id.io.opensim.storage` (reading STO/MOT,
coordinate maps, GRF .mot), :mod:`~mocap_id.io.opensim.writers` (all writers) and
:mod:`~mocap_id.io.opensim._common` (helpers they share). This package re-exports their public names.
"""

from __future__ import annotations

from mocap_id.io.opensim.storage import (
    DEFAULT_COORDINATE_MAP,
    load_coordinate_map,
    read_grf_mot,
    read_mot,
    read_sto,
)
from mocap_id.io.opensim.trc import TRC_LENGTH_UNITS as TRC_LENGTH_UNITS  # public, outside __all__ as before
from mocap_id.io.opensim.trc import read_trc
from mocap_id.io.opensim.writers import write_mot, write_sto, write_trc

__all__ = [
    "DEFAULT_COORDINATE_MAP",
    "load_coordinate_map",
    "read_grf_mot",
    "read_mot",
    "read_sto",
    "read_trc",
    "write_mot",
    "write_sto",
    "write_trc",
]
