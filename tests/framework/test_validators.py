"""bt_manip.validators: the shared argument checks (numpy only, so under the framework marker)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bt_manip import validators as v


def test_finite_number_accepts_real_numbers_and_returns_float():
    assert v.finite_number(3, "x") == 3.0 and isinstance(v.finite_number(3, "x"), float)
    assert v.finite_number(np.float32(0.5), "x") == 0.5
    assert v.finite_number(np.int64(-2), "x", low=-2) == -2.0
    assert v.finite_number(0.15, "lift_m", low=0.0, high=0.15, low_open=True) == 0.15


@pytest.mark.parametrize("value", [True, "1", None, [1.0], 1 + 2j])
def test_finite_number_rejects_non_numbers_with_type_error_naming_the_parameter(value):
    with pytest.raises(TypeError, match=r"^CameraModel\.rate_hz must be a number, got "):
        v.finite_number(value, "CameraModel.rate_hz")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_finite_number_rejects_nan_and_infinity(value):
    with pytest.raises(ValueError, match=r"^speed must be finite"):
        v.finite_number(value, "speed")


@pytest.mark.parametrize(
    ("kwargs", "value", "message"),
    [
        ({"low": 0.0, "low_open": True}, 0.0, "x must be > 0, got 0.0"),
        ({"low": 0.0}, -1e-9, "x must be >= 0, got -1e-09"),
        ({"high": 10.0}, 10.5, "x must be <= 10, got 10.5"),
        ({"high": 10.0, "high_open": True}, 10.0, "x must be < 10, got 10.0"),
        ({"low": 0.0, "high": 0.15, "low_open": True}, 0.2, r"x must be in \(0, 0.15\], got 0.2"),
        ({"low": 0.0, "high": 600.0}, -1.0, r"x must be in \[0, 600\], got -1.0"),
    ],
)
def test_finite_number_bounds_name_the_parameter_and_the_bound(kwargs, value, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        v.finite_number(value, "x", **kwargs)


def test_positive_and_non_negative_number():
    assert v.positive_number(1e-12, "x") == 1e-12
    assert v.non_negative_number(0, "x") == 0.0
    with pytest.raises(ValueError, match="> 0"):
        v.positive_number(0.0, "x")
    with pytest.raises(ValueError, match=">= 0"):
        v.non_negative_number(-0.1, "x")


def test_integer_checks_kind_and_bounds():
    assert v.integer(np.int32(4), "n", low=0) == 4 and type(v.integer(np.int32(4), "n")) is int
    assert v.positive_int(1, "workers") == 1
    for bad in (True, 3.0, "3", None):
        with pytest.raises(TypeError, match=r"^workers must be an int, got "):
            v.positive_int(bad, "workers")
    with pytest.raises(ValueError, match=r"^workers must be >= 1, got 0$"):
        v.positive_int(0, "workers")
    with pytest.raises(ValueError, match=r"^width must be in \[16, 4096\], got 8$"):
        v.integer(8, "width", low=16, high=4096)


def test_finite_vector_flattens_converts_and_keeps_float64_arrays_uncopied():
    array = np.arange(9.0)
    assert v.finite_vector(array, 9, "q") is array
    np.testing.assert_array_equal(v.finite_vector([[1, 2, 3]], 3, "p"), [1.0, 2.0, 3.0])
    assert v.finite_vector(np.arange(3, dtype=np.float32), 3, "p").dtype == np.float64


def test_finite_vector_rejections():
    with pytest.raises(ValueError, match=r"^q must have 9 elements, got shape \(8,\)$"):
        v.finite_vector(np.zeros(8), 9, "q")
    with pytest.raises(ValueError, match=r"^q must be finite, got \[0.0, nan, 0.0\]$"):
        v.finite_vector(np.array([0.0, np.nan, 0.0]), 3, "q")
    with pytest.raises(TypeError, match=r"^q must be 3 numbers, got "):
        v.finite_vector(["a", 1, 2], 3, "q")


def test_finite_check_is_exact_for_huge_finite_entries():
    # 1e308 + 1e308 overflows the fast sum test; the exact check must still accept it.
    huge = np.array([1e308, 1e308, 0.0])
    assert v.finite_vector(huge, 3, "x") is huge
    with pytest.raises(ValueError, match="finite"):
        v.finite_vector(np.array([1e308, np.inf, -np.inf]), 3, "x")


def test_finite_array_keeps_the_shape():
    rows = np.zeros((3, 3))
    assert v.finite_array(rows, (3, 3), "position") is rows
    np.testing.assert_array_equal(v.finite_array([[1, 2, 3]] * 3, (3, 3), "p"), [[1, 2, 3]] * 3)
    with pytest.raises(ValueError, match=r"^position must have shape \(3, 3\), got \(9,\)$"):
        v.finite_array(np.zeros(9), (3, 3), "position")
    with pytest.raises(ValueError, match="position must be finite"):
        v.finite_array(np.full((3, 3), np.inf), (3, 3), "position")
    with pytest.raises(TypeError, match="position must be shape"):
        v.finite_array(object(), (3, 3), "position")


def test_unit_quaternion_normalises_and_rejects_zero():
    quaternion = np.array([0.0, 0.0, 0.0, 2.0])
    unit = v.unit_quaternion(quaternion, "orientation")
    np.testing.assert_array_equal(unit, [0.0, 0.0, 0.0, 1.0])
    assert quaternion[3] == 2.0  # the input is left alone
    with pytest.raises(ValueError, match=r"^goal must be a non-zero quaternion xyzw"):
        v.unit_quaternion([0, 0, 0, 0], "goal")
    with pytest.raises(ValueError, match=r"^goal must have 4 elements"):
        v.unit_quaternion([0, 0, 1], "goal")
    with pytest.raises(ValueError, match=r"^goal must be finite"):
        v.unit_quaternion([0, 0, np.nan, 1], "goal")
