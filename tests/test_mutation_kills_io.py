"""Fast tests that kill mutants benchmarks/mutation.py found alive in the io readers: each asserts an independent
value (the SI definition of a unit), not the code's own output."""

from __future__ import annotations

import math

import pytest

from mocap_id.io.c3d.units import _analog_unit


@pytest.mark.parametrize("written, si, factor", [
    # SI definitions (BIPM SI Brochure, 9th ed.): k = 1e3, m = 1e-3, c = 1e-2; 1 degree = π/180 rad;
    # 1 lbf = 4.4482216152605 N (exact, by the definition of the pound and g_n); g_n = 9.80665 m/s²
    ("kN", "N", 1e3), ("kNm", "N.m", 1e3), ("Nmm", "N.m", 1e-3), ("lbf", "N", 4.4482216152605),
    ("cm", "m", 1e-2), ("mm", "m", 1e-3), ("deg", "rad", math.pi / 180), ("deg/s", "rad/s", math.pi / 180),
    ("°/s", "rad/s", math.pi / 180), ("g", "m/s^2", 9.80665), ("N", "N", 1.0)])
def test_c3d_analog_units_convert_by_their_si_definition(written, si, factor):
    got_si, got_factor, status = _analog_unit(written)
    assert (got_si, status) == (si, "si")
    assert got_factor == pytest.approx(factor, rel=1e-15)


@pytest.mark.parametrize("unit, factor", [("m", 1.0), ("meters", 1.0), ("cm", 1e-2), ("centimeters", 1e-2),
                                          ("centimeter", 1e-2), ("mm", 1e-3), ("millimeters", 1e-3)])
def test_trc_length_units_are_their_si_factors(unit, factor):
    """TRC ``Units`` → metres by the SI prefixes (c = 1e-2, m = 1e-3)."""
    from mocap_id.io.opensim.trc import TRC_LENGTH_UNITS

    assert TRC_LENGTH_UNITS[unit] == pytest.approx(factor, rel=1e-15)
