"""The calibration data model and its file format."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from raycam._npz import arrays_digest
from raycam.capture import (
    FORMAT_VERSION,
    Correspondences,
    ImageCorrespondences,
    load_correspondences,
    save_correspondences,
)


def _example(rng, planar=False):
    ims = []
    for j in range(3):
        ids = rng.choice(50, size=30, replace=False)
        pts = rng.normal(size=(30, 3))
        if planar:
            pts[:, 2] = 0.0
        valid = rng.uniform(size=30) > 0.2
        pts[~valid] = np.nan
        ip = rng.uniform(0, 100, (30, 2)) if j != 1 else None
        ims.append(ImageCorrespondences(ids, pts, valid, ip))
    return Correspondences(tuple(ims), 50, planar=planar, pixel_positions=rng.uniform(0, 100, (50, 2)),
                           metadata={"device": "test", "unit": "m"})


def test_round_trip(tmp_path, rng):
    corr = _example(rng, planar=True)
    path = save_correspondences(tmp_path / "c.npz", corr)
    back = load_correspondences(path)
    assert back.n_images == 3 and back.n_pixels == 50 and back.planar and back.metadata == {"device": "test", "unit": "m"}
    np.testing.assert_array_equal(back.pixel_positions, corr.pixel_positions)
    for a, b in zip(corr.images, back.images):
        np.testing.assert_array_equal(a.pixel_ids, b.pixel_ids)
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(a.object_points, b.object_points)  # NaN compare equal here
        assert (a.image_points is None) == (b.image_points is None)
    assert [p.name for p in tmp_path.iterdir()] == ["c.npz"]  # no temporary file left behind


def test_save_is_atomic_on_failure(tmp_path, rng, monkeypatch):
    corr = _example(rng)
    path = tmp_path / "c.npz"
    save_correspondences(path, corr)
    before = path.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(RuntimeError):
        save_correspondences(path, _example(rng))
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["c.npz"]


def test_dense_view_and_coverage(rng):
    corr = _example(rng)
    pts, val = corr.dense()
    assert pts.shape == (3, 50, 3) and val.shape == (3, 50)
    for j, im in enumerate(corr.images):
        np.testing.assert_array_equal(val[j, im.pixel_ids], im.valid)
        np.testing.assert_array_equal(pts[j, im.pixel_ids[im.valid]], im.object_points[im.valid])
        others = np.setdiff1d(np.arange(50), im.pixel_ids)
        assert not val[j, others].any() and np.isnan(pts[j, others]).all()
    np.testing.assert_array_equal(corr.coverage(), val.sum(0))
    sub = corr.subset([2, 0])
    np.testing.assert_array_equal(sub.dense()[1], val[[2, 0]])


def test_invalid_rows_become_nan(rng):
    im = ImageCorrespondences([0, 1], [[1.0, 2, 3], [4, 5, 6]], np.array([True, False]))
    assert np.isnan(im.object_points[1]).all() and im.n_valid == 1
    with pytest.raises(ValueError):
        im.object_points[0, 0] = 7.0  # frozen arrays


def test_bad_image_input():
    with pytest.raises(ValueError, match=r"ImageCorrespondences: pixel_ids and object_points must have the same length, got 2 and 3"):
        ImageCorrespondences([0, 1], np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"ImageCorrespondences: pixel_ids must be distinct, got id 4 more than once"):
        ImageCorrespondences([4, 4], np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"ImageCorrespondences: object_points must be finite where valid, got NaN or inf at row 1"):
        ImageCorrespondences([0, 1], [[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(ValueError, match=r"ImageCorrespondences: object_points must have shape \(N,3\)"):
        ImageCorrespondences([0, 1], np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"ImageCorrespondences: pixel_ids must be non-negative"):
        ImageCorrespondences([-1, 1], np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"ImageCorrespondences: valid must have shape \(2,\)"):
        ImageCorrespondences([0, 1], np.zeros((2, 3)), np.ones(3, bool))
    with pytest.raises(ValueError, match=r"ImageCorrespondences: image_points must have shape \(2,2\)"):
        ImageCorrespondences([0, 1], np.zeros((2, 3)), None, np.zeros((3, 2)))


def test_bad_camera_input():
    im = ImageCorrespondences([0, 9], np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"Correspondences: images\[0\].pixel_ids must be < n_pixels = 5, got 9"):
        Correspondences((im,), 5)
    with pytest.raises(TypeError, match=r"Correspondences: images\[1\] must be an ImageCorrespondences"):
        Correspondences((im, "x"), 10)
    bumpy = ImageCorrespondences([0, 1], [[0, 0, 0], [0, 0, 0.5]])
    with pytest.raises(ValueError, match=r"Correspondences: images\[0\].object_points must have z = 0 for a planar object"):
        Correspondences((bumpy,), 10, planar=True)
    with pytest.raises(ValueError, match=r"Correspondences: metadata must be JSON-serialisable"):
        Correspondences((im,), 10, metadata={"x": object()})
    with pytest.raises(ValueError, match=r"Correspondences: pixel_positions must have shape \(10,2\)"):
        Correspondences((im,), 10, pixel_positions=np.zeros((9, 2)))


def test_loader_rejects_foreign_and_future_files(tmp_path, rng):
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match=r"load_correspondences: .* has no header"):
        load_correspondences(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"load_correspondences: .*junk.npz.* is not a readable NPZ archive"):
        load_correspondences(tmp_path / "junk.npz")
    path = save_correspondences(tmp_path / "c.npz", _example(rng))
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"]))
    header["version"] = FORMAT_VERSION + 1
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "future.npz", **arrays)
    with pytest.raises(ValueError, match=rf"load_correspondences: unsupported version {FORMAT_VERSION + 1}"):
        load_correspondences(tmp_path / "future.npz")
    del arrays["valid_1"], arrays["header"]
    header["version"] = FORMAT_VERSION
    header["sha256"] = arrays_digest(arrays)
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(ValueError, match=r"does not hold the arrays its header lists; missing \['valid_1'\]"):
        load_correspondences(tmp_path / "broken.npz")
    assert os.path.exists(path)


def test_save_rejects_wrong_type(tmp_path):
    with pytest.raises(TypeError, match=r"save_correspondences: corr must be a Correspondences"):
        save_correspondences(tmp_path / "x.npz", {"a": 1})


def test_restrict_pixels_keeps_ids_and_drops_the_rest():
    ims = (ImageCorrespondences(np.array([0, 2, 3]), np.arange(9.0).reshape(3, 3)),
           ImageCorrespondences(np.array([1, 3]), np.ones((2, 3)), valid=np.array([True, False])))
    corr = Correspondences(ims, 4)
    keep = np.array([False, True, False, True])
    sub = corr.restrict_pixels(keep)
    assert sub.n_pixels == 4 and sub.n_images == 2
    assert sub.images[0].pixel_ids.tolist() == [3] and np.array_equal(sub.images[0].object_points, [[6.0, 7, 8]])
    assert sub.images[1].pixel_ids.tolist() == [1, 3] and sub.images[1].valid.tolist() == [True, False]
    P, V = sub.dense()
    assert not V[:, [0, 2]].any()
    with pytest.raises(ValueError, match=r"Correspondences.restrict_pixels: keep must be a bool array of shape \(4,\)"):
        corr.restrict_pixels(np.ones(3, bool))
    with pytest.raises(ValueError, match="restrict_pixels: keep must be a bool array"):
        corr.restrict_pixels(np.ones(4))


# --- corrupted and hostile files (issue 12) ------------------------------------------------


def _arrays_and_header(path):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads(str(arrays.pop("header")))


def _write(path, arrays, header, *, digest=True):
    if digest:
        header = dict(header, sha256=arrays_digest(arrays))
    np.savez(path, header=np.array(json.dumps(header)), **arrays)
    return path


def test_checksum_catches_a_changed_value(tmp_path, rng):
    path = save_correspondences(tmp_path / "c.npz", _example(rng))
    arrays, header = _arrays_and_header(path)
    arrays["object_points_0"][3, 1] += 1e-9
    _write(tmp_path / "x.npz", arrays, header, digest=False)
    with pytest.raises(ValueError, match=r"load_correspondences: .* do not match the checksum"):
        load_correspondences(tmp_path / "x.npz")


def test_version_1_files_without_checksum_still_load(tmp_path, rng):
    corr = _example(rng)
    arrays, header = _arrays_and_header(save_correspondences(tmp_path / "c.npz", corr))
    header["version"] = 1
    del header["sha256"]
    back = load_correspondences(_write(tmp_path / "v1.npz", arrays, header, digest=False))
    np.testing.assert_array_equal(back.images[2].pixel_ids, corr.images[2].pixel_ids)


@pytest.mark.parametrize("key, value, match", [
    ("n_pixels", 10**13, r"header n_pixels must be an integer in \[0, 1099511627776\]"),
    ("n_pixels", 10**12, r"pixel_positions must have shape \(1000000000000,2\), got \(50,2\)"),
    ("n_pixels", 3.5, "header n_pixels must be an integer"),
    ("n_pixels", True, "header n_pixels must be an integer"),
    ("n_pixels", 10, r"pixel_ids must be < n_pixels = 10"),
    ("n_images", 10**9, "header n_images must be an integer in"),
    ("n_images", -1, "header n_images must be an integer in"),
    ("n_images", "3", "header n_images must be an integer in"),
    ("has_image_points", [True], "has_image_points must be a list of 3 booleans"),
    ("has_image_points", None, "has_image_points must be a list of 3 booleans"),
    ("planar", "yes", "header planar must be a boolean"),
    ("has_pixel_positions", 1, "header has_pixel_positions must be a boolean"),
    ("metadata", [1, 2], "header metadata must be a JSON object"),
    ("format", "other", "has format 'other'"),
    ("version", True, "unsupported version True"),
])
def test_hostile_header_values(tmp_path, rng, key, value, match):
    arrays, header = _arrays_and_header(save_correspondences(tmp_path / "c.npz", _example(rng)))
    header[key] = value
    with pytest.raises(ValueError, match=match):
        load_correspondences(_write(tmp_path / "x.npz", arrays, header))


@pytest.mark.parametrize("header_text", ["[1, 2]", "null", "{", '"text"'])
def test_header_that_is_not_an_object(tmp_path, header_text):
    np.savez(tmp_path / "x.npz", header=np.array(header_text))
    with pytest.raises(ValueError, match="load_correspondences: header of .* (must be a JSON object|is not valid JSON)"):
        load_correspondences(tmp_path / "x.npz")


def test_header_array_of_wrong_kind(tmp_path):
    np.savez(tmp_path / "x.npz", header=np.zeros(3))
    with pytest.raises(ValueError, match="header must be a JSON string"):
        load_correspondences(tmp_path / "x.npz")


def _npy_bytes(arr, declared_shape):
    import io as _io
    buf = _io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": arr.dtype.str, "fortran_order": False, "shape": declared_shape})
    return buf.getvalue() + arr.tobytes()


def test_member_declaring_a_huge_shape_is_refused_before_allocating(tmp_path):
    import zipfile

    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("header.npy", _npy_bytes(np.array("{}"), ()))
        zf.writestr("pixel_ids_0.npy", _npy_bytes(np.arange(4, dtype=np.int64), (10**12,)))
    with pytest.raises(ValueError, match=r"member 'pixel_ids_0.npy' declares shape \(1000000000000,\)"):
        load_correspondences(path)


def test_object_arrays_are_never_unpickled(tmp_path):
    import zipfile

    path = tmp_path / "pickle.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("header.npy", _npy_bytes(np.array([1], dtype=np.int64), (1,)).replace(b"<i8", b"|O "))
    with pytest.raises(ValueError, match="holds Python objects|not a readable NPZ"):
        load_correspondences(path)


def test_dense_refuses_an_impossible_allocation():
    corr = Correspondences((ImageCorrespondences([0, 5], np.zeros((2, 3))),), 10**12)
    with pytest.raises(ValueError, match=r"Correspondences.dense: 1 images x n_pixels = 1000000000000 would take"):
        corr.dense()


@pytest.mark.parametrize("cut", [0, 10, 100, 0.5, 0.9, -1])
def test_truncated_files(tmp_path, rng, cut):
    data = save_correspondences(tmp_path / "c.npz", _example(rng)).read_bytes()
    n = int(cut * len(data)) if isinstance(cut, float) else (cut if cut >= 0 else len(data) + cut)
    (tmp_path / "t.npz").write_bytes(data[:n])
    with pytest.raises(ValueError, match="load_correspondences: "):
        load_correspondences(tmp_path / "t.npz")


def test_missing_file_and_directory_are_os_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_correspondences(tmp_path / "nope.npz")
    with pytest.raises(IsADirectoryError):
        load_correspondences(tmp_path)
