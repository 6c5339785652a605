"""The x-slit specialisation's degeneracy flag (issue 12): ``xslit_line_subspace`` refuses
slits that meet or are parallel (no x-slit camera has them: the lines meeting both are then
not a 4-D family of one camera) and accepts every skew pair, at any scene unit."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import plucker_from_points
from raycam.tensors.axial import xslit_line_subspace

SCALES = [1e-6, 1e-3, 1.0, 1e3, 1e6]


def _skew_pair(rng, scale, gap=1.0):
    """Two slits at distance ``gap * scale`` apart, ~``scale`` from the origin."""
    c = rng.normal(size=3) * scale
    u, w = rng.normal(size=(2, 3))
    n = np.cross(u, w)
    n /= np.linalg.norm(n)
    s1 = plucker_from_points(c, c + u * scale)
    q = c + gap * scale * n
    return s1, plucker_from_points(q, q + w * scale)


def _meets_both(L, a, b):
    rec = lambda x, y: x[..., :3] @ y[3:] + y[:3] @ x[..., 3:]  # noqa: E731
    return max(np.abs(rec(L, a)).max(), np.abs(rec(L, b)).max())


@pytest.mark.parametrize("scale", SCALES)
def test_generic_skew_slits_are_accepted_at_every_unit(scale):
    rng = np.random.default_rng(int(np.log10(scale)) + 10)
    for _ in range(20):
        a, b = _skew_pair(rng, scale, gap=rng.uniform(0.05, 2.0))
        B = xslit_line_subspace(a, b)
        assert B.shape == (6, 4)
        np.testing.assert_allclose(B.T @ B, np.eye(4), atol=1e-12)
        # the lines through a point of each slit lie in the span, and span is exactly them
        pa = a[:3] * rng.normal() * scale + np.cross(a[:3], a[3:])
        pb = b[:3] * rng.normal() * scale + np.cross(b[:3], b[3:])
        L = plucker_from_points(pa, pb)
        L6 = L / np.linalg.norm(L)
        assert np.abs(L6 - B @ (B.T @ L6)).max() < 1e-9
        y = B @ rng.normal(size=4)  # any member of the span meets both slits
        assert _meets_both(y, a, b) < 1e-9 * max(1.0, scale)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("case", ["meeting", "parallel", "coincident", "meeting_rounded"])
def test_degenerate_slits_are_flagged_at_every_unit(scale, case):
    rng = np.random.default_rng(7)
    for _ in range(10):
        p = rng.normal(size=3) * scale
        u, w = rng.normal(size=(2, 3))
        a = plucker_from_points(p, p + u * scale)
        if case == "meeting":  # both through p
            b = plucker_from_points(p, p + w * scale)
        elif case == "parallel":  # same direction, a distance ~scale apart
            q = p + np.cross(u, w) * scale
            b = plucker_from_points(q, q + u * scale)
        elif case == "coincident":
            b = plucker_from_points(p + 2 * u * scale, p + 5 * u * scale)
        else:  # through a point of a, ~1e3 scale away: rounding leaves a tiny reciprocal product
            q = p + 1e3 * u * scale
            b = plucker_from_points(q, q + w * scale)
        with pytest.raises(ValueError, match="xslit_line_subspace: slit1 and slit2 must be skew"):
            xslit_line_subspace(a, b)


def test_the_flag_is_relative_not_absolute():
    """The flag compares the reciprocal product with the slits' moments, not with a fixed
    number: slits 1e-13 apart in a scene of size 1e-6 (1e-7 of the scene) are a proper
    x-slit, which an absolute 1e-12 bound refused; slits 1e-8 apart in a scene of size 1e6
    (1e-14 of it, i.e. meeting up to rounding) are refused, which that bound accepted."""
    rng = np.random.default_rng(1)
    a, b = _skew_pair(rng, 1e-6, gap=1e-7)
    assert xslit_line_subspace(a, b).shape == (6, 4)
    a, b = _skew_pair(rng, 1e6, gap=1e-14)
    with pytest.raises(ValueError, match="must be skew"):
        xslit_line_subspace(a, b)
