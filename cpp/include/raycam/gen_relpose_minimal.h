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
inline double minimal_relpose_cost(const Eigen::Vector3d* d1, const Eigen::Vector3d* m1,
                                   const Eigen::Vector3d* d2, const Eigen::Vector3d* m2, int k,
                                   const Eigen::Matrix3d& R, Eigen::Vector3d* p, Eigen::Vector3d* q,
                                   Eigen::Vector3d* a, double* b, Eigen::Matrix3d* AtA_inv,
                                   Eigen::Vector3d* t) {
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
  for (int i = 0; i < k; ++i) {
    p[i] = R * d1[i];
    q[i] = R * m1[i];
    a[i] = p[i].cross(d2[i]);
    b[i] = d2[i].dot(q[i]) + m2[i].dot(p[i]);
    AtA += a[i] * a[i].transpose();
    Atb += b[i] * a[i];
  }
  bool invertible = false;
  double det = 0.0;
  AtA.computeInverseAndDetWithCheck(*AtA_inv, det, invertible, 1e-14 * std::pow(AtA.trace(), 3) + 1e-300);
  if (!invertible) return std::numeric_limits<double>::infinity();
  *t = -(*AtA_inv) * Atb;
  double f = 0.0;
  for (int i = 0; i < k; ++i) {
    const double e = a[i].dot(*t) + b[i];
    f += e * e;
  }
  return f;
}

}  // namespace detail

// Solves for the pose from k pairs (6 <= k <= 16) starting at the rotation R0.
// d1, m1: Plücker coordinates of the rays of camera 1 (frame 1), d2, m2: of camera 2.
// converged: within max_iterations the rotation step fell below step_tol (radians) or no
// damped step decreased f any more (a stationary point up to rounding); the caller still has
// to check the pose against data (a local minimum also converges).
inline MinimalRelposeResult gen_relpose_minimal(const Eigen::Vector3d* d1, const Eigen::Vector3d* m1,
                                                const Eigen::Vector3d* d2, const Eigen::Vector3d* m2,
                                                int k, const Eigen::Matrix3d& R0,
                                                int max_iterations = 20, double step_tol = 1e-10) {
  MinimalRelposeResult res;
  if (k < 6 || k > detail::kMinimalRelposeMaxPairs) return res;
  Eigen::Vector3d p[detail::kMinimalRelposeMaxPairs], q[detail::kMinimalRelposeMaxPairs];
  Eigen::Vector3d a[detail::kMinimalRelposeMaxPairs];
  double b[detail::kMinimalRelposeMaxPairs];
  Eigen::Matrix3d R = R0, Ainv;
  Eigen::Vector3d t;
  double f = detail::minimal_relpose_cost(d1, m1, d2, m2, k, R, p, q, a, b, &Ainv, &t);
  if (!std::isfinite(f)) return res;
  double lambda = 1e-6;
  for (int it = 0; it < max_iterations; ++it) {
    res.iterations = it + 1;
    // projected normal equations at (R, t(R)); p, q, a hold the values at R
    Eigen::Matrix3d JJ = Eigen::Matrix3d::Zero(), JA = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int i = 0; i < k; ++i) {
      const Eigen::Vector3d j = p[i].cross(d2[i].cross(t)) + q[i].cross(d2[i]) + p[i].cross(m2[i]);
      const double e = a[i].dot(t) + b[i];
      JJ += j * j.transpose();
      JA += j * a[i].transpose();
      g += e * j;
    }
    const Eigen::Matrix3d H = JJ - JA * Ainv * JA.transpose();
    bool accepted = false;
    Eigen::Vector3d w;
    for (int tries = 0; tries < 6 && !accepted; ++tries) {
      Eigen::Matrix3d Hd = H;
      Hd.diagonal() += lambda * (H.diagonal().array().abs() + 1e-12 * H.trace()).matrix();
      w = -Hd.ldlt().solve(g);
      const double wn = w.norm();
      if (!(wn < 1e3)) { lambda *= 10.0; continue; }
      if (wn > 0.5) w *= 0.5 / wn;  // trust region on the rotation step
      const Eigen::Matrix3d Rc = detail::so3_exp(w) * R;
      Eigen::Matrix3d Ainv_c;
      Eigen::Vector3d t_c;
      Eigen::Vector3d pc[detail::kMinimalRelposeMaxPairs], qc[detail::kMinimalRelposeMaxPairs];
      Eigen::Vector3d ac[detail::kMinimalRelposeMaxPairs];
      double bc[detail::kMinimalRelposeMaxPairs];
      const double fc = detail::minimal_relpose_cost(d1, m1, d2, m2, k, Rc, pc, qc, ac, bc, &Ainv_c, &t_c);
      if (fc <= f) {
        accepted = true;
        R = Rc; t = t_c; f = fc; Ainv = Ainv_c;
        for (int i = 0; i < k; ++i) { p[i] = pc[i]; q[i] = qc[i]; a[i] = ac[i]; b[i] = bc[i]; }
        lambda = std::max(lambda * 0.1, 1e-12);
      } else {
        lambda *= 10.0;
      }
    }
    // no descent left (a stationary point within rounding) or a negligible step
    if (!accepted || w.norm() < step_tol || f == 0.0) {
      res.converged = true;
      break;
    }
  }
  // re-orthonormalise (the exponential map keeps R on SO(3) up to rounding)
  const Eigen::Quaterniond qn(R);
  res.pose = Pose{qn.normalized().toRotationMatrix(), t};
  res.cost = f;
  return res;
}

}  // namespace raycam
