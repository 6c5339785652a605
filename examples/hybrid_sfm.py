"""Hybrid two-camera SfM (the seed's Figs. 5 and 6) with simulated cameras.

Fig. 5: pinhole + fisheye (both central: motion up to scale).
Fig. 6: stereo rig (non-central, axial) + fisheye: motion with metric scale.
Prints pose and structure errors and draws the recovered cameras and points to a PNG.

Usage: PYTHONPATH=src python examples/hybrid_sfm.py [--out hybrid_sfm.png] [--noise-px 0.25]
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from raycam.geometry import Pose, rotation_angle  # noqa: E402
from raycam.sfm import reconstruct_two_view  # noqa: E402
from raycam.sim.two_view import ToyFisheye, ToyPinhole, ToyRig, hybrid_scene, observe  # noqa: E402

GT = Pose.from_rotvec([0.05, -0.35, 0.02], [1.2, 0.1, 0.3])  # cam2_from_cam1


def run(name, cam1, rng, noise_px):
    X = hybrid_scene(rng, 200)
    cam2 = ToyFisheye()
    q1, id1 = observe(cam1, X, rng, noise_px)
    q2, id2 = observe(cam2, GT.apply(X), rng, noise_px)
    rec = reconstruct_two_view(cam1, cam2, q1, id1, q2, id2)
    s = 1.0 if rec.scale_observable else np.linalg.norm(GT.t)  # central: compare at true scale
    eR = np.rad2deg(rotation_angle(rec.cam2_from_cam1.R @ GT.R.T))
    et = np.linalg.norm(s * rec.cam2_from_cam1.t - GT.t) / np.linalg.norm(GT.t)
    eX = np.linalg.norm(s * rec.points[rec.valid] - X[rec.valid], axis=1) / np.linalg.norm(X[rec.valid], axis=1)
    print(f"{name}: degeneracy={rec.degeneracy} scale_observable={rec.scale_observable} "
          f"rotation error {eR:.3f} deg, translation error {100 * et:.2f} % "
          f"{'(at the true scale)' if not rec.scale_observable else '(metric)'}, "
          f"median point error {100 * np.median(eX):.2f} % of depth, {rec.valid.sum()} points, "
          f"rms {1e3 * rec.rms_angle_rad:.2f} mrad")
    return rec, s


def draw(ax, rec, s, title):
    P = s * rec.points[rec.valid]
    ax.scatter(P[:, 0], P[:, 2], s=4, c="k", label="points")
    c2 = -rec.cam2_from_cam1.R.T @ (s * rec.cam2_from_cam1.t)
    for c, R, lab, col in ((np.zeros(3), np.eye(3), "camera 1", "tab:blue"), (c2, rec.cam2_from_cam1.R.T, "fisheye", "tab:red")):
        z = R @ [0, 0, 1.0]
        ax.plot([c[0], c[0] + z[0]], [c[2], c[2] + z[2]], color=col, lw=2)
        ax.plot(c[0], c[2], "o", color=col, label=lab)
    ax.set_title(title)
    ax.set_xlabel("x")
    ax.set_ylabel("z")
    ax.axis("equal")
    ax.legend(loc="lower right", fontsize=7)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="hybrid_sfm.png")
    ap.add_argument("--noise-px", type=float, default=0.25)
    args = ap.parse_args()
    rng = np.random.default_rng(5)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    rec5, s5 = run("Fig. 5 pinhole + fisheye", ToyPinhole(), rng, args.noise_px)
    rec6, s6 = run("Fig. 6 stereo rig + fisheye", ToyRig(baseline=0.4), rng, args.noise_px)
    draw(axes[0], rec5, s5, "pinhole + fisheye (scale from ground truth)")
    draw(axes[1], rec6, s6, "stereo rig + fisheye (metric scale recovered)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
