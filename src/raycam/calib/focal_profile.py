"""Is the focal length determined? A profile-likelihood test of a parametric corner fit.

Boards shifted between the images but never tilted (one orientation in every view) do not
determine a pinhole's focal length: every view's homography shares ``K r1`` and ``K r2``, so a
family of cameras (f and the board distances together) fits them equally well, and the
adjustment may stop anywhere along it (issue 10 measured f = 5500-49500 px for 500, status OK).
At such a far minimum the noise-fitted board planes look several degrees apart and the local
covariance of f is small, so neither tells; the profile does.

:func:`focal_profile` refits the model with its focal length (the geometric mean
``sqrt(fx fy)``) held at :data:`PROFILE_SCALES` times the fitted one (the aspect ``fx / fy``, the
other intrinsics and every pose free, warm-started from the views re-posed with the scaled
camera) and measures each rise of the sum of squared pixel errors in units of the fit's noise
variance (residual sum of squares over its degrees of freedom, at least :data:`NOISE_FLOOR_PX`
squared). Under the hypothesis "the true focal length is s times the fitted one" the rise is
chi-square with one degree of freedom; when it stays below :data:`PROFILE_QUANTILE`'s quantile
at either scale, the data cannot tell f from s f: :data:`FOCAL_UNDETERMINED`. When both scales
are rejected the profile is probed nearer too, at :data:`NEAR_SCALES`: a fisheye's profile can
be flat from 0.67x to 1.25x and still rise by 8e7 at 0.5x (the held camera no longer reaches the
corners at the field's edge), and the quadratic through the fit and a far probe alone then
claims a determined f (measured: status OK with f 20.8 % off, benchmarks/RESULTS.md "w-flat2").
Each probe gives the standard deviation of log f of the quadratic through the fit and it,
``|ln s| / sqrt(rise)``; the largest of them above :data:`WEAK_RELATIVE_SD` is the warning
:data:`FOCAL_WEAKLY_DETERMINED`.

Which fit: :func:`raycam.calib.corners.calibrate_corners` profiles the parametric candidate
with the fewest parameters whose held-out RMS is within :data:`PROFILE_PARSIMONY` of the best
parametric one (the degeneracy is the data's; a model with nearly redundant terms absorbs part
of a focal change and converges slowly: measured on 20 views x 100 corners, OpenCV's rational
model rose by 423 and 1385 noise variances at 0.5x and 2x in 0.85 s of CPU, the unified model
without distortion by 9.4e5 and 3.2e5 in 0.36 s). With ``model="auto"`` the chosen model (a
spline: the parametric model it starts from) is profiled too where that profile is not steep
(:data:`OTHER_PROFILE_SD`), and the weaker verdict kept (:func:`weaker`).

The unified model's focal length near its axis is ``sqrt(fx fy) / (1 + xi)`` (the parameter
``fx`` alone trades against ``xi``), so that quotient is what is held there; a held fit keeps
``xi`` at its bound 0 where a step would take it below (the adjustment refuses such a step
whole, and a pinhole fitted as the unified model stalled there: every held scale looked
rejected).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .corner_bundle import CornerTable, adjust

__all__ = ["FOCAL_UNDETERMINED", "FOCAL_WEAKLY_DETERMINED", "PROFILE_PARSIMONY", "PROFILE_SCALES", "NEAR_SCALES",
           "PROFILE_QUANTILE", "WEAK_RELATIVE_SD", "PROFILE_ITERATIONS", "OTHER_PROFILE_SD", "FocalProfile",
           "focal_profile", "weaker"]

#: the failed status when the focal length is not determined
FOCAL_UNDETERMINED = "FOCAL_UNDETERMINED"
#: the warning when it is determined only weakly
FOCAL_WEAKLY_DETERMINED = "FOCAL_WEAKLY_DETERMINED"
#: the profiled fit: the fewest parameters among the parametric candidates whose held-out RMS
#: is within this fraction of the best one's (``corners._select``'s parsimony)
PROFILE_PARSIMONY = 0.2
#: the focal lengths held at these multiples of the fitted ones (the test of FOCAL_UNDETERMINED)
PROFILE_SCALES = (0.5, 2.0)
#: and, once both are rejected, at these (the weak test only: the profile between the fit and
#: the far probes, where a fisheye's can be flat up to a cliff; see the module docstring). A
#: quadratic profile with the standard deviation WEAK_RELATIVE_SD rises by (ln 1.25 / 0.1)^2 = 5
#: here, below the test's quantile: a rise this near within it is a warning, never a failure
NEAR_SCALES = (0.8, 1.25)
#: chi-square (1 degree of freedom) quantile a rise must exceed at every scale
PROFILE_QUANTILE = 0.99
#: the profile's standard deviation of ln f above which the focal length is weakly determined
WEAK_RELATIVE_SD = 0.1
#: :func:`~raycam.calib.corners.calibrate_corners` profiles the chosen model too (a spline: the
#: parametric model it starts from) when it is not the profiled one and the profile's standard
#: deviation of ln f is above this: a more flexible model's profile was measured flatter by a
#: factor of 9-30 (unified-nodist 0.0089 / 0.045 against Kannala-Brandt 0.27 / 0.41 on a fisheye's
#: boards with 0.02 rad tilts; 0.0012 against opencv8's 0.027 on 20 views x 100 corners of a
#: pinhole), so below WEAK_RELATIVE_SD / 30 it is taken to stay below WEAK_RELATIVE_SD. Measured:
#: the rational model's profile costs 0.8-2 s of CPU there, above that set's budget (benchmarks/
#: RESULTS.md "w-focal2")
OTHER_PROFILE_SD = WEAK_RELATIVE_SD / 30
#: Levenberg-Marquardt iterations of each held fit at most (along a degenerate valley the fit
#: crawls: measured at 30, rises of 5-8 noise variances that 100 iterations bring to 2-4), run
#: in chunks of PROFILE_CHUNK: a held fit stops early once its rise (an upper bound: each
#: accepted step lowers the cost) is below minus the test's quantile (a clearly better fit, as
#: a central model's of an axial device was, tests/calib/test_corner_auto_candidates.py). Measured (benchmarks/RESULTS.md,
#: "w-flatf"): neither a stop extrapolated from the last chunks' decrease nor holding the
#: distortion too (only cx, cy and the poses free: cheaper, 0.32 against 0.85 s CPU on 20 views x
#: 100 corners, opencv8) is safe: the latter passed a shifted-only set with f = 10607 px for 500
PROFILE_ITERATIONS = 100
PROFILE_CHUNK = 10
#: relative cost decrease that ends a held fit
PROFILE_TOLERANCE = 1e-6
#: the noise standard deviation the rises are measured in is at least this (pixels): corners are
#: never located better, and a noise-free simulation's fit (RSS 1e-25 px^2) would make any crawl
#: of a fit along a flat valley look significant. Measured (benchmarks/RESULTS.md, "w-flat2"): a
#: fisheye's shifted boards, noise-free, fitted to 1.6e-5 px RMS with f 3 % off, rose by 7e5-4e9
#: noise variances (a determined f); at 0.2 px noise the same capture's rises were 0-40
NOISE_FLOOR_PX = 0.01


@dataclass(frozen=True)
class FocalProfile:
    """The outcome of :func:`focal_profile`.

    Attributes:
        scales: the multiples of the fitted focal lengths that were held (of
            :data:`PROFILE_SCALES`: the test of :data:`FOCAL_UNDETERMINED`).
        rises: the rise of the sum of squared pixel errors at each scale, in noise variances
            (negative when the held fit found a lower cost than the fit).
        noise_px: the fit's noise standard deviation (sqrt of the residual sum of squares over
            its degrees of freedom, at least :data:`NOISE_FLOOR_PX`).
        threshold: the chi-square quantile each rise must exceed.
        near_scales: the nearer multiples held once every far scale was rejected (of
            :data:`NEAR_SCALES`; empty when not probed).
        near_rises: their rises.
        model: the profiled candidate's model (set by :func:`~raycam.calib.corners.calibrate_corners`;
            "" when not known).
        others: the other models' profiles whose verdict was not weaker (see :func:`weaker`).
    """

    scales: tuple[float, ...]
    rises: tuple[float, ...]
    noise_px: float
    threshold: float
    near_scales: tuple[float, ...] = ()
    near_rises: tuple[float, ...] = ()
    model: str = ""
    others: tuple[FocalProfile, ...] = ()

    @property
    def determined(self) -> bool:
        """No far scale fits as well as the fit: every rise is above ``threshold`` or below
        ``-threshold`` (a clearly better fit at that scale: the fit is not the minimum along f,
        e.g. a central model of a non-central camera; :attr:`better`). The near scales do not
        count here (a flat near profile is :attr:`weak`)."""
        return all(abs(r) > self.threshold for r in self.rises)

    @property
    def better(self) -> bool:
        """A held scale, far or near, fits clearly better than the fit (a rise below ``-threshold``)."""
        return any(r < -self.threshold for r in self.rises + self.near_rises)

    @property
    def relative_sd(self) -> float:
        """The profile's standard deviation of ln f: the largest ``|ln s| / sqrt(rise)`` over the
        probes, far and near (inf when a rise is not positive)."""
        rises = self.rises + self.near_rises
        if min(rises) <= 0:
            return float("inf")
        return max(abs(math.log(s)) / math.sqrt(r) for s, r in zip(self.scales + self.near_scales, rises))

    @property
    def weak(self) -> bool:
        return self.relative_sd > WEAK_RELATIVE_SD

    def sentence(self) -> str:
        """The profile in words (the diagnosis' and the warning's)."""
        def held(scales, rises):
            return (f"{' and '.join(f'{s:g}x' for s in scales)} the fitted one, the squared pixel error rose by "
                    f"{' and '.join(f'{r:.3g}' for r in rises)} noise variances")

        near = f"; at {held(self.near_scales, self.near_rises)}" if self.near_scales else ""
        return (f"{self.model + ' ' if self.model else ''}refitted with the focal length held at {held(self.scales, self.rises)}{near} (significant above "
                f"{self.threshold:.3g}, chi-square's {PROFILE_QUANTILE:g} quantile; noise {self.noise_px:.3g} px)")


def _verdict(prof: FocalProfile) -> int:
    """0 undetermined, 1 a clearly better held fit, 2 weak, 3 determined (the order of :func:`weaker`)."""
    return 0 if not prof.determined else 1 if prof.better else 2 if prof.weak else 3


def weaker(first: FocalProfile, second: FocalProfile) -> FocalProfile:
    """The profile with the weaker verdict (undetermined, then a clearly better held fit, then
    weak, then determined; ``first`` on a tie), the other kept in its :attr:`~FocalProfile.others`.
    Two models' profiles of one capture can disagree: a rigid model's can pin an f that a more
    flexible model's data leave free (measured: ``auto`` chose Kannala-Brandt with f 16.8 % and
    31.4 % off, status OK, while the profile of ``unified-nodist`` rejected 0.5x and 2x;
    benchmarks/RESULTS.md "w-flat2", "w-focal2")."""
    a, b = (first, second) if _verdict(first) <= _verdict(second) else (second, first)
    return dataclasses.replace(a, others=a.others + (dataclasses.replace(b, others=()),) + b.others)


#: powers of the normalised radius in OpenCV's (Brown-Conrady) distortion terms, the unified
#: model's too: with the focal length times s and the normalised coordinates divided by s, the
#: coefficients times s to these powers map every pixel as before (the held fit's start)
BROWN_POWERS = {"k1": 2, "k2": 4, "k3": 6, "k4": 2, "k5": 4, "k6": 6, "p1": 1, "p2": 1}


class _FocalHeld:
    """A parametric model with its focal length held at ``scale`` times the model's: the
    geometric mean ``sqrt(fx fy)`` (for a model with ``xi``, divided by ``1 + xi``); its
    ``params`` are the others and the aspect ``u = ln(fx / fy) / 2`` (``fx = F e^u``,
    ``fy = F e^-u``), the interface :func:`~raycam.calib.corner_bundle.adjust` fits. The aspect is
    free because parallel boards leave a pinhole's ``fx``, ``fy``, ``cx``, ``cy`` a two-dimensional
    family: with the aspect held too, the profile follows one curve of it that can end near the
    fit (measured: boards rotated 0.4 rad from facing, fitted with fx / fy = 1.06 and f 35 % off,
    rose by 6e5 noise variances at 1.1x, a determined f; benchmarks/RESULTS.md "w-flat2").
    Brown-Conrady coefficients start scaled by :data:`BROWN_POWERS` (the distortion of the same
    pixels)."""

    def __init__(self, model, scale: float):
        names = list(model.param_names)
        self._fx, self._fy = names.index("fx"), names.index("fy")
        self._xi = names.index("xi") if "xi" in names else None
        self._free = [i for i in range(len(names)) if i not in (self._fx, self._fy)]
        p = np.array(model.params, float)
        if "p1" in names:  # Brown-Conrady terms (a Kannala-Brandt k_i is a power of the angle: kept)
            for i, name in enumerate(names):
                p[i] *= scale ** BROWN_POWERS.get(name, 0)
        g = 1.0 + (p[self._xi] if self._xi is not None else 0.0)
        self._held = scale * math.sqrt(p[self._fx] * p[self._fy]) / g
        self._p = p
        self.model = model.with_params(self._full(np.r_[p[self._free], 0.5 * math.log(p[self._fx] / p[self._fy])]))
        self._below = False
        self.width, self.height = model.width, model.height

    def _full(self, free):
        p = self._p.copy()
        p[self._free] = free[:-1]
        if self._xi is not None:  # held at its bound 0 (a step below it is the step along the bound)
            p[self._xi] = max(p[self._xi], 0.0)
        g = 1.0 + (p[self._xi] if self._xi is not None else 0.0)
        p[self._fx], p[self._fy] = self._held * g * math.exp(free[-1]), self._held * g * math.exp(-free[-1])
        return p

    @property
    def params(self):
        p = self.model.params
        return np.r_[p[self._free], 0.5 * math.log(p[self._fx] / p[self._fy])]

    def with_params(self, params):
        out = object.__new__(_FocalHeld)
        out.__dict__.update(self.__dict__)
        params = np.asarray(params, float)
        out.model = self.model.with_params(self._full(params))
        out._below = self._xi is not None and params[self._free.index(self._xi)] < 0  # xi clamped at 0
        return out

    def project(self, points, *, return_jacobian: bool = False):
        out = self.model.project(points, return_jacobian=return_jacobian)
        if not return_jacobian:
            return out
        J, p = out[3], self.model.params
        Jx, Jy = J[:, :, self._fx] * p[self._fx], J[:, :, self._fy] * p[self._fy]  # d/d ln fx, d/d ln fy
        Jf = np.concatenate([J[:, :, self._free], (Jx - Jy)[:, :, None]], axis=2)
        if self._xi is not None:  # fx, fy move with xi; clamped at 0 it does not move
            k = self._free.index(self._xi)
            Jf[:, :, k] = 0.0 if self._below else Jf[:, :, k] + (Jx + Jy) / (1.0 + p[self._xi])
        return (*out[:3], Jf)

    def unproject(self, pixels):
        return self.model.unproject(pixels)


def focal_profile(fit, table: CornerTable, *, scales=PROFILE_SCALES,
                  near_scales=NEAR_SCALES) -> FocalProfile | None:
    """The profile test of the module docstring on a parametric adjustment ``fit`` (``model``
    with ``param_names`` holding ``fx`` and ``fy``, poses ``R``, ``t``, ``errors_px``) of the
    corners ``table``: held at ``scales`` (stopped at the first one not rejected), then, when
    each was rejected and their profile is not weak already, at ``near_scales``. None when it
    does not apply (no focal length among the parameters, unprojectable corners, no degrees of
    freedom left)."""
    from .._stats import chi2_ppf
    from .corners import _pose_views

    model = fit.model
    names = getattr(model, "param_names", ())
    e = fit.errors_px
    dof = 2 * len(e) - len(model.params) - 6 * table.n_views
    if "fx" not in names or "fy" not in names or dof <= 0 or not np.all(np.isfinite(e)):
        return None
    rss = float(np.sum(e * e))
    var = max(rss / dof, NOISE_FLOOR_PX ** 2)
    threshold = chi2_ppf(PROFILE_QUANTILE, 1)

    def rise(s):
        held = _FocalHeld(model, s)
        R, t, _ = _pose_views(held.model, table, fit.R, fit.t, iterations=10)
        if not np.all(np.isfinite(R[:, 0, 0])):  # a view the held camera cannot pose: lost at this scale
            return float("inf")
        return _held_rise(held, table, R, t, rss, var, threshold)

    rises = []
    for s in scales:
        rises.append(rise(s))
        if abs(rises[-1]) <= threshold:  # undetermined already: the other scales cannot change that
            break
    prof = FocalProfile(tuple(float(s) for s in scales[:len(rises)]), tuple(rises), math.sqrt(var), threshold)
    if not prof.determined or prof.better or prof.weak or not near_scales:  # the near probes cannot change it
        return prof
    near = tuple(float(s) for s in near_scales)
    return dataclasses.replace(prof, near_scales=near, near_rises=tuple(rise(s) for s in near))


def _held_rise(held, table: CornerTable, R, t, rss: float, var: float, below: float) -> float:
    """The rise (in noise variances) of the held fit, adjusted in chunks of :data:`PROFILE_CHUNK`
    iterations up to :data:`PROFILE_ITERATIONS`, stopped early once it is below ``-below`` (a
    clearly better fit; a rise within ``below`` of 0 may still fall that far)."""
    rise = float("inf")
    for _ in range(PROFILE_ITERATIONS // PROFILE_CHUNK):
        res = adjust(held, table, R, t, loss="squared", max_iterations=PROFILE_CHUNK, tolerance=PROFILE_TOLERANCE)
        rise = (res.cost - rss) / var  # a lost corner costs a large constant (corner_bundle.UNPROJECTABLE_PX)
        if res.converged or rise < -below:
            break
        held, R, t = res.model, res.R, res.t
    return float(rise)
