import numpy as np
import pytest

from raycam._validate import as_float_array, as_index_array, check_choice, check_positive


def test_shapes_and_alternatives():
    a = as_float_array("f", "x", [[1, 2, 3]], (None, 3))
    assert a.dtype == np.float64 and a.flags.c_contiguous
    as_float_array("f", "x", np.zeros(3), [(3,), (None, 3)])
    with pytest.raises(ValueError, match=r"f: x must have shape \(N,3\), got \(2,2\)"):
        as_float_array("f", "x", np.zeros((2, 2)), (None, 3))
    with pytest.raises(ValueError, match=r"\(3,\) or \(N,3\)"):
        as_float_array("f", "x", np.zeros((2, 2)), [(3,), (None, 3)])


def test_no_copy_when_already_right():
    a = np.zeros((4, 3))
    assert as_float_array("f", "x", a) is a


def test_types():
    with pytest.raises(TypeError, match="numeric"):
        as_float_array("f", "x", "abc")
    with pytest.raises(TypeError, match="numeric"):
        as_float_array("f", "x", None)
    with pytest.raises(TypeError, match="real"):
        as_float_array("f", "x", np.ones(3) * 1j)


def test_finite_names_row():
    a = np.zeros((5, 3))
    a[3, 1] = np.inf
    with pytest.raises(ValueError, match="x must be finite, got NaN or inf at row 3"):
        as_float_array("f", "x", a)


def test_index_arrays():
    assert as_index_array("f", "i", [0, 2]).dtype == np.int64
    with pytest.raises(ValueError, match="must be < 3"):
        as_index_array("f", "i", [0, 3], n=3)
    with pytest.raises(TypeError, match="integers"):
        as_index_array("f", "i", [0.5])


def test_scalars_and_choices():
    assert check_positive("f", "s", 2) == 2.0
    with pytest.raises(ValueError, match="positive"):
        check_positive("f", "s", 0)
    with pytest.raises(ValueError, match="positive"):
        check_positive("f", "s", float("nan"))
    with pytest.raises(TypeError):
        check_positive("f", "s", "1")
    with pytest.raises(ValueError, match="'a', 'b'"):
        check_choice("f", "mode", "c", ["a", "b"])
