"""Engine-independent description of the sagittal human–prosthesis model (paper Sec. IV,
docs/THEORY.md §Model, docs/NOTATION.md §Conventions).

A :class:`ModelSpec` is a tree of planar joints (prismatic x, prismatic y, revolute ±z), each carrying one rigid
body and a placement in its parent joint's frame. Pinocchio models (:mod:`mocap_id.model.build`), the URDF
export and the OpenSim/biorbd cross-checks are all generated from it, so every engine sees the same numbers.

Full system, generalized coordinates θ = (θ_l, θ_f, θ_s) in this order (12 coordinates, docs/NOTATION.md
names; right transfemoral shown)::

    θ_l: base_x, base_y, base_rz          planar base at the hip joint centre, HAT attached (PX → PY → RZ)
         hip_l, knee_l, ankle_l           intact leg
         hip_r                            residual hip (carries the residual thigh)
    θ_f: socket_x, socket_y, socket_rz    the socket fixed joint, held at zero (3 holonomic constraints);
                                          translations along, and rotation about, the residual-thigh axes
    θ_s: knee_r, ankle_r                  prosthesis joints (the separable subsystem)

Equivalent subsystem (paper Sec. III-B, Fig. 2 right): θ̄ = (θ̄_B, θ_s) with θ̄_B = (socket_world_x,
socket_world_y, socket_world_rz), the socket frame's world position and orientation (PX → PY → RZ in world
axes), followed by the same prosthesis joints and bodies.

Frames at zero configuration: x forward, y up; segments hang along −y from their proximal joint; the sole is
level. Joint senses: hip +z (flexion +), knee −z (flexion +), ankle +z (dorsiflexion +).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

from mocap_id.errors import ValidationError
from mocap_id.model.prosthesis import Prosthesis
from mocap_id.model.rigid import PlanarInertia
from mocap_id.model.subject import Subject

GRAVITY = 9.81  # m/s², as in Winter's tables and most gait software
HIP_SOCKET_HAT_FRACTION = 0.01  # share of the HAT carried by a virtual socket placed at the hip
SIDES = ("l", "r")
_MASSLESS = PlanarInertia(0.0, (0.0, 0.0), 0.0)


@dataclass(frozen=True)
class JointSpec:
    """One planar joint and the rigid body it carries.

    Attributes
    ----------
    name : str
        Generalized-coordinate name (docs/NOTATION.md §Conventions).
    kind : {"px", "py", "rz"}
        Translation along the parent frame's x / y axis, or rotation about z.
    axis_sign : {+1, -1}
        Sense of the axis (the knee rotates about −z so that flexion is +).
    parent : str or None
        Name of the parent joint, ``None`` for the world.
    placement : tuple of float
        (x, y, angle) of this joint's frame in the parent joint's frame, m and rad.
    body : PlanarInertia
        Inertia rigidly attached to this joint's frame (expressed in it).
    group : {"l", "f", "s"}
        θ_l (rest of the system), θ_f (socket fixed joint) or θ_s (subsystem), paper Sec. III-A.
    actuated : bool
        Whether the joint has an actuator / net joint moment in B.
    segment : str
        Name of the segment the body represents ("" for massless links).
    """

    name: str
    kind: str
    axis_sign: int
    parent: str | None
    placement: tuple[float, float, float]
    body: PlanarInertia
    group: str
    actuated: bool
    segment: str = ""


@dataclass(frozen=True)
class FrameSpec:
    """A named frame rigidly attached to a joint: (x, y) in the joint frame, same orientation."""

    name: str
    joint: str
    position: tuple[float, float]


@dataclass(frozen=True)
class SegmentInfo:
    """Human-readable summary of one segment for ``model show`` and reports (SI units)."""

    name: str
    mass_kg: float
    length_m: float
    com_m: tuple[float, float]
    izz_kgm2: float
    source: str


@dataclass(frozen=True)
class ModelSpec:
    """A planar rigid-body tree; see the module docstring for the coordinate layout."""

    name: str
    joints: tuple[JointSpec, ...]
    frames: tuple[FrameSpec, ...]
    segments: tuple[SegmentInfo, ...] = ()
    gravity: float = GRAVITY
    side: str = "r"
    metadata: Mapping[str, Any] = field(default_factory=dict)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Coordinate names, in joint order (the order of q, v, τ)."""
        return tuple(j.name for j in self.joints)

    @property
    def total_mass(self) -> float:
        """Sum of the body masses, kg."""
        return sum(j.body.mass for j in self.joints)

    def joint(self, name: str) -> JointSpec:
        """The joint of coordinate ``name`` (``KeyError`` if none)."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    def frame(self, name: str) -> FrameSpec:
        """The frame named ``name`` (``KeyError`` if none)."""
        for f in self.frames:
            if f.name == name:
                return f
        raise KeyError(name)

    def group_names(self, group: str) -> tuple[str, ...]:
        """Coordinates of group ``group`` (``"l"``, ``"f"``, ``"s"``: θ_l, θ_f, θ_s), in order."""
        return tuple(j.name for j in self.joints if j.group == group)

    def with_scaled_human(self, factor: float) -> "ModelSpec":
        """Every human body's mass and inertia multiplied by ``factor`` (paper's Model 2), prosthesis unchanged."""
        joints = tuple(replace(j, body=PlanarInertia(j.body.mass * factor, j.body.com, j.body.izz * factor))
                       if j.group == "l" else j for j in self.joints)
        return replace(self, joints=joints, name=f"{self.name} (human x{factor:.4g})")


# ---------------------------------------------------------------------------------------------------------------
# Human segment parameters


@dataclass(frozen=True)
class HumanSegments:
    """Scaled human segment parameters for one subject, before assembly (SI units).

    ``mass_intact_kg`` is the estimated intact-body mass m_h / (1 − f_lost) (docs/FORMATS.md §Defaults); for
    able-bodied subjects it is the subject's mass.
    """

    hat: PlanarInertia          # in the base (hip) frame
    thigh: PlanarInertia        # in the hip joint frame
    shank: PlanarInertia        # in the knee joint frame
    foot: PlanarInertia         # in the ankle joint frame
    lengths: Mapping[str, float]
    mass_human_kg: float
    mass_intact_kg: float
    fraction_lost: float
    sources: Mapping[str, str]
    notes: tuple[str, ...]
    table: Mapping[str, Any]


def human_segments(subject: Subject, prosthesis: Prosthesis | None) -> HumanSegments:
    """Scale the body-segment table to ``subject`` (the mass bookkeeping of docs/THEORY.md §Model for an
    amputee)."""
    from mocap_id.anthropometry import sagittal_segment_set

    sset = sagittal_segment_set(sex=subject.sex, **dict(subject.tables))
    seg = sset.segments
    absolute = dict(subject.segments)
    H = subject.height_m
    measured = dict(subject.segment_lengths)
    measured.update({k: v.length_m for k, v in absolute.items()})
    L = {
        "hat": measured.get("hat", seg["hat"].length_fraction * H),
        "thigh": measured.get("thigh", seg["thigh"].length_fraction * H),
        "shank": measured.get("shank", seg["shank"].length_fraction * H),
        "foot": measured.get("foot", sset.foot_length * H),
        "ankle_height": measured.get("ankle_height", sset.ankle_height * H),
    }
    L["heel"] = measured.get("heel", sset.heel_fraction * L["foot"])
    length_source = {k: ("absolute segment parameters" if k in absolute else
                         "measured" if k in measured else "height fraction") for k in L}

    def frac_mass(name: str) -> float:  # fraction of the intact body mass, for segments from the table
        return 0.0 if name in absolute else seg[name].mass_fraction

    def abs_mass(name: str) -> float:
        return absolute[name].mass_kg if name in absolute else 0.0

    if subject.is_amputee:
        if prosthesis is None:
            raise ValidationError(f"subject ({subject.source}) is an amputee: a prosthesis is required")
        m_h = subject.mass_kg - prosthesis.mass
        if m_h <= 0.3 * subject.mass_kg:
            raise ValidationError(f"subject ({subject.source}): mass_kg = {subject.mass_kg:g} leaves only {m_h:g} kg "
                                  f"for the human after the {prosthesis.mass:g} kg prosthesis")
        r = subject.residual_fraction
        # lost = (1 - r) thigh + shank + foot; absolute masses count in kg, table ones as fractions of M
        lost_kg = abs_mass("thigh") * (1 - r) + abs_mass("shank") + abs_mass("foot")
        lost_frac = frac_mass("thigh") * (1 - r) + frac_mass("shank") + frac_mass("foot")
        M = (m_h + lost_kg) / (1.0 - lost_frac)
        f_lost = (lost_kg + lost_frac * M) / M
    else:
        m_h, f_lost, M = subject.mass_kg, 0.0, subject.mass_kg

    extra_notes: list[str] = []

    def limb(name: str, length: float, sign: float) -> PlanarInertia:
        if name in absolute:
            a = absolute[name]
            return PlanarInertia(a.mass_kg, a.com_m, a.izz_kg_m2)
        s = seg[name]
        m = s.mass_fraction * M
        return PlanarInertia(m, (0.0, sign * s.com_fraction * length), m * (s.rg_fraction * length) ** 2)

    s_foot = seg["foot"]
    if "foot" in absolute:
        a = absolute["foot"]
        com = (a.com_m[0], -0.5 * L["ankle_height"]) if a.foot_com_mid_height else a.com_m
        foot = PlanarInertia(a.mass_kg, com, a.izz_kg_m2)
    else:
        m_foot = s_foot.mass_fraction * M
        # Foot COM: com_fraction of the heel-to-toe length from the heel, halfway between the ankle and the sole
        # (an assumption: the tables give the COM along the segment only).
        foot = PlanarInertia(m_foot, (-L["heel"] + s_foot.com_fraction * L["foot"], -0.5 * L["ankle_height"]),
                             m_foot * (s_foot.rg_fraction * L["foot"]) ** 2)
    hat = limb("hat", L["hat"], +1.0)
    thigh, shank = limb("thigh", L["thigh"], -1.0), limb("shank", L["shank"], -1.0)
    if absolute and "hat" not in absolute:
        # The HAT takes what the legs leave of the intact mass, so that the body still weighs M.
        rest = M - 2.0 * (thigh.mass + shank.mass + foot.mass)
        if rest <= 0.2 * M:
            raise ValidationError(f"subject ({subject.source}): the legs of [segments] weigh "
                                  f"{2 * (thigh.mass + shank.mass + foot.mass):.2f} kg of {M:.2f} kg; less than 20 % "
                                  "would be left for the head, arms and trunk")
        hat = PlanarInertia(rest, hat.com, hat.izz * rest / hat.mass)
        extra_notes.append(f"HAT mass {rest:.3f} kg = body mass − the legs' masses (legs from [segments]); its COM "
                           "and radius of gyration from the table")
    elif absolute:
        total = hat.mass + 2.0 * (thigh.mass + shank.mass + foot.mass)
        if abs(total - M) > 0.02 * M:
            raise ValidationError(f"subject ({subject.source}): the segment masses add up to {total:.2f} kg (legs "
                                  f"counted twice) but the {'intact-body estimate' if subject.is_amputee else 'subject'}"
                                  f" mass is {M:.2f} kg (more than 2 % apart); check mass_kg and [segments]")
        if abs(total - M) > 1e-9:
            extra_notes.append(f"segment masses add up to {total:.3f} kg, the subject's mass is {M:.3f} kg: the "
                               "model weighs what its segments weigh")
    sources = {k: _short_source(v) for k, v in seg.items()}
    sources.update({k: v.source for k, v in absolute.items()})
    if absolute and "hat" not in absolute:
        sources["hat"] = "mass: body mass − legs; COM and Rg: " + sources["hat"]
    notes = tuple(sset.notes) + tuple(extra_notes) + tuple(
        f"segment {k}: absolute parameters from {v.source} (mass {v.mass_kg:.3f} kg, COM {list(v.com_m)} m, "
        f"Izz {v.izz_kg_m2:.4f} kg·m², length {v.length_m:.3f} m)" for k, v in absolute.items())
    return HumanSegments(
        hat=hat, thigh=thigh, shank=shank, foot=foot, lengths=L, mass_human_kg=m_h, mass_intact_kg=M,
        fraction_lost=f_lost, sources={**sources, **{f"length.{k}": v for k, v in length_source.items()}},
        notes=notes, table=sset.to_dict())


def _short_source(s) -> str:
    """"mass plagenhoef1983, COM plagenhoef1983, Rg winter2009, length winter2009" for one segment."""
    def table(src: str) -> str:
        return src.split(":", 1)[0].strip() if src else "?"

    return (f"mass {table(s.mass_source)}, COM {table(s.com_source)}, Rg {table(s.rg_source)}, "
            f"length {table(s.length_source)}")


def split_segment(body: PlanarInertia, length: float, fraction: float) -> tuple[PlanarInertia, PlanarInertia]:
    """Split a segment hanging along −y into a proximal and a distal rigid part at ``fraction`` of its length.

    Used for a virtual socket inside an able-bodied segment. The two parts, rejoined rigidly, have exactly the
    mass, COM and moment of inertia of the original, so a model with a virtual socket at zero gives the same
    torques as the unsplit model. Masses follow a uniform-density split (f, 1 − f); both part COMs are shifted
    by the same amount so the composite COM is the original one; the remaining inertia is shared in proportion
    to mass. The distal part is returned in the frame of the cut point.
    """
    f = fraction
    m1, m2 = f * body.mass, (1 - f) * body.mass
    c = body.com[1]  # negative: below the proximal joint
    shift = c - (-0.5 * length)
    y1, y2 = -0.5 * f * length + shift, -0.5 * (1 + f) * length + shift
    spread = m1 * (y1 - c) ** 2 + m2 * (y2 - c) ** 2
    k2 = (body.izz - spread) / body.mass
    if k2 < 0:
        raise ValidationError(f"cannot split a segment of inertia {body.izz:g} kg·m² at fraction {f:g}: the mass "
                              "distribution would need a negative part inertia")
    proximal = PlanarInertia(m1, (body.com[0], y1), m1 * k2)
    distal = PlanarInertia(m2, (body.com[0], y2 + f * length), m2 * k2)
    return proximal, distal


# ---------------------------------------------------------------------------------------------------------------
# Assembly


def _rz(name, parent, xy, body, group, actuated, segment, sign=+1):
    return JointSpec(name, "rz", sign, parent, (xy[0], xy[1], 0.0), body, group, actuated, segment)


def _planar_base(prefix: str, parent: str | None, xy: tuple[float, float], body: PlanarInertia, group: str,
                 segment: str) -> list[JointSpec]:
    """PX → PY → RZ chain (docs/NOTATION.md floating bases): massless translations, the body on the
    rotation."""
    return [JointSpec(f"{prefix}_x", "px", 1, parent, (xy[0], xy[1], 0.0), _MASSLESS, group, False),
            JointSpec(f"{prefix}_y", "py", 1, f"{prefix}_x", (0.0, 0.0, 0.0), _MASSLESS, group, False),
            JointSpec(f"{prefix}_rz", "rz", 1, f"{prefix}_y", (0.0, 0.0, 0.0), body, group, False, segment)]


def _foot_frames(side: str, joint: str, heel: tuple[float, float], toe: tuple[float, float]) -> list[FrameSpec]:
    return [FrameSpec(f"foot_{side}_heel", joint, heel), FrameSpec(f"foot_{side}_toe", joint, toe),
            FrameSpec(f"foot_{side}_sole", joint, (0.0, heel[1]))]


def full_system_spec(subject: Subject, prosthesis: Prosthesis | None = None,
                     human: HumanSegments | None = None) -> ModelSpec:
    """The 12-coordinate full system for ``subject`` (amputee with ``prosthesis``, or able-bodied with a
    virtual socket), docs/THEORY.md §Model and docs/NOTATION.md §Conventions."""
    hs = human or human_segments(subject, prosthesis)
    L = hs.lengths
    sock = subject.socket
    s = "r" if sock.side == "right" else "l"
    o = "l" if s == "r" else "r"
    heel = (-L["heel"], -L["ankle_height"])
    toe = (L["foot"] - L["heel"], -L["ankle_height"])
    joints = _planar_base("base", None, (0.0, 0.0), hs.hat, "l", "hat")
    # intact (or other) leg
    joints += [_rz(f"hip_{o}", "base_rz", (0.0, 0.0), hs.thigh, "l", True, f"thigh_{o}"),
               _rz(f"knee_{o}", f"hip_{o}", (0.0, -L["thigh"]), hs.shank, "l", True, f"shank_{o}", sign=-1),
               _rz(f"ankle_{o}", f"knee_{o}", (0.0, -L["shank"]), hs.foot, "l", True, f"foot_{o}")]
    frames = _foot_frames(o, f"ankle_{o}", heel, toe)
    segments = [SegmentInfo("hat", hs.hat.mass, L["hat"], hs.hat.com, hs.hat.izz, hs.sources.get("hat", "")),
                SegmentInfo(f"thigh_{o}", hs.thigh.mass, L["thigh"], hs.thigh.com, hs.thigh.izz,
                            hs.sources.get("thigh", "")),
                SegmentInfo(f"shank_{o}", hs.shank.mass, L["shank"], hs.shank.com, hs.shank.izz,
                            hs.sources.get("shank", "")),
                SegmentInfo(f"foot_{o}", hs.foot.mass, L["foot"], hs.foot.com, hs.foot.izz,
                            hs.sources.get("foot", ""))]
    meta: dict[str, Any] = {"subject": subject.to_dict(), "mass_human_kg": hs.mass_human_kg,
                            "mass_intact_estimate_kg": hs.mass_intact_kg, "fraction_lost": hs.fraction_lost,
                            "lengths_m": dict(L), "segment_table": dict(hs.table), "notes": list(hs.notes),
                            "segment_parameters_source": {k: v for k, v in hs.sources.items()},
                            "gravity_m_s2": GRAVITY, "socket": {"side": sock.side, "segment": sock.segment,
                                                                "fraction": sock.fraction}}
    if subject.is_amputee:
        assert prosthesis is not None  # checked in human_segments
        r = subject.residual_fraction
        Lr = r * L["thigh"]
        m_res = r * hs.thigh.mass
        # Residual thigh: uniform density (docs/FORMATS.md §Defaults): COM at mid-residual, uniform-rod
        # inertia.
        residual = PlanarInertia(m_res, (0.0, -0.5 * Lr), m_res * Lr ** 2 / 12.0)
        knee = prosthesis.knee if prosthesis.knee is not None else (0.0, -(L["thigh"] - Lr))
        joints.append(_rz(f"hip_{s}", "base_rz", (0.0, 0.0), residual, "l", True, f"residual_thigh_{s}"))
        joints += _planar_base("socket", f"hip_{s}", (0.0, -Lr), prosthesis.socket, "f", "prosthesis_socket")
        joints += [_rz(f"knee_{s}", "socket_rz", knee, prosthesis.shank, "s", True, "prosthesis_shank", sign=-1),
                   _rz(f"ankle_{s}", f"knee_{s}", prosthesis.ankle, prosthesis.foot, "s", True, "prosthesis_foot")]
        frames += _foot_frames(s, f"ankle_{s}", prosthesis.heel, prosthesis.toe)
        p_src = f"prosthesis {prosthesis.name} ({prosthesis.source})"
        segments += [SegmentInfo(f"residual_thigh_{s}", m_res, Lr, residual.com, residual.izz,
                                 f"thigh x residual_fraction {r:g}, uniform density"),
                     SegmentInfo("prosthesis_socket", prosthesis.socket.mass, math.hypot(*knee),
                                 prosthesis.socket.com, prosthesis.socket.izz, p_src),
                     SegmentInfo("prosthesis_shank", prosthesis.shank.mass, math.hypot(*prosthesis.ankle),
                                 prosthesis.shank.com, prosthesis.shank.izz, p_src),
                     SegmentInfo("prosthesis_foot", prosthesis.foot.mass, prosthesis.toe[0] - prosthesis.heel[0],
                                 prosthesis.foot.com, prosthesis.foot.izz, p_src)]
        meta["prosthesis"] = prosthesis.to_dict()
        name = f"{subject.id}: {sock.side} transfemoral, {prosthesis.name}"
    else:
        thigh, shank, foot = hs.thigh, hs.shank, hs.foot
        if sock.segment == "hip":
            # The socket sits at the hip centre on a sliver of the HAT (HIP_SOCKET_HAT_FRACTION of its mass, same
            # COM and radius of gyration, so the rejoined HAT and the whole system are unchanged). With nothing
            # between them, socket_rz and hip_r would be coaxial across a massless link and the unconstrained
            # D(θ) singular, so ĝ₃ʳ of D⁻¹B (paper Sec. III-A) would be undefined.
            e = HIP_SOCKET_HAT_FRACTION
            hat = joints[2].body
            joints[2] = replace(joints[2], body=PlanarInertia((1 - e) * hat.mass, hat.com, (1 - e) * hat.izz))
            sliver = PlanarInertia(e * hat.mass, hat.com, e * hat.izz)
            joints += _planar_base("socket", "base_rz", (0.0, 0.0), sliver, "f", "hat_sliver_at_hip_socket")
            joints += [_rz(f"hip_{s}", "socket_rz", (0.0, 0.0), thigh, "s", True, f"thigh_{s}"),
                       _rz(f"knee_{s}", f"hip_{s}", (0.0, -L["thigh"]), shank, "s", True, f"shank_{s}", sign=-1),
                       _rz(f"ankle_{s}", f"knee_{s}", (0.0, -L["shank"]), foot, "s", True, f"foot_{s}")]
        elif sock.segment == "thigh":
            prox, dist = split_segment(thigh, L["thigh"], sock.fraction)
            cut = sock.fraction * L["thigh"]
            joints.append(_rz(f"hip_{s}", "base_rz", (0.0, 0.0), prox, "l", True, f"thigh_{s}_proximal"))
            joints += _planar_base("socket", f"hip_{s}", (0.0, -cut), dist, "f", f"thigh_{s}_distal")
            joints += [_rz(f"knee_{s}", "socket_rz", (0.0, -(L["thigh"] - cut)), shank, "s", True, f"shank_{s}",
                           sign=-1),
                       _rz(f"ankle_{s}", f"knee_{s}", (0.0, -L["shank"]), foot, "s", True, f"foot_{s}")]
        else:  # shank
            prox, dist = split_segment(shank, L["shank"], sock.fraction)
            cut = sock.fraction * L["shank"]
            joints += [_rz(f"hip_{s}", "base_rz", (0.0, 0.0), thigh, "l", True, f"thigh_{s}"),
                       _rz(f"knee_{s}", f"hip_{s}", (0.0, -L["thigh"]), prox, "l", True, f"shank_{s}_proximal",
                           sign=-1)]
            joints += _planar_base("socket", f"knee_{s}", (0.0, -cut), dist, "f", f"shank_{s}_distal")
            joints.append(_rz(f"ankle_{s}", "socket_rz", (0.0, -(L["shank"] - cut)), foot, "s", True, f"foot_{s}"))
        frames += _foot_frames(s, f"ankle_{s}", heel, toe)
        segments += [SegmentInfo(f"thigh_{s}", thigh.mass, L["thigh"], thigh.com, thigh.izz,
                                 hs.sources.get("thigh", "")),
                     SegmentInfo(f"shank_{s}", shank.mass, L["shank"], shank.com, shank.izz,
                                 hs.sources.get("shank", "")),
                     SegmentInfo(f"foot_{s}", foot.mass, L["foot"], foot.com, foot.izz, hs.sources.get("foot", ""))]
        name = f"{subject.id}: able-bodied, virtual socket {sock.side} {sock.segment}" + (
            f" at {sock.fraction:g}" if sock.segment != "hip" else "")
    frames += [FrameSpec("socket", "socket_rz", (0.0, 0.0)), FrameSpec("hip", "base_rz", (0.0, 0.0)),
               FrameSpec("shoulder", "base_rz", (0.0, L["hat"]))]
    spec = ModelSpec(name=name, joints=tuple(joints), frames=tuple(frames), segments=tuple(segments), side=s,
                     metadata=meta)
    _check_tree(spec)
    return spec


def subsystem_spec(full: ModelSpec) -> ModelSpec:
    """The equivalent subsystem of ``full`` (paper Sec. III-B): a world-axis planar base at the socket frame
    (θ̄_B = socket_world_x, socket_world_y, socket_world_rz) carrying the socket body, then every joint below
    the socket, with the same bodies, placements and frames."""
    below: list[JointSpec] = []
    names = {"socket_rz"}
    for j in full.joints:
        if j.parent in names:
            below.append(j)
            names.add(j.name)
    socket_body = full.joint("socket_rz").body
    joints = _planar_base("socket_world", None, (0.0, 0.0), socket_body, "f",
                          full.joint("socket_rz").segment)
    joints += [replace(j, parent="socket_world_rz" if j.parent == "socket_rz" else j.parent) for j in below]
    frames = tuple(replace(f, joint="socket_world_rz" if f.joint == "socket_rz" else f.joint)
                   for f in full.frames if f.joint in names)
    seg_names = {j.segment for j in joints}
    segments = tuple(s for s in full.segments if s.name in seg_names)
    spec = ModelSpec(name=f"subsystem of {full.name}", joints=tuple(joints), frames=frames, segments=segments,
                     gravity=full.gravity, side=full.side, metadata={"full_system": full.name})
    _check_tree(spec)
    return spec


def _check_tree(spec: ModelSpec) -> None:
    seen: set[str] = set()
    for j in spec.joints:
        if j.parent is not None and j.parent not in seen:
            raise ValidationError(f"model '{spec.name}': joint {j.name} listed before its parent {j.parent}")
        if j.name in seen:
            raise ValidationError(f"model '{spec.name}': duplicate joint name {j.name}")
        seen.add(j.name)
    for f in spec.frames:
        if f.joint not in seen:
            raise ValidationError(f"model '{spec.name}': frame {f.name} on unknown joint {f.joint}")
