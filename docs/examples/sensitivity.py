"""Why a prosthesis controller should use the subsystem (the paper's argument, docs/THEORY.md §Overview), in
numbers.

Consistent data are generated with the true human-prosthesis model; then the human's segment masses and
inertias are taken 20 % off. Full-system inverse dynamics in contact-constraint mode (no force plate under the
prosthesis foot) gets the prosthesis torques wrong in prosthesis stance, because the foot reaction is solved
from the human model; in swing nothing external acts on the prosthesis, so they stay exact. The subsystem, fed
the socket wrench F_f a load cell would measure, is exact in both domains: it contains no human parameter.

Run: python docs/examples/sensitivity.py
"""

import numpy as np

import mocap_id as mi
from mocap_id.dynamics.checks import random_states

models = mi.load_models()
rng = np.random.default_rng(0)
q, v, a = (0.3 * x for x in random_states(models, 200, rng))
stance = np.arange(200) % 2 == 0
for factor in (0.8, 1.2):
    r = mi.human_parameter_sensitivity(models, factor, q, v, a, stance)
    mx = r.max_abs()
    print(f"human masses x{factor}: full system  stance {mx['full_stance_Nm']:8.3f} N·m   "
          f"swing {mx['full_swing_Nm']:.1e} N·m | subsystem  stance {mx['sub_stance_Nm']:.1e}   "
          f"swing {mx['sub_swing_Nm']:.1e} N·m")
