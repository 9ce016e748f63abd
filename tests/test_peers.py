"""Independent engines: OpenSim (Simbody) and biorbd (RBDL) on the model generated from the same ModelSpec.

Tolerance: docs/FORMATS.md §Tolerances row "independent engines" — ≤ 1e-8 N·m / N. Three different recursions
in double precision on forces up to ~1e3 N and moments ~1e2 N·m give ~1e-12 (seen); a wrong sign, frame or
ordering shows up at O(1..1e3).

Variants: the default subject (right transfemoral, AMPRO3-informed prosthesis), a left-side amputee, the
Open-Source Leg prosthesis, able-bodied subjects with virtual sockets at the right hip, right mid-thigh and
left shank (0.4), and a synthetic spec with non-zero placement angles on every joint and massive translation
links (so the SliderJoint / single-dof paths and rotated placements are exercised too; the shipped models have
neither).
"""

from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np
import pytest

from mocap_id.dynamics.checks import random_states
from mocap_id.dynamics.inverse import PlanarWrench, full_system_id, subsystem_id
from mocap_id.io import peer_models as pm
from mocap_id.io.definitions import load_models, load_prosthesis
from mocap_id.model.build import SystemModels, build, build_models
from mocap_id.model.rigid import PlanarInertia
from mocap_id.model.spec import subsystem_spec
from mocap_id.model.subject import Subject, VirtualSocket, able_bodied_subject

BOUND = 1e-8  # docs/FORMATS.md §Tolerances "independent engines"
N_STATES = 100


def _synthetic() -> SystemModels:
    """The default spec with random placement angles and offsets everywhere, mass on the translation links."""
    rng = np.random.default_rng(7)
    spec = load_models().full.spec
    joints = []
    for j in spec.joints:
        b = j.body
        if b.mass == 0.0:
            b = PlanarInertia(rng.uniform(0.5, 2.0), tuple(rng.normal(0, 0.1, 2)), rng.uniform(0.01, 0.1))
        x, y, _ = j.placement
        joints.append(replace(j, placement=(x + rng.normal(0, 0.05), y + rng.normal(0, 0.05),
                                            rng.uniform(-1.0, 1.0)), body=b))
    full = replace(spec, joints=tuple(joints), name="synthetic")
    return SystemModels(full=build(full), sub=build(subsystem_spec(full)))


VARIANTS = {
    "default-right-ampro3": lambda: load_models(),
    "left-amputee": lambda: load_models(Subject(side="left")),
    "osl-v2": lambda: load_models(prosthesis=load_prosthesis("osl-v2")),
    "able-socket-hip": lambda: build_models(
        able_bodied_subject(1.75, 70, socket=VirtualSocket("right", "hip"))),
    "able-socket-thigh": lambda: build_models(
        able_bodied_subject(1.75, 70, socket=VirtualSocket("right", "thigh", 0.5))),
    "able-socket-shank": lambda: build_models(
        able_bodied_subject(1.75, 70, socket=VirtualSocket("left", "shank", 0.4))),
    "synthetic-angles": _synthetic,
}


def _load(rng: np.random.Generator, n: int) -> PlanarWrench:
    F = np.column_stack([rng.normal(0, 150, n), rng.uniform(0, 900, n)])
    P = rng.normal(0, 0.5, (n, 2))
    P[:3] = np.nan  # no COP: the force acts at the foot joint origin (the project's rule)
    return PlanarWrench(F, P, rng.normal(0, 5, n))


@pytest.fixture(scope="module", params=list(VARIANTS))
def case(request):
    models = VARIANTS[request.param]()
    rng = np.random.default_rng(zlib.crc32(request.param.encode()))
    q, v, a = random_states(models, N_STATES, rng)
    loads = {"l": _load(rng, N_STATES), "r": _load(rng, N_STATES)}
    full = full_system_id(models.full, q, v, a, loads=loads)
    s = models.full.group("s")
    side = models.side
    sub = subsystem_id(models.sub, full.socket, q[:, s], v[:, s], a[:, s], grf=loads[side])
    Q = np.hstack([full.socket.pose, q[:, s]])
    V = np.hstack([full.socket.velocity, v[:, s]])
    A = np.hstack([full.socket.acceleration, a[:, s]])
    return dict(name=request.param, models=models, q=q, v=v, a=a, loads=loads, full=full, sub=sub,
                sub_states=(Q, V, A), sub_loads={side: loads[side]})


def _check_sub(c, tau):
    sub = c["sub"]
    err_F = np.abs(tau[:, :3] - sub.F_f_world).max()
    err_u = np.abs(tau[:, 3:] - sub.u_bar).max()
    assert err_F <= BOUND, f"{c['name']}: F_f differs by {err_F:.3e}"
    assert err_u <= BOUND, f"{c['name']}: ū differs by {err_u:.3e}"


def test_opensim_full_system(case):
    pytest.importorskip("opensim", reason="OpenSim not installed (pip install opensim)")
    om = pm.to_opensim(case["models"].full.spec)
    assert pm.opensim_coordinate_order(om) == case["models"].full.names
    tau = pm.opensim_inverse_dynamics(om, case["q"], case["v"], case["a"], case["loads"])
    err = np.abs(tau - case["full"].tau).max()
    assert err <= BOUND, f"{case['name']}: OpenSim vs full_system_id differ by {err:.3e}"


def test_opensim_subsystem(case):
    pytest.importorskip("opensim", reason="OpenSim not installed (pip install opensim)")
    om = pm.to_opensim(case["models"].sub.spec)
    assert pm.opensim_coordinate_order(om) == case["models"].sub.names
    _check_sub(case, pm.opensim_inverse_dynamics(om, *case["sub_states"], case["sub_loads"]))


def test_biorbd_full_system(case):
    pytest.importorskip("biorbd", reason="biorbd not installed (pip install biorbd)")
    text = pm.to_biomod_text(case["models"].full.spec)
    tau = pm.biorbd_inverse_dynamics(text, case["q"], case["v"], case["a"], case["loads"])
    err = np.abs(tau - case["full"].tau).max()
    assert err <= BOUND, f"{case['name']}: biorbd vs full_system_id differ by {err:.3e}"


def test_biorbd_subsystem(case):
    pytest.importorskip("biorbd", reason="biorbd not installed (pip install biorbd)")
    text = pm.to_biomod_text(case["models"].sub.spec)
    _check_sub(case, pm.biorbd_inverse_dynamics(text, *case["sub_states"], case["sub_loads"]))


def test_biorbd_one_segment_per_joint():
    """Every spec joint as its own biorbd segment (massless translation links) gives the same forces."""
    pytest.importorskip("biorbd", reason="biorbd not installed (pip install biorbd)")
    models = load_models()
    rng = np.random.default_rng(3)
    q, v, a = random_states(models, 30, rng)
    loads = {"l": _load(rng, 30), "r": _load(rng, 30)}
    ref = full_system_id(models.full, q, v, a, loads=loads).tau
    text = pm.to_biomod_text(models.full.spec, combine_planar=False)
    assert "translations xy" not in text
    err = np.abs(pm.biorbd_inverse_dynamics(text, q, v, a, loads) - ref).max()
    assert err <= BOUND


def test_written_files_round_trip(tmp_path):
    """write_osim / write_biomod files load in the engines and give the same unloaded inverse dynamics."""
    osim = pytest.importorskip("opensim", reason="OpenSim not installed (pip install opensim)")
    pytest.importorskip("biorbd", reason="biorbd not installed (pip install biorbd)")
    models = load_models()
    rng = np.random.default_rng(5)
    q, v, a = random_states(models, 20, rng)
    ref = full_system_id(models.full, q, v, a).tau
    p_osim = pm.write_osim(models.full.spec, tmp_path / "model.osim")
    p_bio = pm.write_biomod(models.full.spec, tmp_path / "model.bioMod")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["model.bioMod", "model.osim"]  # no temp files left
    tau_o = pm.opensim_inverse_dynamics(osim.Model(str(p_osim)), q, v, a)
    tau_b = pm.biorbd_inverse_dynamics(p_bio, q, v, a)
    assert np.abs(tau_o - ref).max() <= BOUND
    assert np.abs(tau_b - ref).max() <= BOUND


def test_bad_inputs(monkeypatch):
    models = load_models()
    with pytest.raises(pm.ValidationError, match="no joint ankle_l"):
        pm.biorbd_inverse_dynamics(pm.to_biomod_text(models.sub.spec), np.zeros((1, 5)), np.zeros((1, 5)),
                                   np.zeros((1, 5)), {"l": PlanarWrench.zeros(1)})
    with pytest.raises(pm.InputFileError, match="header lines"):
        pm.biorbd_inverse_dynamics("version 4\nsegment a\n    rotations z\nendsegment\n", np.zeros((1, 1)),
                                   np.zeros((1, 1)), np.zeros((1, 1)))
    with pytest.raises(pm.MissingFileError):
        pm.biorbd_inverse_dynamics("/nonexistent/model.bioMod", np.zeros((1, 5)), np.zeros((1, 5)),
                                   np.zeros((1, 5)))
    monkeypatch.setitem(__import__("sys").modules, "opensim", None)
    with pytest.raises(ImportError, match="pip install opensim"):
        pm.to_opensim(models.full.spec)
    with pytest.raises(pm.MocapIdError):
        pm.to_opensim(models.full.spec)
