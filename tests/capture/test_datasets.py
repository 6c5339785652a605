"""Real third-party data: loaders and the conventions they carry (skipped without the data)."""

import numpy as np
import pytest

from raycam.capture.datasets import (
    load_babelcalib,
    load_bouguet_mono,
    load_bouguet_stereo,
    load_ocamcalib,
    real_data_dir,
)


def local_affine_errors(view, target, spacing):
    """Predict each corner from its grid neighbours by a local affine map (board -> image).

    Correct point ids make this accurate to a pixel or two even on a strong fisheye; a wrong
    id mapping gives errors of tens of pixels.
    """
    pts = target[view.point_ids]
    px = view.pixels
    errs, cell_px = [], []
    for i in range(len(pts)):
        d = np.linalg.norm(pts - pts[i], axis=1)
        nb = np.flatnonzero((d > 0) & (d < 1.5 * spacing))
        if len(nb) < 4:
            continue
        A = np.c_[pts[nb] - pts[i], np.ones(len(nb))]
        sol, *_ = np.linalg.lstsq(A[:, [0, 1, 3]] if np.ptp(pts[:, 2]) == 0 else A, px[nb], rcond=None)
        errs.append(np.linalg.norm(sol[-1] - px[i]))
        cell_px.append(np.median(np.linalg.norm(px[nb] - px[i], axis=1)))
    return np.array(errs), np.array(cell_px)


def test_missing_data_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="real data not found"):
        real_data_dir(tmp_path / "nowhere")


def test_bouguet_mono_matches_reference_with_opencv(real_data):
    cv2 = pytest.importorskip("cv2")
    ds = load_bouguet_mono(real_data)
    assert len(ds.views) == 25 and all(len(v.pixels) == 156 for v in ds.views)
    views = ds.views[:20]
    obj = [v.points.astype(np.float32) for v in views]
    img = [v.pixels.astype(np.float32) for v in views]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (ds.width, ds.height), None, None,
                                             flags=cv2.CALIB_FIX_K3)
    ref = ds.reference["20img"]
    # same data, same model: OpenCV and the Bouguet toolbox agree on the intrinsics, which also
    # confirms the pixel convention (a half-pixel shift would move cc by 0.5)
    assert rms < 0.2
    assert np.allclose([K[0, 0], K[1, 1]], ref["fc"], atol=1.0)
    assert np.allclose([K[0, 2], K[1, 2]], ref["cc"], atol=0.3)
    assert np.isclose(dist[0, 0], ref["kc"][0], atol=0.01)


def test_bouguet_stereo(real_data):
    left, right = load_bouguet_stereo(real_data)
    assert len(left.views) == len(right.views) == 14
    assert all(len(v.pixels) == 54 for v in left.views + right.views)
    assert np.isclose(np.linalg.norm(left.reference["stereo_results"]["T"]), 99.8, atol=0.5)


@pytest.mark.parametrize("name, n_views, n_corners", [("VMRImage", 10, 42), ("Mei_paracatadioptric", 10, 48)])
def test_ocamcalib(real_data, name, n_views, n_corners):
    ds = load_ocamcalib(name, real_data)
    assert len(ds.views) == n_views and all(len(v.pixels) == n_corners for v in ds.views)
    assert all(np.all((v.pixels > -1) & (v.pixels < [ds.width, ds.height])) for v in ds.views)


def test_ocamcalib_rejects_unknown_name(real_data):
    with pytest.raises(ValueError, match="'VMRImage', 'Mei_paracatadioptric'"):
        load_ocamcalib("KaidanOmni", real_data)


@pytest.mark.parametrize("subset, spacing", [("ov_plane", 0.75), ("ov_cube", 4.0)])
def test_babelcalib_ids_are_consistent(real_data, subset, spacing):
    for split in ("train", "test"):
        ds = load_babelcalib(subset, split, real_data)
        assert ds.width == 1280 and ds.height == 800
        v = ds.views[0]
        assert len(v.pixels) == len(v.points) > 100
        errs, cell_px = local_affine_errors(v, ds.target_points, spacing)
        assert len(errs) > 50
        # a local affine map predicts a corner to a small fraction of a grid cell (the rest is
        # fisheye curvature); a wrong id mapping would be off by whole cells
        assert np.median(errs / cell_px) < 0.15, np.median(errs / cell_px)


def test_babelcalib_cube_is_three_dimensional(real_data):
    ds = load_babelcalib("ov_cube", "train", real_data)
    seen = ds.target_points[np.unique(np.concatenate([v.point_ids for v in ds.views]))]
    # four boards on a cube: the observed points span three dimensions
    assert np.linalg.svd(seen - seen.mean(0), compute_uv=False)[2] > 5.0


@pytest.mark.parametrize("subset", ["ov_plane", "ov_cube"])
def test_babelcalib_agrees_with_its_own_parser(real_data, subset, rng):
    """BabelCalib's .mat holds its MATLAB parse of the same .orpc files (1-based)."""
    import scipy.io

    ds = load_babelcalib(subset, "train", real_data)
    mat = scipy.io.loadmat(ds.folder / "train.mat", squeeze_me=True, struct_as_record=False)
    boards = np.atleast_1d(mat["boards"])
    for view, c in zip(ds.views, np.atleast_1d(mat["corners"])):
        x = np.asarray(c.x, dtype=float).T
        cs = np.asarray(c.cspond, dtype=int)
        assert np.allclose(view.pixels + 1.0, x)
        for k in rng.choice(len(x), 20, replace=False):
            b = boards[cs[1, k] - 1]
            Rt = np.asarray(b.Rt, dtype=float).reshape(3, 4)
            X = np.r_[np.asarray(b.X, dtype=float)[:, cs[0, k] - 1], 0.0]
            assert np.allclose(view.points[k], Rt[:, :3] @ X + Rt[:, 3])


def test_scrambled_ids_are_detectable(real_data, rng):
    from dataclasses import replace

    ds = load_babelcalib("ov_plane", "train", real_data)
    v = ds.views[0]
    bad = replace(v, point_ids=rng.permutation(v.point_ids))
    errs, cell = local_affine_errors(bad, ds.target_points, 0.75)
    assert len(errs) == 0 or np.median(errs / cell) > 0.5
