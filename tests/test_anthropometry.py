"""Body-segment tables and the sagittal segment set (mocap_id.anthropometry).

What would break these tests: a transcription slip in a shipped table, a lost citation or flag, a loader that
accepts bad user files or names the wrong place, a segment set that does not sum to 1, takes a number from the
wrong table/row, or drops the notes every report must show.

Tolerances used below (each test names its own):

* ``EXACT`` 1e-12 — sums of decimal table entries evaluated in binary floating point; the entries themselves
  sum exactly in decimal, so only float rounding (~1e-16 per operation) remains.
* ``RG_TOL`` 0.002 — Winter's fractions are printed with 3 decimals (±0.0005 each); sqrt(rg² + com²) has
  partial derivatives ≤ 1, so rounding of rg and com moves it by ≤ 0.001 and the listed Rg_prox is off by
  ≤ 0.0005: 1.5e-3 < 2e-3. A slip in the second decimal of any of the three numbers exceeds it.
* ``MM_TOL`` 5e-7 — the shipped de Leva length fractions are mm / reference stature rounded to 6 decimals.
* ``FOUR_DEC`` 5e-5 — half a unit in the 4th decimal, the precision of the reference note's derived table.
"""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest

from mocap_id.anthropometry import (
    MODEL_SEGMENTS,
    PRESETS,
    SHIPPED_TABLES,
    SagittalSegmentSet,
    SegmentTable,
    load_table,
    sagittal_segment_set,
)
from mocap_id.anthropometry.tables import flag_parts
from mocap_id.errors import (
    InputFileError,
    MissingFieldError,
    MissingFileError,
    MocapIdError,
    ValidationError,
)

EXACT = 1e-12
RG_TOL = 0.002
MM_TOL = 5e-7
FOUR_DEC = 5e-5

HEADER = "segment,sex,mass_fraction,com_fraction,rg_fraction,length_fraction,proximal,distal,flag"
GOOD_ROWS = [
    "hat,female,0.60,0.55,0.45,0.30,hip,shoulder,",
    "thigh,female,0.12,0.40,0.30,0.25,hip,knee,",
    "shank,female,0.06,0.42,0.29,0.25,knee,ankle,",
    "foot,female,0.02,0.45,0.40,0.15,heel,toe,",
]


def write_table(tmp_path, rows, header=HEADER, name="user_table.csv", comments=("# citation: a test table",)):
    path = tmp_path / name
    path.write_text("\n".join([*comments, header, *rows]) + "\n", encoding="utf-8")
    return path


def mass(table: SegmentTable, segment: str, sex: str) -> float:
    row = table.find(segment, sex)
    assert row is not None and row.mass_fraction is not None, (segment, sex)
    return row.mass_fraction


# --------------------------------------------------------------------------------------------- shipped tables


@pytest.mark.parametrize("name", SHIPPED_TABLES)
def test_shipped_table_carries_citation_units_and_flags(name):
    table = load_table(name)
    assert table.shipped and table.name == name
    assert table.citation and table.doi, "citation and DOI line must stay in the header"
    assert "units" in table.header and "stature" in table.header["units"]
    assert "found" in table.header and "confidence" in table.header
    assert table.flags, "the known flags must travel with the table"
    assert table.source.endswith(f"{name}.csv")
    frame = table.to_frame()
    assert len(frame) == len(table) > 10
    assert not frame.duplicated(["segment", "sex"]).any()


def test_every_packaged_csv_is_a_shipped_table():
    data = resources.files("mocap_id.anthropometry") / "data"
    names = sorted(p.name.removesuffix(".csv") for p in data.iterdir() if p.name.endswith(".csv"))
    assert names == sorted(SHIPPED_TABLES)


@pytest.mark.parametrize("name", SHIPPED_TABLES)
def test_shipped_fractions_in_range(name):
    frame = load_table(name).to_frame()
    for column, low, high in (("mass_fraction", 0, 1), ("com_fraction", 0, 1), ("length_fraction", 0, 1)):
        values = frame[column].dropna().to_numpy(dtype=float)
        assert values.size and np.all((values >= low) & (values <= high)), column
    rg = frame["rg_fraction"].dropna().to_numpy(dtype=float)
    assert np.all((rg > 0) & (rg <= 1.5))


@pytest.mark.parametrize("sex", ["male", "female", "average"])
def test_plagenhoef_part_totals_add_up(sex):
    """Total Leg = thigh + shank + foot, Leg & Foot = shank + foot, Forearm & Hand = forearm + hand (EXACT)"""
    t = load_table("plagenhoef1983")
    assert mass(t, "total_leg", sex) == pytest.approx(
        mass(t, "thigh", sex) + mass(t, "shank", sex) + mass(t, "foot", sex), abs=EXACT
    )
    assert mass(t, "shank_foot", sex) == pytest.approx(
        mass(t, "shank", sex) + mass(t, "foot", sex), abs=EXACT
    )
    assert mass(t, "forearm_hand", sex) == pytest.approx(
        mass(t, "forearm", sex) + mass(t, "hand", sex), abs=EXACT
    )


def test_plagenhoef_known_inconsistencies_are_kept_and_flagged():
    t = load_table("plagenhoef1983")
    parts_f = mass(t, "upper_arm", "female") + mass(t, "forearm", "female") + mass(t, "hand", "female")
    assert mass(t, "total_arm", "female") == pytest.approx(parts_f, abs=EXACT)
    # male Total Arm is listed 5.70 although its parts sum to 5.77: kept as sourced, and flagged
    parts_m = mass(t, "upper_arm", "male") + mass(t, "forearm", "male") + mass(t, "hand", "male")
    assert mass(t, "total_arm", "male") == pytest.approx(0.0570, abs=EXACT)
    assert parts_m == pytest.approx(0.0577, abs=EXACT)
    assert "5.77" in t.find("total_arm", "male").flag
    # Whole Trunk includes head & neck; its COM is unknown by sex (average 59.95 % only)
    for sex in ("male", "female"):
        row = t.find("whole_trunk", sex)
        assert "head & neck" in row.flag and row.com_fraction is None
    assert t.find("whole_trunk", "average").com_fraction == pytest.approx(0.5995, abs=EXACT)
    # UMN's 8.96 is a typo of 8.26: the shipped value is 8.26, the typo is named
    head_m = t.find("head_neck", "male")
    assert head_m.mass_fraction == pytest.approx(0.0826, abs=EXACT) and "8.96" in head_m.flag
    # the 1c lengths are flagged low confidence row by row
    for sex in ("male", "female", "average"):
        assert "low confidence" in t.find("thigh", sex).flag
    # no Plagenhoef-derived source has radii of gyration
    assert all(r.rg_fraction is None for r in t.rows)


def test_winter_whole_body_and_hat_sums():
    """0.081 + 0.497 + 2×0.050 + 2×0.161 = 1.000 and HAT = head&neck + trunk + 2 arms = 0.678 (EXACT)."""
    t = load_table("winter2009")
    whole = (
        mass(t, "head_neck", "average")
        + mass(t, "trunk", "average")
        + 2 * mass(t, "total_arm", "average")
        + 2 * mass(t, "total_leg", "average")
    )
    assert whole == pytest.approx(1.0, abs=EXACT)
    hat = mass(t, "head_neck", "average") + mass(t, "trunk", "average") + 2 * mass(t, "total_arm", "average")
    assert mass(t, "hat", "average") == pytest.approx(hat, abs=EXACT)
    leg = mass(t, "thigh", "average") + mass(t, "shank", "average") + mass(t, "foot", "average")
    assert mass(t, "total_leg", "average") == pytest.approx(leg, abs=EXACT)


@pytest.mark.parametrize("segment", ["thigh", "shank", "foot", "hat", "trunk_head_neck", "head_neck"])
def test_winter_radius_about_proximal_end_is_parallel_axis_consistent(segment):
    """Transcription check: Rg_prox = sqrt(Rg_cg² + COM_prox²) within RG_TOL (3-decimal rounding, see top)."""
    row = load_table("winter2009").find(segment, "average")
    assert abs(math.hypot(row.rg_fraction, row.com_fraction) - row.value("rg_prox_fraction")) <= RG_TOL


def test_winter_flags_stay_truthful():
    t = load_table("winter2009")
    head = t.find("head_neck", "average")
    assert head.value("rg_prox_fraction") == pytest.approx(1.116, abs=EXACT) and "0.116" in head.flag
    # Total leg really does not satisfy the identity (by more than twice RG_TOL), and says so
    leg = t.find("total_leg", "average")
    assert abs(math.hypot(leg.rg_fraction, leg.com_fraction) - leg.value("rg_prox_fraction")) > 2 * RG_TOL
    assert "parallel-axis" in leg.flag


def test_winter_segment_lengths_are_landmark_differences():
    """Fig. 4.1: thigh = hip − knee height, shank = knee − ankle height, HAT link = shoulder − hip (EXACT)."""
    t = load_table("winter2009")

    def L(name):
        return t.find(name, "average").length_fraction

    assert L("thigh") == pytest.approx(L("hip_height") - L("knee_height"), abs=EXACT)
    assert L("shank") == pytest.approx(L("knee_height") - L("ankle_height"), abs=EXACT)
    assert L("hat") == pytest.approx(L("shoulder_height") - L("hip_height"), abs=EXACT)
    assert (L("ankle_height"), L("foot_length")) == (0.039, 0.152)


@pytest.mark.parametrize("sex, stature_mm", [("male", 1741.0), ("female", 1735.0)])
def test_deleva_lengths_are_mm_over_reference_stature(sex, stature_mm):
    t = load_table("deleva1996")
    rows = [r for r in t.rows if r.sex == sex]
    assert len(rows) == 21
    for r in rows:
        assert r.length_fraction == pytest.approx(r.value("length_mm") / stature_mm, abs=MM_TOL), r.segment


def test_deleva_lengths_match_the_reference_note_table():
    """Independent: the 4-decimal fractions of the reference note (male ones also in a public robot model)."""
    expected = {
        ("head", "male"): 0.1168,
        ("head", "female"): 0.1154,
        ("trunk_cerv", "male"): 0.3465,
        ("trunk_cerv", "female"): 0.3544,
        ("trunk_mids", "male"): 0.2961,
        ("trunk_mids", "female"): 0.2870,
        ("thigh", "male"): 0.2425,
        ("thigh", "female"): 0.2124,
        ("shank", "male"): 0.2493,
        ("shank", "female"): 0.2492,
        ("foot", "male"): 0.1482,
        ("foot", "female"): 0.1316,
    }
    t = load_table("deleva1996")
    for (segment, sex), value in expected.items():
        assert t.find(segment, sex).length_fraction == pytest.approx(value, abs=FOUR_DEC), (segment, sex)


@pytest.mark.parametrize("sex, total", [("male", 1.0000), ("female", 0.9999)])
def test_deleva_main_rows_sum_and_alternates_repeat_parent_mass(sex, total):
    t = load_table("deleva1996")
    limbs = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
    whole = mass(t, "head", sex) + mass(t, "trunk", sex) + 2 * sum(mass(t, s, sex) for s in limbs)
    assert whole == pytest.approx(total, abs=EXACT)
    for alternate, parent in (("head_cerv", "head"), ("trunk_cerv", "trunk"), ("shank_ajc", "shank")):
        assert mass(t, alternate, sex) == mass(t, parent, sex)
    assert any("INFERENCE" in f for f in t.flags)  # r_trans as the sagittal-rotation radius


def test_flag_parts_keep_only_the_columns_used():
    text = "mass: listed 5.70 | length: low confidence | Leg & Foot row"
    assert flag_parts(text, ("mass_fraction",)) == ("mass: listed 5.70", "Leg & Foot row")
    assert flag_parts(text) == ("mass: listed 5.70", "length: low confidence", "Leg & Foot row")


# ----------------------------------------------------------------------------------------- user table loading


def test_user_table_loads_and_keeps_its_path(tmp_path):
    path = write_table(tmp_path, GOOD_ROWS)
    table = load_table(path)
    assert not table.shipped and table.source == str(path) and table.label == str(path)
    assert table.citation == "a test table"
    assert table.find("thigh", "female").com_fraction == 0.40
    assert table.find("thigh", "male") is None


def _drop_column(header, rows, column):
    index = header.split(",").index(column)

    def drop(line):
        return ",".join(c for i, c in enumerate(line.split(",")) if i != index)

    return drop(header), [drop(r) for r in rows]


def _replace(rows, index, old, new):
    rows = list(rows)
    assert old in rows[index]
    rows[index] = rows[index].replace(old, new, 1)
    return rows


# line numbers: 1 = comment, 2 = header, 3.. = GOOD_ROWS
BAD_TABLES = {
    "missing column": (
        *_drop_column(HEADER, GOOD_ROWS, "rg_fraction"),
        MissingFieldError,
        ["line 2", "'rg_fraction'"],
    ),
    "fraction 1.5": (
        HEADER,
        _replace(GOOD_ROWS, 1, "0.40", "1.5"),
        ValidationError,
        ["line 4", "thigh", "com_fraction", "1.5", "[0, 1]"],
    ),
    "negative mass": (
        HEADER,
        _replace(GOOD_ROWS, 2, "0.06", "-0.06"),
        ValidationError,
        ["line 5", "shank", "mass_fraction", "-0.06"],
    ),
    "non-numeric cell": (
        HEADER,
        _replace(GOOD_ROWS, 3, "0.40", "abc"),
        ValidationError,
        ["line 6", "foot", "rg_fraction", "'abc'", "expected a number"],
    ),
    "unknown sex": (
        HEADER,
        _replace(GOOD_ROWS, 0, "female", "F"),
        ValidationError,
        ["line 3", "column 'sex'", "'F'", "male, female, average"],
    ),
    "duplicate row": (
        HEADER,
        [*GOOD_ROWS, "thigh,female,0.11,0.41,0.31,0.24,hip,knee,"],
        ValidationError,
        ["line 7", "duplicated", "line 4", "thigh"],
    ),
    "zero radius": (
        HEADER,
        _replace(GOOD_ROWS, 1, "0.30,0.25", "0,0.25"),
        ValidationError,
        ["line 4", "rg_fraction", "(0, 1.5]"],
    ),
    "length 1.0": (
        HEADER,
        _replace(GOOD_ROWS, 1, "0.25,hip", "1.0,hip"),
        ValidationError,
        ["line 4", "length_fraction", "(0, 1)"],
    ),
    "not finite": (
        HEADER,
        _replace(GOOD_ROWS, 1, "0.12", "nan"),
        ValidationError,
        ["line 4", "mass_fraction"],
    ),
    "ragged row": (
        HEADER,
        _replace(GOOD_ROWS, 1, "hip,knee,", "hip,knee,,extra"),
        InputFileError,
        ["line 4", "10 cells, expected 9"],
    ),
    "bad segment name": (
        HEADER,
        _replace(GOOD_ROWS, 1, "thigh", "Upper Leg"),
        ValidationError,
        ["line 4", "column 'segment'", "snake_case"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_TABLES))
def test_bad_user_table_is_refused_with_file_and_place(tmp_path, case):
    header, rows, error, fragments = BAD_TABLES[case]
    path = write_table(tmp_path, rows, header=header, name="bad_table.csv")
    with pytest.raises(error) as info:
        load_table(path)
    assert isinstance(info.value, MocapIdError)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(MissingFileError) as info:
        load_table(tmp_path / "nope.csv")
    assert "nope.csv" in str(info.value) and "winter2009" in str(info.value)
    assert isinstance(info.value, FileNotFoundError)
    only_comments = tmp_path / "empty.csv"
    only_comments.write_text("# citation: nothing here\n", encoding="utf-8")
    with pytest.raises(InputFileError, match="no CSV header row"):
        load_table(only_comments)
    header_only = write_table(tmp_path, [], name="header_only.csv")
    with pytest.raises(InputFileError, match="no data rows"):
        load_table(header_only)


def test_unknown_columns_warn_but_load(tmp_path):
    path = write_table(tmp_path, [r + ",x" for r in GOOD_ROWS], header=HEADER + ",comment")
    with pytest.warns(UserWarning, match="comment"):
        table = load_table(path)
    assert len(table) == 4


# ----------------------------------------------------------------------------------- the sagittal segment set


def test_default_set_is_the_spec_default_for_the_paper_subject():
    """docs/FORMATS.md §Defaults for the paper's female subject: numbers straight from the tables, provenance
    recorded."""
    s = sagittal_segment_set()
    assert isinstance(s, SagittalSegmentSet) and s.preset == "paper" and s.sex == "female"
    expected = {  # mass, com, rg, length
        "hat": (0.5320 + 2 * 0.0497, 0.626, 0.496, 0.288),
        "thigh": (0.1175, 0.428, 0.323, 0.245),
        "shank": (0.0535, 0.419, 0.302, 0.246),
        "foot": (0.0133, 0.50, 0.475, 0.152),
    }
    for name, (m, c, rg, L) in expected.items():
        seg = s.segments[name]
        assert (seg.mass_fraction, seg.com_fraction, seg.rg_fraction, seg.length_fraction) == pytest.approx(
            (m, c, rg, L),
            abs=1e-9,  # 1e-9: raw sum is 1.0000 in decimal, the rescale only touches float rounding
        ), name
    assert (s.ankle_height, s.foot_length, s.heel_fraction) == (0.039, 0.152, 0.2)
    assert s.foot.length_fraction == s.foot_length
    # provenance: table, row and derivation
    assert "whole_trunk/female" in s.hat.mass_source and "total_arm/female" in s.hat.mass_source
    assert "derived" in s.hat.mass_source
    assert s.hat.com_source.startswith("winter2009: hat/average")
    assert s.thigh.mass_source.startswith("plagenhoef1983: thigh/female")
    assert s.thigh.rg_source.startswith("winter2009: thigh/average")
    assert s.foot.length_source.startswith("winter2009: foot_length/average")
    assert "assumption" in s.heel_fraction_source
    assert set(s.tables) == {"plagenhoef1983", "winter2009"}


def test_default_notes_say_what_stands_in_for_what():
    notes = " ".join(sagittal_segment_set().notes)
    assert "Erdmann" in notes and "stand-in" in notes and "winter2009" in notes
    assert "Whole Trunk + 2 × Total Arm" in notes
    assert "raw sum" in notes and "1.0000" in notes
    assert "heel_fraction 0.2" in notes and "assumption" in notes
    # flags of Plagenhoef lengths are not quoted: those lengths are not used
    assert "plagenhoef1983 thigh/female" not in notes
    # ... but the flag of a row that is used, for the column used, is
    assert "flag of plagenhoef1983 whole_trunk/female" in notes


# de Leva gives male and female only: its "average" is refused (test_deleva_average_is_refused...)
ALL_SETS = [
    (p, x) for p in PRESETS for x in ("female", "male", "average") if (p, x) != ("deleva1996", "average")
]


@pytest.mark.parametrize("preset, sex", ALL_SETS)
def test_every_intact_body_set_sums_to_one_with_fractions_in_range(preset, sex):
    s = sagittal_segment_set(sex, preset=preset)
    assert s.mass_sum == pytest.approx(1.0, abs=EXACT)
    assert s.raw_mass_sum * s.mass_scale == pytest.approx(1.0, abs=EXACT)
    for seg in s.segments.values():
        assert 0.0 <= seg.com_fraction <= 1.0
        assert 0.0 < seg.rg_fraction <= 1.5 and 0.0 < seg.length_fraction < 1.0
        assert seg.mass_fraction == pytest.approx(seg.raw_mass_fraction * s.mass_scale, abs=EXACT)
    assert any("Erdmann" in n for n in s.notes)


@pytest.mark.parametrize(
    "preset, sex, raw",
    [
        ("paper", "male", 0.665 + 2 * (0.105 + 0.0475 + 0.0143)),  # 0.9986
        ("paper", "female", 0.6314 + 2 * (0.1175 + 0.0535 + 0.0133)),  # 1.0000
        ("winter2009", "female", 0.678 + 2 * (0.100 + 0.0465 + 0.0145)),  # 1.000
        ("deleva1996", "male", 1.0000),
        ("deleva1996", "female", 0.9999),
    ],
)
def test_raw_mass_sums_before_rescaling(preset, sex, raw):
    s = sagittal_segment_set(sex, preset=preset)
    assert s.raw_mass_sum == pytest.approx(raw, abs=EXACT)
    if preset == "paper":
        assert abs(s.raw_mass_sum - 1.0) <= 0.003  # Plagenhoef M/F within 0.3 % before rescaling
    if preset == "winter2009":
        assert s.raw_mass_sum == pytest.approx(1.0, abs=EXACT)
    assert f"{s.raw_mass_sum:.4f}" in " ".join(s.notes)


def test_male_set_quotes_the_total_arm_flag():
    s = sagittal_segment_set("male")
    assert s.hat.raw_mass_fraction == pytest.approx(0.5510 + 2 * 0.0570, abs=EXACT)
    assert any("total_arm/male" in n and "5.77" in n for n in s.notes)


def test_average_uses_the_average_columns():
    s = sagittal_segment_set("average")
    assert s.thigh.raw_mass_fraction == pytest.approx(0.11125, abs=EXACT)
    assert s.thigh.com_fraction == pytest.approx(0.4305, abs=EXACT)
    assert s.shank.com_fraction == pytest.approx(0.4265, abs=EXACT)
    assert s.hat.raw_mass_fraction == pytest.approx(0.5415 + 2 * 0.05335, abs=EXACT)


def test_winter_preset_is_all_winter():
    s = sagittal_segment_set("male", preset="winter2009")
    assert (s.thigh.mass_fraction, s.thigh.com_fraction, s.hat.mass_fraction) == pytest.approx(
        (0.100, 0.433, 0.678), abs=EXACT
    )
    assert set(s.tables) == {"winter2009"}
    assert not any("mixed" in n for n in s.notes)


@pytest.mark.parametrize("sex", ["male", "female"])
def test_deleva_hat_composite_by_the_hip_axis(sex):
    """de Leva HAT: inertia recomputed about the mid-hip, then shifted to the COM (the code sums at it)."""
    t = load_table("deleva1996")
    r = {
        name: t.find(name, sex)
        for name in ("head_cerv", "trunk_cerv", "trunk_mids", "upper_arm", "forearm", "hand")
    }
    Ls = r["trunk_mids"].length_fraction
    Lt, Lh = r["trunk_cerv"].length_fraction, r["head_cerv"].length_fraction
    ua, fa, hd = r["upper_arm"], r["forearm"], r["hand"]
    parts = [  # mass, height above mid-hip, own radius of gyration
        (
            r["trunk_cerv"].mass_fraction,
            Lt * (1 - r["trunk_cerv"].com_fraction),
            r["trunk_cerv"].rg_fraction * Lt,
        ),
        (
            r["head_cerv"].mass_fraction,
            Lt + Lh * (1 - r["head_cerv"].com_fraction),
            r["head_cerv"].rg_fraction * Lh,
        ),
        (
            2 * ua.mass_fraction,
            Ls - ua.com_fraction * ua.length_fraction,
            ua.rg_fraction * ua.length_fraction,
        ),
        (
            2 * fa.mass_fraction,
            Ls - ua.length_fraction - fa.com_fraction * fa.length_fraction,
            fa.rg_fraction * fa.length_fraction,
        ),
        (
            2 * hd.mass_fraction,
            Ls - ua.length_fraction - fa.length_fraction - hd.com_fraction * hd.length_fraction,
            hd.rg_fraction * hd.length_fraction,
        ),
    ]
    M = sum(m for m, _, _ in parts)
    first_moment = sum(m * y for m, y, _ in parts)
    I_hip = sum(m * (k**2 + y**2) for m, y, k in parts)
    y_c = first_moment / M
    rg = math.sqrt(I_hip / M - y_c**2) / Ls

    s = sagittal_segment_set(sex, preset="deleva1996")
    assert s.hat.raw_mass_fraction == pytest.approx(M, abs=EXACT)
    assert s.hat.length_fraction == Ls
    # 1e-12: same numbers, two algebraically equal formulas (about the hip vs about the COM)
    assert s.hat.com_fraction == pytest.approx(y_c / Ls, abs=EXACT)
    assert s.hat.rg_fraction == pytest.approx(rg, abs=EXACT)
    assert s.foot.com_source.startswith("deleva1996: foot/")  # HEEL -> TTIP: the model's own convention
    notes = " ".join(s.notes)
    assert "parallel-axis" in notes and "INFERENCE" in notes and "ankle height" in notes


def test_composite_reduces_to_the_trunk_when_head_and_arms_are_massless(tmp_path):
    """Known answer: with head and arms of zero mass the HAT is the CERV–MIDH trunk alone."""
    rows = [
        "head_cerv,female,0,0.5,0.3,0.14,,,",
        "trunk_cerv,female,0.60,0.40,0.30,0.35,,,",
        "trunk_mids,female,,,,0.28,,,",
        "upper_arm,female,0,0.5,0.3,0.16,,,",
        "forearm,female,0,0.5,0.3,0.15,,,",
        "hand,female,0,0.5,0.3,0.05,,,",
        *GOOD_ROWS[1:],
    ]
    s = sagittal_segment_set(user_table=write_table(tmp_path, rows))
    assert s.hat.raw_mass_fraction == pytest.approx(0.60, abs=EXACT)
    # COM 0.40 of 0.35 below CERV = 0.21 above the mid-hip, over a 0.28 link; radius 0.30 × 0.35 over 0.28
    assert s.hat.com_fraction == pytest.approx(0.35 * 0.60 / 0.28, abs=EXACT)
    assert s.hat.rg_fraction == pytest.approx(0.30 * 0.35 / 0.28, abs=EXACT)
    assert s.hat.length_fraction == 0.28


def test_deleva_average_is_refused_with_a_clear_message():
    with pytest.raises(MissingFieldError, match="sexes in the table: male, female"):
        sagittal_segment_set("average", preset="deleva1996")


def test_user_table_replaces_all_tables(tmp_path):
    path = write_table(tmp_path, [*GOOD_ROWS, "ankle_height,average,,,,0.045,,,"])
    s = sagittal_segment_set("female", user_table=path)
    assert s.preset == "user" and set(s.tables) == {str(path)}
    assert (
        s.hat.mass_fraction,
        s.hat.com_fraction,
        s.hat.rg_fraction,
        s.hat.length_fraction,
    ) == pytest.approx((0.60, 0.55, 0.45, 0.30), abs=EXACT)
    assert s.foot.length_fraction == s.foot_length == 0.15  # the foot row's length (no foot_length row)
    assert s.ankle_height == 0.045 and s.ankle_height_source.startswith(str(path))
    assert s.thigh.mass_source.startswith(f"{path}: thigh/female")
    assert any(str(path) in n for n in s.notes)


def test_user_table_without_ankle_height_falls_back_to_winter_and_says_so(tmp_path):
    s = sagittal_segment_set(user_table=write_table(tmp_path, GOOD_ROWS))
    assert s.ankle_height == 0.039 and s.ankle_height_source.startswith("winter2009: ankle_height")
    assert any("ankle height" in n and "Winter" in n for n in s.notes)


def test_one_user_table_replaces_one_quantity(tmp_path):
    path = write_table(tmp_path, GOOD_ROWS)
    s = sagittal_segment_set("female", rg_table=path)
    assert s.preset == "paper+custom"
    assert s.thigh.rg_fraction == 0.30 and s.thigh.rg_source.startswith(str(path))
    assert s.thigh.mass_fraction == pytest.approx(0.1175, abs=1e-9)  # still Plagenhoef (rescale ~1e-16)
    assert any("Erdmann" in n and str(path) in n for n in s.notes)


def test_per_segment_table_mapping():
    winter = {name: "winter2009" for name in MODEL_SEGMENTS}
    s = sagittal_segment_set("female", com_table=winter)
    assert s.thigh.com_fraction == 0.433 and s.thigh.com_source.startswith("winter2009")
    with pytest.raises(ValidationError, match="missing foot"):
        sagittal_segment_set("female", com_table={k: v for k, v in winter.items() if k != "foot"})


def test_average_fallback_is_reported(tmp_path):
    rows = [GOOD_ROWS[0], "thigh,average,0.12,0.40,0.30,0.25,hip,knee,", *GOOD_ROWS[2:]]
    s = sagittal_segment_set("female", user_table=write_table(tmp_path, rows))
    assert "average row: no female value" in s.thigh.mass_source
    assert any("no female mass_fraction for 'thigh'" in n for n in s.notes)


def test_mass_sum_off_by_more_than_two_percent_is_a_bad_table(tmp_path):
    rows = _replace(GOOD_ROWS, 0, "0.60", "0.70")  # sum 1.10
    path = write_table(tmp_path, rows)
    with pytest.raises(ValidationError) as info:
        sagittal_segment_set(user_table=path)
    assert str(path) in str(info.value) and "1.1000" in str(info.value)
    # 1.5 % off is accepted and rescaled, and the notes record it
    s = sagittal_segment_set(
        user_table=write_table(tmp_path, _replace(GOOD_ROWS, 0, "0.60", "0.615"), name="ok.csv")
    )
    assert s.raw_mass_sum == pytest.approx(1.015, abs=EXACT) and s.mass_sum == pytest.approx(1.0, abs=EXACT)
    assert any("1.0150" in n for n in s.notes)


def test_user_table_missing_a_model_segment(tmp_path):
    path = write_table(tmp_path, GOOD_ROWS[1:])
    with pytest.raises(MissingFieldError) as info:
        sagittal_segment_set(user_table=path)
    assert str(path) in str(info.value) and "'hat'" in str(info.value)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"sex": "f"}, "sex"),
        ({"preset": "erdmann"}, "preset"),
        ({"heel_fraction": 1.2}, "heel_fraction"),
        ({"heel_fraction": -0.1}, "heel_fraction"),
        ({"ankle_height": 0.0}, "ankle_height"),
        ({"foot_length": 1.0}, "foot_length"),
        ({"heel_fraction": "a fifth"}, "expected a number"),
        ({"user_table": "winter2009", "mass_table": "winter2009"}, "user_table replaces all tables"),
    ],
)
def test_bad_arguments(kwargs, fragment):
    with pytest.raises(ValidationError, match=fragment):
        sagittal_segment_set(**kwargs)


def test_overrides_of_the_foot_geometry():
    s = sagittal_segment_set(heel_fraction=0.25, ankle_height=0.045, foot_length=0.16)
    assert (s.heel_fraction, s.ankle_height, s.foot_length, s.foot.length_fraction) == (
        0.25,
        0.045,
        0.16,
        0.16,
    )
    assert s.heel_fraction_source == "given by the caller"
    assert not any("heel_fraction 0.2" in n for n in s.notes)


def test_to_dict_is_json_metadata():
    s = sagittal_segment_set("male")
    d = json.loads(json.dumps(s.to_dict()))
    assert set(d["segments"]) == set(MODEL_SEGMENTS)
    assert d["segments"]["hat"]["mass_fraction"] == pytest.approx(s.hat.mass_fraction, abs=0)
    assert d["segments"]["hat"]["sources"]["com_fraction"] == s.hat.com_source
    assert d["foot_geometry"]["heel_fraction"] == 0.2
    assert d["notes"] == list(s.notes) and d["raw_mass_sum"] == s.raw_mass_sum
    assert "plagenhoef1983" in d["tables"] and "Research Quarterly" in d["tables"]["plagenhoef1983"]
