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
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from mocap_id._validate import choice, number, reject_unknown
from mocap_id.errors import MissingFieldError, ValidationError

SEXES = ("female", "male", "average")
SIDES = ("right", "left")
SEGMENT_LENGTH_KEYS = ("thigh", "shank", "hat", "foot", "ankle_height", "heel")
SOCKET_SEGMENTS = ("hip", "thigh", "shank")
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
             "virtual_socket", "tables", "notes", "mass_note"}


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
    return Subject(height_m=height, mass_kg=mass, sex=sex, side=side, residual_fraction=residual,
                   segment_lengths=lengths, virtual_socket=vs, tables=dict(tables),
                   id=str(d.get("id", Path(source).stem)), source=source)
