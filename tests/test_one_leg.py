"""One leg and absolute segment parameters (issue 16): a hip–knee–ankle–toe trial with one plate, from the CLI
with ``--legs r`` and a subject whose segments are given in kg, m and kg·m², checked against a 2-D Newton–Euler
written here (recursive from the foot up; Winter 2009, Biomechanics and Motor Control of Human Movement, ch. 5).

The trial is leg2d's treadmill walk (csu-hmc/GaitAnalysisToolKit ``rawdata.txt``, Winter's 2-D method: six
sagittal markers, one plate) written here as an OpenSim TRC (mm) and a ground-reaction ``.mot``."""

from __future__ import annotations

import csv
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.test_cli_analyze import run

NAMES = ["RSHO", "RGTRO", "RLEK", "RLM", "RHEE", "RMT5"]
# absolute parameters: Winter's Table 4.1 fractions for 67.2 kg and the leg2d segment lengths, rounded — any
# plausible numbers would do; what matters is that the tool uses these and no table
SEG = {"thigh": dict(mass_kg=6.72, com_m=0.182, izz_kg_m2=0.1130, length_m=0.42),
       "shank": dict(mass_kg=3.125, com_m=0.182, izz_kg_m2=0.0473, length_m=0.42),
       "foot": dict(mass_kg=0.974, com_m=[0.061, -0.035], izz_kg_m2=0.0050, length_m=0.20)}
G = 9.81  # m/s², the model's gravity (mocap_id.model.spec.GRAVITY)


def _write_inputs(shared_data: Path, d: Path) -> dict[str, Path]:
    raw = np.genfromtxt(shared_data / "leg2d-winter-method" / "rawdata.txt", comments="%")
    t, n = raw[:, 0], raw.shape[0]
    lines = ["PathFileType\t4\t(X/Y/Z)\tleg.trc",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
             f"100\t100\t{n}\t6\tmm\t100\t1\t{n}", "Frame#\tTime\t" + "\t\t\t".join(NAMES),
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(6)), ""]
    for k in range(n):
        cells = [str(k + 1), f"{t[k]:.2f}"]
        for i in range(6):
            x, y = raw[k, 1 + 2 * i], raw[k, 2 + 2 * i]
            cells += ["", "", ""] if np.isnan(x) else [f"{1000 * x:.3f}", f"{1000 * y:.3f}", "0"]
        lines.append("\t".join(cells))
    (d / "leg.trc").write_text("\n".join(lines) + "\n", encoding="utf-8")
    fx, fy, mz = raw[:, 13], raw[:, 14], raw[:, 15]
    on = fy > 20.0
    px = np.where(on, mz / np.where(on, fy, 1.0), 0.0)  # MomZ is about the origin: COP on y = 0 (leg2d spec)
    cols = ["ground_force_vx", "ground_force_vy", "ground_force_vz", "ground_force_px", "ground_force_py",
            "ground_force_pz", "ground_torque_x", "ground_torque_y", "ground_torque_z"]
    rows = [f"{t[k]:.2f}\t{fx[k]:.6f}\t{fy[k]:.6f}\t0\t{px[k]:.6f}\t0\t0\t0\t0\t0" for k in range(n)]
    (d / "leg_grf.mot").write_text("\n".join(["leg_grf", "version=1", f"nRows={n}", "nColumns=10", "inDegrees=no",
                                              "endheader", "time\t" + "\t".join(cols), *rows]) + "\n",
                                   encoding="utf-8")
    segs = "".join(f"\n[segments.{k}]\n" + "".join(f"{f} = {json.dumps(v)}\n" for f, v in p.items())
                   for k, p in SEG.items())
    (d / "S.toml").write_text('id = "leg"\nheight_m = 1.75\nmass_kg = 67.2\nsex = "average"\nside = "none"\n'
                              '[virtual_socket]\nside = "right"\nsegment = "hip"\n' + segs, encoding="utf-8")
    # a treadmill: the hip hardly moves forward, so the axes are given (leg2d's X forward, Y up)
    (d / "st.toml").write_text('vertical = "+y"\nforward = "+x"\nevent_precedence = ["plate"]\n', encoding="utf-8")
    return {"trc": d / "leg.trc", "grf": d / "leg_grf.mot", "subject": d / "S.toml", "settings": d / "st.toml"}


@pytest.fixture(scope="module")
def one_leg(shared_data, tmp_path_factory):
    d = tmp_path_factory.mktemp("one_leg")
    f = _write_inputs(shared_data, d)
    args = [str(f["trc"]), "--grf", str(f["grf"]), "--markers", "leg2d", "--subject", str(f["subject"]),
            "--settings", str(f["settings"]), "--legs", "r", "--format", "csv"]
    r = run("analyze", *args, "--out", str(d / "cli"), "-v", cwd=d)
    # the same analysis in-process, for the kinematics and the ground reaction the torques were computed from
    from mocap_id.app.analyze import analyze

    got = []
    analyze([f["trc"]], subject=f["subject"], settings=f["settings"], grf=f["grf"], marker_map="leg2d", legs="r",
            formats=["csv"], out=d / "lib", progress=lambda e, res, i, n: got.append(res))
    return r, d / "cli" / "leg", got[0]


def _newton_euler(res) -> np.ndarray:
    """Hip, knee, ankle moments (N·m, the model's senses: hip and ankle about +z, knee about −z) of the right leg,
    from the foot up, on the tool's q, v, a and foot ground reaction; segment parameters from ``SEG``."""
    q, v, a = res.q, res.v, res.a
    grf = res.sub.foot
    n = q.shape[0]
    phi_t = q[:, 2] + q[:, 3]
    phi_s = phi_t - q[:, 4]  # the knee flexes about −z
    phi_f = phi_s + q[:, 5]
    w = [v[:, 2] + v[:, 3], None, None]
    w[1] = w[0] - v[:, 4]
    w[2] = w[1] + v[:, 5]
    al = [a[:, 2] + a[:, 3], None, None]
    al[1] = al[0] - a[:, 4]
    al[2] = al[1] + a[:, 5]

    def rot(phi, r):
        c, s = np.cos(phi), np.sin(phi)
        return np.column_stack([c * r[0] - s * r[1], s * r[0] + c * r[1]])

    def cross(r, f):
        return r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]

    def perp(r):  # z × r
        return np.column_stack([-r[:, 1], r[:, 0]])

    # positions and accelerations: p = o + R r, a_p = a_o + α (z × R r) − ω² R r
    hip, hip_a = q[:, :2], a[:, :2]
    com = {k: (np.array(p["com_m"]) if isinstance(p["com_m"], list) else np.array([0.0, -p["com_m"]]))
           for k, p in SEG.items()}
    r_tk = rot(phi_t, (0.0, -SEG["thigh"]["length_m"]))
    knee = hip + r_tk
    knee_a = hip_a + al[0][:, None] * perp(r_tk) - (w[0] ** 2)[:, None] * r_tk
    r_sa = rot(phi_s, (0.0, -SEG["shank"]["length_m"]))
    ankle = knee + r_sa
    ankle_a = knee_a + al[1][:, None] * perp(r_sa) - (w[1] ** 2)[:, None] * r_sa
    C, Ca = {}, {}
    for k, o, oa, phi, om, alp in (("thigh", hip, hip_a, phi_t, w[0], al[0]), ("shank", knee, knee_a, phi_s, w[1],
                                                                                 al[1]),
                                   ("foot", ankle, ankle_a, phi_f, w[2], al[2])):
        rc = rot(phi, com[k])
        C[k] = o + rc
        Ca[k] = oa + alp[:, None] * perp(rc) - (om ** 2)[:, None] * rc
    g = np.array([0.0, -G])
    F = np.nan_to_num(grf.force)
    P = np.where(np.isnan(grf.point), C["foot"], grf.point)  # no load: any point (the force is zero)
    Mfree = np.nan_to_num(grf.moment)
    m = {k: p["mass_kg"] for k, p in SEG.items()}
    izz = {k: p["izz_kg_m2"] for k, p in SEG.items()}
    # foot: F_a + GRF + m g = m a;  M_a + (A − C)×F_a + (P − C)×GRF + M_free = I α
    Fa = m["foot"] * (Ca["foot"] - g) - F
    Ma = izz["foot"] * al[2] - cross(ankle - C["foot"], Fa) - cross(P - C["foot"], F) - Mfree
    # shank: F_k − F_a + m g = m a;  M_k − M_a + (K − C)×F_k + (A − C)×(−F_a) = I α
    Fk = m["shank"] * (Ca["shank"] - g) + Fa
    Mk = izz["shank"] * al[1] + Ma - cross(knee - C["shank"], Fk) + cross(ankle - C["shank"], Fa)
    # thigh: the same with the hip above and the knee below
    Fh = m["thigh"] * (Ca["thigh"] - g) + Fk
    Mh = izz["thigh"] * al[0] + Mk - cross(hip - C["thigh"], Fh) + cross(knee - C["thigh"], Fk)
    assert Mh.shape == (n,)
    return np.column_stack([Mh, -Mk, Ma])  # knee axis −z: its torque is minus the moment about +z


def test_one_leg_trial_from_the_cli_with_absolute_segments(one_leg):
    r, out, _ = one_leg
    assert r.returncode == 0, r.stderr
    assert "one leg (r): equivalent subsystem only" in r.stdout
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    src = s["model_metadata"]["segment_parameters_source"]
    assert all(src[k].endswith(f"[segments.{k}]") for k in SEG)
    assert "HAT" in " ".join(s["notes"]) or src["hat"].startswith("mass: body mass")
    assert s["settings"]["legs"] == "r"
    # the lengths used are the subject's, not the markers'
    for k in SEG:
        assert s["segment_lengths_m"][k] == SEG[k]["length_m"]
    # ... and the source line credits the subject file with exactly those segments
    own = s["segment_lengths_source"].split("subject file (", 1)[1].split(")", 1)[0].split(", ")
    assert sorted(own) == sorted(SEG)


def test_one_leg_moments_equal_an_independent_newton_euler(one_leg):
    """Same inputs (q, q̇, q̈ and the foot's ground reaction as the tool used them), two algorithms: Pinocchio's
    recursive Newton–Euler on the model built from the subject file, and the free-body equations above. Both
    are exact for a planar chain, so they differ by floating-point rounding only: ~1e-12 N·m at torques of
    ~100 N·m (double precision, a few hundred operations). 1e-8 N·m leaves room for that and would catch a
    wrong mass, COM, inertia, length or sign (each ≥ 1e-3 N·m). The CLI's table is the same numbers printed to
    10 significant digits: compared at 1e-8 relative."""
    r, out, res = one_leg
    ne = _newton_euler(res)
    tau = np.asarray(res.sub.u_bar, float)
    assert res.names[3:] == ("hip_r", "knee_r", "ankle_r") or tuple(res.sub.names) == ("hip_r", "knee_r",
                                                                                        "ankle_r")
    assert np.nanmax(np.abs(tau)) > 30.0  # a real stance load, not a zero signal
    np.testing.assert_allclose(tau, ne, rtol=0, atol=1e-8)
    with (out / "tables" / "subsystem_torques.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    cli = np.array([[float(row[k]) for k in ("hip_r", "knee_r", "ankle_r")] for row in rows])
    np.testing.assert_allclose(cli, ne, rtol=1e-8, atol=1e-8)


def test_one_leg_errors_name_the_cli_options(shared_data, tmp_path):
    f = _write_inputs(shared_data, tmp_path)
    base = [str(f["trc"]), "--grf", str(f["grf"]), "--markers", "leg2d", "--subject", str(f["subject"]),
            "--settings", str(f["settings"]), "--format", "csv", "--out", str(tmp_path / "o")]
    # without --legs the map's single leg is named, and the subject is not told to be what it already is
    r = run("analyze", *base, "--prosthesis-only", cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "--legs r" in r.stderr and 'side = "none"' not in r.stderr
    # the socket must be on the analyzed leg
    r = run("analyze", *base, "--legs", "l", cwd=tmp_path)
    assert r.returncode == 1 and "virtual socket is on the right leg" in r.stderr and "--legs r" in r.stderr
    r = run("analyze", *base, "--legs", "x", cwd=tmp_path)
    assert r.returncode == 1 and "--legs must be one of both, r, l" in r.stderr


@pytest.mark.parametrize("table, message", [
    ({"mass_kg": 6.7, "com_m": 0.18, "izz_kg_m2": 0.11}, "missing length_m"),
    ({"mass_kg": -1, "com_m": 0.18, "izz_kg_m2": 0.11, "length_m": 0.42}, "'mass_kg' must be > 0"),
    ({"mass_kg": 6.7, "com_m": 0.18, "izz_kg_m2": 0.11, "length_m": 42.0}, "was it given in cm or mm"),
    ({"mass_kg": 6.7, "com_m": 0.9, "izz_kg_m2": 0.11, "length_m": 0.42}, "beyond the segment's length"),
    ({"mass_kg": 6.7, "com_m": 0.18, "izz_kg_m2": 11.0, "length_m": 0.42}, "radius of gyration"),
    ({"mass_kg": 6.7, "com_m": 0.18, "izz_kg_m2": 0.11, "length_m": 0.42, "lenght": 1}, "unknown field(s) lenght"),
    ({"mass_kg": 40.0, "com_m": 0.18, "izz_kg_m2": 0.11, "length_m": 0.42}, "add up to"),
])
def test_bad_absolute_segment_parameters_are_refused_clearly(tmp_path, table, message):
    from mocap_id.errors import MocapIdError
    from mocap_id.io.definitions import load_subject

    body = "".join(f"{k} = {json.dumps(v)}\n" for k, v in table.items())
    p = tmp_path / "S.toml"
    p.write_text(textwrap.dedent('height_m = 1.75\nmass_kg = 67.2\nsex = "average"\nside = "none"\n[segments.thigh]\n') + body,
                 encoding="utf-8")
    with pytest.raises(MocapIdError, match=message.replace("(", r"\(").replace(")", r"\)")) as e:
        load_subject(p)
    assert "segments.thigh" in str(e.value) or "[segments]" in str(e.value)


def test_absolute_segments_replace_the_table_and_keep_the_body_mass():
    from mocap_id.model.spec import full_system_spec
    from mocap_id.model.subject import SegmentValues, able_bodied_subject

    thigh = SegmentValues(10.6, (0.0, -0.17), 0.16, 0.39, source="test")
    spec = full_system_spec(able_bodied_subject(1.83, 85.0, segments={"thigh": thigh}))
    seg = {s.name: s for s in spec.segments}
    for side in "lr":
        t = seg[f"thigh_{side}"]
        assert (t.mass_kg, t.com_m, t.izz_kgm2, t.length_m) == (10.6, (0.0, -0.17), 0.16, 0.39)
    # the HAT takes what the legs leave: the model still weighs the subject (rounding only)
    assert abs(spec.total_mass - 85.0) < 1e-9


def test_prosthesis_only_on_one_leg(shared_data, tmp_path):
    f = _write_inputs(shared_data, tmp_path)
    r = run("analyze", str(f["trc"]), "--grf", str(f["grf"]), "--markers", "leg2d", "--subject", str(f["subject"]),
            "--settings", str(f["settings"]), "--legs", "r", "--prosthesis-only", "--format", "csv", "--out",
            str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "leg" / "tables" / "subsystem_torques.csv").is_file()


def test_absolute_segments_in_an_amputees_mass_bookkeeping():
    """An amputee's intact-body mass counts the absolute segments in kg: M = m_h + (1 − r)·thigh + shank + foot
    when all three are given (docs/THEORY.md §Model, mass bookkeeping)."""
    from mocap_id.io.definitions import load_prosthesis
    from mocap_id.model.spec import human_segments
    from mocap_id.model.subject import SegmentValues, Subject

    segs = {"thigh": SegmentValues(9.0, (0.0, -0.18), 0.15, 0.42), "shank": SegmentValues(3.6, (0.0, -0.18), 0.05,
                                                                                           0.43),
            "foot": SegmentValues(1.0, (0.05, -0.03), 0.004, 0.25)}
    pros = load_prosthesis("ampro3")
    subj = Subject(height_m=1.75, mass_kg=75.0, side="right", residual_fraction=0.5, segments=segs)
    hs = human_segments(subj, pros)
    m_h = 75.0 - pros.mass
    assert hs.mass_human_kg == m_h
    assert abs(hs.mass_intact_kg - (m_h + 0.5 * 9.0 + 3.6 + 1.0)) < 1e-12
    assert hs.thigh.mass == 9.0 and hs.shank.mass == 3.6 and hs.foot.mass == 1.0


def test_one_leg_without_a_trunk_marker(shared_data, tmp_path):
    """Hip, knee, ankle, heel and toe only (no shoulder): the HAT is taken upright, which the subsystem below the
    socket does not depend on — its torques equal the six-marker run's. A fixed 6 Hz filter for both (the fitted
    cut-off would see a different set of coordinates); linear filtering of the thigh's angle split two ways
    (HAT + hip, or hip alone) gives the same sum, so the two agree to rounding: 1e-8 N·m."""
    f = _write_inputs(shared_data, tmp_path)
    lines = f["trc"].read_text(encoding="utf-8").splitlines()
    keep = [0, 1] + [2 + 3 * i + k for i in range(1, 6) for k in range(3)]  # drop RSHO's three columns
    out = []
    for k, ln in enumerate(lines):
        cells = ln.split("\t")
        if k == 2:
            cells[3] = "5"
        elif k == 3:
            cells = ["Frame#", "Time", *"\t\t\t".join(NAMES[1:]).split("\t")]
        elif k == 4:
            cells = ["", ""] + [f"{a}{i + 1}" for i in range(5) for a in "XYZ"]
        elif k >= 6:
            cells = [cells[j] for j in keep]
        out.append("\t".join(cells))
    trc5 = tmp_path / "leg5.trc"
    trc5.write_text("\n".join(out) + "\n", encoding="utf-8")
    (tmp_path / "map5.toml").write_text(textwrap.dedent("""
        name = "leg5"
        description = "leg2d's markers without the shoulder"
        [foot_offset_rad]
        r = 0.0
        [landmarks]
        hip_r = "RGTRO"
        knee_r = "RLEK"
        ankle_r = "RLM"
        heel_r = "RHEE"
        toe_r = "RMT5"
    """), encoding="utf-8")
    st = tmp_path / "st6.toml"
    st.write_text(f["settings"].read_text(encoding="utf-8") + 'derivative = "butterworth"\ncutoff_hz = 6.0\n',
                  encoding="utf-8")
    common = ["--grf", str(f["grf"]), "--subject", str(f["subject"]), "--settings", str(st), "--legs", "r",
              "--format", "csv"]
    r5 = run("analyze", str(trc5), "--markers", str(tmp_path / "map5.toml"), *common, "--out", str(tmp_path / "o5"),
             cwd=tmp_path)
    assert r5.returncode == 0, r5.stderr
    r6 = run("analyze", str(f["trc"]), "--markers", "leg2d", *common, "--out", str(tmp_path / "o6"), cwd=tmp_path)
    assert r6.returncode == 0, r6.stderr

    def torques(folder):
        with (folder / "tables" / "subsystem_torques.csv").open(encoding="utf-8") as fh:
            return np.array([[float(row[k]) for k in ("hip_r", "knee_r", "ankle_r")] for row in csv.DictReader(fh)])

    t5, t6 = torques(tmp_path / "o5" / "leg5"), torques(tmp_path / "o6" / "leg")
    assert t5.shape == t6.shape and np.abs(t6).max() > 30.0
    np.testing.assert_allclose(t5, t6, rtol=1e-8, atol=1e-8)
    s = json.loads((tmp_path / "o5" / "leg5" / "summary.json").read_text(encoding="utf-8"))
    assert any("HAT is taken upright" in n for n in s["kinematics"]["notes"])


# ------------------------------------------------------------------------------------------------- in a batch


def test_a_batch_manifest_takes_a_one_leg_trial(one_leg, tmp_path):
    """A manifest trial with ``legs = "r"`` is analyzed like ``mocap-id analyze --legs r``: the same subsystem
    torques (both write ``%.10g``: compared at 1e-9 relative, the table's rounding) — not the both-legs analysis,
    which this trial cannot have (it stops with the full system needing two legs)."""
    _, cli_out, _ = one_leg
    d = cli_out.parent.parent
    st = tmp_path / "st.toml"
    st.write_text((d / "st.toml").read_text(encoding="utf-8") + 'marker_map = "leg2d"\n', encoding="utf-8")
    subj = (d / "S.toml").read_text(encoding="utf-8").replace('id = "leg"\n', 'id = "L1"\n')
    top, tables = subj.split("[virtual_socket]", 1)
    man = tmp_path / "m.toml"
    man.write_text(top + f'trials = [{{ file = "{d / "leg.trc"}", grf = "{d / "leg_grf.mot"}", legs = "r" }}]\n'
                   "[subjects.virtual_socket]" + tables.replace("[segments.", "[subjects.segments."),
                   encoding="utf-8")
    man.write_text("[[subjects]]\n" + man.read_text(encoding="utf-8"), encoding="utf-8")
    from mocap_id.app.batch import run_batch

    b = run_batch(man, tmp_path / "b", settings=st, formats=["csv"], workers=1, cohort_report=())
    (rec,) = b.records
    assert rec.status == "ok", rec.error_message
    assert rec.key["legs"] == "r"
    s = json.loads((tmp_path / "b" / "L1" / "leg" / "summary.json").read_text(encoding="utf-8"))
    assert s["settings"]["legs"] == "r"

    def table(folder: Path) -> np.ndarray:
        with (folder / "tables" / "subsystem_torques.csv").open(encoding="utf-8") as fh:
            return np.array([[float(r[k]) for k in ("hip_r", "knee_r", "ankle_r")] for r in csv.DictReader(fh)])

    np.testing.assert_allclose(table(tmp_path / "b" / "L1" / "leg"), table(cli_out), rtol=1e-9, atol=1e-9)


def test_manifest_legs_rules(shared_data, tmp_path):
    from mocap_id.errors import ValidationError
    from mocap_id.io.manifest import load_manifest

    f = _write_inputs(shared_data, tmp_path)
    head = "subject_id,height_m,mass_kg,sex,side,trials,grf,legs\n"
    man = tmp_path / "m.csv"
    # a CSV column, per row's trial; a trial without it has both legs
    (tmp_path / "other.trc").write_bytes(f["trc"].read_bytes())
    man.write_text(head + f"A,1.75,67.2,average,none,{f['trc'].name},{f['grf'].name},l\n"
                   "A,,,,,other.trc,,\n", encoding="utf-8")
    (s,) = load_manifest(man).subjects
    assert s.legs_of(f["trc"].resolve()) == "l" and s.legs_of((tmp_path / "other.trc").resolve()) == "both"
    man.write_text(head + f"A,1.75,67.2,average,none,{f['trc'].name},,left\n", encoding="utf-8")
    with pytest.raises(ValidationError, match="field 'legs' of trial 'leg.trc' must be one of both, r, l; got 'left'"):
        load_manifest(man)
    # a one-leg trial must have its socket on that leg: the batch records the reason (the subject's is right)
    from mocap_id.app.pipeline import analyze_file

    with pytest.raises(ValidationError, match="virtual socket is on the right leg.*--legs r"):
        analyze_file(f["trc"], f["subject"], grf=f["grf"], legs="l")
