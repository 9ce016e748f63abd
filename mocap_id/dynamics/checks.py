"""Numerical checks of the paper's identities on random states (``mocap-id model check``,
docs/FORMATS.md §Tolerances).

* ``g3_block_rel_max`` — the lower-left block ĝ₃ʳ of the **unconstrained** D⁻¹B (prosthesis rows, human-input
  columns), relative to max|D⁻¹B| (paper Sec. III-A, eq. 13). A free, unactuated socket joint transmits no
  wrench, so human torques cannot accelerate the prosthesis joints: a structural zero. (The constrained
  D⁻¹(B + Jᵀλ_g) has no such zero; it is reported for contrast.)
* ``id_equivalence_max_abs_Nm`` — full-system vs equivalent-subsystem inverse dynamics (Theorem 2 applied to
  inverse dynamics): random consistent states, both feet loaded (prosthesis stance) and prosthesis foot
  unloaded (swing), measured-load and contact-constraint modes.
* ``constraint_decomposition_max_abs_N`` — F from an independent KKT solve vs λ_f + λ_g u (eq. 17), both
  domains.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocap_id.dynamics.constrained import constrained_terms, kkt_forward_dynamics, mass_matrix
from mocap_id.dynamics.inverse import PlanarWrench, equivalence, subsystem_id
from mocap_id.model.build import SystemModels

# docs/FORMATS.md §Tolerances.
BOUND_ID_EQUIVALENCE_NM = 1e-9
BOUND_G3_REL = 1e-10
# F (KKT) and λ_f + λ_g u are two algebraic routes through matrices of condition ~1e4 with forces O(1e3) N:
# rounding gives ~1e-11 N (seen); 1e-8 N leaves margin for other models and still catches any sign or frame
# error, which shows up at O(1..1e3) N.
BOUND_CONSTRAINT_DECOMPOSITION_N = 1e-8


@dataclass(frozen=True)
class ModelCheck:
    """Outcome of :func:`check_model`; ``passed`` is True when every metric is within its bound."""

    g3_block_rel_max: float
    g3_block_constrained_rel_max: float
    id_equivalence_max_abs_Nm: float
    id_equivalence_by_mode_Nm: dict[str, float]
    constraint_decomposition_max_abs_N: float
    n_states: int
    seed: int
    model: str
    bounds: dict[str, float] = field(default_factory=lambda: {
        "g3_block_rel_max": BOUND_G3_REL, "id_equivalence_max_abs_Nm": BOUND_ID_EQUIVALENCE_NM,
        "constraint_decomposition_max_abs_N": BOUND_CONSTRAINT_DECOMPOSITION_N})
    #: Theorem 1/2 along the walking controllers (set by the caller that has a gait, e.g. mocap_id.app.models):
    #: ``{"theorem1_max_abs_Nm": x, "theorem2_max_abs_Nm": y, "gait": str, "n_states": n}``; bound 1e-9 N·m.
    theorems: dict | None = None

    def _values(self) -> dict[str, float]:
        out = {k: getattr(self, k) for k in self.bounds}
        if self.theorems:  # NaN = not applicable (no walking outputs for this layout): not a failure
            out.update({k: self.theorems[k] for k in ("theorem1_max_abs_Nm", "theorem2_max_abs_Nm")
                        if np.isfinite(self.theorems[k])})
        return out

    def _bounds(self) -> dict[str, float]:
        b = dict(self.bounds)
        if self.theorems:
            b.update({"theorem1_max_abs_Nm": BOUND_ID_EQUIVALENCE_NM, "theorem2_max_abs_Nm": BOUND_ID_EQUIVALENCE_NM})
        return b

    @property
    def passed(self) -> bool:
        """True when every metric is within its bound."""
        b = self._bounds()
        return all(v <= b[k] for k, v in self._values().items())

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready): the metrics, their bounds and ``passed``."""
        return {"model": self.model, "n_states": self.n_states, "seed": self.seed,
                "g3_block_rel_max": self.g3_block_rel_max,
                "g3_block_constrained_rel_max": self.g3_block_constrained_rel_max,
                "id_equivalence_max_abs_Nm": self.id_equivalence_max_abs_Nm,
                "id_equivalence_by_mode_Nm": dict(self.id_equivalence_by_mode_Nm),
                "constraint_decomposition_max_abs_N": self.constraint_decomposition_max_abs_N,
                **({k: self.theorems[k] for k in ("theorem1_max_abs_Nm", "theorem2_max_abs_Nm")}
                   if self.theorems else {}),
                "theorem_check": dict(self.theorems) if self.theorems else None,
                "bounds": self._bounds(), "passed": self.passed}

    def to_text(self) -> str:
        """What ``mocap-id model check`` prints: each metric against its bound, and the verdict."""
        rows = [("g3_block_rel_max", self.g3_block_rel_max, "unconstrained D⁻¹B, prosthesis rows × human inputs"),
                ("id_equivalence_max_abs_Nm", self.id_equivalence_max_abs_Nm,
                 "full-system vs subsystem prosthesis torques"),
                ("constraint_decomposition_max_abs_N", self.constraint_decomposition_max_abs_N,
                 "F (KKT) vs λ_f + λ_g u, eq. 17")]
        if self.theorems and np.isfinite(self.theorems["theorem1_max_abs_Nm"]):
            rows += [("theorem1_max_abs_Nm", self.theorems["theorem1_max_abs_Nm"],
                      "u_s(x) vs u_ssc(x), walking law (Theorem 1)"),
                     ("theorem2_max_abs_Nm", self.theorems["theorem2_max_abs_Nm"],
                      "u_s(x) vs u_bar_s(X), X = T(x) (Theorem 2)")]
        out = [f"model check: {self.model}", f"{self.n_states} random states (seed {self.seed})", ""]
        bounds = self._bounds()
        for k, v, what in rows:
            b = bounds[k]
            out.append(f"  {'ok  ' if v <= b else 'FAIL'} {k:<36} {v:10.3e}  (bound {b:.0e})  {what}")
        out.append(f"       {'g3_block_constrained_rel_max':<36} {self.g3_block_constrained_rel_max:10.3e}  "
                   "(for contrast: the constrained D⁻¹(B + Jᵀλ_g) has no structural zero)")
        for k, v in self.id_equivalence_by_mode_Nm.items():
            out.append(f"       equivalence, {k:<25} {v:10.3e} N·m")
        out.append("")
        out.append("passed" if self.passed else "FAILED: a paper identity does not hold for this model")
        return "\n".join(out)


def random_states(models: SystemModels, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Random consistent states (socket coordinates and their derivatives zero): q, v, a of shape (n, 12)."""
    nv = models.full.nv
    q = rng.uniform(-1.0, 1.0, (n, nv))
    v = rng.normal(0.0, 2.0, (n, nv))
    a = rng.normal(0.0, 10.0, (n, nv))
    f = models.full.group("f")
    q[:, f] = v[:, f] = a[:, f] = 0.0
    return q, v, a


def _random_load(rng: np.random.Generator, n: int) -> PlanarWrench:
    F = np.column_stack([rng.normal(0, 150, n), rng.uniform(0, 900, n)])
    return PlanarWrench(F, rng.normal(0, 0.5, (n, 2)), rng.normal(0, 5, n))


def _g3_blocks(models: SystemModels, q: np.ndarray, v: np.ndarray, rng: np.random.Generator):
    rm = models.full
    data = rm.data()
    s_rows = rm.group("s")
    act = list(rm.actuated)
    r_cols = [i for i, c in enumerate(act) if c not in set(s_rows)]
    g3, g3c = 0.0, 0.0
    for k in range(q.shape[0]):
        D = mass_matrix(rm, data, q[k])
        DiB = np.linalg.solve(D, rm.B)
        g3 = max(g3, np.abs(DiB[np.ix_(s_rows, r_cols)]).max() / np.abs(DiB).max())
        side = "l" if rng.random() < 0.5 else "r"
        t = constrained_terms(rm, q[k], v[k], side)
        G = np.linalg.solve(t.D, t.B + t.J.T @ t.lambda_g)
        g3c = max(g3c, np.abs(G[np.ix_(s_rows, r_cols)]).max() / np.abs(G).max())
    return g3, g3c


def check_models(models: SystemModels, n_states: int = 200, seed: int = 0) -> ModelCheck:
    """Run every check on ``n_states`` random states (split evenly over the modes)."""
    rng = np.random.default_rng(seed)
    q, v, a = random_states(models, n_states, rng)
    g3, g3c = _g3_blocks(models, q, v, rng)
    side, other = models.side, ("l" if models.side == "r" else "r")
    s_idx = models.full.group("s")
    n = n_states
    stance = rng.random(n) < 0.5  # prosthesis stance in about half of the states
    both = {other: _random_load(rng, n), side: _random_load(rng, n)}
    both[side] = PlanarWrench(both[side].force * stance[:, None], both[side].point, both[side].moment * stance)
    by_mode: dict[str, float] = {}
    full, sub = equivalence(models, q, v, a, loads=both)
    err = np.abs(full.tau[:, s_idx] - sub.u_bar)
    by_mode["measured, prosthesis stance"] = float(err[stance].max()) if stance.any() else 0.0
    by_mode["measured, prosthesis swing"] = float(err[~stance].max()) if (~stance).any() else 0.0
    # The subsystem fed a measured prosthesis GRF (no human model at all).
    sub_g = subsystem_id(models.sub, full.socket, q[:, s_idx], v[:, s_idx], a[:, s_idx], grf=both[side])
    by_mode["prosthesis GRF only (F_f solved)"] = float(max(np.abs(full.tau[:, s_idx] - sub_g.u_bar).max(),
                                                            np.abs(full.F_f_world - sub_g.F_f_world).max()))
    # Contact-constraint mode: prosthesis stance (prosthesis foot constrained, other foot measured) and
    # prosthesis swing (other foot constrained).
    full_c, sub_c = equivalence(models, q, v, a, loads={other: both[other]}, contact={side: True})
    by_mode["contact, prosthesis stance"] = float(np.abs(full_c.tau[:, s_idx] - sub_c.u_bar).max())
    full_w, sub_w = equivalence(models, q, v, a, contact={other: True})
    by_mode["contact, prosthesis swing"] = float(np.abs(full_w.tau[:, s_idx] - sub_w.u_bar).max())
    # eq. 17 against an independent KKT solve, both domains
    rm = models.full
    dec = 0.0
    for k in range(min(n, 100)):
        for st in (side, other):
            t = constrained_terms(rm, q[k], v[k], st)
            u = rng.normal(0, 50, rm.B.shape[1])
            qdd, F = kkt_forward_dynamics(t, u)
            dec = max(dec, float(np.abs(F - (t.lambda_f + t.lambda_g @ u)).max()))
    return ModelCheck(g3_block_rel_max=float(g3), g3_block_constrained_rel_max=float(g3c),
                      id_equivalence_max_abs_Nm=float(max(by_mode.values())), id_equivalence_by_mode_Nm=by_mode,
                      constraint_decomposition_max_abs_N=dec, n_states=n_states, seed=seed,
                      model=models.full.spec.name)
