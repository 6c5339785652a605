"""Record raycam.calibrate's outputs on a fixed set of runs, and compare two recordings.

Made for the rebuild of the per-pixel engine (issue 10 section 1: ``calib/starts.py``,
``calib/engine.py``), whose outputs must not change: record before a change, record after,
compare. The runs: the simulated devices the tests use (central fisheye, the non-central
route through the central start, the axial start noise-free and noisy, the spherical mirror,
stereo and three-camera rigs with and without ``rig_cameras``, undetermined poses dropped),
the failures (too sparse, the collapse onto the boards' plane: real and forced, mirrored
boards, mixed sides), units x1000 and x1e-3, a 3D object, ``model="auto"``, and, when
``../shared/data/real`` (or ``RAYCAM_REAL_DATA``) is there, the per-pixel route of
docs/real_data.md on Bouguet's mono set and the stereo pair as one camera. Recorded: status,
diagnosis, warnings, model selection, rays, poses, pose sigmas, statistics, history, the rig
start and the auto candidates.

    PYTHONPATH=src python benchmarks/calib_engine_equivalence.py record /tmp/before
    PYTHONPATH=src python benchmarks/calib_engine_equivalence.py record /tmp/after
    PYTHONPATH=src python benchmarks/calib_engine_equivalence.py compare /tmp/before /tmp/after
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import single_thread  # noqa: E402

single_thread()

import raycam.sim as sim  # noqa: E402
from raycam.calib.pipeline import CalibrationOptions, calibrate  # noqa: E402
from raycam.capture.simulated import correspondences_from_observations  # noqa: E402
from raycam.cli.cmd_calibrate import _simulate  # noqa: E402
from raycam.experiments.common import simulate_calibration  # noqa: E402
from raycam.experiments.sessions import calibration_session  # noqa: E402


def session(name, n, noise, seed, step=6, target=None):
    rng = np.random.default_rng(seed)
    dev = sim.device(name)
    target = sim.PlanarGrid(12, 9, 0.03) if target is None else target
    poses = calibration_session(dev, target, n, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step, pixel_noise_px=noise)
    return correspondences_from_observations(obs, dev.width, height=dev.height,
                                             planar=isinstance(target, sim.PlanarGrid))


def cli_session(device, images, step, seed, noise_px=0.2, target="grid"):
    args = argparse.Namespace(device=device, images=images, step=step, noise_px=noise_px, target=target, seed=seed)
    return _simulate(args)[0]


def accuracy(name, n, noise, rig=False):
    """A session of raycam.experiments.common.simulate_calibration, seed 0 (rigs: the poses of
    raycam.experiments.table5, grids parallel to the baseline)."""
    from raycam.experiments.common import GRID
    from raycam.experiments.table5 import rig_poses

    rng = np.random.default_rng(0)
    poses = rig_poses(n, rng, sim.PlanarGrid(**GRID)) if rig else None
    return simulate_calibration(name, n, noise, rng, poses=poses, step=4)

def mapped(corr, f, metadata=None):
    ims = tuple(dataclasses.replace(im, object_points=f(im.object_points)) for im in corr.images)
    return dataclasses.replace(corr, images=ims, metadata=corr.metadata if metadata is None else metadata)


def set_const(name, value):
    import importlib
    old = {}
    for mod in ("raycam.calib.pipeline", "raycam.calib.engine", "raycam.calib.starts"):
        try:
            m = importlib.import_module(mod)
        except ImportError:
            continue
        if hasattr(m, name):
            old[m] = getattr(m, name)
            setattr(m, name, value)
    return old


def flatten(prefix, cal, out, meta):
    out[prefix + "rays_o"] = cal.rays.origins
    out[prefix + "rays_d"] = cal.rays.directions
    out[prefix + "valid"] = cal.valid
    out[prefix + "nobs"] = cal.n_observations
    out[prefix + "centre"] = np.full(3, np.nan) if cal.centre is None else cal.centre
    out[prefix + "R"] = cal.ref_from_object.R
    out[prefix + "t"] = cal.ref_from_object.t
    out[prefix + "posed"] = cal.posed
    if cal.pose_sigma_deg is not None:
        out[prefix + "sig_r"] = cal.pose_sigma_deg
        out[prefix + "sig_t"] = cal.translation_sigma
    if cal.linear is not None:
        out[prefix + "lin_rms"] = np.array(cal.linear.rms_residual)
        out[prefix + "lin_R"] = cal.linear.ref_from_object.R
    hist = []
    for k, h in enumerate(cal.history):
        hh = {}
        for key, v in h.items():
            if isinstance(v, np.ndarray):
                out[f"{prefix}hist{k}_{key}"] = v
            else:
                hh[key] = v if not isinstance(v, float) or np.isfinite(v) else str(v)
        hist.append(hh)
    st = cal.statistics
    m = dict(model=cal.model, success=bool(cal.success), status=cal.status, diagnosis=cal.diagnosis,
             reference=cal.reference_image, order=list(cal.order), warnings=list(cal.warnings),
             board_side=cal.board_side, image_size=cal.image_size, history=hist,
             summary=cal.summary(), has_pixpos=cal.pixel_positions is not None)
    if st is not None:
        m["stats"] = {f.name: getattr(st, f.name) for f in dataclasses.fields(st)
                      if np.ndim(getattr(st, f.name)) == 0}
        for f in dataclasses.fields(st):
            v = getattr(st, f.name)
            if np.ndim(v) > 0:
                out[f"{prefix}st_{f.name}"] = np.asarray(v)
    if cal.bundle is not None:
        out[prefix + "ba_rms"] = np.array(cal.bundle.rms)
        out[prefix + "ba_dist"] = cal.bundle.distances
        m["ba_status"] = cal.bundle.status
    ms = cal.model_selection
    if ms is not None:
        m["selection"] = dict(chosen=ms.chosen, reason=ms.reason, holdout=ms.holdout_rms)
        for name, c in ms.candidates.items():
            if c is not cal:
                m["cand_" + name] = flatten(prefix + "cand_" + name + "_", c, out, {})
    if cal.rig is not None:
        out[prefix + "rig_centres"] = cal.rig.centres
        out[prefix + "rig_R"] = cal.rig.ref_from_camera.R
        out[prefix + "rig_t"] = cal.rig.ref_from_camera.t
        m["rig"] = [flatten(f"{prefix}rig{k}_", c, out, {}) for k, c in enumerate(cal.rig.cameras)]
    meta.update(m)
    return m


def cases():
    fish12 = session("fisheye", 12, 0.0, 1)
    yield "central_fisheye_exact", lambda: calibrate(fish12, model="central")
    yield "nc_from_central_fisheye_exact", lambda: calibrate(fish12, model="noncentral")
    yield "auto_fisheye_exact", lambda: calibrate(fish12)
    fishn = session("fisheye", 14, 0.2, 2)
    yield "auto_fisheye_noisy", lambda: calibrate(fishn, model="auto")
    yield "central_fisheye_noisy_huber", lambda: calibrate(fishn, model="central",
                                                            options=CalibrationOptions(loss="huber", loss_scale=1e-3))
    ax = session("fisheye-noncentral", 14, 0.0, 3)
    yield "axial_start_exact", lambda: calibrate(ax, model="noncentral")
    axn = session("fisheye-noncentral", 14, 0.2, 4)
    yield "axial_start_noisy", lambda: calibrate(axn, model="noncentral")
    axk = session("stereo-rig", 12, 0.01, 2)  # an axial start with noise, compared with the central one
    yield "axial_start_noisy_compared", lambda: calibrate(axk, model="noncentral")
    fax = session("fisheye", 12, 1.0, 2)  # CAMERA_AXIAL on a noisy central fisheye: the central start
    yield "central_start_after_camera_axial", lambda: calibrate(fax, model="noncentral")
    sph = session("spherical-mirror", 14, 0.1, 5)
    yield "spherical_mirror_nc", lambda: calibrate(sph, model="noncentral")
    yield "spherical_mirror_auto", lambda: calibrate(sph)
    run = accuracy("stereo-rig", 6, 0.2, rig=True)
    yield "stereo_rig_no_cams", lambda: calibrate(run.corr, model="noncentral")
    cams = run.dev.camera_of(run.corr.pixel_positions)
    yield "stereo_rig_cams", lambda: calibrate(run.corr, model="noncentral", rig_cameras=cams)
    yield "stereo_rig_cams_auto", lambda: calibrate(run.corr, rig_cameras=cams)
    run3 = accuracy("three-camera-rig", 8, 0.1, rig=True)
    c3 = run3.dev.camera_of(run3.corr.pixel_positions)
    yield "three_rig_cams", lambda: calibrate(run3.corr, model="noncentral", rig_cameras=c3)
    hyp = accuracy("hyperbolic-mirror-misaligned", 24, 0.2)
    yield "hyperbolic_dropped_nc", lambda: calibrate(hyp.corr, model="noncentral")
    sparse = cli_session("hyperbolic-mirror-misaligned", 6, 16, 1)
    yield "too_sparse_central", lambda: calibrate(sparse, model="central")
    yield "too_sparse_auto", lambda: calibrate(sparse)
    col = simulate_calibration("hyperbolic-mirror", 16, 1.0, np.random.default_rng(1), step=6).corr
    yield "collapse_checks_central", lambda: calibrate(col, model="central")
    yield "collapse_checks_nc", lambda: calibrate(col, model="noncentral")
    fc = session("fisheye", 6, 0.5, 3, step=16)
    def forced_collapse(model):
        old = set_const("MIN_CENTRE_PLANE_DISTANCE", 10.0)
        try:
            return calibrate(fc, model=model)
        finally:
            for m, v in old.items():
                setattr(m, "MIN_CENTRE_PLANE_DISTANCE", v)
    yield "forced_collapse_central", lambda: forced_collapse("central")
    yield "forced_collapse_nc", lambda: forced_collapse("noncentral")
    from raycam.calib.pipeline import BOARD_TURN
    fs = session("fisheye", 10, 0.0, 6, step=8)
    turned = mapped(fs, lambda X: X @ BOARD_TURN, metadata={})
    yield "mirrored_ambiguous", lambda: calibrate(turned, model="central")
    yield "mirrored_plus_z", lambda: calibrate(turned, model="central", options=CalibrationOptions(board_side="+z"))
    yield "mirrored_stated_auto", lambda: calibrate(mapped(fs, lambda X: X @ BOARD_TURN, metadata={"board_side": "+z"}))
    mixed = dataclasses.replace(fs, images=(dataclasses.replace(fs.images[0], object_points=fs.images[0].object_points @ BOARD_TURN),) + fs.images[1:])
    yield "mixed_sides", lambda: calibrate(mixed, model="central")
    bare = dataclasses.replace(fs, pixel_positions=None)
    yield "no_pixel_positions", lambda: calibrate(bare, model="central")
    yield "unit_x1000_central", lambda: calibrate(mapped(fs, lambda X: X * 1000.0), model="central")
    yield "unit_x1000_auto", lambda: calibrate(mapped(fishn, lambda X: X * 1000.0))
    yield "unit_x1e-3_nc", lambda: calibrate(mapped(axn, lambda X: X * 1e-3), model="noncentral",
                                              options=CalibrationOptions(loss="huber", loss_scale=1e-6, max_pose_rms=1e-3))
    obj = cli_session("fisheye", 8, 8, 2, noise_px=0.1, target="3d")
    yield "object3d_central", lambda: calibrate(obj, model="central")
    yield "object3d_auto", lambda: calibrate(obj)
    two = dataclasses.replace(obj, images=obj.images[:2])
    yield "object3d_two_images_auto", lambda: calibrate(two)
    yield "image_size_arg", lambda: calibrate(fish12, model="central", image_size=(640, 480))
    # real data: the per-pixel route of docs/real_data.md (examples/real_bouguet_mono.py 16)
    try:
        from raycam.capture.datasets import load_bouguet_mono
        from raycam.capture.real import dataset_correspondences
        ds = load_bouguet_mono()
    except Exception as e:  # noqa: BLE001
        print("no real data:", e)
        return
    bc = dataset_correspondences(ds, step=16, views=list(range(20)))
    yield "bouguet_mono_central", lambda: calibrate(bc, model="central")
    yield "bouguet_mono_auto", lambda: calibrate(bc)
    try:
        from raycam.calib import calibrate_rig
    except ImportError:
        from raycam.capture.real import calibrate_rig
    from raycam.capture.datasets import load_bouguet_stereo
    left, right = load_bouguet_stereo()
    yield "bouguet_stereo_rig", lambda: calibrate_rig([left, right], step=16)


def record(out_path, only):
    arrays, meta = {}, {}
    for name, fn in cases():
        if only and name not in only:
            continue
        t0 = time.time()
        cal = fn()
        meta[name] = {}
        flatten(name + "/", cal, arrays, meta[name])
        print(f"{name}: {cal.status} {cal.model} {time.time() - t0:.1f} s", flush=True)
    np.savez(out_path + ".npz", **arrays)
    with open(out_path + ".json", "w") as f:
        json.dump(meta, f, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def compare(a, b):
    """Every array and field of two recordings: equal (integers, booleans, strings, NaN
    patterns) or within 1e-12 relative (floats). Prints the differences and their count."""
    A, B = np.load(a + ".npz"), np.load(b + ".npz")
    ja, jb = json.load(open(a + ".json")), json.load(open(b + ".json"))
    bad = 0
    for k in sorted(set(A.files) | set(B.files)):
        if k not in A.files or k not in B.files:
            print("missing", k, k in A.files, k in B.files)
            bad += 1
            continue
        x, y = A[k], B[k]
        if x.shape != y.shape or x.dtype.kind in "biu" and not np.array_equal(x, y):
            print("differs", k)
            bad += 1
            continue
        nx = np.isnan(x) if x.dtype.kind == "f" else np.zeros(x.shape, bool)
        if not np.array_equal(nx, np.isnan(y) if y.dtype.kind == "f" else nx):
            print("NaN pattern", k)
            bad += 1
        elif x.dtype.kind == "f" and (~nx).any():
            d, s = np.max(np.abs(x[~nx] - y[~nx])), np.max(np.abs(x[~nx]))
            if d > 1e-12 * max(1.0, s):
                print(f"{k}: max difference {d:.3g} (scale {s:.3g})")
                bad += 1

    def same(path, x, y):
        nonlocal bad
        if isinstance(x, dict) and isinstance(y, dict):
            for key in sorted(set(x) | set(y)):
                if key not in x or key not in y:
                    print("missing", path + "/" + key)
                    bad += 1
                else:
                    same(path + "/" + key, x[key], y[key])
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y)):
                same(f"{path}[{i}]", u, v)
        elif isinstance(x, float) and isinstance(y, float):
            if not (x == y or abs(x - y) <= 1e-12 * max(1.0, abs(x)) or (np.isnan(x) and np.isnan(y))):
                print(path, x, y)
                bad += 1
        elif x != y:
            print(path, repr(x)[:200], "vs", repr(y)[:200])
            bad += 1

    same("", ja, jb)
    print(f"{len(ja)} runs compared, {bad} differences")
    return bad


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", help="path prefix: writes OUT.npz and OUT.json")
    r.add_argument("runs", nargs="*", help="only these runs")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args()
    if args.cmd == "record":
        record(args.out, args.runs)
    else:
        sys.exit(1 if compare(args.a, args.b) else 0)
