// SPDX-License-Identifier: BSD-3-Clause
// The parametric models of raycam.models.parametric (PinholeBrown, KannalaBrandt,
// KannalaBrandtAxial, UnifiedOmni): projection of a camera-frame point with d pixel / d point
// and d pixel / d params, and the normal-equation blocks of their corner bundle adjustment.
//
// Every formula, validity rule and parameter order is that of the Python module (its
// docstrings state them; the NumPy `_project` of each class is the tests' oracle):
//   PinholeBrown  params (fx, fy, cx, cy, k1, k2, p1, p2, k3[, k4, k5, k6]), P = 9 or 12;
//                 valid iff Z > 0, x^2 + y^2 < max_r2 (the first fold of r rad(r^2), computed in
//                 Python) and det d(x', y') / d(x, y) > 0.
//   KannalaBrandt params (fx, fy, cx, cy, k1..k4), P = 8; valid iff |P| > 0 and
//                 theta < theta_max (the first fold of theta_d, computed in Python).
//   KannalaBrandtAxial  params (.., e1, e2), P = 10: theta solves
//                 F = rho cos theta - (Z - s(theta)) sin theta = 0 (Newton from atan2(rho, Z),
//                 in [0, pi]); valid iff converged, ahead of the ray's origin, dF/dtheta < 0
//                 and theta < theta_max.
//   UnifiedOmni   params (xi, fx, fy, cx, cy[, k1, k2, p1, p2]), P = 5 or 9: the pinhole of
//                 m = P/|P| + (0, 0, xi); valid iff |P| > 0, s_z > -min(xi, 1/xi) and the
//                 pinhole's conditions (its max_r2).
// The corner blocks are those of spline_central.h's corner_blocks (its statement) with the
// dense (2,P) Jacobian of the parameters: U += w Jk^T Jk, gk += Jk^T w r, W_j += w Jk^T Jp.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "raycam/spline_central.h"

namespace raycam {
namespace parametric {

constexpr int kMaxParams = 12;
constexpr double kPi = 3.141592653589793;  // math.pi

enum class Kind : int { Brown = 0, KannalaBrandt = 1, KannalaBrandtAxial = 2, Unified = 3 };

/// A model: its kind, params (borrowed, the Python order) and the fold limit computed in Python
/// (max_r2 of the pinhole for Brown and unified, theta_max for Kannala-Brandt and its axial form).
struct Model {
  Kind kind;
  int n_params;
  const double* params;
  double limit;
};

/// One point's projection: dp row-major (2,3), dk row-major (2, n_params).
struct Projection {
  double pix[2];
  bool valid;
  double dp[6];
  double dk[2 * kMaxParams];
};

namespace detail {

/// Pinhole + Brown-Conrady (OpenCV's rational form) of P with intrinsics f, c, coefficients
/// k[8] (k1, k2, p1, p2, k3, k4, k5, k6) of which the first nd are parameters: pixel, validity
/// and, with jac, dp (2,3) and the columns off .. off+3+nd of dk (row stride `stride`) in the
/// order (fx, fy, cx, cy, k[0..nd)).
inline bool brown(const double* f, const double* cc, const double* k, int nd, double max_r2, const double* P,
                  bool jac, double pix[2], double dp[6], double* dk, int stride, int off) {
  const double Z = P[2];
  const bool front = Z > 0;
  const double Zs = front ? Z : 1.0;
  const double x = P[0] / Zs, y = P[1] / Zs;
  const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3], k3 = k[4], k4 = k[5], k5 = k[6], k6 = k[7];
  const double r2 = x * x + y * y;
  const double A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6));
  const double rad = A / B;
  const double dA = k1 + r2 * (2 * k2 + 3 * k3 * r2);
  const double dB = k4 + r2 * (2 * k5 + 3 * k6 * r2);
  const double drad = (dA * B - A * dB) / (B * B);
  const double xy = x * y;
  const double xd = x * rad + 2 * p1 * xy + p2 * (r2 + 2 * x * x);
  const double yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * xy;
  const double J00 = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x;
  const double J01 = 2 * xy * drad + 2 * p1 * x + 2 * p2 * y;
  const double J11 = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x;
  pix[0] = f[0] * xd + cc[0];
  pix[1] = f[1] * yd + cc[1];
  const bool valid = front && x * x + y * y < max_r2 && J00 * J11 - J01 * J01 > 0;
  if (!jac) return valid;
  // d(x, y) / dP = [[1, 0, -x], [0, 1, -y]] / Z
  const double J[2][2] = {{J00, J01}, {J01, J11}};
  for (int r = 0; r < 2; ++r) {
    dp[3 * r] = f[r] * J[r][0] / Zs;
    dp[3 * r + 1] = f[r] * J[r][1] / Zs;
    dp[3 * r + 2] = f[r] * (-J[r][0] * x - J[r][1] * y) / Zs;
  }
  double* d0 = dk + off;
  double* d1 = dk + stride + off;
  d0[0] = xd, d0[1] = 0, d0[2] = 1, d0[3] = 0;
  d1[0] = 0, d1[1] = yd, d1[2] = 0, d1[3] = 1;
  const double r4 = r2 * r2, r6 = r2 * r2 * r2;
  const double rp[8] = {r2, r4, 0, 0, r6, r2, r4, r6};
  for (int i = 0; i < nd; ++i) {
    double gx, gy;
    if (i == 2) {
      gx = 2 * xy, gy = r2 + 2 * y * y;
    } else if (i == 3) {
      gx = r2 + 2 * x * x, gy = 2 * xy;
    } else if (i < 5) {
      gx = x * rp[i] / B, gy = y * rp[i] / B;
    } else {
      gx = -x * A * rp[i] / (B * B), gy = -y * A * rp[i] / (B * B);
    }
    d0[4 + i] = f[0] * gx;
    d1[4 + i] = f[1] * gy;
  }
  return valid;
}

inline double theta_d(const double* k, double t) {
  const double t2 = t * t;
  return t * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
}

inline double dtheta_d(const double* k, double t) {
  const double t2 = t * t;
  return 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])));
}

/// Kannala-Brandt's pixel of P seen at the polar angle theta on its azimuth (KannalaBrandt._at_angle):
/// p = params (fx, fy, cx, cy, k1..k4); valid (in) also needs theta < theta_max. With jac: dth
/// = d theta / dP, axis_depth the depth of the pinhole limit on the axis; fills dp, dk columns
/// 0..7 (row stride `stride`) and dpix_dth (2).
inline bool kb_at_angle(const double* p, double theta_max, const double* P, double theta, bool valid, bool jac,
                        const double dth[3], double axis_depth, double pix[2], double dp[6], double* dk, int stride,
                        double dpix_dth[2]) {
  const double X = P[0], Y = P[1];
  const double rho = std::hypot(X, Y);
  valid = valid && theta < theta_max;
  const bool on_axis = rho == 0;
  const double rs = on_axis ? 1.0 : rho;
  const double c[2] = {on_axis ? 0.0 : X / rs, on_axis ? 0.0 : Y / rs};
  const double* k = p + 4;
  const double td = theta_d(k, theta);
  pix[0] = p[0] * td * c[0] + p[2];
  pix[1] = p[1] * td * c[1] + p[3];
  if (!jac) return valid;
  const double r3 = rs * rs * rs;
  const double dc[2][3] = {{Y * Y / r3, -X * Y / r3, 0.0}, {-X * Y / r3, X * X / r3, 0.0}};
  const double dtd = dtheta_d(k, theta);
  for (int r = 0; r < 2; ++r)
    for (int q = 0; q < 3; ++q) dp[3 * r + q] = p[r] * (dtd * c[r] * dth[q] + td * dc[r][q]);
  if (on_axis && valid) {  // the azimuth is undefined there, the limit a pinhole of that depth
    for (int q = 0; q < 6; ++q) dp[q] = 0.0;
    dp[0] = p[0] / axis_depth;
    dp[4] = p[1] / axis_depth;
  }
  const double t2 = theta * theta;
  double tp = theta * t2;  // theta^(2 i + 3)
  double* d0 = dk;
  double* d1 = dk + stride;
  d0[0] = td * c[0], d0[1] = 0, d0[2] = 1, d0[3] = 0;
  d1[0] = 0, d1[1] = td * c[1], d1[2] = 0, d1[3] = 1;
  for (int i = 0; i < 4; ++i, tp *= t2) {
    d0[4 + i] = p[0] * tp * c[0];
    d1[4 + i] = p[1] * tp * c[1];
  }
  dpix_dth[0] = p[0] * dtd * c[0];
  dpix_dth[1] = p[1] * dtd * c[1];
  return valid;
}

inline double pupil(const double* e, double t) {
  const double t2 = t * t;
  return t2 * (e[0] + t2 * e[1]);
}

inline double dpupil(const double* e, double t) { return t * (2 * e[0] + 4 * e[1] * t * t); }

/// KannalaBrandtAxial._solve: Newton on F(theta) = 0 from theta (in place), kept in [0, pi];
/// converged iff |F| <= 1e-12 hypot(rho, Z - s) and the point is ahead of its ray's origin.
inline bool axial_solve(const double* e, double rho, double Z, double* theta) {
  constexpr int kIters = 50;  // parametric._NEWTON_ITERS
  double t = *theta;
  for (int it = 0; it < kIters; ++it) {
    const double s = pupil(e, t), sn = std::sin(t), cs = std::cos(t);
    const double F = rho * cs - (Z - s) * sn;
    const double dF = -(rho * sn + (Z - s) * cs) + dpupil(e, t) * sn;
    const double step = dF != 0 ? F / dF : 0.0;
    double tn = t - step;  // clipped to [0, pi]; NaN stays NaN (np.clip)
    if (tn < 0.0) tn = 0.0;
    if (tn > kPi) tn = kPi;
    const double prev = t;
    t = tn;
    if (!(std::abs(tn - prev) > 1e-15 * (1.0 + prev))) break;
  }
  *theta = t;
  const double s = pupil(e, t);
  const double F = rho * std::cos(t) - (Z - s) * std::sin(t);
  const double lam = rho * std::sin(t) + (Z - s) * std::cos(t);
  return std::isfinite(t) && std::abs(F) <= 1e-12 * std::hypot(rho, Z - s) && lam > 0;
}

}  // namespace detail

/// The first t in (0, hi] where g'(t) stops being positive (g'(0) > 0 assumed), else hi:
/// parametric._first_fold to the bit (the samples of np.linspace(0, hi, n + 1), the first that is
/// not positive, then at most 60 halvings between it and the sample before, keeping the last
/// positive end). g: the derivative, the same arithmetic in the same order as the Python.
template <class G>
double first_fold(G&& g, double hi, int n = 20000) {
  const double step = hi / static_cast<double>(n);
  int first = -1;
  for (int i = 1; i <= n && first < 0; ++i) {
    const double t = i == n ? hi : static_cast<double>(i) * step + 0.0;
    if (!(g(t) > 0)) first = i;
  }
  if (first < 0) return hi;
  double lo = static_cast<double>(first - 1) * step + 0.0;
  double up = first == n ? hi : static_cast<double>(first) * step + 0.0;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + up);
    if (!(lo < mid && mid < up)) break;  // one float wide
    if (g(mid) > 0)
      lo = mid;
    else
      up = mid;
  }
  return lo;
}

/// parametric._brown_max_r2: the largest r^2 (up to 400) on which r rad(r^2) increases, k the 8
/// coefficients (k1, k2, p1, p2, k3, k4, k5, k6).
inline double brown_max_r2(const double* k) {
  const double k1 = k[0], k2 = k[1], k3 = k[4], k4 = k[5], k5 = k[6], k6 = k[7];
  return first_fold(
      [&](double r2) {
        const double A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
        const double B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6));
        const double dA = k1 + r2 * (2 * k2 + 3 * k3 * r2);
        const double dB = k4 + r2 * (2 * k5 + 3 * k6 * r2);
        return B > 0 ? A / B + 2 * r2 * (dA * B - A * dB) / (B * B) : -1.0;
      },
      400.0);
}

/// KannalaBrandt's theta_max: the first angle in (0, pi] where theta_d stops increasing, k (4).
inline double kb_theta_max(const double* k) {
  return first_fold([&](double t) { return detail::dtheta_d(k, t); }, kPi);
}

/// Project one camera-frame point P (3); the Jacobians only with `jac`.
inline void project(const Model& m, const double* P, bool jac, Projection* out) {
  const double* p = m.params;
  const int np = m.n_params;
  switch (m.kind) {
    case Kind::Brown: {
      double k[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      for (int i = 0; i < np - 4; ++i) k[i] = p[4 + i];
      out->valid = detail::brown(p, p + 2, k, np - 4, m.limit, P, jac, out->pix, out->dp, out->dk, np, 0);
      return;
    }
    case Kind::KannalaBrandt: {
      const double rho = std::hypot(P[0], P[1]), Z = P[2];
      const double n2 = rho * rho + Z * Z, n2s = n2 > 0 ? n2 : 1.0;
      const double rs = rho == 0 ? 1.0 : rho;
      // d theta / dP of theta = atan2(rho, Z): (Z cos phi, Z sin phi, -rho) / |P|^2
      const double cphi = rho == 0 ? 0.0 : P[0] / rs, sphi = rho == 0 ? 0.0 : P[1] / rs;
      const double dth[3] = {Z * cphi / n2s, Z * sphi / n2s, -rho / n2s};
      double dpix_dth[2];
      out->valid = detail::kb_at_angle(p, m.limit, P, std::atan2(rho, Z), n2 > 0, jac, dth, Z, out->pix, out->dp,
                                       out->dk, np, dpix_dth);
      return;
    }
    case Kind::KannalaBrandtAxial: {
      const double* e = p + 8;
      const double rho = std::hypot(P[0], P[1]), Z = P[2];
      double theta = std::atan2(rho, Z);
      bool valid = rho * rho + Z * Z > 0;
      if (e[0] != 0 || e[1] != 0) valid = detail::axial_solve(e, rho, Z, &theta) && valid;  // else atan2 is the root
      const double s = detail::pupil(e, theta), sn = std::sin(theta), cs = std::cos(theta);
      const double dF = -(rho * sn + (Z - s) * cs) + detail::dpupil(e, theta) * sn;
      valid = valid && dF < 0;
      const double dFs = valid ? dF : -1.0;
      // the implicit function theorem on F(theta; rho, Z, e) = 0
      const double rs = rho == 0 ? 1.0 : rho;
      const double cphi = rho == 0 ? 0.0 : P[0] / rs, sphi = rho == 0 ? 0.0 : P[1] / rs;
      const double drho = -cs / dFs;
      const double dth[3] = {drho * cphi, drho * sphi, sn / dFs};
      double dpix_dth[2];
      out->valid = detail::kb_at_angle(p, m.limit, P, theta, valid, jac, dth, -dFs, out->pix, out->dp, out->dk, np,
                                       dpix_dth);
      if (!jac) return;
      const double t2 = theta * theta;
      const double de[2] = {-(sn / dFs) * t2, -(sn / dFs) * t2 * t2};  // d theta / d(e1, e2)
      for (int r = 0; r < 2; ++r)
        for (int i = 0; i < 2; ++i) out->dk[r * np + 8 + i] = dpix_dth[r] * de[i];
      return;
    }
    case Kind::Unified: {
      const double xi = p[0];
      const double n = std::sqrt(P[0] * P[0] + P[1] * P[1] + P[2] * P[2]);
      const double ns = n > 0 ? n : 1.0;
      const double s[3] = {P[0] / ns, P[1] / ns, P[2] / ns};
      const double mpt[3] = {s[0], s[1], s[2] + xi};
      const int nd = np - 5;
      double k[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      for (int i = 0; i < nd; ++i) k[i] = p[5 + i];
      double dp_dm[6];
      const double w = xi > 0 ? std::min(xi, 1.0 / xi) : 0.0;
      const bool ok = detail::brown(p + 1, p + 3, k, nd, m.limit, mpt, jac, out->pix, dp_dm, out->dk, np, 1);
      out->valid = ok && n > 0 && s[2] > -w;
      if (!jac) return;
      // d s / dP = (I - s s^T) / |P|
      for (int r = 0; r < 2; ++r) {
        const double* a = dp_dm + 3 * r;
        const double as = a[0] * s[0] + a[1] * s[1] + a[2] * s[2];
        for (int q = 0; q < 3; ++q) out->dp[3 * r + q] = (a[q] - as * s[q]) / ns;
        out->dk[r * np] = a[2];  // d pixel / d xi
      }
      return;
    }
  }
}

/// Cost, errors and (optionally) the Gauss-Newton blocks of the corner bundle adjustment
/// (spline::corner_pass; U, gk, W zeroed by the caller).
inline void corner_blocks(const Model& m, const spline::Corners& c, int loss, double scale, bool jacobian,
                          bool intrinsics, spline::Blocks* out) {
  const int P = m.n_params;
  Projection pp;
  auto project_corner = [&](int64_t, const double* Xc, double pix[2], const double** dp_dP) {
    project(m, Xc, jacobian, &pp);
    pix[0] = pp.pix[0];
    pix[1] = pp.pix[1];
    *dp_dP = pp.dp;
    return pp.valid;
  };
  auto model_rows = [&](int64_t j, double w, const double wr[2], const double Jp[2][6]) {
    const double* J0 = pp.dk;
    const double* J1 = pp.dk + P;
    double* Wj = out->W + 6 * P * j;
    for (int a = 0; a < P; ++a) {
      out->gk[a] += J0[a] * wr[0] + J1[a] * wr[1];
      const double g0 = w * J0[a], g1 = w * J1[a];
      double* Ua = out->U + a * P;
      for (int b = a; b < P; ++b) Ua[b] += g0 * J0[b] + g1 * J1[b];  // the upper triangle
      for (int b = 0; b < 6; ++b) Wj[6 * a + b] += g0 * Jp[0][b] + g1 * Jp[1][b];
    }
  };
  spline::corner_pass(c, loss, scale, jacobian, intrinsics, out, project_corner, model_rows);
  if (!(jacobian && intrinsics)) return;
  for (int a = 0; a < P; ++a)
    for (int b = 0; b < a; ++b) out->U[a * P + b] = out->U[b * P + a];
}

}  // namespace parametric
}  // namespace raycam
