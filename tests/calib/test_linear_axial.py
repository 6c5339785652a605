"""The linear axial calibration (raycam.calib.axial): rotations from the rank-1 blocks of the
degenerate 69-unknown null space, translations from the 10-unknown system, axis fit."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import cloud_data, corner_data, planar_data, pose_errors, ray_errors, single_blas_thread, with_noise  # noqa: F401 (autouse fixture)

from raycam.calib import (
    calibrate_axial_3d,
    calibrate_axial_planar,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
    fit_axis,
)
from raycam.geometry import point_line_distance


def _run(fn, data, **kw):
    return fn(list(data.points), data.valid, **kw)


@pytest.mark.parametrize("kind", ["axial", "rig2"])
def test_axial_devices_calibrate_from_scratch(rng, kind):
    data = cloud_data(rng, kind, 150)
    assert _run(calibrate_noncentral_3d, data).status == "CAMERA_AXIAL"
    res = _run(calibrate_axial_3d, data)
    assert res.ok, res.diagnosis
    rot, tr = pose_errors(res, data)
    ang, dist = ray_errors(res, data)
    assert max(rot, tr, ang, dist) < 1e-9
    # the axis passes through every true ray origin (they lie on the axis by construction)
    assert res.axis is not None and "AXIS_UNDETERMINED" not in res.warnings
    d_true = data.origins[np.argmax(np.linalg.norm(data.origins - data.origins[0], axis=1))] - data.origins[0]
    assert np.linalg.norm(np.cross(res.axis[:3], d_true / np.linalg.norm(d_true))) < 1e-9
    assert point_line_distance(data.origins, np.broadcast_to(res.axis, (len(data.origins), 6))).max() < 1e-9
    assert abs(np.dot(res.axis[:3], res.axis[3:])) < 1e-12 and abs(np.linalg.norm(res.axis[:3]) - 1) < 1e-12


def test_axial_method_reports_no_axis_for_central_or_noncentral_rays(rng):
    for kind in ("central", "noncentral"):
        res = _run(calibrate_axial_3d, cloud_data(rng, kind))
        assert res.ok and res.axis is None and "AXIS_UNDETERMINED" in res.warnings


def test_axial_method_solves_the_two_plane_object(rng):
    """Beyond the note (D6): the rotations survive the two-plane degeneracy too."""
    solved = 0
    for _ in range(5):
        data = corner_data(rng, "noncentral", 400, faces=2)
        if _run(calibrate_noncentral_3d, data).status != "RANK_DEFICIENT":
            continue
        res = _run(calibrate_axial_3d, data)
        if not res.ok:  # some face configurations lose one rotation too: reported, not guessed
            assert res.status == "RANK_DEFICIENT", res.diagnosis
            continue
        rot, tr = pose_errors(res, data)
        assert rot < 1e-9 and tr < 1e-8
        solved += 1
    assert solved >= 2


def test_axial_method_with_noise(rng):
    rot = []
    for _ in range(5):
        data = cloud_data(rng, "rig2", 200, sigma=1e-3)
        res = _run(calibrate_axial_3d, data)
        assert res.ok
        rot.append(pose_errors(res, data)[0])
    assert np.degrees(np.median(rot)) < 0.1


def test_fit_axis_of_a_two_pinhole_rig(rng):
    c = np.array([[0.0, 0, 0], [1.0, 0.5, 0.2]])
    o = c[rng.integers(0, 2, 50)]
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axis, gap = fit_axis(o, d)
    assert gap < 1e-10
    assert point_line_distance(c, np.broadcast_to(axis, (2, 6))).max() < 1e-12
    _, gap_central = fit_axis(np.zeros((50, 3)), d)
    assert gap_central > 0.2


def test_meeting_lines_dimension_names_the_class(rng):
    from raycam.calib.axial import meeting_lines_dimension

    n = 60
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    central = np.tile([0.3, -0.1, 0.2], (n, 1))
    axial = np.array([0.0, 0.1, 0.0]) + rng.uniform(-1, 1, (n, 1)) * np.array([1.0, 0.2, 0.0])
    # x-slit: each ray through a point of line 1 (x-axis) and a point of line 2 (y = 1 plane, along z)
    p1 = np.stack([rng.uniform(-1, 1, n), np.zeros(n), np.zeros(n)], 1)
    p2 = np.stack([np.zeros(n), np.ones(n), rng.uniform(-1, 1, n)], 1)
    dx = (p2 - p1) / np.linalg.norm(p2 - p1, axis=1, keepdims=True)
    general = rng.normal(size=(n, 3))
    assert meeting_lines_dimension(central, d) == 3
    assert meeting_lines_dimension(axial, d) == 1
    assert meeting_lines_dimension(p1, dx) == 2
    assert meeting_lines_dimension(general, d) == 0
    near_central = central + 1e-3 * rng.normal(size=(n, 3))  # no line meets these rays exactly
    assert meeting_lines_dimension(near_central, d) == 0


# ------------------------------------------------------------------------ planar grids

def test_axial_planar_null_space_structure(rng):
    """What calibrate_axial_planar rests on: for axial rays S1 has a 3-D null space whose a3
    blocks span one direction, and the true vector is in it."""
    from raycam.calib.linear import noncentral_planar_design

    for kind in ("axial", "rig2"):
        d = planar_data(rng, kind, 200)
        _, s, Vt = np.linalg.svd(noncentral_planar_design(*d.points))
        assert s[-3] < 1e-12 * s[0] < s[-4]
        sv = np.linalg.svd(Vt[-3:, :5], compute_uv=False)
        assert sv[1] < 1e-10 * sv[0]


@pytest.mark.parametrize("kind", ["axial", "rig2", "noncentral", "rig3"])
def test_axial_planar_exact(rng, kind):
    data = planar_data(rng, kind, 300)
    if kind in ("axial", "rig2"):
        assert _run(calibrate_noncentral_planar, data).status == "CAMERA_AXIAL"
    res = _run(calibrate_axial_planar, data)
    assert res.ok, res.diagnosis
    rot, tr = pose_errors(res, data)
    ang, dist = ray_errors(res, data)
    assert rot < 1e-9 and ang < 1e-9 and max(tr, dist) < 5e-9, (rot, tr, ang, dist)  # scene ~5 units
    assert (res.axis is not None) == (kind in ("axial", "rig2"))


def test_axial_planar_refuses_central_rays(rng):
    res = _run(calibrate_axial_planar, planar_data(rng, "central", 200))
    assert res.status == "RANK_DEFICIENT" and "calibrate_central_planar" in res.diagnosis


def test_axial_planar_error_is_linear_in_small_noise(rng):
    data = planar_data(rng, "rig2", 300)
    noise = rng.normal(size=data.points.shape)
    noise[..., 2] = 0
    errs = []
    for k in (1.0, 2.0):
        res = _run(calibrate_axial_planar, with_noise(data, noise, k * 1e-8))
        assert res.ok
        errs.append(np.array(pose_errors(res, data)))
    ratio = errs[1] / errs[0]
    assert np.all((ratio > 1.7) & (ratio < 2.3)), ratio


def test_axial_planar_noisy_answers_are_refused_or_close(rng):
    """Much more noise-sensitive than the 3D method (measured in the docs): at sigma = 1e-4
    (2e-5 of the scene) it either refuses (RANK_DEFICIENT) or lands within 3 degrees."""
    for _ in range(6):
        data = planar_data(rng, "rig2", 300, sigma=1e-4)
        res = _run(calibrate_axial_planar, data)
        if res.ok:
            assert pose_errors(res, data)[0] < np.radians(3)
        else:
            assert res.status in ("RANK_DEFICIENT", "INVALID_METRIC_UPGRADE", "GRIDS_PARALLEL")
