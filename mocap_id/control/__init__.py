"""Walking controllers of the paper (Sec. IV-B/C): Bézier virtual constraints on a state-based phase, the
full-system feedback-linearizing law (``full_system``), the separable-form law (``separable_form``), the
separable subsystem law (``subsystem``), theorem mode (``theorem_mode``), their shared algebra (``affine``), the
fast path of the simulated controllers (``workspace``) and the Theorem 1/2 checks (``theorems``).

Math core: no file I/O (gaits are read and written as plain dicts by :mod:`mocap_id.io`).
"""

from mocap_id.control.affine import affine_dynamics, scaled_solve

# The evaluation function mocap_id.control.bezier.bezier is not re-exported: it would shadow the submodule.
from mocap_id.control.bezier import (
    BezierEquality,
    bernstein_basis,
    bezier_derivatives,
    difference_matrix,
    fit_bezier,
)
from mocap_id.control.full_system import FullSystemLaw, full_system_law
from mocap_id.control.gait import DEFAULT_DEGREE, DEFAULT_EPS, DOMAINS, Y2_NAMES, DomainGait, Gait
from mocap_id.control.outputs import (
    OUTPUT_NAMES,
    SEPARABLE,
    OutputDynamics,
    OutputMap,
    OutputValues,
    PhaseSignal,
    actual_outputs,
    delta_p_hip,
    desired_outputs,
    evaluate_outputs,
    output_dynamics,
    output_map,
    phase_from_state,
)
from mocap_id.control.separable_form import separable_form_law
from mocap_id.control.states import gait_state, random_consistent_state, stance_side
from mocap_id.control.subsystem import (
    SubsystemInputs,
    SubsystemLaw,
    subsystem_inputs_from_full,
    subsystem_law,
)
from mocap_id.control.theorem_mode import TheoremModeInputs, theorem_mode_inputs
from mocap_id.control.theorems import (
    BOUND_THEOREM_NM,
    TheoremReport,
    random_gait_state,
    theorem1_max_abs_Nm,
    theorem2_max_abs_Nm,
    theorem_report,
)

__all__ = [
                                     "BOUND_THEOREM_NM",
                                     "DEFAULT_DEGREE",
                                     "DEFAULT_EPS",
                                     "DOMAINS",
                                     "OUTPUT_NAMES",
                                     "SEPARABLE",
                                     "Y2_NAMES",
                                     "BezierEquality",
                                     "DomainGait",
                                     "FullSystemLaw",
                                     "Gait",
                                     "OutputDynamics",
                                     "OutputMap",
                                     "OutputValues",
                                     "PhaseSignal",
                                     "SubsystemInputs",
                                     "SubsystemLaw",
                                     "TheoremModeInputs",
                                     "TheoremReport",
                                     "actual_outputs",
                                     "affine_dynamics",
                                     "bernstein_basis",
                                     "bezier_derivatives",
                                     "delta_p_hip",
                                     "desired_outputs",
                                     "difference_matrix",
                                     "evaluate_outputs",
                                     "fit_bezier",
                                     "full_system_law",
                                     "gait_state",
                                     "output_dynamics",
                                     "output_map",
                                     "phase_from_state",
                                     "random_consistent_state",
                                     "random_gait_state",
                                     "scaled_solve",
                                     "separable_form_law",
                                     "stance_side",
                                     "subsystem_inputs_from_full",
                                     "subsystem_law",
                                     "theorem1_max_abs_Nm",
                                     "theorem2_max_abs_Nm",
                                     "theorem_mode_inputs",
                                     "theorem_report",
]
