"""Argument checks shared by every room: numbers, integers, arrays, quaternions.

Each check returns the value in its canonical form (``float``, ``int``, float ndarray) or raises
with a one-line message that names the parameter:

* ``TypeError`` when the value is of the wrong kind (a string, ``None``, a ``bool`` where a
  number is expected: ``True`` is an ``int`` to Python but never a valid gain or duration);
* ``ValueError`` when it has the right kind but a bad value (NaN, infinity, out of bounds, wrong
  shape, zero quaternion).

Import-light on purpose (numpy only): the framework, the controllers and the simulator wrapper all
use it. The array checks have a fast path for float64 arrays of the expected shape (no copy, one
a sum), because some of them run at the 1 kHz control rate.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numpy.typing import ArrayLike, NDArray

_FLOAT64 = np.dtype(np.float64)
_SMALL_ARRAY = 64
"""Arrays up to this size take the fast finiteness test."""
QUATERNION_MIN_NORM = 1e-6
"""Quaternions with a smaller norm are rejected as zero (they have no direction to normalise)."""


def _bound_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    """``"> 0"``, ``">= 0"``, ``"<= 10"`` or ``"in (0, 10]"``, for error messages."""
    if high is None:
        return f"{'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"{'<' if high_open else '<='} {high:g}"
    return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def finite_number(
    value: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a finite ``float`` within optional bounds.

    Args:
        value: a real number (Python or numpy int/float; not ``bool``).
        name: the parameter's name, for the message (e.g. ``"CameraModel.rate_hz"``).
        low / high: optional bounds, inclusive unless ``low_open`` / ``high_open``.

    Raises:
        TypeError: not a real number, or a ``bool``.
        ValueError: NaN, infinite or out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value!r}")
    too_low = low is not None and (number <= low if low_open else number < low)
    too_high = high is not None and (number >= high if high_open else number > high)
    if too_low or too_high:
        bound = _bound_text(low, high, low_open, high_open)
        raise ValueError(f"{name} must be {bound}, got {value!r}")
    return number


def positive_number(value: object, name: str) -> float:
    """``value`` as a finite ``float`` > 0 (see :func:`finite_number`)."""
    return finite_number(value, name, low=0.0, low_open=True)


def non_negative_number(value: object, name: str) -> float:
    """``value`` as a finite ``float`` >= 0 (see :func:`finite_number`)."""
    return finite_number(value, name, low=0.0)


def integer(value: object, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an ``int`` within optional inclusive bounds.

    Raises:
        TypeError: not a Python or numpy integer, or a ``bool`` (floats such as ``3.0`` too).
        ValueError: out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {value!r}")
    number = int(value)
    if (low is not None and number < low) or (high is not None and number > high):
        raise ValueError(f"{name} must be {_bound_text(low, high, False, False)}, got {value!r}")
    return number


def positive_int(value: object, name: str) -> int:
    """``value`` as an ``int`` >= 1 (see :func:`integer`)."""
    return integer(value, name, low=1)


def finite_array(value: ArrayLike, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    """``value`` as a finite float64 array of exactly ``shape``.

    A float64 ndarray of that shape is returned as is (no copy); anything else is converted.

    Raises:
        TypeError: not convertible to a float array.
        ValueError: another shape, or a NaN / infinite entry.
    """
    if type(value) is np.ndarray and value.dtype is _FLOAT64 and value.shape == shape:
        array = value
    else:
        array = _as_float_array(value, name, f"shape {shape}")
        if array.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    _require_finite(array, name)
    return array


def finite_vector(value: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    """``value`` flattened to a finite float64 ``(size,)`` array (no copy when already one).

    Raises:
        TypeError: not convertible to a float array.
        ValueError: not ``size`` elements, or a NaN / infinite entry.
    """
    if type(value) is np.ndarray and value.dtype is _FLOAT64 and value.shape == (size,):
        # The hot path (joint vectors at 1 kHz): the sum of the entries as Python floats is
        # finite iff every entry is, unless it overflows; then the exact check decides.
        if math.isfinite(sum(value.tolist())):
            return value
        array = value
    else:
        array = _as_float_array(value, name, f"{size} numbers").reshape(-1)
        if array.shape != (size,):
            raise ValueError(f"{name} must have {size} elements, got shape {np.shape(value)}")
    _require_finite(array, name)
    return array


def unit_quaternion(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """``value`` as a normalised ``(x, y, z, w)`` quaternion, a new (4,) float64 array.

    Raises:
        TypeError: not convertible to a float array.
        ValueError: not 4 elements, NaN / infinite, or a norm below
            :data:`QUATERNION_MIN_NORM`.
    """
    quaternion = finite_vector(value, 4, name)
    # What np.linalg.norm computes for a real vector (bit for bit), without its call overhead.
    norm = math.sqrt(float(quaternion.dot(quaternion)))
    if norm < QUATERNION_MIN_NORM:
        raise ValueError(f"{name} must be a non-zero quaternion xyzw, got {quaternion.tolist()}")
    return quaternion / norm


def _as_float_array(value: ArrayLike, name: str, expected: str) -> NDArray[np.float64]:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {expected}, got {value!r}") from None


def _require_finite(array: NDArray[np.float64], name: str) -> None:
    # The sum of a few Python floats is finite iff every entry is, unless it overflows (entries
    # near 1e308); then the exact check decides. Far cheaper than np.isfinite().all() on tiny
    # arrays; larger ones go straight to the exact check.
    if array.size <= _SMALL_ARRAY and math.isfinite(sum(array.reshape(-1).tolist())):
        return
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
