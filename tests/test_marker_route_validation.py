"""The marker route (the tool's own cluster calibration on the static trial and planar global IK, subject from
height and mass) against OpenSim's own Scale → IK → ID on the Rajagopal et al. (2016) example data (OpenSim's
example models): sagittal hip, knee and ankle moments, both sides, inside the ID setups' time ranges. The figures
are in docs/VALIDATION.md §Marker route."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from tests._opensim_ref import ID_TIME_RANGE, STATIC, SUBJECT, compare, read_id, run_pipeline


def _subject(path: Path, which: str) -> Path:
    h, m = SUBJECT[which]
    path.write_text(f'id = "S"\nheight_m = {h}\nmass_kg = {m}\nsex = "male"\nside = "none"\n\n[virtual_socket]\n'
                    'side = "right"\nsegment = "thigh"\nfraction = 0.5\n', encoding="utf-8")
    return path


def _figures(raj: Path, tmp: Path, which: str) -> dict[str, dict[str, float]]:
    from mocap_id.app.pipeline import analyze_file

    ref = run_pipeline(raj, tmp / "pipe", which)
    d = raj / "ExpData"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyze_file(d / f"motion_capture_{which}.trc", _subject(tmp / "S.toml", which), static=d / STATIC[which],
                           grf=d / f"grf_{which}.mot", loads=raj / "ID" / f"grf_{which}.xml")
    assert res.metadata["marker_map"]["kinematics"]["method"] == "global_ik"
    tau = {n: res.full.tau[:, i] for i, n in enumerate(res.names)}
    t_ref, moments = read_id(ref["id"])
    return compare(t_ref, moments, res.time, tau, ID_TIME_RANGE[which])


# Floors, not the targets (hip r >= 0.98 / RMS <= 10 %, knee 0.97 / 15 %, ankle 0.99 / 5 %, which are for a
# subject from the scaled .osim): from height and mass the segment masses and inertias differ from the scaled
# model's (thigh 9.5 vs 10.6 kg, foot 1.2 vs 1.8 kg), which moves the hips by about 20 % RMS, as on the IK route.
# They catch a broken calibration: with the knee centres carried by the deforming thigh skin markers, the left knee
# had r 0.78 and 30 % RMS; with the static trial's cluster shapes mis-placed the ankles lose r 0.99.
_FLOORS = {"hip": (0.85, 26.0), "knee": (0.93, 14.0), "ankle": (0.98, 8.0)}


@pytest.mark.slow
@pytest.mark.parametrize("which", ["walk", "run"])
def test_marker_route_against_opensim(raj, tmp_path, which):
    fig = _figures(raj, tmp_path, which)
    for joint, f in fig.items():
        r_min, rms_max = _FLOORS[joint.split("_")[0]]
        assert f["frames"] > 50
        assert f["r"] >= r_min and f["rms_pct"] <= rms_max, (joint, f)
