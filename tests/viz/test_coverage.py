"""coverage.png (raycam calibrate's figure): says what its marks are."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from raycam import _atomic  # noqa: E402
from raycam.viz.coverage import coverage_figure  # noqa: E402


@pytest.mark.parametrize("with_mask", [True, False])
def test_coverage_figure_has_a_key_for_its_marks(tmp_path, monkeypatch, with_mask):
    # the dashed field-of-view edge and the shading had no legend
    drawn = {}
    real = _atomic.save_figure_atomic
    monkeypatch.setattr(_atomic, "save_figure_atomic", lambda fig, path, **kw: (drawn.update(fig=fig), real(fig, path, **kw)))
    u, v = np.meshgrid(np.arange(0, 64, 4), np.arange(0, 48, 4))
    uv = np.c_[u.ravel(), v.ravel()].astype(float)
    valid = np.array([uv[:, 0] < 30, uv[:, 1] > 20])
    uu, vv = np.meshgrid(np.arange(64), np.arange(48))
    mask = np.hypot(uu - 31.5, vv - 23.5) < 23 if with_mask else None
    path = coverage_figure(uv, valid, 64, 48, tmp_path / "coverage.png", calibrated=valid.any(0), mask=mask)
    assert path.is_file()
    ax = drawn["fig"].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["one image's region (a colour each)", "calibrated pixels"] + (
        ["edge of the field of view"] if with_mask else [])
    assert ax.get_xlabel() == "u (px)" and ax.get_ylabel() == "v (px)"
