"""A moving surround rig for the relative pose tests: 4 cameras 0.5 m from the rig centre looking
out at yaw 0, 90, 180, 270 deg, each match seen by the same camera at both times."""

from __future__ import annotations

import numpy as np

from raycam.geometry import Pose, so3_exp

F_PX = 800.0
HALF_FOV = np.deg2rad(38.5)  # 77 deg horizontal field of view
_YAW = np.deg2rad([0.0, 90.0, 180.0, 270.0])
RIG_FROM_CAM = np.array([[[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]] for a in _YAW])
CENTRES = 0.5 * RIG_FROM_CAM[:, :, 2]


def _in_view(X_rig, cam):
    Xc = (X_rig - CENTRES[cam]) @ RIG_FROM_CAM[cam]
    ok = Xc[:, 2] > 0.1
    with np.errstate(divide="ignore", invalid="ignore"):
        ok &= (np.abs(Xc[:, 0] / Xc[:, 2]) < np.tan(HALF_FOV)) & (np.abs(Xc[:, 1] / Xc[:, 2]) < 0.6)
    return ok


def surround_problem(rng, n, *, cameras=(0, 1, 2, 3), outliers=0.0, noise_px=0.0, rot_deg=15.0, t_norm=1.0,
                     depth=(2, 20), cross=0):
    """Ray pairs (rig frame at both times) of n points depth m away, the truth rig2_from_rig1 and the
    inlier mask. Motion: rot_deg about a random axis, |t| = t_norm. Noise: noise_px / 800 rad per
    direction axis; outliers: the direction at time 2 turned by up to 0.5 rad per axis.
    cross: that many matches whose time-2 ray is from another camera (not locally central)."""
    axis = rng.normal(size=3)
    gt = Pose(so3_exp(axis / np.linalg.norm(axis) * np.deg2rad(rot_deg)), t_norm * _unit(rng.normal(size=3)))
    per = -(-n // len(cameras))
    X1s, cams = [], []
    for cam in cameras:
        got = 0
        while got < per:
            d = RIG_FROM_CAM[cam] @ np.vstack([rng.uniform(-0.8, 0.8, 8 * per), rng.uniform(-0.6, 0.6, 8 * per),
                                               np.ones(8 * per)])
            X1 = CENTRES[cam] + rng.uniform(*depth, 8 * per)[:, None] * _unit(d.T)
            X1 = X1[_in_view(X1, cam) & _in_view(gt.apply(X1), cam)][: per - got]
            X1s.append(X1); cams.append(np.full(len(X1), cam))
            got += len(X1)
    X1, cam1 = np.concatenate(X1s)[:n], np.concatenate(cams)[:n]
    cam2 = cam1.copy()
    if cross:
        cam2[:cross] = cameras[1]
    X2 = gt.apply(X1)
    o1, o2 = CENTRES[cam1], CENTRES[cam2]
    s = noise_px / F_PX
    d1 = _unit(X1 - o1 + rng.normal(0, s, X1.shape) * np.linalg.norm(X1 - o1, axis=1, keepdims=True))
    d2 = _unit(X2 - o2 + rng.normal(0, s, X2.shape) * np.linalg.norm(X2 - o2, axis=1, keepdims=True))
    inl = np.ones(n, dtype=bool)
    bad = rng.choice(n, int(round(outliers * n)), replace=False)
    d2[bad] = _unit(d2[bad] + rng.uniform(-0.5, 0.5, (len(bad), 3)))
    inl[bad] = False
    return o1, d1, o2, d2, gt, inl


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_covariances(rng, n, directions=None):
    """(n,3,3) random anisotropic SPD matrices (variances 0.1-10 along random axes), for
    estimate_relative_pose's ray_covariances; rank 2 across the given directions."""
    Q = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    C = np.einsum("nij,nj,nkj->nik", Q, rng.uniform(0.1, 10.0, (n, 3)), Q)
    if directions is not None:
        u = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        P = np.eye(3) - u[:, :, None] * u[:, None, :]
        C = P @ C @ P
    return 0.5 * (C + C.transpose(0, 2, 1))
