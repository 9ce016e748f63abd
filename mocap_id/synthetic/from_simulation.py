"""A synthetic human–prosthesis C3D trial made from a *simulated* closed-loop walking run (issue 4 item 6):
simulate → write C3D → analyze → compare (docs/ARCHITECTURE.md §Habits).

:mod:`mocap_id.synthetic.trials` prescribes the motion kinematically and solves the loads from it; here the motion is
what the hybrid simulation (:func:`mocap_id.simulate.runs.run`) integrated under its controller, and every
measurement is read off the run's dense output on one clock:

1. **Clock.** Frame ``k`` is at run time ``t_offset + k / rate_hz`` and analog sample ``j`` at
   ``t_offset + j / analog_rate_hz`` (trial time = run time − ``t_offset``), ``t_offset`` in ``[0, 1 / rate)``
   chosen so that every impact lies at least a tenth of a frame from every frame (no storage rounding moves a
   frame across an event). The trial ends before the run's last impact. At each sample the active step's dense
   state ``x(t)`` (:meth:`~mocap_id.simulate.hybrid.StepRecord.state`) gives q, v; the step's flow
   (:class:`~mocap_id.simulate.domains.DomainFlow`) and the run's controller (a pure function of the state)
   give u, the constraint wrench F = λ_f + λ_g u and θ̈ — exactly what the integrator used.
2. **Markers** (lab frame, m): as :func:`mocap_id.synthetic.trials.synthetic_trial` places them — the model's landmarks
   (:func:`~mocap_id.kinematics.coordinates.landmarks_from_coordinates`) with the shipped map
   ``plugin_gait_prosthesis`` (socket RSKT/RSKD, prosthesis RPKN RPAN RPHE RPTO), the hip centres from a rigid
   pelvis cluster; optional Gaussian noise (``marker_noise_m``, seeded).
3. **Force plates** (type 2 when written) under chosen complete footfalls (one step each: ``plate_steps``), at the
   analog rate: the stance-foot constraint wrench F[:, :3] (Fx, Fy, Mz at the sole point, world axes, on the
   foot) as a force on the plate surface (the floor, y = ground height = 0) at its COP with zero free moment.
   Stance feet without a plate are "off-plate" (the pipeline then uses contact constraints).
4. **Load cell** (docs/FORMATS.md §Sensor channels): ``SOCKET_FX``, ``SOCKET_FY``, ``SOCKET_MZ`` = the socket
   rows F[:, 3:6] of the same solve. These are the generalized forces of socket_x, socket_y, socket_rz: with
   no input on the socket rows and the foot wrench applied explicitly,
   ``(Dθ̈ + H − J_cᵀ λ_c)_socket = λ_socket``, which is what :func:`~mocap_id.dynamics.inverse.full_system_id`
   returns as ``F_f_socket`` (the wrench by the residual limb on the prosthesis in socket axes: x anterior, y
   along the pylon; N, N·m) and what :mod:`mocap_id.synthetic.trials` writes. The round-trip test checks the
   identity numerically.
5. **Thigh IMU** (docs/FORMATS.md §Sensor channels) at the socket frame origin: ``THIGH_ANGLE_Z`` (socket
   frame angle, world, rad), ``THIGH_GYRO_Z`` (its angular velocity, rad/s), ``THIGH_ACC_X`` / ``THIGH_ACC_Y``
   (specific force a − g of the origin in socket axes, gravity included: standing still it reads +9.81 m/s²
   along the pylon).
6. **Events**: at each impact inside the trial, "Foot Strike" of the landing foot and "Foot Off" of the old
   stance foot at the same instant. The simulation's domains are single support with an instantaneous plastic
   impact, so the trial has **0 % double support** (docs/THEORY.md §Pipeline): a real walker's double support
   (~10 % of the stride twice) is replaced by the impact.

Everything is computed in numpy with the project's models; this module writes no file (callers use
:func:`mocap_id.io.c3d.write_c3d`; :func:`write_sample` writes the embedded sample ``amputee_sim.c3d``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mocap_id.dynamics.inverse import PlanarWrench
from mocap_id.dynamics.planar import forward_kinematics
from mocap_id.errors import ValidationError
from mocap_id.io.trial import Event, Trial
from mocap_id.model.build import SystemModels
from mocap_id.synthetic.trials import (
    _PELVIS_TILT_RAD,
    _SIDE_WORD,
    Footfall,
    _check_plates,
    _markers,
    _plate,
    lab_rotation,
)

__all__ = [
    "SAMPLE_STEPS",
    "SAMPLE_SUBJECT",
    "SAMPLE_TRIAL",
    "SimulatedTrialTruth",
    "trial_from_simulation",
    "write_sample",
]

#: The embedded simulated sample (``mocap-id sample --regenerate``): file names and the number of steps.
SAMPLE_TRIAL = "amputee_sim.c3d"
SAMPLE_SUBJECT = "amputee_sim_subject.toml"
SAMPLE_STEPS = 4

LOAD_CELL = ("SOCKET_FX", "SOCKET_FY", "SOCKET_MZ")
IMU = ("THIGH_ANGLE_Z", "THIGH_GYRO_Z", "THIGH_ACC_X", "THIGH_ACC_Y")
_UNITS = {"SOCKET_FX": "N", "SOCKET_FY": "N", "SOCKET_MZ": "N.m", "THIGH_ANGLE_Z": "rad",
          "THIGH_GYRO_Z": "rad/s", "THIGH_ACC_X": "m/s^2", "THIGH_ACC_Y": "m/s^2"}


@dataclass(frozen=True)
class SimulatedTrialTruth:
    """What the simulation did, on the trial's clocks (SI units, docs/NOTATION.md names and signs; trial
    time).

    Attributes
    ----------
    time, analog_time : ndarray, shape (n,), (m,)
        Frame and analog sample times, s (trial time = run time − ``t_offset_s``).
    t_offset_s : float
        Run time of frame 0, s.
    names : tuple of str
        Full-system coordinate names.
    q, v, a : ndarray, shape (n, 12)
        The run's states and θ̈ at the frames (world axes of the run: floor at y = ``ground_y``).
    actuated : tuple of str
    u, analog_u : ndarray, shape (n, 6), (m, 6)
        The controller's joint torques, N·m (columns ``actuated``).
    prosthesis_joints : tuple of str
        The subsystem joints (``knee_r``, ``ankle_r`` for the default subject).
    F_f_socket, analog_F_f_socket : ndarray, shape (n, 3), (m, 3)
        Socket wrench by the residual limb on the prosthesis, socket axes (the load cell's true signal), N, N·m.
    F_f_world : ndarray, shape (n, 3)
        The same in world axes.
    analog_contact : ndarray, shape (m, 3)
        Stance-foot constraint wrench (Fx, Fy in N, Mz in N·m at the sole point, world axes, on the foot).
    stance_side, analog_stance_side : ndarray of str, shape (n,), (m,)
        Which foot is in stance ("l" / "r").
    domain : ndarray of str, shape (n,)
        "pt" (prosthesis stance) or "pw" (prosthesis swing) per frame.
    impacts_s : tuple of float
        Impact times inside the trial, s.
    footfalls : tuple of Footfall
        One per simulated step (complete when both its impacts lie inside the trial), with its plate if any.
    plate_steps : tuple of int
        Step indices of the run that stand on a plate.
    lab_rotation : ndarray, shape (3, 3)
        Lab = ``lab_rotation @ world``.
    ground_y : float
        Floor height of the run, m.
    marker_map : str
    controller : str
        "full" (run 1) or "theorem" (run 2).
    """

    time: np.ndarray
    analog_time: np.ndarray
    t_offset_s: float
    names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    actuated: tuple[str, ...]
    u: np.ndarray
    analog_u: np.ndarray
    prosthesis_joints: tuple[str, ...]
    F_f_socket: np.ndarray
    F_f_world: np.ndarray
    analog_F_f_socket: np.ndarray
    analog_contact: np.ndarray
    stance_side: np.ndarray
    analog_stance_side: np.ndarray
    domain: np.ndarray
    impacts_s: tuple[float, ...]
    footfalls: tuple[Footfall, ...]
    plate_steps: tuple[int, ...]
    lab_rotation: np.ndarray
    ground_y: float
    marker_map: str
    controller: str

    def torque(self, name: str) -> np.ndarray:
        """The simulated torque of an actuated joint at the frames, (n,), N·m."""
        return self.u[:, self.actuated.index(name)]


def _offset(impacts: Sequence[float], rate: float) -> float:
    """Run time of frame 0 in [0, 1/rate): every impact at least a tenth of a frame from every frame (the
    best of 40 candidates)."""
    best, best_d = 0.0, -1.0
    for k in range(40):
        t0 = k / (40.0 * rate)
        d = min((abs((te - t0) * rate - round((te - t0) * rate)) for te in impacts), default=0.5)
        if d > best_d + 1e-12:
            best, best_d = t0, d
        if d >= 0.45:
            break
    return best


def _controller(models: SystemModels, gait: Any, label: str):
    from mocap_id.simulate.runs import FullSystemController, TheoremModeController

    if label == "full":
        return FullSystemController(models, gait)
    if label == "theorem":
        return TheoremModeController(models, gait)
    raise ValidationError(f"trial_from_simulation: controller must be 'full' or 'theorem', got {label!r}")


def _sample_run(models: SystemModels, sim: Any, ctrl: Any, t_run: np.ndarray) -> dict[str, np.ndarray]:
    """q, v, θ̈, u, F (stance foot 3 then socket 3; zero foot rows in flight) and the step index at run times
    ``t_run`` (sorted, inside the run)."""
    from mocap_id.simulate.domains import DomainFlow

    n = models.full.nv
    steps = sim.steps
    ends = np.array([s.t_end for s in steps])
    idx = np.searchsorted(ends, t_run, side="right")  # the step with t_start <= t < t_end
    if idx.max(initial=0) >= len(steps):
        raise ValidationError("trial_from_simulation: a sample lies after the run's end")  # a bug
    m = t_run.size
    q, v, a = np.zeros((m, n)), np.zeros((m, n)), np.zeros((m, n))
    u = np.zeros((m, models.full.B.shape[1]))
    F = np.zeros((m, 6))
    for k, s in enumerate(steps):
        sel = np.flatnonzero(idx == k)
        if sel.size == 0:
            continue
        flow = DomainFlow(models, s.domain, s.anchor, baumgarte=sim.settings.baumgarte, t_start=s.t_start)
        for j in sel:
            x = s.state(float(t_run[j]))
            ctx = flow.context(float(t_run[j]), x[:n], x[n:])
            # no flow context: the controller computes its own dynamics (a pure function of the state)
            uj = np.asarray(ctrl(float(t_run[j]), ctx.q, ctx.v, s.domain, context=None), float)
            Fj = ctx.F(uj)
            q[j], v[j], a[j], u[j] = x[:n], x[n:], ctx.qdd(uj), uj
            F[j, 6 - Fj.size:] = Fj  # flight: socket rows only
    return {"q": q, "v": v, "a": a, "u": u, "F": F, "step": idx}


def trial_from_simulation(models: SystemModels, sim: Any, *, gait: Any, controller: str | None = None,
                          rate_hz: float = 100.0, analog_rate_hz: float = 1000.0, marker_noise_m: float = 0.0,
                          seed: int = 0, plate_steps: Sequence[int] | None = None, lab_forward: str = "+x",
                          lab_vertical: str = "+z", marker_map: str = "plugin_gait_prosthesis",
                          source: str | None = None) -> tuple[Trial, SimulatedTrialTruth]:
    """A C3D-ready trial from a closed-loop walking run and the run's truth on the trial's clocks (module
    docstring).

    Parameters
    ----------
    models : SystemModels
        The models the run was simulated with (a human–prosthesis model).
    sim : RunResult or SimulationResult
        The run (:func:`mocap_id.simulate.runs.run`); a ``RunResult`` also says which controller it used.
    gait : Gait
        The run's gait: the controller is re-evaluated at the samples (a pure function of the state).
    controller : {"full", "theorem"}, optional
        Default: ``sim.label`` for a RunResult, else "full".
    rate_hz, analog_rate_hz : float
        Marker and analog rates, Hz; the analog rate a whole multiple of the marker rate.
    marker_noise_m : float
        Standard deviation of independent Gaussian noise added to every marker coordinate, m (0: none).
    seed : int
        Seed of the marker noise.
    plate_steps : sequence of int, optional
        Run steps whose stance foot stands on a plate (each must lie wholly inside the trial). Default: the
        complete prosthesis-stance step nearest the middle of the trial and the complete intact-stance step
        before it (or after it): one plate per foot.
    lab_forward, lab_vertical : str
        Lab axes of the walking direction and of up (default: Z-up lab, walking along +X).
    marker_map : str
        Shipped marker map to place markers for (pass the same as ``AnalysisSettings(marker_map=...)``).
    source : str, optional
        The trial's ``source`` text.

    Returns
    -------
    trial : Trial
    truth : SimulatedTrialTruth

    Raises
    ------
    ValidationError
        Bad rates, a run too short for a complete footfall, plate steps that are not complete or overlap.
    """
    from mocap_id.io.maps import load_marker_map
    from mocap_id.kinematics.coordinates import landmarks_from_coordinates

    run_sim = getattr(sim, "sim", sim)
    label = controller or getattr(sim, "label", "full")
    if not isinstance(models, SystemModels) or "prosthesis" not in models.full.spec.metadata:
        raise ValidationError("trial_from_simulation: models must be human-prosthesis SystemModels")
    for name, val in (("rate_hz", rate_hz), ("analog_rate_hz", analog_rate_hz)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ValidationError(f"trial_from_simulation: {name} must be a positive number, got {val!r}")
    if not (isinstance(marker_noise_m, (int, float)) and marker_noise_m >= 0):
        raise ValidationError(f"trial_from_simulation: marker_noise_m must be >= 0, got {marker_noise_m!r}")
    k_an = round(analog_rate_hz / rate_hz)
    if k_an < 1 or abs(k_an * rate_hz - analog_rate_hz) > 1e-9 * analog_rate_hz:
        raise ValidationError(f"trial_from_simulation: analog_rate_hz {analog_rate_hz:g} must be a whole multiple "
                              f"of rate_hz {rate_hz:g}")
    steps = [s for s in run_sim.steps if s.t.size > 1]
    if len(steps) < 3:
        raise ValidationError(f"trial_from_simulation: the run has {len(steps)} step(s); at least 3 are needed "
                              "for a complete footfall inside the trial")
    full = models.full
    ctrl = _controller(models, gait, label)

    # clock: impacts away from frames; the trial ends before the run's last state (no flow beyond it)
    impacts_run = [s.t_end for s in steps[:-1]]
    t_offset = _offset(impacts_run, rate_hz)
    t_last = steps[-1].t_end
    n = math.floor((t_last - t_offset) * rate_hz - (k_an - 1) / k_an - 1e-9) + 1
    time = np.arange(n) / rate_hz
    analog_time = np.arange(n * k_an) / analog_rate_hz
    S = _sample_run(models, run_sim, ctrl, analog_time + t_offset)
    fr = slice(0, n * k_an, k_an)
    q, v, a, u = S["q"][fr], S["v"][fr], S["a"][fr], S["u"][fr]
    stance_an = np.array([run_sim.steps[i].domain.stance_side for i in S["step"]])
    dom = np.array([run_sim.steps[i].domain.name for i in S["step"][fr]])

    # markers
    R = lab_rotation(lab_forward, lab_vertical)
    mmap = load_marker_map(marker_map)
    L = landmarks_from_coordinates(full, q, legs=("l", "r"))
    needed = ["shoulder", "hip_l", "hip_r"] + [k for k in L if k not in ("shoulder", "hip_l", "hip_r")]
    world = _markers(mmap, L, q[:, full.names.index("base_rz")] - _PELVIS_TILT_RAD, needed)
    rng = np.random.default_rng(seed)
    markers = {}
    for lab, x in world.items():
        if marker_noise_m > 0:
            x = x + rng.normal(0.0, float(marker_noise_m), x.shape)
        markers[lab] = x @ R.T

    # footfalls (one per step) and plates
    ground_y = float(run_sim.ground_y)
    if abs(ground_y) > 1e-9:  # the plates' surface is the world floor y = 0 (synthetic._plate)
        raise ValidationError(f"trial_from_simulation: the run's floor is at y = {ground_y:g} m; plates need it "
                              "at 0 (start the run from a gait state with the stance sole on y = 0)")
    feet = []
    for s in steps:
        strike, off = s.t_start - t_offset, s.t_end - t_offset
        feet.append(Footfall(s.domain.stance_side, strike, off, bool(strike >= 0.0 and off <= time[-1])))
    complete = [i for i, f in enumerate(feet) if f.complete]
    pside = full.spec.side
    if plate_steps is None:
        mid = 0.5 * time[-1]
        cand = [i for i in complete if feet[i].side == pside]
        if not cand:
            raise ValidationError("trial_from_simulation: no complete prosthesis-stance step inside the trial")
        first = min(cand, key=lambda i: abs(0.5 * (feet[i].strike_s + feet[i].off_s) - mid))
        other = [i for i in (first - 1, first + 1) if i in complete]
        plate_steps = (first,) + tuple(other[:1])
    plate_steps = tuple(sorted(int(i) for i in plate_steps))
    bad = [i for i in plate_steps if i not in complete]
    if bad or len(set(plate_steps)) != len(plate_steps):
        raise ValidationError(f"trial_from_simulation: plate_steps {list(plate_steps)} must be distinct complete "
                              f"steps inside the trial (complete: {complete})")
    F = S["F"]
    kin_an = forward_kinematics(full.tree, S["q"], S["v"], S["a"])
    soles = {s: kin_an.point(*full.tree.frames[f"foot_{s}_sole"]) for s in ("l", "r")}
    wrench = {}
    for s in ("l", "r"):
        on = stance_an == s
        point = np.where(on[:, None], soles[s], np.nan)
        wrench[s] = PlanarWrench(np.where(on[:, None], F[:, :2], 0.0), point, np.where(on, F[:, 2], 0.0))
    plates = []
    for k, i in enumerate(plate_steps):
        name = f"FP{k + 1}"
        feet[i] = replace(feet[i], plate=name)
        plates.append(_plate(name, feet[i], analog_time, wrench[feet[i].side], R))
    _check_plates(plates, feet, kin_an, full, analog_time, R)

    # load cell and thigh IMU (socket frame origin)
    pose, vel, acc = kin_an.frame_state(*full.tree.frames["socket"])
    c, s_ = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    fx, fy = acc[:, 0], acc[:, 1] + full.spec.gravity  # specific force a − g, world axes
    analogs = {"SOCKET_FX": F[:, 3].copy(), "SOCKET_FY": F[:, 4].copy(), "SOCKET_MZ": F[:, 5].copy(),
               "THIGH_ANGLE_Z": pose[:, 2].copy(), "THIGH_GYRO_Z": vel[:, 2].copy(),
               "THIGH_ACC_X": c * fx + s_ * fy, "THIGH_ACC_Y": -s_ * fx + c * fy}

    # events at the impacts inside the trial
    # and at the run's start (the run begins just after an impact, t_offset before frame 0: the events there
    # say which foot is in stance from the first frame, so no reader has to guess it from the kinematics)
    events, impacts = [], []
    first = steps[0].domain.stance_side
    t_start = steps[0].t_start - t_offset
    events.append(Event("Foot Strike", _SIDE_WORD[first], float(t_start), "file"))
    events.append(Event("Foot Off", _SIDE_WORD["l" if first == "r" else "r"], float(t_start), "file"))
    for k, s in enumerate(steps[:-1]):
        te = s.t_end - t_offset
        if not (time[0] <= te <= time[-1]):
            continue
        impacts.append(float(te))
        new = steps[k + 1].domain.stance_side
        events.append(Event("Foot Strike", _SIDE_WORD[new], float(te), "file"))
        events.append(Event("Foot Off", _SIDE_WORD[s.domain.stance_side], float(te), "file"))
    gait_src = getattr(gait, "source", None)
    trial = Trial(
        source=source or f"simulated: {full.spec.name} ({label} controller, {len(steps)} steps)", time=time,
        markers=markers, analog_time=analog_time, analogs=analogs, analog_units=dict(_UNITS),
        force_plates=tuple(plates), events=tuple(events),
        metadata={"point_rate_Hz": float(rate_hz), "analog_rate_Hz": float(analog_rate_hz),
                  "synthetic": {"generator": "mocap_id.synthetic.from_simulation.trial_from_simulation", "model": full.spec.name,
                                "controller": label, "steps": len(steps), "gait": str(gait_src) if gait_src else None,
                                "t_offset_s": t_offset, "marker_map": marker_map, "marker_noise_m": marker_noise_m,
                                "seed": seed, "plate_steps": list(plate_steps),
                                "double_support": "0 %: the simulation's domains are single support; the foot "
                                                  "strike and the other foot's off coincide at each impact"}})
    F_f_socket = F[fr, 3:6].copy()
    F_f_world = np.column_stack([c[fr] * F_f_socket[:, 0] - s_[fr] * F_f_socket[:, 1],
                                 s_[fr] * F_f_socket[:, 0] + c[fr] * F_f_socket[:, 1], F_f_socket[:, 2]])
    truth = SimulatedTrialTruth(
        time=time, analog_time=analog_time, t_offset_s=t_offset, names=full.names, q=q, v=v, a=a,
        actuated=tuple(full.names[i] for i in full.actuated), u=u, analog_u=S["u"],
        prosthesis_joints=tuple(models.sub.names[3:]), F_f_socket=F_f_socket, F_f_world=F_f_world,
        analog_F_f_socket=F[:, 3:6].copy(), analog_contact=F[:, :3].copy(), stance_side=stance_an[fr],
        analog_stance_side=stance_an, domain=dom, impacts_s=tuple(impacts), footfalls=tuple(feet),
        plate_steps=plate_steps, lab_rotation=R, ground_y=ground_y, marker_map=marker_map, controller=label)
    return trial, truth


_SUBJECT_TOML = """\
# Subject for the embedded simulated sample amputee_sim.c3d: the project's default subject (docs/FORMATS.md §Defaults, the paper's
# Sec. V: female, 65.8 kg with the prosthesis, 1.73 m, right transfemoral, residual limb 0.5 of the thigh), with
# the AMPRO3-informed prosthesis (the default --prosthesis). The trial was simulated with exactly this model, so
# analyzing it with this file (and --markers plugin_gait_prosthesis) recovers the simulated torques.
# Written by `mocap-id sample --regenerate` (mocap_id.synthetic.from_simulation.write_sample).
id = "amputee-sim"
height_m = {height_m!r}
mass_kg = {mass_kg!r}
sex = "{sex}"
side = "{side}"
residual_fraction = {residual_fraction!r}
"""


def write_sample(folder: str | Path, *, steps: int = SAMPLE_STEPS) -> dict[str, Path]:
    """Simulate run 1 (full-system law) of the shipped optimized gait for the default subject and AMPRO3 and
    write it as the embedded sample: ``amputee_sim.c3d`` (markers in mm, 100 Hz; plates, load cell and thigh
    IMU at 1000 Hz; events) and its subject file ``amputee_sim_subject.toml``, atomically, into ``folder``.

    Deterministic: the same code and gait give the same numbers (no noise, fixed integrator settings).

    Returns
    -------
    dict
        ``{"trial": path, "subject": path}``.
    """
    from mocap_id import sample
    from mocap_id.io.c3d import write_c3d
    from mocap_id.io.definitions import load_models, load_subject, write_text_atomic
    from mocap_id.io.gait_file import read_gait
    from mocap_id.simulate.runs import run

    if not (isinstance(steps, int) and steps >= 3):
        raise ValidationError(f"write_sample: steps must be a whole number >= 3, got {steps!r}")
    folder = Path(folder)
    if not folder.is_dir():
        from mocap_id.errors import MissingFileError

        raise MissingFileError(f"sample folder '{folder}' does not exist")
    subj = load_subject(None)
    models = load_models(subj)
    gait = read_gait(sample.path("gait_optimized.toml"))
    result = run(models, gait, "full", steps=steps)
    if not result.sim.ok:
        raise ValidationError(f"write_sample: the run did not complete: {result.sim.message}")  # a regression
    trial, _ = trial_from_simulation(
        models, result, gait=gait,
        source=f"{SAMPLE_TRIAL}: run 1 (full-system law) of gait_optimized.toml, {steps} steps, default subject "
               "+ AMPRO3")
    paths = {"trial": write_c3d(folder / SAMPLE_TRIAL, trial),
             "subject": write_text_atomic(folder / SAMPLE_SUBJECT, _SUBJECT_TOML.format(
                 height_m=subj.height_m, mass_kg=subj.mass_kg, sex=subj.sex, side=subj.side,
                 residual_fraction=subj.residual_fraction))}
    for p in paths.values():  # package data: readable by all (the atomic writer creates 0600 files)
        os.chmod(p, 0o644)
    return paths
