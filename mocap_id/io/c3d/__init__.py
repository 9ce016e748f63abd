"""Read and write C3D files with ezc3d, guarded so that a hostile file cannot crash or freeze the caller.

Reading happens in three steps:

1. **Pre-pass** (pure Python, about a millisecond): the 512-byte header and the parameter section are
   checked against the C3D layout (key byte 0x50, parameter block, processor type 84/85/86, data start,
   every parameter record inside its own bounds, ANALOG:RATE/SCALE/OFFSET present when there are analogs)
   and the file size is compared with the frames the header promises. A renamed text file, an empty or a
   truncated file is refused here with an :class:`~mocap_id.errors.InputFileError` that says what is wrong
   ("the header promises frames 1-487 ... but the file holds 240"); ezc3d 1.7 would silently read the 240.
2. **ezc3d** runs in a persistent worker process: a fresh interpreter started once with ``subprocess`` and
   reused (no ``fork`` of a parent that may hold pinocchio and BLAS threads; no ``multiprocessing`` spawn,
   which re-imports the caller's ``__main__``). Each request has a timeout; a segfault or a hang of ezc3d
   becomes an ``InputFileError`` ("ezc3d crashed (signal 11, SIGSEGV) reading ...") and the next call starts
   a new worker. ``isolate=False`` reads in-process, for trusted files.
3. **Conversion** to :class:`~mocap_id.io.trial.Trial` in the caller: SI units, NaN for invalid marker
   samples, force on the body by the ground, COP NaN below a load threshold, events,
   docs/FORMATS.md §Sensor channels, and metadata recording what the file said.

Force-platform conventions (checked against ezc3d's ``src/modules/ForcePlatforms.cpp``, c3d.org's
FORCE_PLATFORM:ORIGIN page and the files in ``../shared/data``):

* The plate frame comes from ``FORCE_PLATFORM:CORNERS``: x = c1 - c2, y = c1 - c4, z = x × y. With the C3D
  corner numbering this z axis points *down into the plate*; every plate in the shared files agrees.
* ezc3d moves the channel moments to the centre of the plate surface with ``M_c = M_o + F × ORIGIN``, so
  ``ORIGIN`` is the vector from the transducer origin to the centre of the working surface, in plate axes.
  The transducer lies below the surface and z points down, so its z is negative (c3d.org: "the sign entered
  in ORIGIN(3) will be negative"). When z > 0, ezc3d silently negates the whole vector (types 1-4). This
  reader reports that case (:class:`C3DWarning`, ``metadata["plates"][i]["origin_sign_corrected"]``) and
  keeps ezc3d's correction. ``Sample02_pc_real.c3d`` (Vicon-style), ``Qualisys.c3d`` and ``BTS.c3d`` do it.
* ezc3d returns the force *as stored in the channels*, rotated to the lab. Manufacturers differ: the
  AMTI-style type 2/4 files here store the reaction (vertical component up when loaded), the Kistler type-3
  file the action (down). ``plate_force_convention="auto"`` decides per plate from the data, since the
  ground can only push: the sign makes the loaded samples point along the plate's upward normal (-z).
  The decision is recorded per plate.

Modules: :mod:`~mocap_id.io.c3d.prepass` (step 1), :mod:`~mocap_id.io.c3d.worker` (step 2),
:mod:`~mocap_id.io.c3d.reader` (step 3 and :func:`read_c3d`), :mod:`~mocap_id.io.c3d.units` (unit tables),
:mod:`~mocap_id.io.c3d.writer` (:func:`write_c3d`, :func:`write_c3d_with_points`). This package re-exports
their public names.
"""

from __future__ import annotations

from mocap_id.io.c3d.reader import (
    SENSOR_CHANNELS,
    C3DWarning,
    load_channel_map,
    read_c3d,
    require_channels,
    require_markers,
)
from mocap_id.io.c3d.worker import shutdown_reader, warm_up_reader
from mocap_id.io.c3d.writer import write_c3d, write_c3d_with_points

__all__ = [
    "SENSOR_CHANNELS",
    "C3DWarning",
    "load_channel_map",
    "read_c3d",
    "require_channels",
    "require_markers",
    "shutdown_reader",
    "warm_up_reader",
    "write_c3d",
    "write_c3d_with_points",
]
