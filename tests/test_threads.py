"""raycam._threads.single_blas_thread: one BLAS thread inside, the previous limits after, nested
uses free; and the corner bundle adjustment runs inside it."""

import numpy as np
import scipy.linalg  # noqa: F401 - its BLAS loaded before the limits are read
import pytest

from raycam._threads import single_blas_thread

threadpoolctl = pytest.importorskip("threadpoolctl")


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]


def test_single_blas_thread_limits_and_restores():
    if not _blas_threads():
        pytest.skip("no BLAS library found by threadpoolctl")
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        before = _blas_threads()
        with single_blas_thread():
            assert set(_blas_threads()) == {1}
            with single_blas_thread():
                assert set(_blas_threads()) == {1}
            assert set(_blas_threads()) == {1}  # the inner exit leaves the outer limit
        assert _blas_threads() == before


def test_single_blas_thread_restores_after_an_exception():
    if not _blas_threads():
        pytest.skip("no BLAS library found by threadpoolctl")
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        before = _blas_threads()
        with pytest.raises(RuntimeError, match="inside"):
            with single_blas_thread():
                raise RuntimeError("inside")
        assert _blas_threads() == before
        with single_blas_thread():  # the nesting depth was reset: this one limits again
            assert set(_blas_threads()) == {1}


def test_adjust_runs_with_one_blas_thread():
    from raycam.calib.corner_bundle import CornerTable, adjust
    from raycam.models import PinholeBrown

    if not _blas_threads():
        pytest.skip("no BLAS library found by threadpoolctl")
    seen = []

    class Recording(PinholeBrown):
        def project(self, points, *, return_jacobian=False):
            seen.append(set(_blas_threads()))
            return super().project(points, return_jacobian=return_jacobian)

        def native_corner_blocks(self, *args):  # the adjustment's pass (C++), where BLAS threads matter around it
            seen.append(set(_blas_threads()))
            return super().native_corner_blocks(*args)

    cam = Recording(640, 480, 500.0, 500.0, 320.0, 240.0)
    g = np.mgrid[0:5, 0:5].reshape(2, -1).T * 0.1 - 0.2
    X = np.c_[g, np.zeros(len(g))]
    R, t = np.eye(3)[None], np.array([[0.0, 0.0, 1.0]])
    q = cam.project(X + t[0])[0] + 0.3
    seen.clear()
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        res = adjust(cam, CornerTable.from_views([q], [X]), R, t, free_intrinsics=False, max_iterations=5)
    assert res.iterations >= 1 and seen and all(s == {1} for s in seen)
