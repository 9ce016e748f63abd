"""Inverse-dynamics results as pandas DataFrames (one row per frame, columns named per
docs/NOTATION.md §Conventions, units in the column names' attrs)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mocap_id.dynamics.inverse import FullSystemID, SubsystemID


def id_tables(full: FullSystemID, sub: SubsystemID | None = None, time: np.ndarray | None = None) -> dict[str, pd.DataFrame]:
    """Tables of a full-system (and optional subsystem) ID result.

    Returns
    -------
    dict of DataFrame
        ``"torques"``: net joint moments, N·m (docs/NOTATION.md signs: + flexor / dorsiflexor), columns =
        joint names;
        ``"socket_wrench"``: F_f in world (Fx, Fy N, Mz N·m) and socket axes (Fx along x anterior, Fy along
        the pylon, Mz);
        ``"residual"``: base residual force (N) and moment (N·m);
        ``"subsystem_torques"``: ū, N·m, and ``"equivalence"``: u_s − ū, N·m (when ``sub`` is given).
    """
    n = full.tau.shape[0]
    idx = pd.Index(np.arange(n) if time is None else np.asarray(time), name="time_s" if time is not None else "frame")
    torques = pd.DataFrame(full.u, index=idx, columns=list(full.actuated))
    torques.attrs["unit"] = "N·m"
    sw = pd.DataFrame(np.hstack([full.F_f_world, full.F_f_socket]), index=idx,
                      columns=["Fx_world_N", "Fy_world_N", "Mz_Nm", "Fx_socket_N", "Fy_socket_N", "Mz_socket_Nm"])
    res = pd.DataFrame(full.residual, index=idx, columns=["Fx_N", "Fy_N", "Mz_Nm"])
    out = {"torques": torques, "socket_wrench": sw, "residual": res}
    if sub is not None:
        ub = pd.DataFrame(sub.u_bar, index=idx, columns=list(sub.names))
        ub.attrs["unit"] = "N·m"
        out["subsystem_torques"] = ub
        out["equivalence"] = pd.DataFrame(torques[list(sub.names)].to_numpy() - sub.u_bar, index=idx,
                                          columns=list(sub.names))
    return out
