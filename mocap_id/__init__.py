"""mocap_id: joint torques from human-prosthesis motion capture, full system and equivalent subsystem.

Implements Gehlhar, Reher & Ames, "Control of Separable Subsystems with Application to Prostheses"
(arXiv:1909.03102): the prosthesis torques computed from the whole human+prosthesis model equal those computed
from the prosthesis alone, given the socket's pose, velocity, acceleration and interaction wrench.
Sagittal plane only. SI units everywhere (m, kg, s, rad, N, N·m). Conventions: docs/NOTATION.md.

Quick use::

    import mocap_id as mi
    models = mi.load_models()                      # the paper's subject, AMPRO3-informed prosthesis
    full, sub = mi.equivalence(models, q, v, a, loads={"l": grf_l, "r": grf_r})
    full.F_f_world, sub.u_bar                      # socket wrench, prosthesis torques from the subsystem

The heavy names (Pinocchio models, dynamics) are imported on first use so that ``import mocap_id`` and the CLI
start fast.
"""

from __future__ import annotations

import importlib
from typing import Any

from mocap_id._version import __version__
from mocap_id.errors import (
    DataQualityError,
    InputFileError,
    MissingFieldError,
    MissingFileError,
    MocapIdError,
    ValidationError,
)

_LAZY = {
    # definitions
    "Subject": "mocap_id.model.subject", "VirtualSocket": "mocap_id.model.subject",
    "load_subject": "mocap_id.io.definitions", "default_subject": "mocap_id.model.subject",
    "able_bodied_subject": "mocap_id.model.subject",
    "Prosthesis": "mocap_id.model.prosthesis", "load_prosthesis": "mocap_id.io.definitions",
    "load_prosthesis_urdf": "mocap_id.io.definitions",
    "sagittal_segment_set": "mocap_id.anthropometry", "load_table": "mocap_id.anthropometry",
    # models
    "ModelSpec": "mocap_id.model.spec", "full_system_spec": "mocap_id.model.spec",
    "subsystem_spec": "mocap_id.model.spec",
    "RigidModel": "mocap_id.model.build", "SystemModels": "mocap_id.model.build",
    "build_models": "mocap_id.model.build", "load_models": "mocap_id.io.definitions",
    # inverse dynamics
    "PlanarWrench": "mocap_id.dynamics.inverse", "SocketKinematics": "mocap_id.dynamics.inverse",
    "FullSystemID": "mocap_id.dynamics.inverse", "SubsystemID": "mocap_id.dynamics.inverse",
    "full_system_id": "mocap_id.dynamics.inverse", "subsystem_id": "mocap_id.dynamics.inverse",
    "equivalence": "mocap_id.dynamics.inverse", "socket_kinematics": "mocap_id.dynamics.inverse",
    "id_tables": "mocap_id.dynamics.tables",
    # checks
    "check_model": "mocap_id.app.models", "describe_model": "mocap_id.app.models",
    "export_urdf": "mocap_id.app.models",
    "human_parameter_sensitivity": "mocap_id.dynamics.sensitivity",
    # analysis, simulation and gait design as the CLI runs them
    "analyze": "mocap_id.app.analyze", "analyze_file": "mocap_id.app.pipeline",
    "simulate_study": "mocap_id.app.walking", "optimize_gait_file": "mocap_id.app.walking",
    "load_gait": "mocap_id.app.walking",
    "optimize_gait": "mocap_id.gaitopt", "run_study": "mocap_id.simulate.study",
}

__all__ = ["__version__", "MocapIdError", "InputFileError", "MissingFileError", "ValidationError",
           "MissingFieldError", "DataQualityError", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'mocap_id' has no attribute {name!r}")
    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
