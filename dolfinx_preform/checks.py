"""Small parameter checks that raise :class:`~dolfinx_preform.exceptions.InputError`.

Every message names the field, the value and the allowed range, in one line.
"""

import math

from .exceptions import InputError

__all__ = ["MAX_CELLS_PER_SIDE", "finite", "in_open_interval", "integer_ratio", "positive"]

#: A bound on the number of cells along one side of a specimen (guards against typos).
MAX_CELLS_PER_SIDE = 1e7


def finite(field: str, value, unit: str = "") -> float:
    """``value`` as a float; it must be a finite real number."""
    if isinstance(value, bool):
        raise InputError(field, f"{value!r} is not a number: must be a finite real number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(
            field, f"{value!r} is not a number: must be a finite real number"
        ) from None
    if not math.isfinite(x):
        raise InputError(field, f"{x} must be a finite real number")
    return x


def _u(unit: str) -> str:
    return f" {unit}" if unit else ""


def positive(field: str, value, unit: str = "") -> float:
    """``value`` as a float; it must be finite and > 0."""
    x = finite(field, value, unit)
    if x <= 0.0:
        raise InputError(field, f"{x:g}{_u(unit)} must be > 0")
    return x


def in_open_interval(field: str, value, lo: float, hi: float, unit: str = "") -> float:
    """``value`` as a float; it must lie in the open interval (lo, hi)."""
    x = finite(field, value, unit)
    if not lo < x < hi:
        raise InputError(field, f"{x:g}{_u(unit)} must be in ({lo:g}, {hi:g}){_u(unit)}")
    return x


def integer_ratio(
    field: str, total: float, size: float, what: str, cells: str = "cells", rtol: float = 1e-9
) -> int:
    """The number of cells of ``size`` in ``total``; it must be a whole number >= 1.

    ``rtol`` absorbs the round-off of sizes such as 1/6 in written as decimals.
    """
    ratio = total / size
    if not ratio <= MAX_CELLS_PER_SIDE:  # also catches inf and nan
        raise InputError(
            field,
            f"{what} {total:g} in / {size:g} in = {ratio:.3g} {cells}: "
            f"at most {MAX_CELLS_PER_SIDE:g} along one side",
        )
    n = round(ratio)
    if n < 1 or abs(ratio - n) > rtol * max(1.0, ratio):
        raise InputError(
            field,
            f"{what} {total:g} in is not a whole number of {cells} of {size:.6g} in "
            f"(ratio {ratio:.6g}): must divide it exactly",
        )
    return int(n)
