"""Camera files: exact round trips for every kind and layout, atomic writes, every error path."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import raycam
from raycam.io import FORMAT_VERSION, read_camera_file, write_camera_file
from raycam.models import GenericCamera, KannalaBrandt, PinholeBrown, UnifiedOmni, load_camera

W, H = 96, 64
PIN = PinholeBrown(W, H, 60.0, 61.0, 47.7, 31.2, dist=(-0.1, 0.01, 0.001, 0.0, 0.0))


def _cameras(rng):
    g = PIN.to_generic(step=4)
    px = g.grid.pixels()
    central = GenericCamera.central([0.1, 0.2, -0.3], g.directions, width=W, height=H, grid=g.grid,
                                    metadata={"note": "central", "rms_px": 0.123456789012345678})
    axial = GenericCamera.axial([0.0, 0.1, 0.0], [1.0, 0.0, 0.001], 0.01 * px[..., 0] / 3.0, g.directions,
                                width=W, height=H, grid=g.grid, mask=g.mask & (px[..., 1] < 40))
    pts = np.stack([0.01 * px[..., 0], np.sin(px[..., 1]), np.zeros(px.shape[:2])], axis=-1)
    noncentral = GenericCamera.noncentral(pts, g.directions, width=W, height=H, grid=g.grid,
                                          ref_direction=[0.0, 0.1, 1.0])
    sp = np.c_[rng.uniform(0, W - 1, 60), rng.uniform(0, H - 1, 60)]
    scattered = GenericCamera.central([0, 0, 0], PIN.unproject(sp)[0], width=W, height=H, pixels=sp)
    wide = KannalaBrandt(W, H, 20.0, 20.0, 47.5, 31.5).to_generic(step=5)
    return {"central": central, "axial": axial, "noncentral": noncentral, "scattered": scattered, "wide": wide}


def _assert_identical(a: GenericCamera, b: GenericCamera) -> None:
    assert (a.kind, a.width, a.height, a.grid, a.metadata) == (b.kind, b.width, b.height, b.grid, b.metadata)
    aa, ba = a.arrays(), b.arrays()
    assert sorted(aa) == sorted(ba)
    for k in aa:
        assert aa[k].dtype == ba[k].dtype and aa[k].shape == ba[k].shape
        assert aa[k].tobytes() == ba[k].tobytes(), k  # bitwise, NaN included
    for k in ("center", "axis_point", "axis_direction", "ref_direction"):
        x, y = getattr(a, k), getattr(b, k)
        assert (x is None and y is None) or x.tobytes() == y.tobytes(), k


@pytest.mark.parametrize("name", ["central", "axial", "noncentral", "scattered", "wide"])
def test_round_trip_exact(name, rng, tmp_path):
    cam = _cameras(rng)[name]
    path = tmp_path / "cam.json"
    cam.save(path)
    back = GenericCamera.load(path)
    _assert_identical(cam, back)
    q = np.c_[rng.uniform(0, W - 1, 50), rng.uniform(0, H - 1, 50)]
    r1, v1 = cam.rays(q)
    r2, v2 = back.rays(q)
    np.testing.assert_array_equal(v1, v2)
    assert r1.directions.tobytes() == r2.directions.tobytes() and r1.origins.tobytes() == r2.origins.tobytes()
    # write - read - write gives the same sidecar (content-addressed name)
    back.save(tmp_path / "again.json")
    assert json.loads((tmp_path / "again.json").read_text())["arrays"]["sha256"] == \
        json.loads(path.read_text())["arrays"]["sha256"]


def test_header_content(rng, tmp_path):
    cam = _cameras(rng)["central"]
    path = tmp_path / "cam.json"
    cam.save(path)
    h = json.loads(path.read_text())
    assert h["format_version"] == FORMAT_VERSION == 1
    assert h["model"] == "generic-central" and (h["width"], h["height"]) == (W, H)
    assert h["grid"] == {"type": "dense", "u0": 0.0, "v0": 0.0, "step": 4.0, "nu": 25, "nv": 17}
    assert h["params"]["center"] == [0.1, 0.2, -0.3]
    assert h["provenance"]["raycam_version"] == raycam.__version__
    assert h["provenance"]["date"].endswith("Z") and isinstance(h["provenance"]["argv"], list)
    assert h["arrays"]["file"] == f"cam.{h['arrays']['sha256'][:12]}.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["cam.json", h["arrays"]["file"]])


def test_overwrite_replaces_the_pair(rng, tmp_path):
    cams = _cameras(rng)
    path = tmp_path / "cam.json"
    cams["central"].save(path)
    cams["axial"].save(path)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 2 and not any(f.endswith(".tmp") for f in files)
    _assert_identical(GenericCamera.load(path), cams["axial"])


def test_crash_before_commit_keeps_the_old_pair(rng, tmp_path, monkeypatch):
    cams = _cameras(rng)
    path = tmp_path / "cam.json"
    cams["central"].save(path)
    real_replace = os.replace

    def crash_on_header(src, dst):
        if Path(dst) == path:
            raise OSError("simulated crash")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_header)
    with pytest.raises(OSError, match="simulated crash"):
        cams["noncentral"].save(path)
    monkeypatch.undo()
    _assert_identical(GenericCamera.load(path), cams["central"])  # old pair intact
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


def _saved(rng, tmp_path):
    path = tmp_path / "cam.json"
    _cameras(rng)["central"].save(path)
    return path, json.loads(path.read_text())


def _rewrite(path, header):
    path.write_text(json.dumps(header))


class TestErrors:
    def test_unknown_key(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        h["colour"] = "red"
        _rewrite(path, h)
        with pytest.raises(ValueError, match=r"read_camera_file: .*unknown key\(s\) \['colour'\]"):
            GenericCamera.load(path)

    def test_unknown_nested_keys(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        h["provenance"]["host"] = "x"
        _rewrite(path, h)
        with pytest.raises(ValueError, match="provenance must have exactly the keys"):
            read_camera_file(path)
        path, h = _saved(rng, tmp_path)
        h["grid"]["skew"] = 0.0
        _rewrite(path, h)
        with pytest.raises(ValueError, match=r"GenericCamera.load: unknown grid key\(s\) \['skew'\]"):
            GenericCamera.load(path)
        path, h = _saved(rng, tmp_path)
        h["params"]["focal"] = 1.0
        _rewrite(path, h)
        with pytest.raises(ValueError, match=r"GenericCamera.load: unknown params key\(s\) \['focal'\]"):
            GenericCamera.load(path)

    def test_scattered_count_mismatch(self, rng, tmp_path):
        path = tmp_path / "cam.json"
        _cameras(rng)["scattered"].save(path)
        h = json.loads(path.read_text())
        h["grid"]["n"] = 3
        _rewrite(path, h)
        with pytest.raises(ValueError, match="grid n is 3 but the sidecar holds 60 sample pixels"):
            GenericCamera.load(path)

    def test_newer_version(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        h["format_version"] = FORMAT_VERSION + 1
        _rewrite(path, h)
        with pytest.raises(ValueError, match="has format_version 2, newer than the 1 this raycam reads"):
            GenericCamera.load(path)

    @pytest.mark.parametrize("bad", [0, "1", 1.0, None, True])
    def test_bad_version(self, bad, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        h["format_version"] = bad
        _rewrite(path, h)
        with pytest.raises(ValueError, match="format_version must be a positive integer"):
            read_camera_file(path)

    def test_missing_key(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        del h["width"]
        _rewrite(path, h)
        with pytest.raises(ValueError, match=r"missing key\(s\) \['width'\]"):
            read_camera_file(path)

    def test_missing_sidecar(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        (tmp_path / h["arrays"]["file"]).unlink()
        with pytest.raises(FileNotFoundError, match="the sidecar .* named by .* is missing"):
            GenericCamera.load(path)

    def test_tampered_sidecar(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        side = tmp_path / h["arrays"]["file"]
        data = bytearray(side.read_bytes())
        data[-100] ^= 1
        side.write_bytes(bytes(data))
        with pytest.raises(ValueError, match="does not match the digest"):
            GenericCamera.load(path)

    def test_sidecar_path_escape(self, rng, tmp_path):
        path, h = _saved(rng, tmp_path)
        h["arrays"]["file"] = "../elsewhere.npz"
        _rewrite(path, h)
        with pytest.raises(ValueError, match="arrays.file must be a file name beside the header"):
            read_camera_file(path)

    def test_not_a_camera_file(self, tmp_path):
        p = tmp_path / "x.json"
        p.write_text("[1, 2]")
        with pytest.raises(ValueError, match="must hold a JSON object, got list"):
            read_camera_file(p)
        p.write_text("{not json")
        with pytest.raises(ValueError, match="is not valid JSON"):
            read_camera_file(p)
        with pytest.raises(FileNotFoundError):
            read_camera_file(tmp_path / "absent.json")

    def test_wrong_model(self, tmp_path):
        p = tmp_path / "m.json"
        write_camera_file(p, {"model": "pinhole-brown", "width": 4, "height": 3, "params": {"fx": 1.0}})
        header, arrays = read_camera_file(p)
        assert header["params"] == {"fx": 1.0} and arrays == {} and "arrays" not in header
        with pytest.raises(ValueError, match="GenericCamera.load: model must be one of 'generic-central'"):
            GenericCamera.load(p)

    def test_write_errors(self, tmp_path):
        base = {"model": "m", "width": 1, "height": 1, "params": {}}
        with pytest.raises(ValueError, match=r"write_camera_file: unknown header key\(s\) \['extra'\]"):
            write_camera_file(tmp_path / "a.json", {**base, "extra": 1})
        with pytest.raises(ValueError, match=r"write_camera_file: missing header key\(s\) \['params'\]"):
            write_camera_file(tmp_path / "a.json", {k: v for k, v in base.items() if k != "params"})
        with pytest.raises(ValueError, match="write_camera_file: header holds a value JSON cannot store"):
            write_camera_file(tmp_path / "a.json", {**base, "metadata": {"x": float("nan")}})
        with pytest.raises(TypeError, match="write_camera_file: header is not JSON-serialisable"):
            write_camera_file(tmp_path / "a.json", {**base, "metadata": {"x": object()}})
        assert list(tmp_path.iterdir()) == []


class TestParametricFiles:
    @pytest.mark.parametrize("model", [
        PinholeBrown(W, H, 60.0, 61.0, 47.7, 31.2, dist=(-0.1, 0.01, 0.001, 0.0, 0.0)),
        PinholeBrown(W, H, 60.0, 61.0, 47.7, 31.2, dist=(-0.1, 0.01, 0.001, 0.0, 0.0, 0.1, 0.2, 0.3)),
        KannalaBrandt(W, H, 20.0, 20.5, 47.5, 31.5, k=(0.01, -0.002, 1e-4, -1e-5)),
        UnifiedOmni(W, H, 0.8, 30.0, 30.0, 47.5, 31.5),
        UnifiedOmni(W, H, 0.8, 30.0, 30.0, 47.5, 31.5, dist=(-0.1, 0.01, 1e-3, -1e-3)),
    ])
    def test_round_trip(self, model, tmp_path):
        path = tmp_path / "m.json"
        model.save(path)
        back = type(model).load(path)
        assert back == model and back.params.tobytes() == model.params.tobytes()
        assert load_camera(path) == model
        h = json.loads(path.read_text())
        assert h["params"] == dict(zip(model.param_names, model.params.tolist())) and "arrays" not in h
        assert [p.name for p in tmp_path.iterdir()] == ["m.json"]

    def test_load_camera_dispatch_and_errors(self, rng, tmp_path):
        cam = _cameras(rng)["axial"]
        cam.save(tmp_path / "g.json")
        assert isinstance(load_camera(tmp_path / "g.json"), GenericCamera)
        write_camera_file(tmp_path / "x.json", {"model": "mrcal-splined", "width": 1, "height": 1, "params": {}})
        with pytest.raises(ValueError, match="load_camera: model must be one of 'generic-central'.*got 'mrcal-splined'"):
            load_camera(tmp_path / "x.json")
        with pytest.raises(ValueError, match="KannalaBrandt.load: model must be 'kannala-brandt', got 'generic-axial'"):
            KannalaBrandt.load(tmp_path / "g.json")
        PinholeBrown(W, H, 60.0, 61.0, 47.7, 31.2).save(tmp_path / "p.json")
        h = json.loads((tmp_path / "p.json").read_text())
        h["params"]["k7"] = 0.0
        (tmp_path / "p.json").write_text(json.dumps(h))
        with pytest.raises(ValueError, match="PinholeBrown.load: params must have the keys"):
            PinholeBrown.load(tmp_path / "p.json")


def _hostile(rng, tmp_path, name="central", header_edit=None, array_edit=None):
    """Save a camera, edit its header and arrays, rewrite the pair consistently (valid digest)."""
    path = tmp_path / "cam.json"
    _cameras(rng)[name].save(path)
    h, arrays = read_camera_file(path)
    h = {k: v for k, v in h.items() if k not in ("format_version", "arrays", "provenance")}
    if header_edit:
        header_edit(h)
    if array_edit:
        array_edit(arrays)
    write_camera_file(path, h, arrays)
    return path


def _set(key, value):
    return lambda h: h.__setitem__(key, value)


def _arr(key, fn):
    def edit(a):
        a[key] = fn(a[key])
    return edit


HOSTILE_HEADERS = [
    ("no grid", lambda h: h.pop("grid"), r"missing header key\(s\) \['grid'\]"),
    ("width 2**63", _set("width", 2**63), r"width must be an integer in \[1, 16777216\], got 9223372036854775808"),
    ("width 0", _set("width", 0), "width must be an integer in"),
    ("width float", _set("width", 96.0), "width must be an integer in"),
    ("width str", _set("width", "96"), "width must be an integer in"),
    ("height bool", _set("height", True), "height must be an integer in"),
    ("height -5", _set("height", -5), "height must be an integer in"),
    ("grid list", _set("grid", [1, 2]), "grid must be a JSON object, got list"),
    ("params str", _set("params", "x"), "params must be a JSON object, got str"),
    ("metadata list", _set("metadata", [1]), "metadata must be a JSON object, got list"),
    ("model int", _set("model", 3), "model must be one of"),
    ("grid type", lambda h: h["grid"].__setitem__("type", "hex"), "grid type must be 'dense' or 'scattered'"),
    ("grid nu huge", lambda h: h["grid"].__setitem__("nu", 2**40), r"grid nu must be an integer in \[1, 16777216\]"),
    ("grid nu float", lambda h: h["grid"].__setitem__("nu", 3.5), "grid nu must be an integer"),
    ("grid step 0", lambda h: h["grid"].__setitem__("step", 0), "PixelGrid: step must be finite and positive"),
    ("grid extra", lambda h: h["grid"].__setitem__("rot", 1), r"unknown grid key\(s\) \['rot'\]"),
    ("ref not unit", lambda h: h["params"].__setitem__("ref_direction", [0, 0, 2.0]), "params ref_direction must be stored as unit vectors"),
    ("ref short", lambda h: h["params"].__setitem__("ref_direction", [0, 1.0]), r"ref_direction must have shape \(3,\)"),
    ("ref text", lambda h: h["params"].__setitem__("ref_direction", "z"), "ref_direction must be a numeric array"),
    ("center nan", lambda h: h["params"].__setitem__("center", [0, None, 0]), "center must be a numeric array|center"),
    ("params missing", lambda h: h["params"].pop("center"), r"missing params key\(s\) \['center'\]"),
]


@pytest.mark.parametrize("edit, match", [c[1:] for c in HOSTILE_HEADERS], ids=[c[0] for c in HOSTILE_HEADERS])
def test_hostile_header_is_a_clean_error(rng, tmp_path, edit, match):
    path = _hostile(rng, tmp_path, header_edit=edit)
    with pytest.raises((ValueError, TypeError), match=match):
        GenericCamera.load(path)


HOSTILE_ARRAYS = [
    ("directions 1e300", _arr("directions", lambda d: d * 1e300), "directions must be stored as unit vectors, got length 1e\\+300"),
    ("directions 1e-300", _arr("directions", lambda d: d * 1e-300), "directions must be stored as unit vectors"),
    ("directions inf", _arr("directions", lambda d: np.where(np.isfinite(d), d * np.inf, d)), "directions must be finite where calibrated"),
    ("directions shape", _arr("directions", lambda d: d[:, :, :2]), r"directions must have shape \(17,25,3\)"),
    ("directions text", _arr("directions", lambda d: np.full(d.shape, "a")), "directions must be a numeric array"),
    ("mask int", _arr("mask", lambda m: m.astype(np.int8)), "mask must be a bool array, got dtype int8"),
    ("mask shape", _arr("mask", lambda m: m[:3]), r"directions must have shape \(3,25,3\)"),
    ("mask none", _arr("mask", lambda m: np.zeros_like(m)), "no sample is calibrated"),
    ("missing directions", lambda a: a.pop("directions"), r"missing arrays key\(s\) \['directions'\]"),
    ("extra array", lambda a: a.__setitem__("colour", np.zeros(3)), r"unknown arrays key\(s\) \['colour'\]"),
]


@pytest.mark.parametrize("edit, match", [c[1:] for c in HOSTILE_ARRAYS], ids=[c[0] for c in HOSTILE_ARRAYS])
def test_hostile_arrays_are_a_clean_error(rng, tmp_path, edit, match):
    path = _hostile(rng, tmp_path, array_edit=edit)
    with pytest.raises((ValueError, TypeError), match=match):
        GenericCamera.load(path)


def test_hostile_scattered_count(rng, tmp_path):
    path = _hostile(rng, tmp_path, "scattered", header_edit=lambda h: h["grid"].__setitem__("n", True))
    with pytest.raises(ValueError, match="grid n is True but the sidecar holds 60 sample pixels"):
        GenericCamera.load(path)


def test_binary_garbage_header(tmp_path):
    p = tmp_path / "x.json"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="read_camera_file: .* is not valid JSON"):
        GenericCamera.load(p)
