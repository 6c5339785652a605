import numpy as np
import pytest

from raycam.geometry import Pose, Rays


def test_construction_normalises(rng):
    r = Rays(rng.normal(size=(5, 3)), 3 * rng.normal(size=(5, 3)))
    assert np.allclose(np.linalg.norm(r.directions, axis=1), 1)
    assert len(r) == 5 and r.origins.shape == (5, 3)


def test_single_origin_broadcasts(rng):
    r = Rays([0, 0, 1], rng.normal(size=(4, 3)))
    assert np.allclose(r.origins, [0, 0, 1])


def test_errors():
    with pytest.raises(ValueError, match="Rays: directions must be non-zero.*row 1"):
        Rays(np.zeros((2, 3)), [[1, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match=r"Rays: origins must be finite, got NaN or inf at row 0"):
        Rays([[np.nan, 0, 0]], [[1, 0, 0]])
    with pytest.raises(ValueError, match="same shape"):
        Rays(np.zeros((2, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"Rays: directions must have shape"):
        Rays(np.zeros((2, 3)), np.ones((2, 2)))
    with pytest.raises(TypeError, match="numeric"):
        Rays("abc", [1, 0, 0])


def test_transform_and_distance(rng):
    X = rng.normal(size=(6, 3))
    o = rng.normal(size=(6, 3))
    r = Rays(o, X - o)
    assert np.allclose(r.distance_to_points(X), 0, atol=1e-14)
    assert np.allclose(r.points_at(r.closest_lambda(X)), X)
    pose = Pose.random(rng)
    r2 = r.transform(pose)
    assert np.allclose(r2.distance_to_points(pose.apply(X)), 0, atol=1e-13)
    assert len(Rays.concatenate([r, r2])) == 12
    assert len(r[1:3]) == 2


@pytest.mark.parametrize("scale", [1e-320, 1e-300, 1e-100, 1e100, 1e300, 1e307])
def test_extreme_direction_lengths_normalise(scale):
    from raycam.geometry import plucker_from_rays

    d = np.array([[1.0, 2.0, 2.0], [0.0, -3.0, 4.0]]) * scale
    unit = np.array([[1.0, 2.0, 2.0], [0.0, -3.0, 4.0]]) / [[3.0], [5.0]]
    r = Rays(np.zeros((2, 3)), d)
    assert np.allclose(r.directions, unit, rtol=1e-3 if scale < 1e-307 else 1e-15)
    L = plucker_from_rays(np.ones((2, 3)), d)
    assert np.allclose(L[:, :3], r.directions) and np.allclose(L[:, 3:], np.cross(np.ones(3), r.directions))


def test_extreme_magnitudes_errors_are_clear():
    from raycam.geometry import plucker_from_rays

    with pytest.raises(ValueError, match="Rays: directions must be non-zero, got a zero vector at row 1"):
        Rays(np.zeros((2, 3)), [[1.0, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match="plucker_from_rays: the moment .* overflows") as e:
        plucker_from_rays([[1.5e308, -1.5e308, 0.0]], [[1.0, 1.0, 0.0]])
    assert "NaN or inf" not in str(e.value) and "zero" not in str(e.value)


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e150, 1e300])
def test_plucker_from_points_any_scale(scale):
    from raycam.geometry import plucker_from_points

    p, q = np.array([0.0, 1.0, 0.0]), np.array([3.0, 1.0, 4.0])
    L = plucker_from_points(p * scale, q * scale)
    np.testing.assert_allclose(L[:3], [0.6, 0.0, 0.8])
    np.testing.assert_allclose(L[3:], np.cross(p * scale, [0.6, 0.0, 0.8]))


def test_plucker_from_points_overflow_is_clear():
    from raycam.geometry import plucker_from_points

    with pytest.raises(ValueError, match=r"plucker_from_points: q - p overflows") as e:
        plucker_from_points([-1e308, 0, 0], [1e308, 0, 0])
    assert "NaN or inf" not in str(e.value)
    with pytest.raises(ValueError, match="plucker_from_points: p and q coincide"):
        plucker_from_points([1.0, 2, 3], [1.0, 2, 3])
