"""Reset map of the walking cycle: a perfectly plastic flat-foot impact (paper Sec. IV-A "Guards and Reset
Maps"; docs/THEORY.md §Impacts and flat foot; docs/THEORY.md §Controller conventions, after FROST
``RigidImpact/calcDiscreteMap``).

``[D −Jᵀ; J 0] [q̇⁺; Λ] = [D q̇⁻; 0]``, ``q⁺ = q⁻``, with ``J`` the holonomic-constraint Jacobian of the
**post-impact** domain (new stance foot x, y, angle, and the socket).

The ground is flat: a foot that lands level to within :data:`LEVEL_LANDING_TOL_RAD` is held **level** at its
landed position (anchor angle 0; the flow's Baumgarte term removes the µrad remainder). Anchoring at the landed
*angle* instead (docs/THEORY.md §Pitfalls 7) keeps that tilt for the whole next step, the walker rotated with
it, so the next touchdown comes early or late: on the shipped optimized gait the tilt was an unstable
direction of the two-step map (|λ| = 1.84: integration-level landing errors grew ×1.8 every cycle and would
end a 100-step run). A foot that lands visibly off level (a gait not designed for flat touchdown, e.g. the
data fit) keeps its landed angle: pressing it flat would need the foot-rotation phase this flat-foot model
does not have. ``Λ`` is the impulse of the constraint wrench over the impact (N·s, N·m·s): the ground's
impulse on the landing foot (world axes, moment about its sole point) and the socket impulse. With a flat foot
the impulse carries a moment, so angular momentum about the contact point is *not* conserved (it changes by
exactly ``Λ[2]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_id.dynamics.constrained import mass_matrix
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import Anchor, Domain, anchor_at, domain_jacobian


@dataclass(frozen=True)
class ImpactResult:
    """Outcome of one plastic impact.

    Attributes
    ----------
    q : ndarray, shape (12,)
        Configuration (unchanged by the impact).
    v_minus, v_plus : ndarray, shape (12,)
        Velocities before and after.
    impulse : ndarray, shape (6,)
        Λ: new stance foot (N·s, N·s, N·m·s about its sole point, world axes), then socket rows.
    kinetic_energy_minus, kinetic_energy_plus : float
        ½ q̇ᵀ D q̇ before and after (J).
    domain : Domain
        The post-impact domain.
    anchor : Anchor
        Its stance-foot anchor: the landed pose of the new stance sole.
    """

    q: np.ndarray
    v_minus: np.ndarray
    v_plus: np.ndarray
    impulse: np.ndarray
    kinetic_energy_minus: float
    kinetic_energy_plus: float
    domain: Domain
    anchor: Anchor

    @property
    def energy_loss(self) -> float:
        """Kinetic energy absorbed by the impact (J, ≥ 0 up to rounding)."""
        return self.kinetic_energy_minus - self.kinetic_energy_plus


#: Landing tilt (rad) up to which the new stance foot is held level: the simulator's default constraint-drift bound
#: (1e-6), so the level anchor never starts a domain beyond it; a designed flat touchdown lands ~1e-9 rad off.
LEVEL_LANDING_TOL_RAD = 1e-6


def level_anchor(a: Anchor, tol: float = LEVEL_LANDING_TOL_RAD) -> Anchor:
    """The landed anchor ``a`` held level (angle 0) when its tilt is within ``tol``; else ``a`` unchanged."""
    return Anchor(a.x, a.y, 0.0) if abs(a.angle) <= tol else a


def impact_map(models: SystemModels, post: Domain, q: np.ndarray, v_minus: np.ndarray) -> ImpactResult:
    """Plastic impact into domain ``post`` at configuration ``q`` (12,) with pre-impact velocity ``v_minus``.

    The post-impact constraint is anchored at the landed position, level when the landing is level to within
    :data:`LEVEL_LANDING_TOL_RAD` (see the module text), else at the landed angle.
    """
    if not post.has_contact:
        raise ValueError("an impact needs a post-impact walking domain (pt or pw)")
    rm = models.full
    q = np.asarray(q, float)
    vm = np.asarray(v_minus, float)
    data = rm.data()  # one scratch workspace for the three kinematic passes (an optimizer calls this a lot)
    D = mass_matrix(rm, data, q)
    J, _ = domain_jacobian(models, post, q, vm, data)
    n, c = D.shape[0], J.shape[0]
    K = np.block([[D, -J.T], [J, np.zeros((c, c))]])
    sol = np.linalg.solve(K, np.concatenate([D @ vm, np.zeros(c)]))
    vp, lam = sol[:n], sol[n:]
    return ImpactResult(q=q.copy(), v_minus=vm.copy(), v_plus=vp, impulse=lam,
                        kinetic_energy_minus=float(0.5 * vm @ D @ vm), kinetic_energy_plus=float(0.5 * vp @ D @ vp),
                        domain=post, anchor=level_anchor(anchor_at(models, post, q, data)))
