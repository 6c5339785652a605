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
