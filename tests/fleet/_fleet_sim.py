"""Fleet test helpers: small simulated cameras and their ground truth."""

from __future__ import annotations

import numpy as np

#: 8 simulated cameras, different devices and seeds, small sessions (each < 1 s on a quiet core)
FLEET = [("pin1", "pinhole", 1), ("pin2", "pinhole", 2), ("fish1", "fisheye", 1), ("fish2", "fisheye", 2),
         ("fnc1", "fisheye-noncentral", 1), ("xslit2", "x-slit", 2), ("rig1", "stereo-rig", 1),
         ("mirror1", "spherical-mirror", 1)]


def fleet_jobs(names=None, **common):
    """Job dicts of ``FLEET`` (or the named subset): 6 images, every 16th pixel."""
    opts = {"images": 6, "step": 16, **common}
    return [dict(camera_id=cid, device=dev, seed=seed, **opts) for cid, dev, seed in FLEET
            if names is None or cid in names]


def kabsch_angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles between unit directions ``b`` and ``R a`` for the rotation R that best maps a onto
    b (a central camera's rays are known up to the frame of its reference image)."""
    u, _, vt = np.linalg.svd(b.T @ a)
    R = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    cos = np.clip(np.einsum("ij,ij->i", a @ R.T, b), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def comparable(records) -> list[dict]:
    """Records without what depends on where and when they ran."""
    return [{k: v for k, v in r.items() if k not in ("time_s", "worker", "reused")} for r in records]


def run_job_or_die(job, corners=None):
    """:func:`raycam.fleet.run_job`, except that a camera named ``doomed*`` kills its worker process."""
    import os

    from raycam.fleet import run_job

    if job["camera_id"].startswith("doomed"):
        os._exit(13)
    return run_job(job, corners)
