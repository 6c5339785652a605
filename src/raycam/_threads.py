"""One BLAS thread around the small dense linear algebra of the iterative solvers.

The Levenberg-Marquardt steps of :func:`raycam.calib.corner_bundle.adjust` factor and solve
matrices of a few hundred rows, thousands of times. OpenBLAS threads them over every core, and
on a machine whose cores are busy its threads wait for each other: measured on 2 cores under a
load of 3 (benchmarks/RESULTS.md, "w-cspeed"), a Cholesky factorisation of size 156 took 5.7 ms
with 2 threads and 0.2 ms with one, a solve of size 120 20 ms and 0.2 ms; Bouguet's 25 views
(profiled) took 155 s instead of 12 s. :func:`single_blas_thread` limits BLAS to one thread for its
duration (through threadpoolctl, a dependency; without it nothing is limited) and restores the
previous limits on exit. Nested uses cost nothing: only the outermost one calls threadpoolctl.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Iterator

__all__ = ["single_blas_thread"]

_depth = threading.local()


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Limit BLAS (OpenBLAS, MKL, BLIS) to one thread inside the ``with`` block.

    The limit is process-wide (BLAS libraries hold one setting), so other Python threads that
    run BLAS meanwhile are limited too."""
    depth = getattr(_depth, "n", 0)
    if depth:
        _depth.n = depth + 1
        try:
            yield
        finally:
            _depth.n = depth
        return
    # threadpoolctl limits the libraries loaded when the limit is set: scipy's OpenBLAS (its
    # LAPACK, a library apart from NumPy's) is loaded first
    import scipy.linalg  # noqa: F401

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        limits = contextlib.nullcontext()
    else:
        limits = threadpool_limits(1, user_api="blas")
    _depth.n = 1
    try:
        with limits:
            yield
    finally:
        _depth.n = 0
