"""One Camera protocol (raycam.models.camera): width, height, rays(pixels) -> (Rays, valid),
project(points) -> (pixels, valid), for every kind of camera, checked by behaviour."""

import numpy as np
import pytest

import raycam
import raycam.sim as sim
from raycam.geometry import Rays
from raycam.models import (Camera, GenericCamera, KannalaBrandt, PinholeBrown, SplineAxial, SplineCentral,
                           SplineNoncentral, UnifiedOmni)

W, H = 320, 240


def _cameras():
    pin = PinholeBrown(W, H, 250.0, 260.0, 160.0, 119.5, [-0.1, 0.02, 1e-3, -1e-3, 0.0])
    kb = KannalaBrandt(W, H, 110.0, 110.0, 160.0, 120.0, [0.02, -0.01, 0.003, 0.0])
    uni = UnifiedOmni(W, H, 0.9, 200.0, 200.0, 160.0, 120.0, [0.01, 0.0, 0.0, 0.0])
    rig = sim.device("stereo-rig")
    yield "pinhole-brown", pin
    yield "kannala-brandt", kb
    yield "unified", uni
    yield "generic-central", pin.to_generic(step=8)
    yield "spline-central", SplineCentral.from_camera(kb, 8)
    yield "spline-noncentral", SplineNoncentral.from_camera(sim.device("spherical-mirror"), grid=6, step=16)
    yield "spline-axial", SplineAxial.from_camera(sim.device("spherical-mirror"), [0, 0, 0], [0, 0, 1], grid=6, step=16)
    base = SplineNoncentral.from_central(SplineCentral.from_camera(kb, 6))  # on the central grid, controls off zero
    yield "spline-noncentral-base", base.with_params(base.params + np.random.default_rng(3).normal(0, 1e-3, base.params.shape))
    yield "sim-fisheye", sim.device("fisheye")
    yield "sim-rig", rig


CAMERAS = dict(_cameras())
CENTRAL = ("pinhole-brown", "kannala-brandt", "unified", "generic-central", "spline-central", "sim-fisheye")


@pytest.mark.parametrize("name", list(CAMERAS))
def test_every_camera_satisfies_the_protocol(name):
    cam = CAMERAS[name]
    assert isinstance(cam, Camera) and isinstance(cam, raycam.Camera)
    assert int(cam.width) > 0 and int(cam.height) > 0
    rng = np.random.default_rng(0)
    px = np.c_[rng.uniform(0, cam.width - 1, 400), rng.uniform(0, cam.height - 1, 400)]
    rays, valid = cam.rays(px)
    assert isinstance(rays, Rays) and len(rays) == 400 and valid.shape == (400,) and valid.dtype == bool
    assert valid.sum() > 50, "too few valid pixels to test"
    assert np.isnan(rays.directions[~valid]).all() and np.isfinite(rays.directions[valid]).all()
    np.testing.assert_allclose(np.linalg.norm(rays.directions[valid], axis=1), 1.0, atol=1e-12)
    # points on the rays project back to their pixels: (pixels, valid), nothing more by default
    X = rays.origins[valid] + 3.0 * rays.directions[valid]
    out = cam.project(X)
    assert len(out) == 2
    q, ok = out
    assert q.shape == (int(valid.sum()), 2) and ok.shape == (int(valid.sum()),)
    assert ok.mean() > 0.9
    assert np.isnan(q[~ok]).all()
    # the pixel's ray passes through the point (a rig may see it from another camera's pixel)
    back, bok = cam.rays(q[ok])
    assert bok.all() and np.max(back.distance_to_points(X[ok])) < 1e-6
    # a central camera sees a point in one pixel only: its own (a non-central one, e.g. a rig
    # with overlapping fields of view, may see it in another pixel too)
    if name in CENTRAL:
        assert np.max(np.abs(q[ok] - px[valid][ok])) < 1e-5


def test_a_rig_device_is_one_camera_with_several_centres():
    rays, ok = CAMERAS["sim-rig"].rays(np.array([[10.0, 100.0], [600.0, 100.0]]))
    assert ok.all() and np.linalg.norm(rays.origins[0] - rays.origins[1]) > 0


def test_generic_project_extra_outputs_only_behind_keywords():
    cam = CAMERAS["generic-central"]
    X = np.array([[0.1, 0.05, 2.0]])
    p, ok, J, dist = cam.project(X, return_jacobian=True, return_distance=True)
    assert J.shape == (1, 2, 3) and dist.shape == (1,) and ok[0] and dist[0] < 1e-9
    with pytest.raises(TypeError, match="return_distance must be a bool"):
        cam.project(X, return_distance=1)


def test_in_image_is_the_pixel_convention_edges_included_nan_outside():
    from raycam.models.camera import in_image
    q = np.array([[-0.5, -0.5], [639.5, 479.5], [-0.5001, 0.0], [0.0, 479.5001], [np.nan, 1.0], [3.0, np.nan],
                  [320.0, 1e9]])
    assert in_image(q, 640, 480).tolist() == [True, True, False, False, False, False, False]
    assert in_image(q, 640, np.inf).tolist() == [True, True, False, True, False, False, True]
