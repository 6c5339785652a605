"""Checks that a successful :class:`raycam.calib.Calibration` is usable (issues 10 and 12).

``success`` must mean usable: a result that cannot be saved, or that sits in a degenerate
minimum of the ray-point cost, becomes a failed status with a named reason. The failed result
keeps its rays and poses for inspection (``success`` False, ``status`` the reason).

Two failure modes were measured in the per-pixel route:

- ``TOO_FEW_POINTS``: the final bundle adjustment had no ray to adjust (every image but the
  reference sees fewer than ``MIN_BUNDLE_POINTS`` points of shared rays), so the statistics are
  NaN and the camera file refuses them (``raycam calibrate --device
  hyperbolic-mirror-misaligned --images 6 --step 16 --seed 1``); ``NOT_FINITE``: any other
  non-finite centre, ray or pose in a result.
- ``CENTRE_ON_BOARD_PLANE``: a ray-point bundle adjustment of planar grids can lower its cost
  to almost nothing by turning every grid plane through the optical centre: every ray then lies
  in its grid's plane and meets its points. Measured from a central planar start 10 deg off at
  1 px noise (hyperbolic mirror, 16 images, every 6th pixel) and from a central start of a
  three-camera rig (the central model does not fit it, the start is 20-50 deg off): the centre
  went to z = 0 in every grid frame, poses 125-158 deg off, ray errors 63-72 deg.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

__all__ = ["image_orientations", "IN_PLANE_SINE", "IN_PLANE_SHARE", "MAX_REFINEMENT_DRIFT_DEG", "collapse_share", "refinement_drift_deg",
           "refinement_kept", "usable"]

#: an observation's ray lies "in its grid's plane" when the sine of the angle between them is
#: below this
IN_PLANE_SINE = 0.01
#: a calibration whose observations lie in their grid planes at least this often collapsed
IN_PLANE_SHARE = 0.5
#: a non-central refinement of a central start fails (``REFINEMENT_DRIFTED``) when it turns the
#: median pose more than this far from the start. Measured (benchmarks/calib_checks.py): good
#: refinements move the poses by at most a few degrees; the drifted ones of small sessions
#: (4-5 images, LOW_OVERLAP) by 60-130 deg, with rays still near the central ones
MAX_REFINEMENT_DRIFT_DEG = 20.0


#: at most this many pixels per image enter the orientation reading (a subsample of dense data)
ORIENTATION_MAX_PIXELS = 2000


def image_orientations(corr) -> np.ndarray:
    """Per image of a planar target: +1 if the image shows the board's x and y axes with the
    orientation of a lens (not mirrored) camera on the board's -z side, -1 if mirrored, 0 if
    not readable (no pixel positions, fewer than 3 points, a tie).

    The rule (camera frame x right, y down, z forward; :func:`raycam.capture.real.camera_side`
    reads it from an affine fit): a lens camera on the -z side maps the board's (x, y) to
    (u, v) with a positive Jacobian determinant. Read here locally, so that a rig image or a
    fisheye past 180 deg is read right: the sign of ``det(d uv) det(d xy)`` over the triangles
    of a Delaunay triangulation of the image's pixels, by majority. A mirrored image is a lens
    camera on the +z side (or a board with mirrored coordinates (x, -y)) or a catadioptric
    camera (one mirror) on the -z side: the two are mirror images of each other with the same
    residual, so the data alone cannot tell them apart.
    """
    from scipy.spatial import Delaunay, QhullError

    out = np.zeros(corr.n_images, np.int64)
    if corr.pixel_positions is None:
        return out
    for j, im in enumerate(corr.images):
        ok = np.flatnonzero(im.valid)
        if ok.size > ORIENTATION_MAX_PIXELS:
            ok = ok[np.linspace(0, ok.size - 1, ORIENTATION_MAX_PIXELS).astype(int)]
        if ok.size < 3:
            continue
        uv = corr.pixel_positions[im.pixel_ids[ok]]
        xy = im.object_points[ok, :2]
        try:
            tri = Delaunay(uv).simplices
        except (QhullError, ValueError):
            continue
        def det(a):
            e1, e2 = a[tri[:, 1]] - a[tri[:, 0]], a[tri[:, 2]] - a[tri[:, 0]]
            return e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        out[j] = int(np.sign(np.sum(np.sign(det(uv) * det(xy)))))
    return out


def collapse_share(cal, P: np.ndarray, V: np.ndarray) -> float:
    """Share of the posed observations whose ray lies in its grid's plane (planar grids).

    For an observation of pixel i in image j: ``|n_j . d_i| < IN_PLANE_SINE`` with ``n_j`` the
    grid normal (``ref_from_object`` R_j e_z) and ``d_i`` the unit ray direction, and the ray's
    origin within ``IN_PLANE_SINE`` scene sizes of the plane (a ray merely parallel to a grid
    does not meet its points). NaN when nothing is observed.
    """
    idx = np.flatnonzero(cal.posed)
    if not (V[idx] & cal.valid[None]).any():
        return float("nan")
    d = np.nan_to_num(cal.rays.directions / np.linalg.norm(cal.rays.directions, axis=1, keepdims=True))
    o = np.nan_to_num(cal.rays.origins)
    # per posed image, only its observed pixels (dense data: ~1/4 of the images x pixels array)
    lo, hi, flat, seen = np.full(3, np.inf), np.full(3, -np.inf), [], 0
    for j in idx:
        sel = np.flatnonzero(V[j] & cal.valid)
        if not sel.size:
            continue
        R, t = cal.ref_from_object.R[j], cal.ref_from_object.t[j]
        X = P[j, sel] @ R.T + t
        lo, hi = np.minimum(lo, X.min(axis=0)), np.maximum(hi, X.max(axis=0))
        n = R[:, 2]  # the grid normal, reference frame
        flat.append((np.abs(d[sel] @ n), np.abs(o[sel] @ n - n @ t)))
        seen += sel.size
    size = float(np.linalg.norm(hi - lo)) or 1.0
    return sum(int(np.count_nonzero((sine < IN_PLANE_SINE) & (height < IN_PLANE_SINE * size)))
               for sine, height in flat) / seen


def _finite(cal) -> str | None:
    """The first non-finite quantity of a successful calibration, named; None if all finite."""
    s = cal.statistics
    if cal.bundle is None or cal.bundle.status == "no_rays" or s is None or not np.isfinite(s.rms):
        return ("the final bundle adjustment had no ray to adjust: no image other than the reference sees enough "
                "points of rays that other images see too, so the calibration is not determined")
    if cal.centre is not None and not np.all(np.isfinite(cal.centre)):
        return "the optical centre is not finite"
    ok = cal.valid
    if not (np.all(np.isfinite(cal.rays.origins[ok])) and np.all(np.isfinite(cal.rays.directions[ok]))):
        return "a calibrated ray is not finite"
    if not (np.all(np.isfinite(cal.ref_from_object.R[cal.posed])) and np.all(np.isfinite(cal.ref_from_object.t[cal.posed]))):
        return "a posed image has a non-finite pose"
    return None


def usable(cal, P: np.ndarray, V: np.ndarray, planar: bool):
    """``cal`` if it is not successful or is usable, else a failed copy naming the reason.

    Args:
        cal: a :class:`raycam.calib.Calibration`.
        P, V: the dense observations ``corr.dense()`` it was calibrated from.
        planar: the object is a planar grid (``corr.planar``).
    """
    if not cal.success:
        return cal
    why = _finite(cal)
    if why is not None:
        status = "TOO_FEW_POINTS" if why.startswith("the final bundle") else "NOT_FINITE"
        return replace(cal, success=False, status=status, diagnosis=f"{why}; {cal.diagnosis}")
    if planar:
        share = collapse_share(cal, P, V)
        if share >= IN_PLANE_SHARE:
            why = (f"{100 * share:.0f} % of the observations lie on rays inside their grid's plane: the bundle "
                   f"adjustment collapsed onto the degenerate minimum where every grid plane passes through the "
                   f"camera (every ray meets its points), not a calibration; the start was too far off (too much "
                   f"noise or too little overlap, or a camera the {cal.model} model does not fit)")
            return replace(cal, success=False, status="CENTRE_ON_BOARD_PLANE", diagnosis=f"{why}; {cal.diagnosis}")
    return cal


def refinement_drift_deg(start, result) -> float:
    """Median rotation (deg) between the poses of a start and of its refinement, over the images
    both posed other than the reference (the two share their reference frame); NaN if none."""
    from ..geometry import rotation_angle

    both = start.posed & result.posed
    both[result.reference_image] = False
    if not both.any():
        return float("nan")
    dR = np.einsum("jba,jbc->jac", start.ref_from_object.R[both], result.ref_from_object.R[both])
    return float(np.degrees(np.median(rotation_angle(dR))))


def refinement_kept(start, result):
    """``result`` (a non-central refinement of the central calibration ``start``), or a failed
    ``REFINEMENT_DRIFTED`` copy when it turned the poses far from the start: a refinement of a
    (nearly) central camera is a small correction; a large turn is a wrong minimum that the
    free two-point lines of pixels seen in few images allow."""
    if not (result.success and start.success) or start.reference_image != result.reference_image:
        return result
    drift = refinement_drift_deg(start, result)
    if not drift > MAX_REFINEMENT_DRIFT_DEG:
        return result
    why = (f"the non-central refinement turned the poses by {drift:.0f} deg (median) from the central start "
           f"(more than {MAX_REFINEMENT_DRIFT_DEG:.0f}): a wrong minimum, not a correction; use the central model "
           f"or images that overlap more")
    return replace(result, success=False, status="REFINEMENT_DRIFTED", diagnosis=f"{why}; {result.diagnosis}")
