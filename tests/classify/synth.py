"""Synthetic ray sets for every class of seed Table 1, built from their defining entities.

Noise model (the one ``classify`` assumes, docs/classify.md): each ray is re-drawn through two
of its points ("anchors"), each displaced by isotropic N(0, sigma^2 I3). The anchors are the
places where the ray meets the entities of its class (or, for planar and angular conditions,
points one scene scale apart), so the displacement there is sigma per perpendicular axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from raycam.geometry import Rays, plucker_from_points

SCALE = 1.0  # scene scale passed to classify


@dataclass
class RaySet:
    name: str            # true class
    a: np.ndarray        # (N,3) first anchor of each ray
    b: np.ndarray        # (N,3) second anchor
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    lines: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))   # [d, m], unit d
    plane: tuple | None = None    # (n, c) for the planar classes

    def rays(self, sigma: float = 0.0, rng: np.random.Generator | None = None) -> Rays:
        a, b = self.a, self.b
        if sigma > 0:
            a = a + sigma * rng.standard_normal(a.shape)
            b = b + sigma * rng.standard_normal(b.shape)
        return Rays(a, b - a)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_unit(rng, n):
    return _unit(rng.standard_normal((n, 3)))


def _forward_cone(rng, n, axis, half_angle=1.0):
    """Unit directions within ``half_angle`` rad of ``axis``."""
    axis = _unit(np.asarray(axis, float))
    u = _unit(np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0]))
    v = np.cross(axis, u)
    th = half_angle * np.sqrt(rng.uniform(0, 1, n))
    ph = rng.uniform(0, 2 * np.pi, n)
    return (np.cos(th)[:, None] * axis + np.sin(th)[:, None] * (np.cos(ph)[:, None] * u + np.sin(ph)[:, None] * v))


def _in_plane(rng, n, normal):
    normal = _unit(np.asarray(normal, float))
    u = _unit(np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0]))
    v = np.cross(normal, u)
    return u, v


def central(rng, n=200):
    C = rng.uniform(-0.5, 0.5, 3)
    d = _forward_cone(rng, n, rng.standard_normal(3))
    return RaySet("central", C + 0 * d, C + SCALE * d, points=C[None])


def axial(rng, n=200):
    p0, a = rng.uniform(-0.3, 0.3, 3), _unit(rng.standard_normal(3))
    P = p0 + rng.uniform(-1, 1, (n, 1)) * a
    d = _random_unit(rng, n)
    return RaySet("axial", P, P + SCALE * d, lines=plucker_from_points(p0, p0 + a)[None])


def _skew_lines(rng):
    p1, p2 = rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3) + [0, 0, 0.8]
    a1 = _unit(rng.standard_normal(3))
    a2 = _unit(np.cross(a1, rng.standard_normal(3)) + 0.3 * a1)
    return p1, a1, p2, a2


def x_slit(rng, n=200):
    p1, a1, p2, a2 = _skew_lines(rng)
    P = p1 + rng.uniform(-1, 1, (n, 1)) * a1
    Q = p2 + rng.uniform(-1, 1, (n, 1)) * a2
    lines = np.stack([plucker_from_points(p1, p1 + a1), plucker_from_points(p2, p2 + a2)])
    return RaySet("x-slit", P, Q, lines=lines)


def pushbroom(rng, n=200):
    """x-slit with one slit at infinity: rays meet the motion line and are parallel to a plane."""
    p1, a1 = rng.uniform(-0.3, 0.3, 3), _unit(rng.standard_normal(3))
    nrm = _unit(a1 + 0.5 * _random_unit(rng, 1)[0])
    u, v = _in_plane(rng, n, nrm)
    P = p1 + rng.uniform(-1, 1, (n, 1)) * a1
    ang = rng.uniform(-1.2, 1.2, (n, 1))
    d = np.cos(ang) * u + np.sin(ang) * v
    lines = np.stack([plucker_from_points(p1, p1 + a1), np.concatenate([np.zeros(3), nrm])])
    return RaySet("x-slit", P, P + SCALE * d, lines=lines)


def central_1d(rng, n=200):
    C = rng.uniform(-0.5, 0.5, 3)
    nrm = _random_unit(rng, 1)[0]
    u, v = _in_plane(rng, n, nrm)
    ang = rng.uniform(-1.0, 1.0, (n, 1))
    d = np.cos(ang) * u + np.sin(ang) * v
    return RaySet("central-1d", C + 0 * d, C + SCALE * d, points=C[None], plane=(nrm, float(nrm @ C)))


def single_ray(rng, n=200):
    p, e = rng.uniform(-0.3, 0.3, 3), _random_unit(rng, 1)[0]
    A = np.repeat((p - SCALE * e)[None], n, axis=0)
    return RaySet("single-ray", A, A + 2 * SCALE * e, lines=plucker_from_points(p, p + e)[None])


def noncentral_1d(rng, n=200):
    """Random lines of a plane; anchors at each line's point nearest the plane centre and one
    scene scale further along it (the plane residual's points: the origin and o + s d)."""
    nrm = _random_unit(rng, 1)[0]
    c = 0.2
    u, v = _in_plane(rng, n, nrm)
    uv = rng.uniform(-1, 1, (n, 2))
    P = c * nrm + uv[:, :1] * u + uv[:, 1:] * v
    ang = rng.uniform(0, 2 * np.pi, (n, 1))
    d = np.cos(ang) * u + np.sin(ang) * v
    F = P - np.einsum("ij,ij->i", P - c * nrm, d)[:, None] * d
    return RaySet("noncentral-1d", F, F + SCALE * d, plane=(nrm, c))


def two_coplanar_lines(rng, n=200):
    base = noncentral_1d(rng, n - n // 2)
    nrm, c = base.plane
    u, v = _in_plane(rng, n, nrm)
    X = c * nrm + 0.2 * u - 0.1 * v
    d = _forward_cone(rng, n // 2, nrm + 0.3 * u, 0.8)
    return RaySet("two-coplanar-lines", np.concatenate([base.a, X + 0 * d]), np.concatenate([base.b, X + SCALE * d]),
                  points=X[None], plane=(nrm, c))


def noncentral(rng, n=200):
    P = rng.uniform(-1, 1, (n, 3))
    Q = rng.uniform(-1, 1, (n, 3)) + [0, 0, 1.5]
    return RaySet("noncentral", P, Q)


def orthographic(rng, n=200):
    """All rays parallel: central with the centre at infinity (direction e)."""
    e = _random_unit(rng, 1)[0]
    u, v = _in_plane(rng, n, e)
    uv = rng.uniform(-1, 1, (n, 2))
    P = uv[:, :1] * u + uv[:, 1:] * v
    return RaySet("central", P, P + SCALE * e, points=np.zeros((0, 3)))


GENERATORS = {
    "central": central, "axial": axial, "x-slit": x_slit, "pushbroom": pushbroom,
    "central-1d": central_1d, "single-ray": single_ray, "noncentral-1d": noncentral_1d,
    "two-coplanar-lines": two_coplanar_lines, "noncentral": noncentral, "orthographic": orthographic,
}
