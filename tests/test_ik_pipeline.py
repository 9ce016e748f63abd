"""analyze_ik: joint coordinates straight from an OpenSim IK file plus a GRF file, end to end."""

from __future__ import annotations

import warnings

import numpy as np

from mocap_id.app.pipeline import analyze_ik
from mocap_id.dynamics.inverse import full_system_id
from mocap_id.io.opensim import write_mot
from mocap_id.io.settings import AnalysisSettings
from mocap_id.kinematics.ik import HIP_OFFSETS_M, scaled_hip_offset
from mocap_id.model.build import build_models
from mocap_id.model.subject import VirtualSocket, able_bodied_subject


def _motion(names, t):
    """A smooth motion with analytic q, v, a: the left leg loaded, the right foot in the air."""
    w = 2 * np.pi * 0.8
    amp = {"base_x": 0.05, "base_y": 0.02, "base_rz": 0.05, "hip_l": 0.2, "knee_l": 0.15, "ankle_l": 0.1,
           "hip_r": 0.2, "knee_r": 0.3, "ankle_r": 0.2}
    off = {"base_y": 0.9, "knee_l": 0.2, "hip_r": 0.6, "knee_r": 1.1}  # right foot forward and clear of the ground
    q, v, a = (np.zeros((t.size, len(names))) for _ in range(3))
    for i, n in enumerate(names):
        if n in amp:
            q[:, i] = off.get(n, 0.0) + amp[n] * np.sin(w * t + i)
            v[:, i] = amp[n] * w * np.cos(w * t + i)
            a[:, i] = -amp[n] * w * w * np.sin(w * t + i)
    return q, v, a


def test_ik_and_grf_files_give_the_torques_of_the_motion(tmp_path):
    subj = able_bodied_subject(1.75, 72.0, socket=VirtualSocket("right", "thigh", 0.5))
    models = build_models(subj)
    names = models.full.names
    t = np.arange(0, 2.0, 0.01)
    q, v, a = _motion(names, t)
    from mocap_id.dynamics.inverse import PlanarWrench
    from mocap_id.dynamics.planar import forward_kinematics

    kin = forward_kinematics(models.full.tree, q, v, a)
    sole = kin.point(*models.full.tree.frames["foot_l_sole"])
    heel = kin.point(*models.full.tree.frames["foot_l_heel"])
    toe = kin.point(*models.full.tree.frames["foot_l_toe"])
    cop = np.column_stack([heel[:, 0] + (toe[:, 0] - heel[:, 0]) * (0.5 + 0.3 * np.sin(3 * t)), sole[:, 1]])
    W = PlanarWrench(np.column_stack([40 * np.sin(2 * t), 700 + 80 * np.cos(3 * t)]), cop, np.zeros(t.size))
    # the truth: inverse dynamics with exactly this measured load (the base residual is whatever it is)
    truth = full_system_id(models.full, q, v, a, loads={"l": W})
    # the GRF file: force on the foot, COP, free moment about +z
    grf = {"ground_force_vx": W.force[:, 0], "ground_force_vy": W.force[:, 1], "ground_force_vz": 0 * t,
           "ground_force_px": W.point[:, 0], "ground_force_py": W.point[:, 1], "ground_force_pz": 0 * t,
           "ground_torque_x": 0 * t, "ground_torque_y": 0 * t, "ground_torque_z": W.moment}
    assert np.all(W.force[:, 1] > 100)  # the foot is loaded throughout
    gpath = write_mot(tmp_path / "walk_grf.mot", t, grf)
    # the IK file in OpenSim gait2392 names and senses (knee + in extension), degrees, HAT = pelvis + lumbar
    # without a scaled model the IK route scales the generic hip offset by the subject's height (1.75 / 1.80 m)
    (dx, dy), _ = scaled_hip_offset("opensim_gait2392", subj.height_m)
    assert dx == HIP_OFFSETS_M["opensim_gait2392"][0] * 1.75 / 1.80
    col = {n: q[:, i] for i, n in enumerate(names)}
    tilt = col["base_rz"] * 0.6
    ik = {"pelvis_tilt": tilt, "lumbar_extension": col["base_rz"] - tilt,
          "pelvis_tx": col["base_x"] - (np.cos(tilt) * dx - np.sin(tilt) * dy),
          "pelvis_ty": col["base_y"] - (np.sin(tilt) * dx + np.cos(tilt) * dy)}
    for s in ("l", "r"):
        ik[f"hip_flexion_{s}"] = col[f"hip_{s}"] + ik["lumbar_extension"]
        ik[f"knee_angle_{s}"] = -col[f"knee_{s}"]
        ik[f"ankle_angle_{s}"] = col[f"ankle_{s}"]
    ipath = write_mot(tmp_path / "walk_ik.mot", t, ik, in_degrees=True,
                      translations=("pelvis_tx", "pelvis_ty"))
    st = AnalysisSettings(event_precedence=("plate",))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = analyze_ik(ipath, gpath, subj, settings=st)
    assert max(r.equivalence_max_abs_Nm.values()) <= 1e-9  # docs/FORMATS.md §Tolerances row 1
    np.testing.assert_allclose(r.q, q, atol=1e-9)  # the coordinates come back exactly (repr() in degrees)
    inner = slice(10, -10)  # the 0.05 s window shrinks at the ends (one-sided there)
    for j in ("hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r"):
        err = np.abs(r.torque(j)[inner] - truth.torque(j)[inner]).max()
        peak = np.abs(truth.torque(j)).max()
        # The paper's window average attenuates the 0.8 Hz accelerations by 1 − sinc(0.04) ≈ 0.26 % and the GRF
        # is averaged by the same window (seen 0.17-0.35 % of peak); 1 % leaves room for the central-difference
        # error of the higher harmonics, and a sign, unit or frame error would be O(100 %).
        assert err <= 0.01 * peak, (j, err, peak)
    assert r.metadata["support"]["l"]["plate"] == t.size and r.metadata["file"]["grf_file"] is not None
