"""Bouguet's stereo pair as ONE non-central camera: baseline and relative orientation against
Bouguet's stereo calibration (R, T with X_right = R X_left + T, mm).

    PYTHONPATH=src python examples/real_bouguet_stereo.py [STEP]

The camera frame of each half is read off the calibrated rays: the rotation that best maps
Bouguet's reference ray directions of the same pixels (his refined intrinsics) onto the
calibrated directions (SVD), and the half's fitted centre.
"""
import sys

import cv2
import numpy as np

from raycam.capture.datasets import load_bouguet_stereo
from raycam.calib import calibrate_rig
from raycam.capture.real import dataset_correspondences, rig_centres
from raycam.geometry import project_to_so3, so3_log

step = int(sys.argv[1]) if len(sys.argv) > 1 else 16
left, right = load_bouguet_stereo()
ref = left.reference["stereo_results"]
rig = calibrate_rig([left, right], step=step)
corr = dataset_correspondences([left, right], step=step)
centres, rms, n = rig_centres(rig, corr)
u = corr.pixel_positions[:, 0]
rot = []
for k, side in enumerate(("left", "right")):
    sel = rig.valid & ((u >= left.width) == (k == 1))
    K = np.array([[ref[f"fc_{side}"][0], 0, ref[f"cc_{side}"][0]], [0, ref[f"fc_{side}"][1], ref[f"cc_{side}"][1]], [0, 0, 1]])
    px = corr.pixel_positions[sel] - [k * left.width, 0]
    x = cv2.undistortPoints(px.reshape(-1, 1, 2), K, np.asarray(ref[f"kc_{side}"])).reshape(-1, 2)
    d_ref = np.c_[x, np.ones(len(x))]
    d_ref /= np.linalg.norm(d_ref, axis=1, keepdims=True)
    d_cal = rig.rays.directions[sel]
    R = project_to_so3(d_cal.T @ d_ref)  # calibration frame from camera k
    ang = np.degrees(np.arccos(np.clip(np.sum((d_ref @ R.T) * d_cal, axis=1), -1, 1)))
    print(f"{side}: {sel.sum()} rays; angle to Bouguet's rays after the rotation fit: median {np.median(ang):.4f} deg, p95 {np.percentile(ang, 95):.4f} deg")
    rot.append(R)
R_rl = rot[1].T @ rot[0]
T_rl = rot[1].T @ (centres[0] - centres[1])
dR = np.degrees(np.linalg.norm(so3_log(np.asarray(ref["R"]).T @ R_rl)))
print(f"T (mm): raycam {np.round(T_rl, 2)}, Bouguet {np.round(ref['T'], 2)}; |T| {np.linalg.norm(T_rl):.2f} vs {np.linalg.norm(ref['T']):.2f}")
print(f"R: raycam rotation vector {np.round(so3_log(R_rl), 5)}, Bouguet om {np.round(ref['om'], 5)}; difference {dR:.3f} deg")
