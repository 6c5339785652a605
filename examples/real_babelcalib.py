"""BabelCalib OV fisheye (plane): generic central calibration on train, held-out RMS on test
(BabelCalib's protocol: calibration fixed, test poses re-estimated), beside OpenCV's fisheye
model (Kannala-Brandt) calibrated on the same training views.

    PYTHONPATH=src python examples/real_babelcalib.py [STEP] [ov_plane|ov_cube]

The cube (4 boards: a 3D object per image) is calibrated by the central 3D method; OpenCV's
fisheye calibration needs a planar target, so it is run for the plane only.
"""
import sys
import time

import cv2
import numpy as np

from raycam.calib.pipeline import calibrate
from raycam.capture.datasets import load_babelcalib
from raycam.capture.real import dataset_correspondences, evaluate_held_out

step = int(sys.argv[1]) if len(sys.argv) > 1 else 10
subset = sys.argv[2] if len(sys.argv) > 2 else "ov_plane"
train, test = load_babelcalib(subset, "train"), load_babelcalib(subset, "test")
t0 = time.time()
corr = dataset_correspondences(train, step=step)
cal = calibrate(corr, model="central")
print(cal.summary(), f"({time.time() - t0:.1f} s)")
cam = cal.camera
ev = evaluate_held_out(cam, test.views)
print(f"raycam generic central: held-out RMS {ev.rms_px:.3f} px over {ev.n_points} corners "
      f"({ev.n_missing} outside the calibrated region); per view {[round(v.rms_px, 3) for v in ev.views]}")

if subset != "ov_plane":
    sys.exit(0)
obj = [v.points.reshape(-1, 1, 3) for v in train.views]
img = [v.pixels.reshape(-1, 1, 2) for v in train.views]
flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
K0 = np.array([[400.0, 0, train.width / 2], [0, 400.0, train.height / 2], [0, 0, 1]])
try:
    rms, K, D, _, _ = cv2.fisheye.calibrate(obj, img, (train.width, train.height), K0, np.zeros(4), flags=flags, criteria=crit)
except cv2.error as exc:  # measured: its homography initialisation fails on these very wide views
    print("OpenCV fisheye.calibrate failed:", str(exc).strip().splitlines()[-1])
    sys.exit(0)
errs = []
for v in test.views:
    # pose from the undistorted corners (fisheye model), then refine by reprojection
    und = cv2.fisheye.undistortPoints(v.pixels.reshape(-1, 1, 2), K, D).reshape(-1, 2)
    _, rv, tv = cv2.solvePnP(v.points, und, np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE)
    from scipy.optimize import least_squares

    def r(x, v=v):
        p, _ = cv2.fisheye.projectPoints(v.points.reshape(-1, 1, 3), x[:3], x[3:], K, D)
        return (p.reshape(-1, 2) - v.pixels).ravel()
    x = least_squares(r, np.r_[rv.ravel(), tv.ravel()], method="lm").x
    errs.append(np.linalg.norm(r(x).reshape(-1, 2), axis=1))
e = np.concatenate(errs)
print(f"OpenCV fisheye (Kannala-Brandt, 4 coefficients): train RMS {rms:.3f} px, held-out RMS "
      f"{np.sqrt(np.mean(e ** 2)):.3f} px over {len(e)} corners; per view {[round(float(np.sqrt(np.mean(x ** 2))), 3) for x in errs]}")
