"""The sagittal human segment set: HAT, thigh, shank and foot as fractions of stature and body mass.

Every number carries where it came from (table, row, line, or the derivation), and the set carries ``notes``
that every report shows: which table stands in for what, what was derived, what was assumed.

Conventions of the model segments (docs/THEORY.md §Model, docs/NOTATION.md §Conventions):

========  ==========================  ==========================================================
segment   ``com_fraction`` measured   ``length_fraction`` is
========  ==========================  ==========================================================
hat       from the hip, up            hip (greater trochanter / mid-hip) → shoulder
thigh     from the hip                hip → knee
shank     from the knee               knee → ankle
foot      from the heel               heel → toe along the sole (the foot length)
========  ==========================  ==========================================================

``mass_fraction`` is of the total *intact* body mass and the set sums to 1 over HAT + 2 × (thigh + shank +
foot); ``rg_fraction`` is the radius of gyration about the COM for rotation in the sagittal plane, as a
fraction of the segment length.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from mocap_id.anthropometry.tables import SEXES, SegmentRow, SegmentTable, load_table
from mocap_id.errors import MissingFieldError, ValidationError

__all__ = [
    "DEFAULT_HEEL_FRACTION",
    "MASS_SUM_TOLERANCE",
    "MODEL_SEGMENTS",
    "PRESETS",
    "SagittalSegmentSet",
    "SegmentParameters",
    "sagittal_segment_set",
]

TableSpec = str | os.PathLike[str] | SegmentTable
TableChoice = TableSpec | Mapping[str, TableSpec]

MODEL_SEGMENTS: tuple[str, ...] = ("hat", "thigh", "shank", "foot")
"""The human segments of the sagittal model, proximal to distal (one leg; the model has two)."""

DEFAULT_HEEL_FRACTION = 0.2
"""Horizontal ankle-to-heel distance / foot length. No sourced value was found: an **assumption**."""

MASS_SUM_TOLERANCE = 0.02
"""Largest accepted |raw sum of intact-body mass fractions − 1| before rescaling (bad table beyond it)."""

_ENDS = {
    "hat": ("hip", "shoulder"),
    "thigh": ("hip", "knee"),
    "shank": ("knee", "ankle"),
    "foot": ("heel", "toe"),
}

_QUANTITIES = ("mass", "com", "rg", "length")
_COLUMN = {"mass": "mass_fraction", "com": "com_fraction", "rg": "rg_fraction", "length": "length_fraction"}

_PAPER_COM = MappingProxyType(
    {"hat": "winter2009", "thigh": "plagenhoef1983", "shank": "plagenhoef1983", "foot": "plagenhoef1983"}
)
_PRESET_TABLES: Mapping[str, Mapping[str, TableChoice]] = MappingProxyType(
    {
        "paper": {"mass": "plagenhoef1983", "com": _PAPER_COM, "rg": "winter2009", "length": "winter2009"},
        "winter2009": {"mass": "winter2009", "com": "winter2009", "rg": "winter2009", "length": "winter2009"},
        "deleva1996": {"mass": "deleva1996", "com": "deleva1996", "rg": "deleva1996", "length": "deleva1996"},
    }
)
PRESETS: tuple[str, ...] = tuple(_PRESET_TABLES)
"""``"paper"`` (docs/FORMATS.md §Defaults), ``"winter2009"`` and ``"deleva1996"`` (each self-consistent)."""

_PRESET_NOTES = {
    "paper": (
        "Preset 'paper' (docs/FORMATS.md §Defaults, the paper's approach): Plagenhoef et al. (1983) segment masses "
        "and limb COMs by sex; HAT mass = Whole Trunk + 2 × Total Arm (derived); HAT COM 0.626 from the hip from "
        "Winter (2009), because Plagenhoef's trunk COM by sex is unknown; radii of gyration Winter (2009); "
        "lengths Winter (2009) / Drillis & Contini height fractions (the paper takes lengths from "
        "Plagenhoef, whose length fractions are low confidence and give no HAT length)."
    ),
    "winter2009": (
        "Preset 'winter2009': masses, COMs, radii of gyration (Table 4.1, Dempster's data) and lengths (Fig. "
        "4.1, Drillis & Contini) all from Winter (2009), one self-consistent set, not split by sex."
    ),
    "deleva1996": (
        "Preset 'deleva1996': masses, COMs, radii of gyration and lengths all from de Leva (1996) Table 4, "
        "sex-specific and self-consistent; HAT built as a composite (see below)."
    ),
}

_DELEVA_HAT_PARTS = ("head_cerv", "trunk_cerv", "trunk_mids", "upper_arm", "forearm", "hand")


@dataclass(frozen=True)
class SegmentParameters:
    """One model segment as fractions, with the provenance of each number.

    Attributes
    ----------
    name : str
        ``"hat"``, ``"thigh"``, ``"shank"`` or ``"foot"``.
    mass_fraction : float
        Segment mass / total intact body mass, after the set's rescaling to sum 1 (dimensionless).
    com_fraction : float
        COM distance from the ``proximal`` end along the segment / segment length.
    rg_fraction : float
        Radius of gyration about the COM, sagittal-plane rotation / segment length.
    length_fraction : float
        Segment length / stature.
    raw_mass_fraction : float
        ``mass_fraction`` as the table gives it, before rescaling.
    proximal, distal : str
        Model ends: the COM is measured from ``proximal`` toward ``distal``.
    mass_source, com_source, rg_source, length_source : str
        Table, row (segment/sex, file line) or derivation each number came from.
    """

    name: str
    mass_fraction: float
    com_fraction: float
    rg_fraction: float
    length_fraction: float
    raw_mass_fraction: float
    proximal: str
    distal: str
    mass_source: str
    com_source: str
    rg_source: str
    length_source: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return {
            "mass_fraction": self.mass_fraction,
            "com_fraction": self.com_fraction,
            "rg_fraction": self.rg_fraction,
            "length_fraction": self.length_fraction,
            "raw_mass_fraction": self.raw_mass_fraction,
            "proximal": self.proximal,
            "distal": self.distal,
            "sources": {
                "mass_fraction": self.mass_source,
                "com_fraction": self.com_source,
                "rg_fraction": self.rg_source,
                "length_fraction": self.length_source,
            },
        }


@dataclass(frozen=True)
class SagittalSegmentSet:
    """Fractions that scale the human part of the sagittal model from stature H and intact body mass m.

    Segment mass = ``mass_fraction`` · m; length L = ``length_fraction`` · H; COM at ``com_fraction`` · L from
    the proximal end; inertia about the COM = mass · (``rg_fraction`` · L)².

    Attributes
    ----------
    preset : str
        ``"paper"``, ``"winter2009"``, ``"deleva1996"``, ``"user"`` (one user table), or ``"<preset>+custom"``
        when some tables were overridden.
    sex : str
        ``"male"``, ``"female"`` or ``"average"``.
    hat, thigh, shank, foot : SegmentParameters
    ankle_height : float
        Ankle joint height above the sole / stature.
    foot_length : float
        Heel-to-toe foot length / stature (equal to ``foot.length_fraction``).
    heel_fraction : float
        Horizontal ankle-to-heel distance / foot length.
    ankle_height_source, foot_length_source, heel_fraction_source : str
        Provenance of the three foot-geometry numbers.
    raw_mass_sum : float
        HAT + 2 × (thigh + shank + foot) of the raw mass fractions, before rescaling.
    mass_scale : float
        Factor applied to every raw mass fraction (1 / ``raw_mass_sum``).
    tables : Mapping[str, str]
        Table label → citation, for every table that contributed a number.
    notes : tuple of str
        What every report must show: stand-ins, derivations, assumptions, rescaling, flags of the rows used.
    """

    preset: str
    sex: str
    hat: SegmentParameters
    thigh: SegmentParameters
    shank: SegmentParameters
    foot: SegmentParameters
    ankle_height: float
    foot_length: float
    heel_fraction: float
    ankle_height_source: str
    foot_length_source: str
    heel_fraction_source: str
    raw_mass_sum: float
    mass_scale: float
    tables: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    notes: tuple[str, ...] = ()

    @property
    def segments(self) -> dict[str, SegmentParameters]:
        """``{"hat": ..., "thigh": ..., "shank": ..., "foot": ...}`` (a new dict)."""
        return {name: getattr(self, name) for name in MODEL_SEGMENTS}

    @property
    def mass_sum(self) -> float:
        """HAT + 2 × (thigh + shank + foot) of the rescaled mass fractions (1 up to rounding)."""
        return self.hat.mass_fraction + 2.0 * (
            self.thigh.mass_fraction + self.shank.mass_fraction + self.foot.mass_fraction
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict for the JSON metadata of results."""
        return {
            "preset": self.preset,
            "sex": self.sex,
            "segments": {name: seg.to_dict() for name, seg in self.segments.items()},
            "foot_geometry": {
                "ankle_height": self.ankle_height,
                "foot_length": self.foot_length,
                "heel_fraction": self.heel_fraction,
                "sources": {
                    "ankle_height": self.ankle_height_source,
                    "foot_length": self.foot_length_source,
                    "heel_fraction": self.heel_fraction_source,
                },
            },
            "units": {
                "mass_fraction": "of total intact body mass",
                "com_fraction": "of segment length, from the proximal end",
                "rg_fraction": "of segment length, about the COM, sagittal-plane rotation",
                "length_fraction": "of stature",
                "ankle_height": "of stature",
                "foot_length": "of stature",
                "heel_fraction": "of foot length",
            },
            "raw_mass_sum": self.raw_mass_sum,
            "mass_scale": self.mass_scale,
            "tables": dict(self.tables),
            "notes": list(self.notes),
        }


# ---------------------------------------------------------------------------------------------- internals


@dataclass(frozen=True)
class _Pick:
    value: float
    source: str
    used: tuple[tuple[SegmentTable, SegmentRow, str], ...]  # (table, row, column) behind the value
    notes: tuple[str, ...] = ()


def _row_ref(table: SegmentTable, row: SegmentRow) -> str:
    return f"{row.segment}/{row.sex} (line {row.line})"


def _cell(table: SegmentTable, segment: str, sex: str, column: str) -> _Pick | None:
    """Value of ``column`` in row (segment, sex); falls back to the ``average`` row, saying so."""
    row = table.find(segment, sex)
    if row is not None and row.value(column) is not None:
        return _Pick(row.value(column), f"{table.label}: {_row_ref(table, row)}", ((table, row, column),))
    if sex != "average":
        avg = table.find(segment, "average")
        if avg is not None and avg.value(column) is not None:
            if sex not in table.sexes:  # a table not split by sex (Winter): one note for the whole table
                note = f"{table.label} is not split by sex: its 'average' rows are used for the {sex} set."
                source = f"{table.label}: {_row_ref(table, avg)}"
            else:
                note = (
                    f"{table.label} gives no {sex} {column} for '{segment}'; its 'average' row (line "
                    f"{avg.line}) was used."
                )
                source = f"{table.label}: {_row_ref(table, avg)} (average row: no {sex} value)"
            return _Pick(avg.value(column), source, ((table, avg, column),), (note,))
    return None


def _deleva_hat(table: SegmentTable, sex: str) -> dict[str, _Pick] | None:
    """HAT = head (VERT–CERV) + trunk (CERV–MIDH) + 2 arms hanging from the shoulders, one vertical line.

    Heights are measured up from the mid-hip (MIDH); the HAT link is MIDH → MIDS (the trunk MIDS–MIDH length),
    the shoulder joint centres at MIDS height. Each part's inertia about the transverse axis is m (r L)²,
    moved to the composite COM with the parallel-axis theorem (lateral offsets of the arms do not enter the
    moment about the mediolateral axis).
    """
    need = {
        "head_cerv": ("mass_fraction", "com_fraction", "rg_fraction", "length_fraction"),
        "trunk_cerv": ("mass_fraction", "com_fraction", "rg_fraction", "length_fraction"),
        "trunk_mids": ("length_fraction",),
        "upper_arm": ("mass_fraction", "com_fraction", "rg_fraction", "length_fraction"),
        "forearm": ("mass_fraction", "com_fraction", "rg_fraction", "length_fraction"),
        "hand": ("mass_fraction", "com_fraction", "rg_fraction", "length_fraction"),
    }
    got: dict[tuple[str, str], _Pick] = {}
    for segment, columns in need.items():
        for column in columns:
            pick = _cell(table, segment, sex, column)
            if pick is None:
                return None
            got[(segment, column)] = pick

    def v(segment: str, column: str) -> float:
        return got[(segment, column)].value

    trunk_len = v("trunk_cerv", "length_fraction")
    head_len = v("head_cerv", "length_fraction")
    link = v("trunk_mids", "length_fraction")
    ua_len, fa_len, hand_len = (v(s, "length_fraction") for s in ("upper_arm", "forearm", "hand"))
    # (mass, COM height above MIDH, radius of gyration about own COM), all in fractions of stature / body mass
    parts = [
        # trunk CM is measured from CERV (cranial end) downward
        (
            v("trunk_cerv", "mass_fraction"),
            trunk_len * (1.0 - v("trunk_cerv", "com_fraction")),
            v("trunk_cerv", "rg_fraction") * trunk_len,
        ),
        # head CM is measured from VERT (vertex) downward; CERV sits at the top of the trunk
        (
            v("head_cerv", "mass_fraction"),
            trunk_len + head_len * (1.0 - v("head_cerv", "com_fraction")),
            v("head_cerv", "rg_fraction") * head_len,
        ),
        (
            2.0 * v("upper_arm", "mass_fraction"),
            link - v("upper_arm", "com_fraction") * ua_len,
            v("upper_arm", "rg_fraction") * ua_len,
        ),
        (
            2.0 * v("forearm", "mass_fraction"),
            link - ua_len - v("forearm", "com_fraction") * fa_len,
            v("forearm", "rg_fraction") * fa_len,
        ),
        (
            2.0 * v("hand", "mass_fraction"),
            link - ua_len - fa_len - v("hand", "com_fraction") * hand_len,
            v("hand", "rg_fraction") * hand_len,
        ),
    ]
    mass = sum(m for m, _, _ in parts)
    if mass <= 0.0:
        raise ValidationError(
            f"segment table '{table.source}': the HAT composite parts ({', '.join(need)}, {sex}) have zero "
            "total mass; expected positive mass fractions"
        )
    y_com = sum(m * y for m, y, _ in parts) / mass
    inertia = sum(m * (k * k + (y - y_com) ** 2) for m, y, k in parts)

    used = tuple(u for p in got.values() for u in p.used)
    notes = tuple(n for p in got.values() for n in p.notes)
    rows = f"head_cerv, trunk_cerv, trunk_mids (length), 2 × upper_arm, forearm, hand ({sex})"
    src = f"{table.label}: composite of {rows} (derived)"
    composite_note = (
        f"HAT from {table.label} (derived composite): head VERT–CERV + trunk CERV–MIDH + two arms (upper arm "
        "SJC–EJC, forearm EJC–WJC, hand WJC–MET3) hanging from the shoulder joint centres, all centres on "
        "one vertical line through the mid-hip (upright posture); HAT link = mid-hip → mid-shoulder (trunk "
        "MIDS–MIDH length); COM and radius of gyration combined with the parallel-axis theorem from each "
        "part's transverse radius (r_trans)."
    )
    notes = (*notes, composite_note)
    return {
        "mass_fraction": _Pick(mass, src, used, notes),
        "com_fraction": _Pick(y_com / link, src, used, notes),
        "rg_fraction": _Pick(math.sqrt(inertia / mass) / link, src, used, notes),
        "length_fraction": _Pick(link, src, used, notes),
    }


def _hat(table: SegmentTable, sex: str, column: str) -> _Pick | None:
    pick = _cell(table, "hat", sex, column)
    if pick is not None:
        return pick
    if column == "mass_fraction":
        trunk = _cell(table, "whole_trunk", sex, column)
        arm = _cell(table, "total_arm", sex, column)
        if trunk is not None and arm is not None:
            note = (
                f"HAT mass from {table.label} (derived): Whole Trunk + 2 × Total Arm = {trunk.value:.5g} + 2 "
                f"× {arm.value:.5g} = {trunk.value + 2 * arm.value:.5g} (Whole Trunk includes head & neck)."
            )
            return _Pick(
                trunk.value + 2.0 * arm.value,
                f"{trunk.source} + 2 × {arm.source} (derived)",
                trunk.used + arm.used,
                (*trunk.notes, *arm.notes, note),
            )
    composite = _deleva_hat(table, sex)
    return composite[column] if composite is not None else None


def _segment_value(table: SegmentTable, segment: str, sex: str, quantity: str) -> _Pick:
    column = _COLUMN[quantity]
    if segment == "hat":
        pick = _hat(table, sex, column)
    elif segment == "foot" and quantity == "length":
        pick = _foot_length(table, sex)
    else:
        pick = _cell(table, segment, sex, column)
    if pick is None:
        present = table.sexes_of(segment)
        looked = f"sex '{sex}'" + ("" if sex == "average" else " or 'average'")
        raise MissingFieldError(
            f"segment table '{table.source}' gives no {column} for model segment '{segment}' ({looked}; rows "
            f"of '{segment}' present: {', '.join(present) or 'none'}; sexes in the table: "
            f"{', '.join(table.sexes)}); choose a {quantity} table that has it (shipped: plagenhoef1983, "
            "winter2009, deleva1996)"
        )
    return pick


def _foot_length(table: SegmentTable, sex: str) -> _Pick | None:
    """Heel-to-toe foot length: a ``foot_length`` row, else the ``foot`` row's length."""
    return _cell(table, "foot_length", sex, "length_fraction") or _cell(table, "foot", sex, "length_fraction")


def _as_tables(argname: str, choice: TableChoice) -> dict[str, SegmentTable]:
    if isinstance(choice, Mapping):
        keys = set(choice)
        unknown = sorted(keys - set(MODEL_SEGMENTS))
        missing = [s for s in MODEL_SEGMENTS if s not in keys]
        if unknown or missing:
            raise ValidationError(
                f"{argname}: a per-segment mapping must have exactly the keys {', '.join(MODEL_SEGMENTS)}"
                + (f"; unknown {', '.join(unknown)}" if unknown else "")
                + (f"; missing {', '.join(missing)}" if missing else "")
            )
        return {s: load_table(choice[s]) for s in MODEL_SEGMENTS}
    table = load_table(choice)
    return {s: table for s in MODEL_SEGMENTS}


def _check_fraction(
    name: str, value: float, low: float, high: float, *, low_open: bool = False, high_open: bool = True
) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"{name} = {value!r}: expected a number (a fraction)") from None
    ok = (
        math.isfinite(value)
        and (value > low if low_open else value >= low)
        and (value < high if high_open else value <= high)
    )
    if not ok:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise ValidationError(f"{name} = {value!r}: expected a fraction in {interval}")
    return value


def _dedupe(items: list[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(i for i in items if i))


# ------------------------------------------------------------------------------------------------- public


def sagittal_segment_set(
    sex: str = "female",
    *,
    preset: str = "paper",
    mass_table: TableChoice | None = None,
    com_table: TableChoice | None = None,
    rg_table: TableChoice | None = None,
    length_table: TableChoice | None = None,
    user_table: str | os.PathLike[str] | SegmentTable | None = None,
    heel_fraction: float = DEFAULT_HEEL_FRACTION,
    ankle_height: float | None = None,
    foot_length: float | None = None,
) -> SagittalSegmentSet:
    """Build the HAT/thigh/shank/foot fractions of the sagittal human model from segment tables.

    Parameters
    ----------
    sex : {"female", "male", "average"}
        Which columns of the tables to use; a table without a row for that sex falls back to its ``average``
        row, and the notes say so. Default female (the paper's subject, docs/FORMATS.md §Defaults).
    preset : {"paper", "winter2009", "deleva1996"}
        ``"paper"`` (default, docs/FORMATS.md §Defaults): Plagenhoef 1983 masses and limb COMs, HAT mass =
        Whole Trunk + 2 × Total Arm, HAT COM 0.626 from Winter 2009, radii of gyration Winter 2009 (stand-in
        for Erdmann's, which are not available), lengths Winter 2009 / Drillis & Contini. ``"winter2009"`` and
        ``"deleva1996"`` are self-consistent single-source sets (de Leva's HAT is a parallel-axis composite of
        head, trunk and arms).
    mass_table, com_table, rg_table, length_table : str, path-like, SegmentTable or mapping, optional
        Override the preset's table for that quantity: a shipped name, a CSV path, a loaded table, or a
        mapping ``{"hat": ..., "thigh": ..., "shank": ..., "foot": ...}`` choosing a table per model segment.
        The foot's length table also supplies ``foot_length`` (row ``foot_length``, else the ``foot`` row) and
        ``ankle_height`` (row ``ankle_height``, else Winter's 0.039, noted).
    user_table : str, path-like or SegmentTable, optional
        One CSV that replaces all four tables (then the other table arguments must be left out).
    heel_fraction : float
        Horizontal ankle-to-heel distance / foot length, in [0, 1). Default 0.2 is an **assumption** (no
        sourced value exists); the notes say so unless you pass another value.
    ankle_height, foot_length : float, optional
        Override the table values (fractions of stature, in (0, 1)).

    Returns
    -------
    SagittalSegmentSet
        Mass fractions rescaled so that HAT + 2 × (thigh + shank + foot) = 1; the raw sum and the factor are
        kept and noted.

    Raises
    ------
    ValidationError
        Unknown sex or preset, conflicting arguments, fractions out of range, or a raw mass sum off by more
        than :data:`MASS_SUM_TOLERANCE` (2 %) from 1 (a bad table).
    MissingFieldError
        A chosen table gives no value for a model segment.
    MissingFileError, InputFileError
        A table path does not exist or cannot be read (see :func:`load_table`).

    Examples
    --------
    >>> s = sagittal_segment_set()                      # the paper's subject: female, the default tables
    >>> round(s.hat.mass_fraction, 4), s.hat.com_fraction, s.thigh.rg_fraction, s.shank.length_fraction
    (0.6314, 0.626, 0.323, 0.246)
    >>> any("Erdmann" in n for n in s.notes)
    True
    """
    if sex not in SEXES:
        raise ValidationError(f"sex = {sex!r}: expected one of {', '.join(SEXES)}")
    if preset not in PRESETS:
        raise ValidationError(f"preset = {preset!r}: expected one of {', '.join(PRESETS)}")
    heel_fraction = _check_fraction("heel_fraction", heel_fraction, 0.0, 1.0)
    overrides = {
        "mass": mass_table,
        "com": com_table,
        "rg": rg_table,
        "length": length_table,
    }
    given = [f"{q}_table" for q, v in overrides.items() if v is not None]
    notes: list[str] = []
    if user_table is not None:
        if given:
            raise ValidationError(f"user_table replaces all tables; do not also pass {', '.join(given)}")
        user = load_table(user_table)
        choices: dict[str, TableChoice] = {q: user for q in _QUANTITIES}
        label = "user"
        notes.append(f"All tables replaced by the user table '{user.source}'.")
    else:
        choices = {
            q: (overrides[q] if overrides[q] is not None else _PRESET_TABLES[preset][q]) for q in _QUANTITIES
        }
        label = preset if not given else f"{preset}+custom"
        notes.append(_PRESET_NOTES[preset])
        if given:
            notes.append(f"Preset '{preset}' with overridden {', '.join(given)}.")

    tables = {q: _as_tables(f"{q}_table", choices[q]) for q in _QUANTITIES}

    picks: dict[str, dict[str, _Pick]] = {
        seg: {q: _segment_value(tables[q][seg], seg, sex, q) for q in _QUANTITIES} for seg in MODEL_SEGMENTS
    }

    # radii of gyration: always say that Erdmann's are not available
    rg_labels = ", ".join(dict.fromkeys(tables["rg"][s].label for s in MODEL_SEGMENTS))
    notes.append(
        "Radii of gyration: the paper (Gehlhar, Reher & Ames) takes them from Erdmann's table, which could "
        f"not be found; this set uses {rg_labels} instead (a stand-in, not the paper's values)."
    )

    raw = {seg: picks[seg]["mass"].value for seg in MODEL_SEGMENTS}
    raw_sum = raw["hat"] + 2.0 * (raw["thigh"] + raw["shank"] + raw["foot"])
    mass_labels = ", ".join(dict.fromkeys(tables["mass"][s].label for s in MODEL_SEGMENTS))
    if not math.isfinite(raw_sum) or abs(raw_sum - 1.0) > MASS_SUM_TOLERANCE:
        raise ValidationError(
            f"mass fractions from {mass_labels} ({sex}): hat + 2 × (thigh + shank + foot) = {raw_sum:.4f}; "
            f"expected 1 within {MASS_SUM_TOLERANCE:.0%} for an intact body (hat {raw['hat']:.4g}, thigh "
            f"{raw['thigh']:.4g}, shank {raw['shank']:.4g}, foot {raw['foot']:.4g})"
        )
    scale = 1.0 / raw_sum
    notes.append(
        f"Mass fractions ({mass_labels}, {sex}): raw sum hat + 2 × (thigh + shank + foot) = {raw_sum:.4f}; "
        f"every segment mass rescaled by 1/{raw_sum:.4f} = {scale:.6f} so the intact body sums to 1."
    )
    for seg in MODEL_SEGMENTS:  # derivations (HAT), sex fallbacks
        for q in _QUANTITIES:
            notes.extend(picks[seg][q].notes)

    # segment-definition mixing
    mixed = []
    for seg in MODEL_SEGMENTS:
        labels = [tables[q][seg].label for q in _QUANTITIES]
        if len(set(labels)) > 1:
            mixed.append(f"{seg} {' / '.join(labels)}")
    if mixed:
        notes.append(
            f"Tables mixed per segment (mass / COM / radius / length): {'; '.join(mixed)}. Each table cuts "
            "segments at its own landmarks (e.g. Winter's thigh starts at the greater trochanter), so "
            "combining them is a documented approximation."
        )

    # foot: COM and radius fractions applied along the heel-toe length
    foot_com_row = picks["foot"]["com"].used[0][1]
    if "heel" not in foot_com_row.proximal.lower():
        start = (
            f"from '{foot_com_row.proximal}'"
            if foot_com_row.proximal
            else "from an end the source does not state"
        )
        notes.append(
            f"foot: the COM fraction of {tables['com']['foot'].label} is defined {start}; here it is applied "
            "along the heel-to-toe foot length from the heel, and the radius of gyration to the same length "
            "(approximation)."
        )

    # foot geometry
    foot_len_pick = picks["foot"]["length"]
    if foot_length is not None:
        foot_len = _check_fraction("foot_length", foot_length, 0.0, 1.0, low_open=True)
        foot_len_pick = _Pick(foot_len, "given by the caller", ())
    foot_length_value = foot_len_pick.value
    if ankle_height is not None:
        ankle = _check_fraction("ankle_height", ankle_height, 0.0, 1.0, low_open=True)
        ankle_pick = _Pick(ankle, "given by the caller", ())
    else:
        foot_table = tables["length"]["foot"]
        found = _cell(foot_table, "ankle_height", sex, "length_fraction")
        if found is None:
            found = _segment_value(load_table("winter2009"), "ankle_height", "average", "length")
            notes.append(
                f"ankle height: {foot_table.label} gives none; Winter (2009) Fig. 4.1 ankle height "
                f"{found.value:g} of stature used."
            )
        ankle_pick = found
    if heel_fraction == DEFAULT_HEEL_FRACTION:
        heel_src = "assumption (no sourced value found; override with heel_fraction=)"
        notes.append(
            f"heel_fraction {DEFAULT_HEEL_FRACTION:g} (horizontal ankle-to-heel distance / foot length) is "
            "an assumption: no sourced value was found."
        )
    else:
        heel_src = "given by the caller"

    # collect notes from picks, then the flags of the rows (and tagged table flags) behind the numbers used
    used: list[tuple[SegmentTable, SegmentRow, str]] = []
    for seg in MODEL_SEGMENTS:
        for q in _QUANTITIES:
            used.extend(picks[seg][q].used)
    notes.extend(foot_len_pick.notes)
    notes.extend(ankle_pick.notes)
    used.extend(foot_len_pick.used + ankle_pick.used)
    columns_of: dict[tuple[str, str, str], tuple[SegmentTable, SegmentRow, list[str]]] = {}
    for table, row, column in used:
        entry = columns_of.setdefault((table.label, row.segment, row.sex), (table, row, []))
        if column not in entry[2]:
            entry[2].append(column)
    table_columns: dict[str, tuple[SegmentTable, list[str]]] = {}
    for table, row, columns in columns_of.values():
        parts = row.flags_for(*columns)
        if parts:
            notes.append(
                f"flag of {table.label} {row.segment}/{row.sex} (line {row.line}): {' | '.join(parts)}"
            )
        tc = table_columns.setdefault(table.label, (table, []))[1]
        tc.extend(c for c in columns if c not in tc)
    for table, columns in table_columns.values():
        for part in table.flags_for(*columns):
            notes.append(f"flag of table {table.label}: {part}")

    segments = {}
    for seg in MODEL_SEGMENTS:
        p = picks[seg]
        length_pick = foot_len_pick if seg == "foot" else p["length"]
        segments[seg] = SegmentParameters(
            name=seg,
            mass_fraction=raw[seg] * scale,
            com_fraction=p["com"].value,
            rg_fraction=p["rg"].value,
            length_fraction=length_pick.value,
            raw_mass_fraction=raw[seg],
            proximal=_ENDS[seg][0],
            distal=_ENDS[seg][1],
            mass_source=p["mass"].source,
            com_source=p["com"].source,
            rg_source=p["rg"].source,
            length_source=length_pick.source,
        )
    for seg, sp in segments.items():
        _check_fraction(f"{seg} com_fraction ({sp.com_source})", sp.com_fraction, 0.0, 1.0, high_open=False)

    contributing = {t.label: t.citation for q in _QUANTITIES for t in tables[q].values()}
    for pick in (foot_len_pick, ankle_pick):
        for t, _row, _column in pick.used:
            contributing.setdefault(t.label, t.citation)

    return SagittalSegmentSet(
        preset=label,
        sex=sex,
        hat=segments["hat"],
        thigh=segments["thigh"],
        shank=segments["shank"],
        foot=segments["foot"],
        ankle_height=ankle_pick.value,
        foot_length=foot_length_value,
        heel_fraction=heel_fraction,
        ankle_height_source=ankle_pick.source,
        foot_length_source=foot_len_pick.source,
        heel_fraction_source=heel_src,
        raw_mass_sum=raw_sum,
        mass_scale=scale,
        tables=MappingProxyType(contributing),
        notes=_dedupe(notes),
    )
