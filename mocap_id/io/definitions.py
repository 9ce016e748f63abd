"""Loading subject and prosthesis definitions from files (TOML, URDF, the shipped prostheses) — the file side
of :mod:`mocap_id.model.subject` and :mod:`mocap_id.model.prosthesis`, whose ``*_from_mapping`` functions do the
validation."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mocap_id.errors import InputFileError, MissingFileError, ValidationError
from mocap_id.io.atomic import atomic_write_text
from mocap_id.io.toml import read_toml
from mocap_id.model.prosthesis import SHIPPED, Prosthesis, prosthesis_from_mapping
from mocap_id.model.rigid import PlanarInertia
from mocap_id.model.subject import Subject, default_subject, subject_from_mapping

if TYPE_CHECKING:  # the models need Pinocchio: imported when they are built, not with the readers
    from mocap_id.model.build import SystemModels


def load_subject(path: str | Path | None = None) -> Subject:
    """Read a subject TOML file (schema in :mod:`mocap_id.model.subject`) or a scaled OpenSim model ``.osim``
    (:func:`mocap_id.io.opensim.osim_model.read_osim_subject`); ``None`` gives the paper's subject."""
    if path is None:
        return default_subject()
    if Path(path).suffix.lower() == ".osim":  # a scaled OpenSim model: its bodies, projected (docs/FORMATS.md)
        from mocap_id.io.opensim.osim_model import read_osim_subject

        return read_osim_subject(path)
    return subject_from_mapping(read_toml(path, "subject"), source=str(path))


def load_prosthesis(spec: str | Path | None = None) -> Prosthesis:
    """Load a prosthesis: ``None`` (default ``ampro3``), a shipped name, a TOML path or a URDF path."""
    if spec is None:
        spec = "ampro3"
    if isinstance(spec, str) and spec.lower() in SHIPPED:
        import tomllib

        res = resources.files("mocap_id.model") / "prostheses" / SHIPPED[spec.lower()]
        return prosthesis_from_mapping(tomllib.loads(res.read_text(encoding="utf-8")),
                                       source=f"shipped:{spec.lower()}")
    p = Path(spec)
    if not p.exists():
        raise MissingFileError(f"prosthesis '{spec}' is neither a shipped name ({', '.join(SHIPPED)}) nor an "
                               "existing file")
    if p.suffix.lower() == ".urdf":
        return load_prosthesis_urdf(p)
    if p.suffix.lower() != ".toml":
        raise InputFileError(f"prosthesis file '{p}': expected a .toml or .urdf file")
    return prosthesis_from_mapping(read_toml(p, "prosthesis"), source=str(p))


def resolve_subject(subject: Subject | str | Path | None) -> Subject:
    """A subject given as an object, a TOML path, or ``None`` (the paper's subject)."""
    return subject if isinstance(subject, Subject) else load_subject(subject)


def resolve_prosthesis(subject: Subject, prosthesis: Prosthesis | str | Path | None) -> Prosthesis | None:
    """The prosthesis of ``subject``: an object, a shipped name, a TOML or URDF path, or ``None`` (``ampro3``);
    ``None`` for an able-bodied subject, who wears none."""
    if not subject.is_amputee:
        return None
    return prosthesis if isinstance(prosthesis, Prosthesis) else load_prosthesis(prosthesis)


def load_models(subject: Subject | str | Path | None = None,
                prosthesis: Prosthesis | str | Path | None = None) -> "SystemModels":
    """Full-system and subsystem models from a subject (object, TOML path, or ``None`` for the paper's) and a
    prosthesis (object, shipped name ``ampro3``/``osl-v2``, TOML or URDF path, or ``None`` for ``ampro3``)."""
    from mocap_id.model.build import build_models

    subj = resolve_subject(subject)
    return build_models(subj, resolve_prosthesis(subj, prosthesis))


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`mocap_id.io.atomic.atomic_write_text`)."""
    return atomic_write_text(path, text, "file")

def _planar(inertia, where: str) -> PlanarInertia:
    c = np.asarray(inertia.lever)
    if abs(c[2]) > 1e-9:
        # An out-of-plane COM offset does not change sagittal dynamics; the projection keeps (x, y).
        pass
    return PlanarInertia(float(inertia.mass), (float(c[0]), float(c[1])), float(inertia.inertia[2, 2]))


def load_prosthesis_urdf(path: str | Path):
    """Read a prosthesis chain from a URDF (see the module docstring for the expected structure)."""
    import pinocchio as pin

    p = Path(path)
    try:
        model = pin.buildModelFromUrdf(str(p))
    except Exception as exc:  # pinocchio raises ValueError / RuntimeError with its parser message
        raise InputFileError(f"prosthesis URDF '{p}' could not be parsed: {exc}") from None
    if model.njoints != 3:
        raise ValidationError(f"prosthesis URDF '{p}': expected exactly two moving joints (knee, then ankle) "
                              f"below the socket root link; found {model.njoints - 1}: "
                              f"{', '.join(list(model.names)[1:])}")
    axes = []
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    for jid in (1, 2):
        jm = model.joints[jid]
        S = np.asarray(pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)).reshape(6, -1)
        s = S[:, jm.idx_v] if jm.nv == 1 else None
        if s is None or np.abs(s[:5]).max() > 1e-9 or abs(abs(s[5]) - 1) > 1e-9:
            raise ValidationError(f"prosthesis URDF '{p}': joint '{model.names[jid]}' must be revolute about ±z "
                                  f"(sagittal plane); it is {jm.shortname()} with motion subspace "
                                  f"{None if s is None else np.round(s, 6).tolist()}")
        axes.append(int(np.sign(s[5])))
        pl = model.jointPlacements[jid]
        if not np.allclose(pl.rotation, np.eye(3), atol=1e-9):
            raise ValidationError(f"prosthesis URDF '{p}': joint '{model.names[jid]}' has a rotated origin; "
                                  "only translations in the x-y plane are supported")
    if axes != [-1, 1]:
        raise ValidationError(f"prosthesis URDF '{p}': the knee axis must be −z (flexion +) and the ankle axis +z "
                              f"(dorsiflexion +), docs/NOTATION.md §Conventions; got {axes}")
    frames = {f.name: f for f in model.frames}
    heel = [n for n in frames if "heel" in n.lower() and frames[n].parentJoint == 2]
    toe = [n for n in frames if "toe" in n.lower() and frames[n].parentJoint == 2]
    if not heel or not toe:
        raise ValidationError(f"prosthesis URDF '{p}': the foot needs fixed child links named '*heel*' and '*toe*' "
                              "(the sole points)")
    hp = frames[heel[0]].placement.translation
    tp = frames[toe[0]].placement.translation
    from mocap_id.model.prosthesis import _inertia  # reuse the physical-plausibility checks

    def checked(inertia, name):
        b = _planar(inertia, name)
        return _inertia({"mass": b.mass, "com": list(b.com), "izz": b.izz}, f"prosthesis URDF '{p}' link {name}")

    knee = model.jointPlacements[1].translation
    ankle = model.jointPlacements[2].translation
    sock = checked(model.inertias[0], "socket (root)")
    shank = checked(model.inertias[1], model.names[1])
    foot = checked(model.inertias[2], model.names[2])
    return prosthesis_from_mapping({
        "name": model.name or p.stem,
        "socket": {"mass": sock.mass, "com": list(sock.com), "izz": sock.izz, "knee": [knee[0], knee[1]]},
        "shank": {"mass": shank.mass, "com": list(shank.com), "izz": shank.izz, "ankle": [ankle[0], ankle[1]]},
        "foot": {"mass": foot.mass, "com": list(foot.com), "izz": foot.izz, "heel": [hp[0], hp[1]],
                 "toe": [tp[0], tp[1]]}}, source=str(p))
