"""The bad-input suite: every public entry point, every argument, every way to get it wrong.

Each case asserts a clean ``ValueError`` / ``TypeError`` whose message names the function and
the argument (DESIGN.md, Errors). The cases are generated: for each (entry point, array
argument) every applicable corruption below; then hand-written cases for options, degenerate
geometry and extreme magnitudes that must give a correct or an explicitly flagged result.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import raycam
from raycam.capture import Correspondences, ImageCorrespondences
from raycam.capture.structured_light import ScreenPatterns, decode_screen_patterns
from raycam.geometry import Pose, Rays, absolute_orientation, lines
from raycam.models import GenericCamera, PixelGrid
from raycam.pose import AbsolutePoseOptions, estimate_absolute_pose, gp3p, gp3p_batch, refine_absolute_pose
from raycam.tensors import estimate_generalized_essential
from raycam.triangulate import triangulate_midpoint

RNG = np.random.default_rng(2024)


def _lines(n):
    o, d = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))
    return np.c_[d, np.cross(o, d)]


def _pose_problem(n):
    X = RNG.normal(size=(n, 3)) + [0, 0, 6]
    o = RNG.normal(size=(n, 3)) * 0.1
    return o, X - o, X


O20, D20, X20 = _pose_problem(20)
O3, D3, X3 = _pose_problem(3)
PAT = ScreenPatterns(16, 8, period_px=4)

# (name in messages, callable(**kwargs), valid kwargs, {array argument: its valid shape rank})
ENTRIES = [
    ("gp3p", gp3p, dict(origins=O3, directions=D3, points_world=X3)),
    ("gp3p_batch", gp3p_batch, dict(origins=O3[None], directions=D3[None], points_world=X3[None])),
    ("estimate_absolute_pose", estimate_absolute_pose, dict(origins=O20, directions=D20, points_world=X20)),
    ("refine_absolute_pose", lambda **k: refine_absolute_pose(cam_from_world=Pose(), **k),
     dict(origins=O20, directions=D20, points_world=X20)),
    ("Rays", Rays, dict(origins=O20, directions=D20)),
    ("plucker_from_rays", lines.plucker_from_rays, dict(origins=O20, directions=D20)),
    ("plucker_from_points", lines.plucker_from_points, dict(p=O20, q=X20)),
    ("normalize_lines", lines.normalize_lines, dict(L=_lines(5))),
    ("klein_residual", lines.klein_residual, dict(L=_lines(5))),
    ("reciprocal_product", lines.reciprocal_product, dict(L1=_lines(5), L2=_lines(5))),
    ("line_distance", lines.line_distance, dict(L1=_lines(5), L2=_lines(5))),
    ("point_line_distance", lines.point_line_distance, dict(points=X20[:5], L=_lines(5))),
    ("estimate_generalized_essential", estimate_generalized_essential, dict(L1=_lines(20), L2=_lines(20))),
    ("triangulate_midpoint", triangulate_midpoint, dict(origins=O20[:10].reshape(5, 2, 3),
                                                         directions=D20[:10].reshape(5, 2, 3))),
    ("absolute_orientation", absolute_orientation, dict(points_a=X20, points_b=X20 + 1)),
    ("decode_screen_patterns", lambda **k: decode_screen_patterns(patterns=PAT, **k), dict(captured=PAT.images())),
    ("GenericCamera.central", lambda **k: GenericCamera.central(width=8, height=4, **k),
     dict(center=np.zeros(3), directions=np.tile([0.0, 0, 1], (4, 8, 1)))),
]


def _corrupt(kind, a):
    a = np.asarray(a, dtype=np.float64)
    if kind == "nan":
        b = a.copy()
        b.flat[b.size // 2] = np.nan
        return b
    if kind == "inf":
        b = a.copy()
        b.flat[-1] = -np.inf
        return b
    if kind == "text":
        return "points"
    if kind == "none":
        return None
    if kind == "complex":
        return a.astype(complex)
    if kind == "objects":
        return np.array([object()] * 3, dtype=object)
    if kind == "ragged":
        return [[1.0, 2.0, 3.0], [1.0, 2.0]]
    if kind == "dict":
        return {"x": 1}
    if kind == "last-axis":
        return a[..., :-1]
    if kind == "extra-axis":
        return a[None, None]
    if kind == "scalar":
        return np.float64(1.0)
    raise AssertionError(kind)


KINDS = ["nan", "inf", "text", "none", "complex", "objects", "ragged", "dict", "last-axis", "extra-axis", "scalar"]
# combinations where the entry point legitimately broadcasts or accepts the layout
ACCEPTS = {("klein_residual", "L", "extra-axis"), ("normalize_lines", "L", "extra-axis"),
           ("reciprocal_product", "L1", "extra-axis"), ("reciprocal_product", "L2", "extra-axis"),
           ("line_distance", "L1", "extra-axis"), ("line_distance", "L2", "extra-axis"),
           ("point_line_distance", "points", "extra-axis"), ("point_line_distance", "L", "extra-axis"),
           ("plucker_from_rays", "origins", "extra-axis"), ("plucker_from_rays", "directions", "extra-axis"),
           ("plucker_from_points", "p", "extra-axis"), ("plucker_from_points", "q", "extra-axis"),
           ("decode_screen_patterns", "captured", "last-axis"),  # images of any width
           # non-finite directions are the samples that are not calibrated (the NaN + mask convention)
           ("GenericCamera.central", "directions", "nan"), ("GenericCamera.central", "directions", "inf")}

GENERATED = [(name, fn, kwargs, arg, kind)
             for name, fn, kwargs in ENTRIES for arg in kwargs for kind in KINDS
             if (name, arg, kind) not in ACCEPTS]


@pytest.mark.parametrize("name, fn, kwargs, arg, kind", GENERATED,
                         ids=[f"{c[0]}-{c[3]}-{c[4]}" for c in GENERATED])
def test_generated_bad_argument(name, fn, kwargs, arg, kind):
    bad = dict(kwargs, **{arg: _corrupt(kind, kwargs[arg])})
    with pytest.raises((ValueError, TypeError)) as info:
        fn(**bad)
    msg = str(info.value)
    assert msg.startswith(name.split(".")[0]), msg  # names the function
    assert arg in msg or kind in ("last-axis", "extra-axis", "scalar") and "shape" in msg, msg  # and the argument
    assert "Traceback" not in msg


# --- lengths that disagree ---------------------------------------------------------------------

LENGTHS = [
    ("estimate_absolute_pose", lambda: estimate_absolute_pose(O20, D20[:19], X20), "same length"),
    ("estimate_absolute_pose", lambda: estimate_absolute_pose(O20[:2], D20[:2], X20[:2]), "at least 3"),
    ("estimate_absolute_pose", lambda: estimate_absolute_pose(O20[:0], D20[:0], X20[:0]), "at least 3"),
    ("refine_absolute_pose", lambda: refine_absolute_pose(O20[:2], D20[:2], X20[:2], Pose()), "at least 3"),
    ("gp3p", lambda: gp3p(O20[:4], D20[:4], X20[:4]), r"shape \(3,3\)"),
    ("gp3p_batch", lambda: gp3p_batch(O3[None], D3[None], np.stack([X3, X3])), "same length"),
    ("Rays", lambda: Rays(O20[:3], D20[:4]), "same shape"),
    ("estimate_generalized_essential", lambda: estimate_generalized_essential(_lines(17), _lines(18)), "same length"),
    ("absolute_orientation", lambda: absolute_orientation(X20, X20[:5]), "same length"),
    ("decode_screen_patterns", lambda: decode_screen_patterns(PAT.images()[:-1], PAT), "captured must have shape"),
    ("ImageCorrespondences", lambda: ImageCorrespondences([0, 1], np.zeros((3, 3))), "same length"),
    ("ImageCorrespondences", lambda: ImageCorrespondences([0, 0], np.zeros((2, 3))), "distinct"),
    ("ImageCorrespondences", lambda: ImageCorrespondences([-1, 0], np.zeros((2, 3))), "non-negative"),
    ("ImageCorrespondences", lambda: ImageCorrespondences([0.5, 1], np.zeros((2, 3))), "integers"),
    ("ImageCorrespondences", lambda: ImageCorrespondences([0, 1], np.zeros((2, 3)), valid=[1, 0]), "bool"),
    ("ImageCorrespondences", lambda: ImageCorrespondences([0, 1], np.full((2, 3), np.nan)), "finite where valid"),
    ("Correspondences", lambda: Correspondences((ImageCorrespondences([0, 7], np.zeros((2, 3))),), 5), "< n_pixels"),
    ("Correspondences", lambda: Correspondences(({"ids": 1},), 5), "ImageCorrespondences"),
    ("Correspondences", lambda: Correspondences((), -1), "non-negative integer"),
    ("Correspondences", lambda: Correspondences((), 2.5), "non-negative integer"),
    ("Correspondences", lambda: Correspondences((ImageCorrespondences([0], [[0, 0, 1.0]]),), 3, planar=True), "z = 0"),
    ("Correspondences", lambda: Correspondences((), 3, metadata={"f": object()}), "JSON-serialisable"),
    ("Correspondences", lambda: Correspondences((), 3, pixel_positions=np.zeros((2, 2))), r"shape \(3,2\)"),
    ("GenericCamera", lambda: GenericCamera.central(np.zeros(3), np.zeros((4, 8, 3)), width=8, height=4), "zero|non-zero|calibrated"),
    ("GenericCamera", lambda: GenericCamera.central(np.zeros(3), np.ones((4, 8, 3)), width=0, height=4), "width"),
    ("GenericCamera", lambda: GenericCamera.central(np.zeros(3), np.ones((4, 8, 3)), width=8, height=True), "height"),
    ("PixelGrid", lambda: PixelGrid(0, 0, -1, 3, 3), "step"),
    ("PixelGrid", lambda: PixelGrid(0, np.nan, 1, 3, 3), "v0"),
    ("PixelGrid", lambda: PixelGrid(0, 0, 1, 0, 3), "nu"),
    ("ScreenPatterns", lambda: ScreenPatterns(16, 8, period_px=3), "period_px"),
    ("ScreenPatterns", lambda: ScreenPatterns(16, 8.5), "screen_height_px"),
    ("Pose", lambda: Pose(np.eye(3) * 2, np.zeros(3)), "rotation"),
    ("Pose", lambda: Pose(np.diag([1.0, 1, -1]), np.zeros(3)), "rotation"),
    ("Pose", lambda: Pose(np.eye(3), np.zeros(2)), "t"),
]


@pytest.mark.parametrize("name, call, match", LENGTHS, ids=[f"{c[0]}-{i}" for i, c in enumerate(LENGTHS)])
def test_inconsistent_inputs(name, call, match):
    with pytest.raises((ValueError, TypeError), match=match) as info:
        call()
    assert str(info.value).startswith(name.split(".")[0])


# --- options ---------------------------------------------------------------------------------

OPTIONS = [
    ({"max_angle_rad": -1.0}, ValueError), ({"max_angle_rad": 0.0}, ValueError), ({"max_angle_rad": 1.6}, ValueError),
    ({"max_angle_rad": np.inf}, ValueError), ({"max_angle_rad": "0.1"}, ValueError), ({"max_angle_rad": True}, ValueError),
    ({"max_iterations": 0}, ValueError), ({"max_iterations": -5}, ValueError), ({"max_iterations": 2.5}, ValueError),
    ({"min_iterations": -1}, ValueError), ({"min_iterations": 10, "max_iterations": 5}, ValueError),
    ({"success_prob": 0.0}, ValueError), ({"success_prob": 1.0}, ValueError), ({"success_prob": np.nan}, ValueError),
    ({"seed": -1}, ValueError), ({"seed": 1.5}, ValueError), ({"refine": 1}, ValueError), ({"refine": None}, ValueError),
    ({"max_angel_rad": 0.1}, TypeError),  # a misspelled option is an error, never ignored
]


@pytest.mark.parametrize("kwargs, exc", OPTIONS, ids=[str(k) for k, _ in OPTIONS])
def test_absolute_pose_options(kwargs, exc):
    with pytest.raises(exc, match="AbsolutePoseOptions|unexpected keyword"):
        AbsolutePoseOptions(**kwargs)


@pytest.mark.parametrize("options", [{"max_angle_rad": 0.1}, 0.1, "fast"])
def test_absolute_pose_options_type(options):  # None means the defaults, as for every options argument
    with pytest.raises(TypeError, match="estimate_absolute_pose: options must be an AbsolutePoseOptions"):
        estimate_absolute_pose(O20, D20, X20, options)


DECODE_OPTIONS = [dict(min_contrast=0), dict(min_contrast=-0.1), dict(min_contrast=np.nan),
                  dict(max_code_phase_disagreement_px=0), dict(max_inconsistency=-1), dict(max_inconsistency="a")]


@pytest.mark.parametrize("kwargs", DECODE_OPTIONS, ids=[str(k) for k in DECODE_OPTIONS])
def test_decoder_options(kwargs):
    with pytest.raises((ValueError, TypeError), match="decode_screen_patterns: " + next(iter(kwargs))):
        decode_screen_patterns(PAT.images(), PAT, **kwargs)


# --- degenerate geometry and outliers: a correct or an explicitly flagged result -----------------

def _flagged_absolute(o, d, X, **opt):
    res = estimate_absolute_pose(o, d, X, AbsolutePoseOptions(**opt) if opt else AbsolutePoseOptions())
    return res


DEGENERATE_POSE = {
    "all-outliers": lambda: _pose_problem(200)[:2] + (RNG.normal(size=(200, 3)) * 5,),
    "rays-pointing-away": lambda: (O20, -D20, X20),
    "collinear-points": lambda: (O20, np.outer(np.linspace(1, 2, 20), [0, 0, 1.0]) - O20,
                                 np.outer(np.linspace(1, 2, 20), [0, 0, 1.0])),
    "coincident-points": lambda: (O20, np.tile([0, 0, 1.0], (20, 1)) - O20, np.tile([0, 0, 1.0], (20, 1))),
    "three-points": lambda: (O3, D3, X3),
}


@pytest.mark.parametrize("case", sorted(DEGENERATE_POSE))
def test_degenerate_absolute_pose_is_flagged(case):
    o, d, X = DEGENERATE_POSE[case]()
    res = _flagged_absolute(o, d, X)
    assert not res.success and res.cam_from_world is None and res.reason
    assert not res.inliers.any()


def test_huge_iteration_cap_on_noise_is_not_success():
    o, d, X = DEGENERATE_POSE["all-outliers"]()
    assert not _flagged_absolute(o, d, X, max_iterations=10**9).success


@pytest.mark.parametrize("scale", [1e-300, 1e-100, 1e100, 1e300])
def test_extreme_direction_lengths_are_exact(scale):
    r = Rays(O20, D20 * scale)
    assert np.allclose(np.linalg.norm(r.directions, axis=1), 1.0)
    assert np.allclose(r.directions, D20 / np.linalg.norm(D20, axis=1, keepdims=True))
    L = lines.plucker_from_rays(O20, D20 * scale)
    assert np.allclose(L, lines.plucker_from_rays(O20, D20))
    res = estimate_absolute_pose(O20, D20 * scale, X20)
    assert res.success and res.cam_from_world.distance_to(Pose())[0] < 1e-8


@pytest.mark.parametrize("scale", [1e-150, 1e-6, 1e6, 1e150])
def test_scene_scale_in_gp3p(scale):
    sols = gp3p(O3 * scale, D3, X3 * scale)
    assert min(np.linalg.norm(p.t) / scale + p.distance_to(Pose())[0] for p in sols) < 1e-8


@pytest.mark.parametrize("n", [20, 40])
def test_random_six_vectors_are_not_lines(n):
    with pytest.raises(ValueError, match="estimate_generalized_essential: L1 must be Plücker lines"):
        estimate_generalized_essential(RNG.normal(size=(n, 6)), _lines(n))


@pytest.mark.parametrize("value", [1, 2.0, True, "x", [0], None])
def test_absolute_pose_wrong_pose_type(value):
    with pytest.raises(TypeError, match="refine_absolute_pose: cam_from_world must be a single Pose"):
        refine_absolute_pose(O20, D20, X20, value)
