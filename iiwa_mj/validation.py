"""Checks of user input that raise :class:`InvalidInputError` naming the field and the accepted values."""

from __future__ import annotations

import math
import numbers

import numpy as np

from iiwa_mj.errors import InvalidInputError


def finite_vector(value: object, field: str, size: int, unit: str = "") -> np.ndarray:
    """``value`` as a float vector of ``size`` finite numbers.

    Args:
        value: Anything numpy can turn into ``size`` floats.
        field: The input's name, for the error.
        size: How many numbers are needed.
        unit: Their unit, for the error ("m", "rad").

    Returns:
        A new float array, (size,).

    Raises:
        InvalidInputError: If it is not ``size`` finite numbers.
    """
    accepted = _finite_numbers(size, unit)
    if isinstance(value, str | bytes):
        raise InvalidInputError(field, f"expected {size} numbers, got {value!r}; {accepted}")
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(field, f"expected {size} numbers, got {value!r}; {accepted}") from err
    if arr.shape != (size,):
        raise wrong_count(field, size, arr.size, unit)
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(field, f"{arr.tolist()} holds a NaN or infinity; {accepted}")
    return arr


def _finite_numbers(size: int, unit: str) -> str:
    return f"accepted: {size} finite numbers" + (f" [{unit}]" if unit else "")


def wrong_count(field: str, size: int, got: int, unit: str = "") -> InvalidInputError:
    """The error for ``got`` numbers where ``size`` are needed, as :func:`finite_vector` raises it.

    For a count checked apart from the values (which their own boundary checked first).

    Args:
        field: The input's name.
        size: How many numbers are needed.
        got: How many were given.
        unit: Their unit, for the error.

    Returns:
        The error to raise.
    """
    return InvalidInputError(field, f"expected {size} numbers, got {got}; {_finite_numbers(size, unit)}")


def finite_tuple(value: object, field: str, size: int, unit: str = "") -> tuple[float, ...]:
    """:func:`finite_vector` as a tuple of floats (for frozen configs)."""
    return tuple(float(x) for x in finite_vector(value, field, size, unit))


def interval_text(
    low: float | None, high: float | None, *, low_open: bool = False, high_open: bool = False, unit: str = ""
) -> str:
    """An interval in the notation errors use: ``(0, 120] s``, ``>= 0``, ``> 0 m``."""
    suffix = f" {unit}" if unit else ""
    if low is not None and high is not None:
        return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}{suffix}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}{suffix}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}{suffix}"
    return f"any finite number{suffix}"


def finite_number(
    value: object,
    field: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strict: bool = False,
    strict_max: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a finite float within ``[minimum, maximum]``.

    Args:
        value: A real number (not a bool or a string).
        field: The input's name, for the error.
        minimum: Lowest accepted value, or None for no bound.
        maximum: Highest accepted value, or None for no bound.
        strict: Exclude ``minimum`` itself (``> minimum``).
        strict_max: Exclude ``maximum`` itself (``< maximum``).
        unit: The unit, for the error.

    Returns:
        The value as a float.

    Raises:
        InvalidInputError: If it is not a finite number in range; the message
            gives the accepted interval.
    """
    accepted = "accepted: " + interval_text(minimum, maximum, low_open=strict, high_open=strict_max, unit=unit)
    if isinstance(value, bool | str | bytes) or not isinstance(value, numbers.Real):
        raise InvalidInputError(field, f"expected a number, got {value!r}; {accepted}")
    number = float(value)
    if not math.isfinite(number):
        raise InvalidInputError(field, f"must be a finite number, got {number}; {accepted}")
    too_low = minimum is not None and (number <= minimum if strict else number < minimum)
    too_high = maximum is not None and (number >= maximum if strict_max else number > maximum)
    if too_low or too_high:
        raise InvalidInputError(field, f"{number:g} is out of range; {accepted}")
    return number


def whole_number(value: object, field: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` as an int within ``[minimum, maximum]``; integral floats (``500.0``) are accepted.

    Raises:
        InvalidInputError: If it is not a whole number in range (bools and
            strings are refused).
    """
    accepted = "accepted: a whole number " + interval_text(minimum, maximum)
    if isinstance(value, bool | str | bytes) or not isinstance(value, numbers.Real):
        raise InvalidInputError(field, f"expected a whole number, got {value!r}; {accepted}")
    if isinstance(value, numbers.Integral):
        number = int(value)
    else:
        as_float = float(value)
        if not (math.isfinite(as_float) and as_float.is_integer()):
            raise InvalidInputError(field, f"expected a whole number, got {value!r}; {accepted}")
        number = int(as_float)
    if (minimum is not None and number < minimum) or (maximum is not None and number > maximum):
        raise InvalidInputError(field, f"{number} is out of range; {accepted}")
    return number


def positive_vector(
    value: object,
    field: str,
    size: int,
    unit: str = "",
    maximum: float | None = None,
    minimum: float | None = None,
) -> np.ndarray:
    """:func:`finite_vector` whose every entry is > 0 (speed limits, say), within [minimum, maximum] if given.

    Raises:
        InvalidInputError: If it is not ``size`` finite numbers, or one is not positive or above the
            outside [minimum, maximum] (named by its index).
    """
    arr = finite_vector(value, field, size, unit)
    suffix = f" {unit}" if unit else ""
    if minimum is None and maximum is None:
        accepted = f"every entry > 0{suffix}"
    else:
        low = "(0" if minimum is None else f"[{minimum:g}"
        accepted = f"every entry in {low}, {np.inf if maximum is None else maximum:g}]{suffix}"
    too_low = (arr <= 0.0) | (arr < (0.0 if minimum is None else minimum))
    bad = np.flatnonzero(too_low | (arr > (np.inf if maximum is None else maximum)))
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(field, f"joint{i + 1}: {arr[i]:g}{suffix}; accepted: {accepted}")
    return arr


def joint_limits(lower: object, upper: object, size: int, field: str = "q_lower") -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint limits as float vectors, each ``lower_i < upper_i``.

    Args:
        lower: Lower limits [rad], ``size`` finite numbers.
        upper: Upper limits [rad], ``size`` finite numbers.
        size: Number of joints.
        field: Name of the pair in the error when a lower limit is not below
            its upper limit; a malformed vector is named 'q_lower' or 'q_upper'.

    Returns:
        ``(lower, upper)``, new arrays, (size,) each.

    Raises:
        InvalidInputError: If either is malformed or a lower limit is not below its upper limit.
    """
    lo = finite_vector(lower, "q_lower", size, "rad")
    hi = finite_vector(upper, "q_upper", size, "rad")
    bad = np.flatnonzero(lo >= hi)
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(
            field,
            f"joint{i + 1}: lower limit {lo[i]:.6g} rad is not below its upper limit {hi[i]:.6g} rad; "
            "accepted: q_lower < q_upper for every joint",
        )
    return lo, hi


def within_limits(
    q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, field: str = "q0", names: tuple[str, ...] | None = None
) -> None:
    """Refuses joint angles outside the joint limits, naming the first joint outside.

    Args:
        q: Joint angles [rad], (n,), finite.
        q_lower: Lower limits [rad], (n,).
        q_upper: Upper limits [rad], (n,).
        field: The input's name, for the error.
        names: The joints' names, for the error; joint1.. by default.

    Raises:
        InvalidInputError: Naming ``field``, the joint and its accepted range.
    """
    outside = np.flatnonzero((q < q_lower) | (q > q_upper))
    if outside.size:
        i = int(outside[0])
        name = f"joint{i + 1}" if names is None else names[i]
        raise InvalidInputError(
            field,
            f"{name} = {q[i]:.6g} rad is outside the joint limits; accepted: [{q_lower[i]:.6g}, {q_upper[i]:.6g}] rad",
        )
