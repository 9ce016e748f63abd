"""Long lists in messages: the first few items and how many were left out. It imports nothing of ``mocap_id``, so
every floor may use it."""

from __future__ import annotations

from typing import Iterable


def cut(items: Iterable[object], keep: int = 8) -> str:
    """``"a, b, c … and 37 more"``: the first ``keep`` items joined by commas, then a count of the rest.

    >>> cut(["RASI", "LASI", "RPSI"], 2)
    'RASI, LASI … and 1 more'
    >>> cut([], 3)
    'none'
    """
    xs = [str(x) for x in items]
    if not xs:
        return "none"
    more = len(xs) - keep
    return ", ".join(xs[:keep]) + (f" … and {more} more" if more > 0 else "")
