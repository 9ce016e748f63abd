"""Hybrid-system simulation of the walking amputee–prosthesis model (docs/THEORY.md §Simulation; paper Sec.
IV-A).

Continuous dynamics (:mod:`.domains`), guard (:mod:`.guard`), reset (:mod:`.impact`) and contact validity
(:mod:`.contact`) are separate functions, each testable alone (docs/ARCHITECTURE.md §Habits); :mod:`.hybrid` strings them
together and :mod:`.poincare` studies the periodic orbit.
"""

from mocap_id.simulate.contact import ContactReport, contact_validity
from mocap_id.simulate.domains import (
    Anchor,
    Controller,
    Domain,
    DomainFlow,
    FlowContext,
    anchor_at,
    consistent_state,
    constraint_residual,
    domain,
    domain_jacobian,
    flow,
    next_domain,
    sole_pose,
)
from mocap_id.simulate.guard import UNGATED, Gate, SwingFoot, guard_touchdown, swing_ahead, touchdown_event
from mocap_id.simulate.hybrid import (
    IntegrationSettings,
    SimulationResult,
    StepRecord,
    integrate_domain,
    simulate,
)
from mocap_id.simulate.impact import ImpactResult, impact_map
from mocap_id.simulate.poincare import (
    FixedPoint,
    GaitSection,
    PoincareError,
    fd_jacobian,
    fixed_point,
    nontrivial_eigenvalues,
    step_map,
)

__all__ = [
    "UNGATED",
    "Anchor",
    "ContactReport",
    "Controller",
    "Domain",
    "DomainFlow",
    "FixedPoint",
    "FlowContext",
    "GaitSection",
    "Gate",
    "ImpactResult",
    "IntegrationSettings",
    "PoincareError",
    "SimulationResult",
    "StepRecord",
    "SwingFoot",
    "anchor_at",
    "consistent_state",
    "constraint_residual",
    "contact_validity",
    "domain",
    "domain_jacobian",
    "fd_jacobian",
    "fixed_point",
    "flow",
    "guard_touchdown",
    "impact_map",
    "integrate_domain",
    "next_domain",
    "nontrivial_eigenvalues",
    "simulate",
    "sole_pose",
    "step_map",
    "swing_ahead",
    "touchdown_event",
]
