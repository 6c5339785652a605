"""BLAS pinned to one thread for these tests: the many small SVDs and determinants here are
hundreds of times slower with OpenBLAS threads contending on a shared machine (DESIGN.md)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="module")
def _single_blas_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: only speed depends on it
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
