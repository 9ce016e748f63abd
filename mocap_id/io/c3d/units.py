"""Units written in C3D files and their SI factors: lengths (POINT:UNITS, plate positions), analog units,
and the mm-or-m guess from a coordinate span when POINT:UNITS is missing or unknown.

Tables only, apart from :mod:`mocap_id.io.c3d.reader` so that the conversion code there reads without them
and a new spelling of a unit is added in one place.
"""

from __future__ import annotations

import math

_LENGTH = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "dm": 0.1, "in": 0.0254, "inch": 0.0254,
           "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
           "millimeter": 1e-3, "millimeters": 1e-3, "millimetre": 1e-3, "millimetres": 1e-3}

# written unit -> (SI unit, factor); keys are compared after stripping blanks, case matters where it must
_ANALOG_UNITS: dict[str, tuple[str, float]] = {
    **{k: ("N", 1.0) for k in ("N", "n", "nt", "Nt", "NT", "newton", "Newton", "newtons", "Newtons")},
    "kN": ("N", 1e3),
    "lbf": ("N", 4.4482216152605),
    **{k: ("N.m", 1.0) for k in ("Nm", "N.m", "N*m", "N·m", "N-m", "Nxm", "ntm", "NM")},
    **{k: ("N.m", 1e-3) for k in ("Nmm", "N.mm", "N*mm", "N·mm", "N-mm", "ntmm", "NMM", "Nxmm")},
    "kNm": ("N.m", 1e3),
    **{k: ("m", v) for k, v in _LENGTH.items()},
    **{k: ("rad", math.pi / 180.0) for k in ("deg", "degree", "degrees", "°", "Deg")},
    "rad": ("rad", 1.0),
    **{k: ("rad/s", math.pi / 180.0) for k in ("deg/s", "°/s", "dps", "deg.s-1")},
    **{k: ("rad/s", 1.0) for k in ("rad/s", "rad.s-1")},
    **{k: ("m/s^2", 1.0) for k in ("m/s^2", "m/s2", "m/s²", "m.s-2", "m/s/s")},
    "g": ("m/s^2", 9.80665),
    "V": ("V", 1.0),
    "v": ("V", 1.0),
}
# Units kept as written (not converted) although a conversion is obvious: the brief keeps mV as recorded.
_KEPT_UNITS = {"mV", "uV", "µV", "microV"}


def _analog_unit(written: str) -> tuple[str, float, str]:
    """Map a written analog unit to ``(unit in the Trial, factor, status)``; status is si|kept|unknown."""
    key = written.strip()
    if key in _ANALOG_UNITS:
        si, factor = _ANALOG_UNITS[key]
        return si, factor, "si"
    if key in _KEPT_UNITS:
        return key, 1.0, "kept"
    return key, 1.0, "unknown"


def _length_factor(unit: str) -> float | None:
    return _LENGTH.get(unit.strip().lower()) if unit.strip() else None


def _guess_length_unit(span: float) -> str:
    """Guess mm or m from the extent of a set of coordinates (lab or plate), in file units.

    A gait lab or force plate spans 0.2-20 m; in mm that is 200-20000. Anything above 20 units is mm.
    """
    return "mm" if span > 20.0 else "m"
