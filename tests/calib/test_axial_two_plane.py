"""calibrate_axial_3d on a two-plane object (issue 12): an OK status must come with right poses.

The existing two-plane test tried only non-central rays; a central camera seen on two planes
also leaves the rotation blocks degenerate, and a wrong rank-1 reading returned status OK with
poses 148-178 degrees off in 6 of 40 runs. Cause: its null space is 14-D (11 central + 3 from
the object) but only the structural 1-11 smallest vectors were read, and those can have
vanishing rotation blocks (a trivially rank-1 matrix of rounding errors). Every run must be
refused or exact.
"""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import corner_data, pose_errors, single_blas_thread  # noqa: F401 (autouse fixture)

from raycam.calib import calibrate_axial_3d


@pytest.mark.parametrize("kind", ["central", "noncentral", "axial"])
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


def _runs(kind, n=40):
    rng = np.random.default_rng(40)
    for run in range(n):
        data = corner_data(rng, kind, 400, faces=2)
        yield run, data, calibrate_axial_3d(list(data.points), data.valid)


def test_central_rays_on_two_planes_are_calibrated_exactly():
    """The 69-unknown null space is 14-D there (11 central + 3 from the object); the rotation
    blocks are read from all of it, so the rotations are found, not just refused."""
    ok = [pose_errors(res, data)[0] for _, data, res in _runs("central") if res.ok]
    assert len(ok) >= 35, f"only {len(ok)} of 40 central two-plane runs calibrated"
    assert max(ok) < 1e-9


@pytest.mark.parametrize("kind, runs", [("noncentral", (13, 29)), ("axial", (0, 3, 4))])
def test_rotation_blocks_not_of_rank_1_are_refused(kind, runs):
    """Runs (seeded) whose null space mixes rotations: the rank-1 check of the blocks must
    refuse them (without it, noncentral run 13 came out OK and 179 deg wrong)."""
    for run, data, res in _runs(kind, max(runs) + 1):
        if run in runs:
            assert res.status == "RANK_DEFICIENT", (run, res.status)
            assert "not of rank 1" in res.diagnosis, (run, res.diagnosis)
            # the failed result reports the 69-unknown system it refused
            assert res.gap_ratio == res.singular_values[-1] / res.singular_values[-2]


def test_vanishing_rotation_blocks_are_not_read_as_a_rotation():
    """A null vector whose rotation blocks are zero (it lives in the object's extra null
    directions) determines no rotation: the ratio says 'not rank 1'."""
    from raycam.calib.linear import R1_BLOCKS, rotation_from_blocks

    rng = np.random.default_rng(3)
    v = rng.normal(size=(1, 69))
    for b in R1_BLOCKS:
        v[0, b] = 1e-14 * rng.normal(size=v[0, b].shape)
    v /= np.linalg.norm(v)
    assert rotation_from_blocks(v, R1_BLOCKS)[1] == 1.0
    # the same vector with blocks 0.2 R: R is read back (rank 1, ratio 0 for one vector)
    from raycam.geometry import so3_exp

    R = so3_exp([0.3, -0.2, 0.5])
    for i, b in enumerate(R1_BLOCKS):
        v[0, b] = 0.2 * R[i]
    R_read, ratio = rotation_from_blocks(v, R1_BLOCKS)
    assert ratio == 0.0 and np.allclose(R_read, R, atol=1e-12)
