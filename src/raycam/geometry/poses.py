"""Rigid poses and SO(3).

Convention (DESIGN.md): a pose named ``b_from_a`` maps coordinates of frame a into frame b,
``x_b = R @ x_a + t``. Composition reads right to left: ``c_from_b @ b_from_a == c_from_a``.
Rotation vectors are axis * angle (radians). Quaternions carry their component order in the
name (``wxyz`` as PoseLib, ``xyzw`` as COLMAP/scipy).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array

__all__ = [
    "Pose",
    "hat",
    "so3_exp",
    "so3_log",
    "project_to_so3",
    "rotation_angle",
    "quat_wxyz_to_matrix",
    "matrix_to_quat_wxyz",
    "MAX_ROTVEC_COMPONENT",
    "rotation_defect",
]

#: the largest rotation-vector component so3_exp takes: beyond ~1.3e154 rad the squared angle
#: overflows and the rotation was NaN, silently (a finite angle that large means nothing anyway)
MAX_ROTVEC_COMPONENT = 1e150


def hat(v: ArrayLike) -> NDArray[np.float64]:
    """Skew-symmetric matrices [v]x with [v]x @ u == v x u; (...,3) -> (...,3,3)."""
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros(v.shape + (3,), dtype=np.float64)
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def so3_exp(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues' formula, (...,3) -> (...,3,3); Taylor series near zero angle."""
    w = as_float_array("so3_exp", "rotvec", rotvec)
    if w.shape[-1:] != (3,):
        raise ValueError(f"so3_exp: rotvec must have shape (...,3), got {w.shape}")
    if w.size and np.abs(w).max() > MAX_ROTVEC_COMPONENT:
        bad = np.argwhere(np.abs(w) > MAX_ROTVEC_COMPONENT)[0][:-1]
        raise ValueError(f"so3_exp: rotvec must have components of at most {MAX_ROTVEC_COMPONENT:g} rad, got "
                         f"{np.abs(w).max():g} at index {tuple(int(i) for i in bad)}")
    theta2 = np.einsum("...i,...i->...", w, w)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-8
    safe = np.where(small, 1.0, theta)
    # sin(x)/x and (1-cos x)/x^2, with series where x is tiny (errors below 1e-17 there)
    with np.errstate(over="ignore"):  # the series' theta2**2, discarded where theta is large
        a = np.where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, np.sin(safe) / safe)
        b = np.where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = hat(w)
    KK = K @ K
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * KK


def so3_log(R: ArrayLike) -> NDArray[np.float64]:
    """Rotation vectors of rotation matrices, (...,3,3) -> (...,3), angle in [0, pi].

    Stable everywhere: near 0 by the series of theta/sin(theta); near pi the axis is read
    from the symmetric part (R + R^T)/2 = cos(theta) I + (1 - cos(theta)) a a^T, its sign from
    the antisymmetric part.
    """
    R = as_float_array("so3_log", "R", R)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"so3_log: R must have shape (...,3,3), got {R.shape}")
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos_t = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    # 2 sin(theta) a = vee(R - R^T)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin_t = 0.5 * np.linalg.norm(v, axis=-1)
    theta = np.arctan2(sin_t, cos_t)
    out = np.empty(v.shape, dtype=np.float64)
    near_pi = cos_t < -0.99
    regular = ~near_pi
    if np.any(regular):
        th = theta[regular]
        st = sin_t[regular]
        small = th < 1e-6
        factor = np.where(small, 0.5 + th * th / 12.0, th / (2.0 * np.where(small, 1.0, st)))
        out[regular] = factor[:, None] * v[regular] if v.ndim > 1 else factor * v
    if np.any(near_pi):
        Rp = R[near_pi] if R.ndim > 2 else R[None]
        thp = theta[near_pi] if theta.ndim else np.atleast_1d(theta)
        vp = v[near_pi] if v.ndim > 1 else v[None]
        S = 0.5 * (Rp + np.swapaxes(Rp, -1, -2))
        cos_p = np.cos(thp)
        aat = (S - cos_p[:, None, None] * np.eye(3)) / (1.0 - cos_p)[:, None, None]
        # the column of a a^T with the largest diagonal gives a (up to sign) robustly
        idx = np.argmax(np.einsum("...ii->...i", aat), axis=-1)
        axis = aat[np.arange(len(idx)), :, idx]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.sign(np.einsum("...i,...i->...", axis, vp))
        sign[sign == 0] = 1.0
        res = axis * (sign * thp)[:, None]
        if R.ndim > 2:
            out[near_pi] = res
        else:
            out = res[0]
    return out


def project_to_so3(A: ArrayLike) -> NDArray[np.float64]:
    """Nearest rotation (Frobenius) to each 3x3 matrix: U diag(1,1,det(UV^T)) V^T."""
    A = np.asarray(A, dtype=np.float64)
    U, _, Vt = np.linalg.svd(A)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    D = np.ones(A.shape[:-2] + (3,))
    D[..., 2] = d
    return (U * D[..., None, :]) @ Vt


def rotation_angle(R: ArrayLike) -> NDArray[np.float64] | float:
    """Angle (radians) of each rotation, (...,3,3) -> (...)."""
    return np.linalg.norm(so3_log(R), axis=-1)


def quat_wxyz_to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternions (...,4) in w,x,y,z order -> (...,3,3). Normalises the input."""
    q = as_float_array("quat_wxyz_to_matrix", "q", q)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quat_wxyz_to_matrix: q must have shape (...,4), got {q.shape}")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("quat_wxyz_to_matrix: q must be non-zero")
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    R = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    )
    return R.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat_wxyz(R: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (...,3,3) -> unit quaternions (...,4) w,x,y,z with w >= 0."""
    w = so3_log(R)
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    half = 0.5 * theta
    small = theta < 1e-8
    s = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    q = np.concatenate([np.cos(half), s * w], axis=-1)
    q = np.where(q[..., :1] < 0, -q, q)
    return q


def rotation_defect(R: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Which of the matrices ``R`` (...,3,3) are no rotation, and each one's ``|R^T R - I|``.

    A matrix is refused (True) when ``|R^T R - I| > 1e-6`` (not orthonormal) or its determinant
    is negative (a reflection): the check of :class:`Pose` and of every pose matrix a user gives.
    """
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    return (err > 1e-6) | (np.linalg.det(R) < 0), err


class Pose:
    """A rigid transform ``b_from_a``: ``x_b = R @ x_a + t``.

    Holds one pose (R (3,3), t (3,)) or a batch (R (B,3,3), t (B,3)). Immutable by convention.

    Example:
        >>> cam_from_world = Pose.from_rotvec([0, 0, np.pi / 2], [1, 0, 0])
        >>> cam_from_world.apply([[1, 0, 0]])
        array([[1., 1., 0.]])
    """

    __slots__ = ("R", "t")

    # ``check``: verify that R is a rotation and everything is finite (public construction);
    # the library passes check=False for values it computed itself.
    def __init__(self, R: ArrayLike | None = None, t: ArrayLike | None = None, *, check: bool = True):
        if R is None:
            R = np.eye(3)
        # check=False is for trusted internal values: it also lets NaN through (batches where
        # some poses are unknown, e.g. images a calibration could not pose)
        R = as_float_array("Pose", "R", R, [(3, 3), (None, 3, 3)], finite=check)
        if t is None:
            t = np.zeros(R.shape[:-1])
        t = as_float_array("Pose", "t", t, [(3,), (None, 3)], finite=check)
        if R.shape[:-1] != t.shape:
            raise ValueError(f"Pose: R {R.shape} and t {t.shape} do not describe the same number of poses")
        if check:
            bad, err = rotation_defect(R)
            if np.any(bad):
                raise ValueError(f"Pose: R must be a rotation matrix (orthonormal, det +1); |R^T R - I| = {err.max():.2e}")
        self.R = R
        self.t = t

    # construction -------------------------------------------------------------------------
    @classmethod
    def identity(cls, n: int | None = None) -> "Pose":
        if n is None:
            return cls(np.eye(3), np.zeros(3), check=False)
        return cls(np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)), check=False)

    @classmethod
    def from_matrix(cls, M: ArrayLike) -> "Pose":
        """From a 3x4 [R|t] or a 4x4 homogeneous matrix (or batches of them)."""
        M = as_float_array("Pose.from_matrix", "M", M, [(3, 4), (4, 4), (None, 3, 4), (None, 4, 4)])
        if M.shape[-2] == 4 and not np.allclose(M[..., 3, :], [0, 0, 0, 1]):
            raise ValueError("Pose.from_matrix: the last row of a 4x4 matrix must be [0, 0, 0, 1]")
        return cls(M[..., :3, :3], M[..., :3, 3])

    @classmethod
    def from_rotvec(cls, rotvec: ArrayLike, t: ArrayLike | None = None) -> "Pose":
        R = so3_exp(rotvec)
        return cls(R, t, check=False)

    @classmethod
    def from_quat(cls, *, wxyz: ArrayLike | None = None, xyzw: ArrayLike | None = None,
                  t: ArrayLike | None = None) -> "Pose":
        """From a quaternion given by name with its order: ``wxyz=`` or ``xyzw=``."""
        if (wxyz is None) == (xyzw is None):
            raise ValueError("Pose.from_quat: give exactly one of wxyz= or xyzw=")
        if wxyz is None:
            q = as_float_array("Pose.from_quat", "xyzw", xyzw)
            wxyz = np.concatenate([q[..., 3:], q[..., :3]], axis=-1)
        return cls(quat_wxyz_to_matrix(wxyz), t, check=False)

    @classmethod
    def random(cls, rng: np.random.Generator, n: int | None = None, *, max_angle: float = np.pi,
               translation_scale: float = 1.0) -> "Pose":
        """Random rotations (uniform axis, angle up to ``max_angle``) and Gaussian translations."""
        shape = (3,) if n is None else (n, 3)
        axis = rng.normal(size=shape)
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        angle = rng.uniform(0.0, max_angle, size=shape[:-1] + (1,))
        return cls(so3_exp(axis * angle), rng.normal(size=shape) * translation_scale, check=False)

    # views --------------------------------------------------------------------------------
    @property
    def is_batch(self) -> bool:
        return self.R.ndim == 3

    def __len__(self) -> int:
        if not self.is_batch:
            raise TypeError("a single Pose has no len(); it is not a batch")
        return self.R.shape[0]

    def __getitem__(self, i: Any) -> "Pose":
        if not self.is_batch:
            raise TypeError("a single Pose cannot be indexed")
        return Pose(self.R[i], self.t[i], check=False)

    def matrix(self) -> NDArray[np.float64]:
        """3x4 [R|t] (batched: (B,3,4))."""
        return np.concatenate([self.R, self.t[..., None]], axis=-1)

    def matrix4(self) -> NDArray[np.float64]:
        """4x4 homogeneous matrix (batched: (B,4,4))."""
        M = np.zeros(self.R.shape[:-2] + (4, 4))
        M[..., :3, :3] = self.R
        M[..., :3, 3] = self.t
        M[..., 3, 3] = 1.0
        return M

    def rotvec(self) -> NDArray[np.float64]:
        return so3_log(self.R)

    def to_quat_wxyz(self) -> NDArray[np.float64]:
        return matrix_to_quat_wxyz(self.R)

    def to_quat_xyzw(self) -> NDArray[np.float64]:
        q = matrix_to_quat_wxyz(self.R)
        return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)

    @property
    def center(self) -> NDArray[np.float64]:
        """Origin of frame a expressed in frame b's inverse: the position -R^T t (camera centre
        in world coordinates for ``cam_from_world``)."""
        return -np.einsum("...ji,...j->...i", self.R, self.t)

    # algebra ------------------------------------------------------------------------------
    def inverse(self) -> "Pose":
        Rt = np.swapaxes(self.R, -1, -2)
        return Pose(Rt, -np.einsum("...ij,...j->...i", Rt, self.t), check=False)

    def __matmul__(self, other: "Pose") -> "Pose":
        """``c_from_b @ b_from_a -> c_from_a`` (batches broadcast elementwise)."""
        if not isinstance(other, Pose):
            return NotImplemented
        R = self.R @ other.R
        t = np.einsum("...ij,...j->...i", self.R, other.t) + self.t
        return Pose(R, t, check=False)

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map points from frame a to frame b.

        Single pose: points (N,3) or (3,). Batch of B poses: points (B,3) (one point per pose)
        or (B,N,3).
        """
        p = as_float_array("Pose.apply", "points", points)
        if self.is_batch:
            if p.ndim == 2 and p.shape == (self.R.shape[0], 3):
                return np.einsum("bij,bj->bi", self.R, p) + self.t
            if p.ndim == 3 and p.shape[0] == self.R.shape[0] and p.shape[2] == 3:
                return np.einsum("bij,bnj->bni", self.R, p) + self.t[:, None, :]
            raise ValueError(f"Pose.apply: a batch of {self.R.shape[0]} poses needs points of shape (B,3) or (B,N,3), got {p.shape}")
        if p.shape[-1:] != (3,) or p.ndim > 2:
            raise ValueError(f"Pose.apply: points must have shape (N,3) or (3,), got {p.shape}")
        return p @ self.R.T + self.t

    def apply_rotation(self, vectors: ArrayLike) -> NDArray[np.float64]:
        """Rotate direction vectors (N,3) (no translation)."""
        v = as_float_array("Pose.apply_rotation", "vectors", vectors)
        if self.is_batch:
            return np.einsum("bij,bj->bi", self.R, v) if v.ndim == 2 else np.einsum("bij,bnj->bni", self.R, v)
        return v @ self.R.T

    def distance_to(self, other: "Pose") -> tuple[NDArray[np.float64] | float, NDArray[np.float64] | float]:
        """(rotation angle in radians, translation distance) between two poses."""
        dR = np.swapaxes(self.R, -1, -2) @ other.R
        ang = rotation_angle(dR)
        dt = np.linalg.norm(self.t - other.t, axis=-1)
        return (float(ang) if np.ndim(ang) == 0 else ang), (float(dt) if np.ndim(dt) == 0 else dt)

    def __repr__(self) -> str:
        if self.is_batch:
            return f"Pose(batch of {self.R.shape[0]})"
        rv = self.rotvec()
        return f"Pose(rotvec={np.array2string(rv, precision=6)}, t={np.array2string(self.t, precision=6)})"
