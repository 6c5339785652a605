"""Bouguet mono: generic central calibration on views 1-20, held-out views 21-25, vs OpenCV."""
import sys, time
import numpy as np
import cv2
from raycam.capture.datasets import load_bouguet_mono
from raycam.capture.real import dataset_correspondences, evaluate_held_out
from raycam.calib.pipeline import calibrate

step = int(sys.argv[1]) if len(sys.argv) > 1 else 8
ds = load_bouguet_mono()
train, test = list(range(20)), list(range(20, 25))
t0 = time.time()
corr = dataset_correspondences(ds, step=step, views=train)
print("corr", corr.n_images, corr.n_pixels, [im.n_valid for im in corr.images][:5], f"{time.time()-t0:.1f}s")
t0 = time.time()
cal = calibrate(corr, model="central")
print(cal.summary(), f"{time.time()-t0:.1f}s"); print(cal.diagnosis)
cam = cal.camera
ev = evaluate_held_out(cam, [ds.views[j] for j in test])
print("raycam held-out RMS px", ev.rms_px, ev.n_points, ev.n_missing, [round(v.rms_px, 3) for v in ev.views])
evt = evaluate_held_out(cam, [ds.views[j] for j in train])
print("raycam train RMS px", evt.rms_px, evt.n_missing)
obj = [ds.views[j].points.astype(np.float32) for j in train]
img = [ds.views[j].pixels.astype(np.float32) for j in train]
rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (ds.width, ds.height), None, None)
print("opencv train rms", rms, K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist.ravel())
errs = []
for j in test:
    v = ds.views[j]
    ok, rv, tv = cv2.solvePnP(v.points, v.pixels, K, dist)
    p, _ = cv2.projectPoints(v.points, rv, tv, K, dist)
    errs.append(np.linalg.norm(p.reshape(-1, 2) - v.pixels, axis=1))
e = np.concatenate(errs)
print("opencv held-out RMS px", np.sqrt(np.mean(e**2)), [round(float(np.sqrt(np.mean(x**2))), 3) for x in errs])

# the calibrated rays as a parametric camera: fit OpenCV's model (rotation, K, 5 coefficients;
# camera at the calibrated centre) to (ray direction -> sample pixel) by least squares
from scipy.optimize import least_squares
from raycam.geometry import absolute_orientation
ok = cal.valid
D, pix = cal.rays.directions[ok], corr.pixel_positions[ok]
f0, c0 = 600.0, np.array([ds.width / 2, ds.height / 2])
q = np.c_[(pix - c0) / f0, np.ones(len(pix))]
q /= np.linalg.norm(q, axis=1, keepdims=True)
R0 = absolute_orientation(D, q)[0].R  # cam_from_ref, ignoring distortion
def resid(x):
    K = np.array([[x[3], 0, x[5]], [0, x[4], x[6]], [0, 0, 1]])
    p, _ = cv2.projectPoints(D, x[:3], np.zeros(3), K, x[7:])
    return (p.reshape(-1, 2) - pix).ravel()
x0 = np.r_[cv2.Rodrigues(R0)[0].ravel(), f0, f0, c0, np.zeros(5)]
fit = least_squares(resid, x0, method="lm")
x = fit.x.copy()
x[3:5] = np.abs(x[3:5])  # (-fx, -fy) with R is the same camera as (fx, fy) with Rz(pi) R
ref = ds.reference["20img"]
print(f"PinholeBrown fitted to the {ok.sum()} rays: rms {np.sqrt(np.mean(fit.fun**2 * 2)):.3f} px, fc {x[3]:.2f} {x[4]:.2f}, cc {x[5]:.2f} {x[6]:.2f}, kc {np.round(x[7:], 4)}")
print(f"Bouguet reference (20 img): fc {ref['fc'][0]:.2f} {ref['fc'][1]:.2f}, cc {ref['cc'][0]:.2f} {ref['cc'][1]:.2f}, kc {np.round(ref['kc'], 4)}")

# the calibrated rays against Bouguet's reference rays of the same pixels, after the best rotation
from raycam.geometry import project_to_so3
Kref = np.array([[ref["fc"][0], 0, ref["cc"][0]], [0, ref["fc"][1], ref["cc"][1]], [0, 0, 1]])
x = cv2.undistortPoints(pix.reshape(-1, 1, 2), Kref, np.asarray(ref["kc"])).reshape(-1, 2)
d_ref = np.c_[x, np.ones(len(x))] / np.linalg.norm(np.c_[x, np.ones(len(x))], axis=1, keepdims=True)
Rb = project_to_so3(D.T @ d_ref)
ang = np.degrees(np.arccos(np.clip(np.sum(d_ref @ Rb.T * D, axis=1), -1, 1)))
print(f"angle between the calibrated rays and Bouguet's (20 img) after the best rotation: median {np.median(ang):.4f} deg, "
      f"p95 {np.percentile(ang, 95):.4f} deg, max {ang.max():.4f} deg ({np.median(ang) * np.pi / 180 * ref['fc'][0]:.3f} px median at f)")
