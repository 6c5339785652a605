"""Catadioptric sets: central vs non-central generic calibration, Table 3 rows and the RMS on the
same rays (those seen in >= 3 posed images). PYTHONPATH=src python examples/real_catadioptric_table3.py"""
import numpy as np
from raycam.capture.datasets import load_ocamcalib
from raycam.capture.real import dataset_correspondences
from raycam.calib.pipeline import calibrate
for w in ["VMRImage", "Mei_paracatadioptric"]:
    ds = load_ocamcalib(w); corr = dataset_correspondences(ds, step=8); P, V = corr.dense()
    res = {m: calibrate(corr, model=m) for m in ("central", "noncentral")}
    posed = res["central"].posed & res["noncentral"].posed
    sel = (V[posed].sum(0) >= 3) & res["central"].valid & res["noncentral"].valid
    for m, cal in res.items():
        X = np.einsum("jab,jnb->jna", cal.ref_from_object.R[posed], P[posed]) + cal.ref_from_object.t[posed][:, None]
        o, d = cal.rays.origins[sel], cal.rays.directions[sel]
        dist = np.linalg.norm(np.cross(X[:, sel] - o, d), axis=2)[V[posed][:, sel]]
        print(w, m, "posed", cal.posed.sum(), "rays seen >=3x:", sel.sum(), "obs", dist.size, "RMS mm", np.sqrt(np.mean(dist**2)), "table3:", cal.statistics.images, cal.statistics.rays, cal.statistics.points, round(cal.statistics.rms,4), round(cal.statistics.rms_percent,4))
