"""Subject definition: height, mass, sex, amputation side, residual limb, optional measured lengths.

A subject is read from a small TOML file (``mocap_id.io.definitions.load_subject``) or built in code. With no file the default is the
paper's subject (Sec. V): female, 65.8 kg **including the prosthesis**, 1.73 m, right transfemoral amputation,
residual limb 0.5 of the thigh (the fraction of the public Open-Source Leg model). docs/FORMATS.md §Defaults.

TOML schema (all lengths in m, masses in kg)::

    id = "S01"                 # optional
    height_m = 1.73
    mass_kg = 65.8             # total, with the prosthesis for an amputee
    sex = "female"             # female | male | average
    side = "right"             # amputated side: right | left; "none" for an able-bodied subject
    residual_fraction = 0.5    # residual thigh length / thigh length (amputee only)

    [segment_lengths]          # optional measured lengths, override the height fractions
    thigh = 0.42               # hip to knee
    shank = 0.43               # knee to ankle
    hat = 0.50                 # hip to shoulder (glenohumeral)
    foot = 0.26                # heel to toe
    ankle_height = 0.07        # ankle centre above the sole
    heel = 0.05                # ankle to heel, horizontal

    [virtual_socket]           # able-bodied subjects: where the "subsystem" starts (docs/THEORY.md §Model)
    side = "right"
    segment = "thigh"          # hip | thigh | shank
    fraction = 0.5             # along the segment from its proximal end (ignored for hip)

    [tables]                   # optional body-segment-parameter choice (mocap_id.anthropometry)
    preset = "paper"           # paper (default) | winter2009 | deleva1996
    user_table = "my_table.csv"

    [segments.thigh]           # optional absolute parameters of a segment (hat, thigh, shank, foot), all four
    mass_kg = 10.6             # keys: they replace the table's fractions for that segment (both legs)
    com_m = 0.17               # COM from the proximal joint along the segment (or [forward, up] in its frame)
    izz_kg_m2 = 0.16           # sagittal moment of inertia about the COM
    length_m = 0.40            # proximal to distal joint (foot: heel to toe)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from mocap_id._validate import choice, number, reject_unknown, vector2
from mocap_id.errors import MissingFieldError, ValidationError

SEXES = ("female", "male", "average")
SIDES = ("right", "left")
SEGMENT_LENGTH_KEYS = ("thigh", "shank", "hat", "foot", "ankle_height", "heel")
SOCKET_SEGMENTS = ("hip", "thigh", "shank")
SEGMENT_KEYS = ("hat", "thigh", "shank", "foot")
SEGMENT_FIELDS = ("mass_kg", "com_m", "izz_kg_m2", "length_m")
# Keys of [tables], passed to mocap_id.anthropometry.sagittal_segment_set.
TABLE_KEYS = {"preset", "mass_table", "com_table", "rg_table", "length_table", "user_table", "heel_fraction"}


@dataclass(frozen=True)
class VirtualSocket:
    """Where the subsystem starts on an able-bodied leg (docs/THEORY.md §Model).

    Attributes
    ----------
    side : {"right", "left"}
    segment : {"hip", "thigh", "shank"}
        ``"hip"``: the socket sits at the hip joint and the subsystem is the whole leg.
    fraction : float
        Position along the segment from its proximal end, in (0, 1); unused for ``"hip"``.
    """

    side: str = "right"
    segment: str = "thigh"
    fraction: float = 0.5


@dataclass(frozen=True)
class SegmentValues:
    """Absolute sagittal parameters of one human segment, in SI units, replacing the table's fractions.

    Attributes
    ----------
    mass_kg : float
        Segment mass, kg (for both legs alike; the HAT once).
    com_m : (float, float)
        COM (x forward, y up) in the segment's frame at the zero pose, m, from its proximal joint: the hip for
        the HAT (y > 0, up) and the thigh, the knee for the shank, the ankle for the foot (segments hang along −y,
        the sole is level). A TOML scalar ``c`` is the distance along the segment: ``(0, c)`` for the HAT,
        ``(0, −c)`` for thigh and shank, ``(c, −ankle_height/2)`` for the foot (c forward of the ankle, halfway
        down to the sole, the tables' assumption).
    izz_kg_m2 : float
        Moment of inertia about the COM for rotation in the sagittal plane, kg·m².
    length_m : float
        Proximal to distal joint (HAT: hip to shoulder; foot: heel to toe along the sole), m.
    source : str
        Where the numbers came from (the subject file's table, or a model file and its bodies).
    foot_com_mid_height : bool
        Foot only: ``com_m[1]`` is replaced by half the ankle height below the ankle when the model is built
        (a TOML scalar ``com_m``).
    """

    mass_kg: float
    com_m: tuple[float, float]
    izz_kg_m2: float
    length_m: float
    source: str = "subject file"
    foot_com_mid_height: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return {"mass_kg": self.mass_kg, "com_m": list(self.com_m), "izz_kg_m2": self.izz_kg_m2,
                "length_m": self.length_m, "source": self.source,
                **({"com_y": "half the ankle height below the ankle"} if self.foot_com_mid_height else {})}


def check_segment_values(name: str, v: SegmentValues, where: str) -> None:
    """Physical plausibility of absolute segment parameters; errors name ``where``, the segment and the field."""
    at = f"{where} [segments.{name}]"
    for key, x in (("mass_kg", v.mass_kg), ("izz_kg_m2", v.izz_kg_m2), ("length_m", v.length_m)):
        if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
            raise ValidationError(f"{at}: {key} must be a positive finite number, got {x!r}")
    if not all(isinstance(c, (int, float)) and math.isfinite(c) for c in v.com_m) or len(v.com_m) != 2:
        raise ValidationError(f"{at}: com_m must be finite (x forward, y up) in m, got {v.com_m!r}")
    if v.length_m >= 1.5:
        raise ValidationError(f"{at}: length_m = {v.length_m:g} m is not a human segment length (< 1.5 m; was it "
                              "given in cm or mm?)")
    reach = math.hypot(*v.com_m)
    if reach > 1.2 * v.length_m:
        raise ValidationError(f"{at}: the COM is {reach:.3f} m from the proximal joint, beyond the segment's "
                              f"length {v.length_m:.3f} m (com_m is measured from the proximal joint in m)")
    if name in ("thigh", "shank") and v.com_m[1] > 0:
        raise ValidationError(f"{at}: com_m = {list(v.com_m)} puts the COM above the proximal joint; the segment "
                              "hangs along -y (give the distance along the segment as a positive scalar)")
    rg = math.sqrt(v.izz_kg_m2 / v.mass_kg)
    if rg > v.length_m:
        raise ValidationError(f"{at}: izz_kg_m2 = {v.izz_kg_m2:g} gives a radius of gyration of {rg:.3f} m, more "
                              f"than the segment's length {v.length_m:.3f} m (units kg·m² about the COM?)")


@dataclass(frozen=True)
class Subject:
    """A subject, in SI units.

    Attributes
    ----------
    height_m : float
        Stature, m.
    mass_kg : float
        Total mass, kg — **including the prosthesis** for an amputee (what a scale reads).
    sex : {"female", "male", "average"}
    side : {"right", "left"} or None
        Amputated side; ``None`` for an able-bodied subject.
    residual_fraction : float
        Residual thigh length as a fraction of the (estimated intact) thigh length; amputees only.
    segment_lengths : Mapping[str, float]
        Measured lengths in m that replace the height-fraction estimates (keys ``SEGMENT_LENGTH_KEYS``).
    virtual_socket : VirtualSocket or None
        For able-bodied subjects: where the virtual socket is placed. Default: right mid-thigh.
    tables : Mapping[str, str]
        Body-segment-parameter table choice, passed to :func:`mocap_id.anthropometry.sagittal_segment_set`.
    segments : Mapping[str, SegmentValues]
        Absolute parameters of some of ``SEGMENT_KEYS``, replacing the table's fractions for them.
    opensim : Mapping[str, Any]
        For a subject read from an OpenSim model (:mod:`mocap_id.io.opensim.osim_model`): the hip centre in the
        pelvis frame, the segment-axis angle offsets, the knee fit and what was lumped; empty otherwise.
    id : str
    source : str
        Where the definition came from (file path or ``"default"``).
    """

    height_m: float = 1.73
    mass_kg: float = 65.8
    sex: str = "female"
    side: str | None = "right"
    residual_fraction: float = 0.5
    segment_lengths: Mapping[str, float] = field(default_factory=dict)
    virtual_socket: VirtualSocket | None = None
    tables: Mapping[str, str] = field(default_factory=dict)
    segments: Mapping[str, SegmentValues] = field(default_factory=dict)
    opensim: Mapping[str, Any] = field(default_factory=dict)
    id: str = "paper-subject"
    source: str = "default (paper Sec. V: female, 65.8 kg with prosthesis, 1.73 m, right transfemoral)"

    def __post_init__(self) -> None:
        src = self.source
        for name, v in (("height_m", self.height_m), ("mass_kg", self.mass_kg)):
            if not (isinstance(v, (int, float)) and v > 0 and v == v and v != float("inf")):
                raise ValidationError(f"subject ({src}): {name} must be a positive number, got {v!r}")
        if not 0.5 <= self.height_m <= 2.5:
            raise ValidationError(f"subject ({src}): height_m = {self.height_m:g} m is outside the plausible "
                                  "human range [0.5, 2.5] m (was it given in cm?)")
        if not 10 <= self.mass_kg <= 300:
            raise ValidationError(f"subject ({src}): mass_kg = {self.mass_kg:g} kg is outside [10, 300] kg")
        if self.sex not in SEXES:
            raise ValidationError(f"subject ({src}): sex must be one of {', '.join(SEXES)}; got {self.sex!r}")
        if self.side is not None and self.side not in SIDES:
            raise ValidationError(f"subject ({src}): side must be right, left or none; got {self.side!r}")
        if self.side is not None and not 0.05 <= self.residual_fraction <= 0.95:
            raise ValidationError(f"subject ({src}): residual_fraction must be in [0.05, 0.95]; "
                                  f"got {self.residual_fraction!r}")
        for k, v in self.segment_lengths.items():
            if k not in SEGMENT_LENGTH_KEYS:
                raise ValidationError(f"subject ({src}): unknown segment length '{k}'; expected some of "
                                      f"{', '.join(SEGMENT_LENGTH_KEYS)}")
            if not (isinstance(v, (int, float)) and 0 < v < 1.5):
                raise ValidationError(f"subject ({src}): segment length '{k}' must be in (0, 1.5) m; got {v!r}")
        for k, sv in self.segments.items():
            if k not in SEGMENT_KEYS:
                raise ValidationError(f"subject ({src}): unknown segment '{k}' in [segments]; expected some of "
                                      f"{', '.join(SEGMENT_KEYS)}")
            check_segment_values(k, sv, f"subject ({src})")
            if k in self.segment_lengths and abs(self.segment_lengths[k] - sv.length_m) > 1e-9:
                raise ValidationError(f"subject ({src}): segment '{k}' has two lengths, [segment_lengths] {k} = "
                                      f"{self.segment_lengths[k]:g} m and [segments.{k}] length_m = "
                                      f"{sv.length_m:g} m; give one")
        if self.segments:
            limbs = sum(2 * sv.mass_kg for k, sv in self.segments.items() if k != "hat")
            total = limbs + (self.segments["hat"].mass_kg if "hat" in self.segments else 0.0)
            if total > self.mass_kg * 1.02:
                raise ValidationError(f"subject ({src}): the segment masses of [segments] add up to {total:.2f} kg "
                                      f"(legs counted twice) but mass_kg is {self.mass_kg:g} kg")
        vs = self.virtual_socket
        if vs is not None:
            if self.side is not None:
                raise ValidationError(f"subject ({src}): a virtual socket is for able-bodied subjects "
                                      f"(side = none); this subject has an amputated {self.side} side")
            if vs.side not in SIDES or vs.segment not in SOCKET_SEGMENTS:
                raise ValidationError(f"subject ({src}): virtual_socket side must be right/left and segment "
                                      f"hip/thigh/shank; got {vs.side!r}, {vs.segment!r}")
            if vs.segment != "hip" and not 0.0 < vs.fraction < 1.0:
                raise ValidationError(f"subject ({src}): virtual_socket fraction must be in (0, 1); "
                                      f"got {vs.fraction!r}")

    @property
    def is_amputee(self) -> bool:
        """True when an amputated side is given."""
        return self.side is not None

    @property
    def socket(self) -> VirtualSocket:
        """Where the socket is: the residual-limb end for an amputee, the virtual socket otherwise."""
        if self.side is not None:
            return VirtualSocket(side=self.side, segment="thigh", fraction=self.residual_fraction)
        return self.virtual_socket or VirtualSocket()

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        d = asdict(self)
        d["segment_lengths"] = dict(self.segment_lengths)
        d["tables"] = dict(self.tables)
        d["segments"] = {k: v.to_dict() for k, v in self.segments.items()}
        d["opensim"] = dict(self.opensim)
        return d


def default_subject() -> Subject:
    """The paper's subject (Sec. V), docs/FORMATS.md §Defaults."""
    return Subject()


def able_bodied_subject(height_m: float, mass_kg: float, sex: str = "average",
                        socket: VirtualSocket | None = None, **kw: Any) -> Subject:
    """An able-bodied subject with a virtual socket (default: right mid-thigh)."""
    return Subject(height_m=height_m, mass_kg=mass_kg, sex=sex, side=None, virtual_socket=socket or VirtualSocket(),
                   id=kw.pop("id", "able-bodied"), source=kw.pop("source", "code"), **kw)


_TOP_KEYS = {"id", "height_m", "mass_kg", "sex", "side", "residual_fraction", "segment_lengths",
             "virtual_socket", "tables", "notes", "mass_note", "segments"}


def segments_from_mapping(t: Any, source: str) -> dict[str, SegmentValues]:
    """Parse ``[segments.<name>]`` tables (see the module docstring) into :class:`SegmentValues`."""
    if not isinstance(t, Mapping):
        raise ValidationError(f"{source}: [segments] must hold tables [segments.hat], [segments.thigh], ...")
    out: dict[str, SegmentValues] = {}
    for name, tab in t.items():
        where = f"{source} [segments.{name}]"
        if name not in SEGMENT_KEYS:
            raise ValidationError(f"{source}: unknown segment '{name}' in [segments]; expected some of "
                                  f"{', '.join(SEGMENT_KEYS)}")
        if not isinstance(tab, Mapping):
            raise ValidationError(f"{where} must be a table with {', '.join(SEGMENT_FIELDS)}")
        reject_unknown(tab, set(SEGMENT_FIELDS), where)
        missing = [k for k in SEGMENT_FIELDS if k not in tab]
        if missing:
            raise MissingFieldError(f"{where}: missing {', '.join(missing)}; a segment given in absolute units needs "
                                    f"all of {', '.join(SEGMENT_FIELDS)} (leave the table out to use the "
                                    "body-segment table)")
        mass = number(tab, "mass_kg", where, positive=True)
        izz = number(tab, "izz_kg_m2", where, positive=True)
        length = number(tab, "length_m", where, positive=True)
        c = tab["com_m"]
        if isinstance(c, (list, tuple)):
            com = vector2(tab, "com_m", where)
        else:
            d = number(tab, "com_m", where, nonnegative=True)
            if name == "hat":
                com = (0.0, d)
            elif name == "foot":
                com = (d, 0.0)  # y: half the ankle height, set when the model is built (mocap_id.model.spec)
            else:
                com = (0.0, -d)
        out[name] = SegmentValues(mass, com, izz, length, source=f"subject file {source} [segments.{name}]",
                                  foot_com_mid_height=name == "foot" and not isinstance(c, (list, tuple)))
    return out


def subject_from_mapping(d: Mapping[str, Any], source: str = "mapping") -> Subject:
    """Validate a parsed TOML table into a :class:`Subject`; errors name ``source`` and the field."""
    reject_unknown(d, _TOP_KEYS, source)
    height = number(d, "height_m", source, positive=True)
    mass = number(d, "mass_kg", source, positive=True)
    sex = choice(d, "sex", source, SEXES)
    if "side" not in d:
        raise MissingFieldError(f"{source}: required field 'side' is missing (the amputated side: right or left; "
                                "none for an able-bodied subject)")
    side_raw = d["side"]
    if isinstance(side_raw, str) and side_raw.lower() in ("none", "able-bodied", "able_bodied"):
        side = None
    else:
        side = choice(d, "side", source, SIDES)
    residual = number(d, "residual_fraction", source, required=False, default=0.5)
    lengths_raw = d.get("segment_lengths", {})
    if not isinstance(lengths_raw, Mapping):
        raise ValidationError(f"{source}: [segment_lengths] must be a table")
    lengths = {k: number(lengths_raw, k, f"{source} [segment_lengths]", positive=True) for k in lengths_raw}
    vs = None
    if "virtual_socket" in d:
        t = d["virtual_socket"]
        if not isinstance(t, Mapping):
            raise ValidationError(f"{source}: [virtual_socket] must be a table")
        reject_unknown(t, {"side", "segment", "fraction"}, f"{source} [virtual_socket]")
        vs = VirtualSocket(side=choice(t, "side", f"{source} [virtual_socket]", SIDES, "right"),
                           segment=choice(t, "segment", f"{source} [virtual_socket]", SOCKET_SEGMENTS, "thigh"),
                           fraction=number(t, "fraction", f"{source} [virtual_socket]", required=False,
                                           default=0.5))
    elif side is None:
        vs = VirtualSocket()
    tables = dict(d.get("tables", {})) if isinstance(d.get("tables", {}), Mapping) else None
    if tables is None:
        raise ValidationError(f"{source}: [tables] must be a table")
    reject_unknown(tables, TABLE_KEYS, f"{source} [tables]")
    for k, v in tables.items():
        if k == "heel_fraction":
            number(tables, k, f"{source} [tables]", lo=0.0, hi=0.6)
        elif not isinstance(v, str):
            raise ValidationError(f"{source} [tables]: '{k}' must be a table name or a CSV path, got {v!r}")
        elif k.endswith("_table") and (v.endswith(".csv") or "/" in v):
            # paths are relative to the subject file
            tables[k] = str((Path(source).parent / v).resolve()) if not Path(v).is_absolute() else v
    segs = segments_from_mapping(d.get("segments", {}), source)
    return Subject(height_m=height, mass_kg=mass, sex=sex, side=side, residual_fraction=residual,
                   segment_lengths=lengths, virtual_socket=vs, tables=dict(tables), segments=segs,
                   id=str(d.get("id", Path(source).stem)), source=source)
