import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raycam.geometry import (
    Pose,
    absolute_orientation,
    hat,
    matrix_to_quat_wxyz,
    project_to_so3,
    quat_wxyz_to_matrix,
    rotation_angle,
    so3_exp,
    so3_log,
)

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


def rotvec_strategy(max_angle=np.pi):
    axis = st.tuples(finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 1e-3).map(lambda v: np.array(v) / np.linalg.norm(v))
    return st.tuples(axis, st.floats(0, max_angle)).map(lambda a: a[0] * a[1])


class TestSO3:
    def test_exp_is_rotation(self, rng):
        w = rng.normal(size=(100, 3)) * 2
        R = so3_exp(w)
        assert R.shape == (100, 3, 3)
        assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-14)
        assert np.allclose(np.linalg.det(R), 1.0)

    def test_exp_matches_series_definition(self, rng):
        w = rng.normal(size=3)
        K = hat(w)
        series = np.eye(3)
        term = np.eye(3)
        for k in range(1, 40):
            term = term @ K / k
            series = series + term
        assert np.allclose(so3_exp(w), series, atol=1e-13)

    @pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-3, 1.0, 3.0, np.pi - 1e-7, np.pi - 1e-12, np.pi])
    def test_log_exp_round_trip_at_hard_angles(self, rng, angle):
        axis = rng.normal(size=(50, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        w = axis * angle
        R = so3_exp(w)
        w2 = so3_log(R)
        # near pi the axis sign is ambiguous: compare rotations, and angles
        assert np.allclose(so3_exp(w2), R, atol=1e-12)
        assert np.allclose(np.linalg.norm(w2, axis=1), angle, atol=1e-9 if angle > 3 else 1e-15 + 1e-12 * angle)
        if angle < 3:
            assert np.allclose(w2, w, atol=1e-12)

    def test_small_angle_precision(self):
        w = np.array([1e-9, -2e-9, 3e-10])
        assert np.allclose(so3_log(so3_exp(w)), w, rtol=1e-9, atol=0)

    @given(rotvec_strategy())
    @settings(max_examples=200, deadline=None)
    def test_property_round_trip(self, w):
        R = so3_exp(w)
        assert np.allclose(so3_exp(so3_log(R)), R, atol=1e-11)

    def test_exp_rejects_bad_shape(self):
        with pytest.raises(ValueError, match="so3_exp: rotvec"):
            so3_exp(np.zeros((4, 2)))
        with pytest.raises(ValueError, match="so3_log: R"):
            so3_log(np.zeros((3, 2)))
        with pytest.raises(ValueError, match="finite"):
            so3_exp([np.nan, 0, 0])

    def test_project_to_so3(self, rng):
        R = so3_exp(rng.normal(size=(10, 3)))
        noisy = R + 1e-3 * rng.normal(size=R.shape)
        P = project_to_so3(noisy)
        assert np.allclose(np.swapaxes(P, 1, 2) @ P, np.eye(3), atol=1e-13)
        assert np.allclose(np.linalg.det(P), 1)
        assert np.all(rotation_angle(np.swapaxes(P, 1, 2) @ R) < 3e-3)
        # a reflection is mapped to the nearest proper rotation
        assert np.linalg.det(project_to_so3(-np.eye(3))) > 0


class TestQuaternions:
    def test_round_trip_and_order(self, rng):
        R = so3_exp(rng.normal(size=(20, 3)))
        q = matrix_to_quat_wxyz(R)
        assert np.allclose(np.linalg.norm(q, axis=1), 1)
        assert np.all(q[:, 0] >= 0)
        assert np.allclose(quat_wxyz_to_matrix(q), R, atol=1e-12)

    def test_known_quaternion(self):
        # 90 degrees about z: w = cos 45, z = sin 45
        q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
        R = quat_wxyz_to_matrix(q)
        assert np.allclose(R @ [1, 0, 0], [0, 1, 0])
        p = Pose.from_quat(wxyz=q)
        assert np.allclose(p.R, R)
        assert np.allclose(Pose.from_quat(xyzw=np.r_[q[1:], q[0]]).R, R)
        assert np.allclose(p.to_quat_xyzw(), np.r_[q[1:], q[0]])

    def test_scipy_agrees(self, rng):
        Rotation = pytest.importorskip("scipy.spatial.transform").Rotation
        w = rng.normal(size=(10, 3))
        assert np.allclose(Rotation.from_rotvec(w).as_matrix(), so3_exp(w), atol=1e-14)
        xyzw = Rotation.from_rotvec(w).as_quat()
        assert np.allclose(Pose.from_quat(xyzw=xyzw[0]).R, so3_exp(w[0]))

    def test_needs_exactly_one_order(self):
        with pytest.raises(ValueError, match="exactly one"):
            Pose.from_quat()
        with pytest.raises(ValueError, match="exactly one"):
            Pose.from_quat(wxyz=[1, 0, 0, 0], xyzw=[0, 0, 0, 1])


class TestPose:
    def test_convention_b_from_a(self):
        b_from_a = Pose.from_rotvec([0, 0, np.pi / 2], [1, 0, 0])
        # x_b = R x_a + t
        assert np.allclose(b_from_a.apply([[1.0, 0, 0]]), [[1, 1, 0]])
        assert np.allclose(b_from_a.apply([1.0, 0, 0]), [1, 1, 0])

    def test_compose_and_inverse(self, rng):
        c_from_b = Pose.random(rng)
        b_from_a = Pose.random(rng)
        X = rng.normal(size=(7, 3))
        c_from_a = c_from_b @ b_from_a
        assert np.allclose(c_from_a.apply(X), c_from_b.apply(b_from_a.apply(X)))
        ident = b_from_a.inverse() @ b_from_a
        assert np.allclose(ident.R, np.eye(3)) and np.allclose(ident.t, 0)
        assert np.allclose(b_from_a.inverse().apply(b_from_a.apply(X)), X)

    def test_matrices(self, rng):
        p = Pose.random(rng)
        M = p.matrix()
        assert M.shape == (3, 4)
        X = rng.normal(size=(5, 3))
        assert np.allclose((M @ np.c_[X, np.ones(5)].T).T, p.apply(X))
        q = Pose.from_matrix(p.matrix4())
        assert np.allclose(q.R, p.R) and np.allclose(q.t, p.t)
        assert np.allclose(Pose.from_matrix(M).t, p.t)

    def test_center(self, rng):
        cam_from_world = Pose.random(rng)
        assert np.allclose(cam_from_world.apply(cam_from_world.center), 0, atol=1e-14)

    def test_batched(self, rng):
        P = Pose.random(rng, 6)
        Q = Pose.random(rng, 6)
        X = rng.normal(size=(6, 3))
        PQ = P @ Q
        assert len(PQ) == 6
        for i in range(6):
            assert np.allclose(PQ[i].apply(X[i]), P[i].apply(Q[i].apply(X[i])))
        assert np.allclose(P.apply(X)[2], P[2].apply(X[2]))
        Y = rng.normal(size=(6, 4, 3))
        assert np.allclose(P.apply(Y)[3], P[3].apply(Y[3]))
        assert P.matrix().shape == (6, 3, 4) and P.matrix4().shape == (6, 4, 4)
        assert np.allclose(P.inverse()[1].R, P[1].R.T)
        assert np.allclose(Pose.from_rotvec(P.rotvec(), P.t).R, P.R, atol=1e-12)

    def test_distance_to(self, rng):
        p = Pose.random(rng)
        q = Pose.from_rotvec([0, 0.1, 0]) @ p
        ang, _ = p.distance_to(q)
        assert np.isclose(ang, 0.1)

    def test_errors(self):
        with pytest.raises(ValueError, match="Pose: R must have shape"):
            Pose(np.eye(2))
        with pytest.raises(ValueError, match="rotation matrix"):
            Pose(np.diag([1.0, 1.0, -1.0]))
        with pytest.raises(ValueError, match="rotation matrix"):
            Pose(2 * np.eye(3))
        with pytest.raises(ValueError, match="Pose: t must have shape"):
            Pose(np.eye(3), [1, 2])
        with pytest.raises(ValueError, match="last row"):
            M = np.eye(4)
            M[3, 0] = 1
            Pose.from_matrix(M)
        with pytest.raises(ValueError, match="Pose.apply: points"):
            Pose().apply(np.zeros((4, 2)))
        with pytest.raises(ValueError, match="finite"):
            Pose(t=[np.inf, 0, 0])

    @given(rotvec_strategy(), vec3, rotvec_strategy(), vec3)
    @settings(max_examples=100, deadline=None)
    def test_property_group_laws(self, w1, t1, w2, t2):
        a = Pose.from_rotvec(w1, t1)
        b = Pose.from_rotvec(w2, t2)
        ab_inv = (a @ b).inverse()
        expected = b.inverse() @ a.inverse()
        assert np.allclose(ab_inv.R, expected.R, atol=1e-10)
        assert np.allclose(ab_inv.t, expected.t, atol=1e-9)


class TestAbsoluteOrientation:
    def test_noise_free_rigid(self, rng):
        b_from_a = Pose.random(rng)
        A = rng.normal(size=(10, 3))
        est, s = absolute_orientation(A, b_from_a.apply(A))
        assert s == 1.0
        assert np.allclose(est.R, b_from_a.R, atol=1e-12) and np.allclose(est.t, b_from_a.t, atol=1e-12)

    def test_noise_free_similarity(self, rng):
        b_from_a = Pose.random(rng)
        A = rng.normal(size=(10, 3))
        B = 2.5 * A @ b_from_a.R.T + b_from_a.t
        est, s = absolute_orientation(A, B, with_scale=True)
        assert np.isclose(s, 2.5)
        assert np.allclose(s * A @ est.R.T + est.t, B, atol=1e-12)

    def test_weights(self, rng):
        b_from_a = Pose.random(rng)
        A = rng.normal(size=(10, 3))
        B = b_from_a.apply(A)
        B[0] += 100.0  # an outlier with zero weight must not matter
        w = np.ones(10)
        w[0] = 0
        est, _ = absolute_orientation(A, B, weights=w)
        assert np.allclose(est.R, b_from_a.R, atol=1e-12)

    def test_noisy_statistics(self, rng):
        errs = []
        for _ in range(50):
            b_from_a = Pose.random(rng)
            A = rng.normal(size=(50, 3))
            B = b_from_a.apply(A) + 1e-3 * rng.normal(size=(50, 3))
            est, _ = absolute_orientation(A, B)
            errs.append(rotation_angle(est.R.T @ b_from_a.R))
        # rotation error ~ sigma / (spread * sqrt(N)) ~ 1e-3 / 7: check the order of magnitude
        assert 1e-5 < np.median(errs) < 5e-4

    def test_degenerate(self, rng):
        with pytest.raises(ValueError, match="at least 3"):
            absolute_orientation(rng.normal(size=(2, 3)), rng.normal(size=(2, 3)))
        line = np.outer(np.arange(5.0), [1, 2, 3])
        with pytest.raises(ValueError, match="collinear"):
            absolute_orientation(line, line)
        with pytest.raises(ValueError, match="same length"):
            absolute_orientation(rng.normal(size=(4, 3)), rng.normal(size=(5, 3)))
        with pytest.raises(ValueError, match="points_b must be finite.*row 1"):
            B = rng.normal(size=(4, 3))
            B[1, 2] = np.nan
            absolute_orientation(rng.normal(size=(4, 3)), B)


class TestAbsoluteOrientationReflection:
    """Umeyama's sign fix: the SVD's nearest orthogonal matrix can be a reflection."""

    @pytest.mark.parametrize("seed", range(5))
    def test_coplanar_points_recover_the_rotation(self, seed):
        # coplanar points: the third singular value is 0 and its sign arbitrary, so without the
        # fix about half of these come back as reflections
        from raycam.geometry import absolute_orientation

        rng = np.random.default_rng(seed)
        a = np.c_[rng.normal(size=(12, 2)), np.zeros(12)]
        gt = Pose.from_rotvec(rng.normal(size=3), rng.normal(size=3))
        est, s = absolute_orientation(a, gt.apply(a))
        assert np.linalg.det(est.R) > 0
        assert est.distance_to(gt)[0] < 1e-10 and est.distance_to(gt)[1] < 1e-10

    def test_mirrored_points_give_a_rotation_not_a_reflection(self):
        from raycam.geometry import absolute_orientation

        rng = np.random.default_rng(7)
        a = rng.normal(size=(20, 3))
        b = a * [1.0, 1.0, -1.0]  # a mirror image: no rotation maps a onto b
        est, s = absolute_orientation(a, b, with_scale=True)
        assert np.isclose(np.linalg.det(est.R), 1.0)
        # it is the best rotation: no random rotation does better
        cost = np.sum((b - (s * a @ est.R.T + est.t)) ** 2)
        for _ in range(200):
            R = Pose.from_rotvec(rng.normal(size=3)).R
            t = b.mean(0) - s * R @ a.mean(0)
            assert cost <= np.sum((b - (s * a @ R.T + t)) ** 2) + 1e-9


def test_absolute_orientation_with_exactly_three_points(rng):
    from raycam.geometry import absolute_orientation

    a = rng.normal(size=(3, 3))
    gt = Pose.from_rotvec(rng.normal(size=3), rng.normal(size=3))
    est, _ = absolute_orientation(a, gt.apply(a))
    assert est.distance_to(gt)[0] < 1e-10
    w = np.array([1.0, 1.0, 1.0, 0.0])
    est, _ = absolute_orientation(np.r_[a, [[9.0, 9, 9]]], np.r_[gt.apply(a), [[0.0, 0, 0]]], weights=w)
    assert est.distance_to(gt)[0] < 1e-10  # the zero-weight outlier is ignored
    with pytest.raises(ValueError, match="needs at least 3 points with non-zero weight, got 2"):
        absolute_orientation(a, gt.apply(a), weights=[1.0, 1.0, 0.0])


def test_rotation_defect_is_the_one_check_of_pose_and_pose_matrices(rng):
    """Pose and the tensors' 4x4 pose matrices refuse the same matrices (one home for the check)."""
    from raycam.geometry import rotation_defect
    from raycam.tensors.construction import _check_rigid

    R = so3_exp(rng.normal(size=(4, 3)))
    R[1] *= 1.0 + 1e-5                       # not orthonormal
    R[2] = R[2] @ np.diag([1.0, 1.0, -1.0])  # a reflection: orthonormal, det -1
    R[3] *= 1.0 + 1e-7                       # within the tolerance
    bad, err = rotation_defect(R)
    assert bad.tolist() == [False, True, True, False]
    assert err[0] < 1e-14 and err[2] < 1e-14 and 1.9e-5 < err[1] < 2.1e-5
    for k in range(4):
        M = np.tile(np.eye(4), (2, 1, 1))
        M[1, :3, :3] = R[k]
        if bad[k]:
            with pytest.raises(ValueError, match=r"Pose: R must be a rotation"):
                Pose(R[k])
            with pytest.raises(ValueError, match=r"f: cams_from_world\[1\] must be a rigid motion"):
                _check_rigid("f", M)
        else:
            Pose(R[k])
            _check_rigid("f", M)
