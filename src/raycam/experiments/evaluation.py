"""Errors of a calibration against the simulator's ground truth."""

from __future__ import annotations

import numpy as np

from ..geometry import Pose

__all__ = ["calibration_errors"]


def calibration_errors(cal, corr, dev, cam_from_target: list[Pose]) -> dict:
    """Angular and positional errors of the recovered rays, and pose errors.

    The calibration lives in the object frame of its reference image k; the truth maps it to
    the device frame by ``cam_from_target[k]``. A recovered ray is compared with the device's
    ray of the same pixel: the angle between them, and the distance between the two lines at
    the points where the true ray meets the calibration object in the images (the working
    range). Poses are compared relative to the reference image.

    Returns:
        dict with ``ray_angle_deg`` (median, p90, max), ``ray_distance`` (median, p90; object
        units), ``rotation_deg`` and ``translation`` (median, max over the posed images other
        than the reference), and the counts.
    """
    if not cal.success:
        return {"success": False}
    k = cal.reference_image
    dev_from_ref = cam_from_target[k]
    ok = cal.valid
    px = corr.pixel_positions[ok]
    truth, tv = dev.rays(px)
    o = dev_from_ref.apply(cal.rays.origins[ok])
    d = dev_from_ref.apply_rotation(cal.rays.directions[ok])
    cosang = np.abs(np.einsum("ij,ij->i", d, truth.directions))
    ang = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    # distance of the recovered line from the observed points mapped by the TRUE poses
    P, V = corr.dense()
    ids = np.flatnonzero(ok)
    dist = []
    for j in range(len(cam_from_target)):
        sel = V[j, ids]
        if not sel.any():
            continue
        X = cam_from_target[j].apply(P[j, ids[sel]])
        dist.append(np.linalg.norm(np.cross(X - o[sel], d[sel]), axis=1))
    dist = np.concatenate(dist) if dist else np.array([np.nan])
    rot, trans = [], []
    for j in np.flatnonzero(cal.posed):
        if j == k:
            continue
        true_rel = cam_from_target[k].inverse() @ cam_from_target[j]
        a, dt = true_rel.distance_to(cal.ref_from_object[int(j)])
        rot.append(np.degrees(a))
        trans.append(dt)
    rot, trans = np.array(rot or [np.nan]), np.array(trans or [np.nan])
    return {
        "success": True,
        "rays": int(ok.sum()),
        "images_posed": int(cal.posed.sum()),
        "ray_angle_deg": {"median": float(np.median(ang)), "p90": float(np.percentile(ang, 90)), "max": float(ang.max())},
        "ray_distance": {"median": float(np.median(dist)), "p90": float(np.percentile(dist, 90))},
        "rotation_deg": {"median": float(np.median(rot)), "max": float(np.max(rot))},
        "translation": {"median": float(np.median(trans)), "max": float(np.max(trans))},
    }
