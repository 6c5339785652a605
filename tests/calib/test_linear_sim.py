"""The linear methods on the simulator's devices (raycam.sim), noise-free: exact where the
device's class fits the method, the right degeneracy status where it does not."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import overlapping_poses, single_blas_thread  # noqa: F401 (autouse fixture)

from raycam.calib import calibrate_linear
from raycam.capture import correspondences_from_observations

sim = pytest.importorskip("raycam.sim")


def _calibrate(name, target, n, model, rng, step=6):
    dev = sim.device(name)
    poses = overlapping_poses(dev, target, n, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step)
    corr = correspondences_from_observations(obs, dev.width, planar=isinstance(target, sim.Screen))
    res = calibrate_linear(corr, model=model, images=list(range(n)))
    return dev, poses, corr, res


def _check_exact(dev, poses, corr, res, tol=1e-9):
    """Poses to tol (rad, m: the scenes are ~1 m). Rays of the pixels seen in every image: the
    true ray's points near the object lie on the recovered ray to tol, the directions agree
    to tol in the median (a pixel whose points are 0.3 mm apart has a direction only good to
    ~1e-12 / 3e-4; the positions near the object are what the data determine)."""
    assert res.ok, (res.status, res.diagnosis)
    ref_from_cam = poses[0].inverse()
    for j, p in enumerate(poses):
        rot, tr = res.ref_from_object[j].distance_to(ref_from_cam @ p)
        assert rot < tol and tr < tol, (j, rot, tr)
    pts, val = corr.dense(list(range(len(poses))))
    pts, val = pts[:, res.pixel_ids], val[:, res.pixel_ids]  # rows of the result
    rows = np.flatnonzero(val.all(axis=0) & res.valid)
    assert rows.size >= 23
    uv = corr.pixel_positions[res.pixel_ids[rows]]
    true_rays, ok = dev.rays(uv)
    assert ok.all()
    true_rays = true_rays.transform(ref_from_cam)
    d = res.rays.directions[rows]
    assert np.median(np.linalg.norm(np.cross(d, true_rays.directions), axis=1)) < tol
    X_true = np.einsum("jab,jnb->jna", np.stack([(ref_from_cam @ p).R for p in poses]), pts[:, rows]) + \
        np.stack([(ref_from_cam @ p).t for p in poses])[:, None]
    on_true = np.linalg.norm(np.cross(X_true - true_rays.origins, true_rays.directions), axis=2)
    assert on_true.max() < 1e-12  # the check itself is sound
    on_recovered = np.linalg.norm(np.cross(X_true - res.rays.origins[rows], d), axis=2)
    assert on_recovered.max() < tol


@pytest.mark.parametrize("name", ["pinhole", "fisheye", "hyperbolic-mirror", "parabolic-mirror"])
def test_central_devices(rng, name):
    _check_exact(*_calibrate(name, sim.Screen(), 3, "central", rng))
    _check_exact(*_calibrate(name, sim.Object3D.three_planes(), 2, "central", rng))


def test_noncentral_device(rng):
    """A slightly misaligned hyperbolic mirror: non-central, but barely (D4)."""
    dev, poses, corr, res = _calibrate("hyperbolic-mirror-misaligned", sim.Object3D.three_planes(), 3, "noncentral", rng,
                                       step=3)
    _check_exact(dev, poses, corr, res)
    assert "NEAR_DEGENERATE" in res.warnings


@pytest.mark.parametrize("name", ["stereo-rig", "spherical-mirror", "fisheye-noncentral"])
def test_axial_devices(rng, name):
    assert sim.device(name).true_class == "axial"
    assert _calibrate(name, sim.Object3D.three_planes(), 3, "noncentral", rng)[3].status == "CAMERA_AXIAL"
    assert _calibrate(name, sim.Screen(), 3, "noncentral", rng)[3].status == "CAMERA_AXIAL"
    dev, poses, corr, res = _calibrate(name, sim.Object3D.three_planes(), 3, "axial", rng)
    _check_exact(dev, poses, corr, res)
    assert res.axis is not None
    _check_exact(*_calibrate(name, sim.Screen(), 3, "axial", rng))


def test_xslit_device(rng):
    assert _calibrate("x-slit", sim.Object3D.three_planes(), 3, "noncentral", rng)[3].status == "CAMERA_XSLIT"
    _check_exact(*_calibrate("x-slit", sim.Object3D.three_planes(), 3, "axial", rng))
