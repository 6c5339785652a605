// SPDX-License-Identifier: BSD-3-Clause
// The minimal 5-point relative pose: see raycam/relpose_5pt.h. Out of line so that its Eigen
// decompositions compile in this file only (issue 14).
#include "raycam/relpose_5pt.h"

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <complex>

namespace raycam {

int relpose_5pt_essentials(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2,
                           std::array<Eigen::Matrix3d, 10>* out) {
  using detail::Poly3;
  // null space of the 5 x 9 system: the last 4 columns of Q in A^T = Q R
  Eigen::MatrixXd At(9, 5);
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) At(3 * j + i, k) = y2[k](j) * y1[k](i);
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(At);
  const Eigen::MatrixXd Q = qr.householderQ();
  // E(x, y, z), row-major entries as linear polynomials
  std::array<Poly3, 9> E;
  for (int e = 0; e < 9; ++e) E[e] = Poly3::linear(Q(e, 5), Q(e, 6), Q(e, 7), Q(e, 8));
  auto at = [&](int r, int c) -> const Poly3& { return E[3 * r + c]; };
  std::array<Poly3, 9> EEt;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EEt[3 * r + c] = at(r, 0) * at(c, 0) + at(r, 1) * at(c, 1) + at(r, 2) * at(c, 2);
  const Poly3 tr = EEt[0] + EEt[4] + EEt[8];
  Eigen::Matrix<double, 10, 20> M;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const Poly3 p = (EEt[3 * r] * at(0, c) + EEt[3 * r + 1] * at(1, c) + EEt[3 * r + 2] * at(2, c)).scaled(2.0) -
                      tr * at(r, c);
      for (int k = 0; k < 20; ++k) M(3 * r + c, k) = p.c[k];
    }
  const Poly3 det = at(0, 0) * (at(1, 1) * at(2, 2) - at(1, 2) * at(2, 1)) -
                    at(0, 1) * (at(1, 0) * at(2, 2) - at(1, 2) * at(2, 0)) +
                    at(0, 2) * (at(1, 0) * at(2, 1) - at(1, 1) * at(2, 0));
  for (int k = 0; k < 20; ++k) M(9, k) = det.c[k];
  // eliminate the cubic monomials (columns 10..19): cubic = G b
  const Eigen::MatrixXd C = M.rightCols<10>(), Bq = M.leftCols<10>();
  const Eigen::PartialPivLU<Eigen::MatrixXd> lu(C);
  if (!(std::abs(lu.determinant()) > 1e-300)) return 0;
  const Eigen::MatrixXd G = -lu.solve(Bq);
  if (!G.allFinite()) return 0;
  // action matrix of x on b = (1, x, y, z, x^2, xy, xz, y^2, yz, z^2):
  // x b = (x, x^2, xy, xz, x^3, x^2y, x^2z, xy^2, xyz, xz^2)
  Eigen::Matrix<double, 10, 10> A = Eigen::Matrix<double, 10, 10>::Zero();
  A(0, 1) = A(1, 4) = A(2, 5) = A(3, 6) = 1.0;
  A.bottomRows<6>() = G.topRows(6);
  // eigenvalues only (the eigenvectors cost as much again): for a real eigenvalue x the
  // eigenvector is b = (1, x, y, z, x^2, xy, xz, y^2, yz, z^2), and rows 4..9 of A b = x b are
  // 6 linear equations in (y, z, y^2, yz, z^2)
  const Eigen::EigenSolver<Eigen::Matrix<double, 10, 10>> es(A, false);
  if (es.info() != Eigen::Success) return 0;
  int count = 0;
  const auto ev = es.eigenvalues();
  Eigen::MatrixXd S(6, 5);
  Eigen::VectorXd rhs(6);
  for (int k = 0; k < 10; ++k) {
    if (std::abs(ev(k).imag()) > 1e-8 * (1.0 + std::abs(ev(k).real()))) continue;
    const double x = ev(k).real();
    for (int r = 0; r < 6; ++r) {
      const auto g = G.row(r);
      S.row(r) << g(2) + g(5) * x, g(3) + g(6) * x, g(7), g(8), g(9);
      rhs(r) = -(g(0) + g(1) * x + g(4) * x * x);
    }
    rhs(0) += x * x * x;
    S(1, 0) -= x * x; S(2, 1) -= x * x; S(3, 2) -= x; S(4, 3) -= x; S(5, 4) -= x;
    const Eigen::VectorXd u = S.householderQr().solve(rhs);
    const double y = u(0), z = u(1);
    Eigen::Matrix3d Ek;
    for (int e = 0; e < 9; ++e) Ek(e / 3, e % 3) = x * Q(e, 5) + y * Q(e, 6) + z * Q(e, 7) + Q(e, 8);
    const double nrm = Ek.norm();
    if (!(nrm > 0) || !Ek.allFinite()) continue;
    (*out)[count++] = Ek / nrm;
  }
  return count;
}

std::array<Pose, 4> decompose_exact_essential(const Eigen::Matrix3d& E0) {
  const Eigen::Matrix3d E = E0 * (std::sqrt(2.0) / E0.norm());
  const Eigen::Vector3d c01 = E.col(0).cross(E.col(1)), c02 = E.col(0).cross(E.col(2)), c12 = E.col(1).cross(E.col(2));
  Eigen::Vector3d t = c01;
  if (c02.squaredNorm() > t.squaredNorm()) t = c02;
  if (c12.squaredNorm() > t.squaredNorm()) t = c12;
  t.normalize();
  Eigen::Matrix3d cof;
  cof.col(0) = E.col(1).cross(E.col(2));
  cof.col(1) = E.col(2).cross(E.col(0));
  cof.col(2) = E.col(0).cross(E.col(1));
  const Eigen::Matrix3d tE = detail::hat(t) * E;
  const Eigen::Matrix3d Ra = cof - tE, Rb = cof + tE;
  return {Pose{Ra, t}, Pose{Ra, -t}, Pose{Rb, t}, Pose{Rb, -t}};
}

int relpose_5pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, std::array<Pose, 10>* out) {
  std::array<Eigen::Matrix3d, 10> Es;
  const int ne = relpose_5pt_essentials(y1, y2, &Es);
  int count = 0;
  auto in_front = [&](const Pose& p, int k) {
    double s, u;
    return detail::closest_depths(p.t, p.R * y1[k], Eigen::Vector3d::Zero(), y2[k], &s, &u) && s > 0 && u > 0;
  };
  for (int e = 0; e < ne; ++e) {
    const std::array<Pose, 4> cand = decompose_exact_essential(Es[e]);
    for (const Pose& p : cand) {
      if (!in_front(p, 0)) continue;
      bool ok = true;
      for (int k = 1; k < 5 && ok; ++k) ok = in_front(p, k);
      if (ok) (*out)[count++] = p;
      break;
    }
  }
  return count;
}

}  // namespace raycam
