// SPDX-License-Identifier: BSD-3-Clause
// Rotation helpers shared by the solvers (the one home of so3_exp, hat, vee, nearest_rotation).
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>   // determinant
#include <Eigen/SVD>
#include <cmath>

#include "raycam/eigen_instances.h"

namespace raycam {
namespace detail {

// [v]x, the cross-product matrix: hat(v) * x = v x x.
inline Eigen::Matrix3d hat(const Eigen::Vector3d& v) {
  Eigen::Matrix3d K;
  K << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return K;
}

// The axial vector of the skew part of M: vee_skew(hat(v)) = v.
inline Eigen::Vector3d vee_skew(const Eigen::Matrix3d& M) {
  return 0.5 * Eigen::Vector3d(M(2, 1) - M(1, 2), M(0, 2) - M(2, 0), M(1, 0) - M(0, 1));
}

// exp([w]x), the rotation by |w| about w (Rodrigues; Taylor series below 1e-4 rad, where the
// closed form loses digits, so it is smooth at w = 0).
inline Eigen::Matrix3d so3_exp(const Eigen::Vector3d& w) {
  const double th2 = w.squaredNorm();
  double a, b;
  if (th2 < 1e-8) {
    a = 1.0 - th2 / 6.0;
    b = 0.5 - th2 / 24.0;
  } else {
    const double th = std::sqrt(th2);
    a = std::sin(th) / th;
    b = (1.0 - std::cos(th)) / th2;
  }
  const Eigen::Matrix3d K = hat(w);
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

// The rotation closest to M in the Frobenius norm (SVD, det +1).
inline Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

}  // namespace detail
}  // namespace raycam
