"""Checks shared by the text readers (TRC, STO/MOT, delimited text)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from mocap_id.errors import InputFileError


def check_time_column(time: np.ndarray, line_numbers: Sequence[int], where: str) -> None:
    """Refuse a time column with an empty/non-finite cell or a value that does not increase.

    ``where`` prefixes the message (e.g. ``"TRC 'walk.trc'"``); ``line_numbers[k]`` is the file line of row k.
    """
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        raise InputFileError(f"{where} line {line_numbers[bad[0]]}: the time cell is empty or not a number")
    back = np.flatnonzero(np.diff(time) <= 0)
    if back.size:
        k = back[0] + 1
        raise InputFileError(f"{where} line {line_numbers[k]}: time {float(time[k])!r} s does not increase "
                             f"(previous row: {float(time[k - 1])!r} s)")
