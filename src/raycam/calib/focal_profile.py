"""Is the focal length determined? A profile-likelihood test of a parametric corner fit.

Boards shifted between the images but never tilted (one orientation in every view) do not
determine a pinhole's focal length: every view's homography shares ``K r1`` and ``K r2``, so a
family of cameras (f and the board distances together) fits them equally well, and the
adjustment may stop anywhere along it (issue 10 measured f = 5500-49500 px for 500, status OK).
At such a far minimum the noise-fitted board planes look several degrees apart and the local
covariance of f is small, so neither tells; the profile does.

:func:`focal_profile` refits the model with its focal lengths held at :data:`PROFILE_SCALES`
times the fitted ones (the other intrinsics and every pose free, warm-started from the views
re-posed with the scaled camera) and measures each rise of the sum of squared pixel errors in
units of the fit's noise variance (residual sum of squares over its degrees of freedom). Under
the hypothesis "the true focal length is s times the fitted one" the rise is chi-square with
one degree of freedom; when it stays below :data:`PROFILE_QUANTILE`'s quantile at either scale,
the data cannot tell f from s f: :data:`FOCAL_UNDETERMINED`. A rise that rejects both scales
but only mildly gives the profile's standard deviation of log f (its quadratic through the
fit and the lower rise, ``ln s / sqrt(rise)``); above :data:`WEAK_RELATIVE_SD` that is the
warning :data:`FOCAL_WEAKLY_DETERMINED`.

Which fit: :func:`raycam.calib.corners.calibrate_corners` profiles the parametric candidate
with the fewest parameters whose held-out RMS is within :data:`PROFILE_PARSIMONY` of the best
parametric one (the degeneracy is the data's; a model with nearly redundant terms absorbs part
of a focal change and converges slowly: measured on 20 views x 100 corners, OpenCV's rational
model rose by 423 and 1385 noise variances at 0.5x and 2x in 0.85 s of CPU, the unified model
without distortion by 9.4e5 and 3.2e5 in 0.36 s).

The unified model's focal length near its axis is ``fx / (1 + xi)`` (the parameter ``fx``
alone trades against ``xi``), so that quotient is what is held there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .corner_bundle import CornerTable, adjust

__all__ = ["FOCAL_UNDETERMINED", "FOCAL_WEAKLY_DETERMINED", "PROFILE_PARSIMONY", "PROFILE_SCALES", "PROFILE_QUANTILE",
           "WEAK_RELATIVE_SD", "PROFILE_ITERATIONS", "FocalProfile", "focal_profile"]

#: the failed status when the focal length is not determined
FOCAL_UNDETERMINED = "FOCAL_UNDETERMINED"
#: the warning when it is determined only weakly
FOCAL_WEAKLY_DETERMINED = "FOCAL_WEAKLY_DETERMINED"
#: the profiled fit: the fewest parameters among the parametric candidates whose held-out RMS
#: is within this fraction of the best one's (``corners._select``'s parsimony)
PROFILE_PARSIMONY = 0.2
#: the focal lengths held at these multiples of the fitted ones
PROFILE_SCALES = (0.5, 2.0)
#: chi-square (1 degree of freedom) quantile a rise must exceed at every scale
PROFILE_QUANTILE = 0.99
#: the profile's standard deviation of ln f above which the focal length is weakly determined
WEAK_RELATIVE_SD = 0.1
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


@dataclass(frozen=True)
class FocalProfile:
    """The outcome of :func:`focal_profile`.

    Attributes:
        scales: the multiples of the fitted focal lengths that were held.
        rises: the rise of the sum of squared pixel errors at each scale, in noise variances
            (negative when the held fit found a lower cost than the fit).
        noise_px: the fit's noise standard deviation (sqrt of the residual sum of squares over
            its degrees of freedom).
        threshold: the chi-square quantile each rise must exceed.
    """

    scales: tuple[float, ...]
    rises: tuple[float, ...]
    noise_px: float
    threshold: float

    @property
    def determined(self) -> bool:
        """No held scale fits as well as the fit: every rise is above ``threshold`` or below
        ``-threshold`` (a clearly better fit at that scale: the fit is not the minimum along f,
        e.g. a central model of a non-central camera; :attr:`better`)."""
        return all(abs(r) > self.threshold for r in self.rises)

    @property
    def better(self) -> bool:
        """A held scale fits clearly better than the fit (a rise below ``-threshold``)."""
        return any(r < -self.threshold for r in self.rises)

    @property
    def relative_sd(self) -> float:
        """The profile's standard deviation of ln f, ``ln s / sqrt(rise)`` at the scale of the
        lowest rise (inf when that rise is not positive)."""
        k = int(np.argmin(self.rises))
        r = self.rises[k]
        return abs(math.log(self.scales[k])) / math.sqrt(r) if r > 0 else float("inf")

    @property
    def weak(self) -> bool:
        return self.relative_sd > WEAK_RELATIVE_SD

    def sentence(self) -> str:
        """The profile in words (the diagnosis' and the warning's)."""
        return (f"refitted with the focal length held at {' and '.join(f'{s:g}x' for s in self.scales)} the fitted "
                f"one, the squared pixel error rose by {' and '.join(f'{r:.3g}' for r in self.rises)} noise variances "
                f"(significant above {self.threshold:.3g}, chi-square's {PROFILE_QUANTILE:g} quantile; noise "
                f"{self.noise_px:.3g} px)")


#: powers of the normalised radius in OpenCV's (Brown-Conrady) distortion terms, the unified
#: model's too: with the focal length times s and the normalised coordinates divided by s, the
#: coefficients times s to these powers map every pixel as before (the held fit's start)
BROWN_POWERS = {"k1": 2, "k2": 4, "k3": 6, "k4": 2, "k5": 4, "k6": 6, "p1": 1, "p2": 1}


class _FocalHeld:
    """A parametric model with its focal lengths held at ``scale`` times the model's (``fx``,
    ``fy``; for a model with ``xi``, ``fx / (1 + xi)`` and ``fy / (1 + xi)``): its ``params``
    are the others, the interface :func:`~raycam.calib.corner_bundle.adjust` fits. Brown-Conrady
    coefficients start scaled by :data:`BROWN_POWERS` (the distortion of the same pixels)."""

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
        self._held = (scale * p[self._fx] / g, scale * p[self._fy] / g)
        self._p = p
        self.model = model.with_params(self._full(p[self._free]))
        self.width, self.height = model.width, model.height

    def _full(self, free):
        p = self._p.copy()
        p[self._free] = free
        g = 1.0 + (p[self._xi] if self._xi is not None else 0.0)
        p[self._fx], p[self._fy] = self._held[0] * g, self._held[1] * g
        return p

    @property
    def params(self):
        return self.model.params[self._free]

    def with_params(self, params):
        out = object.__new__(_FocalHeld)
        out.__dict__.update(self.__dict__)
        out.model = self.model.with_params(self._full(np.asarray(params, float)))
        return out

    def project(self, points, *, return_jacobian: bool = False):
        out = self.model.project(points, return_jacobian=return_jacobian)
        if not return_jacobian:
            return out
        J = out[3]
        Jf = J[:, :, self._free]
        if self._xi is not None:  # fx, fy move with xi
            k = self._free.index(self._xi)
            Jf[:, :, k] += J[:, :, self._fx] * self._held[0] + J[:, :, self._fy] * self._held[1]
        return (*out[:3], Jf)

    def unproject(self, pixels):
        return self.model.unproject(pixels)


def focal_profile(fit, table: CornerTable, *, scales=PROFILE_SCALES) -> FocalProfile | None:
    """The profile test of the module docstring on a parametric adjustment ``fit`` (``model``
    with ``param_names`` holding ``fx`` and ``fy``, poses ``R``, ``t``, ``errors_px``) of the
    corners ``table``. None when it does not apply (no focal length among the parameters,
    unprojectable corners, no degrees of freedom left)."""
    from .._stats import chi2_ppf
    from .corners import _pose_views

    model = fit.model
    names = getattr(model, "param_names", ())
    e = fit.errors_px
    dof = 2 * len(e) - len(model.params) - 6 * table.n_views
    if "fx" not in names or "fy" not in names or dof <= 0 or not np.all(np.isfinite(e)):
        return None
    rss = float(np.sum(e * e))
    var = max(rss / dof, 1e-300)
    threshold = chi2_ppf(PROFILE_QUANTILE, 1)
    rises = []
    for s in scales:
        held = _FocalHeld(model, s)
        R, t, _ = _pose_views(held.model, table, fit.R, fit.t, iterations=10)
        if not np.all(np.isfinite(R[:, 0, 0])):  # a view the held camera cannot pose: lost at this scale
            rises.append(float("inf"))
            continue
        rises.append(_held_rise(held, table, R, t, rss, var, threshold))
        if abs(rises[-1]) <= threshold:  # undetermined already: the other scales cannot change that
            break
    return FocalProfile(tuple(float(s) for s in scales[:len(rises)]), tuple(rises), math.sqrt(var), threshold)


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
