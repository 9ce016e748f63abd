"""Fast tests that kill mutants benchmarks/mutation.py found alive in the model modules: each asserts an
independent value (the geometry a definition implies), not the code's own output."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from mocap_id.model.build import build_models
from mocap_id.model.rigid import PlanarInertia
from mocap_id.model.subject import VirtualSocket, able_bodied_subject


@pytest.mark.parametrize("segment, fraction", [("hip", 0.5), ("thigh", 0.5), ("thigh", 0.3), ("shank", 0.4)])
def test_a_virtual_socket_sits_where_its_segment_and_fraction_say(segment, fraction):
    """docs/FORMATS.md §Subject ``[virtual_socket]``: the socket frame lies ``fraction`` along its segment from
    the proximal joint (at the hip centre for ``hip``). At zero angles the leg hangs along −y, so the socket's
    origin is that far straight below the hip: 0 (hip), f·L_thigh (thigh), L_thigh + f·L_shank (shank), with the
    lengths the model reports. A hip socket built for a thigh one would sit 0.2 m too high. Bound 1e-12 m:
    sums of the stored lengths."""
    m = build_models(able_bodied_subject(1.75, 72.0, sex="male", socket=VirtualSocket("right", segment, fraction)))
    rm = m.full
    L = rm.spec.metadata["lengths_m"]
    data = rm.data()
    pin.framesForwardKinematics(rm.model, data, pin.neutral(rm.model))
    hip = data.oMi[rm.joint_id["hip_r"]].translation
    sock = data.oMf[rm.frame_id["socket"]].translation
    below = {"hip": 0.0, "thigh": fraction * L["thigh"], "shank": L["thigh"] + fraction * L["shank"]}[segment]
    assert sock[0] - hip[0] == pytest.approx(0.0, abs=1e-12)
    assert hip[1] - sock[1] == pytest.approx(below, abs=1e-12)
    # and the subsystem starts there: its joints are those distal to the socket
    distal = {"hip": ["hip_r", "knee_r", "ankle_r"], "thigh": ["knee_r", "ankle_r"], "shank": ["ankle_r"]}[segment]
    assert [m.sub.names[i] for i in m.sub.actuated] == distal
    assert np.isfinite(sock).all()


def test_an_able_bodied_subject_loses_no_mass_and_its_segments_add_up_to_it():
    """Mass bookkeeping (docs/FORMATS.md §summary.json ``model_metadata``): an able-bodied subject has lost no
    limb, so the fraction lost is 0 and the intact-body estimate is the measured mass; the model's bodies add up to
    it. Bound 1e-9 kg: sums of ~15 products of table fractions."""
    subject = able_bodied_subject(1.75, 72.0, sex="male", socket=VirtualSocket("right", "thigh", 0.5))
    rm = build_models(subject).full
    md = rm.spec.metadata
    assert md["fraction_lost"] == 0.0
    assert md["mass_intact_estimate_kg"] == pytest.approx(72.0, abs=1e-9)
    assert sum(j.body.mass for j in rm.spec.joints) == pytest.approx(72.0, abs=1e-9)


def test_a_table_built_in_code_with_a_com_beyond_the_segment_is_refused():
    """A ``SegmentTable`` handed over as an object (not parsed from a CSV, so not range-checked on load) with a
    thigh COM at 1.5 × its length — outside the segment — is refused when the segment set is built, naming the
    segment and the quantity (a COM must lie between the segment's ends: fraction in [0, 1])."""
    from dataclasses import replace

    from mocap_id.anthropometry import sagittal_segment_set
    from mocap_id.anthropometry.tables import parse_table
    from mocap_id.errors import ValidationError

    text = "\n".join(["# citation: a test table",
                      "segment,sex,mass_fraction,com_fraction,rg_fraction,length_fraction,proximal,distal,flag",
                      "hat,female,0.60,0.55,0.45,0.30,hip,shoulder,", "thigh,female,0.12,0.40,0.30,0.25,hip,knee,",
                      "shank,female,0.06,0.42,0.29,0.25,knee,ankle,", "foot,female,0.02,0.45,0.40,0.15,heel,toe,"])
    table = parse_table(text + "\n", source="in code", name="in_code")
    assert sagittal_segment_set("female", user_table=table).thigh.com_fraction == 0.40  # the good table builds
    bad = replace(table, rows=tuple(replace(r, com_fraction=1.5) if r.segment == "thigh" else r for r in table.rows))
    with pytest.raises(ValidationError, match="thigh com_fraction"):
        sagittal_segment_set("female", user_table=bad)


@pytest.mark.parametrize("r", [0.5, 0.35])
def test_the_residual_thigh_is_a_uniform_rod_of_the_residual_fraction(r):
    """docs/FORMATS.md §Defaults: the residual thigh is ``residual_fraction`` r of the thigh, of uniform density:
    length r·L_thigh, mass r·m_thigh, COM at its middle, I_zz = m L² / 12 about the COM (a uniform rod). Bound
    1e-12: products of the stored values."""
    from mocap_id.io.definitions import load_prosthesis
    from mocap_id.model.subject import Subject

    spec = build_models(Subject(residual_fraction=r), load_prosthesis("ampro3")).full.spec
    seg = {s.name: s for s in spec.segments}
    thigh, res = seg["thigh_l"], seg["residual_thigh_r"]  # the intact thigh is the whole segment
    assert res.length_m == pytest.approx(r * thigh.length_m, abs=1e-12)
    assert res.mass_kg == pytest.approx(r * thigh.mass_kg, abs=1e-12)
    assert res.com_m == pytest.approx((0.0, -0.5 * res.length_m), abs=1e-12)
    assert res.izz_kgm2 == pytest.approx(res.mass_kg * res.length_m ** 2 / 12.0, rel=1e-12)
    assert res.izz_kgm2 > 1e-3  # kg·m²: ~4 kg over ~0.2 m, not a point mass


def test_a_good_table_loads_without_a_warning():
    """Every column of a well-formed table is a known one: loading it warns about nothing (an 'unknown column'
    warning on the required columns would mean they are being ignored)."""
    import warnings

    from mocap_id.anthropometry.tables import parse_table

    text = "\n".join(["# citation: a test table",
                      "segment,sex,mass_fraction,com_fraction,rg_fraction,length_fraction,proximal,distal,flag",
                      "thigh,female,0.12,0.40,0.30,0.25,hip,knee,"]) + "\n"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = parse_table(text, source="in code", name="in_code")
    assert table.find("thigh", "female").mass_fraction == 0.12


def test_a_prosthesis_without_limits_allows_every_angle_torque_and_speed():
    """docs/FORMATS.md §Prosthesis: ``[limits]`` is optional; without it nothing is limited, so each range is
    (−∞, +∞) — a lower bound of +∞ would put every knee angle out of range — and each torque and speed
    bound is +∞."""
    from mocap_id.model.prosthesis import Limits

    lim = Limits()
    for lo, hi in (lim.knee_range_rad, lim.ankle_range_rad):
        assert lo == -math.inf and hi == math.inf
    assert lim.knee_torque_Nm == lim.ankle_torque_Nm == lim.velocity_rad_s == math.inf


@pytest.mark.parametrize("angle", [0.0, math.pi / 2, 0.3])
def test_planar_inertia_moved_is_a_rotation_then_a_translation(angle):
    """A body's COM c in its own frame, that frame placed at offset o and rotated by θ in the parent: the COM
    is o + R(θ) c (by hand: cos/sin), mass and I_zz about the COM unchanged. Bound 1e-15 m: one rotation."""
    body = PlanarInertia(2.0, (0.1, -0.2), 0.03)
    moved = body.moved((1.0, 2.0), angle)
    c, s = math.cos(angle), math.sin(angle)
    assert moved.com == pytest.approx((1.0 + 0.1 * c + 0.2 * s, 2.0 + 0.1 * s - 0.2 * c), abs=1e-15)
    assert (moved.mass, moved.izz) == (2.0, 0.03)
