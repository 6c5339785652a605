"""calibrate_axial_3d on a two-plane object (issue 12): an OK status must come with right poses.

The existing two-plane test tried only non-central rays; a central camera seen on two planes
also leaves the rotation blocks degenerate, and a wrong rank-1 reading returned status OK with
poses 148-178 degrees off in 6 of 40 runs. Every run must be refused or exact.
"""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import corner_data, pose_errors, single_blas_thread  # noqa: F401 (autouse fixture)

from raycam.calib import calibrate_axial_3d


KNOWN_DEFECT = pytest.mark.xfail(
    strict=True,
    reason="calib/axial.py (calibration-engine area): central rays on a two-plane object pass the rank-1 "
           "check of the rotation blocks with the wrong rotations (5 of 40 runs, 150-178 deg); remove this "
           "mark with the fix")


@pytest.mark.parametrize("kind", [pytest.param("central", marks=KNOWN_DEFECT), "noncentral", "axial"])
def test_two_plane_object_is_refused_or_exact(kind):
    rng = np.random.default_rng(40)
    wrong = []
    for run in range(40):
        data = corner_data(rng, kind, 400, faces=2)
        res = calibrate_axial_3d(list(data.points), data.valid)
        if not res.ok:
            assert res.status in ("RANK_DEFICIENT", "TOO_FEW_POINTS", "OBJECT_PLANAR_IN_IMAGE"), res.diagnosis
            continue
        rot, tr = pose_errors(res, data)
        if not (rot < 1e-6 and tr < 1e-6):
            wrong.append((run, rot))
    assert not wrong, f"status OK with wrong poses in {len(wrong)} of 40 runs: {wrong[:5]}"
