// SPDX-License-Identifier: BSD-3-Clause
// Robust generalized absolute pose: LO-RANSAC (ransac.h) over gp3p, angular scoring, and
// nonlinear refinement, for arbitrary rays (one origin per ray).
//
// Model: cam_from_world (R, t) with o_i + lambda_i d_i = R X_i + t, lambda_i > 0.
// Error of correspondence i: the angle theta_i between the ray direction d_i and the
// direction from the ray origin to the transformed point, v_i = R X_i + t - o_i. RANSAC works
// with e_i^2 = sin^2(theta_i) = |d_i x v_i|^2 / |v_i|^2 (|d_i| = 1) when d_i . v_i > 0 and
// e_i^2 = 4 (an outlier for every threshold) for points behind the ray, so the inlier test
// e_i < sin(max_angle) is exactly theta_i < max_angle for max_angle < pi/2.
//
// Refinement: Levenberg-Marquardt on sum_i |r_i|^2 over the inliers, with the tangent-plane
// residual r_i = B_i^T v_i / |v_i| in R^2 (B_i an orthonormal basis of the plane normal to
// d_i), |r_i| = sin(theta_i); rotation updates R <- exp([w]x) R, translation t <- t + dt.
// After RANSAC the final pose is refined on its inliers and the inliers re-collected until
// the set stops changing (at most 4 rounds).
//
// Preconditions: n >= 3, finite inputs, non-zero directions (checked by the Python caller).
// Degeneracy: collinear world points give no gp3p model (success false); fewer than 4
// inliers are reported as a failure since three points leave up to 8 poses.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <cstdint>
#include <vector>

#include "raycam/gp3p.h"
#include "raycam/pose.h"
#include "raycam/ransac.h"

namespace raycam {

class AbsolutePoseEstimator {
 public:
  using Model = Pose;

  // o, d, X: (n, 3) row-major. Directions are normalised here (copied).
  AbsolutePoseEstimator(const double* o, const double* d, const double* X, int64_t n,
                        bool local_optimisation)
      : o_(o), X_(X), n_(n), local_opt_(local_optimisation), d_(static_cast<size_t>(n)),
        b1_(static_cast<size_t>(n)), b2_(static_cast<size_t>(n)) {
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Vector3d di = Eigen::Map<const Eigen::Vector3d>(d + 3 * i).normalized();
      d_[i] = di;
      detail::tangent_basis(di, &b1_[i], &b2_[i]);
    }
  }

  int sample_size() const { return 3; }
  int64_t num_data() const { return n_; }

  void generate_models(const int64_t* sample, std::vector<Pose>* models) const {
    Eigen::Vector3d o[3], d[3], X[3];
    for (int k = 0; k < 3; ++k) {
      o[k] = origin(sample[k]);
      d[k] = d_[sample[k]];
      X[k] = point(sample[k]);
    }
    gp3p(o, d, X, models);
  }

  double squared_error(const Pose& m, int64_t i) const {
    const Eigen::Vector3d v = m.R * point(i) + m.t - origin(i);
    if (!(d_[i].dot(v) > 0.0)) return 4.0;
    return d_[i].cross(v).squaredNorm() / v.squaredNorm();
  }

  // Levenberg-Marquardt on the tangent-plane residuals of the given correspondences.
  void refine(const std::vector<int64_t>& idx, Pose* m) const {
    if (local_opt_) refine_lm(idx, 20, m);
  }

  void refine_lm(const std::vector<int64_t>& idx, int max_iterations, Pose* m) const {
    if (idx.size() < 3) return;
    double lambda = 1e-6;
    Eigen::Matrix<double, 6, 6> H;
    Eigen::Matrix<double, 6, 1> g;
    double cost = normal_equations(*m, idx, &H, &g);
    for (int it = 0; it < max_iterations; ++it) {
      Eigen::Matrix<double, 6, 6> A = H;
      for (int k = 0; k < 6; ++k) A(k, k) += lambda * std::max(H(k, k), 1e-12);
      const Eigen::Matrix<double, 6, 1> step = -A.partialPivLu().solve(g);
      if (!step.allFinite()) return;
      Pose cand;
      cand.R = detail::so3_exp(step.head<3>()) * m->R;
      cand.t = m->t + step.tail<3>();
      Eigen::Matrix<double, 6, 6> Hc;
      Eigen::Matrix<double, 6, 1> gc;
      const double cost_c = normal_equations(cand, idx, &Hc, &gc);
      if (cost_c < cost) {
        const double gain = cost - cost_c;
        *m = cand; H = Hc; g = gc; cost = cost_c;
        lambda = std::max(lambda * 0.1, 1e-12);
        if (gain <= 1e-15 * cost || step.norm() < 1e-14) return;
      } else {
        lambda *= 10.0;
        if (lambda > 1e8) return;
      }
    }
  }

  // Angle (radians) of correspondence i under m, in [0, pi].
  double angle(const Pose& m, int64_t i) const {
    const Eigen::Vector3d v = m.R * point(i) + m.t - origin(i);
    return std::atan2(d_[i].cross(v).norm(), d_[i].dot(v));
  }

 private:
  Eigen::Vector3d origin(int64_t i) const { return Eigen::Map<const Eigen::Vector3d>(o_ + 3 * i); }
  Eigen::Vector3d point(int64_t i) const { return Eigen::Map<const Eigen::Vector3d>(X_ + 3 * i); }

  // Gauss-Newton normal equations H = J^T J, g = J^T r; returns sum |r_i|^2.
  double normal_equations(const Pose& m, const std::vector<int64_t>& idx,
                          Eigen::Matrix<double, 6, 6>* H, Eigen::Matrix<double, 6, 1>* g) const {
    H->setZero();
    g->setZero();
    double cost = 0.0;
    for (const int64_t i : idx) {
      const Eigen::Vector3d y = m.R * point(i);
      const Eigen::Vector3d v = y + m.t - origin(i);
      const double inv = 1.0 / v.norm();
      const Eigen::Vector3d u = v * inv;
      const double r[2] = {b1_[i].dot(u), b2_[i].dot(u)};
      const Eigen::Vector3d* b[2] = {&b1_[i], &b2_[i]};
      for (int k = 0; k < 2; ++k) {
        // dr/dv = (b - r u)^T / |v|;  dv = w x y + dt
        const Eigen::Vector3d a = (*b[k] - r[k] * u) * inv;
        Eigen::Matrix<double, 6, 1> J;
        J.head<3>() = y.cross(a);
        J.tail<3>() = a;
        H->selfadjointView<Eigen::Lower>().rankUpdate(J);
        *g += J * r[k];
        cost += r[k] * r[k];
      }
    }
    *H = H->selfadjointView<Eigen::Lower>();
    return cost;
  }

  const double* o_;
  const double* X_;
  int64_t n_;
  bool local_opt_;
  std::vector<Eigen::Vector3d> d_, b1_, b2_;
};

struct AbsolutePoseSummary {
  RansacStats stats;
  double rms_angle = std::numeric_limits<double>::quiet_NaN();
};

// LO-RANSAC + refinement. Writes the pose and the inlier mask (n); the pose is untouched and
// the mask all false when no model was found.
inline AbsolutePoseSummary estimate_absolute_pose(const double* o, const double* d,
                                                  const double* X, int64_t n,
                                                  double max_angle_rad, RansacOptions opt,
                                                  bool refine, Pose* pose, bool* inlier_mask) {
  AbsolutePoseSummary out;
  const AbsolutePoseEstimator est(o, d, X, n, refine);
  opt.max_error = std::sin(max_angle_rad);
  opt.final_refinement = false;  // done below, iterated to a stable inlier set
  Pose best;
  out.stats = ransac(est, opt, &best);
  for (int64_t i = 0; i < n; ++i) inlier_mask[i] = false;
  if (!out.stats.success) return out;
  const double tau2 = opt.max_error * opt.max_error;
  std::vector<int64_t> inliers, previous;
  detail::collect_inliers(est, best, tau2, &inliers);
  for (int round = 0; refine && round < 4; ++round) {
    Pose refined = best;
    est.refine_lm(inliers, 50, &refined);
    int64_t count = 0;
    const double score = detail::msac_score(est, refined, tau2, &count);
    if (!(score <= out.stats.score)) break;
    best = refined;
    out.stats.score = score;
    previous.swap(inliers);
    detail::collect_inliers(est, best, tau2, &inliers);
    if (inliers == previous) break;
  }
  detail::collect_inliers(est, best, tau2, &inliers);
  out.stats.num_inliers = static_cast<int64_t>(inliers.size());
  out.stats.inlier_ratio = static_cast<double>(inliers.size()) / static_cast<double>(n);
  double s = 0.0;
  for (const int64_t i : inliers) {
    inlier_mask[i] = true;
    const double a = est.angle(best, i);
    s += a * a;
  }
  if (!inliers.empty()) out.rms_angle = std::sqrt(s / static_cast<double>(inliers.size()));
  *pose = best;
  return out;
}

// Refinement alone (e.g. from a known pose, on known inliers): LM on all n correspondences.
inline void refine_absolute_pose(const double* o, const double* d, const double* X, int64_t n,
                                 int max_iterations, Pose* pose) {
  const AbsolutePoseEstimator est(o, d, X, n, true);
  std::vector<int64_t> all(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) all[i] = i;
  est.refine_lm(all, max_iterations, pose);
}

}  // namespace raycam
