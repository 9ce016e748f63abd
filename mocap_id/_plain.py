"""Plain JSON/TOML values from results: the one sanitiser every writer of ``summary.json``, CLI ``--json`` output
and gait TOML files uses. It imports nothing of ``mocap_id``, so every floor may use it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any


def plain(x: Any, *, toml: bool = False) -> Any:
    """``x`` as plain JSON (default) or TOML types: string keys, lists for tuples and numpy arrays, Python numbers
    for numpy scalars.

    JSON has no NaN or infinity, so a non-finite float becomes ``None`` and any other object its ``str``. TOML has
    ``nan`` and ``inf`` but no null, so with ``toml=True`` non-finite floats are kept, ``None`` entries are dropped
    from tables and arrays, and other objects (dates) are left to the TOML writer.

    >>> import numpy as np
    >>> plain({"a": np.array([1.0, np.nan]), "b": (np.int64(2), np.bool_(True))})
    {'a': [1.0, None], 'b': [2, True]}
    >>> plain({"a": None, "b": [float("inf"), None]}, toml=True)
    {'b': [inf]}
    """
    if isinstance(x, Mapping):
        return {str(k): plain(v, toml=toml) for k, v in x.items() if not (toml and v is None)}
    if isinstance(x, (list, tuple)):
        return [plain(v, toml=toml) for v in x if not (toml and v is None)]
    if hasattr(x, "tolist") and not isinstance(x, (str, bytes)):  # numpy arrays and scalars
        return plain(x.tolist(), toml=toml)
    if isinstance(x, float):
        return x if (toml or math.isfinite(x)) else None
    if x is None or isinstance(x, (str, int, bool)):
        return x
    return x if toml else str(x)
