"""Model variants the identities must hold for (issue 2): both sides, both shipped prostheses, a URDF
prosthesis, and virtual sockets at the hip, thigh and shank of an able-bodied leg."""

from __future__ import annotations

import tempfile
from functools import lru_cache
from pathlib import Path

from mocap_id.io.definitions import load_prosthesis, load_prosthesis_urdf
from mocap_id.model.build import SystemModels, build_models
from mocap_id.model.subject import Subject, VirtualSocket, able_bodied_subject
from mocap_id.model.urdf import prosthesis_to_urdf

VARIANTS = ("right-ampro3", "left-ampro3", "right-osl", "left-urdf", "able-hip", "able-thigh", "able-shank",
            "able-left-thigh-0.3")


@lru_cache(maxsize=None)
def models(variant: str) -> SystemModels:
    if variant == "right-ampro3":
        return build_models(Subject(), load_prosthesis("ampro3"))
    if variant == "left-ampro3":
        return build_models(Subject(side="left", sex="male", height_m=1.80, mass_kg=82.0), load_prosthesis("ampro3"))
    if variant == "right-osl":
        return build_models(Subject(residual_fraction=0.4), load_prosthesis("osl-v2"))
    if variant == "left-urdf":
        path = Path(tempfile.mkdtemp()) / "osl.urdf"
        path.write_text(prosthesis_to_urdf(load_prosthesis("osl-v2")))
        return build_models(Subject(side="left"), load_prosthesis_urdf(path))
    if variant.startswith("able"):
        parts = variant.split("-")
        side = "left" if "left" in parts else "right"
        seg = parts[-2] if parts[-1].replace(".", "").isdigit() else parts[-1]
        frac = float(parts[-1]) if parts[-1].replace(".", "").isdigit() else 0.5
        return build_models(able_bodied_subject(1.75, 72.0, sex="male", socket=VirtualSocket(side, seg, frac)))
    raise KeyError(variant)
