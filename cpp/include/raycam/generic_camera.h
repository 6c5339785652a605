// SPDX-License-Identifier: BSD-3-Clause
// Ray lookup and projection of a generic camera on a regular sample grid (per-pixel central,
// axial and non-central rays; raycam/models/generic.py holds the model, its NumPy reference
// implementation and the documentation of the interpolation).
//
// Per sample the interpolated fields F (k values, row-major (M, k)) are h = d / max(d.r, 0.1)
// (3 values) then the kind's point part: none (central), the axis position s (axial, k = 4), or
// the point x where the line crosses the plane through the origin normal to r (non-central,
// k = 6). Bilinear interpolation in the cell of the pixel, with the same cell choice on nodes
// and edges as the NumPy path (the neighbouring fully calibrated cell where this one is not).
//
// Projection: damped Gauss-Newton on the ray-point distance over the sub-pixel position, with
// backtracking (a step is accepted inside the calibrated region and when it is no worse), the
// same iteration as GenericCamera._refine. The residual is divided by s = max(1, |X|_inf), so
// that points up to the largest double stay finite (a point 1e200 away projects by its
// direction); the minimiser and the accepted iterates are unchanged by that scale.
// Starts: a direction table (cube map, 6 faces x n x n bins, each the index of a calibrated
// sample whose direction from `start_center` lies in or near the bin, -1 if none) keyed by the
// direction of X - start_center.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace raycam {

enum class GenericKind : int { central = 0, axial = 1, noncentral = 2 };

struct GridCamera {
  const double* F = nullptr;       // (nu * nv, k) interpolated fields, 0 where uncalibrated
  const uint8_t* mask = nullptr;   // (nu * nv) calibrated samples
  int k = 3;
  double u0 = 0, v0 = 0, step = 1;
  int64_t nu = 1, nv = 1;
  GenericKind kind = GenericKind::central;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // centre (central) or axis point (axial)
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // axis direction (axial)
};

struct StartTable {
  const int64_t* bins = nullptr;  // (6, n, n) sample index or -1
  int64_t n = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
};

// The interpolated line at a pixel: a point x, the unit direction d and their derivatives
// with respect to (u, v).
struct GridLine {
  Eigen::Vector3d x, d;
  Eigen::Matrix<double, 3, 2> dx, dd;
};

namespace detail {

constexpr double kOnGridTol = 1e-9;  // generic.py's _ON_GRID_TOL
constexpr int kGnIters = 50;
constexpr int kBacktracks = 30;

// Bilinear fields at (u, v) and their pixel derivatives; false outside the calibrated region.
inline bool grid_interp(const GridCamera& g, double u, double v, double* F, double* dFu,
                        double* dFv) {
  const double fi = (u - g.u0) / g.step, fj = (v - g.v0) / g.step;
  bool valid = true;
  int64_t i0, i1, j0, j1;
  double a, b;
  auto axis_cell = [&](double f, int64_t n, int64_t* c0, int64_t* c1, double* w) {
    if (n == 1) {
      valid &= std::abs(f) <= kOnGridTol;
      *c0 = *c1 = 0;
      *w = 0.0;
    } else {
      valid &= f >= 0 && f <= static_cast<double>(n - 1);
      const double fl = std::isfinite(f) ? std::floor(f) : 0.0;
      *c0 = static_cast<int64_t>(std::min(std::max(fl, 0.0), static_cast<double>(n - 2)));
      *c1 = *c0 + 1;
      *w = f - static_cast<double>(*c0);
    }
  };
  axis_cell(fi, g.nu, &i0, &i1, &a);
  axis_cell(fj, g.nv, &j0, &j1, &b);
  if (!valid) return false;
  auto all_cal = [&](int64_t ci0, int64_t ci1, int64_t cj0, int64_t cj1) {
    return g.mask[cj0 * g.nu + ci0] && g.mask[cj0 * g.nu + ci1] && g.mask[cj1 * g.nu + ci0] &&
           g.mask[cj1 * g.nu + ci1];
  };
  // on a node or an edge, the neighbouring cell if it is fully calibrated and this one is not
  static const int shifts[3][2] = {{1, 0}, {0, 1}, {1, 1}};
  for (const auto& sh : shifts) {
    const int su = sh[0], sv = sh[1];
    if ((g.nu == 1 && su) || (g.nv == 1 && sv)) continue;
    if (all_cal(i0, i1, j0, j1) || i0 < su || j0 < sv) continue;
    if (!((a == 0 || su == 0) && (b == 0 || sv == 0))) continue;
    const int64_t ni0 = i0 - su, nj0 = j0 - sv;
    const int64_t ni1 = g.nu > 1 ? ni0 + 1 : ni0, nj1 = g.nv > 1 ? nj0 + 1 : nj0;
    if (!all_cal(ni0, ni1, nj0, nj1)) continue;
    i0 = ni0;
    j0 = nj0;
    i1 = std::min(i0 + 1, g.nu - 1);
    j1 = std::min(j0 + 1, g.nv - 1);
    if (su == 1) a = 1.0;
    if (sv == 1) b = 1.0;
  }
  const int64_t idx[4] = {j0 * g.nu + i0, j0 * g.nu + i1, j1 * g.nu + i0, j1 * g.nu + i1};
  const double w[4] = {(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b};
  for (int c = 0; c < 4; ++c)
    if (!g.mask[idx[c]] && w[c] != 0.0) return false;
  const double wu[4] = {-(1 - b) / g.step, (1 - b) / g.step, -b / g.step, b / g.step};
  const double wv[4] = {-(1 - a) / g.step, -a / g.step, (1 - a) / g.step, a / g.step};
  for (int q = 0; q < g.k; ++q) {
    double f = 0, fu = 0, fv = 0;
    for (int c = 0; c < 4; ++c) {
      const double x = g.F[idx[c] * g.k + q];
      f += w[c] * x;
      fu += wu[c] * x;
      fv += wv[c] * x;
    }
    F[q] = f;
    dFu[q] = fu;
    dFv[q] = fv;
  }
  return true;
}

}  // namespace detail

// The interpolated line at pixel (u, v); false outside the calibrated region.
inline bool grid_line(const GridCamera& g, double u, double v, GridLine* L) {
  double F[6], dFu[6], dFv[6];
  if (!detail::grid_interp(g, u, v, F, dFu, dFv)) return false;
  const Eigen::Vector3d h(F[0], F[1], F[2]);
  const double nh = h.norm();
  L->d = h / nh;
  Eigen::Matrix<double, 3, 2> dh;
  dh << dFu[0], dFv[0], dFu[1], dFv[1], dFu[2], dFv[2];
  L->dd = (dh - L->d * (L->d.transpose() * dh)) / nh;
  switch (g.kind) {
    case GenericKind::central:
      L->x = g.point;
      L->dx.setZero();
      break;
    case GenericKind::axial:
      L->x = g.point + F[3] * g.axis;
      L->dx.col(0) = g.axis * dFu[3];
      L->dx.col(1) = g.axis * dFv[3];
      break;
    case GenericKind::noncentral:
      L->x = Eigen::Vector3d(F[3], F[4], F[5]);
      L->dx << dFu[3], dFv[3], dFu[4], dFv[4], dFu[5], dFv[5];
      break;
  }
  return true;
}

// Rays at n pixels (u, v) (row-major (n, 2)): origins as GenericCamera.rays returns them (the
// centre, the point on the axis, the foot of the perpendicular from the origin), unit
// directions; NaN rows and valid = false outside the calibrated region.
inline void grid_rays(const GridCamera& g, const double* pixels, int64_t n, double* origins,
                      double* directions, bool* valid) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  GridLine L;
  for (int64_t i = 0; i < n; ++i) {
    const bool ok = grid_line(g, pixels[2 * i], pixels[2 * i + 1], &L);
    valid[i] = ok;
    if (!ok) {
      for (int c = 0; c < 3; ++c) origins[3 * i + c] = directions[3 * i + c] = nan;
      continue;
    }
    if (g.kind == GenericKind::noncentral) L.x -= L.x.dot(L.d) * L.d;
    for (int c = 0; c < 3; ++c) {
      origins[3 * i + c] = L.x[c];
      directions[3 * i + c] = L.d[c];
    }
  }
}

namespace detail {

// Scaled residual r / s = (I - d d^T)(X - x) / s, its pixel Jacobian and lambda / s.
struct ScaledResidual {
  Eigen::Vector3d r;
  Eigen::Matrix<double, 3, 2> J;
  double lam = 0, cost = 0;
  GridLine L;
};

inline bool scaled_residual(const GridCamera& g, const Eigen::Vector3d& Xs, double inv_s,
                            double u, double v, ScaledResidual* R) {
  if (!grid_line(g, u, v, &R->L)) return false;
  const GridLine& L = R->L;
  const Eigen::Vector3d w = Xs - L.x * inv_s;
  R->lam = w.dot(L.d);
  R->r = w - R->lam * L.d;
  const Eigen::Matrix<double, 3, 2> dxs = L.dx * inv_s;
  R->J = -dxs + L.d * (L.d.transpose() * dxs) - L.d * (w.transpose() * L.dd) - R->lam * L.dd;
  R->cost = R->r.squaredNorm();
  return true;
}

}  // namespace detail

struct GridProjection {
  double u = 0, v = 0, distance = 0;
  bool valid = false;
};

// d pixel / d point at a projection: the implicit function theorem on the Gauss-Newton
// optimality J^T r = 0, to first order in the residual (exact for a point on its ray, r = 0):
// d(u, v)/dX = -(J^T J)^-1 J^T (I - d d^T), with J = dr/d(u, v); here J is that of r / s and
// (I - d d^T) / s the derivative of r / s with respect to X. Row-major (2, 3) into `out`.
inline void grid_pixel_jacobian(const detail::ScaledResidual& R, double inv_s, double* out) {
  const Eigen::Matrix2d H = R.J.transpose() * R.J;
  const double det = H(0, 0) * H(1, 1) - H(0, 1) * H(1, 0);
  Eigen::Matrix2d Hinv;
  Hinv << H(1, 1), -H(0, 1), -H(1, 0), H(0, 0);
  Hinv /= det;
  const Eigen::Vector3d& d = R.L.d;
  const Eigen::Matrix3d Pd = (Eigen::Matrix3d::Identity() - d * d.transpose()) * inv_s;
  const Eigen::Matrix<double, 2, 3> D = -Hinv * (R.J.transpose() * Pd);
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 3; ++b) out[3 * a + b] = D(a, b);
}

// Damped Gauss-Newton from the pixel (u, v) (GenericCamera._refine for one point).
// max_distance < 0: the default tolerance 1e-6 |lambda| + 1e-12 (1 + |X|).
// dpixel_dpoint: nullptr, or the (2, 3) row-major d(u, v)/dX at the result (grid_pixel_jacobian;
// written when the projection is valid).
inline GridProjection grid_refine(const GridCamera& g, const Eigen::Vector3d& X, double u,
                                  double v, double max_distance, double* dpixel_dpoint = nullptr) {
  GridProjection out;
  const double s = std::max(1.0, X.cwiseAbs().maxCoeff());
  const double inv_s = 1.0 / s;
  const Eigen::Vector3d Xs = X * inv_s;
  detail::ScaledResidual R, Rn;
  if (!detail::scaled_residual(g, Xs, inv_s, u, v, &R)) return out;
  bool active = R.cost > 0;
  for (int it = 0; it < detail::kGnIters && active; ++it) {
    Eigen::Matrix2d H = R.J.transpose() * R.J;
    H.diagonal().array() += 1e-12 * H.trace() + 1e-300;
    const Eigen::Vector2d gr = R.J.transpose() * R.r;
    const double det = H(0, 0) * H(1, 1) - H(0, 1) * H(1, 0);  // 2x2 solve by Cramer's rule
    const Eigen::Vector2d step(-(H(1, 1) * gr[0] - H(0, 1) * gr[1]) / det,
                               -(H(0, 0) * gr[1] - H(1, 0) * gr[0]) / det);
    double alpha = 1.0;
    bool accepted = false;
    for (int bt = 0; bt < detail::kBacktracks; ++bt) {
      const double un = u + alpha * step[0], vn = v + alpha * step[1];
      if (detail::scaled_residual(g, Xs, inv_s, un, vn, &Rn) && Rn.cost <= R.cost) {
        u = un;
        v = vn;
        R = Rn;
        accepted = true;
        break;
      }
      alpha *= 0.5;
    }
    active = accepted && (alpha * step).norm() > 1e-12 && R.cost > 0;
  }
  const double dist_s = std::sqrt(R.cost);
  double tol_s;
  if (max_distance < 0) {
    double along = std::abs(R.lam);
    if (g.kind == GenericKind::noncentral) along = std::abs(Xs.dot(R.L.d));
    tol_s = 1e-6 * along + 1e-12 * (inv_s + Xs.norm());
  } else {
    tol_s = max_distance * inv_s;
  }
  out.valid = dist_s <= tol_s && (g.kind == GenericKind::noncentral || R.lam > 0);
  out.u = u;
  out.v = v;
  out.distance = dist_s * s;
  if (out.valid && dpixel_dpoint != nullptr) grid_pixel_jacobian(R, inv_s, dpixel_dpoint);
  return out;
}

namespace detail {

// The table's sample for the direction t, or -1.
inline int64_t table_lookup(const StartTable& T, const Eigen::Vector3d& t) {
  const Eigen::Vector3d a = t.cwiseAbs();
  int face;
  double ma;
  if (a.x() >= a.y() && a.x() >= a.z()) {
    face = t.x() >= 0 ? 0 : 1;
    ma = a.x();
  } else if (a.y() >= a.z()) {
    face = t.y() >= 0 ? 2 : 3;
    ma = a.y();
  } else {
    face = t.z() >= 0 ? 4 : 5;
    ma = a.z();
  }
  if (!(ma > 0) || !std::isfinite(ma)) return -1;
  const int ax = face / 2;
  const double p = t[(ax + 1) % 3] / ma, q = t[(ax + 2) % 3] / ma;  // in [-1, 1]
  auto bin = [&](double c) {
    const int64_t b = static_cast<int64_t>(std::floor((c + 1.0) * 0.5 * static_cast<double>(T.n)));
    return std::min(std::max(b, int64_t(0)), T.n - 1);
  };
  return T.bins[(face * T.n + bin(p)) * T.n + bin(q)];
}

}  // namespace detail

// The start sample for X, or -1: the table's sample for the direction of X - center; for
// axial and non-central cameras then (up to 3 times) the sample for the direction from the
// previous sample's own point on its line, which converges to the line through X where the
// lines' points vary slowly across the image (the multi-start NumPy path covers the rest).
inline int64_t grid_start(const GridCamera& g, const StartTable& T, const Eigen::Vector3d& X) {
  if (T.n <= 0) return -1;
  const double s = std::max(1.0, X.cwiseAbs().maxCoeff());  // no overflow for far points
  int64_t best = detail::table_lookup(T, X / s - T.center / s);
  for (int it = 0; it < 3 && best >= 0 && g.kind != GenericKind::central; ++it) {
    const double* f = g.F + best * g.k;
    const Eigen::Vector3d x = g.kind == GenericKind::axial ? Eigen::Vector3d(g.point + f[3] * g.axis)
                                                           : Eigen::Vector3d(f[3], f[4], f[5]);
    const int64_t next = detail::table_lookup(T, X / s - x / s);
    if (next < 0 || next == best) break;
    best = next;
  }
  return best;
}

// Projects n points (row-major (n, 3)): pixels (n, 2), distance (n) and valid (n); NaN where
// not valid. A point whose start is missing or whose refinement fails is left invalid (the
// Python caller retries those with its multi-start NumPy path). dpixel_dpoint: nullptr, or
// (n, 2, 3) row-major d(u, v)/dX (grid_pixel_jacobian), NaN where not valid.
inline void grid_project(const GridCamera& g, const StartTable& T, const double* points,
                         int64_t n, double max_distance, double* pixels, double* distance,
                         bool* valid, double* dpixel_dpoint = nullptr) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d X(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
    GridProjection P;
    const int64_t s = grid_start(g, T, X);
    double* jac = dpixel_dpoint == nullptr ? nullptr : dpixel_dpoint + 6 * i;
    if (s >= 0) {
      const double u = g.u0 + static_cast<double>(s % g.nu) * g.step;
      const double v = g.v0 + static_cast<double>(s / g.nu) * g.step;
      P = grid_refine(g, X, u, v, max_distance, jac);
    }
    if (jac != nullptr && !P.valid)
      for (int c = 0; c < 6; ++c) jac[c] = nan;
    valid[i] = P.valid;
    pixels[2 * i] = P.valid ? P.u : nan;
    pixels[2 * i + 1] = P.valid ? P.v : nan;
    distance[i] = P.valid ? P.distance : nan;
  }
}

}  // namespace raycam
