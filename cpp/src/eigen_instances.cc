// SPDX-License-Identifier: BSD-3-Clause
// The one compiled copy of the Eigen decompositions declared in raycam/eigen_instances.h, and
// the QR null space that uses them.
#include "raycam/eigen_instances.h"

template class Eigen::JacobiSVD<Eigen::Matrix3d>;
template class Eigen::JacobiSVD<Eigen::MatrixXd>;
template class Eigen::ColPivHouseholderQR<Eigen::MatrixXd>;

namespace raycam {
namespace detail {

Eigen::MatrixXd qr_null_space(const Eigen::MatrixXd& At, int k) {
  const Eigen::Index n = At.rows();
  if (k == 1) {
    Eigen::VectorXd e = Eigen::VectorXd::Unit(n, n - 1);
    SmallQR<Eigen::MatrixXd>(At).apply_q(&e, false);
    return e;
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(At);
  const Eigen::MatrixXd Q = qr.householderQ();
  return Q.rightCols(k);
}

}  // namespace detail
}  // namespace raycam
