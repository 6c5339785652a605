"""Fuzzers for every loader: damaged or hostile files raise ValueError, TypeError or OSError
(subclasses included), never anything else, and never hang or allocate without bound.

Bounded for CI (a few hundred examples each, about a minute in all); raise ``RAYCAM_FUZZ_EXAMPLES``
for a long run outside CI (and set ``RAYCAM_FUZZ_RANDOM`` for new random examples).
"""

from __future__ import annotations

import io
import json
import os
import zipfile

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from raycam.capture import Correspondences, ImageCorrespondences, load_correspondences, save_correspondences  # noqa: E402
from raycam.io import read_camera_file  # noqa: E402
from raycam.models import GenericCamera, PinholeBrown, load_camera  # noqa: E402

CLEAN = (ValueError, TypeError, OSError)
N = int(os.environ.get("RAYCAM_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=N, deadline=None, derandomize="RAYCAM_FUZZ_RANDOM" not in os.environ,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _corr_bytes(tmp_path) -> bytes:
    rng = np.random.default_rng(0)
    ims = []
    for j in range(2):
        ids = rng.choice(40, size=12, replace=False)
        pts = np.c_[rng.normal(size=(12, 2)), np.zeros(12)]
        ims.append(ImageCorrespondences(ids, pts, rng.uniform(size=12) > 0.2,
                                        rng.uniform(0, 9, (12, 2)) if j else None))
    corr = Correspondences(tuple(ims), 40, planar=True, pixel_positions=rng.uniform(0, 9, (40, 2)),
                           metadata={"width": 10, "height": 4})
    return save_correspondences(tmp_path / "seed.npz", corr).read_bytes()


def _uncompressed(data: bytes) -> bytes:
    """The same archive stored without compression, so mutations reach the .npy headers."""
    src = zipfile.ZipFile(io.BytesIO(data))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
    return buf.getvalue()


def _mutate(data: bytes, flips, cut, insert) -> bytes:
    b = bytearray(data)
    for pos, val in flips:
        b[pos % len(b)] = val
    if insert:
        pos, chunk = insert
        b[pos % len(b):pos % len(b)] = chunk
    return bytes(b[:cut]) if cut is not None else bytes(b)


MUTATIONS = dict(
    flips=st.lists(st.tuples(st.integers(0, 2**20), st.integers(0, 255)), max_size=6),
    cut=st.none() | st.integers(0, 4000),
    insert=st.none() | st.tuples(st.integers(0, 2**20), st.binary(min_size=1, max_size=16)),
)


def _set_at(doc, where, value):
    """A deep copy of the JSON ``doc`` with ``value`` at the key path ``where``."""
    out = json.loads(json.dumps(doc))
    target = out
    for k in where[:-1]:
        target = target[k]
    target[where[-1]] = value
    return out


def _expect_clean(load, path):
    try:
        load(path)
    except CLEAN:
        pass


@pytest.mark.parametrize("layout", ["compressed", "stored"])
def test_fuzz_correspondence_bytes(tmp_path, layout):
    seed = _corr_bytes(tmp_path)
    if layout == "stored":
        seed = _uncompressed(seed)

    @FUZZ
    @given(**MUTATIONS)
    def run(flips, cut, insert):
        path = tmp_path / "fuzz.npz"
        path.write_bytes(_mutate(seed, flips, cut, insert))
        _expect_clean(load_correspondences, path)

    run()


JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
                    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4),
                    max_leaves=12)


def test_fuzz_correspondence_header_values(tmp_path):
    seed = _corr_bytes(tmp_path)
    with np.load(io.BytesIO(seed)) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays.pop("header")))
    keys = sorted(header)

    @FUZZ
    @given(key=st.sampled_from(keys), value=JSON, drop=st.booleans())
    def run(key, value, drop):
        h = dict(header)
        if drop:
            del h[key]
        else:
            h[key] = value
        path = tmp_path / "h.npz"
        np.savez(path, header=np.array(json.dumps(h)), **arrays)
        _expect_clean(load_correspondences, path)

    run()


def _camera_pair(tmp_path):
    cam = PinholeBrown(24, 16, 20.0, 20.0, 11.5, 7.5).to_generic(step=4)
    cam.save(tmp_path / "cam.json")
    header = (tmp_path / "cam.json").read_bytes()
    sidecar = next(tmp_path.glob("cam.*.npz"))
    return header, sidecar


def test_fuzz_camera_header_text(tmp_path):
    header, _ = _camera_pair(tmp_path)

    @FUZZ
    @given(**MUTATIONS)
    def run(flips, cut, insert):
        (tmp_path / "cam.json").write_bytes(_mutate(header, flips, cut, insert))
        _expect_clean(GenericCamera.load, tmp_path / "cam.json")
        _expect_clean(load_camera, tmp_path / "cam.json")

    run()


def test_fuzz_camera_header_values(tmp_path):
    header, _ = _camera_pair(tmp_path)
    h0 = json.loads(header)
    paths = [(k,) for k in h0] + [(k, j) for k in ("grid", "params", "arrays", "provenance") for j in h0.get(k, {})]

    @FUZZ
    @given(where=st.sampled_from(paths), value=JSON)
    def run(where, value):
        h = json.loads(header)
        target = h
        for k in where[:-1]:
            target = target[k]
        target[where[-1]] = value
        (tmp_path / "cam.json").write_text(json.dumps(h))
        _expect_clean(GenericCamera.load, tmp_path / "cam.json")

    run()


def test_fuzz_camera_sidecar(tmp_path):
    header, sidecar = _camera_pair(tmp_path)
    data = sidecar.read_bytes()
    h0 = json.loads(header)

    @FUZZ
    @given(**MUTATIONS)
    def run(flips, cut, insert):
        import hashlib

        bad = _mutate(data, flips, cut, insert)
        sidecar.write_bytes(bad)
        h = dict(h0, arrays=dict(h0["arrays"], sha256=hashlib.sha256(bad).hexdigest()))  # a matching digest
        (tmp_path / "cam.json").write_text(json.dumps(h))
        _expect_clean(GenericCamera.load, tmp_path / "cam.json")
        _expect_clean(read_camera_file, tmp_path / "cam.json")

    run()


def test_fuzz_parametric_camera_values(tmp_path):
    PinholeBrown(24, 16, 20.0, 20.0, 11.5, 7.5).save(tmp_path / "p.json")
    h0 = json.loads((tmp_path / "p.json").read_text())
    paths = [(k,) for k in h0] + [("params", k) for k in h0["params"]]

    @FUZZ
    @given(where=st.sampled_from(paths), value=JSON)
    def run(where, value):
        (tmp_path / "p.json").write_text(json.dumps(_set_at(h0, where, value)))
        _expect_clean(load_camera, tmp_path / "p.json")

    run()


def test_fuzz_camera_calibration_block(tmp_path):
    """A hostile calibration block (frame, cam_from_target, cam_from_rig) is a ValueError naming
    the calibration field, or a file that loads; never another exception."""
    from raycam.io import load_calibration, save_calibration

    rng = np.random.default_rng(0)
    cam = PinholeBrown(24, 16, 20.0, 20.0, 11.5, 7.5)
    R = np.stack([np.eye(3)] * 3)
    t = rng.normal(size=(3, 3))
    save_calibration(tmp_path / "cam.json", cam, frame="f", image_names=["a", "b", "c"], cam_from_target=(R, t),
                     units="mm", rig_cameras=[0, 1], cam_from_rig=(R[:2], t[:2]))
    h0 = json.loads((tmp_path / "cam.json").read_text())
    b0 = h0["calibration"]
    paths = [("calibration",)] + [("calibration", k) for k in b0] + [
        ("calibration", k, i, f) for k in ("cam_from_target", "cam_from_rig") for i in range(2) for f in b0[k][i]] + [
        ("calibration", "cam_from_target", 0, "t", 1)]

    @FUZZ
    @given(where=st.sampled_from(paths), value=JSON)
    def run(where, value):
        (tmp_path / "cam.json").write_text(json.dumps(_set_at(h0, where, value)))
        try:
            load_calibration(tmp_path / "cam.json")
        except ValueError as exc:
            assert "calibration" in str(exc), exc

    run()
