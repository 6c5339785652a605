// SPDX-License-Identifier: BSD-3-Clause
// The Eigen decompositions the solvers share, compiled once for the whole core (issue 14: each
// is seconds of -O3 compile time, and the relative-pose files compiled them again each). This
// header only declares them (`extern template`: a file that includes it calls the one copy
// instead of compiling its own); cpp/src/eigen_instances.cc holds the explicit instantiations
// of the shared ones, eigen_instances_5pt.cc those of the 5-point solver's fixed sizes (out of
// relpose_5pt.cc, the build's longest file, so that the two cores share it).
// Same code either way, so the same results. A new type here needs its line there too (else the
// module fails to load with an undefined symbol).
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>

extern template class Eigen::JacobiSVD<Eigen::Matrix3d>;
extern template class Eigen::JacobiSVD<Eigen::MatrixXd>;
extern template class Eigen::HouseholderQR<Eigen::MatrixXd>;
extern template class Eigen::ColPivHouseholderQR<Eigen::MatrixXd>;

extern template class Eigen::HouseholderQR<Eigen::Matrix<double, 9, 5>>;
extern template class Eigen::HouseholderQR<Eigen::Matrix<double, 6, 5>>;
extern template class Eigen::PartialPivLU<Eigen::Matrix<double, 10, 10>>;
extern template class Eigen::HessenbergDecomposition<Eigen::Matrix<double, 10, 10>>;

namespace raycam {
namespace detail {

// The last k columns of Q in At = Q R (At tall, rows >= columns + k): for k = 1 Householder QR,
// else column-pivoted (it reveals the rank of degenerate samples). Compiled in
// eigen_instances.cc beside the QRs, so that their Householder products compile once too.
Eigen::MatrixXd qr_null_space(const Eigen::MatrixXd& At, int k);

}  // namespace detail
}  // namespace raycam
