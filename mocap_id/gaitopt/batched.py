"""The optimizer's constraint vector (cost, equalities, inequalities) of many gaits at once, for the
forward-difference Jacobian (docs/GAIT_OPTIMIZATION.md §Cost and solver).

:meth:`mocap_id.gaitopt.optimize._Problem.evaluate` builds one gait's constraints as labelled blocks (names,
phases, units: what the report shows). A Jacobian needs only the numbers, for ~65 gaits that differ by one
parameter each. Here every block is computed for all of them at once on the stacked manifold trajectories
(:func:`~mocap_id.control.manifold.manifold_trajectories`): same blocks, same order, same normalization —
`tests/test_gaitopt.py` checks the vectors against the labelled path.
"""

from __future__ import annotations

import math

import numpy as np

from mocap_id.control.bezier import bernstein_basis
from mocap_id.control.manifold import manifold_trajectories
from mocap_id.dynamics.constrained import mass_matrix
from mocap_id.simulate.domains import domain_jacobian, sole_pose


def _impacts(p, post, trs):
    """The plastic impact map (:func:`mocap_id.simulate.impact.impact_map`) at the end of every trajectory of
    ``trs``, into domain ``post``, the k KKT systems solved as one stack with one scratch ``pin.Data``.

    Returns (v_plus (k, 12), impulse (k, n_c), anchor x (k,)) — the landed sole x, which is all the constraints
    use of the anchor."""
    rm = p.models.full
    data = rm.data()
    n = rm.nv
    K, R, ax = [], [], []
    for tr in trs:
        q, vm = tr.q[-1], tr.v[-1]
        D = mass_matrix(rm, data, q)
        J, _ = domain_jacobian(p.models, post, q, vm, data)
        c = J.shape[0]
        Kk = np.zeros((n + c, n + c))
        Kk[:n, :n], Kk[:n, n:], Kk[n:, :n] = D, -J.T, J
        K.append(Kk)
        R.append(np.concatenate([D @ vm, np.zeros(c)]))
        ax.append(sole_pose(rm, q, post.stance_side, data)[0])
    sol = np.linalg.solve(np.stack(K), np.stack(R)[:, :, None])[:, :, 0]
    return sol[:, :n], sol[:, n:], np.array(ax)


def constraint_vectors(p, X: np.ndarray) -> np.ndarray:
    """``[cost, eq…, ineq…]`` (the layout of :meth:`_Cache._vector` without slack) of every row of ``X``.

    Parameters
    ----------
    p : mocap_id.gaitopt.optimize._Problem
    X : ndarray, shape (k, n_params)

    Returns
    -------
    ndarray, shape (k, 1 + n_eq + n_ineq)
    """
    X = np.atleast_2d(np.asarray(X, float))
    k = X.shape[0]
    p.n_eval += k
    parts = [p._split(x) for x in X]
    g_pt = [p._domain_gait(a, v, pp, pm) for a, pp, pm, v, _, _ in parts]
    tr_pt = manifold_trajectories(p.models, g_pt, "pt", p.tau, pitch_coefficients=p.pitch["pt"])
    imp1 = _impacts(p, p.dom["pw"], tr_pt)
    starts = [p._pw_start(tr.q[-1], vp, pt[5], pt[4]) for tr, vp, pt in zip(tr_pt, imp1[0], parts)]
    g_pw = [p._domain_gait(a, v, pp, pt[5]) for (a, v, pp), pt in zip(starts, parts)]
    tr_pw = manifold_trajectories(p.models, g_pw, "pw", p.tau, pitch_coefficients=p.pitch["pw"])
    imp2 = _impacts(p, p.dom["pt"], tr_pw)

    def st(trs, name):  # (k, n, ...) stack of one field
        return np.stack([getattr(t, name) for t in trs])

    T = {"pt": {f: st(tr_pt, f) for f in ("q", "v", "u", "time", "ground_sole", "heel_x", "toe_x", "swing_points",
                                        "swing_point_velocity", "swing_sole", "socket_frame")},
         "pw": {f: st(tr_pw, f) for f in ("q", "v", "u", "time", "ground_sole", "heel_x", "toe_x", "swing_points",
                                        "swing_point_velocity", "swing_sole", "socket_frame")}}
    L, W, M = p.limits, p.weight, p.M
    eq, ineq = [], []
    a_pt = np.stack([pt[0] for pt in parts])  # (k, 5, M+1)
    pp = np.array([pt[1] for pt in parts])
    v_pt = np.array([pt[3] for pt in parts])
    pm_pw = np.array([pt[5] for pt in parts])
    span_pt = np.array([g.phase_span for g in g_pt])
    qm = T["pw"]["q"][:, -1]
    vp = imp2[0]
    J2, hip = p.J2["pt"], p.hip["pt"]
    eq.append(qm @ J2.T - a_pt[:, :, 0])
    eq.append((qm @ hip - pp)[:, None])
    eq.append(vp @ J2.T - M * (a_pt[:, :, 1] - a_pt[:, :, 0]) * (v_pt / span_pt)[:, None])
    eq.append((vp @ hip - v_pt)[:, None])
    for d in ("pt", "pw"):
        eq.append(T[d]["swing_points"][:, -1, :, 1] / 0.01)
    steps = {d: T[d]["swing_sole"][:, -1, 0] for d in T}
    durs = {d: T[d]["time"][:, -1] for d in T}
    speed = (steps["pt"] + steps["pw"]) / (durs["pt"] + durs["pw"])
    rq = p.request
    if rq.speed_m_s is not None:
        eq.append(((speed - rq.speed_m_s) / 0.01)[:, None])
    if rq.step_length_m is not None:
        eq.append(((0.5 * (steps["pt"] + steps["pw"]) - rq.step_length_m) / 0.01)[:, None])
    pp_pw = np.array([s[2] for s in starts])
    v_pw = np.array([s[1] for s in starts])
    for d, span, vv in (("pt", np.array([g.p_minus - g.p_plus for g in g_pt]), v_pt), ("pw", pm_pw - pp_pw, v_pw)):
        ineq.append(((span - 0.05) / 0.1)[:, None])
        ineq.append(((vv - 0.1) / 0.1)[:, None])
    mu = L.mu
    for d in ("pt", "pw"):
        t = T[d]
        Fx, Fy, Ms = np.moveaxis(t["ground_sole"], 2, 0)
        ineq.append((Fy - L.min_normal_force_N) / W)
        ineq.append(np.concatenate([mu * Fy - Fx, mu * Fy + Fx], axis=1) / W)
        foot = (t["toe_x"][:, 0] - t["heel_x"][:, 0])[:, None]
        m = L.cop_margin_m
        ineq.append(((0.0 - t["heel_x"] - m) * Fy + Ms) / (W * foot))
        ineq.append(((t["toe_x"] - m - 0.0) * Fy - Ms) / (W * foot))
        for j, name in enumerate(p.act):
            u = t["u"][:, :, j]
            lim_full = L.torque_limit(name, p.pros)
            lim = lim_full - L.torque_margin_Nm
            ineq.append(np.concatenate([lim - u, lim + u], axis=1) / lim_full)
            lo, hi = np.radians(L.range_deg(name, p.pros))
            mr = math.radians(L.range_margin_deg)
            qi = t["q"][:, :, p.full.index[name]]
            ineq.append(np.concatenate([qi - lo - mr, hi - mr - qi], axis=1))
            vi = t["v"][:, :, p.full.index[name]]
            vl = L.velocity_rad_s - L.velocity_margin_rad_s
            ineq.append(np.concatenate([vl - vi, vl + vi], axis=1) / L.velocity_rad_s)
        need = L.clearance_m * np.sin(np.pi * p.tau[1:-1]) ** 2
        h = t["swing_points"][:, 1:-1, :, 1]
        ineq.append((h - need[None, :, None]).reshape(k, -1) / 0.01)
        ineq.append((t["swing_point_velocity"][:, 0, :, 1] - L.liftoff_velocity_m_s) / 0.1)
        ineq.append((-t["swing_point_velocity"][:, -1, :, 1] - L.touchdown_velocity_m_s) / 0.1)
        ineq.append(((steps[d] - L.min_step_m) / 0.1)[:, None])
        if L.socket_axial_N is not None:
            Fa = t["socket_frame"][:, :, 1]
            ineq.append(np.concatenate([L.socket_axial_N - Fa, L.socket_axial_N + Fa], axis=1) / L.socket_axial_N)
        if L.socket_moment_Nm is not None:
            Mz = t["socket_frame"][:, :, 2]
            ineq.append(np.concatenate([L.socket_moment_Nm - Mz, L.socket_moment_Nm + Mz], axis=1)
                        / L.socket_moment_Nm)
    imp_scale = W * 0.01
    for imps, prev in ((imp1, "pt"), (imp2, "pw")):
        Px, Py, Mz = imps[1][:, :3].T
        heel, toe = T[prev]["swing_points"][:, -1, 0, 0], T[prev]["swing_points"][:, -1, 1, 0]
        s = imps[2]
        m = L.cop_margin_m
        ineq.append((Py / imp_scale)[:, None])
        ineq.append(np.column_stack([mu * Py - Px, mu * Py + Px]) / imp_scale)
        ineq.append(np.column_stack([(s - heel - m) * Py + Mz, (toe - m - s) * Py - Mz])
                    / (imp_scale * (toe - heel))[:, None])
    cost = _cost(p, T, durs, steps, g_pt, g_pw)
    return np.concatenate([cost[:, None]] + eq + ineq, axis=1)


def _cost(p, T, durs, steps, g_pt, g_pw) -> np.ndarray:
    """The cost of :meth:`_Problem._cost` for every gait, (k,)."""
    L = p.limits
    lim = np.array([L.torque_limit(n, p.pros) for n in p.act])
    total_t = durs["pt"] + durs["pw"]
    c = np.zeros(total_t.size)
    for d in ("pt", "pw"):
        dt = durs[d][:, None] * p.w_tau[None, :]
        u = T[d]["u"]
        if p.request.cost == "torque":
            c += np.sum(dt * np.sum((u / lim) ** 2, axis=2), axis=1) / (6.0 * total_t)
        else:
            idx = [p.full.index[n] for n in p.act]
            pw_ = u * T[d]["v"][:, :, idx]
            c += np.sum(dt * np.sum(np.sqrt(pw_ * pw_ + 1e-4), axis=2), axis=1) / (p.weight * (steps["pt"]
                                                                                             + steps["pw"]))
    if p.reference is not None and p.request.reference_weight > 0:
        r = np.zeros_like(c)
        for d, gs in (("pt", g_pt), ("pw", g_pw)):
            alpha = np.stack([g.alpha for g in gs])
            y = np.einsum("nm,kjm->knj", bernstein_basis(p.tau, alpha.shape[2] - 1, 0), alpha)
            yr = np.einsum("nm,jm->nj", bernstein_basis(p.tau, alpha.shape[2] - 1, 0), p.reference.domain(d).alpha)
            r += np.mean((y - yr[None]) ** 2, axis=(1, 2)) / 2.0
        c += p.request.reference_weight * r / 0.01
    return c
