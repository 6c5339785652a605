"""Mid-point triangulation: raycam vs NumPy, OpenCV and pycolmap on the same rays.

Two data sets, both noisy (1e-3 rad on the directions), one thread:
  * 2 rays per point from two central cameras (so cv2.triangulatePoints and pycolmap's
    two-view mid-point apply), N = 1e5 and 1e6;
  * 5 rays per point from 5 random origins per point (non-central), N = 1e5 and 1e6.
Accuracy: max |X - X_numpy| against the NumPy solution of the same problem, and the median
error against the noise-free truth. The indented raycam rows time the stages of its call
separately: the validation pass, the output allocation and the native kernel alone (rate =
points / time of that stage).

    python benchmarks/bench_triangulation.py [--json out.json] [--sizes 100000 1000000]
"""

from __future__ import annotations

import argparse

import numpy as np

from common import run_metadata, single_thread, time_call, write_json

single_thread()

import raycam  # noqa: E402


def two_camera_problem(rng, n):
    X = rng.uniform([-2, -2, 4], [2, 2, 8], size=(n, 3))
    c = np.array([[0.0, 0, 0], [0.5, 0, 0]])
    o = np.broadcast_to(c, (n, 2, 3)).copy()
    d = X[:, None, :] - o
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d += 1e-3 * rng.normal(size=d.shape)
    return X, o, d


def five_ray_problem(rng, n):
    X = rng.uniform([-2, -2, 4], [2, 2, 8], size=(n, 3))
    o = rng.normal(size=(n, 5, 3))
    d = X[:, None, :] - o
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d += 1e-3 * rng.normal(size=d.shape)
    return X, o, d


def numpy_two_ray(o, d):
    """Vectorised closed form: the midpoint of the common perpendicular."""
    o1, o2, d1, d2 = o[:, 0], o[:, 1], d[:, 0], d[:, 1]
    w = o1 - o2
    a = np.einsum("ij,ij->i", d1, d1)
    b = np.einsum("ij,ij->i", d1, d2)
    c = np.einsum("ij,ij->i", d2, d2)
    e = np.einsum("ij,ij->i", d1, w)
    f = np.einsum("ij,ij->i", d2, w)
    den = a * c - b * b
    s = (b * f - c * e) / den
    u = (a * f - b * e) / den
    return 0.5 * (o1 + s[:, None] * d1 + o2 + u[:, None] * d2)


def numpy_cramer(o, d):
    """Normal equations sum (I - dd^T/|d|^2) X = sum (I - dd^T/|d|^2) o by Cramer's rule."""
    u = d / np.linalg.norm(d, axis=-1, keepdims=True)
    k = o.shape[1]
    A = k * np.eye(3) - np.einsum("nki,nkj->nij", u, u)
    b = o.sum(1) - np.einsum("nki,nk->ni", u, np.einsum("nki,nki->nk", u, o))
    c00 = A[:, 1, 1] * A[:, 2, 2] - A[:, 1, 2] ** 2
    c01 = A[:, 0, 2] * A[:, 1, 2] - A[:, 0, 1] * A[:, 2, 2]
    c02 = A[:, 0, 1] * A[:, 1, 2] - A[:, 0, 2] * A[:, 1, 1]
    c11 = A[:, 0, 0] * A[:, 2, 2] - A[:, 0, 2] ** 2
    c12 = A[:, 0, 1] * A[:, 0, 2] - A[:, 0, 0] * A[:, 1, 2]
    c22 = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] ** 2
    det = A[:, 0, 0] * c00 + A[:, 0, 1] * c01 + A[:, 0, 2] * c02
    X = np.stack([c00 * b[:, 0] + c01 * b[:, 1] + c02 * b[:, 2],
                  c01 * b[:, 0] + c11 * b[:, 1] + c12 * b[:, 2],
                  c02 * b[:, 0] + c12 * b[:, 1] + c22 * b[:, 2]], 1)
    return X / det[:, None]


def cv2_two_view(o, d):
    import cv2

    # camera 1 at the origin, camera 2 translated by c2; normalised image points d_xy / d_z
    c2 = o[0, 1]
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([np.eye(3), -c2[:, None]])
    x1 = (d[:, 0, :2] / d[:, 0, 2:]).T
    x2 = (d[:, 1, :2] / d[:, 1, 2:]).T
    Xh = cv2.triangulatePoints(P1, P2, x1, x2)
    return (Xh[:3] / Xh[3]).T


def pycolmap_loop(o, d):
    import pycolmap

    c2 = o[0, 1]
    cam2_from_cam1 = pycolmap.Rigid3d(pycolmap.Rotation3d(np.array([0.0, 0, 0, 1])), -c2)
    out = np.empty((o.shape[0], 3))
    for i in range(o.shape[0]):
        out[i] = pycolmap.triangulate_mid_point(cam2_from_cam1, d[i, 0], d[i, 1])
    return out


def validation(o, d):
    """The validation pass of raycam.triangulate_midpoint (coercion, shape checks)."""
    from raycam._validate import as_float_array

    return as_float_array("f", "origins", o, finite=False), as_float_array("f", "directions", d, finite=False)


def allocation(n):
    return np.empty((n, 3)), np.empty(n, dtype=bool)


def kernel(o, d, X, valid):
    from raycam import _core

    return _core.triangulate_midpoint(o, d, 2.0 * np.sin(0.5e-6) ** 2, X, valid, None)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--pycolmap-points", type=int, default=100_000, help="pycolmap's Python loop runs on this many points")
    ap.add_argument("--json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for n in args.sizes:
        for k, make in ((2, two_camera_problem), (5, five_ray_problem)):
            X, o, d = make(rng, n)
            ref = numpy_two_ray(o, d) if k == 2 else numpy_cramer(o, d)
            ref_name = "numpy closed form" if k == 2 else "numpy Cramer"
            methods = {"raycam": lambda: raycam.triangulate_midpoint(o, d)[0],
                       "  raycam: validation (as_float_array x2)": ("part", lambda: validation(o, d)),
                       "  raycam: output allocation": ("part", lambda: allocation(n)),
                       "  raycam: native kernel alone": ("part", lambda: kernel(o, d, *allocation(n))),
                       ref_name: (lambda: numpy_two_ray(o, d)) if k == 2 else (lambda: numpy_cramer(o, d))}
            if k == 5:
                methods["numpy closed form"] = None
            if k == 2:
                try:
                    import cv2  # noqa: F401

                    methods["cv2.triangulatePoints"] = lambda: cv2_two_view(o, d)
                except ImportError:
                    pass
                try:
                    import pycolmap  # noqa: F401

                    m = min(n, args.pycolmap_points)
                    methods["pycolmap loop"] = ("sub", m, lambda: pycolmap_loop(o[:m], d[:m]))
                except ImportError:
                    pass
            base = None
            for name, fn in methods.items():
                if fn is None:
                    continue
                count = n
                part = isinstance(fn, tuple) and fn[0] == "part"
                if part:
                    fn = fn[1]
                elif isinstance(fn, tuple):
                    _, count, fn = fn
                t = time_call(fn, repeats=5 if count >= 1_000_000 else 9, warmup=1)
                if part:  # a stage of raycam's call: its time, no output to check
                    rows.append(dict(n=n, k=k, method=name, points=count, median_s=t["median_s"], iqr_s=t["iqr_s"],
                                     mpts=count / t["median_s"] / 1e6, max_diff_vs_numpy=float("nan"),
                                     median_err_vs_truth=float("nan")))
                    continue
                out = fn()
                err_ref = float(np.nanmax(np.abs(out - ref[:count])))
                err_true = float(np.nanmedian(np.linalg.norm(out - X[:count], axis=1)))
                rate = count / t["median_s"] / 1e6
                if name == ref_name:
                    base = rate
                rows.append(dict(n=n, k=k, method=name, points=count, median_s=t["median_s"], iqr_s=t["iqr_s"],
                                 mpts=rate, max_diff_vs_numpy=err_ref, median_err_vs_truth=err_true))
            for r in rows:
                if r["n"] == n and r["k"] == k:
                    r["ratio_vs_numpy"] = r["mpts"] / base
    meta = run_metadata()
    print(f"# Triangulation benchmark ({meta['date']}, commit {meta['commit']}, {meta['cpu']}, 1 thread)\n")
    print("| N | rays | method | M points/s | ratio vs NumPy | max diff vs NumPy | median error vs truth |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']:.0e} | {r['k']} | {r['method']} | {r['mpts']:.2f} | {r['ratio_vs_numpy']:.2f}x | "
              f"{r['max_diff_vs_numpy']:.1e} | {r['median_err_vs_truth']:.2e} |")
    write_json(args.json, {"meta": meta, "rows": rows})


if __name__ == "__main__":
    main()
