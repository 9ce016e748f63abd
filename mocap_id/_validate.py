"""Validation helpers for definitions parsed from TOML or built in code (pure: no file access)."""

from __future__ import annotations

import math
from typing import Any, Mapping

from mocap_id.errors import MissingFieldError, ValidationError


def number(table: Mapping[str, Any], key: str, source: str, *, required: bool = True, default: float | None = None,
           positive: bool = False, nonnegative: bool = False, lo: float | None = None,
           hi: float | None = None) -> float | None:
    """Fetch a finite number ``table[key]``, checking its range; ``source`` names the file and table."""
    if key not in table:
        if required:
            raise MissingFieldError(f"{source}: required field '{key}' is missing")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValidationError(f"{source}: field '{key}' must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ValidationError(f"{source}: field '{key}' must be finite, got {v!r}")
    if positive and v <= 0:
        raise ValidationError(f"{source}: field '{key}' must be > 0, got {v:g}")
    if nonnegative and v < 0:
        raise ValidationError(f"{source}: field '{key}' must be >= 0, got {v:g}")
    if lo is not None and v < lo or hi is not None and v > hi:
        raise ValidationError(f"{source}: field '{key}' = {v:g} is outside [{lo:g}, {hi:g}]")
    return v


def vector2(table: Mapping[str, Any], key: str, source: str) -> tuple[float, float]:
    """Fetch a 2-vector ``[x, y]`` of finite numbers (metres)."""
    if key not in table:
        raise MissingFieldError(f"{source}: required field '{key}' is missing")
    v = table[key]
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)):
        raise ValidationError(f"{source}: field '{key}' must be a list of two finite numbers [x, y], got {v!r}")
    return float(v[0]), float(v[1])


def choice(table: Mapping[str, Any], key: str, source: str, allowed: tuple[str, ...],
           default: str | None = None) -> str:
    """Fetch a string from a closed set, case-insensitive."""
    if key not in table:
        if default is None:
            raise MissingFieldError(f"{source}: required field '{key}' is missing")
        return default
    v = table[key]
    if not isinstance(v, str) or v.lower() not in allowed:
        raise ValidationError(f"{source}: field '{key}' must be one of {', '.join(allowed)}; got {v!r}")
    return v.lower()


def reject_unknown(table: Mapping[str, Any], allowed: set[str], source: str) -> None:
    """Refuse misspelt keys instead of silently ignoring them."""
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ValidationError(f"{source}: unknown field(s) {', '.join(unknown)}; "
                              f"expected some of {', '.join(sorted(allowed))}")


def positive_number(value: Any, name: str, unit: str) -> float:
    """``value`` as a positive finite float, else :class:`ValidationError` naming ``name`` and its ``unit``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"{name} must be a number in {unit}, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise ValidationError(f"{name} must be a positive finite number in {unit}, got {value!r}")
    return x
