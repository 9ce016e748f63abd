"""A tour of the Python API: what each CLI command does, as library calls returning plain data.

Run: python docs/examples/api_tour.py [OUT_DIR]   (writes into OUT_DIR, default a temporary folder; ~1 minute)
"""

import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

import mocap_id as mi
from mocap_id import sample
from mocap_id.gaitopt import evaluate_design

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="mocap_id_tour_"))

# 1. A trial to torques (mocap-id analyze): results as pandas DataFrames
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # the sample's plate and label notes; the CLI prints them one line each
    result = mi.analyze_file(sample.path("Gait.c3d"), sample.path("gait_subject.toml"))
torques = result.tables()["torques"]
print("1. analyze:", result.metadata["model"], "|", len(torques), "frames | equivalence max |diff|",
      f"{max(result.equivalence_max_abs_Nm.values()):.1e} N·m")
print("   peak right-knee torque", f"{torques['knee_r'].abs().max():.1f} N·m")

# 2. The model and the paper's identities (mocap-id model show / check)
models = mi.load_models()  # default subject (docs/FORMATS.md §Defaults) + AMPRO3-informed prosthesis
chk = mi.check_model(n_states=20)
print("2. model check:", "passed" if chk.passed else "FAILED", f"| Theorem 2 {chk.theorems['theorem2_max_abs_Nm']:.1e} N·m")

# 3. Both inverse dynamics on arrays: full system and the prosthesis subsystem fed the full system's F_f
rng = np.random.default_rng(0)
from mocap_id.dynamics.checks import random_states  # noqa: E402

q, v, a = (0.3 * x for x in random_states(models, 50, rng))
full, sub = mi.equivalence(models, q, v, a)  # no ground contact given: prosthesis swing
diff = max(np.max(np.abs(full.torque(j) - sub.u_bar[:, k])) for k, j in enumerate(models.full.spec.group_names("s")))
print("3. equivalence on 50 random states:", f"{diff:.1e} N·m")

# 4. The shipped optimized gait on its zero-dynamics manifold, and a short closed-loop study (mocap-id simulate)
gait = mi.load_gait()
ev = evaluate_design(models, gait)
print("4. gait:", f"{ev.speed_m_s:.2f} m/s, steps {ev.step_lengths_m['pt']:.3f}/{ev.step_lengths_m['pw']:.3f} m,",
      f"dense-check max violation {ev.max_violation:.1e}")
res = mi.simulate_study(steps=2, out=out / "simulate", formats=("csv",), poincare=False, model2=False,
                        contrast=False)
s = res.summary
print("   simulate:", s["steps_completed"], "steps | theorem mode", f"{s['theorem_max_abs_Nm']:.1e} N·m |",
      "contact violations", sum(s["contact_violations"].values()), "| ->", res.out)
