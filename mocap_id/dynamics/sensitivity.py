"""The paper's argument for the subsystem, demonstrated: human-model errors reach the full-system prosthesis
torques only through contact wrenches solved from the human model, and never reach the subsystem's.

Consistent data are generated with a "true" model in contact-constraint mode (the stance foot's wrench solved
from the dynamics, as a simulation would produce). Then

* the full system with **wrong** human segment parameters (masses and inertias × ``factor``), also in
  contact-constraint mode, gives prosthesis torques that deviate in prosthesis stance (the solved prosthesis-foot
  reaction carries the human-model error) and not at all in prosthesis swing (nothing external acts on the
  prosthesis subtree);
* the subsystem fed the true socket wrench F_f gives the true torques in both domains (it contains no human
  parameter).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mocap_id.dynamics.inverse import equivalence, full_system_id
from mocap_id.model.build import SystemModels, build


@dataclass(frozen=True)
class SensitivityResult:
    """Deviations from the truth of the prosthesis torques, N·m, shape (n, m_s), and the domain mask.

    ``full_dev`` is full-system contact-mode ID with the wrong human model; ``sub_dev`` is the subsystem fed
    the true F_f; ``stance`` marks prosthesis-stance frames.
    """

    factor: float
    stance: np.ndarray
    full_dev: np.ndarray
    sub_dev: np.ndarray

    def max_abs(self) -> dict[str, float]:
        """Largest |deviation|, N·m, of the full-system and subsystem torques, in prosthesis stance and in
        swing."""
        st, sw = self.stance, ~self.stance

        def mx(x, m):
            return float(np.abs(x[m]).max()) if m.any() else 0.0

        return {"full_stance_Nm": mx(self.full_dev, st), "full_swing_Nm": mx(self.full_dev, sw),
                "sub_stance_Nm": mx(self.sub_dev, st), "sub_swing_Nm": mx(self.sub_dev, sw)}


def with_scaled_human(models: SystemModels, factor: float) -> SystemModels:
    """The same system with every human segment's mass and inertia × ``factor`` (the subsystem is unchanged)."""
    return replace(models, full=build(models.full.spec.with_scaled_human(factor)))


def human_parameter_sensitivity(true: SystemModels, factor: float, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                                stance: np.ndarray) -> SensitivityResult:
    """Run the demonstration on states ``q, v, a`` (n, 12); ``stance[k]`` = prosthesis foot in flat contact
    (else the other foot is)."""
    side, other = true.side, ("l" if true.side == "r" else "r")
    stance = np.asarray(stance, bool)
    contact = {side: stance, other: ~stance}
    truth_full, truth_sub = equivalence(true, q, v, a, contact=contact)
    s_idx = true.full.group("s")
    u_true = truth_full.tau[:, s_idx]
    wrong = with_scaled_human(true, factor)
    wrong_full = full_system_id(wrong.full, q, v, a, contact=contact)
    return SensitivityResult(factor=factor, stance=stance, full_dev=wrong_full.tau[:, s_idx] - u_true,
                             sub_dev=truth_sub.u_bar - u_true)
