"""Checks of user input that raise :class:`InvalidInputError` naming the field."""

from __future__ import annotations

import numpy as np

from iiwa_mj.errors import InvalidInputError


def finite_vector(value: object, field: str, size: int) -> np.ndarray:
    """``value`` as a float vector of ``size`` finite numbers.

    Raises:
        InvalidInputError: If it is not ``size`` finite numbers.
    """
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(field, f"expected {size} numbers, got {value!r}") from err
    if arr.shape != (size,):
        raise InvalidInputError(field, f"expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(field, f"must be finite numbers, got {arr.tolist()}")
    return arr


def finite_tuple(value: object, field: str, size: int) -> tuple[float, ...]:
    """:func:`finite_vector` as a tuple of floats (for frozen configs)."""
    return tuple(float(x) for x in finite_vector(value, field, size))


def finite_number(value: object, field: str, *, minimum: float | None = None, strict: bool = False) -> float:
    """``value`` as a finite float, optionally ``>= minimum`` (``> minimum`` when ``strict``).

    Raises:
        InvalidInputError: If it is not a finite number in range.
    """
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise InvalidInputError(field, f"expected a number, got {value!r}") from err
    if not np.isfinite(number):
        raise InvalidInputError(field, f"must be a finite number, got {number}")
    if minimum is not None and (number <= minimum if strict else number < minimum):
        raise InvalidInputError(field, f"must be {'>' if strict else '>='} {minimum:g}, got {number:g}")
    return number
