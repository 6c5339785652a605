"""The uncertainty figure of a non-central camera: the direction's map and, beside it, the
line position's at the report's reference depth."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import matplotlib.pyplot as plt  # noqa: E402

from raycam.models import PinholeBrown  # noqa: E402
from raycam.viz.calib_data import CalibrationData, ViewData  # noqa: E402
from raycam.viz.calib_figures import ray_uncertainty_figure  # noqa: E402


def _data(rng, **extra):
    cam = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(0.0,) * 5)
    views = [ViewData("a", np.c_[rng.uniform(100, 540, 300), rng.uniform(80, 400, 300)])]
    u, v = np.linspace(0, 639, 40), np.linspace(0, 479, 30)
    r2 = np.hypot(*np.meshgrid(u - 320, v - 240)) ** 2 / 300**2
    ru = {"available": True, "u": u.tolist(), "v": v.tolist(), "sigma_deg": (0.01 * (1 + r2)).tolist(),
          "position_sigma": (0.2 * (1 + 2 * r2)).tolist(), "reference_depth": 500.0, "sigma_px": 0.3, **extra}
    return CalibrationData(640, 480, views, cam, title="t", units="mm", ray_uncertainty=ru)


def test_two_panels_direction_and_position(rng):
    fig = ray_uncertainty_figure(_data(rng), None)
    maps = [ax for ax in fig.axes if ax.images]
    assert len(maps) == 2
    assert "ray uncertainty" in maps[0].get_title() and "line position uncertainty" in maps[1].get_title()
    assert "500 mm" in maps[1].get_title() and "rigid motion removed" in maps[1].get_title()
    shown = np.ma.masked_invalid(maps[1].images[0].get_array())
    assert 0.2 <= shown.min() and shown.max() <= 0.2 * 3 + 1e-9  # the position grid, not the direction's
    bars = [ax.get_ylabel() for ax in fig.axes if not ax.images]
    assert any("line position 1 sigma at 500 mm" in b for b in bars)
    plt.close(fig)


def test_a_central_report_keeps_one_panel(rng):
    data = _data(rng)
    del data.ray_uncertainty["position_sigma"], data.ray_uncertainty["reference_depth"]
    fig = ray_uncertainty_figure(data, None)
    assert len([ax for ax in fig.axes if ax.images]) == 1
    plt.close(fig)


@pytest.mark.parametrize("extra, match", [({"reference_depth": -1.0}, "reference_depth -1.0, needs a positive"),
                                          ({"position_sigma": [[1.0, 2.0]]}, r"position_sigma \(1, 2\) on a 40 x 30"),
                                          ({"reference_depth": None}, "malformed \\(TypeError")])
def test_malformed_line_entries_are_named(rng, extra, match):
    with pytest.raises(ValueError, match=match):
        ray_uncertainty_figure(_data(rng, **extra), None)
