"""Contour labels of the ray uncertainty map: none on short pieces at the rim, none over the
region's edge, not crowded (the catadioptric rim's clutter)."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from raycam.viz.calib_figures import (LABEL_EDGE_CLEARANCE, LABEL_GAP, LABEL_SPACING,  # noqa: E402
                                      contour_label_positions)

SIZE = 1000.0


def _grid():
    fu = np.linspace(0, 999, 334)
    fv = np.linspace(0, 999, 334)
    U, V = np.meshgrid(fu, fv)
    r = np.hypot(U - 500, V - 500)
    return fu, fv, (r > 150) & (r < 450)  # an annulus: a catadioptric image's boards


def _arc(radius, a0, a1, n=200):
    a = np.linspace(a0, a1, n)
    return np.c_[500 + radius * np.cos(a), 500 + radius * np.sin(a)]


def test_short_rim_pieces_get_no_label_and_labels_stay_inside():
    fu, fv, shown = _grid()
    long_arc = _arc(300, 0, 5.0)           # 1500 px through the middle of the annulus
    rim_bit = _arc(445, 0.2, 0.25)         # 22 px, 5 px from the outer rim
    near_edge = _arc(440, 1.0, 4.0)        # long, but only 10 px from the rim everywhere
    where = contour_label_positions(fu, fv, shown, [[long_arc], [rim_bit], [near_edge]], SIZE)
    assert len(where) >= 1
    for u, v in where:
        r = np.hypot(u - 500, v - 500)
        assert 150 + LABEL_EDGE_CLEARANCE * SIZE - 4 <= r <= 450 - LABEL_EDGE_CLEARANCE * SIZE + 4
        assert abs(r - 300) < 1e-6  # only the arc in the middle is labelled


def test_labels_are_spaced_per_level_and_overall():
    fu, fv, shown = _grid()
    segs = [[_arc(250, 0, 6.0), _arc(250, 0, 6.0), _arc(252, 0.0, 0.4)], [_arc(350, 0, 6.0)]]
    where = np.array(contour_label_positions(fu, fv, shown, segs, SIZE))
    level = np.array([0 if abs(np.hypot(u - 500, v - 500) - 350) > 5 else 1 for u, v in where])
    assert set(level) == {0, 1}
    for i in range(len(where)):
        for j in range(i):
            d = np.linalg.norm(where[i] - where[j])
            assert d >= (LABEL_SPACING if level[i] == level[j] else LABEL_GAP) * SIZE - 1e-9
    # a second long piece of a level gets a label only far from the first one's; the short one none
    assert (level == 0).sum() <= 1 + int(2 * np.pi * 250 // (LABEL_SPACING * SIZE))
    assert contour_label_positions(fu, fv, np.zeros_like(shown), segs, SIZE) == []  # nothing drawn: no label
