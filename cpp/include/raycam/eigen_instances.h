// SPDX-License-Identifier: BSD-3-Clause
// The Eigen decompositions the solvers share, compiled once for the whole core (issue 14: each
// is seconds of -O3 compile time, and the relative-pose files compiled them again each). This
// header only declares them (`extern template`: a file that includes it calls the one copy
// instead of compiling its own); cpp/src/eigen_instances.cc holds their explicit instantiations.
// Householder QRs of at most 48 columns use SmallQR below instead of the class (no instance
// needed); the 5-point solver writes its fixed-size 10 x 10 kernels itself (relpose_5pt.cc).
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
extern template class Eigen::ColPivHouseholderQR<Eigen::MatrixXd>;

namespace raycam {
namespace detail {

// Eigen's HouseholderQR of a tall matrix with at most 48 columns (fixed or dynamic size), step by
// step, without the class. Up to 48 columns the class's blocked loop is one call of its
// unblocked kernel, and its Q and solve apply the reflectors one by one (Eigen 3.4); these are
// the same calls on the same types, so the same results. The class also compiles its blocked
// branches, dead at these sizes: ~6 s of -O3 compile time for the dynamic size and ~8 s for each
// fixed one (issue 14).
template <typename Mat>
struct SmallQR {
  static constexpr int Rows = Mat::RowsAtCompileTime, Cols = Mat::ColsAtCompileTime;
  using Vec = Eigen::Matrix<double, Rows, 1>;
  Mat qr;                                // R on and above the diagonal, the reflectors below
  Eigen::Matrix<double, Cols, 1> coeffs;  // the reflectors' coefficients

  template <typename In>
  explicit SmallQR(const Eigen::MatrixBase<In>& A) : qr(A), coeffs(A.cols()) {
    eigen_assert(qr.rows() >= qr.cols() && qr.cols() <= 48);
    Eigen::Matrix<double, 1, Cols> temp(qr.cols());
    Eigen::Block<Mat, Eigen::Dynamic, Eigen::Dynamic> all(qr, 0, 0, qr.rows(), qr.cols());
    Eigen::Block<Eigen::Matrix<double, Cols, 1>, Eigen::Dynamic, 1> hs(coeffs, 0, 0, coeffs.size(), 1);
    Eigen::internal::householder_qr_inplace_unblocked(all, hs, temp.data());
  }
  Eigen::Block<const Mat, Eigen::Dynamic, 1> essential(Eigen::Index k) const {
    return {qr, k + 1, k, qr.rows() - k - 1, 1};
  }
  // Q (square), as householderQ() evaluates into a matrix
  Eigen::Matrix<double, Rows, Rows> q() const {
    const Eigen::Index n = qr.rows();
    Eigen::Matrix<double, Rows, Rows> Q(n, n);
    Vec workspace(n);
    Q.setIdentity(n, n);
    for (Eigen::Index k = qr.cols() - 1; k >= 0; --k)
      Q.bottomRightCorner(n - k, n - k).applyHouseholderOnTheLeft(essential(k), coeffs.coeff(k), workspace.data());
    return Q;
  }
  // Q v (transposed: Q^T v) in place, as householderQ() (.adjoint()) applies to a vector
  void apply_q(Vec* v, bool transposed) const {
    const Eigen::Index n = qr.rows(), m = qr.cols();
    double workspace[1];
    for (Eigen::Index i = 0; i < m; ++i) {
      const Eigen::Index k = transposed ? i : m - i - 1;
      v->bottomRightCorner(n - k, 1).applyHouseholderOnTheLeft(essential(k), coeffs.coeff(k), workspace);
    }
  }
  // the least-squares solution of qr x = rhs (full rank), as solve() computes it
  Eigen::Matrix<double, Cols, 1> solve(const Vec& rhs) const {
    const Eigen::Index m = qr.cols();
    Vec c(rhs);
    apply_q(&c, true);
    qr.topLeftCorner(m, m).template triangularView<Eigen::Upper>().solveInPlace(c.topRows(m));
    Eigen::Matrix<double, Cols, 1> x(m);
    x.topRows(m) = c.topRows(m);
    return x;
  }
};

// The last k columns of Q in At = Q R (At tall, rows >= columns + k): for k = 1 Householder QR
// (SmallQR),
// else column-pivoted (it reveals the rank of degenerate samples). Compiled in
// eigen_instances.cc beside the QRs, so that their Householder products compile once too.
Eigen::MatrixXd qr_null_space(const Eigen::MatrixXd& At, int k);

}  // namespace detail
}  // namespace raycam
