// SPDX-License-Identifier: BSD-3-Clause
// Near-minimal generalized relative pose from k >= 6 ray pairs by Gauss-Newton on the
// rotation alone, the translation eliminated in closed form (variable projection). Used as
// the RANSAC sampler of raycam/relative_pose.h for generic (non-degenerate) rays.
//
// Output cam2_from_cam1 = (R, t), x2 = R x1 + t, such that each pair of rays meets:
//     R (o1 + l1 d1) + t = o2 + l2 d2.
// With Plücker [d, m] (m = o x d, unit d) the generalized epipolar constraint (GEC) is, for a
// fixed R, linear in t (the idea of Kneip & Li, CVPR 2014, "Efficient computation of relative
// pose for multi-camera systems", who minimise the smallest eigenvalue of the 4x4 matrix
// sum_i [a_i; b_i][a_i; b_i]^T over R):
//     e_i(R, t) = a_i(R) . t + b_i(R) = 0,   a_i = (R d1_i) x d2_i,
//                                           b_i = d2_i . (R m1_i) + m2_i . (R d1_i).
// Here t is eliminated by least squares instead, t(R) = -(A^T A)^-1 A^T b (A the k x 3 matrix
// of rows a_i), and the remaining cost
//     f(R) = sum_i e_i(R, t(R))^2
// is minimised over R by Levenberg-Marquardt with the projected Jacobian of Kaufman (1975):
// for R <- exp([w]x) R the joint Jacobian row is
//     de_i/dw = (R d1) x (d2 x t) + (R m1) x d2 + (R d1) x m2,   de_i/dt = a_i,
// and eliminating t gives the 3 x 3 normal matrix J_w^T J_w - (J_w^T A)(A^T A)^-1(A^T J_w) and
// the gradient J_w^T e (A^T e = 0 at t(R)). With k = 6 the system is square (the 6-point
// problem of Stewenius et al. 2005 has up to 64 solutions): the iteration converges to one
// solution, the one whose basin holds the start, or stops at a local minimum of f with
// f > 0 (measured: a run from 1 deg off the truth reaches it in 88 % of 6-pair and 100 % of
// 8-pair generic problems). Nothing guarantees it is the true one; in
// RANSAC a wrong solution (or no convergence) only wastes a sample, and the caller supplies
// several starts (docs/relative_pose.md gives the measured convergence rates).
//
// Preconditions: unit directions, origins in a normalised frame (the cost is not invariant to
// the unit of length; raycam/gen_relpose_17pt.h's prepare_relpose_data provides it).
// Degeneracies: A^T A singular (e.g. every sampled d2 parallel to its R d1: points at
// infinity) -> failure; central, axial or locally central samples leave t (or its scale)
// unobservable, so such data must use the reductions of gen_relpose_17pt.h instead.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <limits>

#include "raycam/pose.h"
#include "raycam/so3.h"

namespace raycam {

struct MinimalRelposeResult {
  bool converged = false;
  Pose pose;            // cam2_from_cam1 in the frame of the given rays
  double cost = 0.0;    // f(R) at the result
  int iterations = 0;
};

namespace detail {

constexpr int kMinimalRelposeMaxPairs = 16;

// e = A t(R) + b at the rotation R; returns f(R) (infinity if A^T A is singular).
double minimal_relpose_cost(const Eigen::Vector3d* d1, const Eigen::Vector3d* m1,
                            const Eigen::Vector3d* d2, const Eigen::Vector3d* m2, int k,
                            const Eigen::Matrix3d& R, Eigen::Vector3d* p, Eigen::Vector3d* q,
                            Eigen::Vector3d* a, double* b, Eigen::Matrix3d* AtA_inv,
                            Eigen::Vector3d* t);

}  // namespace detail

// Solves for the pose from k pairs (6 <= k <= 16) starting at the rotation R0.
// d1, m1: Plücker coordinates of the rays of camera 1 (frame 1), d2, m2: of camera 2.
// converged: within max_iterations the rotation step fell below step_tol (radians) or no
// damped step decreased f any more (a stationary point up to rounding); the caller still has
// to check the pose against data (a local minimum also converges).
MinimalRelposeResult gen_relpose_minimal(const Eigen::Vector3d* d1, const Eigen::Vector3d* m1,
                                         const Eigen::Vector3d* d2, const Eigen::Vector3d* m2,
                                         int k, const Eigen::Matrix3d& R0,
                                         int max_iterations = 20, double step_tol = 1e-10);

}  // namespace raycam
