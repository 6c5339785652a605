"""The rig corners file: every view names its camera, ``frame`` groups one instant's views."""

import json

import numpy as np
import pytest

from raycam.io.corners import RIG_GAP_PX, load_corners, load_rig_corners, save_rig_corners


def _view(name, camera, frame, px, with_frame=True):
    px = np.asarray(px, float)
    v = {"name": name, "camera": camera, "pixels": px.tolist(),
         "points": np.c_[px * 0.1, np.zeros(len(px))].tolist()}
    if with_frame:
        v["frame"] = frame
    return v


def _doc(views, units="mm"):
    return {"format": "raycam-corners", "version": 1, "image_size": [100, 50], "units": units, "views": views}


def _write(tmp_path, doc):
    p = tmp_path / "rig.json"
    p.write_text(json.dumps(doc))
    return p


def test_frames_group_cameras_into_side_by_side_shots(tmp_path):
    views = [_view("l1", "left", 1, [[0, 0], [10, 20]]), _view("r1", "right", "1", [[99, 49]]),
             _view("r2", "right", 2, [[5, 5]]), _view("l_alone", "left", None, [[3, 4]], with_frame=False),
             _view("l2", "left", 2, [[7, 8]])]
    rig = load_rig_corners(_write(tmp_path, _doc(views)))
    assert rig.cameras == ("left", "right") and rig.frames == ("1", "2", "l_alone")
    assert rig.camera_index.tolist() == [0, 1, 1, 0, 0] and rig.frame_index.tolist() == [0, 0, 1, 2, 1]
    assert rig.sub_images == ((0, 100, 50), (100 + RIG_GAP_PX, 100, 50))
    cs = rig.composite()
    assert cs.image_size == (200 + RIG_GAP_PX, 50) and [v.name for v in cs.views] == ["1", "2", "l_alone"]
    # frame 1: left's pixels as they are, right's shifted by its sub-image's first column
    np.testing.assert_array_equal(cs.views[0].pixels, [[0, 0], [10, 20], [99 + 100 + RIG_GAP_PX, 49]])
    np.testing.assert_array_equal(cs.views[1].pixels, [[5 + 100 + RIG_GAP_PX, 5], [7, 8]])
    assert cs.views[0].points.shape == (3, 3)
    assert [v.name for v in rig.camera_set(1).views] == ["r1", "r2"]
    # the round trip keeps cameras and frames (a view alone keeps no frame)
    back = load_rig_corners(save_rig_corners(tmp_path / "back.json", rig))
    assert back.frames == rig.frames and back.cameras == rig.cameras
    assert back.frame_index.tolist() == rig.frame_index.tolist()
    assert "frame" not in json.loads((tmp_path / "back.json").read_text())["views"][3]


def test_a_file_of_one_camera_still_loads_as_corners(tmp_path):
    """Naming the camera of every view is allowed in a single-camera file (load_corners)."""
    cs = load_corners(_write(tmp_path, _doc([_view("a", "cam", 1, [[1, 1]]), _view("b", "cam", 2, [[2, 2]])])))
    assert [v.name for v in cs.views] == ["a", "b"]


@pytest.mark.parametrize("views, match", [
    ([_view("a", "l", 1, [[1, 1]]), {"name": "b", "pixels": [], "points": []}], r"views\[1\] \('b'\) lacks a camera"),
    ([{"name": "b", "pixels": [], "points": []}, _view("a", "l", 1, [[1, 1]])], r"views\[1\] \('a'\) names a camera"),
    ([_view("a", "l", 1, [[1, 1]]), _view("b", "l", "1", [[2, 2]])], r"views\[1\] and views\[0\] are both camera 'l' in frame '1'"),
    ([_view("a", "", 1, [[1, 1]])], r"views\[0\].camera must be a non-empty string"),
    ([_view("a", 3, 1, [[1, 1]])], r"views\[0\].camera must be a non-empty string, got 3"),
    ([_view("a", "l", True, [[1, 1]])], r"views\[0\].frame must be a non-empty string or an integer, got True"),
    ([_view("a", "l", 1.5, [[1, 1]])], r"views\[0\].frame"),
    ([_view("a", "l", [1], [[1, 1]])], r"views\[0\].frame"),
    ([_view("a", "l", 1, [[100, 1]])], r"camera 'l'.*outside"),
    ([_view("x", "l", "a", [[1, 1]]), _view("a", "r", None, [[1, 1]], with_frame=False)], "frame 'a' is also the name"),
])
def test_malformed_rig_files_name_the_view(tmp_path, views, match):
    with pytest.raises(ValueError, match=match):
        load_rig_corners(_write(tmp_path, _doc(views)))


def test_frame_without_camera_and_rig_read_as_one_camera(tmp_path):
    v = {"name": "a", "frame": 1, "pixels": [[1, 1]], "points": [[0, 0, 0]]}
    with pytest.raises(ValueError, match=r"views\[0\] \('a'\) has a frame but no camera"):
        load_corners(_write(tmp_path, _doc([v])))
    p = _write(tmp_path, _doc([_view("a", "l", 1, [[1, 1]]), _view("b", "r", 1, [[1, 1]])]))
    with pytest.raises(ValueError, match="holds the views of 2 cameras \\('l', 'r'\\): a rig; read it with load_rig_corners"):
        load_corners(p)
    with pytest.raises(ValueError, match="load_rig_corners: .* names no camera"):
        load_rig_corners(_write(tmp_path, _doc([{"name": "a", "pixels": [[1, 1]], "points": [[0, 0, 0]]}])))
    with pytest.raises(ValueError, match="load_rig_corners: units must be one of"):
        load_rig_corners(_write(tmp_path, _doc([_view("a", "l", 1, [[1, 1]])], units="yards")))


def test_cameras_of_different_sizes_each_give_their_own(tmp_path):
    """``cameras``: a camera's own image_size; the file's image_size then only where one has none."""
    views = [_view("l1", "left", 1, [[0, 0], [150, 90]]), _view("r1", "right", 1, [[99, 49]]),
             _view("r2", "right", 2, [[5, 5]])]
    doc = {k: v for k, v in _doc(views).items() if k != "image_size"}
    doc["cameras"] = {"left": {"image_size": [160, 100]}, "right": {"image_size": [100, 50]}}
    rig = load_rig_corners(_write(tmp_path, doc))
    assert rig.image_size is None and rig.camera_sizes == ((160, 100), (100, 50))
    assert rig.sub_images == ((0, 160, 100), (160 + RIG_GAP_PX, 100, 50))
    cs = rig.composite()
    assert cs.image_size == (260 + RIG_GAP_PX, 100)
    np.testing.assert_array_equal(cs.views[0].pixels, [[0, 0], [150, 90], [99 + 160 + RIG_GAP_PX, 49]])
    assert rig.camera_set(0).image_size == (160, 100) and rig.camera_set(1).image_size == (100, 50)
    back = load_rig_corners(save_rig_corners(tmp_path / "back.json", rig))
    assert back.camera_sizes == rig.camera_sizes and back.image_size is None
    # a file's image_size for the cameras cameras leaves out; only the one that differs is written back
    doc["image_size"] = [100, 50]
    del doc["cameras"]["right"]
    rig = load_rig_corners(_write(tmp_path, doc))
    assert rig.image_size == (100, 50) and rig.camera_sizes == ((160, 100), (100, 50))
    saved = json.loads(save_rig_corners(tmp_path / "back.json", rig).read_text())
    assert saved["image_size"] == [100, 50] and saved["cameras"] == {"left": {"image_size": [160, 100]}}
    # a one-camera file may give its size under cameras too
    one = {"format": "raycam-corners", "version": 1, "cameras": {"cam": {"image_size": [20, 10]}},
           "views": [_view("a", "cam", 1, [[19, 9]])]}
    assert load_corners(_write(tmp_path, one)).image_size == (20, 10)


@pytest.mark.parametrize("cameras, image_size, match", [
    ({"left": {"image_size": [160, 100]}}, None,
     r"load_rig_corners: .*rig.json: camera 'right' has no image size: give the file's \"image_size\" or "
     r"cameras\['right'\]\.image_size"),
    ({"left": {"image_size": [160, 100]}, "middle": {"image_size": [10, 10]}}, [100, 50],
     r"cameras names 'middle', which no view names"),
    ({"left": {"image_size": [0, 100]}}, [100, 50], r"cameras\['left'\]\.image_size must be \[width, height\]"),
    ({"left": [160, 100]}, [100, 50], r"cameras must map each camera's name to \{\"image_size\""),
    ({"left": {"image_size": [50, 50]}}, [100, 50], r"camera 'left': view 'l1' pixel row 1 .* lies outside the 50x50"),
])
def test_a_camera_without_a_size_or_a_bad_size_is_named(tmp_path, cameras, image_size, match):
    views = [_view("l1", "left", 1, [[0, 0], [150, 40]]), _view("r1", "right", 1, [[99, 49]])]
    doc = {k: v for k, v in _doc(views).items() if k != "image_size"}
    doc["cameras"] = cameras
    if image_size is not None:
        doc["image_size"] = image_size
    with pytest.raises(ValueError, match=match):
        load_rig_corners(_write(tmp_path, doc))


def test_frame_views_groups_in_one_pass_in_file_order(tmp_path):
    views = [_view(f"v{i}", c, f, [[i, i]]) for i, (c, f) in enumerate(zip("llrlrr", [3, 1, 3, 2, 1, 2]))]
    rig = load_rig_corners(_write(tmp_path, _doc(views)))
    assert rig.frames == ("3", "1", "2")
    assert [s.tolist() for s in rig.frame_views()] == [[0, 2], [1, 4], [3, 5]]
