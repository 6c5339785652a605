"""Seed Table 5: a three-camera rig calibrated as ONE non-central camera, against per-camera
plane-based calibration.

The rig's three pinholes (side by side in one image, :func:`raycam.sim.device`
``"three-camera-rig"``) see the same grid at a few positions in front of the rig. raycam
calibrates the concatenated image as one generic non-central camera (seed section 3, dense
correspondences). The reference is plane-based calibration (Zhang 2000) of each camera on its
own, OpenCV's ``cv2.calibrateCamera`` on the grid corners it sees (sparse observations),
which uses the knowledge that the cameras are pinholes.

In both, grid 1 fixes the frame. For grids 2 and 3 the table gives the angle (rad) of the
relative rotation between the two methods' ``grid1_from_grid_j`` and the distance between the
grid's centre of gravity mapped by both (% of the scene size). "Center" is the distance between
the camera's optical centre from plane-based calibration and the point closest (least squares)
to the raycam rays of that camera's sub-image. Beyond the seed, both methods are also compared
with the ground truth.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Pose, so3_exp
from .common import GRID, markdown_table, percent, pyplot, save_figure, simulate_calibration

__all__ = ["rig_poses", "plane_based", "rig_centres", "run", "format_table", "to_markdown", "plot"]

DEVICE = "three-camera-rig"
#: multi-camera devices: their grids are placed by :func:`rig_poses` (seen by every camera)
RIGS = ("stereo-rig", "three-camera-rig")


def _pinhole_flags() -> int:
    import cv2

    # the cameras are known to be pinholes: no distortion, square pixels left free (f_x, f_y)
    return (cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3)


def rig_poses(n: int, rng: np.random.Generator, target) -> list[Pose]:
    """``n`` grid poses seen by all three cameras: centred ahead of the rig at 0.45-0.8 m,
    tilted by 0.3-0.5 rad about alternating axes (depth variation for the non-central method)."""
    poses = []
    for k, z in enumerate(np.linspace(0.45, 0.8, n)):
        ang = rng.uniform(0.3, 0.5) * (1 if k % 2 else -1)
        axis = np.array([1.0, 0.0, 0.0]) if k % 3 == 0 else np.array([0.3, 1.0, 0.0])
        R = so3_exp(ang * axis / np.linalg.norm(axis)) @ so3_exp([0.0, 0.0, rng.uniform(-0.3, 0.3)])
        centre = np.array([rng.uniform(-0.03, 0.03), -0.04 + rng.uniform(-0.03, 0.03), z])
        poses.append(Pose(R, centre - R @ target.center, check=False))
    return poses


def plane_based(dev, target, poses, rng, noise_px: float) -> list[dict]:
    """Per camera: OpenCV plane-based calibration from the corners it sees in each image.

    Returns per camera a dict with ``cam_from_grid`` (list of Pose or None per image), ``K``,
    ``rms_px`` (OpenCV's reprojection RMS), or ``None`` if the camera sees fewer than 3 grids.
    """
    import cv2

    from .. import sim

    obs = sim.observe(dev, target, poses, rng, dense=False, pixel_noise_px=noise_px)
    out = []
    for (lo, hi), cam in zip(dev.sub_image_bounds(), dev.cams):
        obj, img, used = [], [], []
        for j, ob in enumerate(obs):
            sel = (ob.pixels[:, 0] >= lo) & (ob.pixels[:, 0] <= hi)
            if sel.sum() >= 6:
                obj.append(ob.points_target[sel].astype(np.float32))
                img.append((ob.pixels[sel] - [lo + 0.5, 0.0]).astype(np.float32))
                used.append(j)
        if len(used) < 3:
            out.append(None)
            continue
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, (cam.width, cam.height), None, None,
                                                          flags=_pinhole_flags())
        cam_from_grid = [None] * len(poses)
        for j, rv, tv in zip(used, rvecs, tvecs):
            cam_from_grid[j] = Pose(cv2.Rodrigues(rv)[0], tv.ravel(), check=False)
        out.append(dict(cam_from_grid=cam_from_grid, K=K, rms_px=float(rms)))
    return out


def rig_centres(cal, corr, dev) -> list[np.ndarray | None]:
    """The point closest to the calibrated rays of each sub-image (reference frame), or None."""
    from ..triangulate import triangulate_midpoint

    u = corr.pixel_positions[:, 0]
    out = []
    for lo, hi in dev.sub_image_bounds():
        sel = cal.valid & (u >= lo) & (u <= hi)
        if sel.sum() < 2:
            out.append(None)
            continue
        C, ok = triangulate_midpoint(cal.rays.origins[sel][None], cal.rays.directions[sel][None])
        out.append(C[0] if ok[0] else None)
    return out


def run(*, quick: bool = False, seed: int = 0, noise_px: float = 0.2, n_images: int = 3) -> dict:
    """Table 5: rows per camera (R2, R3, t2, t3, Center), plus the truth comparison."""
    from .. import sim
    from ..calib.pipeline import calibrate

    rng = np.random.default_rng(seed)
    dev = sim.device(DEVICE)
    target = sim.PlanarGrid(**GRID)
    poses = rig_poses(n_images, rng, target)
    run_ = simulate_calibration(DEVICE, n_images, noise_px, rng, poses=poses, step=6 if quick else 3)
    cal = calibrate(run_.corr, model="noncentral")
    planes = plane_based(dev, target, poses, rng, noise_px)
    result = dict(noise_px=noise_px, images=n_images, success=cal.success, status=cal.status,
                  diagnosis=cal.diagnosis, rows=[], truth=[], statistics=None, cal=cal, poses=poses, dev=dev,
                  corr=run_.corr, target=target)
    if not cal.success:
        return result
    size = cal.statistics.scene_size
    result["statistics"] = dict(images=cal.statistics.images, rays=cal.statistics.rays,
                                points=cal.statistics.points, rms_percent=cal.statistics.rms_percent)
    ref1 = cal.ref_from_object[0]
    g1_from_ref = ref1.inverse()
    ours = [g1_from_ref @ cal.ref_from_object[j] if cal.posed[j] else None for j in range(n_images)]
    centres = [None if c is None else g1_from_ref.apply(c) for c in rig_centres(cal, run_.corr, dev)]
    truth = [poses[0].inverse() @ p for p in poses]
    true_centres = [poses[0].inverse().apply(p.t) for p in dev.rig_from_cams]
    g = target.center

    def compare(a: Pose | None, b: Pose | None):
        if a is None or b is None:
            return np.nan, np.nan
        ang, _ = a.distance_to(b)
        return float(ang), percent(np.linalg.norm(a.apply(g) - b.apply(g)), size)

    for k, pb in enumerate(planes):
        row = dict(camera=k + 1, R=[], t=[], center=np.nan, rms_px=None)
        if pb is not None and pb["cam_from_grid"][0] is not None:
            row["rms_px"] = pb["rms_px"]
            c1 = pb["cam_from_grid"][0]
            theirs = [None if p is None else c1.inverse() @ p for p in pb["cam_from_grid"]]
            for j in range(1, n_images):
                a, t = compare(ours[j], theirs[j])
                row["R"].append(a)
                row["t"].append(t)
            cb = c1.inverse().apply(np.zeros(3))
            if centres[k] is not None:
                row["center"] = percent(np.linalg.norm(centres[k] - cb), size)
            tr = dict(camera=k + 1, R=[compare(theirs[j], truth[j])[0] for j in range(1, n_images)],
                      t=[compare(theirs[j], truth[j])[1] for j in range(1, n_images)],
                      center=percent(np.linalg.norm(cb - true_centres[k]), size))
        else:
            row["R"] = row["t"] = [np.nan] * (n_images - 1)
            tr = dict(camera=k + 1, R=[np.nan] * (n_images - 1), t=[np.nan] * (n_images - 1), center=np.nan)
        result["rows"].append(row)
        result["truth"].append(tr)
    result["raycam_truth"] = dict(
        R=[compare(ours[j], truth[j])[0] for j in range(1, n_images)],
        t=[compare(ours[j], truth[j])[1] for j in range(1, n_images)],
        center=[np.nan if c is None else percent(np.linalg.norm(c - tc), size) for c, tc in zip(centres, true_centres)])
    return result


def _cols(n: int) -> list[str]:
    return [f"R{j}" for j in range(2, n + 1)] + [f"t{j}" for j in range(2, n + 1)]


def format_table(res: dict) -> str:
    if not res["success"]:
        return f"three-camera rig: non-central calibration failed: {res['status']}: {res['diagnosis']}"
    cols = _cols(res["images"])
    s = res["statistics"]
    lines = [f"raycam non-central calibration of the rig: {s['images']} images, {s['rays']} rays, "
             f"{s['points']} points, BA RMS {s['rms_percent']:.3f} % of the scene",
             "raycam vs plane-based (R in rad, t and Center in % of the scene size):",
             f"{'Camera':<8}" + "".join(f"{c:>10}" for c in cols) + f"{'Center':>10}"]
    for r in res["rows"]:
        lines.append(f"{r['camera']:<8}" + "".join(f"{v:>10.4f}" for v in r["R"] + r["t"]) + f"{r['center']:>10.3f}")
    lines.append("against the ground truth:")
    for r in res["truth"]:
        lines.append(f"{'plane ' + str(r['camera']):<8}" + "".join(f"{v:>10.4f}" for v in r["R"] + r["t"])
                     + f"{r['center']:>10.3f}")
    rt = res["raycam_truth"]
    lines.append(f"{'raycam':<8}" + "".join(f"{v:>10.4f}" for v in rt["R"] + rt["t"])
                 + "  centres " + ", ".join(f"{c:.3f}" for c in rt["center"]))
    return "\n".join(lines)


def to_markdown(res: dict) -> str:
    if not res["success"]:
        return f"non-central calibration failed: {res['status']}\n"
    cols = _cols(res["images"])
    body = [[f"camera {r['camera']} vs raycam"] + r["R"] + r["t"] + [r["center"]] for r in res["rows"]]
    body += [[f"camera {r['camera']} plane-based vs truth"] + r["R"] + r["t"] + [r["center"]] for r in res["truth"]]
    rt = res["raycam_truth"]
    body.append(["raycam vs truth"] + rt["R"] + rt["t"] + [", ".join(f"{c:.3g}" for c in rt["center"])])
    return markdown_table(["comparison"] + [c + (" (rad)" if c[0] == "R" else " (%)") for c in cols] + ["Center (%)"],
                          body)


def plot(res: dict, path) -> None:
    """Recovered rays of each sub-camera and the grid poses (seed Fig. 4, right), in the first
    grid's frame (metres), in true proportions, with a key; a failed calibration says so."""
    from matplotlib.lines import Line2D

    plt = pyplot()

    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    cal, corr, dev, target = res["cal"], res["corr"], res["dev"], res["target"]
    key, pts = [], []
    if cal.success:
        g1 = cal.ref_from_object[0].inverse()
        u = corr.pixel_positions[:, 0]
        for k, ((lo, hi), c) in enumerate(zip(dev.sub_image_bounds(), ("tab:red", "tab:green", "tab:blue"))):
            idx = np.flatnonzero(cal.valid & (u >= lo) & (u <= hi))[::25]
            o = g1.apply(cal.rays.origins[idx])
            d = g1.apply_rotation(cal.rays.directions[idx])
            for a, b in zip(o - 0.1 * d, o + 0.6 * d):
                ax.plot(*np.stack([a, b]).T, color=c, lw=0.4)
            pts += [o - 0.1 * d, o + 0.6 * d]
            key.append(Line2D([], [], color=c, lw=1.2, label=f"camera {k + 1}: rays (every 25th calibrated pixel)"))
        for j in np.flatnonzero(cal.posed):
            X = (g1 @ cal.ref_from_object[int(j)]).apply(target.points)
            ax.scatter(*X.T, s=1, color="k", depthshade=False)
            pts.append(X)
        key.append(Line2D([], [], ls="", marker=".", color="k", label=f"{int(np.sum(cal.posed))} grids at their poses"))
        P = np.concatenate(pts)
        lo3, hi3 = P.min(axis=0), P.max(axis=0)
        ax.set_box_aspect(tuple(np.maximum(hi3 - lo3, 1e-9 * float(np.max(hi3 - lo3)))))
        ax.legend(handles=key, loc="upper left", fontsize=7, frameon=False)
    else:
        ax.text2D(0.5, 0.5, f"calibration failed: {cal.status}", ha="center", transform=ax.transAxes)
    for label, name in ((ax.set_xlabel, "x"), (ax.set_ylabel, "y"), (ax.set_zlabel, "z")):
        label(f"{name} (m, first grid's frame)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title("Table 5: the three-camera rig calibrated as one non-central camera", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
