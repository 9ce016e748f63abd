"""Prosthesis definitions: the rigid chain below the socket (socket/adapter, shank, foot), limits and sources.

Shipped definitions (``mocap_id/model/prostheses/*.toml``):

* ``ampro3`` — AMPRO3-informed: shank 4.42 kg and foot 1.02 kg, 120 N·m, 5 rad/s, knee 0–74°, ankle ±40° are
  verified (Zhao et al., CDC 2016); geometry, COMs, inertias and the socket/adapter mass are **estimates**
  (public stand-ins), and every such field is marked ``estimate`` in the file and in :attr:`Prosthesis.status`.
* ``osl-v2`` — the Open-Source Leg v2 from the public MuJoCo model (Apache-2.0), CAD-derived inertias, its
  sub-bodies lumped rigidly between joints with the parallel-axis theorem.

A prosthesis can also be read from a URDF (:func:`mocap_id.io.definitions.load_prosthesis_urdf`): a chain whose root link is the socket,
with two revolute joints (knee, ankle) about ±z, projected onto the sagittal x–y plane.

Frames (docs/NOTATION.md §Conventions): the **socket frame** has x anterior and y along the pylon, up; at zero
joint angles the pylon is vertical and the sole level. Knee flexion is + (the knee axis is −z), ankle
dorsiflexion is + (axis +z).

TOML schema::

    name = "..."
    description = "..."
    [socket]                 # everything rigidly attached below the socket joint, in the socket frame
    mass = 0.9               # kg      (or [[socket.parts]] with offset/mass/com/izz, lumped)
    com = [0.0, -0.05]       # m
    izz = 0.004              # kg·m², about the COM
    knee = [0.0, -0.21]      # knee joint centre in the socket frame, m; or "auto": where the intact knee is
    [shank]                  # in the knee joint frame
    mass = 4.42; com = [...]; izz = ...
    ankle = [0.0, -0.42]     # ankle joint centre in the knee frame
    [foot]                   # in the ankle joint frame
    mass = 1.02; com = [...]; izz = ...
    heel = [-0.05, -0.08]    # sole points in the ankle frame, sole level at zero ankle angle
    toe = [0.15, -0.08]
    [limits]
    knee_torque_Nm = 120; ankle_torque_Nm = 120; velocity_rad_s = 5
    knee_range_deg = [0, 74]; ankle_range_deg = [-40, 40]
    [status]                 # verified | derived | estimate, per field "body.field"
    "shank.mass" = "verified"
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from mocap_id._validate import number, reject_unknown, vector2
from mocap_id.errors import MissingFieldError, ValidationError
from mocap_id.model.rigid import PlanarInertia

SHIPPED = {"ampro3": "ampro3.toml", "osl-v2": "osl_v2.toml"}
STATUSES = ("verified", "derived", "estimate")


@dataclass(frozen=True)
class Limits:
    """Actuator and range limits of the prosthesis joints (SI: N·m, rad/s, rad)."""

    knee_torque_Nm: float = math.inf
    ankle_torque_Nm: float = math.inf
    velocity_rad_s: float = math.inf
    knee_range_rad: tuple[float, float] = (-math.inf, math.inf)
    ankle_range_rad: tuple[float, float] = (-math.inf, math.inf)


@dataclass(frozen=True)
class Prosthesis:
    """A transfemoral prosthesis as three rigid bodies joined by the knee and the ankle.

    Attributes
    ----------
    name : str
    socket : PlanarInertia
        Socket, adapter and everything rigid above the knee, in the socket frame.
    knee : tuple of float or None
        Knee joint centre in the socket frame, m; ``None`` means "auto": placed where the subject's intact knee
        would be (distance ``(1 - residual_fraction) * thigh_length`` below the socket).
    shank : PlanarInertia
        In the knee joint frame.
    ankle : tuple of float
        Ankle joint centre in the knee frame, m.
    foot : PlanarInertia
        In the ankle joint frame.
    heel, toe : tuple of float
        Sole contact points in the ankle frame, m (same height: the sole is level at zero ankle angle).
    limits : Limits
    status : Mapping[str, str]
        ``"body.field" -> verified | derived | estimate``; everything not listed is ``estimate``.
    source : str
    description : str
    """

    name: str
    socket: PlanarInertia
    knee: tuple[float, float] | None
    shank: PlanarInertia
    ankle: tuple[float, float]
    foot: PlanarInertia
    heel: tuple[float, float]
    toe: tuple[float, float]
    limits: Limits = field(default_factory=Limits)
    status: Mapping[str, str] = field(default_factory=dict)
    source: str = "code"
    description: str = ""

    @property
    def mass(self) -> float:
        """Total prosthesis mass, kg."""
        return self.socket.mass + self.shank.mass + self.foot.mass

    def field_status(self, key: str) -> str:
        """Status of field ``key`` (``"body.field"``): verified, derived or estimate (the default)."""
        return self.status.get(key, "estimate")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): bodies, joints, sole points (SI units), limits and statuses."""
        def body(b: PlanarInertia) -> dict[str, Any]:
            return {"mass_kg": b.mass, "com_m": list(b.com), "izz_kgm2": b.izz}

        return {"name": self.name, "source": self.source, "mass_kg": self.mass,
                "socket": body(self.socket), "knee_m": None if self.knee is None else list(self.knee),
                "shank": body(self.shank), "ankle_m": list(self.ankle), "foot": body(self.foot),
                "heel_m": list(self.heel), "toe_m": list(self.toe),
                "limits": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(self.limits).items()},
                "status": dict(self.status)}


def _body(t: Mapping[str, Any], name: str, source: str, extra: set[str]) -> PlanarInertia:
    src = f"{source} [{name}]"
    if not isinstance(t, Mapping):
        raise ValidationError(f"{source}: [{name}] must be a table")
    reject_unknown(t, {"mass", "com", "izz", "parts"} | extra, src)
    if "parts" in t:
        parts = []
        for i, p in enumerate(t["parts"]):
            psrc = f"{src} part {i + 1} ({p.get('name', '?')})"
            reject_unknown(p, {"name", "offset", "mass", "com", "izz"}, psrc)
            part = _inertia(p, psrc)
            parts.append(part.moved(vector2(p, "offset", psrc)) if "offset" in p else part)
        if not parts:
            raise ValidationError(f"{src}: 'parts' is empty")
        return PlanarInertia.combine(parts)
    return _inertia(t, src)


def _inertia(t: Mapping[str, Any], src: str) -> PlanarInertia:
    m = number(t, "mass", src, positive=True)
    com = vector2(t, "com", src)
    izz = number(t, "izz", src, positive=True)
    # A body's inertia about its own COM cannot be vanishingly small against m·r² of its extent; a value
    # < 1e-7 kg·m² is almost always a unit slip (g·mm² or kg·mm²).
    if izz < 1e-7:
        raise ValidationError(f"{src}: izz = {izz:g} kg·m² is non-physical (unit slip? expected kg·m²)")
    return PlanarInertia(m, com, izz)


def prosthesis_from_mapping(d: Mapping[str, Any], source: str = "mapping") -> Prosthesis:
    """Validate a parsed TOML table into a :class:`Prosthesis`; errors name ``source`` and the field."""
    reject_unknown(d, {"name", "description", "socket", "shank", "foot", "limits", "status", "references"},
                   source)
    for key in ("socket", "shank", "foot"):
        if key not in d:
            raise MissingFieldError(f"{source}: required table [{key}] is missing")
    sock = _body(d["socket"], "socket", source, {"knee"})
    knee_raw = d["socket"].get("knee")
    if knee_raw is None:
        raise MissingFieldError(f"{source} [socket]: required field 'knee' is missing (a point [x, y] or \"auto\")")
    knee = None if knee_raw == "auto" else vector2(d["socket"], "knee", f"{source} [socket]")
    shank = _body(d["shank"], "shank", source, {"ankle"})
    ankle = vector2(d["shank"], "ankle", f"{source} [shank]")
    foot = _body(d["foot"], "foot", source, {"heel", "toe"})
    heel = vector2(d["foot"], "heel", f"{source} [foot]")
    toe = vector2(d["foot"], "toe", f"{source} [foot]")
    if abs(heel[1] - toe[1]) > 1e-9:
        raise ValidationError(f"{source} [foot]: heel and toe must be at the same height (the sole is level at "
                              f"zero ankle angle); got y = {heel[1]:g} and {toe[1]:g}")
    if not toe[0] > heel[0]:
        raise ValidationError(f"{source} [foot]: toe x ({toe[0]:g}) must be ahead of heel x ({heel[0]:g})")
    if ankle[1] >= 0 or (knee is not None and knee[1] >= 0):
        raise ValidationError(f"{source}: the knee (in the socket frame) and the ankle (in the knee frame) must lie "
                              "below their parent joint (negative y)")
    lim = d.get("limits", {})
    lsrc = f"{source} [limits]"
    reject_unknown(lim, {"knee_torque_Nm", "ankle_torque_Nm", "velocity_rad_s", "knee_range_deg",
                         "ankle_range_deg"}, lsrc)

    def rng(key: str) -> tuple[float, float]:
        if key not in lim:
            return (-math.inf, math.inf)
        lo, hi = vector2(lim, key, lsrc)
        if lo >= hi:
            raise ValidationError(f"{lsrc}: {key} must be [low, high] with low < high; got {[lo, hi]}")
        return (math.radians(lo), math.radians(hi))

    limits = Limits(
        knee_torque_Nm=number(lim, "knee_torque_Nm", lsrc, required=False, default=math.inf, positive=True),
        ankle_torque_Nm=number(lim, "ankle_torque_Nm", lsrc, required=False, default=math.inf, positive=True),
        velocity_rad_s=number(lim, "velocity_rad_s", lsrc, required=False, default=math.inf, positive=True),
        knee_range_rad=rng("knee_range_deg"), ankle_range_rad=rng("ankle_range_deg"))
    status = dict(d.get("status", {}))
    for k, v in status.items():
        if v not in STATUSES:
            raise ValidationError(f"{source} [status]: '{k}' must be one of {', '.join(STATUSES)}; got {v!r}")
    return Prosthesis(name=str(d.get("name", Path(source).stem)), socket=sock, knee=knee, shank=shank,
                      ankle=ankle, foot=foot, heel=heel, toe=toe, limits=limits, status=status, source=source,
                      description=str(d.get("description", "")).strip())
