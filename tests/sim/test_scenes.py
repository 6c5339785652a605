"""Targets, target poses and observation generators."""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from raycam.geometry import Pose

TARGETS = {
    "grid": lambda: sim.PlanarGrid(10, 8, 0.03),
    "two-planes": lambda: sim.Object3D.two_planes(6, 5, 0.03),
    "three-planes": lambda: sim.Object3D.three_planes(5, 5, 0.03),
    "screen": lambda: sim.Screen(0.4, 0.3),
}
_DEV: dict[str, sim.Device] = {}


def dev(name: str) -> sim.Device:
    if name not in _DEV:
        _DEV[name] = sim.device(name)
    return _DEV[name]


def _in_patch(target: sim.Target, X: np.ndarray, pid: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    rel = X - target.origins[pid]
    a = np.einsum("ij,ij->i", rel, target.e1[pid])
    b = np.einsum("ij,ij->i", rel, target.e2[pid])
    h = np.einsum("ij,ij->i", rel, target.normals[pid])
    s = target.sizes[pid]
    return (np.abs(h) < tol) & (a >= -tol) & (a <= s[:, 0] + tol) & (b >= -tol) & (b <= s[:, 1] + tol)


# targets ------------------------------------------------------------------------------
def test_planar_grid_points():
    g = sim.PlanarGrid(4, 3, 0.05)
    assert g.points.shape == (12, 3) and np.all(g.points[:, 2] == 0)
    assert np.allclose(g.points[5], [0.05, 0.05, 0.0])  # index j*nx + i
    assert np.allclose(g.normals, [[0, 0, -1]])  # front faces a camera looking along +z
    assert _in_patch(g, g.points, g.point_patch).all()


@pytest.mark.parametrize("n_planes", [2, 3])
def test_object3d_planes_are_orthogonal_and_face_the_viewer(n_planes):
    obj = sim.Object3D.two_planes() if n_planes == 2 else sim.Object3D.three_planes()
    n = obj.normals
    assert len(n) == n_planes and np.allclose(n @ n.T, np.eye(n_planes), atol=1e-12)
    # the viewing axis +z of the target looks into the corner: every front normal faces -z equally
    assert np.allclose(n[:, 2], -1 / np.sqrt(n_planes), atol=1e-12)
    assert _in_patch(obj, obj.points, obj.point_patch).all()
    assert len(np.unique(np.round(obj.points, 12), axis=0)) == len(obj.points)  # no shared corners


@pytest.mark.parametrize("make,arg", [
    (lambda: sim.PlanarGrid(1, 5, 0.1), "nx"),
    (lambda: sim.PlanarGrid(3, 5, -0.1), "spacing"),
    (lambda: sim.Screen(0.0, 1.0), "width_m"),
    (lambda: sim.Object3D(4, 3, 3, 0.1), "n_planes"),
])
def test_target_bad_arguments(make, arg):
    with pytest.raises(ValueError, match=arg):
        make()


# poses ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["pinhole", "spherical-mirror", "three-camera-rig", "central-1d"])
def test_random_poses_keep_the_target_in_view(name, rng):
    d, t = dev(name), TARGETS["grid"]()
    poses = sim.random_target_poses(d, t, 4, rng, min_visible=0.6)
    obs = sim.observe(d, t, poses, rng, dense=True, step=1 if d.is_1d else 4)
    for p, o in zip(poses, obs):
        assert isinstance(p, Pose) and not p.is_batch
        assert len(o) >= 20
        if not d.is_1d:
            seen = np.zeros(len(t.points), bool)
            for _, ok in sim.project_target_points(d, t, p):
                seen |= ok
            assert seen.mean() >= 0.6


def test_random_poses_surround_a_panoramic_device(rng):
    d, t = dev("spherical-mirror"), TARGETS["grid"]()
    poses = sim.random_target_poses(d, t, 12, rng)
    centres = np.array([p.apply(t.center) for p in poses])
    dirs = centres / np.linalg.norm(centres, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(dirs @ dirs.T, -1, 1))).max() > 120
    assert (centres[:, 2] < 0).any()  # the mirror sees behind the camera


def test_random_poses_are_seeded():
    d, t = dev("pinhole"), TARGETS["grid"]()
    a = sim.random_target_poses(d, t, 3, np.random.default_rng(7))
    b = sim.random_target_poses(d, t, 3, np.random.default_rng(7))
    c = sim.random_target_poses(d, t, 3, np.random.default_rng(8))
    assert all(np.array_equal(p.R, q.R) and np.array_equal(p.t, q.t) for p, q in zip(a, b))
    assert not np.array_equal(a[0].t, c[0].t)


def test_random_poses_errors(rng):
    d, t = dev("pinhole"), TARGETS["grid"]()
    with pytest.raises(ValueError, match="random_target_poses: n must be a positive integer"):
        sim.random_target_poses(d, t, 0, rng)
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        sim.random_target_poses(d, t, 1, 3)
    with pytest.raises(ValueError, match="distance_range"):
        sim.random_target_poses(d, t, 1, rng, distance_range=(5.0, 2.0))
    with pytest.raises(ValueError, match="found only 0 of 2 poses"):  # far too close to be fully seen
        sim.random_target_poses(d, t, 2, rng, distance_range=(0.2, 0.3), min_visible=1.0, max_tries=20)


# observations ---------------------------------------------------------------------------
def _check_observations(d: sim.Device, t: sim.Target, obs: list[sim.Observation]) -> int:
    total = 0
    for o in obs:
        if len(o) == 0:
            continue
        rays, ok = d.rays(o.pixels)
        assert ok.all()
        X = o.cam_from_target.apply(o.points_target)
        w = X - rays.origins
        assert np.all(np.einsum("ij,ij->i", w, rays.directions) > 0)
        assert rays.distance_to_points(X).max() < 1e-9 * max(1.0, np.abs(X).max())
        assert _in_patch(t, o.points_target, o.patch_ids, 1e-12).all()
        total += len(o)
    return total


@pytest.mark.parametrize("name", list(sim.DEVICES))
@pytest.mark.parametrize("tname", ["grid", "three-planes"])
def test_dense_observations_lie_on_the_pixel_rays(name, tname, rng):
    d, t = dev(name), TARGETS[tname]()
    poses = sim.random_target_poses(d, t, 2, rng)
    obs = sim.observe(d, t, poses, rng, dense=True, step=1 if d.is_1d else 3)
    assert _check_observations(d, t, obs) > 20
    for o in obs:
        assert np.all(o.pixels == np.round(o.pixels)) and np.all(o.pixels % (1 if d.is_1d else 3) == 0)
        assert np.array_equal(o.pixel_ids, (o.pixels[:, 1] * d.width + o.pixels[:, 0]).astype(int))
        assert o.point_ids is None


@pytest.mark.parametrize("name", [n for n in sim.DEVICES if not n.endswith("-1d")])
def test_sparse_observations_are_the_seen_corners(name, rng):
    d, t = dev(name), TARGETS["two-planes"]()
    poses = sim.random_target_poses(d, t, 2, rng)
    obs = sim.observe(d, t, poses, rng, dense=False)
    assert _check_observations(d, t, obs) > 10
    for o in obs:
        assert np.array_equal(o.points_target, t.points[o.point_ids]) and o.pixel_ids is None


def test_stereo_rig_sees_corners_twice(rng):
    d, t = dev("stereo-rig"), TARGETS["grid"]()
    pose = Pose(np.eye(3), -t.center + [0.0, 0.0, 0.8])
    (o,) = sim.observe(d, t, [pose], rng, dense=False)
    assert len(o) == 2 * len(t.points)
    assert np.array_equal(np.sort(o.point_ids), np.repeat(np.arange(len(t.points)), 2))


def test_dense_pinhole_region_is_the_projected_board(rng):
    """Fronto-parallel board, independent check: seen pixels = pixels inside its projected rectangle."""
    d, t = dev("pinhole"), TARGETS["grid"]()
    z = 1.0
    pose = Pose(np.eye(3), -t.center + [0.01234, -0.00711, z])  # edges between pixel centres
    (o,) = sim.observe(d, t, [pose], rng, dense=True, step=1)
    corners = pose.apply(t.patch_corners()[0])
    uv = corners[:, :2] * 500.0 / z + [319.5, 239.5]
    px = d.pixels(1)
    inside = (px[:, 0] >= uv[:, 0].min() + 1e-9) & (px[:, 0] <= uv[:, 0].max() - 1e-9) \
        & (px[:, 1] >= uv[:, 1].min() + 1e-9) & (px[:, 1] <= uv[:, 1].max() - 1e-9)
    assert np.array_equal(np.sort(o.pixel_ids), np.sort((px[inside, 1] * d.width + px[inside, 0]).astype(int)))


def test_three_plane_occlusion(rng):
    """Looking at the outside of the corner (from behind): the back-facing planes are not seen."""
    d, t = dev("pinhole"), TARGETS["three-planes"]()
    back = Pose(np.diag([1.0, -1.0, -1.0]), -np.diag([1.0, -1.0, -1.0]) @ t.center + [0, 0, 0.8])
    (o,) = sim.observe(d, t, [back], rng, dense=True, step=2)
    (s,) = sim.observe(d, t, [back], rng, dense=False)
    assert len(o) == 0 and len(s) == 0


def test_pixel_noise_statistics(rng):
    d, t = dev("pinhole"), sim.Screen(1.0, 1.0)
    z = 1.0
    pose = Pose(np.eye(3), -t.center + [0.0, 0.0, z])
    clean = sim.observe(d, t, [pose], np.random.default_rng(0), dense=True, step=4)[0]
    noisy = sim.observe(d, t, [pose], rng, dense=True, step=4, pixel_noise_px=0.5)[0]
    common, i, j = np.intersect1d(clean.pixel_ids, noisy.pixel_ids, return_indices=True)
    dx = noisy.points_target[j] - clean.points_target[i]
    # a pixel of noise moves the seen point by z / f on the fronto-parallel screen
    assert np.allclose(dx[:, :2].std(0), 0.5 * z / 500.0, rtol=0.05)
    assert np.abs(dx[:, 2]).max() < 1e-15
    sparse = sim.observe(d, sim.PlanarGrid(10, 8, 0.03), [pose], rng, dense=False, pixel_noise_px=0.3)[0]
    exact, _ = d.project(pose.apply(sparse.points_target))
    assert 0.2 < (sparse.pixels - exact).std() < 0.4


def test_target_noise_stays_in_plane(rng):
    d, t = dev("pinhole"), TARGETS["three-planes"]()
    poses = sim.random_target_poses(d, t, 1, np.random.default_rng(3))
    clean = sim.observe(d, t, poses, np.random.default_rng(0), dense=True, step=2)[0]
    noisy = sim.observe(d, t, poses, rng, dense=True, step=2, target_noise=1e-3)[0]
    dx = noisy.points_target - clean.points_target
    assert np.allclose(np.linalg.norm(dx, axis=1).std(), 1e-3 * np.sqrt(2 - np.pi / 2), rtol=0.1)
    assert np.abs(np.einsum("ij,ij->i", dx, t.normals[clean.patch_ids])).max() < 1e-15


def test_partial_coverage(rng):
    d, t = dev("pinhole"), TARGETS["grid"]()
    poses = sim.random_target_poses(d, t, 1, np.random.default_rng(5))
    full = sim.observe(d, t, poses, rng, step=2)[0]
    part = sim.observe(d, t, poses, rng, step=2, coverage=0.4)[0]
    assert abs(len(part) / len(full) - 0.4) < 0.01
    assert np.isin(part.pixel_ids, full.pixel_ids).all()
    # one side of an image line: the kept pixels are linearly separable from the dropped ones
    dropped = full.pixels[~np.isin(full.pixel_ids, part.pixel_ids)]
    c = part.pixels.mean(0) - dropped.mean(0)
    assert (part.pixels @ c).min() > (dropped @ c).min()


def test_observe_is_seeded():
    d, t = dev("fisheye"), TARGETS["grid"]()
    poses = sim.random_target_poses(d, t, 2, np.random.default_rng(1))
    a = sim.observe(d, t, poses, np.random.default_rng(2), pixel_noise_px=0.3, coverage=0.7)
    b = sim.observe(d, t, poses, np.random.default_rng(2), pixel_noise_px=0.3, coverage=0.7)
    assert all(np.array_equal(x.points_target, y.points_target) for x, y in zip(a, b))


def test_observe_errors(rng):
    d, t = dev("pinhole"), TARGETS["grid"]()
    poses = [Pose(np.eye(3), [0, 0, 1.0])]
    with pytest.raises(ValueError, match="observe: coverage must be in"):
        sim.observe(d, t, poses, rng, coverage=1.5)
    with pytest.raises(ValueError, match="observe: pixel_noise_px must be finite and non-negative"):
        sim.observe(d, t, poses, rng, pixel_noise_px=-1.0)
    with pytest.raises(ValueError, match="pixels must be integer"):
        sim.observe(d, t, poses, rng, pixels=[[0.5, 1.0]])
    with pytest.raises(ValueError, match="pixels can only be given for dense"):
        sim.observe(d, t, poses, rng, dense=False, pixels=[[1.0, 1.0]])
    with pytest.raises(TypeError, match="observe: target must be"):
        sim.observe(d, "board", poses, rng)
    with pytest.raises(TypeError, match="observe: poses must be a list of single Pose"):
        sim.observe(d, t, [np.eye(4)], rng)
