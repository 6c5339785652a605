// SPDX-License-Identifier: BSD-3-Clause
// The 8-point essential matrix and the shared tall SVD: see raycam/relpose_8pt.h. Out of line
// (not in the header) so that the Eigen decompositions compile once, in this file (issue 14).
#include "raycam/relpose_8pt.h"

#include <Eigen/Dense>
#include <type_traits>
#include <vector>

namespace raycam {

namespace detail {

template <int Cols>
void tall_svd(const Eigen::Matrix<double, Eigen::Dynamic, Cols>& A,
              Eigen::Matrix<double, Cols, 1>* sv, Eigen::Matrix<double, Cols, Cols>* V) {
  Eigen::Matrix<double, Cols, Cols> Rs = Eigen::Matrix<double, Cols, Cols>::Zero();
  if (A.rows() >= Cols) {
    const SmallQR<Eigen::MatrixXd> qr(A);
    Rs = qr.qr.template topLeftCorner<Cols, Cols>().template triangularView<Eigen::Upper>();
  } else {
    Rs.topRows(A.rows()) = A;
  }
  // The dynamic-size SVD, the one copy of raycam/eigen_instances.h, for the small sizes (each
  // fixed-size JacobiSVD cost seconds of compile time, issue 14; Rs is square, so its QR
  // preconditioner does not run: the same arithmetic as the fixed-size one). 18 x 18 keeps
  // its fixed size: the dynamic one made gen_relpose_17pt on 17 pairs 10 % slower.
  using Svd = std::conditional_t<Cols == 18, Eigen::JacobiSVD<Eigen::Matrix<double, Cols, Cols>>,
                                 Eigen::JacobiSVD<Eigen::MatrixXd>>;
  const Svd svd(Rs, Eigen::ComputeFullV);
  *sv = svd.singularValues();
  *V = svd.matrixV();
}

// The sizes the library uses (a new one is added here, else the module fails to load with an
// undefined symbol).
template void tall_svd<3>(const Eigen::Matrix<double, Eigen::Dynamic, 3>&, Eigen::Matrix<double, 3, 1>*,
                          Eigen::Matrix<double, 3, 3>*);
template void tall_svd<4>(const Eigen::Matrix<double, Eigen::Dynamic, 4>&, Eigen::Matrix<double, 4, 1>*,
                          Eigen::Matrix<double, 4, 4>*);
template void tall_svd<6>(const Eigen::Matrix<double, Eigen::Dynamic, 6>&, Eigen::Matrix<double, 6, 1>*,
                          Eigen::Matrix<double, 6, 6>*);
template void tall_svd<9>(const Eigen::Matrix<double, Eigen::Dynamic, 9>&, Eigen::Matrix<double, 9, 1>*,
                          Eigen::Matrix<double, 9, 9>*);
template void tall_svd<18>(const Eigen::Matrix<double, Eigen::Dynamic, 18>&, Eigen::Matrix<double, 18, 1>*,
                           Eigen::Matrix<double, 18, 18>*);

}  // namespace detail

std::array<Pose, 4> decompose_essential(const Eigen::Matrix3d& E) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(E, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU(), V = svd.matrixV();
  if (U.determinant() < 0) U.col(2) = -U.col(2);
  if (V.determinant() < 0) V.col(2) = -V.col(2);
  Eigen::Matrix3d W;
  W << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const Eigen::Matrix3d Ra = U * W * V.transpose(), Rb = U * W.transpose() * V.transpose();
  const Eigen::Vector3d t = U.col(2);
  return {Pose{Ra, t}, Pose{Ra, -t}, Pose{Rb, t}, Pose{Rb, -t}};
}

Pose relpose_8pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, int64_t n,
                        const Eigen::Vector3d& c1, const Eigen::Vector3d& c2, int64_t* in_front) {
  Eigen::Matrix<double, Eigen::Dynamic, 9> A(n, 9);
  for (int64_t i = 0; i < n; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) A(i, 3 * j + k) = y2[i](j) * y1[i](k);
  Eigen::Matrix<double, 9, 1> sv;
  Eigen::Matrix<double, 9, 9> V;
  detail::tall_svd<9>(A, &sv, &V);
  const Eigen::Matrix3d E = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(V.col(8).data());
  const std::array<Pose, 4> cand = decompose_essential(E);
  // Cheirality in the centred frames: rays from the centres.
  std::vector<Eigen::Vector3d> zero(static_cast<size_t>(n), Eigen::Vector3d::Zero());
  int best = 0;
  int64_t best_count = -1;
  for (int c = 0; c < 4; ++c) {
    const int64_t cnt = count_in_front(cand[c], zero.data(), y1, zero.data(), y2, n);
    if (cnt > best_count) { best_count = cnt; best = c; }
  }
  *in_front = best_count;
  Pose out = cand[best];
  out.t = c2 - out.R * c1 + out.t;
  return out;
}

}  // namespace raycam
