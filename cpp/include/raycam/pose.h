// SPDX-License-Identifier: BSD-3-Clause
// The rigid pose used by the native solvers: x_b = R x_a + t (b_from_a), as in Python.
#pragma once

#include <Eigen/Core>

namespace raycam {

struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Eigen::Vector3d apply(const Eigen::Vector3d& x) const { return R * x + t; }
};

}  // namespace raycam
