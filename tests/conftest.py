"""Shared fixtures: a per-test seeded RNG and the location of the real third-party data."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

# ``../shared/data/real`` beside the checkout, or where RAYCAM_REAL_DATA points (a worktree)
REAL_DATA = Path(os.environ.get("RAYCAM_REAL_DATA")
                 or Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real")


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread():
    """Many small SVDs: on a shared 2-core machine threaded BLAS made them 50x slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # a plain user install without the test extra
        yield
        return
    with threadpool_limits(1):
        yield


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A generator seeded from the test's node id: reproducible and independent per test."""
    seed = int.from_bytes(hashlib.sha256(request.node.nodeid.encode()).digest()[:8], "little")
    return np.random.default_rng(seed)


@pytest.fixture
def real_data() -> Path:
    """``../shared/data/real`` beside the checkout; the test is skipped when it is absent."""
    if not REAL_DATA.is_dir():
        pytest.skip("real data (../shared/data/real) not present")
    return REAL_DATA
