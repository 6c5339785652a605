"""The calibration block of camera files: every camera type writes it, load_calibration reads it
back (poses to rotation-vector precision), old files without it load, and damage is a clean
ValueError naming the field."""

from __future__ import annotations

import json

import numpy as np
import pytest

import raycam
from raycam.geometry import Pose, so3_exp
from raycam.io import load_calibration, read_camera_file, save_calibration
from raycam.models import KannalaBrandt, PinholeBrown, SplineCentral, SplineNoncentral, load_camera

W, H = 96, 64
PIN = PinholeBrown(W, H, 60.0, 61.0, 47.7, 31.2, dist=(-0.1, 0.01, 0.001, 0.0, 0.0))


def _cameras():
    kb = KannalaBrandt(W, H, 30.0, 30.0, 47.5, 31.5)
    spline = SplineCentral.from_camera(kb, 4)
    from raycam.sim.registry import fisheye_noncentral

    gen = PIN.to_generic(step=4)
    return {"pinhole": PIN, "kannala-brandt": kb, "generic": gen, "spline-central": spline,
            "spline-noncentral": SplineNoncentral.from_camera(fisheye_noncentral(W, H, fov_deg=120.0), grid=4)}


def _poses(rng, n):
    R = so3_exp(rng.normal(0, 0.5, (n, 3)))
    t = rng.normal(0, 1, (n, 3)) + [0, 0, 5]
    R[1], t[1] = np.nan, np.nan  # image 1 not posed
    return R, t


@pytest.mark.parametrize("kind", ["pinhole", "kannala-brandt", "generic", "spline-central", "spline-noncentral"])
def test_every_camera_type_round_trips(kind, rng, tmp_path):
    cam = _cameras()[kind]
    R, t = _poses(rng, 4)
    names = [f"img{j}.png" for j in range(4)]
    path = tmp_path / "camera.json"
    save_calibration(path, cam, frame="test frame", image_names=names, cam_from_target=(R, t), units="mm",
                     metadata={"status": "OK"})
    cal = raycam.load_calibration(path)
    assert cal.metadata["status"] == "OK"
    assert type(cal.camera) is type(cam) and cal.frame == "test frame" and cal.units == "mm"
    assert cal.image_names == tuple(names)
    np.testing.assert_array_equal(cal.posed, [True, False, True, True])
    ok = cal.posed
    np.testing.assert_allclose(cal.cam_from_target.R[ok], R[ok], atol=1e-14)
    assert cal.cam_from_target.t[ok].tobytes() == t[ok].tobytes()  # translations exact through JSON
    assert np.isnan(cal.cam_from_target.R[1]).all() and np.isnan(cal.cam_from_target.t[1]).all()
    np.testing.assert_allclose(cal.pose("img2.png").apply([[1.0, 2.0, 3.0]]), [R[2] @ [1, 2, 3] + t[2]], atol=1e-13)
    with pytest.raises(KeyError, match="was not posed"):
        cal.pose("img1.png")
    with pytest.raises(KeyError, match="no image 'nope'"):
        cal.pose("nope")
    assert cal.cam_from_rig is None and cal.rig_cameras == ()
    # the camera itself is unchanged: same projection as the one saved
    back = load_camera(path)
    q = np.array([[10.0, 20.0], [50.5, 30.25]])
    if hasattr(cam, "unproject"):
        np.testing.assert_array_equal(back.unproject(q)[0], cam.unproject(q)[0])
    else:
        np.testing.assert_array_equal(back.rays(q)[0].directions, cam.rays(q)[0].directions)
    # one header and at most one sidecar: the private folder the camera was first written to is gone
    assert all(p.name == "camera.json" or p.name.startswith("camera.") and p.suffix == ".npz"
               for p in tmp_path.iterdir()), sorted(p.name for p in tmp_path.iterdir())


def test_rig_frames(rng, tmp_path):
    cam = _cameras()["spline-noncentral"]
    R, t = _poses(rng, 3)
    rig = Pose(so3_exp(rng.normal(0, 0.3, (2, 3))), rng.normal(0, 0.1, (2, 3)), check=False)
    save_calibration(tmp_path / "rig.json", cam, frame="rig frame: camera 0's", image_names=["a", "b", "c"],
                     cam_from_target=Pose(R, t, check=False), rig_cameras=[0, 1], cam_from_rig=rig)
    cal = load_calibration(tmp_path / "rig.json")
    assert cal.rig_cameras == (0, 1)
    np.testing.assert_allclose(cal.cam_from_rig.R, rig.R, atol=1e-14)
    np.testing.assert_array_equal(cal.cam_from_rig.t, rig.t)
    block = read_camera_file(tmp_path / "rig.json")[0]["calibration"]
    assert [e["camera"] for e in block["cam_from_rig"]] == [0, 1]


def test_old_file_without_block_loads(tmp_path):
    PIN.save(tmp_path / "old.json")
    cal = load_calibration(tmp_path / "old.json")
    assert cal.frame is None and cal.image_names == () and cal.posed.shape == (0,)
    assert isinstance(cal.camera, PinholeBrown)


def test_save_errors(rng, tmp_path):
    R, t = _poses(rng, 2)
    args = dict(frame="f", image_names=["a", "b"], cam_from_target=(R, t))
    with pytest.raises(ValueError, match=r"cam_from_target\[1\].image 'a' appears twice"):
        save_calibration(tmp_path / "c.json", PIN, **{**args, "image_names": ["a", "a"]})
    with pytest.raises(ValueError, match="calibration.frame must be a non-empty string"):
        save_calibration(tmp_path / "c.json", PIN, **{**args, "frame": ""})
    with pytest.raises(ValueError, match=r"save_calibration: cam_from_target.R must have shape \(3,3,3\)"):
        save_calibration(tmp_path / "c.json", PIN, **{**args, "image_names": ["a", "b", "c"]})
    with pytest.raises(ValueError, match="marked posed but is not finite"):
        save_calibration(tmp_path / "c.json", PIN, **args, posed=[True, True])
    with pytest.raises(ValueError, match=r"cam_from_target row 0 \('a'\) is not a rotation .*det -1"):
        save_calibration(tmp_path / "c.json", PIN, **{**args, "cam_from_target": (R * [1, -1, 1], t)})
    with pytest.raises(ValueError, match="rig_cameras and cam_from_rig go together"):
        save_calibration(tmp_path / "c.json", PIN, **args, rig_cameras=[0])
    assert not list(tmp_path.iterdir())  # nothing written on an error


def _with_block(tmp_path, block):
    PIN.save(tmp_path / "c.json")
    h = json.loads((tmp_path / "c.json").read_text())
    h["calibration"] = block
    (tmp_path / "c.json").write_text(json.dumps(h))
    return tmp_path / "c.json"


GOOD = {"frame": "f", "cam_from_target": [{"image": "a", "rotvec": [0, 0, 0.1], "t": [0, 0, 1]}]}


@pytest.mark.parametrize("block, match", [
    ([], "calibration must be a JSON object, got list"),
    ({**GOOD, "poses": []}, r"calibration has unknown key\(s\) \['poses'\]"),
    ({"cam_from_target": []}, "calibration.frame is missing"),
    ({"frame": "f"}, "calibration.cam_from_target is missing"),
    ({**GOOD, "frame": 3}, "calibration.frame must be a non-empty string"),
    ({**GOOD, "units": ""}, "calibration.units must be a non-empty string"),
    ({**GOOD, "frame": "x" * 5000}, "calibration.frame must be a non-empty string of at most 4096"),
    ({**GOOD, "cam_from_target": {"a": 1}}, "calibration.cam_from_target must be a list"),
    ({**GOOD, "cam_from_target": [[0, 0, 0]]}, r"cam_from_target\[0\] must have exactly the keys"),
    ({**GOOD, "cam_from_target": [{"image": "a", "rotvec": [0, 0], "t": [0, 0, 1]}]},
     r"cam_from_target\[0\].rotvec must be a list of 3 finite numbers"),
    ({**GOOD, "cam_from_target": [{"image": "a", "rotvec": [0, 0, 0], "t": [0, True, 1]}]},
     r"cam_from_target\[0\].t must be a list of 3 finite numbers"),
    ({**GOOD, "cam_from_target": [{"image": "a", "rotvec": [0, 0, 0], "t": None}]},
     r"cam_from_target\[0\].t must be a list of 3 finite numbers"),
    ({**GOOD, "cam_from_target": [{"image": 7, "rotvec": None, "t": None}]},
     r"cam_from_target\[0\].image must be a non-empty string"),
    ({**GOOD, "cam_from_target": GOOD["cam_from_target"] * 2}, r"cam_from_target\[1\].image 'a' appears twice"),
    ({**GOOD, "cam_from_rig": [{"camera": -1, "rotvec": [0, 0, 0], "t": [0, 0, 0]}]},
     r"cam_from_rig\[0\].camera must be a non-negative integer"),
    ({**GOOD, "cam_from_rig": [{"camera": 0, "rotvec": None, "t": None}]},
     r"cam_from_rig\[0\].rotvec must be a list of 3 finite numbers"),
])
def test_corrupt_block_is_a_clean_error(tmp_path, block, match):
    path = _with_block(tmp_path, block)
    for load in (load_calibration, load_camera, read_camera_file):
        with pytest.raises(ValueError, match=match):
            load(path)
