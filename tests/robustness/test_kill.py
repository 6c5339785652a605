"""``kill -9`` during every kind of write: the previous file or folder survives whole, and the
next write leaves no temporary behind (a killed process cannot clean up; its successor does)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import raycam

# the raycam under test (the checkout with PYTHONPATH=src, or the installed one in CI, which
# alone holds the built _core)
SRC = str(Path(raycam.__file__).resolve().parents[1])

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env, capture_output=True,
                          timeout=300)


def _tree(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def _temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


# Deterministic kills: the child SIGKILLs itself at the worst moment of each kind of write.
SUICIDE = """
import os, signal
def die(*a, **k):
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_kill_between_temp_file_and_rename_keeps_the_old_file(tmp_path):
    (tmp_path / "f.txt").write_text("old")
    p = _python(SUICIDE + """
from raycam import _atomic
_atomic.os.replace = die
_atomic.write_atomic("f.txt", "new" * 100000)
""", tmp_path)
    assert p.returncode == -signal.SIGKILL
    assert (tmp_path / "f.txt").read_text() == "old"
    assert _temporaries(tmp_path)  # the dead writer's temporary is there ...
    p = _python("from raycam._atomic import write_atomic; write_atomic('f.txt', 'next')", tmp_path)
    assert p.returncode == 0 and (tmp_path / "f.txt").read_text() == "next"
    assert _temporaries(tmp_path) == []  # ... and the next write removed it


def test_kill_during_correspondence_save(tmp_path):
    code = """
import numpy as np
from raycam.capture import Correspondences, ImageCorrespondences, save_correspondences, load_correspondences
def corr(k):
    ims = tuple(ImageCorrespondences(np.arange(50), np.full((50, 3), float(k)) * [1, 1, 0]) for _ in range(3))
    return Correspondences(ims, 50, planar=True)
"""
    assert _python(code + "save_correspondences('c.npz', corr(1))", tmp_path).returncode == 0
    p = _python(SUICIDE + code + """
from raycam import _atomic
_atomic.os.replace = die
save_correspondences('c.npz', corr(2))
""", tmp_path)
    assert p.returncode == -signal.SIGKILL
    check = code + "import sys; c = load_correspondences('c.npz'); print(c.images[0].object_points[0, 0])"
    out = _python(check, tmp_path)
    assert out.returncode == 0 and out.stdout.decode().strip() == "1.0"
    assert _python(code + "save_correspondences('c.npz', corr(3))", tmp_path).returncode == 0
    assert _temporaries(tmp_path) == []


@pytest.mark.parametrize("when", ["sidecar", "header", "cleanup"])
def test_kill_during_camera_save(tmp_path, when):
    code = """
import numpy as np
from raycam.models import GenericCamera, PinholeBrown
def cam(f):
    return PinholeBrown(40, 30, f, f, 19.5, 14.5).to_generic(step=5)
"""
    assert _python(code + "cam(30.0).save('cam.json')", tmp_path).returncode == 0
    before = _tree(tmp_path)
    # the writes are: sidecar (write_atomic), header (write_atomic), then the old sidecar's unlink
    hook = {"sidecar": "_atomic.os.replace = die",
            "header": "import itertools; n = itertools.count(); r = _atomic.os.replace\n"
                      "_atomic.os.replace = lambda a, b: die() if next(n) == 1 else r(a, b)",
            "cleanup": "from raycam.io import camera_file; camera_file.Path.unlink = die"}[when]
    p = _python(SUICIDE + code + "from raycam import _atomic\n" + hook + "\ncam(31.0).save('cam.json')", tmp_path)
    assert p.returncode == -signal.SIGKILL, p.stderr.decode()
    out = _python(code + "c = GenericCamera.load('cam.json'); print(c.metadata, c.directions[0, 0].tolist())", tmp_path)
    assert out.returncode == 0, out.stderr.decode()
    if when != "cleanup":
        now = _tree(tmp_path)
        assert all(now.get(k) == v for k, v in before.items())  # the old pair, untouched (plus a new orphan)
    assert _python(code + "cam(32.0).save('cam.json')", tmp_path).returncode == 0
    assert _temporaries(tmp_path) == []
    assert len([p for p in tmp_path.iterdir() if p.suffix == ".npz"]) == 1  # no orphaned sidecar


def test_kill_in_the_middle_of_an_output_folder(tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    (out / "report.json").write_text('{"run": 1}')
    (out / "notes.txt").write_text("the user's")
    before = _tree(out)
    p = _python(SUICIDE + """
from raycam._atomic import atomic_directory, write_atomic
with atomic_directory("res", keep_previous=True) as stage:
    write_atomic(stage / "report.json", '{"run": 2}')
    write_atomic(stage / "camera.json", "{}")
    die()
""", tmp_path)
    assert p.returncode == -signal.SIGKILL
    assert _tree(out) == before
    p = _python("""
from raycam._atomic import atomic_directory, write_atomic
with atomic_directory("res", keep_previous=True) as stage:
    write_atomic(stage / "report.json", '{"run": 3}')
""", tmp_path)
    assert p.returncode == 0
    assert json.loads((out / "report.json").read_text()) == {"run": 3}
    assert (out / "notes.txt").read_text() == "the user's"  # other files are kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]  # no staging folder left


def test_kill_between_the_renames_of_the_fallback_swap(tmp_path):
    # where renameat2 is missing: the previous folder is moved aside, then the new one in
    out = tmp_path / "res"
    out.mkdir()
    (out / "report.json").write_text('{"run": 1}')
    p = _python(SUICIDE + """
from raycam import _atomic
_atomic._exchange = lambda a, b: False
real = _atomic.os.rename
calls = []
def rename(a, b):
    calls.append(a)
    real(a, b)
    if len(calls) == 1:
        die()
_atomic.os.rename = rename
with _atomic.atomic_directory("res", keep_previous=True) as stage:
    _atomic.write_atomic(stage / "report.json", '{"run": 2}')
""", tmp_path)
    assert p.returncode == -signal.SIGKILL
    assert not out.exists()  # killed with the previous folder aside ...
    p = _python("""
from raycam._atomic import atomic_directory, write_atomic
with atomic_directory("res", keep_previous=True) as stage:
    pass
""", tmp_path)
    assert p.returncode == 0
    assert json.loads((out / "report.json").read_text()) == {"run": 1}  # ... and restored by the next run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_kill_the_cli_at_random_moments(tmp_path):
    # a real `raycam calibrate`, killed at several moments of a second run into the same --out
    argv = ["-m", "raycam", "calibrate", "--images", "6", "--step", "10", "--model", "central", "--quiet",
            "--no-figure", "--out", "res"]
    env = dict(os.environ, PYTHONPATH=SRC)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=tmp_path, env=env, check=True, capture_output=True, timeout=300)
    runtime = time.perf_counter() - t0
    first = _tree(tmp_path / "res")
    assert "report.json" in first and "camera_central.json" in first
    for frac in (0.2, 0.5, 0.8, 0.95):
        p = subprocess.Popen([sys.executable, *argv, "--seed", "7"], cwd=tmp_path, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(frac * runtime)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
        now = _tree(tmp_path / "res")
        if now != first:  # the run finished before the kill: then it is whole
            report = json.loads((tmp_path / "res" / "report.json").read_text())
            assert "--seed 7" in report["generated_by"] or report["input"]["seed"] == 7
            first = now
        assert set(now) >= {"report.json", "camera_central.json"}
    subprocess.run([sys.executable, *argv], cwd=tmp_path, env=env, check=True, capture_output=True, timeout=300)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    assert _temporaries(tmp_path / "res") == []
