// SPDX-License-Identifier: BSD-3-Clause
// The linear 17-point generalized relative pose and its reductions: see
// raycam/gen_relpose_17pt.h. Out of line so that its Eigen decompositions compile in this file
// only (issue 14).
#include "raycam/gen_relpose_17pt.h"

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace raycam {

namespace detail {

SideGeometry side_geometry(const std::vector<Eigen::Vector3d>& o,
                           const std::vector<Eigen::Vector3d>& d,
                           const std::vector<Eigen::Vector3d>& m, double tol) {
  SideGeometry g;
  const int64_t n = static_cast<int64_t>(o.size());
  Eigen::Matrix<double, Eigen::Dynamic, 6> W(n, 6);
  for (int64_t i = 0; i < n; ++i) W.row(i) << m[i].transpose(), d[i].transpose();
  Eigen::Matrix<double, 6, 6> V;
  tall_svd<6>(W, &g.sv, &V);
  for (int j = 0; j < 6; ++j)
    if (g.sv(j) <= tol * g.sv(0)) ++g.nullity;
  if (g.nullity >= 3) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d[i] * d[i].transpose();
      A += P;
      b += P * o[i];
    }
    g.center = A.ldlt().solve(b);
  } else if (g.nullity == 1) {
    const Eigen::Vector3d da = V.col(5).head<3>();
    if (da.norm() < 1e-6) g.nullity = 2;  // all rays meet a line at infinity: not handled
    else g.axis = da.normalized();
  }
  return g;
}

double solve_translation(const RelposeData& D, const int64_t* idx, int64_t n,
                         const Eigen::Matrix3d& R, Eigen::Vector3d* t, bool* observable) {
  Eigen::Matrix<double, Eigen::Dynamic, 4> M(n, 4);
  for (int64_t k = 0; k < n; ++k) {
    const int64_t i = idx[k];
    const Eigen::Vector3d Rd1 = R * D.d1[i];
    M.row(k) << Rd1.cross(D.d2[i]).transpose(), D.d2[i].dot(R * D.m1[i]) + D.m2[i].dot(Rd1);
  }
  Eigen::Matrix<double, 4, 1> sv;
  Eigen::Matrix<double, 4, 4> V;
  tall_svd<4>(M, &sv, &V);
  const Eigen::Matrix<double, 4, 1> v = V.col(3);
  *observable = sv(2) > D.tol.scale * sv(0) && std::abs(v(3)) > D.tol.scale * v.head<3>().norm();
  if (*observable) {
    *t = v.head<3>() / v(3);
  } else {
    // scale unobservable: the direction of t is the null vector of the first three columns
    Eigen::Matrix<double, 3, 1> s3;
    Eigen::Matrix<double, 3, 3> V3;
    tall_svd<3>(M.leftCols<3>(), &s3, &V3);
    *t = V3.col(2);
  }
  return sv(3) / std::sqrt(static_cast<double>(std::max<int64_t>(n, 1)));
}

void rotations_from_axial_block(const Eigen::Matrix3d& B, const Eigen::Vector3d& a,
                                Eigen::Matrix3d out[2]) {
  const Eigen::Vector3d b1 = a.unitOrthogonal(), b2 = a.cross(b1);
  const Eigen::Vector3d u1 = B * b1, u2 = B * b2;
  const double g = 0.5 * (u1.norm() + u2.norm());
  Eigen::Matrix3d U, Bs;
  U << u1 / g, u2 / g, (u1 / g).cross(u2 / g);
  Bs << b1, b2, a;
  out[0] = nearest_rotation(U * Bs.transpose());
  Eigen::Matrix3d flip = Eigen::Matrix3d::Identity();
  flip(0, 0) = flip(1, 1) = -1.0;
  out[1] = nearest_rotation(U * flip * Bs.transpose());
}

}  // namespace detail

RelposeData prepare_relpose_data(const double* o1, const double* d1, const double* o2,
                                 const double* d2, int64_t n,
                                 const RelposeTolerances& tol) {
  RelposeData D;
  D.tol = tol;
  using V3 = Eigen::Map<const Eigen::Vector3d>;
  const OriginFrame f = origin_frame(n, [&](int64_t k) { return V3(o1 + 3 * k); }, [&](int64_t k) { return V3(o2 + 3 * k); });
  const Eigen::Vector3d c = f.shift;
  D.shift = f.shift;
  D.scale = f.scale;
  for (auto* v : {&D.o1, &D.d1, &D.m1, &D.o2, &D.d2, &D.m2}) v->resize(static_cast<size_t>(n));
  D.local.resize(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    D.o1[i] = (V3(o1 + 3 * i) - c) / D.scale;
    D.o2[i] = (V3(o2 + 3 * i) - c) / D.scale;
    D.d1[i] = V3(d1 + 3 * i).normalized();
    D.d2[i] = V3(d2 + 3 * i).normalized();
    D.m1[i] = D.o1[i].cross(D.d1[i]);
    D.m2[i] = D.o2[i].cross(D.d2[i]);
    D.local[i] = std::abs(D.d1[i].dot(D.m2[i]) + D.d2[i].dot(D.m1[i])) <= tol.locally_central;
  }
  D.side1 = detail::side_geometry(D.o1, D.d1, D.m1, tol.side_nullity);
  D.side2 = detail::side_geometry(D.o2, D.d2, D.m2, tol.side_nullity);
  return D;
}

RelDegeneracy relpose_degeneracy(const RelposeData& D, const int64_t* idx, int64_t n) {
  const int p1 = D.side1.nullity, p2 = D.side2.nullity;
  if (p1 >= 3 && p2 >= 3) return RelDegeneracy::central;
  bool lc = n > 0;
  for (int64_t k = 0; k < n && lc; ++k) lc = D.local[idx[k]] != 0;
  if (p1 * p2 == 0) return lc ? RelDegeneracy::locally_central : RelDegeneracy::none;
  if (!lc && (p1 == 1 || p2 == 1)) return RelDegeneracy::axial;
  return RelDegeneracy::unobservable;
}

Relpose17Result gen_relpose_17pt(const RelposeData& D, const int64_t* idx, int64_t n,
                                 bool measure) {
  std::vector<int64_t> all;
  if (idx == nullptr) {
    all.resize(static_cast<size_t>(D.size()));
    for (int64_t i = 0; i < D.size(); ++i) all[i] = i;
    idx = all.data();
    n = D.size();
  }
  Relpose17Result res;
  res.degeneracy = relpose_degeneracy(D, idx, n);
  const int p1 = D.side1.nullity, p2 = D.side2.nullity;
  const bool lc = res.degeneracy == RelDegeneracy::locally_central;
  res.expected_null_dim = (res.degeneracy == RelDegeneracy::central) ? 10 : 1 + p1 * p2 + (lc ? 1 : 0);
  if (n < relpose_min_pairs(res.degeneracy)) return res;
  Eigen::Matrix<double, Eigen::Dynamic, 18> A;
  Eigen::Matrix<double, 18, 18> V;
  const bool full = measure || n != 17;
  if (res.degeneracy != RelDegeneracy::unobservable && (measure || res.degeneracy != RelDegeneracy::central)) {
    A.resize(n, 18);
    for (int64_t k = 0; k < n; ++k) {
      Eigen::Matrix<double, 1, 18> row;
      detail::gec_row(D, idx[k], row.data());
      A.row(k) = row;
    }
    if (full) {
      detail::tall_svd<18>(A, &res.sv, &V);
      if (measure && n >= 18) {
        res.null_dim = 0;
        for (int j = 0; j < 18; ++j)
          if (res.sv(j) <= D.tol.null_space * res.sv(0)) ++res.null_dim;
      }
    } else {
      // minimal sample: null(A) (A 17 x 18 of rank 18 - k) is spanned by the last k columns
      // of Q in A^T P = Q R (pivoted QR reveals the rank in the degenerate cases). Dynamic
      // sizes: fixed 18 x 17 QRs cost minutes of compile time and gain nothing (see tall_svd).
      V.rightCols(res.expected_null_dim) = detail::qr_null_space(A.transpose(), res.expected_null_dim);
    }
  }

  if (res.degeneracy == RelDegeneracy::central) {
    std::vector<Eigen::Vector3d> y1(static_cast<size_t>(n)), y2(static_cast<size_t>(n));
    for (int64_t k = 0; k < n; ++k) { y1[k] = D.d1[idx[k]]; y2[k] = D.d2[idx[k]]; }
    int64_t in_front = 0;
    const Pose p = relpose_8pt(y1.data(), y2.data(), n, D.side1.center, D.side2.center, &in_front);
    res.pose = D.to_original(p);
    // |baseline| = 1 in the original unit, not in the normalised one
    const Eigen::Vector3d b = res.pose.t + res.pose.R * (D.scale * D.side1.center + D.shift) -
                              (D.scale * D.side2.center + D.shift);
    if (b.norm() > 0) res.pose.t += b / b.norm() - b;
    res.success = in_front > 0;
    res.scale_observable = false;
    return res;
  }
  if (res.degeneracy == RelDegeneracy::unobservable) return res;

  const int kdim = res.expected_null_dim;
  if (res.degeneracy == RelDegeneracy::none) {
    Eigen::Matrix<double, 18, 1> x = V.col(17);
    Eigen::Matrix3d Rb = detail::block(x, 1);
    if (Rb.determinant() < 0) { x = -x; Rb = -Rb; }
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(Rb, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const double alpha = svd.singularValues().mean();
    if (!(alpha > 0)) return res;
    Pose p;
    Eigen::Matrix3d Dg = Eigen::Matrix3d::Identity();
    Dg(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    p.R = svd.matrixU() * Dg * svd.matrixV().transpose();
    p.t = detail::vee_skew(detail::block(x, 0) / alpha * p.R.transpose());
    res.pose = D.to_original(p);
    res.success = res.pose.t.allFinite() && res.pose.R.allFinite();
    res.scale_observable = true;
    return res;
  }

  // Reduced problems: the null space is spanned by the last kdim columns of V.
  const Eigen::Matrix<double, 18, Eigen::Dynamic> N = V.rightCols(kdim);
  Eigen::Matrix3d cand[2];
  if (lc) {
    // E block is parasite-free: the null-space element with the largest E block.
    Eigen::JacobiSVD<Eigen::MatrixXd> s9(N.topRows<9>(), Eigen::ComputeFullV);
    const Eigen::Matrix<double, 18, 1> x = N * s9.matrixV().col(0);
    const std::array<Pose, 4> ep = decompose_essential(detail::block(x, 0));
    const Eigen::Matrix3d B = detail::block(x, 1);
    // order the two rotations of E by the fit B ~ alpha R + beta I; both go on to the
    // cheirality test below, because the fit cannot tell them apart when the motion is a pure
    // translation (B ~ I fits R = I and its twist about t exactly): choosing by the fit alone
    // returned the twist, 180 deg off, as a success
    double best = std::numeric_limits<double>::infinity();
    int first = 0;
    for (int c = 0; c < 4; c += 2) {
      const Eigen::Matrix3d& R = ep[c].R;
      Eigen::MatrixXd G(2, 2);
      G << 3.0, R.trace(), R.trace(), 3.0;
      const Eigen::Vector2d rhs((B.cwiseProduct(R)).sum(), B.trace());
      // the least-squares (alpha, beta), of minimum norm when G is singular (R = I), by the
      // shared dynamic-size SVD of raycam/eigen_instances.h: the fixed 2 x 2 complete
      // orthogonal decomposition this replaced cost ~15 s of -O3 compile time (issue 14)
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(G, Eigen::ComputeFullU | Eigen::ComputeFullV);
      const Eigen::Vector2d ab = svd.solve(rhs);
      const double r = (B - ab(0) * R - ab(1) * Eigen::Matrix3d::Identity()).norm();
      if (r < best) { best = r; first = c; }
    }
    cand[0] = ep[first].R;
    cand[1] = ep[2 - first].R;
  } else {
    const bool use1 = p1 == 1;
    const Eigen::Vector3d a = use1 ? D.side1.axis : D.side2.axis;
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - a * a.transpose();
    Eigen::Matrix<double, 9, Eigen::Dynamic> M(9, kdim);
    for (int j = 0; j < kdim; ++j) {
      const Eigen::Matrix3d B = detail::block(N.col(j), 1);
      const Eigen::Matrix3d BP = use1 ? Eigen::Matrix3d(B * P) : Eigen::Matrix3d(B.transpose() * P);
      M.col(j) = Eigen::Map<const Eigen::Matrix<double, 9, 1>>(BP.data());
    }
    Eigen::JacobiSVD<Eigen::MatrixXd> s9(M, Eigen::ComputeFullV);
    const Eigen::Matrix<double, 18, 1> x = N * s9.matrixV().col(0);
    const Eigen::Matrix3d B = detail::block(x, 1);
    detail::rotations_from_axial_block(use1 ? B : Eigen::Matrix3d(B.transpose()), a, cand);
    if (!use1) { cand[0].transposeInPlace(); cand[1].transposeInPlace(); }
  }
  // t with R fixed, for each candidate; cheirality (then the residual) decides. Where the
  // scale is unobservable t is a direction of either sign, so both signs are tried (one sign
  // only put every point behind the cameras for the right rotation and returned its twist)
  int64_t best_front = -1;
  double best_res = std::numeric_limits<double>::infinity();
  for (int c = 0; c < 2; ++c) {
    Pose p{cand[c], Eigen::Vector3d::Zero()};
    bool obs = false;
    const double r = detail::solve_translation(D, idx, n, p.R, &p.t, &obs);
    for (int sign = 0; sign < (obs ? 1 : 2); ++sign, p.t = -p.t) {
      int64_t front = 0;
      for (int64_t k = 0; k < n; ++k) {
        double s, u;
        const int64_t i = idx[k];
        if (detail::closest_depths(p.R * D.o1[i] + p.t, p.R * D.d1[i], D.o2[i], D.d2[i], &s, &u) && s > 0 && u > 0)
          ++front;
      }
      if (front > best_front || (front == best_front && r < best_res)) {
        best_front = front; best_res = r;
        res.pose = D.to_original(p);
        res.scale_observable = obs;
      }
    }
  }
  res.success = best_front > 0 && res.pose.t.allFinite();
  return res;
}

}  // namespace raycam
