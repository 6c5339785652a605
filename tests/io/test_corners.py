"""The corners file and the CornerSet it holds: exact round trip, and clear errors."""

import json

import numpy as np
import pytest

from raycam.capture.observations import CornerSet, CornerView
from raycam.io.corners import load_corners, save_corners


def _set(rng, n_views=3):
    px = [rng.uniform(0, [639, 479], (n, 2)) for n in (5, 0, 7)[:n_views]]
    pts = [np.c_[rng.uniform(0, 100, (len(p), 2)), np.zeros(len(p))] for p in px]
    ids = [np.arange(len(p)) * 3 for p in px]
    return CornerSet.from_arrays(px, pts, (640, 480), names=["a.png", "b.png", "c.png"][:n_views], ids=ids)


def test_round_trip_is_exact(tmp_path):
    cs = _set(np.random.default_rng(0))
    path = save_corners(tmp_path / "c.json", cs)
    back = load_corners(path)
    assert back.image_size == (640, 480) and back.units == "mm" and back.planar
    assert [v.name for v in back.views] == ["a.png", "b.png", "c.png"]
    for a, b in zip(cs.views, back.views):
        np.testing.assert_array_equal(a.pixels, b.pixels)
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.ids, b.ids)
    assert back.n_corners == 12 and len(back) == 3
    assert not list(tmp_path.glob(".*.tmp"))


def test_subset_and_planar_flag():
    cs = _set(np.random.default_rng(1))
    sub = cs.subset([2, 0])
    assert [v.name for v in sub.views] == ["c.png", "a.png"]
    v3d = CornerView("cube", [[1.0, 2.0]], [[0.0, 0.0, 5.0]])
    assert not CornerSet((10, 10), (v3d,)).planar
    with pytest.raises(ValueError, match="out of range"):
        cs.subset([3])


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(format="other"), "not a raycam corners file"),
    (lambda d: d.update(version=2), "version"),
    (lambda d: d.pop("views"), "lacks the key 'views'"),
    (lambda d: d.update(image_size=[640]), "image_size"),
    (lambda d: d.update(image_size=[640, -1]), "image_size"),
    (lambda d: d.update(image_size=[640.0, 480]), "image_size"),
    (lambda d: d["views"][0].update(pixels=[[1, 2, 3]] * 5), r"views\[0\].pixels"),
    (lambda d: d["views"][0].update(pixels="x"), r"views\[0\].pixels"),
    (lambda d: d["views"][0].update(points=[[1, 2, "a"]] * 5), r"views\[0\].points"),
    (lambda d: d["views"][0].pop("points"), "lacks 'points'"),
    (lambda d: d["views"][0].update(pixels=d["views"][0]["pixels"][:3]), "5 points"),
    (lambda d: d["views"][0].update(ids=[0, 0, 1, 2, 3]), "unique"),
    (lambda d: d["views"][0].update(ids=[0, 1]), "ids"),
    (lambda d: d["views"][0].update(name=3), "name"),
    (lambda d: d.update(views={}), "views must be a list"),
    (lambda d: d.update(views=[]), "views must hold at least one view"),
    (lambda d: d.update(units=""), "units must be one of mm, cm, m, in"),
    (lambda d: d.update(units="metres"), "units must be one of mm, cm, m, in"),
    (lambda d: d.update(units=" mm"), "got ' mm'"),
    (lambda d: d.update(units="px"), "units"),
    (lambda d: d.update(units=25), "got 25"),
    (lambda d: d.update(units=None), "got None"),
])
def test_malformed_files_name_the_field(tmp_path, edit, match):
    cs = _set(np.random.default_rng(2))
    path = save_corners(tmp_path / "c.json", cs)
    d = json.loads(path.read_text())
    edit(d)
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=match):
        load_corners(path)


@pytest.mark.parametrize("text, match", [
    ("", r"load_corners: .*c.json is empty"), ("[1, 2]", "JSON object"), ("{\"a\": NaN}", "not a number JSON allows"),
    ("[" * 100000, "JSON"),
])
def test_not_json(tmp_path, text, match):
    p = tmp_path / "c.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_corners(p)


def test_non_finite_and_binary(tmp_path):
    p = tmp_path / "c.json"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="UTF-8"):
        load_corners(p)
    with pytest.raises(FileNotFoundError):
        load_corners(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="finite"):
        CornerView("a", [[np.nan, 1.0]], [[0.0, 0.0, 0.0]])


def test_cornerset_checks():
    with pytest.raises(ValueError, match="image_size"):
        CornerSet((0, 480), ())
    with pytest.raises(TypeError, match="CornerView"):
        CornerSet((640, 480), ("view",))
    with pytest.raises(ValueError, match="3 pixels but 2 points"):
        CornerView("a", np.zeros((3, 2)), np.zeros((2, 3)))
    with pytest.raises(TypeError, match="integers"):
        CornerView("a", np.zeros((1, 2)), np.zeros((1, 3)), ids=[0.5])


@pytest.mark.parametrize("given, stored", [("mm", "mm"), ("MM", "mm"), ("Cm", "cm"), ("m", "m"), ("M", "m"),
                                           ("in", "in"), ("IN", "in"), (None, "mm")])
def test_units_are_a_documented_set_read_in_any_case(tmp_path, given, stored):
    """Every unit of CORNER_UNITS in any case; no key: mm; written back lower-case."""
    path = save_corners(tmp_path / "c.json", _set(np.random.default_rng(3)))
    d = json.loads(path.read_text())
    if given is None:
        d.pop("units")
    else:
        d["units"] = given
    path.write_text(json.dumps(d))
    back = load_corners(path)
    assert back.units == stored
    assert json.loads(save_corners(tmp_path / "d.json", back).read_text())["units"] == stored


def test_save_refuses_an_undocumented_unit(tmp_path):
    cs = CornerSet.from_arrays([np.zeros((1, 2))], [np.zeros((1, 3))], (10, 10), units="furlong")
    with pytest.raises(ValueError, match="save_corners: units must be one of mm, cm, m, in .*'furlong'"):
        save_corners(tmp_path / "c.json", cs)
    assert not list(tmp_path.iterdir())
