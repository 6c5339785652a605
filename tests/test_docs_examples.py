"""Every Python block of docs/*.md runs as written, and what its comments promise holds.

A block is a fragment: it uses names (``rays``, ``camera``, ``points_cam``) that the page
defines in prose. ``GIVEN`` supplies them, per block, from a small simulated problem; the block
itself is run unchanged, in a temporary working folder. A new Python block without an entry
here fails ``test_every_python_block_has_its_givens``: give it its names, and it cannot rot.
``CHECK`` then tests what the block's comments say (printed classes, shapes, round trips).
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _python_blocks() -> dict[str, str]:
    """``{"page.md:LINE": code}`` for every ```python block (LINE: its opening fence)."""
    blocks = {}
    for page in sorted(DOCS.glob("*.md")):
        text = page.read_text()
        for m in _BLOCK.finditer(text):
            blocks[f"{page.name}:{text[:m.start()].count(chr(10)) + 1}"] = m.group(1)
    return blocks


def _key(page: str, first_line: str) -> str:
    """The block of ``page`` whose first line starts with ``first_line`` (line numbers move)."""
    found = [k for k, code in BLOCKS.items() if k.startswith(page + ":") and code.startswith(first_line)]
    assert len(found) == 1, f"{page}: {len(found)} python blocks start with {first_line!r}"
    return found[0]


BLOCKS = _python_blocks()

# the names each block uses without defining them, as the page's prose describes them
GIVEN = {
    ("bundle_adjustment.md", "from raycam.calib.bundle import"): """
        from raycam.geometry import Pose, Rays
        rng = np.random.default_rng(0)
        n_rays, n_img = 60, 4
        d = np.c_[rng.uniform(-0.4, 0.4, (n_rays, 2)), np.ones(n_rays)]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        O = np.zeros(3)
        rv = np.r_[[np.zeros(3)], rng.normal(scale=0.2, size=(n_img - 1, 3))]
        tt = np.c_[rng.normal(scale=0.1, size=(n_img, 2)), rng.uniform(2.0, 3.0, n_img)]
        poses = Pose.from_rotvec(rv, tt)                  # ref_from_object, pose 0 the reference
        ray_index, pose_index, object_points = [], [], []
        for j in range(n_img):                             # where each ray meets board j (z = 0)
            R, t = poses.R[j], poses.t[j]
            lam = (R[:, 2] @ t) / (d @ R[:, 2])
            P = (lam[:, None] * d - t) @ R                 # object frame
            ray_index += list(range(n_rays)); pose_index += [j] * n_rays; object_points += list(P)
        object_points = np.array(object_points) + rng.normal(scale=1e-4, size=(n_rays * n_img, 3)) * [1, 1, 0]
        ray_index, pose_index = np.array(ray_index), np.array(pose_index)
        noisy = d + rng.normal(scale=1e-3, size=d.shape)
        rays = Rays(origins=np.zeros((n_rays, 3)), directions=noisy)
    """,
    ("calibration_linear.md", "from raycam.capture import"): """
        uv = np.array([[u, v] for v in range(2) for u in range(3)], float)
        n_pixels = len(uv)
        pixel_ids = np.array([0, 2, 4])
        object_points = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
        from raycam.capture import ImageCorrespondences
        img0 = img1 = img2 = ImageCorrespondences(pixel_ids, object_points)
    """,
    ("classify.md", "import numpy as np, raycam.sim"): "",
    ("corner_calibration.md", "import raycam"): """
        import raycam
        from raycam.models import PinholeBrown
        from raycam.sim.corner_views import simulate_corner_views
        _cs, _ = simulate_corner_views(PinholeBrown(640, 480, 500, 505, 322, 238, dist=(-0.2, 0.05, 0, 0, 0)),
                                       6, np.random.default_rng(1), noise_px=0.2)
        raycam.save_corners("corners.json", _cs)
        points_cam = np.array([[0.1, 0.05, 1.0], [-0.2, 0.1, 2.0]])
    """,
    ("corner_calibration.md", "import numpy as np, raycam, raycam.sim"): "",
    ("devices.md", "import raycam.sim as sim"): """
        pixels = np.array([[320.0, 240.0], [100.0, 90.0], [-5.0, 3.0]])
        points = np.array([[0.5, 0.2, 2.0], [-1.0, 0.3, 3.0]])
    """,
    ("devices.md", "grid = sim.PlanarGrid"): """
        import raycam.sim as sim
        dev = sim.device("fisheye")
        rng = np.random.default_rng(0)
    """,
    ("fleet.md", "from raycam.fleet import"): """
        from raycam.fleet.report import records_of
        Path("cameras.csv").write_text("camera_id,device,seed,images,step,model\\n"
                                       "cam01,pinhole,1,6,16,central\\ncam02,fisheye,2,6,16,central\\n")
    """,
    ("images_in_camera_out.md", "from raycam.capture.boards import"): """
        paths = [str(REAL / "bouguet_calib_example_mono" / f"Image{i}.tif") for i in (1, 2)]
    """,
    ("images_in_camera_out.md", "from raycam.maps import remap"): """
        import cv2
        from raycam.models import KannalaBrandt
        camera = KannalaBrandt(320, 240, 120, 121, 160, 119, k=(0.02, -0.01, 0.0, 0.0))
        image = (np.arange(240 * 320) % 251).astype(np.uint8).reshape(240, 320)
    """,
    ("models.md", "from raycam.models import GenericCamera"): "",
    ("models.md", "import numpy as np"): "",
    ("models.md", "from raycam.models import SplineNoncentral"): "",
    ("pose.md", "from raycam.pose import gp3p,"): """
        _truth, origins, directions, points_world = pose_problem(3)
    """,
    ("pose.md", "from raycam.pose import AbsolutePoseOptions"): """
        _truth, origins, directions, points_world = pose_problem(100)
        directions[:20] = np.random.default_rng(1).normal(size=(20, 3))   # 20 outliers
        focal_px = 500.0
    """,
}

# what the block's comments (or the page around it) promise; run after the block
CHECK = {
    ("bundle_adjustment.md", "from raycam.calib.bundle import"): """
        out = capsys.readouterr().out
        assert out.count("camera") >= 2 and "RMS (%)" in out
        assert res.success and res_c.success
    """,
    ("calibration_linear.md", "from raycam.capture import"): """
        assert pts.shape == (3, n_pixels, 3) and valid.shape == (3, n_pixels)
        assert valid.sum() == 9 and np.isnan(pts[~valid]).all()
    """,
    ("classify.md", "import numpy as np, raycam.sim"): """
        out = capsys.readouterr().out
        assert out.startswith("noncentral (none; 694 rays, sigma 1e-05); nearest simpler class: axial"), out
        assert "16.9 sigma" in out and "68.1 sigma" in out, out
        assert res.candidate("central").rms == pytest.approx(6.8e-4, rel=0.01)
    """,
    ("corner_calibration.md", "import raycam"): """
        assert cal.success and sum(c.chosen for c in cal.candidates) == 1
        px, ok = cal.camera.project(points_cam)
        assert px.shape == (2, 2) and ok.all()
        assert len(cal.cam_from_target) == 6
    """,
    ("corner_calibration.md", "import numpy as np, raycam, raycam.sim"): """
        assert capsys.readouterr().out.strip() == "True OK 0.27"
        assert len(cal.camera.cam_from_rig) == 2 and ok.all() and cal.posed.all()
        assert abs(np.linalg.norm(cal.camera.cam_from_rig[1].t) - 0.12) < 2e-3   # the 0.12 m baseline
    """,
    ("devices.md", "import raycam.sim as sim"): """
        assert rays.origins.shape == (3, 3)                    # (N,2) -> Rays (N)
        assert pixels.shape == (2, 2) and valid.shape == (2,)  # (N,3) -> (N,2), (N,)
        assert str(dev.true_class) in str(dev)
    """,
    ("devices.md", "grid = sim.PlanarGrid"): """
        assert len(poses) == 5 and len(obs) == 5
    """,
    ("fleet.md", "from raycam.fleet import"): """
        assert capsys.readouterr().out.startswith("2 cameras: 2 ok, 0 failed")
        assert list(records_of(table)[i]["camera_id"] for i in range(2)) == ["cam01", "cam02"]
        assert (Path("results") / "fleet.csv").is_file()
    """,
    ("images_in_camera_out.md", "from raycam.capture.boards import"): """
        assert len(corners) == 2 and corners.n_corners == 2 * 156 and len(report) == 2
    """,
    ("images_in_camera_out.md", "from raycam.maps import remap"): """
        assert map_x.shape == map_y.shape == (512, 6 * 512) and map_x.dtype == np.float32  # 6 faces side by side
        assert undistorted.shape == (512, 6 * 512)
    """,
    ("models.md", "from raycam.models import GenericCamera"): """
        assert valid.all() and miss.shape == (1,) and cam.width == 640
    """,
    ("models.md", "import numpy as np"): """
        assert dpx_dP.shape == (2, 2, 3) and dpx_dparams.shape == (2, 2, len(cam.params))
        assert idx.shape == w.shape == (2, 16)
        back, _ = cam.project(d)
        assert np.abs(back - px).max() < 1e-9                   # "round trip < 1e-9 px"
        assert sigma_rad.shape == (2,) and valid.all()
    """,
    ("models.md", "from raycam.models import SplineNoncentral"): """
        assert valid.all() and dpx_dX.shape == (1, 2, 3)
        assert np.abs(px - [[100.0, 80.0]]).max() < 1e-6
    """,
    ("pose.md", "from raycam.pose import gp3p,"): """
        best = min(np.abs(p.R - _truth.R).max() + np.abs(p.t - _truth.t).max() for p in poses)
        assert best < 1e-8
        assert R.shape == (1, 8, 3, 3) and t.shape == (1, 8, 3) and n.dtype == np.int64
    """,
    ("pose.md", "from raycam.pose import AbsolutePoseOptions"): """
        assert res.success and not res.inliers[:20].any() and res.inliers[20:].all()
        assert np.abs(cam_from_world.R - _truth.R).max() < 1e-8
    """,
}

def pose_problem(n: int):
    """A non-central camera's n noise-free rays of n world points: (cam_from_world, o, d, X)."""
    from raycam.geometry import Pose

    rng = np.random.default_rng(0)
    truth = Pose.from_rotvec([0.1, -0.2, 0.3], [0.2, 0.1, 4.0])
    points_world = rng.uniform(-1, 1, (n, 3))
    origins = rng.normal(scale=0.1, size=(n, 3))
    return truth, origins, truth.apply(points_world) - origins, points_world


NEEDS_REAL_DATA = {("images_in_camera_out.md", "from raycam.capture.boards import")}


def _entries():
    for spec, given in GIVEN.items():
        if given is not None:
            yield pytest.param(spec, id=f"{spec[0]}:{spec[1]}")


def test_every_python_block_has_its_givens():
    covered = {_key(*spec) for spec, given in GIVEN.items() if given is not None}
    missing = sorted(set(BLOCKS) - covered)
    assert not missing, f"python blocks of docs/ with no entry in GIVEN (they would rot): {missing}"


@pytest.mark.parametrize("spec", list(_entries()))
def test_docs_python_block_runs(spec, tmp_path, monkeypatch, capsys, request):
    scope: dict = {"np": np, "Path": Path, "pytest": pytest, "capsys": capsys, "pose_problem": pose_problem}
    if spec in NEEDS_REAL_DATA:
        scope["REAL"] = request.getfixturevalue("real_data")
    monkeypatch.chdir(tmp_path)
    code = BLOCKS[_key(*spec)]
    if spec[0] == "fleet.md":  # the page's block with this test's options: in this process, quiet
        code = code.replace('out="results")', 'out="results", workers=0, progress=False, figure=False)')
    exec(compile(textwrap.dedent(GIVEN[spec]), "<given>", "exec"), scope)
    exec(compile(code, _key(*spec), "exec"), scope)
    if spec in CHECK:
        exec(compile(textwrap.dedent(CHECK[spec]), "<check>", "exec"), scope)


# ---- the `raycam ...` commands of README.md and docs/*.md -----------------------------------------

def _commands() -> list[tuple[str, bool, str]]:
    """``(page, in_a_block, "calibrate --corners c.json ...")`` for every raycam command quoted
    in README.md and docs/*.md: lines of code blocks, and inline `raycam ...` spans."""
    found = []
    for page in [DOCS.parent / "README.md", *sorted(DOCS.glob("*.md"))]:
        text = page.read_text()
        for m in re.finditer(r"^```\w*\n(.*?)^```", text, re.S | re.M):
            for line in m.group(1).splitlines():
                c = re.search(r"(?:^|\$ |&& |python -m )raycam (.*)", line)
                if c:
                    found.append((page.name, True, c.group(1).split(" #")[0].strip()))
        found += [(page.name, False, c) for c in re.findall(r"`raycam ([^`]*)`", text)]
    return found


def _subparsers():
    from raycam.cli import build_parser

    parser = build_parser()
    return parser, next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices


def test_the_docs_quote_commands():
    blocks = [c for c in _commands() if c[1]]
    assert len(blocks) >= 15 and {c[2].split()[0] for c in blocks} >= {"calibrate", "export", "undistort", "reproduce"}


@pytest.mark.parametrize("page, command", [(p, c) for p, in_block, c in _commands() if in_block])
def test_block_command_parses(page, command, capsys):
    """A command in a code block is complete: it parses with the current options and values."""
    import shlex

    parser, _ = _subparsers()
    try:
        parser.parse_args(shlex.split(command))
    except SystemExit as exc:
        assert exc.code == 0, f"{page}: raycam {command}: {capsys.readouterr().err.strip()}"


@pytest.mark.parametrize("page, command", [(p, c) for p, in_block, c in _commands() if not in_block])
def test_inline_command_names_real_options(page, command):
    """An inline `raycam ...` may be partial (`raycam show WHAT DIR`), but its command and every
    option it names exist."""
    _, commands = _subparsers()
    words = command.replace("[", " ").replace("]", " ").split()
    if not words[0].islower() or words[0].startswith("<"):  # `raycam COMMAND --help`, `raycam <command>: ...`
        return
    assert words[0] in commands, f"{page}: `raycam {command}`: no command {words[0]!r}"
    known = set(commands[words[0]]._option_string_actions)
    for w in words[1:]:
        for option in w.split("/"):
            if option.startswith("--"):
                assert option.split("=")[0] in known, f"{page}: `raycam {command}`: {words[0]} has no option {option}"


# ---- the names and files the pages point to ----------------------------------------------------

def _pages():
    return [DOCS.parent / "README.md", *sorted(DOCS.glob("*.md"))]


def _resolve(dotted: str):
    """``raycam.calib.pipeline.calibrate`` -> the object: the longest importable module, then
    attributes."""
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
            break
        except ImportError:
            continue
    for name in parts[i:]:
        obj = getattr(obj, name)
    return obj


def test_every_raycam_name_the_docs_cite_exists():
    names = {(page.name, n) for page in _pages() for span in re.findall(r"`([^`]*)`", page.read_text())
             for n in re.findall(r"\braycam(?:\.[A-Za-z_]\w*)+", span)}
    assert len(names) > 100
    missing = []
    for page, name in sorted(names):
        try:
            _resolve(name)
        except AttributeError:
            missing.append(f"{page}: {name}")
    assert not missing, missing


def test_every_file_and_test_the_docs_cite_exists():
    root = DOCS.parent
    cited = re.compile(r"(?<![\w/.])((?:src|tests|cpp|benchmarks|examples|tools|docs|raycam)/[\w./*-]*\w(?:::[\w:]+)?)")
    missing, n = [], 0
    for page in _pages():
        for ref in cited.findall(page.read_text()):
            n += 1
            path, _, test = ref.partition("::")
            bases = [root, root / "src", root / "cpp" / "include", page.parent]
            files = [f for b in bases for f in (sorted((b / path).parent.glob((b / path).name)) if "*" in path
                                               else [b / path]) if f.exists()]
            if not files:
                missing.append(f"{page.name}: {ref}")
            for name in filter(None, test.split("::")):
                if not any(re.search(rf"(def|class) {name}\b", f.read_text()) for f in files if f.is_file()):
                    missing.append(f"{page.name}: {ref} ({name})")
    assert n > 100 and not missing, missing


def test_the_index_lists_every_page():
    linked = set(re.findall(r"\]\(([\w-]+\.md)\)", (DOCS / "index.md").read_text()))
    assert linked == {p.name for p in DOCS.glob("*.md")} - {"index.md"}
