"""The ``mocap-id model`` use cases: show the scaled model, check the paper's identities on it, export it as URDF.

Each returns a frozen result with ``to_dict`` (JSON) and ``to_text`` (terminal) renderings, or the written path.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mocap_id._plain import plain
from mocap_id.errors import ValidationError


def load_models(subject=None, prosthesis=None):
    """:func:`mocap_id.io.definitions.load_models`, imported when called (it loads Pinocchio, which
    ``model show`` does not need)."""
    from mocap_id.io.definitions import load_models as load

    return load(subject, prosthesis)


@dataclass(frozen=True)
class ModelSpecs:
    """The full-system and subsystem model specs without their Pinocchio models: what ``model show`` reads
    (``.full.spec``, ``.sub.spec``, like :class:`mocap_id.model.build.SystemModels`)."""

    full: Any
    sub: Any


@dataclass(frozen=True)
class _Spec:
    spec: Any


@dataclass(frozen=True)
class ModelDescription:
    """What ``mocap-id model show`` prints: every segment's parameters and where they came from.

    ``models`` has ``.full.spec`` and ``.sub.spec``: a :class:`mocap_id.model.build.SystemModels` or, from
    :func:`describe_model`, a :class:`ModelSpecs` (no Pinocchio import: ``model show`` answers in a few tenths of a
    second).
    """

    models: Any

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): coordinates, groups, segments (SI units) and the model's metadata."""
        spec = self.models.full.spec
        return {
            "model": spec.name,
            "coordinates": list(spec.coordinate_names),
            "groups": {"theta_l": list(spec.group_names("l")), "theta_f": list(spec.group_names("f")),
                       "theta_s": list(spec.group_names("s"))},
            "subsystem_coordinates": list(self.models.sub.spec.coordinate_names),
            "total_mass_kg": spec.total_mass,
            "segments": [{"name": s.name, "mass_kg": s.mass_kg, "length_m": s.length_m, "com_m": list(s.com_m),
                          "izz_kgm2": s.izz_kgm2, "source": s.source} for s in spec.segments],
            "metadata": plain(dict(spec.metadata)),
        }

    def to_text(self) -> str:
        """What ``mocap-id model show`` prints: the segment table, the subject and the prosthesis."""
        spec = self.models.full.spec
        md = spec.metadata
        lines = [f"model: {spec.name}", "sagittal plane only; SI units; x forward, y up, z to the right"
                 " (docs/NOTATION.md §Conventions)",
                 f"coordinates (12): {' '.join(spec.coordinate_names)}",
                 f"  θ_l {' '.join(spec.group_names('l'))} | θ_f {' '.join(spec.group_names('f'))} | "
                 f"θ_s {' '.join(spec.group_names('s'))}",
                 f"subsystem: {' '.join(self.models.sub.spec.coordinate_names)}", ""]
        hdr = f"{'segment':<22}{'mass kg':>9}{'length m':>10}{'COM x m':>9}{'COM y m':>9}{'Izz kg·m²':>11}  source"
        lines += [hdr, "-" * len(hdr)]
        for s in spec.segments:
            lines.append(f"{s.name:<22}{s.mass_kg:9.3f}{s.length_m:10.3f}{s.com_m[0]:9.3f}{s.com_m[1]:9.3f}"
                         f"{s.izz_kgm2:11.4f}  {s.source}")
        lines.append("-" * len(hdr))
        lines.append(f"{'total':<22}{spec.total_mass:9.3f}")
        subj = md.get("subject", {})
        lines += ["", f"subject: {subj.get('height_m')} m, {subj.get('mass_kg')} kg, {subj.get('sex')}, "
                      f"amputated side: {subj.get('side') or 'none (able-bodied)'}  [{subj.get('source')}]"]
        if "prosthesis" in md:
            p = md["prosthesis"]
            lines.append(f"prosthesis: {p['name']}, {p['mass_kg']:.3f} kg  [{p['source']}]")
            lines.append(f"human mass {md['mass_human_kg']:.3f} kg; estimated intact-body mass "
                         f"{md['mass_intact_estimate_kg']:.3f} kg (fraction lost {md['fraction_lost']:.4f})")
        sock = md.get("socket", {})
        lines.append(f"socket: {sock.get('side')} {sock.get('segment')}"
                     + (f" at {sock.get('fraction'):g} of its length" if sock.get("segment") != "hip" else ""))
        lines.append("COM y of the HAT is measured up from the hip; limbs hang along −y from their proximal joint.")
        for note in md.get("notes", []):
            lines.append(f"note: {note}")
        return "\n".join(lines)


#: Metrics of ``model check`` that have no bound, and why (they are printed for contrast, never pass or fail).
UNBOUNDED_METRICS = {
    "g3_block_constrained_rel_max": (
        "no bound, for contrast only: with the contact constraint, the block of D⁻¹(B + Jᵀλ_g) coupling the human "
        "inputs to the prosthesis rows has no structural zero (a relative size of a few per cent or more is "
        "expected, not an error); the structural zero the separation rests on is that of the unconstrained D⁻¹B "
        "(ĝ₃ʳ, paper eq. 13; docs/THEORY.md), g3_block_rel_max, bounded by 1e-10"),
}


@dataclass(frozen=True)
class ModelCheckOutcome:
    """What ``mocap-id model check`` prints: the model check (:class:`mocap_id.dynamics.checks.ModelCheck`, whose
    attributes it forwards) and, in ``to_dict``, why a metric without a bound has none."""

    check: Any

    def __getattr__(self, name: str) -> Any:
        return getattr(self.check, name)

    @property
    def passed(self) -> bool:
        """Whether every bounded metric is within its bound (docs/FORMATS.md §Tolerances)."""
        return bool(self.check.passed)

    def to_dict(self) -> dict[str, Any]:
        """The check as JSON: every metric, its bound in ``bounds``, and ``unbounded`` (metric -> why)."""
        d = self.check.to_dict()
        d["unbounded"] = {k: v for k, v in UNBOUNDED_METRICS.items() if k in d}
        return d

    def to_text(self) -> str:
        """The check as the terminal table."""
        return self.check.to_text()


def describe_model(subject=None, prosthesis=None) -> ModelDescription:
    """The scaled model for ``mocap-id model show``: its specs only (segments, masses, lengths, inertias and their
    sources), not the Pinocchio models, which showing them does not need.

    Parameters
    ----------
    subject : Subject, str or Path, optional
        A subject or its TOML file; default the paper's subject.
    prosthesis : Prosthesis, str or Path, optional
        A prosthesis, a shipped name or a TOML/URDF file; default ``ampro3`` for an amputee.

    Returns
    -------
    ModelDescription
    """
    from mocap_id.io.definitions import resolve_prosthesis, resolve_subject
    from mocap_id.model.spec import full_system_spec, subsystem_spec

    subj = resolve_subject(subject)
    full = full_system_spec(subj, resolve_prosthesis(subj, prosthesis))
    return ModelDescription(ModelSpecs(_Spec(full), _Spec(subsystem_spec(full))))


def check_model(subject=None, prosthesis=None, n_states: int = 200, seed: int = 0):
    """The paper's identities on ``n_states`` random states (``mocap-id model check``)."""
    from mocap_id.control.theorems import theorem_report
    from mocap_id.dynamics.checks import check_models

    if n_states < 1:
        raise ValidationError(f"n_states must be >= 1, got {n_states}")

    models = load_models(subject, prosthesis)
    check = check_models(models, n_states=n_states, seed=seed)
    try:  # the walking outputs need a transfemoral layout (knee and ankle in the subsystem)
        from mocap_id.app.walking import DEFAULT_GAIT, load_gait

        gait = load_gait()
        n_t = max(1, min(n_states, 40))  # per domain; each state is a pair of 12x12 affine solves
        rep = theorem_report(models, gait, n_states=n_t, seed=seed)
    except ValidationError as exc:
        return ModelCheckOutcome(replace(check, theorems={"theorem1_max_abs_Nm": float("nan"),
                                                          "theorem2_max_abs_Nm": float("nan"),
                                                          "gait": f"not applicable: {exc}", "n_states": 0}))
    return ModelCheckOutcome(replace(check, theorems={"theorem1_max_abs_Nm": max(rep.theorem1_max_abs_Nm.values()),
                                                      "theorem2_max_abs_Nm": max(rep.theorem2_max_abs_Nm.values()),
                                                      "gait": f"{DEFAULT_GAIT} (shipped optimized gait)",
                                                      "n_states": n_t}))


def export_urdf(path: str | Path, subject=None, prosthesis=None, which: str = "full") -> Path:
    """Write the scaled full-system (or subsystem) model as URDF, atomically."""
    from mocap_id.io.definitions import write_text_atomic
    from mocap_id.model.urdf import spec_to_urdf

    if which not in ("full", "subsystem"):
        raise ValidationError(f"which must be 'full' or 'subsystem', got {which!r}")
    models = load_models(subject, prosthesis)
    spec = models.full.spec if which == "full" else models.sub.spec
    return write_text_atomic(path, spec_to_urdf(spec))
