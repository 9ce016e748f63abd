"""Walking outputs of the two domains, phase variable and desired trajectories (paper Sec. IV-B, eq. 22).

The paper writes its outputs in its own coordinates (z up, rotations about +y). Restated for this project's
conventions (docs/NOTATION.md §Conventions: hip flexion +, knee flexion + about −z, ankle dorsiflexion +;
all-zero = limbs hanging straight, soles level; docs/NOTATION.md "Control outputs"):

For a domain with stance leg (hip θ_sh, knee θ_sk, ankle θ_sa) and non-stance leg (θ_nsh, θ_nsk, θ_nsa), the
stance foot flat: the stance shank leans forward by θ_sa and the thigh by θ_sa − θ_sk, so the linearized forward
hip position over the stance ankle is::

    δp_hip(θ) = (L_s + L_t) θ_sa − L_t θ_sk          L_s knee→ankle, L_t hip→knee (stance leg), m

(the exact horizontal offset is L_s sin θ_sa + L_t sin(θ_sa − θ_sk); L_s, L_t are the *vertical* joint-to-joint
distances at the zero configuration, which are the exact first-order coefficients even where a prosthesis
places a joint slightly in front of the pylon line).

Outputs, in this order (``OUTPUT_NAMES``):

=================  =====================================  ===============
hip_velocity       y1 = δṗ_hip − v_hip                     relative degree 1, m/s
stance_calf        y2 = θ_sa − y2ᵈ                          relative degree 2, rad
stance_hip         θ_sh − y2ᵈ
nonstance_hip      θ_nsh − y2ᵈ
nonstance_knee     θ_nsk − y2ᵈ
nonstance_ankle    θ_nsa − y2ᵈ
=================  =====================================  ===============

with y2ᵈ(τ, α) Bézier polynomials (:mod:`mocap_id.control.bezier`) in the phase
τ = (δp_hip(θ) − δp⁺)/(δp⁻ − δp⁺) (eq. 22), never clamped. Every y2ᵃ is linear in θ (constant Jacobian, so
J̇_y θ̇ = 0) and y1ᵃ = δṗ_hip is linear in θ̇ with the same coefficients as δp_hip in θ; hence τ̇ = y1ᵃ/(δp⁻ − δp⁺)
and τ̈ = (∂δp_hip/∂θ · θ̈)/(δp⁻ − δp⁺) with no velocity term.

Domains (right amputee shown; a left amputee mirrors the names):

* ``pt`` (prosthesis stance): stance leg = residual hip ``hip_r`` + prosthesis ``knee_r``, ``ankle_r``;
  non-stance = intact leg. Separable subsystem outputs (Def. 3): (hip_velocity, stance_calf), functions of the
  prosthesis states only; τ_pt is a function of the prosthesis states.
* ``pw`` (prosthesis swing): stance = intact leg; non-stance hip = ``hip_r``, non-stance knee/ankle = the
  prosthesis. Separable outputs: (nonstance_knee, nonstance_ankle), with 𝒯 = (τ, τ̇, τ̈) a *measured* signal
  from the human stance leg (eqs. 23, 24).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mocap_id.control.bezier import bezier_derivatives
from mocap_id.control.gait import DOMAINS, Y2_NAMES, DomainGait
from mocap_id.errors import ValidationError
from mocap_id.model.build import RigidModel

OUTPUT_NAMES = ("hip_velocity",) + Y2_NAMES
# Indices into OUTPUT_NAMES of the separable subsystem outputs y^s (paper Sec. IV-B "Separable Outputs").
SEPARABLE = {"pt": (0, 1), "pw": (4, 5)}


@dataclass(frozen=True)
class PhaseSignal:
    """The phase 𝒯 = (τ, τ̇, τ̈): dimensionless, 1/s, 1/s² (eqs. 23, 24)."""

    tau: float
    tau_dot: float
    tau_ddot: float

    def __post_init__(self) -> None:
        for k in ("tau", "tau_dot", "tau_ddot"):
            v = getattr(self, k)
            if not np.isfinite(v):
                raise ValidationError(f"phase signal {k} must be finite, got {v!r}")
            object.__setattr__(self, k, float(v))


@dataclass(frozen=True)
class OutputMap:
    """Which coordinates the outputs of one domain read, and the stance-leg lengths of δp_hip.

    Only coordinate *names* and two lengths are stored, so the same map serves the full model and the
    subsystem (whose coordinates include the prosthesis joints under the same names). L_t of the pt map runs
    from the residual hip to the prosthesis knee: a constant of the output definition (like v_hip), not part of
    the human dynamics.

    Attributes
    ----------
    domain : {"pt", "pw"}
    stance : tuple of str
        (hip, knee, ankle) coordinate names of the stance leg.
    nonstance : tuple of str
        (hip, knee, ankle) of the non-stance leg.
    shank_length, thigh_length : float
        L_s (knee→ankle) and L_t (hip→knee) of the stance leg, m.
    subsystem : tuple of str
        θ_s, the prosthesis joint names (knee, ankle).
    """

    domain: str
    stance: tuple[str, str, str]
    nonstance: tuple[str, str, str]
    shank_length: float
    thigh_length: float
    subsystem: tuple[str, str]

    def __post_init__(self) -> None:
        if self.domain not in DOMAINS:
            raise ValidationError(f"domain must be one of {', '.join(DOMAINS)}; got {self.domain!r}")
        for k in ("shank_length", "thigh_length"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ValidationError(f"{k} must be a positive length in m, got {v!r}")
        leg = self.stance if self.domain == "pt" else self.nonstance
        if (leg[1], leg[2]) != tuple(self.subsystem):
            raise ValidationError(f"{self.domain}: the separable outputs must read the prosthesis joints "
                                  f"{tuple(self.subsystem)}, got {(leg[1], leg[2])}")

    @property
    def separable(self) -> tuple[int, ...]:
        """Indices into :data:`OUTPUT_NAMES` of the separable subsystem outputs."""
        return SEPARABLE[self.domain]

    @property
    def separable_names(self) -> tuple[str, ...]:
        """Names (:data:`OUTPUT_NAMES`) of the separable subsystem outputs."""
        return tuple(OUTPUT_NAMES[i] for i in self.separable)

    def _coefficients(self, name: str) -> dict[str, float]:
        sh, sk, sa = self.stance
        nsh, nsk, nsa = self.nonstance
        Ls, Lt = self.shank_length, self.thigh_length
        return {"hip_velocity": {sa: Ls + Lt, sk: -Lt}, "stance_calf": {sa: 1.0}, "stance_hip": {sh: 1.0},
                "nonstance_hip": {nsh: 1.0}, "nonstance_knee": {nsk: 1.0}, "nonstance_ankle": {nsa: 1.0}}[name]

    def rows(self, rm: RigidModel, names=OUTPUT_NAMES) -> np.ndarray:
        """Coefficient rows over ``rm``'s coordinates, shape (len(names), nv).

        Row "hip_velocity" is ∂δp_hip/∂θ = ∂y1ᵃ/∂θ̇ (m/rad); the others are the constant Jacobians ∂y2ᵃ/∂θ.
        Raises ValidationError if a needed coordinate is not in ``rm`` (e.g. asking the subsystem for a human
        output).
        """
        R = np.zeros((len(names), rm.nv))
        for i, n in enumerate(names):
            for c, w in self._coefficients(n).items():
                if c not in rm.index:
                    raise ValidationError(f"output {n} of domain {self.domain} reads {c}, which model "
                                          f"'{rm.spec.name}' does not have")
                R[i, rm.index[c]] += w
        return R

    def hip_row(self, rm: RigidModel) -> np.ndarray:
        """c with δp_hip = c·θ and y1ᵃ = c·θ̇, shape (nv,), m/rad."""
        return self.rows(rm, ("hip_velocity",))[0]

    def y2_jacobian(self, rm: RigidModel, names=Y2_NAMES) -> np.ndarray:
        """∂y2ᵃ/∂θ, shape (len(names), nv)."""
        return self.rows(rm, names)


def _vertical_joint_heights(rm: RigidModel, names) -> dict[str, float]:
    data = rm.data()
    pin.forwardKinematics(rm.model, data, pin.neutral(rm.model))
    return {n: float(data.oMi[rm.joint_id[n]].translation[1]) for n in names}


_OUTPUT_MAPS: dict[tuple[int, str], tuple[weakref.ref, OutputMap]] = {}


def output_map(full: RigidModel, domain: str) -> OutputMap:
    """The :class:`OutputMap` of ``domain`` for a full-system model (amputated side = ``full.spec.side``).

    Raises ValidationError unless the subsystem is exactly the prosthesis knee and ankle of that side (the
    outputs are defined for a transfemoral layout: amputee, or a virtual socket in the thigh). The (frozen) map
    is built once per model object and domain and cached against that object only (a weak reference: Model 2
    or any other model gets its own; a collected model drops its entries).
    """
    if domain not in DOMAINS:
        raise ValidationError(f"domain must be one of {', '.join(DOMAINS)}; got {domain!r}")
    key = (id(full), domain)
    hit = _OUTPUT_MAPS.get(key)
    if hit is not None and hit[0]() is full:
        return hit[1]
    om = _output_map(full, domain)
    _OUTPUT_MAPS[key] = (weakref.ref(full, lambda _, k=key: _OUTPUT_MAPS.pop(k, None)), om)
    return om


def _output_map(full: RigidModel, domain: str) -> OutputMap:
    s = full.spec.side
    o = "l" if s == "r" else "r"
    theta_s = tuple(full.spec.group_names("s"))
    if theta_s != (f"knee_{s}", f"ankle_{s}"):
        raise ValidationError(f"the walking outputs need the subsystem to be the knee and ankle of side {s}; "
                              f"model '{full.spec.name}' has θ_s = {theta_s}")
    pros = (f"hip_{s}", f"knee_{s}", f"ankle_{s}")
    intact = (f"hip_{o}", f"knee_{o}", f"ankle_{o}")
    stance, nonstance = (pros, intact) if domain == "pt" else (intact, pros)
    h = _vertical_joint_heights(full, stance)
    return OutputMap(domain=domain, stance=stance, nonstance=nonstance,
                     shank_length=h[stance[1]] - h[stance[2]], thigh_length=h[stance[0]] - h[stance[1]],
                     subsystem=theta_s)


# ---------------------------------------------------------------------------------------------------------------
# Evaluation (θ, θ̇, θ̈ may be (nv,) or (n, nv); results follow)


def delta_p_hip(om: OutputMap, rm: RigidModel, q: np.ndarray) -> np.ndarray:
    """δp_hip(θ), m."""
    return np.asarray(q, float) @ om.hip_row(rm)


def phase_from_state(om: OutputMap, g: DomainGait, rm: RigidModel, q: np.ndarray, v: np.ndarray | None = None,
                     a: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """τ(θ) (eq. 22), τ̇ = ∂τ/∂θ θ̇ and τ̈ = ∂τ/∂θ θ̈ (δp_hip is linear: no velocity term); None where the
    corresponding argument is None. Not clamped."""
    c = om.hip_row(rm) / g.phase_span
    tau = (np.asarray(q, float) @ om.hip_row(rm) - g.p_plus) / g.phase_span
    return (tau, None if v is None else np.asarray(v, float) @ c, None if a is None else np.asarray(a, float) @ c)


def actual_outputs(om: OutputMap, rm: RigidModel, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y1ᵃ, y2ᵃ): forward hip velocity (m/s) and the five angles (rad, shape (..., 5))."""
    return np.asarray(v, float) @ om.hip_row(rm), np.asarray(q, float) @ om.y2_jacobian(rm).T


def desired_outputs(g: DomainGait, phase: PhaseSignal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(y2ᵈ, ẏ2ᵈ, ÿ2ᵈ), each (5,), from 𝒯: ẏ2ᵈ = ∂y2ᵈ/∂τ τ̇, ÿ2ᵈ = ∂²y2ᵈ/∂τ² τ̇² + ∂y2ᵈ/∂τ τ̈ (eq. 23)."""
    y, d1, d2 = bezier_derivatives(g.alpha, phase.tau)
    return y, d1 * phase.tau_dot, d2 * phase.tau_dot ** 2 + d1 * phase.tau_ddot


@dataclass(frozen=True)
class OutputValues:
    """Outputs at one state, for the rows ``names`` (a subset of :data:`OUTPUT_NAMES`, in that order).

    Attributes
    ----------
    names : tuple of str
    y : ndarray, shape (k,)
        y = yᵃ − yᵈ: m/s for hip_velocity, rad for the others.
    y_dot : ndarray, shape (k,)
        ẏ for the relative-degree-2 rows (rad/s); NaN in the hip_velocity row (ẏ1 needs θ̈).
    y_actual, y_desired : ndarray, shape (k,)
        yᵃ and yᵈ (v_hip for hip_velocity, the Bézier value for the others).
    phase : PhaseSignal
        𝒯 used: the measured one, or (τ, τ̇, τ̈) from the state (τ̈ = 0 unless θ̈ was given).
    """

    names: tuple[str, ...]
    y: np.ndarray
    y_dot: np.ndarray
    y_actual: np.ndarray
    y_desired: np.ndarray
    phase: PhaseSignal


def _rows(rows) -> tuple[tuple[str, ...], list[int]]:
    rows = tuple(rows)
    bad = [r for r in rows if r not in OUTPUT_NAMES]
    if bad or len(set(rows)) != len(rows):
        raise ValidationError(f"output rows must be distinct names from {OUTPUT_NAMES}; got {rows}")
    rows = tuple(sorted(rows, key=OUTPUT_NAMES.index))
    return rows, [Y2_NAMES.index(r) for r in rows if r != "hip_velocity"]


def evaluate_outputs(om: OutputMap, g: DomainGait, rm: RigidModel, q: np.ndarray, v: np.ndarray,
                     phase: PhaseSignal | None = None, a: np.ndarray | None = None,
                     rows=OUTPUT_NAMES) -> OutputValues:
    """y and ẏ at one state for ``rows``. ``phase`` None: τ, τ̇ (and τ̈ if ``a`` is given, else 0) from the
    state; otherwise the measured 𝒯."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    if q.shape != (rm.nv,) or v.shape != (rm.nv,):
        raise ValidationError(f"q and v must have shape ({rm.nv},), got {q.shape}, {v.shape}")
    names, k2 = _rows(rows)
    if phase is None:
        tau, td, tdd = phase_from_state(om, g, rm, q, v, a)
        phase = PhaseSignal(float(tau), float(td), 0.0 if tdd is None else float(tdd))
    y2d, dy2d, _ = desired_outputs(g, phase)
    ya, yd, ydot = [], [], []
    if "hip_velocity" in names:
        ya.append(float(v @ om.hip_row(rm)))
        yd.append(g.v_hip)
        ydot.append(np.nan)
    y2n = tuple(Y2_NAMES[i] for i in k2)
    if y2n:
        J2 = om.y2_jacobian(rm, y2n)
        ya += list(J2 @ q)
        yd += list(y2d[k2])
        ydot += list(J2 @ v - dy2d[k2])
    ya, yd = np.array(ya), np.array(yd)
    return OutputValues(names=names, y=ya - yd, y_dot=np.array(ydot), y_actual=ya, y_desired=yd, phase=phase)


@dataclass(frozen=True)
class OutputDynamics:
    """[ẏ1; ÿ2] = K θ̈ + b + b_tau (τ̈ − τ̈₀) for the rows ``values.names``, and μ, at one state.

    Phase from the state (``measured`` False): τ̈ = ∂τ/∂θ θ̈ is folded into K (row of output i:
    ∂y2ᵃ_i/∂θ − ∂y2ᵈ_i/∂τ · ∂τ/∂θ) and ``b_tau`` is zero. Measured 𝒯: K holds the actual outputs' Jacobians
    only, ÿ2ᵈ enters b at the measured τ̈₀, and ``b_tau = −∂y2ᵈ/∂τ`` (0 for hip_velocity) is its sensitivity to
    τ̈, for closing the τ̈–u loop (docs/THEORY.md §Algebraic loop).

    Attributes
    ----------
    K : ndarray, shape (k, nv)
    b : ndarray, shape (k,)
        m/s² (hip_velocity) and rad/s².
    b_tau : ndarray, shape (k,)
        ∂b/∂τ̈.
    mu : ndarray, shape (k,)
        μ = −[ε y1; 2ε ẏ2 + ε² y2] (eq. 8, docs/NOTATION.md §Conventions).
    values : OutputValues
    measured : bool
    """

    K: np.ndarray
    b: np.ndarray
    b_tau: np.ndarray
    mu: np.ndarray
    values: OutputValues
    measured: bool


def output_dynamics(om: OutputMap, g: DomainGait, rm: RigidModel, q: np.ndarray, v: np.ndarray, eps: float,
                    phase: PhaseSignal | None = None, rows=OUTPUT_NAMES) -> OutputDynamics:
    """The affine map from θ̈ to the outputs' highest derivatives for ``rows`` (default all six).

    ``phase`` None: τ from the state (its θ̈-dependence folded into K); else 𝒯 measured. For relative degree 2,
    ÿ2 = J_y θ̈ + J̇_y θ̇ − ÿ2ᵈ with J̇_y θ̇ = 0 (constant Jacobians); for y1, ẏ1 = ∂y1ᵃ/∂θ̇ θ̈ (y1ᵃ is linear in θ̇
    with constant coefficients, so ∂y1ᵃ/∂θ θ̇ = 0 too).
    """
    vals = evaluate_outputs(om, g, rm, q, v, phase, rows=rows)
    names, k2 = _rows(rows)
    T = vals.phase
    _, d1, d2 = bezier_derivatives(g.alpha, T.tau)
    K = om.rows(rm, names)
    b = np.zeros(len(names))
    b_tau = np.zeros(len(names))
    off = 1 if "hip_velocity" in names else 0
    if k2:
        if phase is None:
            dtau = om.hip_row(rm) / g.phase_span  # ∂τ/∂θ: needs the stance knee and ankle in rm
            K[off:] -= np.outer(d1[k2], dtau)
            b[off:] = -d2[k2] * T.tau_dot ** 2
        else:
            b[off:] = -(d2[k2] * T.tau_dot ** 2 + d1[k2] * T.tau_ddot)
            b_tau[off:] = -d1[k2]
    mu = np.empty(len(names))
    if off:
        mu[0] = -eps * vals.y[0]
    mu[off:] = -(2.0 * eps * vals.y_dot[off:] + eps ** 2 * vals.y[off:])
    return OutputDynamics(K=K, b=b, b_tau=b_tau, mu=mu, values=vals, measured=phase is not None)
