"""OpenSim ExternalLoads files (``*.xml``): which ground-reaction columns act on which body.

An ExternalLoads file lists ``ExternalForce`` objects, each with the body it is ``applied_to_body`` (``calcn_r``,
``calcn_l``…), the frames its force and point are expressed in (``force_expressed_in_body``,
``point_expressed_in_body``) and the column prefixes that locate it in the data file (``force_identifier``
``ground_force_r_v`` → columns ``ground_force_r_vx|vy|vz``; ``point_identifier``; ``torque_identifier``). This
tool applies ground reactions to the feet only, so a body must be a foot body of the right or left leg
(``calcn``, ``talus``, ``toes``, ``foot`` with an ``_r``/``_l`` suffix), and forces and points must be
expressed in ``ground`` (the lab frame): a point in a moving body needs the model's kinematics, which a planar
analysis of markers does not have.

The XML is parsed with :mod:`defusedxml`, which refuses entity declarations (so an "billion laughs" file fails at
once, before any expansion) and external entities or DTDs (so no other file or address is ever read).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mocap_id.errors import InputFileError, MissingFieldError, MissingFileError, ValidationError
from mocap_id.io.trial import Trial

# foot bodies of OpenSim's gait models (gait2392, Rajagopal 2016, Hamner, gait10dof18musc): body_r / body_l
_FOOT_BODY_RE = re.compile(r"^(?:calcn|talus|toes|foot|heel)_?(?P<side>[rl])$", re.IGNORECASE)
_FEET = {"r": "right", "l": "left"}
_MAX_BYTES = 5_000_000  # an ExternalLoads file is a few kB; a larger one is not one


@dataclass(frozen=True)
class ExternalForce:
    """One ``ExternalForce`` of an ExternalLoads file.

    Attributes
    ----------
    name : str
        The object's ``name`` attribute.
    body : str
        ``applied_to_body`` as written.
    foot : str
        ``"right"`` or ``"left"``: the foot that ``body`` belongs to.
    force_identifier, point_identifier, torque_identifier : str
        Column prefixes in the data file (``torque_identifier`` may be empty: no free moment).
    force_expressed_in, point_expressed_in : str
        Frames, as written (always ``ground`` once read).
    """

    name: str
    body: str
    foot: str
    force_identifier: str
    point_identifier: str
    torque_identifier: str
    force_expressed_in: str
    point_expressed_in: str

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for a result's metadata)."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class ExternalLoads:
    """An ExternalLoads file: its forces and the data file it names.

    Attributes
    ----------
    source : str
        The XML file.
    name : str
        The ``ExternalLoads`` element's ``name``.
    forces : tuple of ExternalForce
        The enabled forces, in file order.
    datafile : str
        ``datafile`` as written (relative to the XML's folder in OpenSim), ``""`` when absent.
    disabled : tuple of str
        Names of forces with ``isDisabled`` true (skipped, as OpenSim skips them).
    """

    source: str
    name: str
    forces: tuple[ExternalForce, ...]
    datafile: str = ""
    disabled: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for a result's metadata)."""
        return {"source": self.source, "name": self.name, "datafile": self.datafile,
                "forces": [f.to_dict() for f in self.forces], "disabled": list(self.disabled)}


def _text(elem: Any, tag: str) -> str | None:
    child = elem.find(tag)
    if child is None:
        return None
    return (child.text or "").strip()


def read_external_loads(path: str | os.PathLike) -> ExternalLoads:
    """Read an OpenSim ExternalLoads XML file (safely: no entities, no DTD, no external references).

    Parameters
    ----------
    path : str or path-like
        The ``.xml`` file (OpenSim 3 or 4 layout: ``OpenSimDocument/ExternalLoads/objects/ExternalForce``).

    Returns
    -------
    ExternalLoads
        The enabled forces with the foot each is applied to.

    Raises
    ------
    MissingFileError
        The file does not exist.
    InputFileError
        Not well-formed XML; an entity declaration, DTD or external reference (refused, never expanded or
        fetched); no ``ExternalLoads`` element or no enabled ``ExternalForce``.
    MissingFieldError
        A force without ``applied_to_body`` or ``force_identifier`` / ``point_identifier``.
    ValidationError
        A body that is not a foot of the right or left leg; a force or point expressed in a body other than
        ``ground``; two forces on one foot or using the same columns.
    """
    import defusedxml
    import defusedxml.ElementTree as DET

    p = Path(path)
    if not p.exists():
        raise MissingFileError(f"ExternalLoads file '{p}' does not exist")
    if not p.is_file():
        raise InputFileError(f"ExternalLoads path '{p}' is not a file")
    size = p.stat().st_size
    if size > _MAX_BYTES:
        raise InputFileError(f"ExternalLoads file '{p}' is {size} bytes; an ExternalLoads file is a few kB "
                             f"(limit {_MAX_BYTES} bytes)")
    try:
        root = DET.fromstring(p.read_bytes(), forbid_dtd=True)
    except (defusedxml.DTDForbidden, defusedxml.EntitiesForbidden, defusedxml.ExternalReferenceForbidden) as exc:
        raise InputFileError(f"ExternalLoads file '{p}' declares a DTD or entities ({type(exc).__name__}); they are "
                             "refused (never expanded or fetched): an OpenSim ExternalLoads file has none") from None
    except DET.ParseError as exc:
        raise InputFileError(f"ExternalLoads file '{p}' is not well-formed XML: {exc}") from None
    el = root if root.tag == "ExternalLoads" else root.find("ExternalLoads")
    if el is None:
        raise InputFileError(f"ExternalLoads file '{p}': no <ExternalLoads> element (root is <{root.tag}>); is it "
                             "an OpenSim ExternalLoads file (ID/grf_*.xml)?")
    forces: list[ExternalForce] = []
    disabled: list[str] = []
    elems = el.findall("./objects/ExternalForce") or el.findall(".//ExternalForce")
    for k, f in enumerate(elems):
        name = f.get("name") or f"ExternalForce #{k + 1}"
        if (_text(f, "isDisabled") or "false").lower() in ("true", "1"):
            disabled.append(name)
            continue
        body = _text(f, "applied_to_body")
        fid = _text(f, "force_identifier")
        pid = _text(f, "point_identifier")
        missing = [t for t, v in (("applied_to_body", body), ("force_identifier", fid), ("point_identifier", pid))
                   if not v]
        if missing:
            raise MissingFieldError(f"ExternalLoads file '{p}': ExternalForce {name!r} has no {', '.join(missing)}")
        m = _FOOT_BODY_RE.match(body)
        if not m:
            raise ValidationError(f"ExternalLoads file '{p}': ExternalForce {name!r} is applied to body {body!r}; "
                                  "this tool applies ground reactions to the feet only (calcn_r/l, talus_r/l, "
                                  "toes_r/l, foot_r/l)")
        expressed = {}
        for tag in ("force_expressed_in_body", "point_expressed_in_body"):
            frame = _text(f, tag) or "ground"
            if frame.lower() != "ground":
                raise ValidationError(f"ExternalLoads file '{p}': ExternalForce {name!r} has {tag} = {frame!r}; "
                                      "only 'ground' (the lab frame) is supported: a point or force in a moving "
                                      "body needs the 3D model's kinematics")
            expressed[tag] = frame
        forces.append(ExternalForce(name=name, body=body, foot=_FEET[m["side"].lower()], force_identifier=fid,
                                    point_identifier=pid, torque_identifier=_text(f, "torque_identifier") or "",
                                    force_expressed_in=expressed["force_expressed_in_body"],
                                    point_expressed_in=expressed["point_expressed_in_body"]))
    if not forces:
        raise InputFileError(f"ExternalLoads file '{p}' has no enabled ExternalForce"
                             + (f" (disabled: {', '.join(disabled)})" if disabled else ""))
    for attr in ("foot", "force_identifier"):
        seen: dict[str, str] = {}
        for f in forces:
            v = getattr(f, attr)
            if v in seen:
                raise ValidationError(f"ExternalLoads file '{p}': ExternalForces {seen[v]!r} and {f.name!r} have the "
                                      f"same {'foot' if attr == 'foot' else attr} {v!r}")
            seen[v] = f.name
    return ExternalLoads(source=str(p), name=el.get("name") or "", forces=tuple(forces),
                         datafile=_text(el, "datafile") or "", disabled=tuple(disabled))


def apply_external_loads(grf: Trial, loads: ExternalLoads) -> Trial:
    """Keep the force sets of a GRF trial that an ExternalLoads file names, each assigned to its foot.

    Parameters
    ----------
    grf : Trial
        From :func:`~mocap_id.io.opensim.read_grf_mot` (its ``metadata["plate_columns"]`` say which columns
        make each set).
    loads : ExternalLoads
        From :func:`read_external_loads`.

    Returns
    -------
    Trial
        ``force_plates`` reduced to the sets the file names, in its order; ``metadata["plate_feet"]`` set name
        -> foot from the file (not guessed), ``metadata["plate_feet_source"]`` the XML, and
        ``metadata["external_loads"]`` what it said.

    Raises
    ------
    MissingFieldError
        A force whose ``force_identifier`` / ``point_identifier`` / ``torque_identifier`` matches no column
        set of the GRF file.
    """
    from dataclasses import replace

    cols = grf.metadata.get("plate_columns", {})
    by_prefix: dict[tuple[str, str], str] = {}
    for name, c in cols.items():
        for slot in ("v", "p", "t"):
            if slot in c:
                by_prefix[(slot, c[slot][0][:-1])] = name
    plates = {pl.name: pl for pl in grf.force_plates}
    chosen, feet = [], {}
    for f in loads.forces:
        set_v = by_prefix.get(("v", f.force_identifier))
        set_p = by_prefix.get(("p", f.point_identifier))
        if set_v is None or set_p is None or set_v != set_p:
            wanted = f"{f.force_identifier}x/y/z" if set_v is None else f"{f.point_identifier}x/y/z"
            raise MissingFieldError(
                f"ExternalLoads file '{loads.source}': ExternalForce {f.name!r} names columns {wanted} that are not "
                f"one force set of '{grf.source}' (its sets: "
                + ", ".join(f"{n}: {c['v'][0][:-1]}*, {c['p'][0][:-1]}*" for n, c in cols.items()) + ")")
        if f.torque_identifier:
            set_t = by_prefix.get(("t", f.torque_identifier))
            if set_t != set_v:
                raise MissingFieldError(
                    f"ExternalLoads file '{loads.source}': ExternalForce {f.name!r} names torque columns "
                    f"{f.torque_identifier}x/y/z, which '{grf.source}' does not have with {f.force_identifier}*")
        chosen.append(plates[set_v])
        feet[set_v] = f.foot
    dropped = [n for n in plates if n not in feet]
    md = {**dict(grf.metadata), "plate_feet": feet, "plate_feet_source": loads.source,
          "external_loads": {**loads.to_dict(), "sets": {n: feet[n] for n in feet}, "sets_not_used": dropped}}
    return replace(grf, force_plates=tuple(chosen), metadata=md)


def read_ground_reactions(grf_path: str | os.PathLike, loads_path: str | os.PathLike | None = None) -> Trial:
    """Read an OpenSim ground-reaction file (``.mot``/``.sto``), with the ExternalLoads file that applies it.

    Parameters
    ----------
    grf_path : str or path-like
        The GRF Storage file (either header style).
    loads_path : str or path-like, optional
        The ExternalLoads XML. Without it every force set is kept and assigned to a foot by its COP in the
        analysis.

    Returns
    -------
    Trial
        Force plates only (:func:`~mocap_id.io.opensim.read_grf_mot`), reduced and assigned by
        :func:`apply_external_loads` when ``loads_path`` is given.
    """
    from mocap_id.io.opensim import read_grf_mot

    grf = read_grf_mot(grf_path)
    if loads_path is None:
        return grf
    return apply_external_loads(grf, read_external_loads(loads_path))


def with_ground_reactions(trial: Trial, grf: Trial) -> Trial:
    """A marker trial with the force plates of a separate ground-reaction file (same clock, as OpenSim assumes).

    Parameters
    ----------
    trial : Trial
        Markers (e.g. from a TRC), without force plates of its own.
    grf : Trial
        From :func:`read_ground_reactions`.

    Returns
    -------
    Trial
        ``trial`` with ``grf``'s plates; ``metadata["grf_file"]`` says what was read, and ``plate_feet`` /
        ``plate_feet_source`` carry the ExternalLoads assignment (if any).

    Raises
    ------
    ValidationError
        The trial has force plates of its own, or the two time ranges do not overlap.
    """
    from dataclasses import replace

    if trial.force_plates:
        raise ValidationError(f"trial '{trial.source}' has {len(trial.force_plates)} force plate(s) of its own; "
                              f"a ground-reaction file ('{grf.source}') would replace them: give one or the other")
    t, tg = trial.time, grf.time
    if t.size and tg.size and (tg[-1] < t[0] or tg[0] > t[-1]):
        raise ValidationError(f"ground reactions '{grf.source}' ({tg[0]:.3f}-{tg[-1]:.3f} s) and trial "
                              f"'{trial.source}' ({t[0]:.3f}-{t[-1]:.3f} s) do not overlap in time; both files "
                              "must share one clock (OpenSim's convention)")
    md = {**dict(trial.metadata), "grf_file": grf_summary(grf)}
    for k in ("plate_feet", "plate_feet_source"):
        if k in grf.metadata:
            md[k] = grf.metadata[k]
    return replace(trial, force_plates=grf.force_plates, metadata=md)


def grf_summary(grf: Trial) -> dict[str, Any]:
    """What a ground-reaction file held, for a result's metadata and ``-v``: file, rate, units, sets and feet.

    Parameters
    ----------
    grf : Trial
        From :func:`read_ground_reactions`.

    Returns
    -------
    dict
        ``source``, ``rows``, ``rate_hz``, ``units`` (OpenSim's: N, m, N·m), ``header`` (as written),
        ``sets`` (set name -> its force/point/torque columns), ``plate_feet`` (set -> foot),
        ``feet_from`` (the ExternalLoads file or ``"COP"``) and ``external_loads``.
    """
    import numpy as np

    md = grf.metadata
    t = grf.time
    rate = float(1.0 / np.median(np.diff(t))) if t.size > 1 else None
    header = {k: v for k, v in dict(md.get("header", {})).items() if k not in ("text",)}
    return {"source": grf.source, "rows": int(t.size), "rate_hz": rate,
            "t0_s": float(t[0]) if t.size else None, "t1_s": float(t[-1]) if t.size else None,
            "units": dict(md.get("units", {})), "header": header,
            "sets": {n: {k: list(v) for k, v in c.items()} for n, c in dict(md.get("plate_columns", {})).items()
                     if n in {p.name for p in grf.force_plates}},
            "plate_feet": dict(md.get("plate_feet", {})) if md.get("plate_feet_source") else {},
            "feet_from": md.get("plate_feet_source") or "COP (no ExternalLoads file)",
            "external_loads": md.get("external_loads")}
