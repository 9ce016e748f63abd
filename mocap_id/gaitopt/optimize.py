"""Gait optimization on the zero-dynamics manifold (issue 6; paper Sec. IV-B "Partial Hybrid Zero Dynamics").

**Method** (docs/GAIT_OPTIMIZATION.md says why this and not collocation). The flat-foot domains are fully
actuated, so on the surface where the outputs are zero the whole motion — configuration, velocity,
acceleration, torques, ground reaction, socket wrench — is a function of the phase
(:func:`mocap_id.control.manifold.manifold_trajectory`). The decision variables are the gait parameters
themselves; the constraints are evaluated on a phase grid; no state or time variables are needed and there is
no transcription error: the closed-loop simulation of a hybrid-invariant gait *is* the evaluated trajectory.

Decision variables (64 at degree 6): α_pt (5 × (M+1)), δp⁺_pt, δp⁻_pt, v_hip,pt; α_pw columns 2…M and δp⁻_pw.
The remaining pw parameters are not free — they make the pt → pw impact land on pw's zero-dynamics surface:
α_pw[:, 0] and δp⁺_pw are the pw outputs at q⁻ (q⁺ = q⁻), v_hip,pw is the post-impact δṗ_hip, and α_pw[:, 1]
gives the post-impact ẏ2 (ẏ2 = M(α₁ − α₀)τ̇ at τ = 0). So pt → pw is hybrid invariant by construction, for
y2 (PHZD: Δ(S ∩ PZ) ⊆ PZ) and for y1 too (the hip-velocity target is the post-impact value, so the closed
loop starts on the designed orbit and needs no transient).

Equality constraints: the pw → pt impact lands on pt's surface (its y2, δp, ẏ2 and y1 equal pt's start: this
is also the two-step periodicity), both touchdowns flat and on the ground (heel and toe at height 0), and an
optional speed or step-length target.

Inequality constraints, at every grid phase of both domains: stance normal force ≥ a minimum, friction cone,
centre of pressure inside the sole (sole geometry from the foot and prosthesis definitions), joint torque,
range and velocity limits, swing-foot clearance, optional socket-wrench bounds; and at the impacts: downward
touchdown velocity, trailing-foot lift-off, impulse pushing, inside the friction cone and centred in the new
sole. Every constraint is a *margin* g ≥ 0 divided by its own stated scale (:class:`ConstraintGroup`), so
``max_violation`` compares like with like. The optimizer designs to the limits minus small stated margins
(:class:`GaitLimits`), so that the re-simulation, checked at every integrator output sample against the
limits themselves, keeps them between grid phases too.

Cost: mean squared torque normalized by each joint's limit, or the mechanical cost of transport; optionally
plus the mean squared distance of the outputs to a reference gait (e.g. the one fitted to a real trial).

Solver: scipy SLSQP with forward-difference Jacobians of the whole constraint vector at once (one evaluation
costs ~5 ms). Phase 1 minimizes an elastic slack s ≥ 0 on every inequality (g + s ≥ 0) from the start gait;
if s cannot reach 0 the request is **infeasible** and the constraints at the elastic bound are named. Phase 2
minimizes the cost from the feasible point.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from mocap_id.control.bezier import bezier
from mocap_id.control.fit import foot_pitch_coefficients
from mocap_id.control.gait import DomainGait, Gait
from mocap_id.control.manifold import ManifoldTrajectory, manifold_trajectory
from mocap_id.control.outputs import output_map
from mocap_id.errors import ValidationError
from mocap_id.gaitopt.batched import constraint_vectors
from mocap_id.model.build import SystemModels
from mocap_id.simulate.domains import domain as sim_domain
from mocap_id.simulate.impact import ImpactResult, impact_map

#: Feasibility tolerance on the normalized constraints (issue 6: max_violation ≤ 1e-6).
FEASIBILITY_TOL = 1e-6
#: Smallest phase span and hip speed the evaluation accepts (m, m/s); the constraints keep the solution far above.
_MIN_SPAN, _MIN_SPEED = 1e-3, 1e-3


@dataclass(frozen=True)
class GaitLimits:
    """What a valid gait must respect. Limits are the physical ones; ``*_margin`` are what the optimizer keeps in
    reserve at its grid phases so that the continuous motion between them stays within the limits.

    Attributes
    ----------
    prosthesis_torque_Nm : float
        |u| of the prosthesis joints (AMPRO3: 120 N·m, docs/THEORY.md §Prosthesis parameters).
    human_torque_Nm : float
        |u| of the human joints. Default 150 N·m ≈ 2.3 N·m/kg for the default subject, above the ~1.6 N·m/kg
        peak ankle moment of normal walking (Winter 2009): a bound on nonsense, not a model of muscle.
    prosthesis_knee_deg, prosthesis_ankle_deg : (lo, hi)
        Prosthesis ranges (issue 6: knee 0–74°, ankle ±40°).
    human_hip_deg, human_knee_deg, human_ankle_deg : (lo, hi)
        Human joint ranges (docs/NOTATION.md signs): generous bounds of normal gait (hip −30…80°, knee 0…110°,
        ankle ±30°); the knee's 0 forbids hyperextension, which a derived stance knee would otherwise use.
    velocity_rad_s : float
        |θ̇| of every joint (issue 6: 5 rad/s).
    mu : float
        Friction coefficient (docs/FORMATS.md §Defaults: 0.6).
    min_normal_force_N : float
        Stance normal force floor (N). Default 50 N (~8 % of body weight): strictly positive with room.
    min_step_m : float
        Shortest step (swing sole ahead of the stance sole at touchdown), m.
    clearance_m : float
        Swing heel and toe above ``clearance_m · sin²(πτ)`` (m): the full clearance at mid-swing, tapering to
        zero at lift-off and touchdown, so the foot cannot graze the floor between grid phases. A design
        reserve like the ``*_margin`` fields: the dense check and the re-simulation check clearance ≥ 0.
    touchdown_velocity_m_s, liftoff_velocity_m_s : float
        The landing sole moves down at least this fast; the trailing heel and toe move up at least this fast
        just after the impact (m/s) — a crossing, not a graze (docs/THEORY.md §Pitfalls 7).
    socket_axial_N, socket_moment_Nm : float or None
        Optional |F_f| bounds in the socket frame: along the pylon and about +z (the AMPRO3 3D design used
        700 N and 100 N·m).
    torque_margin_Nm, range_margin_deg, velocity_margin_rad_s, cop_margin_m : float
        Reserves kept at the grid phases (see the class text).
    """

    prosthesis_torque_Nm: float = 120.0
    human_torque_Nm: float = 150.0
    prosthesis_knee_deg: tuple[float, float] = (0.0, 74.0)
    prosthesis_ankle_deg: tuple[float, float] = (-40.0, 40.0)
    human_hip_deg: tuple[float, float] = (-30.0, 80.0)
    human_knee_deg: tuple[float, float] = (0.0, 110.0)
    human_ankle_deg: tuple[float, float] = (-30.0, 30.0)
    velocity_rad_s: float = 5.0
    mu: float = 0.6
    min_normal_force_N: float = 50.0
    min_step_m: float = 0.1
    clearance_m: float = 0.02
    touchdown_velocity_m_s: float = 0.05
    liftoff_velocity_m_s: float = 0.0
    socket_axial_N: float | None = None
    socket_moment_Nm: float | None = None
    torque_margin_Nm: float = 2.0
    range_margin_deg: float = 0.5
    velocity_margin_rad_s: float = 0.1
    cop_margin_m: float = 0.005

    def __post_init__(self) -> None:
        for k in ("prosthesis_torque_Nm", "human_torque_Nm", "velocity_rad_s", "mu"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValidationError(f"gait limit {k} must be a positive number, got {v!r}")
        for k in ("prosthesis_knee_deg", "prosthesis_ankle_deg", "human_hip_deg", "human_knee_deg",
                  "human_ankle_deg"):
            lo, hi = getattr(self, k)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValidationError(f"gait limit {k} must be (lo, hi) with lo < hi, got {(lo, hi)!r}")
        for k in ("min_normal_force_N", "min_step_m", "clearance_m", "touchdown_velocity_m_s",
                  "liftoff_velocity_m_s", "torque_margin_Nm", "range_margin_deg", "velocity_margin_rad_s",
                  "cop_margin_m"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValidationError(f"gait limit {k} must be a number >= 0, got {v!r}")
        for k in ("socket_axial_N", "socket_moment_Nm"):
            v = getattr(self, k)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValidationError(f"gait limit {k} must be a positive number or None, got {v!r}")

    def torque_limit(self, name: str, prosthesis: tuple[str, ...]) -> float:
        """|u| bound of joint ``name``, N·m (the prosthesis one if ``name`` is in ``prosthesis``)."""
        return self.prosthesis_torque_Nm if name in prosthesis else self.human_torque_Nm

    def range_deg(self, name: str, prosthesis: tuple[str, ...]) -> tuple[float, float]:
        """(lo, hi) range of joint ``name``, degrees (the prosthesis one if ``name`` is in ``prosthesis``)."""
        joint = name.split("_")[0]
        if name in prosthesis:
            return self.prosthesis_knee_deg if joint == "knee" else self.prosthesis_ankle_deg
        return {"hip": self.human_hip_deg, "knee": self.human_knee_deg, "ankle": self.human_ankle_deg}[joint]

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready) of the limits (ranges as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    def physical(self) -> "GaitLimits":
        """These limits without the design reserves (the margins and the sin² clearance profile): what the dense
        check and the re-simulation hold a gait to."""
        return replace(self, torque_margin_Nm=0.0, range_margin_deg=0.0, velocity_margin_rad_s=0.0,
                       cop_margin_m=0.0, clearance_m=0.0)


@dataclass(frozen=True)
class GaitRequest:
    """What to optimize for.

    Attributes
    ----------
    speed_m_s : float or None
        Mean walking speed over the two-step cycle (both step lengths over both durations), m/s.
    step_length_m : float or None
        Mean step length (sole to sole), m. Either, both or neither may be given.
    cost : {"torque", "cot"}
        Mean over the cycle of Σ_j (u_j / limit_j)² / 6, or the mechanical cost of transport
        ∫ Σ_j |u_j θ̇_j| dt / (m g d).
    reference_weight : float
        Weight of the mean squared output distance to ``reference`` (per (0.1 rad)²); 0 to ignore.
    grid : int
        Phase points per domain (τ = 0 … 1, uniform).
    max_iter : int
        SLSQP iterations per phase.
    """

    speed_m_s: float | None = None
    step_length_m: float | None = None
    cost: str = "torque"
    reference_weight: float = 0.1
    grid: int = 31
    max_iter: int = 300

    def __post_init__(self) -> None:
        for k in ("speed_m_s", "step_length_m"):
            v = getattr(self, k)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValidationError(f"gait request {k} must be a positive number, got {v!r}")
        if self.cost not in ("torque", "cot"):
            raise ValidationError(f"gait cost must be 'torque' or 'cot', got {self.cost!r}")
        if not (math.isfinite(self.reference_weight) and self.reference_weight >= 0):
            raise ValidationError(f"reference_weight must be >= 0, got {self.reference_weight!r}")
        if not (isinstance(self.grid, int) and self.grid >= 5):
            raise ValidationError(f"grid must be an integer >= 5 phase points, got {self.grid!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValidationError(f"max_iter must be a positive integer, got {self.max_iter!r}")


@dataclass(frozen=True)
class ConstraintGroup:
    """One kind of constraint and how well it holds.

    Attributes
    ----------
    name : str
        e.g. ``"pt.cop_toe"``, ``"pw.torque.knee_l"``, ``"impact_pw_pt.periodicity"``.
    kind : {"eq", "ineq"}
    scale : float
        The unit the margins are divided by (in ``unit``).
    unit : str
    worst : float
        Normalized: for "ineq" the smallest margin g/scale (< 0 = violated); for "eq" the largest |h|/scale.
    where : str
        Domain and phase (or impact) of the worst value.
    """

    name: str
    kind: str
    scale: float
    unit: str
    worst: float
    where: str

    @property
    def violation(self) -> float:
        """≥ 0: how far (normalized) the group is from holding."""
        return max(0.0, -self.worst) if self.kind == "ineq" else abs(self.worst)

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready), ``violation`` included."""
        return {"name": self.name, "kind": self.kind, "scale": self.scale, "unit": self.unit,
                "worst": self.worst, "violation": self.violation, "where": self.where}


@dataclass
class _Block:
    name: str
    kind: str
    values: np.ndarray  # normalized
    scale: float
    unit: str
    where: list[str]
    phase: np.ndarray  # τ of each value for constraints on the phase grid, else NaN


@dataclass(frozen=True)
class Evaluation:
    """A gait evaluated on its manifold: trajectories, impacts, constraints, cost and cycle figures."""

    gait: Gait
    trajectories: dict[str, ManifoldTrajectory]
    impacts: dict[str, ImpactResult]
    blocks: tuple
    cost: float
    speed_m_s: float
    step_lengths_m: dict[str, float]
    durations_s: dict[str, float]

    def eq(self) -> np.ndarray:
        """Equality constraint values of every group, normalized (0 where they hold)."""
        return np.concatenate([b.values for b in self.blocks if b.kind == "eq"])

    def ineq(self) -> np.ndarray:
        """Inequality margins of every group, normalized (≥ 0 where they hold)."""
        return np.concatenate([b.values for b in self.blocks if b.kind == "ineq"])

    def groups(self) -> list[ConstraintGroup]:
        """One :class:`ConstraintGroup` per constraint kind: its worst value and where."""
        out = []
        for b in self.blocks:
            if b.kind == "eq":
                k = int(np.argmax(np.abs(b.values)))
                worst = float(np.abs(b.values[k]))
            else:
                k = int(np.argmin(b.values))
                worst = float(b.values[k])
            out.append(ConstraintGroup(b.name, b.kind, b.scale, b.unit, worst, b.where[k]))
        return out

    @property
    def max_violation(self) -> float:
        """Largest normalized violation over the groups (0 when every constraint holds)."""
        return max((g.violation for g in self.groups()), default=0.0)


@dataclass(frozen=True)
class GaitOptimization:
    """Outcome of :func:`optimize_gait`.

    Attributes
    ----------
    gait : Gait
        The optimized gait (when ``feasible``), else the phase-1 point closest to feasibility.
    feasible : bool
    status : str
        ``"optimal"``, ``"feasible"`` (constraints hold, cost not converged) or ``"infeasible"``.
    message : str
        Plain-language outcome; for an infeasible request, which constraints bind.
    binding : tuple of str
        Constraint groups at their bound (margin ≤ 1e-4 of scale) — for infeasible requests, those at the
        elastic bound: the ones that cannot all be met.
    constraints : tuple of ConstraintGroup
    evaluation : Evaluation
    iterations : int
        SLSQP iterations, both phases.
    evaluations : int
        Gait evaluations (the finite-difference Jacobians included).
    seconds : float
    limits : GaitLimits
    request : GaitRequest
    elastic_slack : float
        Phase 1's final slack s (normalized units): 0 when feasible.
    design_grid : ndarray
        The phase grid the constraints were imposed on (refined where the dense check found violations).

    ``evaluation`` and ``constraints`` are the dense check: :data:`DENSE_GRID` phases per domain at the physical
    limits (no design margins), so ``max_violation`` and every group's ``worst`` margin describe the continuous
    motion, not only the grid.
    """

    gait: Gait
    feasible: bool
    status: str
    message: str
    binding: tuple[str, ...]
    constraints: tuple[ConstraintGroup, ...]
    evaluation: Evaluation
    iterations: int
    evaluations: int
    seconds: float
    limits: GaitLimits
    request: GaitRequest
    elastic_slack: float
    design_grid: np.ndarray

    @property
    def max_violation(self) -> float:
        """Largest normalized constraint violation of ``evaluation``."""
        return self.evaluation.max_violation

    def report(self) -> dict:
        """Plain dict: status, figures of the cycle, every constraint group."""
        e = self.evaluation
        return {"status": self.status, "feasible": self.feasible, "message": self.message,
                "binding": list(self.binding), "max_violation": self.max_violation,
                "elastic_slack": self.elastic_slack, "cost": e.cost, "cost_kind": self.request.cost,
                "speed_m_s": e.speed_m_s, "step_length_m": e.step_lengths_m, "duration_s": e.durations_s,
                "iterations": self.iterations, "evaluations": self.evaluations, "seconds": self.seconds,
                "limits": self.limits.to_dict(),
                "request": {k: v for k, v in self.request.__dict__.items()},
                "constraints": [g.to_dict() for g in self.constraints]}


class _Problem:
    """Parameter vector ↔ gait, and the constraint/cost evaluation of one gait."""

    def __init__(self, models: SystemModels, start: Gait, limits: GaitLimits, request: GaitRequest,
                 reference: Gait | None, tau: np.ndarray | None = None):
        self.models, self.limits, self.request = models, limits, request
        full = models.full
        self.full = full
        self.M = start.degree
        self.eps = start.eps
        self.om = {d: output_map(full, d) for d in ("pt", "pw")}
        self.hip = {d: self.om[d].hip_row(full) for d in ("pt", "pw")}
        self.J2 = {d: self.om[d].y2_jacobian(full) for d in ("pt", "pw")}
        self.dom = {d: sim_domain(models, d) for d in ("pt", "pw")}
        self.pitch = {d: foot_pitch_coefficients(full, self.dom[d].stance_side) for d in ("pt", "pw")}
        self.set_grid(design_grid(request.grid) if tau is None else tau)
        self.reference = reference
        self.pros = tuple(full.spec.group_names("s"))
        self.act = tuple(full.names[i] for i in full.actuated)
        self.weight = float(pin.computeTotalMass(full.model)) * full.spec.gravity  # body weight, N
        self.x0 = self.pack(start)
        self.n_eval = 0

    def set_grid(self, tau: np.ndarray) -> None:
        """Phase grid (sorted, from 0 to 1) and its trapezoid weights."""
        tau = np.unique(np.clip(np.asarray(tau, float), 0.0, 1.0))
        if tau[0] != 0.0 or tau[-1] != 1.0:
            raise ValidationError("the phase grid must include 0 and 1")
        self.tau = tau
        h = np.diff(tau)
        self.w_tau = np.concatenate([[0.0], h]) / 2 + np.concatenate([h, [0.0]]) / 2

    # ---- parameters --------------------------------------------------------------------------------------
    def pack(self, g: Gait) -> np.ndarray:
        return np.concatenate([g.pt.alpha.ravel(), [g.pt.p_plus, g.pt.p_minus, g.pt.v_hip],
                               g.pw.alpha[:, 2:].ravel(), [g.pw.p_minus]])

    def _split(self, x: np.ndarray):
        M1 = self.M + 1
        k = 5 * M1
        a_pt = x[:k].reshape(5, M1)
        pp, pm, v = x[k:k + 3]
        a_pw_rest = x[k + 3:k + 3 + 5 * (M1 - 2)].reshape(5, M1 - 2)
        pm_pw = x[-1]
        return a_pt, pp, pm, v, a_pw_rest, pm_pw

    def _domain_gait(self, alpha, v, pp, pm) -> DomainGait:
        return DomainGait(alpha=alpha, v_hip=max(v, _MIN_SPEED), p_plus=pp, p_minus=max(pm, pp + _MIN_SPAN))

    def _pw_start(self, q_minus: np.ndarray, v_plus: np.ndarray, pm_pw: float, a_rest: np.ndarray):
        """pw's first two Bézier columns, δp⁺ and v_hip from the pt → pw impact (hybrid invariance)."""
        a0 = self.J2["pw"] @ q_minus
        pp = float(self.hip["pw"] @ q_minus)
        v = float(self.hip["pw"] @ v_plus)
        span = max(pm_pw - pp, _MIN_SPAN)
        a1 = a0 + (self.J2["pw"] @ v_plus) * span / (self.M * max(v, _MIN_SPEED))
        return np.column_stack([a0, a1, a_rest]), v, pp

    # ---- evaluation --------------------------------------------------------------------------------------
    def evaluate(self, x: np.ndarray) -> Evaluation:
        self.n_eval += 1
        a_pt, pp, pm, v_pt, a_pw_rest, pm_pw = self._split(np.asarray(x, float))
        g_pt = self._domain_gait(a_pt, v_pt, pp, pm)
        tr_pt = manifold_trajectory(self.models, g_pt, "pt", self.tau, pitch_coefficients=self.pitch["pt"])
        imp1 = impact_map(self.models, self.dom["pw"], tr_pt.q[-1], tr_pt.v[-1])
        a_pw, v_pw, pp_pw = self._pw_start(tr_pt.q[-1], imp1.v_plus, pm_pw, a_pw_rest)
        g_pw = self._domain_gait(a_pw, v_pw, pp_pw, pm_pw)
        tr_pw = manifold_trajectory(self.models, g_pw, "pw", self.tau, pitch_coefficients=self.pitch["pw"])
        imp2 = impact_map(self.models, self.dom["pt"], tr_pw.q[-1], tr_pw.v[-1])
        return self._assemble(a_pt, pp, pm, v_pt, pm_pw, g_pt, tr_pt, imp1, g_pw, v_pw, pp_pw, tr_pw, imp2)

    def _assemble(self, a_pt, pp, pm, v_pt, pm_pw, g_pt, tr_pt, imp1, g_pw, v_pw, pp_pw, tr_pw,
                  imp2) -> Evaluation:
        # the same blocks, unlabelled and for many gaits at once: mocap_id.gaitopt.batched (keep them in step)
        gait = Gait(pt=g_pt, pw=g_pw, degree=self.M, eps=self.eps)
        trs = {"pt": tr_pt, "pw": tr_pw}
        imps = {"pt_pw": imp1, "pw_pt": imp2}
        blocks: list[_Block] = []
        L = self.limits
        W = self.weight

        def add(name, kind, values, scale, unit, where, phase=None):
            values = np.atleast_1d(np.asarray(values, float)) / scale
            where = list(where) if not isinstance(where, str) else [where] * values.size
            ph = np.full(values.size, np.nan) if phase is None else np.resize(np.asarray(phase, float), values.size)
            blocks.append(_Block(name, kind, values, scale, unit, where, ph))

        # periodicity / hybrid invariance of the pw -> pt impact (pt -> pw holds by construction)
        qm, vp = tr_pw.q[-1], imp2.v_plus
        span_pt = g_pt.phase_span
        add("impact_pw_pt.y2", "eq", self.J2["pt"] @ qm - a_pt[:, 0], 1.0, "rad", "pw→pt impact")
        add("impact_pw_pt.phase", "eq", self.hip["pt"] @ qm - pp, 1.0, "m", "pw→pt impact")
        add("impact_pw_pt.y2_dot", "eq", self.J2["pt"] @ vp - self.M * (a_pt[:, 1] - a_pt[:, 0]) * v_pt / span_pt,
            1.0, "rad/s", "pw→pt impact")
        add("impact_pw_pt.hip_velocity", "eq", self.hip["pt"] @ vp - v_pt, 1.0, "m/s", "pw→pt impact")
        for d, tr in trs.items():
            add(f"{d}.touchdown_flat", "eq", tr.swing_points[-1, :, 1], 0.01, "m", f"{d} τ=1 (heel, toe)")
        steps = {d: float(tr.swing_sole[-1, 0] - 0.0) for d, tr in trs.items()}
        durs = {d: trs[d].time[-1] for d in trs}
        speed = (steps["pt"] + steps["pw"]) / (durs["pt"] + durs["pw"])
        rq = self.request
        if rq.speed_m_s is not None:
            add("target.speed", "eq", speed - rq.speed_m_s, 0.01, "m/s", "cycle")
        if rq.step_length_m is not None:
            add("target.step_length", "eq", 0.5 * (steps["pt"] + steps["pw"]) - rq.step_length_m, 0.01, "m",
                "cycle")
        # phase and speed sanity (the derived pw values are free to go wrong)
        for d, g, vv in (("pt", g_pt, v_pt), ("pw", g_pw, v_pw)):
            add(f"{d}.phase_span", "ineq", (g.p_minus - g.p_plus if d == "pt" else pm_pw - pp_pw) - 0.05, 0.1, "m",
                d)
            add(f"{d}.hip_speed", "ineq", vv - 0.1, 0.1, "m/s", d)
        mu = L.mu
        for d, tr in trs.items():
            where = [f"{d} τ={t:.3f}" for t in tr.tau]
            Fx, Fy, Ms = tr.ground_sole.T
            add(f"{d}.normal_force", "ineq", Fy - L.min_normal_force_N, W, "N (body weight)", where, tr.tau)
            add(f"{d}.friction", "ineq", np.concatenate([mu * Fy - Fx, mu * Fy + Fx]), W, "N (body weight)",
                where + where, tr.tau)
            foot = float(tr.toe_x[0] - tr.heel_x[0])
            m = L.cop_margin_m
            add(f"{d}.cop_heel", "ineq", (0.0 - tr.heel_x - m) * Fy + Ms, W * foot, "N·m (weight × foot)", where,
                tr.tau)
            add(f"{d}.cop_toe", "ineq", (tr.toe_x - m - 0.0) * Fy - Ms, W * foot, "N·m (weight × foot)", where,
                tr.tau)
            u = tr.u
            for j, name in enumerate(self.act):
                lim = L.torque_limit(name, self.pros) - L.torque_margin_Nm
                add(f"{d}.torque.{name}", "ineq", np.concatenate([lim - u[:, j], lim + u[:, j]]),
                    L.torque_limit(name, self.pros), "N·m", where + where, tr.tau)
                lo, hi = np.radians(L.range_deg(name, self.pros))
                mr = math.radians(L.range_margin_deg)
                qi = tr.q[:, self.full.index[name]]
                add(f"{d}.range.{name}", "ineq", np.concatenate([qi - lo - mr, hi - mr - qi]), 1.0, "rad",
                    where + where, tr.tau)
                vi = tr.v[:, self.full.index[name]]
                vl = L.velocity_rad_s - L.velocity_margin_rad_s
                add(f"{d}.velocity.{name}", "ineq", np.concatenate([vl - vi, vl + vi]), L.velocity_rad_s, "rad/s",
                    where + where, tr.tau)
            inner = slice(1, -1)
            need = L.clearance_m * np.sin(np.pi * tr.tau[inner]) ** 2
            h = tr.swing_points[inner, :, 1]
            add(f"{d}.clearance", "ineq", (h - need[:, None]).ravel(), 0.01, "m",
                [w for w in where[inner] for _ in range(2)], np.repeat(tr.tau[inner], 2))
            add(f"{d}.liftoff", "ineq", tr.swing_point_velocity[0, :, 1] - L.liftoff_velocity_m_s, 0.1, "m/s",
                f"{d} τ=0 (heel, toe)")
            add(f"{d}.touchdown_velocity", "ineq", -tr.swing_point_velocity[-1, :, 1] - L.touchdown_velocity_m_s,
                0.1, "m/s", f"{d} τ=1 (heel, toe)")
            add(f"{d}.step_length", "ineq", steps[d] - L.min_step_m, 0.1, "m", f"{d} τ=1")
            if L.socket_axial_N is not None:
                Fa = tr.socket_frame[:, 1]
                add(f"{d}.socket_axial", "ineq", np.concatenate([L.socket_axial_N - Fa, L.socket_axial_N + Fa]),
                    L.socket_axial_N, "N", where + where, tr.tau)
            if L.socket_moment_Nm is not None:
                Mz = tr.socket_frame[:, 2]
                add(f"{d}.socket_moment", "ineq", np.concatenate([L.socket_moment_Nm - Mz, L.socket_moment_Nm + Mz]),
                    L.socket_moment_Nm, "N·m", where + where, tr.tau)
        for key, imp, prev in (("pt_pw", imp1, tr_pt), ("pw_pt", imp2, tr_pw)):
            Px, Py, Mz = imp.impulse[:3]
            heel, toe = prev.swing_points[-1, 0, 0], prev.swing_points[-1, 1, 0]
            s = imp.anchor.x
            imp_scale = W * 0.01  # body weight × 10 ms
            m = L.cop_margin_m
            add(f"impact_{key}.impulse_normal", "ineq", Py, imp_scale, "N·s (weight × 10 ms)", f"impact {key}")
            add(f"impact_{key}.impulse_friction", "ineq", [mu * Py - Px, mu * Py + Px], imp_scale,
                "N·s (weight × 10 ms)", f"impact {key}")
            add(f"impact_{key}.impulse_cop", "ineq", [(s - heel - m) * Py + Mz, (toe - m - s) * Py - Mz],
                imp_scale * (toe - heel), "N·m·s", f"impact {key}")
        cost = self._cost(trs, durs, steps, gait)
        return Evaluation(gait=gait, trajectories=trs, impacts=imps, blocks=tuple(blocks), cost=cost,
                          speed_m_s=float(speed), step_lengths_m=steps, durations_s={d: float(t) for d, t in
                                                                                      durs.items()})

    def _cost(self, trs, durs, steps, gait: Gait) -> float:
        L = self.limits
        lim = np.array([L.torque_limit(n, self.pros) for n in self.act])
        total_t = durs["pt"] + durs["pw"]
        c = 0.0
        for d, tr in trs.items():
            dt = durs[d] * self.w_tau
            if self.request.cost == "torque":
                c += float(dt @ np.sum((tr.u / lim) ** 2, axis=1)) / (6.0 * total_t)
            else:
                idx = [self.full.index[n] for n in self.act]
                p = tr.u * tr.v[:, idx]
                c += float(dt @ np.sum(np.sqrt(p * p + 1e-4), axis=1)) / (self.weight * (steps["pt"] + steps["pw"]))
        if self.reference is not None and self.request.reference_weight > 0:
            r = 0.0
            if getattr(self, "_ref_tau", None) is not self.tau:  # the reference outputs on the current grid
                self._ref_tau = self.tau
                self._ref_y = {d: bezier(self.reference.domain(d).alpha, self.tau) for d in ("pt", "pw")}
            for d in ("pt", "pw"):
                diff = bezier(gait.domain(d).alpha, self.tau) - self._ref_y[d]
                r += float(np.mean(diff ** 2)) / 2.0
            c += self.request.reference_weight * r / 0.01
        return c


class _Cache:
    """Evaluations and forward-difference Jacobians of (cost, eq, ineq), computed once per point."""

    def __init__(self, problem: _Problem, slack: bool):
        self.p, self.slack = problem, slack
        self._x = None
        self._val = None
        self._jx = None
        self._jac = None

    def _f(self, z):
        x = z[:-1] if self.slack else z
        e = self.p.evaluate(x)
        return e, self._vector(e, z)

    def _vector(self, e, z):
        s = z[-1] if self.slack else 0.0
        return np.concatenate([[e.cost], e.eq(), e.ineq() + s])

    def value(self, z):
        if self._x is None or not np.array_equal(z, self._x):
            self._x = z.copy()
            self._eval, self._val = self._f(z)
        return self._val

    def jac(self, z):
        if self._jx is None or not np.array_equal(z, self._jx):
            # forward differences, every perturbed point and the base point in one batched evaluation (the
            # base point from the same batched path, so the differences carry no rounding of a second path)
            n_eq = self.value(z).size and self._eval.eq().size
            h = 1e-7 * np.maximum(1.0, np.abs(z))
            Z = np.vstack([z, z + np.diag(h)])
            F = constraint_vectors(self.p, Z[:, :-1] if self.slack else Z)
            if self.slack:
                F[:, 1 + n_eq:] += Z[:, -1:]
            J = (F[1:] - F[0]).T / h
            self._jx, self._jac = z.copy(), J
        return self._jac


def design_grid(n: int) -> np.ndarray:
    """n phases from 0 to 1, half uniform and half cosine-spaced: denser at the impacts, where torques and
    ground reactions change fastest."""
    k = np.arange(n) / (n - 1)
    return 0.5 * k + 0.25 * (1.0 - np.cos(np.pi * k))


#: Phases of the dense check after optimization (every grid constraint, at the limits without design margins).
DENSE_GRID = 801
#: Grid refinement rounds: add the worst dense-check phases to the design grid and re-optimize.
MAX_REFINEMENTS = 4


def _violated_phases(ev: Evaluation, per_domain: int = 6) -> np.ndarray:
    """Phases of the worst violations of the grid constraints (local minima below 0), a few per domain."""
    out = []
    for d in ("pt", "pw"):
        vals = [(b.values, b.phase) for b in ev.blocks if b.kind == "ineq" and b.name.startswith(d + ".")
                and np.isfinite(b.phase).all()]
        if not vals:
            continue
        v = np.concatenate([a for a, _ in vals])
        ph = np.concatenate([p for _, p in vals])
        bad = v < -FEASIBILITY_TOL
        order = np.argsort(v[bad])
        out.extend(np.unique(np.round(ph[bad][order], 6))[:per_domain].tolist())
    return np.unique(np.array(out, float))


def _binding(ev: Evaluation, level: float) -> tuple[str, ...]:
    return tuple(g.name for g in ev.groups() if (g.kind == "ineq" and g.worst <= level))


def evaluate_design(models: SystemModels, gait: Gait, limits: GaitLimits | None = None,
                    request: GaitRequest | None = None, *, exact: bool = True, phases: int = DENSE_GRID) -> Evaluation:
    """Evaluate a gait's constraints on its manifold without optimizing, at ``phases`` uniform phases per domain
    and (``exact``) at the physical limits without design margins. pw's start is re-derived from the pt → pw
    impact, as the optimizer does: a gait not designed that way is judged as the closed loop would run it."""
    limits = limits or GaitLimits()
    if exact:
        limits = limits.physical()
    p = _Problem(models, gait, limits, request or GaitRequest(), None, np.linspace(0.0, 1.0, phases))
    return p.evaluate(p.x0)


def optimize_gait(models: SystemModels, start: Gait, *, limits: GaitLimits | None = None,
                  request: GaitRequest | None = None, reference: Gait | None = None,
                  progress=None) -> GaitOptimization:
    """Design a physically valid two-domain gait for ``models`` starting from ``start`` (e.g. the data fit).

    Parameters
    ----------
    models : SystemModels
    start : Gait
        Starting point (its degree and ε are kept). Need not be feasible.
    limits : GaitLimits, optional
    request : GaitRequest, optional
        Default: no speed or step-length target, torque cost, reference weight 0.1.
    reference : Gait, optional
        The human-like reference for the distance cost (default: ``start``).
    progress : callable(phase: str, iteration: int, value: float), optional
        Called once per SLSQP iteration.

    Returns
    -------
    GaitOptimization
    """
    limits = limits or GaitLimits()
    request = request or GaitRequest()
    t0 = time.perf_counter()
    prob = _Problem(models, start, limits, request, start if reference is None else reference)
    n_eq = prob.evaluate(prob.x0).eq().size
    iters = 0

    # ---- phase 1: elastic feasibility --------------------------------------------------------------------
    counter = {"n": 0}

    def cb(phase, cache):
        def f(zk):
            counter["n"] += 1
            if progress is not None:
                progress(phase, counter["n"], float(zk[-1]) if phase == "feasibility" else float(cache.value(zk)[0]))
        return f

    def elastic(x_start: np.ndarray, maxiter: int):
        """min s subject to the equalities and g + s ≥ 0, s ≥ 0, from ``x_start`` on the current grid."""
        c1 = _Cache(prob, slack=True)
        s0 = max(0.0, -float(np.min(prob.evaluate(x_start).ineq()))) + 1e-3
        r = minimize(lambda z: z[-1], np.append(x_start, s0), jac=lambda z: np.eye(1, z.size, z.size - 1)[0],
                     method="SLSQP", bounds=[(None, None)] * x_start.size + [(0.0, None)],
                     constraints=[{"type": "eq", "fun": lambda z: c1.value(z)[1:1 + n_eq],
                                   "jac": lambda z: c1.jac(z)[1:1 + n_eq]},
                                  {"type": "ineq", "fun": lambda z: c1.value(z)[1 + n_eq:],
                                   "jac": lambda z: c1.jac(z)[1 + n_eq:]}],
                     options={"maxiter": maxiter, "ftol": 1e-12}, callback=cb("feasibility", c1))
        return r.x[:-1], float(r.x[-1]), int(r.nit)

    x1, slack, nit = elastic(prob.x0, request.max_iter)
    iters += nit
    ev1 = prob.evaluate(x1)
    if ev1.max_violation > FEASIBILITY_TOL:
        worst = sorted(ev1.groups(), key=lambda g: -g.violation)
        bind = tuple(g.name for g in worst if g.violation >= max(0.5 * ev1.max_violation, FEASIBILITY_TOL))
        shown = ", ".join(f"{g.name} ({g.violation:.2g})" for g in worst[:6] if g.name in bind)
        more = f" and {len(bind) - 6} more" if len(bind) > 6 else ""
        msg = (f"no gait met every constraint: the closest one found violates {len(bind)} constraint group(s) by "
               f"up to {ev1.max_violation:.3g} of their scales — worst: {shown}{more}")
        return GaitOptimization(gait=ev1.gait, feasible=False, status="infeasible", message=msg, binding=bind,
                          constraints=tuple(ev1.groups()), evaluation=ev1, iterations=iters,
                          evaluations=prob.n_eval, seconds=time.perf_counter() - t0, limits=limits,
                          request=request, elastic_slack=slack, design_grid=prob.tau.copy())

    # ---- phase 2: cost, with the grid refined where a dense check at the physical limits fails --------------
    dense = _Problem(models, start, limits.physical(), request, None, np.linspace(0.0, 1.0, DENSE_GRID))
    x, ev2, r2, status, msg = x1, ev1, None, "feasible", "feasible gait found"
    for _round in range(MAX_REFINEMENTS + 1):
        if _round > 0:  # the new grid phases may be violated: regain feasibility first (a few iterations)
            xr, _s, nit = elastic(x, max(20, request.max_iter // 4))
            iters += nit
            if prob.evaluate(xr).max_violation > FEASIBILITY_TOL:
                msg += "; the refined grid could not be made feasible"
                break
            x = xr
        c2 = _Cache(prob, slack=False)
        r2 = minimize(lambda x: c2.value(x)[0], x, jac=lambda x: c2.jac(x)[0], method="SLSQP",
                      constraints=[{"type": "eq", "fun": lambda x: c2.value(x)[1:1 + n_eq],
                                    "jac": lambda x: c2.jac(x)[1:1 + n_eq]},
                                   {"type": "ineq", "fun": lambda x: c2.value(x)[1 + n_eq:],
                                    "jac": lambda x: c2.jac(x)[1 + n_eq:]}],
                      options={"maxiter": request.max_iter if _round == 0 else max(20, request.max_iter // 4),
                               "ftol": 1e-7}, callback=cb("cost", c2))
        iters += int(r2.nit)
        ev_try = prob.evaluate(r2.x)
        if ev_try.max_violation > FEASIBILITY_TOL:  # SLSQP ended outside the constraints: keep the feasible x
            ev2 = prob.evaluate(x)
            status = "feasible"
            msg = f"feasible gait found; the cost phase ended outside the constraints ({r2.message})"
        else:
            x, ev2 = r2.x, ev_try
            status = "optimal" if r2.success else "feasible"
            msg = "optimal gait found" if r2.success else f"feasible gait found; cost not converged ({r2.message})"
        check = dense.evaluate(x)
        extra = _violated_phases(check)
        if extra.size == 0:
            break
        prob.set_grid(np.concatenate([prob.tau, extra]))
    check = dense.evaluate(x)
    if check.max_violation > FEASIBILITY_TOL:
        status = "feasible" if status == "optimal" else status
        msg += (f"; between grid phases the dense check still exceeds a limit by {check.max_violation:.3g} "
                f"(normalized) after {MAX_REFINEMENTS} refinements")
    bind = _binding(check, 1e-4)
    gait = Gait(pt=ev2.gait.pt, pw=ev2.gait.pw, degree=start.degree, eps=start.eps,
                notes=f"optimized on the zero-dynamics manifold (mocap_id.gaitopt, {status}) from: "
                      f"{start.notes or 'a start gait'}")
    return GaitOptimization(gait=gait, feasible=True, status=status, message=msg, binding=bind,
                      constraints=tuple(check.groups()), evaluation=check, iterations=iters,
                      evaluations=prob.n_eval + dense.n_eval, seconds=time.perf_counter() - t0, limits=limits,
                      request=request, elastic_slack=slack, design_grid=prob.tau.copy())


def check_simulation(models: SystemModels, sim, limits: GaitLimits | None = None) -> dict:
    """The limits checked at every integrator output sample of a simulated run (issue 6 "re-simulated").

    ``sim`` is a :class:`~mocap_id.simulate.hybrid.SimulationResult`. Every check is a margin divided by the
    same scale the optimizer uses (body weight for forces, weight × foot length for the COP, the limit itself
    for torques and velocities, 1 rad for ranges, 0.01 m for clearance), at the physical limits (no design
    margins). Returns ``{"max_violation": v, "smallest_margin": {"name", "value", "where"},
    "groups": {name: worst normalized margin}}``; ``max_violation`` is 0 when every sample holds.
    """
    L = limits or GaitLimits()
    full = models.full
    W = float(pin.computeTotalMass(full.model)) * full.spec.gravity
    pros = tuple(full.spec.group_names("s"))
    act = tuple(full.names[i] for i in full.actuated)
    worst: dict[str, tuple[float, str]] = {}

    def note(name, values, where):
        values = np.asarray(values, float)
        if values.size == 0:
            return
        k = int(np.nanargmin(values))
        v = float(values[k])
        if name not in worst or v < worst[name][0]:
            worst[name] = (v, where(k))

    for s in sim.steps:
        c = s.contact
        d = s.domain.name
        where = (lambda k, s=s, d=d: f"step {s.index} ({d}) t={s.t[k]:.4f} s")
        if c is not None:
            foot = float(np.nanmedian(c.toe_x - c.heel_x))
            note("normal_force", c.normal_force / W, where)
            Fy, Fx = c.normal_force, c.tangential_force
            note("friction", np.minimum(L.mu * Fy - Fx, L.mu * Fy + Fx) / W, where)
            note("cop", np.where(np.isfinite(c.cop_margin), c.cop_margin, -np.inf) * Fy / (W * foot), where)
            # the trailing foot starts and the landing foot ends exactly on the ground: at those two samples
            # only penetration counts (depth within the contact monitor's 1e-6 m tolerance is touching); the
            # margin that says something is the one in between
            ends = (c.clearance[[0, -1]] + c.penetration_tol) / 0.01
            last = c.clearance.size - 1
            note("contact_ends", np.minimum(ends, 0.0), lambda k, w=where, n=last: w(0 if k == 0 else n))
            inner = c.clearance[1:-1] / 0.01
            note("clearance", inner, lambda k, w=where: w(k + 1))
        for j, name in enumerate(act):
            lim = L.torque_limit(name, pros)
            note(f"torque.{name}", (lim - np.abs(s.u[:, j])) / lim, where)
            lo, hi = np.radians(L.range_deg(name, pros))
            qi = s.q[:, full.index[name]]
            note(f"range.{name}", np.minimum(qi - lo, hi - qi), where)
            vi = s.v[:, full.index[name]]
            note(f"velocity.{name}", (L.velocity_rad_s - np.abs(vi)) / L.velocity_rad_s, where)
    groups = {k: v[0] for k, v in worst.items()}
    # "contact_ends" is 0 by construction where it holds (a foot exactly on the ground): not a margin
    ranked = [k for k in worst if k != "contact_ends" or worst[k][0] < 0]
    name = min(ranked, key=lambda k: worst[k][0]) if ranked else None
    return {"max_violation": max(0.0, -min(groups.values())) if groups else 0.0,
            "smallest_margin": ({"name": name, "value": worst[name][0], "where": worst[name][1]} if name else None),
            "groups": groups}
