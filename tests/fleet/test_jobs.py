"""Fleet jobs and manifests: fields, defaults, errors, fingerprints."""

from __future__ import annotations

import json

import pytest

from raycam.fleet import FleetJob, as_jobs, load_manifest


class TestFleetJob:
    def test_simulated_defaults_are_raycam_calibrates(self):
        j = FleetJob("cam01", device="pinhole")
        assert j.kind == "simulated"
        assert j.resolved() == {"camera_id": "cam01", "kind": "simulated", "device": "pinhole", "images": 20,
                                "step": 4, "noise_px": 0.2, "target": "grid", "seed": 0, "model": "both"}

    def test_corners_defaults(self):
        j = FleetJob("lab7", corners="a/b.json")
        assert j.kind == "corners" and j.resolved() == {"camera_id": "lab7", "kind": "corners",
                                                         "corners": "a/b.json", "model": "auto"}

    @pytest.mark.parametrize("kwargs, exc, match", [
        ({"camera_id": "a b", "device": "pinhole"}, ValueError, "camera_id must be"),
        ({"camera_id": ".hidden", "device": "pinhole"}, ValueError, "camera_id must be"),
        ({"camera_id": "x" * 129, "device": "pinhole"}, ValueError, "camera_id must be"),
        ({"camera_id": 7, "device": "pinhole"}, TypeError, "camera_id must be a str"),
        ({"camera_id": "a"}, ValueError, "exactly one of device, corners and image_glob, got none"),
        ({"camera_id": "a", "device": "pinhole", "corners": "c.json"}, ValueError, "got device, corners"),
        ({"camera_id": "a", "device": "nope"}, ValueError, "device must be one of .*'pinhole'"),
        ({"camera_id": "a", "device": "pinhole", "model": "auto"}, ValueError, "model must be one of"),
        ({"camera_id": "a", "device": "pinhole", "images": 3}, ValueError, "images must be >= 4"),
        ({"camera_id": "a", "device": "pinhole", "images": 6.0}, TypeError, "images must be an integer"),
        ({"camera_id": "a", "device": "pinhole", "step": 0}, ValueError, "step must be >= 1"),
        ({"camera_id": "a", "device": "pinhole", "step": 5000}, ValueError, "step must be from 1 to 1024"),
        ({"camera_id": "a", "device": "pinhole", "noise_px": -1.0}, ValueError, "noise_px must be finite"),
        ({"camera_id": "a", "device": "pinhole", "noise_px": float("nan")}, ValueError, "noise_px must be finite"),
        ({"camera_id": "a", "device": "pinhole", "target": "cube"}, ValueError, "target must be one of"),
        ({"camera_id": "a", "corners": "c.json", "seed": 1}, ValueError, "seed apply to simulated jobs only"),
        ({"camera_id": "a", "corners": ""}, ValueError, "corners / image_glob must be a path"),
        ({"camera_id": "a", "corners": "c.json", "model": ""}, ValueError, "model must be one of .auto., .opencv8."),
    ])
    def test_exceptions(self, kwargs, exc, match):
        with pytest.raises(exc, match=match):
            FleetJob(**kwargs)

    def test_fingerprint_follows_what_is_computed(self):
        a = FleetJob("c", device="pinhole")
        assert a.fingerprint() == FleetJob("c", device="pinhole", images=20, seed=0).fingerprint()  # defaults
        assert a.fingerprint() != FleetJob("c", device="pinhole", seed=1).fingerprint()
        assert a.fingerprint() != FleetJob("d", device="pinhole").fingerprint()
        c1, c2 = FleetJob("c", corners="x/a.json"), FleetJob("c", corners="y/b.json")
        assert c1.fingerprint(b"{}") == c2.fingerprint(b"{}")  # a moved file is the same camera
        assert c1.fingerprint(b"{}") != c1.fingerprint(b"{ }")
        with pytest.raises(ValueError, match="needs its input's content"):
            c1.fingerprint()

    def test_from_dict_rejects_unknown_fields(self):
        with pytest.raises(ValueError, match="unknown field.*'lens'"):
            FleetJob.from_dict({"camera_id": "a", "device": "pinhole", "lens": "9x6"})
        with pytest.raises(TypeError, match="a job must be an object"):
            FleetJob.from_dict(["a"])

    def test_duplicate_ids(self):
        with pytest.raises(ValueError, match="'a' appears twice \\(jobs 0 and 2\\)"):
            as_jobs([{"camera_id": "a", "device": "pinhole"}, {"camera_id": "b", "device": "pinhole"},
                     FleetJob("a", device="fisheye")])


class TestLoadManifest:
    def test_csv(self, tmp_path):
        (tmp_path / "m.csv").write_text("# a fleet\ncamera_id,device,corners,seed,images,noise_px\n"
                                        "cam01,pinhole,,1,6,0.5\n\ncam02,fisheye,,,,\nlab,,sub/c.json,,,\n")
        jobs = load_manifest(tmp_path / "m.csv")
        assert jobs == [FleetJob("cam01", device="pinhole", seed=1, images=6, noise_px=0.5),
                        FleetJob("cam02", device="fisheye"),
                        FleetJob("lab", corners=str(tmp_path.resolve() / "sub" / "c.json"))]

    def test_json_list_and_object(self, tmp_path):
        jobs = [{"camera_id": "a", "device": "x-slit", "seed": 3}, {"camera_id": "b", "corners": "/abs/c.json"}]
        (tmp_path / "m.json").write_text(json.dumps(jobs))
        (tmp_path / "o.json").write_text(json.dumps({"format": "raycam-fleet-manifest", "version": 1, "jobs": jobs}))
        want = [FleetJob("a", device="x-slit", seed=3), FleetJob("b", corners="/abs/c.json")]
        assert load_manifest(tmp_path / "m.json") == want == load_manifest(tmp_path / "o.json")

    @pytest.mark.parametrize("name, text, exc, match", [
        ("m.csv", "camera_id,device\n", ValueError, "no jobs"),
        ("m.csv", "camera_id,device\na,pinhole,extra\n", ValueError, "row 1 has more cells than the header"),
        ("m.csv", "camera_id,device,seed\na,pinhole,one\n", ValueError, "row 1: seed must be a number, got 'one'"),
        ("m.csv", "camera_id,device,lens\na,pinhole,x\n", ValueError, "job 0: unknown field.*'lens'"),
        ("m.json", "{not json", ValueError, "not valid JSON"),
        ("m.json", '{"jobs": []}', ValueError, "raycam-fleet-manifest"),
        ("m.json", '"a"', ValueError, "must be a list of jobs"),
        ("m.json", '[{"camera_id": "a", "device": "pinhole", "seed": "1"}]', TypeError, "seed must be an integer"),
    ])
    def test_exceptions(self, tmp_path, name, text, exc, match):
        (tmp_path / name).write_text(text)
        with pytest.raises(exc, match=match):
            load_manifest(tmp_path / name)

    def test_missing_file(self, tmp_path):
        with pytest.raises(FileNotFoundError):
            load_manifest(tmp_path / "none.csv")
