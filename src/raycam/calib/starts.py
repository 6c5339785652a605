"""The starts of the calibration engine (:func:`raycam.calib.engine.run`): small functions, each
returning a frozen :class:`Start` (the poses, centre and rays the engine begins with, the first
history entries, or the status of why there is none).

- :func:`linear`: the seed's linear methods (:mod:`raycam.calib.linear`, section 3.1) on the
  image set that shares the largest covered region (:func:`choose_initial_images`), and the
  axial linear method (:mod:`raycam.calib.axial`) when most candidates see axial rays;
- :func:`from_central`: a non-central start from a central calibration (the non-central linear
  methods are degenerate for (nearly) central cameras);
- :func:`rig`: a non-central start from the central calibrations of the cameras of a rig;
- :func:`parametric`: a central start from a calibrated parametric camera and its board poses
  (e.g. the corner route's fit), for captures whose images overlap too little for the linear
  methods.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Rays
from ._common import LinearCalibration
from .calibration import Calibration, CalibrationOptions, RigStart, log
from .linear import calibrate_linear_dense

__all__ = ["Start", "choose_initial_images", "from_central", "linear", "parametric", "rig"]

#: linear statuses meaning "the rays are (nearly) central or axial": the non-central linear
#: methods are degenerate, so initialise with the central model and refine non-centrally
USE_CENTRAL_START = ("CAMERA_CENTRAL", "CAMERA_AXIAL", "CAMERA_CENTRAL_OR_AXIAL")


@dataclass(frozen=True, eq=False)
class Start:
    """Where the engine begins a calibration.

    Attributes:
        model: ``"central"`` or ``"noncentral"``: the model the engine fits.
        status: ``"OK"``, or why there is no start (a linear method's failure status; the
            engine turns it into a failed calibration with this ``diagnosis``).
        diagnosis: what the start is (it opens the calibration's diagnosis), or why it failed.
        ref_from_object: (n_images,) poses of the posed images in the reference frame, NaN
            elsewhere.
        posed: (n_images,) bool.
        order: the posed images, the reference (the gauge) first.
        centre: (3,) optical centre of a central start, else None.
        history: the calibration history up to the start.
        linear: the linear calibration the start rests on.
        extend: pose the remaining images incrementally (a linear start); otherwise every image
            the start could pose is posed and the engine only adjusts.
        rejected: images the engine does not try to pose.
        fallback: (origins, directions, valid) (n_pixels,) rays of the start, kept where the
            engine's free line is not determined (one observation, points too close); None:
            every ray is fitted from the poses.
        pixels: (n_pixels,) bool, the pixels the engine uses (None: all).
        central: the central calibration a non-central start was derived from (the engine
            checks the refinement against it).
        rig: the per-camera start of a rig.
        use_central: a failed non-central linear start whose status says the camera is
            (nearly) central or axial: start from the central calibration instead.
    """

    model: str
    status: str
    diagnosis: str
    ref_from_object: Pose | None = None
    posed: NDArray[np.bool_] | None = None
    order: tuple[int, ...] = ()
    centre: NDArray[np.float64] | None = None
    history: tuple[dict, ...] = ()
    linear: LinearCalibration | None = None
    extend: bool = False
    rejected: frozenset[int] = frozenset()
    fallback: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]] | None = None
    pixels: NDArray[np.bool_] | None = None
    central: Calibration | None = None
    rig: RigStart | None = None
    use_central: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "OK"


def choose_initial_images(valid: NDArray[np.bool_], model: str, planar: bool, *, count: int = 5,
                          max_partners: int = 6) -> list[list[int]]:
    """Candidate initial image sets, best first, from the coverage ``valid`` (n_images, n_pixels).

    Non-central: the triples with the most pixels seen in all three. Central, 3D object: the
    pairs with the most common pixels. Central, planar grids: a reference grid and up to
    ``max_partners`` partners ordered by their overlap with it (pixels need only be seen in the
    reference and one partner), references ranked by the smaller of their two best overlaps.
    """
    V = valid.astype(np.float32)
    pair = V @ V.T
    n = len(valid)
    np.fill_diagonal(pair, 0)
    if model == "central" and planar:
        cands = []
        for r in range(n):
            partners = [int(j) for j in np.argsort(-pair[r]) if j != r and pair[r, j] >= 4][:max_partners]
            if len(partners) >= 2:
                cands.append((min(pair[r, partners[0]], pair[r, partners[1]]), [r] + partners))
        cands.sort(key=lambda c: -c[0])
        return [c[1] for c in cands[:count]]
    if model == "central":
        i, j = np.unravel_index(np.argsort(-pair, axis=None), pair.shape)
        out = [[int(a), int(b)] for a, b in zip(i, j) if a < b]
        return out[:count]
    # triples: rank the best pairs, then their best third image
    order = np.argsort(-pair, axis=None)
    scored = {}
    for flat in order[: min(len(order), 4 * n)]:
        a, b = np.unravel_index(flat, pair.shape)
        if a >= b:
            continue
        common = valid[a] & valid[b]
        third = valid[:, common].sum(axis=1)
        third[[a, b]] = -1
        for c in np.argsort(-third)[:3]:
            if third[c] > 0:
                key = tuple(sorted((int(a), int(b), int(c))))
                scored[key] = int(third[c])
    best = sorted(scored.items(), key=lambda kv: -kv[1])
    return [list(k) for k, _ in best[:count]]


def linear(P: NDArray[np.float64], V: NDArray[np.bool_], planar: bool, model: str, opts: CalibrationOptions) -> Start:
    """The linear start of ``model`` on the dense observations ``P``, ``V`` (``corr.dense()``;
    ``planar``: of planar grids): the first
    candidate image set (:func:`choose_initial_images`) the linear method calibrates; for the
    non-central model, the axial linear method when most informative candidates see axial rays.

    A non-central start that fails is marked ``use_central`` when a candidate saw a central or
    axial camera (or every informative candidate was rank deficient, as noisy nearly central
    cameras give); it fails with ``CAMERA_AXIAL`` when the rays are clearly axial and the axial
    method resolved no set (a central start would be off by the non-centrality).
    """
    n_img = V.shape[0]
    lin, initial, tried = None, None, []
    for cand in choose_initial_images(V, model, planar, count=opts.initial_candidates,
                                      max_partners=opts.max_planar_partners):
        res = calibrate_linear_dense(P[cand], V[cand], planar, model, opts.linear)
        tried.append((cand, res.status))
        log(opts, f"linear {res.method} on images {cand}: {res.status}, {int(res.valid.sum())} rays, "
                  f"RMS {res.rms_residual:.3g}")
        if res.ok:
            lin, initial = res, cand
            break
    informative = [st for _, st in tried if st != "TOO_FEW_POINTS"]
    # axial rays (a stereo rig, a spherical mirror) when most informative candidates say so: a
    # single CAMERA_AXIAL among noisy candidates was measured on central fisheyes (0.5-1 px)
    axial_majority = model == "noncentral" and 2 * informative.count("CAMERA_AXIAL") > len(informative)
    if lin is None and axial_majority:
        # the axial linear method (our own derivation, raycam.calib.axial) calibrates them from
        # scratch where it finds a set whose grid poses it can resolve
        for cand, _ in tried:
            res = calibrate_linear_dense(P[cand], V[cand], planar, "axial", opts.linear)
            log(opts, f"linear {res.method} on images {cand}: {res.status}, {int(res.valid.sum())} rays")
            if res.ok:
                lin, initial = res, cand
                break
    if lin is None:
        # one candidate that sees a central or axial camera is enough: with noise the others
        # may come out RANK_DEFICIENT, and sets with too few shared pixels say nothing
        seen = [st for _, st in tried if st in USE_CENTRAL_START]
        if not seen and tried and all(st in ("RANK_DEFICIENT", "TOO_FEW_POINTS") for _, st in tried):
            # every informative candidate rank deficient: measured for noisy nearly central
            # devices (0.2 px, sparse pixel grids), where no candidate shows the clean nullity
            seen = [st for _, st in tried if st == "RANK_DEFICIENT"]
        if axial_majority:
            # the axial nullity rises above the noise only for a camera clearly not central (a
            # nearly central one reports CAMERA_CENTRAL or RANK_DEFICIENT): a central start was
            # measured to end in wrong minima there (stereo rig: 132 deg poses; a 5 cm
            # non-central camera at 0.1 mm noise: 175 deg), reported as success
            diag = "; ".join(f"images {c}: {st}" for c, st in tried)
            return Start(model, "CAMERA_AXIAL", (
                f"the non-central linear method sees the null space of axial rays ({diag}): an axial camera, "
                f"or a non-central one whose non-centrality is near the noise; the axial linear method resolved no "
                f"initial image set (grids parallel to the camera axis are degenerate for it), and a central "
                f"start would be off by the non-centrality. For a rig of central cameras pass rig_cameras; "
                f"otherwise use more varied grid orientations, more overlap, or a 3D object"))
        if model == "noncentral" and seen:
            return Start(model, seen[0], "", use_central=True)
        last = tried[-1][1] if tried else "TOO_FEW_POINTS"
        diag = "; ".join(f"images {c}: {st}" for c, st in tried) or "no image set shares enough pixels"
        return Start(model, last, f"no initial image set calibrated linearly ({diag})")
    R, t = np.full((n_img, 3, 3), np.nan), np.full((n_img, 3), np.nan)
    R[initial], t[initial] = lin.ref_from_object.R, lin.ref_from_object.t
    posed = np.zeros(n_img, bool)
    posed[initial] = True
    return Start(model, "OK", f"initial images {initial} ({lin.method})", Pose(R, t, check=False), posed,
                 tuple(initial), None if lin.center is None else np.asarray(lin.center, dtype=np.float64).copy(),
                 (dict(step="linear", images=list(initial), rays=int(lin.valid.sum()), rms=float(lin.rms_residual)),),
                 lin, extend=True)


def from_central(central: Calibration, status: str) -> Start:
    """The non-central start from the successful central calibration ``central``: its poses,
    and its rays where a free line is not determined; ``status`` is the non-central linear
    method's (why the start is central)."""
    why = ("the nullity of a central or axial camera" if status in USE_CENTRAL_START
           else "every initial set rank deficient, as noisy nearly central cameras give")
    return Start("noncentral", "OK", (f"non-central linear method: {status} ({why}); initialised with the central "
                                      f"model ({central.diagnosis}) and refined non-centrally; pixels whose free "
                                      f"line is not determined keep their central ray"),
                 central.ref_from_object, central.posed, central.order, None,
                 central.history + (dict(step="noncentral refinement from the central model"),), central.linear,
                 rejected=frozenset(np.flatnonzero(~central.posed).tolist()),
                 fallback=(central.rays.origins, central.rays.directions, central.valid), central=central)


def rig(cameras: tuple[Calibration, ...], labels: NDArray[np.int64]) -> Start:
    """The non-central start of a rig from the central calibration of each camera on its own
    pixels (``labels``: the camera of each pixel, -1 for pixels left out): each camera is
    registered to camera 0's reference frame through the images it shares with the cameras
    registered before it; its rays are the start's rays of its pixels."""
    from ..geometry import project_to_so3

    G = len(cameras)
    n_pix = len(labels)
    n_img = len(cameras[0].posed)
    R0, t0 = cameras[0].ref_from_object.R, cameras[0].ref_from_object.t
    R, t, posed = R0.copy(), t0.copy(), cameras[0].posed.copy()
    o, d, ok = np.full((n_pix, 3), np.nan), np.full((n_pix, 3), np.nan), np.zeros(n_pix, bool)
    rig_R, rig_t, centres = np.zeros((G, 3, 3)), np.zeros((G, 3)), np.zeros((G, 3))
    todo = list(range(G))
    while todo:  # register each camera through images posed by cameras registered before it
        k = next((k for k in todo if (posed & cameras[k].posed).any()), None)
        if k is None:
            return Start("noncentral", "TOO_FEW_POINTS",
                         f"rig camera(s) {todo} share no posed image with the others: the rig is not observable")
        todo.remove(k)
        c = cameras[k]
        common = np.flatnonzero(posed & c.posed)
        # ref_from_camk = ref_from_object_j (camk_from_object_j)^-1, averaged over the shared images
        Rk = R[common] @ np.transpose(c.ref_from_object.R[common], (0, 2, 1))
        tk = t[common] - np.einsum("jab,jb->ja", Rk, c.ref_from_object.t[common])
        Rm, tm = project_to_so3(Rk.sum(axis=0)), tk.mean(axis=0)
        rig_R[k], rig_t[k], centres[k] = Rm, tm, Rm @ c.centre + tm
        mine = c.valid & (labels == k)
        o[mine], d[mine], ok[mine] = c.rays.origins[mine] @ Rm.T + tm, c.rays.directions[mine] @ Rm.T, True
        extra = c.posed & ~posed  # images posed by this camera only
        R[extra] = Rm @ c.ref_from_object.R[extra]
        t[extra] = c.ref_from_object.t[extra] @ Rm.T + tm
        posed |= extra
    ref = cameras[0].reference_image
    order = (ref,) + tuple(int(j) for j in np.flatnonzero(posed) if j != ref)
    history = tuple(dict(step="rig camera", camera=k, images_posed=int(c.posed.sum()), rays=int(c.valid.sum()))
                    for k, c in enumerate(cameras)) + (dict(step="noncentral refinement from the rig start"),)
    baseline = ", ".join(f"{np.linalg.norm(c - centres[0]):.4g}" for c in centres[1:])
    return Start("noncentral", "OK", (f"rig of {G} cameras, each calibrated centrally (distance of the centres "
                                      f"from camera 0: {baseline}), then refined as one non-central camera"),
                 Pose(R, t, check=False), posed, order, None, history, cameras[0].linear,
                 rejected=frozenset(j for j in range(n_img) if not posed[j]), fallback=(o, d, ok),
                 pixels=labels >= 0, rig=RigStart(tuple(cameras), Pose(rig_R, rig_t, check=False), centres))


def parametric(rays: Rays, valid: NDArray[np.bool_], cam_from_object: Pose, V: NDArray[np.bool_],
               name: str = "parametric") -> Start:
    """The central start from a calibrated camera (e.g. a parametric fit of the same images):
    ``rays`` (n_pixels,) of the dense table's pixels in the camera's frame (``valid`` where the
    camera has one) and its poses ``cam_from_object`` (n_images,), NaN for images it did not
    pose, in the frames and unit the engine sees; ``V`` the dense coverage (n_images, n_pixels).

    The reference (the gauge) is the posed image that sees the most pixels; the centre is the
    camera's origin. The engine adjusts the posed images, then poses the others incrementally
    (``extend``); the camera's rays are the ``fallback`` of the pixels the posed images observe
    (a ray seen twice whose points turn it more than
    :data:`raycam.calib.engine.MAX_TWO_POINT_DEVIATION_RAD` keeps the camera's). A start with
    fewer than 2 posed images fails with ``TOO_FEW_POINTS``.
    """
    n_img = V.shape[0]
    R, t = np.asarray(cam_from_object.R, dtype=np.float64), np.asarray(cam_from_object.t, dtype=np.float64)
    posed = np.all(np.isfinite(R.reshape(n_img, -1)), axis=1) & np.all(np.isfinite(t), axis=1) & V.any(axis=1)
    if posed.sum() < 2:
        return Start("central", "TOO_FEW_POINTS", f"the {name} start posed {int(posed.sum())} image(s) with "
                                                  f"observations: it needs at least 2")
    ref = int(np.flatnonzero(posed)[np.argmax(V[posed].sum(axis=1))])
    ref_from_cam = Pose(R[ref], t[ref]).inverse()
    Rr, tr = np.full((n_img, 3, 3), np.nan), np.full((n_img, 3), np.nan)
    Rr[posed] = ref_from_cam.R @ R[posed]
    tr[posed] = t[posed] @ ref_from_cam.R.T + ref_from_cam.t
    ok = np.asarray(valid, bool) & V[posed].any(axis=0)
    o = np.where(ok[:, None], rays.origins @ ref_from_cam.R.T + ref_from_cam.t, np.nan)
    d = np.where(ok[:, None], rays.directions @ ref_from_cam.R.T, np.nan)
    order = (ref,) + tuple(int(j) for j in np.flatnonzero(posed) if j != ref)
    return Start("central", "OK", f"{name} start: {int(posed.sum())} of {n_img} images posed by it, reference {ref}",
                 Pose(Rr, tr, check=False), posed, order, ref_from_cam.t.copy(),
                 (dict(step="parametric start", model=name, images=list(order), rays=int(ok.sum())),),
                 None, extend=True, fallback=(o, d, ok))
