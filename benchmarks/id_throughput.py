"""Throughput of the project's full-system + subsystem inverse dynamics against two baselines
(docs/FORMATS.md §Benchmarks).

Not a test. Run ``PYTHONPATH=. python benchmarks/id_throughput.py [--frames N] [--repeats R]``. The last line
of stdout is ``ratio_vs_rnea=<x> ratio_vs_opensim=<y>`` (``%.4g``; ``nan`` when OpenSim is not installed); the
script exits 0 whether or not the goals (ratio_vs_rnea ≤ 4, ratio_vs_opensim ≤ 0.2) are met. Ratios are ours /
theirs, each time the minimum over ``repeats`` runs, all in this process on the same frames.

Frames: ``N`` random consistent states of the default model (paper subject, right transfemoral,
AMPRO3-informed prosthesis; socket coordinates and their derivatives zero,
:func:`mocap_id.dynamics.checks.random_states`) with a random ground reaction on each foot (force, COP and
free moment, world axes), so the prosthesis is in stance in every frame.

(A) ours — ``equivalence(models, q, v, a, loads=...)`` exactly as a user calls it (the planar Newton–Euler
    recursion of :mod:`mocap_id.dynamics.planar`, vectorized over frames): full-system ID with the
    measured loads on both feet (every torque, F_f in world and socket axes, residual, socket kinematics),
    then the equivalent subsystem fed the socket kinematics and F_f (ū and the solved prosthesis-foot
    reaction), including input validation and result assembly.
(B) bare Pinocchio — a Python loop doing per frame: ``forwardKinematics(q)`` on the full model, the two foot
    wrenches converted to joint-local ``pin.Force`` with ``oMi.actInv`` (from world spatial forces about the
    world origin, computed vectorized for all frames inside the timed region), one ``pin.rnea`` with them;
    then ``forwardKinematics`` on the subsystem model, the prosthesis-foot wrench converted the same way and
    one ``pin.rnea`` on the subsystem. The ``pin.StdVec_Force`` containers are allocated once and their foot
    entries assigned per frame (the cheapest way); the subsystem states (socket pose, velocity, acceleration +
    prosthesis joints) are precomputed outside the timed region. It returns the generalized forces only.
(C) OpenSim — :func:`mocap_id.io.peer_models.opensim_inverse_dynamics` on the full model built by
    :func:`~mocap_id.io.peer_models.to_opensim`: per frame ``setQ``/``setU``/``realizeVelocity``, the two foot
    PrescribedForces' constants set (force, point, free moment), ``InverseDynamicsSolver.solve``; plus one
    ``initSystem`` per call. The full model only (no subsystem), as an OpenSim user would run it.

All three results are compared (max |difference| printed) so that a fast but wrong path cannot look good.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import pinocchio as pin

from mocap_id.dynamics.checks import random_states
from mocap_id.dynamics.inverse import PlanarWrench, equivalence, socket_kinematics
from mocap_id.io.definitions import load_models

GOAL_VS_RNEA = 4.0
GOAL_VS_OPENSIM = 0.2


def _loads(rng: np.random.Generator, n: int) -> PlanarWrench:
    F = np.column_stack([rng.normal(0, 150, n), rng.uniform(50, 900, n)])
    return PlanarWrench(F, rng.normal(0, 0.5, (n, 2)), rng.normal(0, 5, n))


def _world_spatial(w: PlanarWrench) -> np.ndarray:
    """(n, 6) world spatial force about the world origin: (Fx, Fy, 0, 0, 0, Mz + p × F)."""
    n = w.force.shape[0]
    W = np.zeros((n, 6))
    W[:, :2] = w.force
    W[:, 5] = w.moment + w.point[:, 0] * w.force[:, 1] - w.point[:, 1] * w.force[:, 0]
    return W


def bare_rnea(models, q, v, a, loads, sub_states):
    """Baseline (B); see the module docstring for exactly what it includes."""
    mf, msub = models.full.model, models.sub.model
    df, ds = mf.createData(), msub.createData()
    side = models.side
    jl, jr = models.full.joint_id["ankle_l"], models.full.joint_id["ankle_r"]
    js = models.sub.joint_id[f"ankle_{side}"]
    Q, V, A = sub_states
    Wl, Wr = _world_spatial(loads["l"]), _world_spatial(loads["r"])
    Ws = Wr if side == "r" else Wl
    ff = pin.StdVec_Force()
    for _ in range(mf.njoints):
        ff.append(pin.Force.Zero())
    fs = pin.StdVec_Force()
    for _ in range(msub.njoints):
        fs.append(pin.Force.Zero())
    n = q.shape[0]
    tau, tau_s = np.empty((n, mf.nv)), np.empty((n, msub.nv))
    fk, rnea, Force = pin.forwardKinematics, pin.rnea, pin.Force
    for k in range(n):
        fk(mf, df, q[k])
        ff[jl] = df.oMi[jl].actInv(Force(Wl[k]))
        ff[jr] = df.oMi[jr].actInv(Force(Wr[k]))
        tau[k] = rnea(mf, df, q[k], v[k], a[k], ff)
        fk(msub, ds, Q[k])
        fs[js] = ds.oMi[js].actInv(Force(Ws[k]))
        tau_s[k] = rnea(msub, ds, Q[k], V[k], A[k], fs)
    return tau, tau_s


def _best(fn, repeats: int):
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    n = args.frames
    models = load_models()
    rng = np.random.default_rng(args.seed)
    q, v, a = random_states(models, n, rng)
    loads = {"l": _loads(rng, n), "r": _loads(rng, n)}
    s = models.full.group("s")
    sk = socket_kinematics(models.full, q, v, a)
    sub_states = (np.hstack([sk.pose, q[:, s]]), np.hstack([sk.velocity, v[:, s]]),
                  np.hstack([sk.acceleration, a[:, s]]))
    print(f"{n} frames, model '{models.full.spec.name}' ({models.full.nv} + {models.sub.nv} coordinates), "
          f"min of {args.repeats} repeats, pinocchio {pin.__version__}")

    t_ours, (full, sub) = _best(lambda: equivalence(models, q, v, a, loads=loads), args.repeats)
    t_rnea, (tau_b, tau_bs) = _best(lambda: bare_rnea(models, q, v, a, loads, sub_states), args.repeats)
    d_b = max(np.abs(tau_b - full.tau).max(), np.abs(tau_bs[:, 3:] - sub.u_bar).max())
    print(f"(A) ours, equivalence(): {t_ours:.4f} s = {1e6 * t_ours / n:.2f} us/frame")
    print(f"(B) bare pin.rnea loop, full + subsystem: {t_rnea:.4f} s = {1e6 * t_rnea / n:.2f} us/frame "
          f"(max |B - A| = {d_b:.2e})")

    ratio_os = math.nan
    try:
        import opensim  # noqa: F401

        from mocap_id.io.peer_models import opensim_inverse_dynamics, to_opensim
    except ImportError as e:
        print(f"(C) OpenSim unavailable ({e}): ratio_vs_opensim = nan")
    else:
        om = to_opensim(models.full.spec)
        reps = max(1, min(args.repeats, 3))
        t_os, tau_os = _best(lambda: opensim_inverse_dynamics(om, q, v, a, loads), reps)
        print(f"(C) OpenSim InverseDynamicsSolver, full model: {t_os:.4f} s = {1e6 * t_os / n:.2f} us/frame "
              f"(min of {reps}; max |C - A| = {np.abs(tau_os - full.tau).max():.2e})")
        ratio_os = t_ours / t_os
    ratio_rnea = t_ours / t_rnea
    print(f"goals: ratio_vs_rnea <= {GOAL_VS_RNEA:g} {'met' if ratio_rnea <= GOAL_VS_RNEA else 'NOT met'}; "
          f"ratio_vs_opensim <= {GOAL_VS_OPENSIM:g} "
          f"{'met' if ratio_os <= GOAL_VS_OPENSIM else ('n/a' if math.isnan(ratio_os) else 'NOT met')}")
    sys.stdout.flush()
    print(f"ratio_vs_rnea={ratio_rnea:.4g} ratio_vs_opensim={ratio_os:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
