"""``raycam.calibrate``: the per-pixel generic calibration (seed section 3.2, note section 5),
top to bottom.

1. The input is prepared once (:func:`_prepare`): checked, scaled to a unit-sized scene
   (:func:`unit_scale`), put on the boards' -z side (``CalibrationOptions.board_side``), and
   its dense arrays built.
2. A start (:mod:`raycam.calib.starts`): linear (central, non-central, axial), the central
   calibration for (nearly) central cameras, or the per-camera calibrations of a rig.
3. The engine (:func:`raycam.calib.engine.run`) turns the start into a calibration.
4. The result is checked (:func:`raycam.calib.checks.usable`) and handed back in the caller's
   unit and frames (:func:`_deliver`, the one place).

``model="auto"`` calibrates both models and keeps the one that predicts held-out images
better (:func:`raycam.calib.selection.choose_model`); the central calibration is made once
per input (:meth:`_Input.central`), for the non-central start and the central candidate. Call
graph (no function re-enters itself)::

    calibrate -> _prepare, [_with_parametric_start -> calibrate_corners, starts.parametric],
                 _calibrate_model (x2 for "auto", then choose_model)
    _calibrate_model -> _central | _noncentral, then _deliver
    _central -> starts.linear (or the prepared starts.parametric) -> engine.run
    _noncentral -> starts.linear -> engine.run [axial: also _from_central, the better kept]
                 | _from_central | _rig
    _calibrate_model("central") -> _Input.central -> _central (once per input), then _to_caller
    _from_central -> _Input.central -> starts.from_central -> engine.run
    _rig -> _central_calibration per camera -> starts.rig -> engine.run
    _central_calibration -> _Input.central, _to_caller
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import check_choice, check_options_type
from ..geometry import Pose, Rays
from . import engine, starts
from ._common import LinearCalibration
from .calibration import Calibration, CalibrationOptions, RigStart, failed_calibration, log
from .checks import image_orientations, usable
from .engine import MIN_SEEN3_SHARE, centre_plane_distances  # noqa: F401 (re-exported)
from .selection import ModelChoice, choose_model
from .starts import choose_initial_images  # noqa: F401 (re-exported)

__all__ = ["CalibrationOptions", "Calibration", "RigStart", "calibrate", "calibrate_rig", "centre_plane_distances",
           "choose_initial_images", "unit_scale"]

Model = Literal["auto", "central", "noncentral"]
MODELS = ("central", "noncentral")
#: ``calibrate``'s model choices: either model, or ``"auto"`` (both, the better one by held-out error)
MODEL_CHOICES = ("auto",) + MODELS
#: an axial linear start is replaced by the central start when that fits below this fraction
#: of its RMS, or when it poses fewer than this share of the central start's images (measured:
#: noisy central fisheyes where the axial method "succeeded" with 179 deg poses)
AXIAL_START_RMS_MARGIN = 0.9
AXIAL_START_POSED_SHARE = 0.75
#: the turn of a board by 180 degrees about x, (x, y, z) -> (x, -y, -z): puts a camera on the
#: +z side of a board on its -z side (a rotation: the camera is not mirrored)
BOARD_TURN = np.diag([1.0, -1.0, -1.0])
#: ``calibrate``'s starts: the seed's linear methods, or a parametric camera and its poses
START_CHOICES = ("linear", "parametric")
#: ``start="parametric"``: the corner route's model fitted to the correspondences (the
#: corner route's own start; it covers fields of view past 180 deg)
PARAMETRIC_START_MODEL = "kannala-brandt"
#: ``start="parametric"``: at most this many observations per image enter the parametric fit
#: (evenly spread over the image's list; a dense table of 1 MP needs no more for 8 parameters)
PARAMETRIC_START_MAX_POINTS = 300


def calibrate(corr, *, model: Model = "auto", options: CalibrationOptions | None = None,
              rig_cameras: ArrayLike | None = None, image_size: tuple[int, int] | None = None,
              start="linear") -> Calibration:
    """Calibrate a generic camera from images of a calibration object (seed section 3.2).

    Non-central cameras for which the non-central linear methods are degenerate (note
    section 7) start elsewhere: axial cameras from the axial linear method
    (:mod:`raycam.calib.axial`) where it resolves an image set, nearly central ones from the
    central model; both are then refined non-centrally, and the diagnosis says which. A
    clearly axial camera that the axial method cannot start (e.g. a stereo rig seen by grids
    parallel to its baseline) fails with ``CAMERA_AXIAL`` unless ``rig_cameras`` is given: a
    central start is wrong by the baseline there and leads to a wrong minimum.

    Args:
        corr: a :class:`raycam.capture.Correspondences` (pixel ids -> object points per image).
        model: ``"auto"`` (default): both models, and the one that predicts held-out images
            better under a parsimony rule (central unless non-central is clearly better:
            :func:`raycam.calib.selection.choose_model`; the result's ``model_selection``
            holds both); ``"noncentral"`` (free lines) or ``"central"`` (rays through one
            centre). The non-central model always fits the data better, yet was measured to
            predict worse on every real camera tried (issue 10), hence the rule.
        options: :class:`CalibrationOptions`.
        rig_cameras: (n_pixels,) int, for a rig of central cameras calibrated as ONE
            non-central camera (``model="noncentral"``, or ``"auto"``, whose non-central
            candidate gets it): the camera (0..G-1, G >= 2) of
            each pixel, -1 for pixels to leave out. Each camera is calibrated centrally on its
            own, the rig is read off the poses of the images the cameras share (camera 0's
            reference image is the gauge), and the non-central calibration starts there.
        image_size: (width, height) of the images in pixels, kept in the result so that
            ``cal.camera`` is the calibrated camera with no further argument; default the
            correspondences' ``metadata["image_size"]`` (None if absent).
        start: where the central calibration begins: ``"linear"`` (default: the seed's linear
            methods on the images that share the most pixels), ``"parametric"`` (a
            Kannala-Brandt camera fitted by the corner route,
            :func:`raycam.calib.corners.calibrate_corners`, to the correspondences
            (:data:`PARAMETRIC_START_MAX_POINTS` per image) and its poses: for captures
            whose images overlap too little for the linear methods), or a calibrated camera
            with its poses: any object with ``camera`` (a central camera in its own frame,
            ``rays(pixels)``), ``cam_from_target`` (a batch of ``n_images`` poses in the
            unit and target frame of ``corr``, NaN where not posed) and ``success`` (e.g. a
            :class:`~raycam.calib.corners.CornerCalibration` of the same images). Anything
            but ``"linear"`` needs ``model="central"`` and pixel positions
            (:func:`raycam.calib.starts.parametric`).

    Returns:
        A :class:`Calibration`; when the linear initialisation fails on every candidate set the
        result has ``success`` False and the linear method's status and diagnosis.

    Raises:
        TypeError: corr is not a Correspondences, or ``start`` is neither a name nor a
            calibrated camera. ValueError: unknown model, too few images, a ``start`` other than
            ``"linear"`` with another model, poses of another number of images.
    """
    size = _image_size(corr, image_size)
    check_choice("calibrate", "model", model, MODEL_CHOICES)
    inp = _prepare(corr, options)
    if not (isinstance(start, str) and start == "linear"):
        inp = _with_parametric_start(inp, corr, model, start, size)
    if model != "auto":
        cal = _calibrate_model(inp, model, rig_cameras)
    elif corr.n_images < 3 and rig_cameras is None:
        central = _calibrate_model(inp, "central")
        nan = float("nan")
        why = f"central: a non-central calibration needs at least 3 images, got {corr.n_images}"
        cal = replace(central, diagnosis=f"{central.diagnosis}; model auto: {why}", model_selection=ModelChoice(
            "central", why, {"central": nan, "noncentral": nan}, nan, None, {"central": central}))
    else:
        # the non-central model first: its argument checks (rig_cameras) come before any work
        noncentral = _calibrate_model(inp, "noncentral", rig_cameras)
        central = _calibrate_model(inp, "central")
        choice = choose_model(central, noncentral, corr)
        cal = choice.candidates[choice.chosen]
        log(inp.opts, f"model auto: {choice.reason}")
        cal = replace(cal, diagnosis=f"{cal.diagnosis}; model auto: {choice.reason}", model_selection=choice)
    return replace(cal, pixel_positions=corr.pixel_positions, image_size=size)



def calibrate_rig(datasets, *, step: int = 8, views: Sequence[int] | None = None,
                  method: str = "poly", side: str = "auto", options=None):
    """Calibrate synchronised cameras as ONE non-central camera, initialised per camera.

    The data sets are put side by side (:func:`raycam.capture.real.dataset_correspondences`) and calibrated by
    :func:`calibrate` with ``rig_cameras`` set from their widths: each
    camera is calibrated centrally on its own, the rig is read off the target images the
    cameras share, and one non-central calibration refines every ray and pose jointly. (A
    start from one central model of all the rays is wrong by the baseline and can lead the
    non-central adjustment into a wrong minimum: measured on Bouguet's stereo pair,
    docs/real_data.md.)

    Args:
        datasets: G >= 2 :class:`raycam.capture.datasets.TargetDataset` s with the same views (same instants).
        step, views, method, side: as :func:`raycam.capture.real.dataset_correspondences` (``"auto"`` decides once,
            from the first camera, for all).
        options: :class:`CalibrationOptions`.

    Returns:
        The :class:`Calibration`; its ``rig`` holds the per-camera
        calibrations, the initial rig and centres.

    Raises:
        ValueError: fewer than 2 data sets, or the calibration fails (its diagnosis is the
            message: e.g. a camera whose central calibration fails, or cameras that share no
            posed image).
    """
    from ..capture.real import dataset_correspondences

    dss = list(datasets)
    if len(dss) < 2:
        raise ValueError(f"calibrate_rig: datasets must hold >= 2 cameras, got {len(dss)}")
    joint = dataset_correspondences(dss, step=step, views=views, method=method, side=side)
    edges = np.concatenate([[0.0], np.cumsum(joint.metadata["widths"])])
    cams = np.searchsorted(edges, joint.pixel_positions[:, 0], side="right") - 1
    cal = calibrate(joint, model="noncentral", options=options, rig_cameras=cams)
    if not cal.success:
        raise ValueError(f"calibrate_rig: {cal.status}: {cal.diagnosis}")
    return cal


# 1. the input, prepared once ------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Input:
    """The input of :func:`calibrate` as the starts and the engine see it.

    Attributes:
        corr: the correspondences scaled to a unit-sized scene, on the boards' -z side.
        opts: the options in that unit, ``board_side="-z"``.
        P, V: ``corr.dense()`` (None when the side is ambiguous: nothing is calibrated).
        frame: the calibration frame -> the caller's (unit and board side).
        side, how: the side of the boards the camera is on (``"-z"``, ``"+z"``; ``"3d"`` for a
            3D object) and how it was decided.
        orientations: planar targets: :func:`raycam.calib.checks.image_orientations` of
            ``corr`` before the turn to the -z side.
        ambiguous: the diagnosis of ``BOARD_SIDE_AMBIGUOUS``, else None.
    """

    corr: object
    opts: CalibrationOptions
    P: NDArray[np.float64] | None
    V: NDArray[np.bool_] | None
    frame: _Frame
    side: str
    how: str = ""
    orientations: NDArray[np.int64] | None = None
    ambiguous: str | None = None
    parametric: "starts.Start | None" = None
    #: the central calibration once made (:meth:`central`); shared by the copies ``replace`` makes
    cache: dict = field(default_factory=dict, repr=False)

    def central(self) -> Calibration:
        """The central calibration of this input, checked and with its side stated
        (:func:`_stated`), in the calibration's unit and frame, with the pixel positions and
        image size: made once, both for the start of a non-central calibration
        (:func:`_from_central`) and for the central candidate of ``model="auto"`` (the
        calibration is deterministic, so the second one was the first again)."""
        if "central" not in self.cache:
            cal = _stated(self, _central(self))
            self.cache["central"] = replace(cal, pixel_positions=self.corr.pixel_positions,
                                            image_size=_image_size(self.corr, None))
        return self.cache["central"]


def _prepare(corr, options: CalibrationOptions | None) -> _Input:
    """Checked, unit-free (issue 12: a scene in units of 1e5 dropped 9 of 10 images and reported
    success with a NaN RMS) and on the -z side of planar boards (issue 12: a board seen from +z,
    or with mirrored coordinates, calibrated with status OK to the mirror image of the camera)."""
    from ..capture import Correspondences

    fn = "calibrate"
    if not isinstance(corr, Correspondences):
        raise TypeError(f"{fn}: corr must be a Correspondences, got {type(corr).__name__}")
    opts = check_options_type(fn, options, CalibrationOptions)
    k = unit_scale(corr)
    if k != 1.0:  # the calibration runs on the object scaled to unit size, lengths scaled back
        corr, opts = _scaled_corr(corr, 1.0 / k), _scaled_options(opts, 1.0 / k)
    side_opts = replace(opts, board_side="-z")
    if not corr.planar:
        return _Input(corr, side_opts, *corr.dense(), _Frame(k), "3d")
    orient = image_orientations(corr)
    direct, mirrored = np.flatnonzero(orient > 0).tolist(), np.flatnonzero(orient < 0).tolist()
    side, how = opts.board_side, "as given"
    if side == "auto":
        stated = corr.metadata.get("board_side") if hasattr(corr.metadata, "get") else None
        if stated in ("-z", "+z"):
            side, how = stated, "as the correspondences state"
        elif len(mirrored) > len(direct):
            return _Input(corr, side_opts, None, None, _Frame(k), "", orientations=orient, ambiguous=(
                f"the boards appear mirrored in {len(mirrored)} of {len(orient)} images: a lens camera on the "
                f"boards' +z side (or boards with mirrored coordinates (x, -y)), or a catadioptric camera (one "
                f"mirror) on their -z side; the two calibrate to mirror images of each other with the same "
                f"residual: pass CalibrationOptions(board_side='+z') for the first, '-z' for the second"))
        else:
            side = "-z"
            how = ("read from the image orientation (a direct image)" if direct else
                   "by convention: the image orientation is not readable (no pixel positions)")
    F = None
    if side == "+z":
        F = BOARD_TURN
        corr = replace(corr, images=tuple(replace(im, object_points=im.object_points @ BOARD_TURN)
                                          for im in corr.images))
    return _Input(corr, side_opts, *corr.dense(), _Frame(k, F), side, how, orient)


def _with_parametric_start(inp: _Input, corr, model: str, start, size) -> _Input:
    """``inp`` with the central start from a parametric camera (``calibrate``'s ``start``):
    fitted here for ``"parametric"``, else the given camera and poses; put in the calibration's
    unit and frame (:class:`_Frame`: ``x -> k F x``, so ``cam_from_object`` becomes
    ``(R F, t / k)``)."""
    fn = "calibrate"
    if isinstance(start, str):
        check_choice(fn, "start", start, START_CHOICES)
    elif not all(hasattr(start, a) for a in ("camera", "cam_from_target", "success")):
        raise TypeError(f"{fn}: start must be one of {START_CHOICES} or a calibrated camera with camera, "
                        f"cam_from_target and success (e.g. a CornerCalibration), got {type(start).__name__}")
    if model != "central":
        raise ValueError(f"{fn}: start other than 'linear' needs model='central', got model={model!r}")
    if corr.pixel_positions is None:
        raise ValueError(f"{fn}: start other than 'linear' needs corr.pixel_positions (the pixels' image positions)")
    if inp.P is None:  # the board side is ambiguous: nothing is calibrated
        return inp
    name = "given camera"
    if isinstance(start, str):
        from .corners import calibrate_corners

        views = []
        for im in corr.images:
            ok = np.flatnonzero(im.valid if im.valid is not None else np.ones(len(im.pixel_ids), bool))
            ok = ok[np.unique(np.linspace(0, len(ok) - 1, min(len(ok), PARAMETRIC_START_MAX_POINTS)).astype(int))] \
                if len(ok) else ok
            views.append((corr.pixel_positions[im.pixel_ids[ok]], im.object_points[ok]))
        start, name = calibrate_corners(views, size, model=PARAMETRIC_START_MODEL), PARAMETRIC_START_MODEL
    if not start.success:
        return replace(inp, parametric=starts.Start("central", start.status,
                                                    f"the parametric start failed: {start.diagnosis}"))
    poses = start.cam_from_target
    if len(np.atleast_3d(poses.R)) != corr.n_images or np.asarray(poses.R).shape[1:] != (3, 3):
        raise ValueError(f"{fn}: start.cam_from_target must hold {corr.n_images} poses (one per image), got "
                         f"R of shape {np.asarray(poses.R).shape}")
    k, F = inp.frame.k, inp.frame.F
    rays, ok = start.camera.rays(corr.pixel_positions)
    scaled = Rays.__new__(Rays)
    scaled.origins, scaled.directions = rays.origins / k, rays.directions
    cam_from_object = Pose(np.asarray(poses.R) @ F, np.asarray(poses.t) / k, check=False)
    return replace(inp, parametric=starts.parametric(scaled, ok, cam_from_object, inp.V, name))


def _rig_labels(rig_cameras, model: str, n_pix: int) -> NDArray[np.int64] | None:
    """``rig_cameras`` checked: the camera 0..G-1 (G >= 2) of each pixel, -1 to leave it out."""
    fn = "calibrate"
    if rig_cameras is None:
        return None
    if model != "noncentral":
        raise ValueError(f"{fn}: rig_cameras needs model='noncentral', got {model!r}")
    cams = np.asarray(rig_cameras)
    if cams.shape != (n_pix,):
        raise ValueError(f"{fn}: rig_cameras must have shape ({n_pix},), got {cams.shape}")
    if not np.issubdtype(cams.dtype, np.integer):
        raise TypeError(f"{fn}: rig_cameras must hold integers, got dtype {cams.dtype}")
    cams = cams.astype(np.int64)
    if cams.min() < -1:
        raise ValueError(f"{fn}: rig_cameras must be >= -1, got {int(cams.min())} at pixel {int(np.argmin(cams))}")
    if np.unique(cams[cams >= 0]).size < 2 or cams.max() + 1 != np.unique(cams[cams >= 0]).size:
        raise ValueError(f"{fn}: rig_cameras must label pixels with cameras 0..G-1, G >= 2, got labels "
                         f"{np.unique(cams).tolist()[:10]}")
    return cams


def _image_size(corr, image_size) -> tuple[int, int] | None:
    """``image_size`` checked, else the correspondences' ``metadata["image_size"]`` (None when
    absent or not two positive integers: then ``cal.camera`` says so)."""
    from ..capture import Correspondences

    if image_size is None:
        stated = corr.metadata.get("image_size") if isinstance(corr, Correspondences) else None
        try:
            w, h = (int(v) for v in stated)
        except (TypeError, ValueError):
            return None
        return (w, h) if w > 0 and h > 0 and tuple(stated) == (w, h) else None
    try:
        w, h = image_size
        ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > 0 for v in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"calibrate: image_size must be (width, height), two positive integers, got {image_size!r}")
    px = getattr(corr, "pixel_positions", None)
    if px is not None and len(px):  # a size the pixels do not fit was kept in the camera, silently
        out = np.flatnonzero(~np.all((px >= -0.5) & (px <= [w - 0.5, h - 0.5]), axis=1))
        if out.size:
            u, v = px[out[0]]
            raise ValueError(f"calibrate: image_size {w}x{h} does not hold the correspondences' pixels: pixel "
                             f"{out[0]} is at ({u:g}, {v:g})")
    return int(w), int(h)



# 2-3. a start, and the engine ---------------------------------------------------------------

def _calibrate_model(inp: _Input, model: str, rig_cameras: ArrayLike | None = None) -> Calibration:
    """One model on the prepared input, in the caller's unit and frames."""
    corr = inp.corr
    if inp.ambiguous is not None:
        return failed_calibration(model, corr.n_images, corr.n_pixels, "BOARD_SIDE_AMBIGUOUS", inp.ambiguous)
    need = 3 if model == "noncentral" or corr.planar else 2
    if corr.n_images < need:
        raise ValueError(f"calibrate: corr must hold at least {need} images for a {model} calibration, "
                         f"got {corr.n_images}")
    cams = _rig_labels(rig_cameras, model, corr.n_pixels)
    if model == "central":  # calibrate() sets the pixel positions and image size of the result
        return _to_caller(inp, replace(inp.central(), pixel_positions=None, image_size=None))
    return _deliver(inp, _noncentral(inp, cams))


def _central(inp: _Input) -> Calibration:
    """The central calibration from its linear start, or the parametric one (``calibrate``'s
    ``start``)."""
    start = inp.parametric if inp.parametric is not None else \
        starts.linear(inp.P, inp.V, inp.corr.planar, "central", inp.opts)
    return engine.run(start, inp.P, inp.V, inp.opts)


def _noncentral(inp: _Input, cams: NDArray[np.int64] | None) -> Calibration:
    """The non-central calibration: from the rig's cameras, the linear start (an axial one kept
    only if the central start does not do clearly better), or the central calibration when the
    non-central linear methods see a (nearly) central camera."""
    if cams is not None:
        return _rig(inp, cams)
    opts = inp.opts
    start = starts.linear(inp.P, inp.V, inp.corr.planar, "noncentral", opts)
    if start.use_central:
        return _from_central(inp, start.status)
    result = engine.run(start, inp.P, inp.V, opts)
    if not (start.ok and start.linear.method.startswith("axial")):
        return result
    # the axial linear method is noise-sensitive (docs/calibration_linear.md): keep its start
    # only if the central start does not fit clearly better or pose clearly more images
    if result.statistics.rms_percent < 1e-8:  # noise-free: nothing to compare
        return result
    alt = _from_central(inp, "CAMERA_AXIAL")
    if alt.success and (alt.statistics.rms < AXIAL_START_RMS_MARGIN * result.statistics.rms
                        or result.posed.sum() < AXIAL_START_POSED_SHARE * alt.posed.sum()):
        log(opts, f"the central start fits better (RMS {alt.statistics.rms:.4g} vs {result.statistics.rms:.4g}, "
                  f"{alt.posed.sum()} vs {result.posed.sum()} images posed): keeping it")
        return replace(alt, diagnosis=alt.diagnosis + f"; the axial linear start ({start.linear.method} on images "
                                                      f"{list(start.order)}) fitted worse (RMS "
                                                      f"{result.statistics.rms:.3g}, {result.posed.sum()} images posed)")
    return result


def _central_calibration(inp: _Input) -> Calibration:
    """A central calibration made for a start (of a rig's camera): checked, with the pixel
    positions and image size of its input, in its input's frame."""
    return _to_caller(inp, inp.central())


def _from_central(inp: _Input, status: str) -> Calibration:
    """The non-central calibration started from the central one (the non-central linear
    methods are degenerate for (nearly) central cameras): central rays and poses, then the
    engine; pixels whose free line is not determined keep their central ray."""
    log(inp.opts, f"the non-central linear method reports {status}: starting from the central model")
    # the input's own central calibration (in the calibration's frame), whose diagnosis states
    # the side of the boards as the central candidate's does (a copy delivered to a nested
    # input, as before, said "camera on the -z side of the boards (as given)" even for boards
    # turned from +z or a side read from the image orientation)
    central = inp.central()
    if not central.success:
        return replace(central, model="noncentral", diagnosis=f"the central start failed: {central.diagnosis}")
    return engine.run(starts.from_central(central, status), inp.P, inp.V, inp.opts)


def _rig(inp: _Input, cams: NDArray[np.int64]) -> Calibration:
    """The rig start (``rig_cameras``): each camera calibrated centrally on its own pixels, then
    the engine on all of them as one non-central camera."""
    cameras = []
    for k in range(int(cams.max()) + 1):
        c = _central_calibration(_prepare(inp.corr.restrict_pixels(cams == k), inp.opts))
        if not c.success:
            return replace(c, model="noncentral", diagnosis=f"rig camera {k}: {c.diagnosis}")
        log(inp.opts, f"rig camera {k}: {c.summary()}")
        cameras.append(c)
    return engine.run(starts.rig(tuple(cameras), cams), inp.P, inp.V, inp.opts)


# 4. the result, checked and in the caller's unit and frames -----------------------------------

def _deliver(inp: _Input, cal: Calibration) -> Calibration:
    """``success`` means usable, the side of the boards stated (:func:`_stated`); the result in
    the caller's unit and frames (:func:`_to_caller`)."""
    return _to_caller(inp, _stated(inp, cal))


def _to_caller(inp: _Input, cal: Calibration) -> Calibration:
    """``cal`` in the caller's unit and frames."""
    return cal if inp.frame.identity else inp.frame.calibration(cal)


def _stated(inp: _Input, cal: Calibration) -> Calibration:
    """``success`` means usable (:func:`raycam.calib.checks.usable`); the side of the boards
    stated (and ``BOARD_SIDES_MIXED`` when some images show the board the other way); in the
    calibration's unit and frame."""
    if cal.success:
        cal = usable(cal, inp.P, inp.V, inp.corr.planar)
    if inp.side == "3d":
        cal = replace(cal, board_side="3d")
    else:
        # a camera on one side sees all boards with one orientation; both: some boards are
        # mirrored (coordinates (x, -y)) or seen from behind
        orient = inp.orientations
        direct, mirrored = np.flatnonzero(orient > 0).tolist(), np.flatnonzero(orient < 0).tolist()
        minority = mirrored if len(direct) >= len(mirrored) else direct
        warnings, diag = cal.warnings, cal.diagnosis + f"; camera on the {inp.side} side of the boards ({inp.how})"
        if minority and cal.success:
            warnings += ("BOARD_SIDES_MIXED",)
            diag += (f"; WARNING: image(s) {minority} show the board with the other orientation than the rest (a "
                     f"board with mirrored coordinates, or seen from behind): check them")
        cal = replace(cal, board_side=inp.side, warnings=warnings, diagnosis=diag)
    return cal


#: history entries in object units (scaled back with the result)
_HISTORY_LENGTHS = ("pose_rms", "rms", "translation_sigma")


def unit_scale(corr) -> float:
    """The power of two nearest to the scene size (the diagonal of the bounding box of every
    observed object point); 1 for an empty or degenerate scene. Dividing by a power of two is
    exact, so a scene already near unit size is calibrated bit for bit as it is."""
    pts = [im.object_points[im.valid] for im in corr.images]
    pts = np.concatenate(pts) if pts else np.zeros((0, 3))
    size = float(np.linalg.norm(np.ptp(pts, axis=0))) if len(pts) else 0.0
    return float(2.0 ** np.round(np.log2(size))) if np.isfinite(size) and size > 0 else 1.0


def _scaled_corr(corr, k: float):
    ims = tuple(replace(im, object_points=im.object_points * k) for im in corr.images)
    return replace(corr, images=ims)


def _scaled_options(opts: CalibrationOptions, k: float) -> CalibrationOptions:
    """The options in units scaled by ``k`` (their lengths are object units)."""
    lin = opts.linear
    if lin.max_rms_residual is not None:
        lin = replace(lin, max_rms_residual=lin.max_rms_residual * k)
    return replace(opts, loss_scale=opts.loss_scale * k, linear=lin,
                   max_pose_rms=None if opts.max_pose_rms is None else opts.max_pose_rms * k)


class _Frame:
    """A change of the reference and object frames ``x -> k F x`` (F a rotation, k > 0) applied
    to a calibration: the unit (``k``, F = I) or the board's side (``F`` = a turn about x)."""

    def __init__(self, k: float = 1.0, F: NDArray[np.float64] | None = None):
        self.k, self.F = k, np.eye(3) if F is None else F
        self.identity = k == 1.0 and F is None

    def pose(self, p: Pose | None) -> Pose | None:  # ref_from_object: both frames change
        return None if p is None else Pose(self.F @ p.R @ self.F.T, self.k * p.t @ self.F.T, check=False)

    def cam_pose(self, p: Pose) -> Pose:  # ref_from_camera: the camera frame stays
        return Pose(self.F @ p.R, self.k * p.t @ self.F.T, check=False)

    def point(self, x):
        return None if x is None else self.k * np.asarray(x) @ self.F.T

    def rays(self, r: Rays | None) -> Rays | None:
        if r is None:
            return None
        out = Rays.__new__(Rays)
        out.origins, out.directions = self.point(r.origins), r.directions @ self.F.T
        return out

    def step(self, h: dict) -> dict:
        out = {key: (self.k * np.asarray(v) if key in _HISTORY_LENGTHS and v is not None else v) for key, v in h.items()}
        if h.get("rotation") is not None:
            out["rotation"] = self.F @ h["rotation"] @ self.F.T
        if h.get("translation") is not None:
            out["translation"] = self.point(h["translation"])
        return out

    def linear(self, lin: LinearCalibration | None) -> LinearCalibration | None:
        if lin is None:
            return None
        axis = None if lin.axis is None else np.concatenate([lin.axis[:3] @ self.F.T, self.point(lin.axis[3:])])
        return replace(lin, ref_from_object=self.pose(lin.ref_from_object), rays=self.rays(lin.rays),
                       center=self.point(lin.center), axis=axis,
                       residuals=None if lin.residuals is None else lin.residuals * self.k,
                       rms_residual=lin.rms_residual * self.k, mirror_ref_from_object=self.pose(lin.mirror_ref_from_object))

    def calibration(self, cal: Calibration) -> Calibration:
        """``cal`` in the new frames: rays, centre, poses, residuals, costs, statistics, history
        and the rig start; angles, counts and statuses are unchanged."""
        k, ba, st, rig = self.k, cal.bundle, cal.statistics, cal.rig
        if ba is not None:
            ba = replace(ba, rays=self.rays(ba.rays), poses=self.pose(ba.poses), centre=self.point(ba.centre),
                         initial_cost=ba.initial_cost * k * k, final_cost=ba.final_cost * k * k,
                         distances=ba.distances * k, rms_per_image=ba.rms_per_image * k,
                         rms_per_ray=ba.rms_per_ray * k, depth_spread=ba.depth_spread * k, rms=ba.rms * k)
        if st is not None:
            st = replace(st, rms=st.rms * k, scene_size=st.scene_size * k, rms_per_image=st.rms_per_image * k,
                         rms_per_ray=st.rms_per_ray * k)
        if rig is not None:
            rig = RigStart(tuple(self.calibration(c) for c in rig.cameras), self.cam_pose(rig.ref_from_camera),
                           self.point(rig.centres))
        return replace(cal, rays=self.rays(cal.rays), centre=self.point(cal.centre), ref_from_object=self.pose(cal.ref_from_object),
                       linear=self.linear(cal.linear), bundle=ba, statistics=st,
                       history=tuple(self.step(h) for h in cal.history),
                       translation_sigma=None if cal.translation_sigma is None else cal.translation_sigma * k, rig=rig)


