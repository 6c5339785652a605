// SPDX-License-Identifier: BSD-3-Clause
// The continuous non-central and axial cameras of raycam.models.spline_noncentral
// (SplineNoncentral, SplineAxial): ray lookup and projection with its Jacobians.
//
// Lines (the Python module docstring has the full statement): a pixel p = (u, v) has the line
//     { x(p) + lambda h(p) / |h(p)|, lambda > 0 },   [h, y] = sum_{16} w_i(p) c_i
// with w_i the tensor-product uniform cubic B-spline weights of the 4 x 4 controls c_i of p's
// cell (over pixels; continued linearly beyond the domain) and c_i = [h, y] of n_out values:
//     non-central (n_out 6): x = y (3 values);  axial (n_out 4): x = a0 + y a (y one value,
//     a0 + s a the axis).
// Ray lookup returns unit directions d = h / |h| and, as origin, the foot of the perpendicular
// from the frame origin (non-central) or x itself (axial, on the axis); valid iff p is in the
// domain and |h| > 0.
//
// Projection of a camera-frame point X: the pixel p whose line passes through X, i.e. the zero
// of the offset r(p) = (I - d d^T)(X - x(p)), found by Gauss-Newton with backtracking on |r|
// (at most 40 steps, each step halved up to 29 times until |r| does not grow) from a start
// pixel (given, or the table line passing nearest X in front of it). Converged iff
// |r| <= 1e-13 (1 + |X|). Valid iff converged, p in the domain, X in front of x along d
// (a = d.(X - x) > 0), the solution regular (det(J^T J) > 1e-12 trace(J^T J)^2 for
// J = dr/dp), and, with a support, the 4 inner controls of p's cell supported (>= min_support).
// Jacobians at the solution (implicit function theorem, exact where X is on the line):
//     dp/dX = G (I - d d^T),  G = -(J^T J)^-1 J^T;
//     dp/dc_{i,k} = w_i A[:, k],  A = [G M, -G (I - d d^T) B^T]  (2, n_out)
// with M = -(d v^T + a I)(I - d d^T) / |h| (v = X - x) and B the (n_y, 3) basis of x in y
// (non-central: I; axial: a^T).
//
// Base mode (has_base; SplineNoncentral.from_central): the grid is a central spline's grid over its
// stereographic plane q (the Central `base`, same x0, y0, hx, hy, nx, ny), the line of q adds the
// base's direction to the spline, h(q) = F^T s^-1(q) + sum_16 w_i(q) c_i[h] (F the base's frame
// spline_from_camera, s^-1(q) = (2 q0, 2 q1, 1 - |q|^2) / (1 + |q|^2)), so zero controls are the
// base camera's rays exactly. Ray lookup then takes q (the caller inverts the warp); projection
// solves for q (started from the base's q of X, s(F X), when no start is given) and returns
// pixel = warp(q) of the base, valid also iff q is in the domain with det(d warp / d q) > 0, its
// Jacobians chained through W = d warp / d q: dp/dX = W G (I - d d^T), A = W [G M, ...].
// NumPy oracles: SplineNoncentral._rays_numpy, _project_numpy;
// for the corner blocks corner_bundle._evaluate through project (tests/models/test_spline_noncentral_native.py).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "raycam/spline_central.h"

namespace raycam {
namespace spline {

/// The structure and parameters of a SplineNoncentral / SplineAxial (pointers are borrowed).
struct Noncentral {
  double x0 = 0, y0 = 0, hx = 1, hy = 1;
  int64_t nx = 4, ny = 4;
  int n_out = 6;                    ///< 6 non-central [h, x], 4 axial [h, s]
  const double* control = nullptr;  ///< (ny * nx * n_out): outputs of control b * nx + a
  double axis_point[3] = {0, 0, 0};      ///< axial only
  double axis_direction[3] = {0, 0, 1};  ///< axial only, unit
  const double* support = nullptr;  ///< (ny * nx) data support per control, or nullptr (none)
  double min_support = 0;
  bool has_base = false;  ///< base mode (header comment): lines over the base's q
  Central base;           ///< the base central spline (its grid the same as this one)
  bool axial() const { return n_out == 4; }
  int64_t n_params() const { return n_out * nx * ny; }
};

/// The line of one pixel with its derivatives in the pixel.
struct Line {
  double h[3], x[3];
  double dh[3][2], dx[3][2];  ///< only when asked
  bool inside;
  int64_t idx[16];  ///< flat control indices b * nx + a, row b (y) major
  double w[16];
};

/// The start table: lines (unit directions, points) of pixels, structure of arrays, and its
/// blocks (build_blocks) for the pruned search of table_start.
struct StartTable {
  const double* pixels = nullptr;  ///< (m,2)
  std::vector<double> o[3], d[3];
  int64_t m = 0;
  /// Block b holds the lines members[first[b]] .. members[first[b + 1] - 1]; its centre line
  /// is centre[b], every member within rho_o[b] (points) and rho_d[b] (directions) of it.
  std::vector<int64_t> first, members, centre;
  std::vector<double> rho_o, rho_d;
  double o_max = 0;  ///< max |o| over the table
};

/// Group the table's lines into blocks of cell_u x cell_v pixels (e.g. one knot interval).
inline void build_blocks(StartTable* t, double cell_u, double cell_v) {
  t->first.clear();
  t->members.clear();
  t->centre.clear();
  t->rho_o.clear();
  t->rho_d.clear();
  t->o_max = 0;
  if (t->m == 0) return;
  double u0 = t->pixels[0], v0 = t->pixels[1];
  for (int64_t k = 0; k < t->m; ++k) {
    u0 = std::min(u0, t->pixels[2 * k]);
    v0 = std::min(v0, t->pixels[2 * k + 1]);
  }
  std::vector<std::pair<int64_t, int64_t>> key(t->m);  // (cell, line)
  int64_t n_cols = 1;
  for (int64_t k = 0; k < t->m; ++k)
    n_cols = std::max(n_cols, static_cast<int64_t>(std::floor((t->pixels[2 * k] - u0) / cell_u)) + 1);
  for (int64_t k = 0; k < t->m; ++k) {
    const int64_t cu = static_cast<int64_t>(std::floor((t->pixels[2 * k] - u0) / cell_u));
    const int64_t cv = static_cast<int64_t>(std::floor((t->pixels[2 * k + 1] - v0) / cell_v));
    key[k] = {cv * n_cols + cu, k};
  }
  std::sort(key.begin(), key.end());
  for (int64_t k = 0; k < t->m; ++k) {
    if (k == 0 || key[k].first != key[k - 1].first) t->first.push_back(k);
    t->members.push_back(key[k].second);
  }
  t->first.push_back(t->m);
  for (size_t b = 0; b + 1 < t->first.size(); ++b) {
    const int64_t c = t->members[(t->first[b] + t->first[b + 1]) / 2];  // a middle member
    double ro = 0, rd = 0;
    for (int64_t i = t->first[b]; i < t->first[b + 1]; ++i) {
      const int64_t k = t->members[i];
      double eo = 0, ed = 0;
      for (int r = 0; r < 3; ++r) {
        eo += (t->o[r][k] - t->o[r][c]) * (t->o[r][k] - t->o[r][c]);
        ed += (t->d[r][k] - t->d[r][c]) * (t->d[r][k] - t->d[r][c]);
      }
      ro = std::max(ro, std::sqrt(eo));
      rd = std::max(rd, std::sqrt(ed));
    }
    t->centre.push_back(c);
    t->rho_o.push_back(ro);
    t->rho_d.push_back(rd);
  }
  for (int64_t k = 0; k < t->m; ++k)
    t->o_max = std::max(t->o_max, std::sqrt(t->o[0][k] * t->o[0][k] + t->o[1][k] * t->o[1][k] +
                                            t->o[2][k] * t->o[2][k]));
}

/// One point's projection with its compact Jacobians.
struct LineProjection {
  double pix[2];
  bool valid;
  double dp_dX[6];  ///< row-major (2,3)
  double A[12];     ///< row-major (2, n_out): d pixel / d control[n_out idx[i] + k] = w[i] A[:, k]
  int64_t idx[16];
  double w[16];
};

/// Base mode: add the base's direction F^T s^-1(q) at q and its derivatives to h (val, du, dv).
inline void add_base_direction(const Noncentral& s, const double* q, double* val, double* du, double* dv) {
  const double r2 = q[0] * q[0] + q[1] * q[1], D = 1.0 + r2, D2 = D * D;
  const double d[3] = {2 * q[0] / D, 2 * q[1] / D, (1.0 - r2) / D};
  const double j0[3] = {2 / D - 4 * q[0] * q[0] / D2, -4 * q[0] * q[1] / D2, -4 * q[0] / D2};  // d/dq0
  const double j1[3] = {-4 * q[0] * q[1] / D2, 2 / D - 4 * q[1] * q[1] / D2, -4 * q[1] / D2};  // d/dq1
  const double* F = s.base.frame;
  for (int r = 0; r < 3; ++r) {  // camera frame: F^T
    double a = 0, b = 0, c = 0;
    for (int k = 0; k < 3; ++k) {
      const double f = F ? F[3 * k + r] : (k == r ? 1.0 : 0.0);
      a += f * d[k];
      b += f * j0[k];
      c += f * j1[k];
    }
    val[r] += a;
    du[r] += b;
    dv[r] += c;
  }
}

/// Base mode: the base's q of a camera-frame point, s(F X) (NaN straight backwards).
inline void base_start(const Noncentral& s, const double* X, double* q) {
  double Q[3] = {X[0], X[1], X[2]};
  if (const double* F = s.base.frame)
    for (int r = 0; r < 3; ++r) Q[r] = F[3 * r] * X[0] + F[3 * r + 1] * X[1] + F[3 * r + 2] * X[2];
  const double n = std::sqrt(Q[0] * Q[0] + Q[1] * Q[1] + Q[2] * Q[2]), den = n + Q[2];
  const bool ok = n > 0 && den > 1e-9 * n;
  q[0] = ok ? Q[0] / den : std::numeric_limits<double>::quiet_NaN();
  q[1] = ok ? Q[1] / den : std::numeric_limits<double>::quiet_NaN();
}

inline void line_at(const Noncentral& s, const double* p, bool jac, Line* L) {
  if (std::isnan(p[0]) || std::isnan(p[1])) {  // no cell to index: all NaN, outside
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (int r = 0; r < 3; ++r) {
      L->h[r] = L->x[r] = nan;
      L->dh[r][0] = L->dh[r][1] = L->dx[r][0] = L->dx[r][1] = nan;
    }
    L->inside = false;
    std::fill(L->idx, L->idx + 16, int64_t{0});
    std::fill(L->w, L->w + 16, nan);
    return;
  }
  double wx[4], dwx[4], wy[4], dwy[4];
  bool inx, iny;
  const int64_t ix = detail::axis((p[0] - s.x0) / s.hx, s.nx, wx, dwx, &inx);
  const int64_t iy = detail::axis((p[1] - s.y0) / s.hy, s.ny, wy, dwy, &iny);
  const int k_out = s.n_out;
  double val[6] = {0, 0, 0, 0, 0, 0}, du[6] = {0, 0, 0, 0, 0, 0}, dv[6] = {0, 0, 0, 0, 0, 0};
  for (int b = 0; b < 4; ++b) {
    for (int a = 0; a < 4; ++a) {
      const int k = 4 * b + a;
      const int64_t id = (iy + b) * s.nx + ix + a;
      const double wk = wy[b] * wx[a];
      const double* c = s.control + k_out * id;
      L->idx[k] = id;
      L->w[k] = wk;
      for (int o = 0; o < k_out; ++o) val[o] += wk * c[o];
      if (jac) {
        const double ex = wy[b] * (dwx[a] / s.hx), ey = (dwy[b] / s.hy) * wx[a];
        for (int o = 0; o < k_out; ++o) {
          du[o] += c[o] * ex;
          dv[o] += c[o] * ey;
        }
      }
    }
  }
  L->inside = inx && iny;
  if (s.has_base) add_base_direction(s, p, val, du, dv);
  for (int r = 0; r < 3; ++r) {
    L->h[r] = val[r];
    L->dh[r][0] = du[r];
    L->dh[r][1] = dv[r];
    if (s.axial()) {
      const double a = s.axis_direction[r];
      L->x[r] = s.axis_point[r] + val[3] * a;
      L->dx[r][0] = a * du[3];
      L->dx[r][1] = a * dv[3];
    } else {
      L->x[r] = val[3 + r];
      L->dx[r][0] = du[3 + r];
      L->dx[r][1] = dv[3 + r];
    }
  }
}

/// The ray of one pixel: origin o, unit direction d (NaN where not valid). Returns valid.
inline bool ray_at(const Noncentral& s, const double* p, double* o, double* d) {
  Line L;
  line_at(s, p, false, &L);
  const double n = std::sqrt(L.h[0] * L.h[0] + L.h[1] * L.h[1] + L.h[2] * L.h[2]);
  const bool valid = L.inside && n > 0;
  if (!valid) {
    for (int r = 0; r < 3; ++r) o[r] = d[r] = std::numeric_limits<double>::quiet_NaN();
    return false;
  }
  for (int r = 0; r < 3; ++r) d[r] = L.h[r] / n;
  const double xd = s.axial() ? 0.0 : L.x[0] * d[0] + L.x[1] * d[1] + L.x[2] * d[2];
  for (int r = 0; r < 3; ++r) o[r] = L.x[r] - xd * d[r];
  return true;
}

/// Offset r of X from the line of p, a = d.(X - x), and with `jac` J = dr/dp (3,2), the
/// projector Pd = I - d d^T and M (both 3x3, row-major).
struct Offset {
  double r[3], a, err;
  double J[3][2], Pd[3][3], M[3][3];
  Line L;
};

inline void offset_at(const Noncentral& s, const double* X, const double* p, bool jac, Offset* f) {
  Line& L = f->L;
  line_at(s, p, jac, &L);
  const double n = std::max(std::sqrt(L.h[0] * L.h[0] + L.h[1] * L.h[1] + L.h[2] * L.h[2]), 1e-300);
  double d[3], v[3];
  for (int r = 0; r < 3; ++r) {
    d[r] = L.h[r] / n;
    v[r] = X[r] - L.x[r];
  }
  const double a = v[0] * d[0] + v[1] * d[1] + v[2] * d[2];
  for (int r = 0; r < 3; ++r) f->r[r] = v[r] - a * d[r];
  f->a = a;
  f->err = std::sqrt(f->r[0] * f->r[0] + f->r[1] * f->r[1] + f->r[2] * f->r[2]);
  if (!jac) return;
  // dr = Pd dv - (d v^T + a I) dd,  dd = Pd dh / |h|,  dv = -dx
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) f->Pd[r][c] = (r == c ? 1.0 : 0.0) - d[r] * d[c];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      double acc = 0;
      for (int k = 0; k < 3; ++k) acc += (d[r] * v[k] + (r == k ? a : 0.0)) * f->Pd[k][c];
      f->M[r][c] = -acc / n;
    }
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 2; ++c) {
      double acc = 0;
      for (int k = 0; k < 3; ++k) acc += -f->Pd[r][k] * L.dx[k][c] + f->M[r][k] * L.dh[k][c];
      f->J[r][c] = acc;
    }
}

/// J^T J (2x2 symmetric: j00, j01, j11) and J^T r of an Offset.
inline void normal_equations(const Offset& f, double* j00, double* j01, double* j11, double* g0, double* g1) {
  *j00 = *j01 = *j11 = *g0 = *g1 = 0;
  for (int k = 0; k < 3; ++k) {
    *j00 += f.J[k][0] * f.J[k][0];
    *j01 += f.J[k][0] * f.J[k][1];
    *j11 += f.J[k][1] * f.J[k][1];
    *g0 += f.J[k][0] * f.r[k];
    *g1 += f.J[k][1] * f.r[k];
  }
}

/// Gauss-Newton with backtracking from p (updated in place). Returns converged.
inline bool solve_point(const Noncentral& s, const double* X, double* p) {
  constexpr int kIters = 40, kHalvings = 30;
  const double tol = 1e-13 * (1.0 + std::sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]));
  Offset f, g;
  for (int it = 0; it < kIters; ++it) {
    offset_at(s, X, p, true, &f);
    if (f.err <= tol) return true;
    double j00, j01, j11, g0, g1;
    normal_equations(f, &j00, &j01, &j11, &g0, &g1);
    const double det = j00 * j11 - j01 * j01;
    const bool ok = std::abs(det) > 1e-300;
    const double st0 = ok ? (j11 * g0 - j01 * g1) / det : 0.0;
    const double st1 = ok ? (j00 * g1 - j01 * g0) / det : 0.0;
    double alpha = 1.0, pn[2];
    for (int k = 0; k < kHalvings; ++k) {
      pn[0] = p[0] - alpha * st0;
      pn[1] = p[1] - alpha * st1;
      offset_at(s, X, pn, false, &g);
      if (!(g.err > f.err)) break;
      alpha *= 0.5;
    }
    p[0] = pn[0];
    p[1] = pn[1];
    if (!(ok && std::hypot(alpha * st0, alpha * st1) > 0)) break;
  }
  offset_at(s, X, p, false, &f);
  return f.err <= tol;
}

namespace detail {

/// Squared distance of X from the half-line k of the table (+inf where X is not in front).
inline double half_line_distance2(const StartTable& t, const double* X, int64_t k) {
  const double v0 = X[0] - t.o[0][k], v1 = X[1] - t.o[1][k], v2 = X[2] - t.o[2][k];
  const double a = v0 * t.d[0][k] + v1 * t.d[1][k] + v2 * t.d[2][k];
  const double r0 = v0 - a * t.d[0][k], r1 = v1 - a * t.d[1][k], r2 = v2 - a * t.d[2][k];
  return a > 0 ? r0 * r0 + r1 * r1 + r2 * r2 : std::numeric_limits<double>::infinity();
}

}  // namespace detail

/// The index of the table line passing nearest X in front of its point, by brute force (the
/// first on ties; the first of all if none is in front). Needs t.m > 0.
inline int64_t table_nearest_brute(const StartTable& t, const double* X) {
  int64_t best = 0;
  double bd = detail::half_line_distance2(t, X, 0);
  for (int64_t k = 1; k < t.m; ++k) {
    const double d2 = detail::half_line_distance2(t, X, k);
    if (d2 < bd) {
      bd = d2;
      best = k;
    }
  }
  return best;
}

/// The same index, exactly, visiting only the blocks that may hold it: for a member k of a
/// block with centre line c, dist(X, L_k) >= dist(X, L_c) - rho_o - (|X| + o_max) rho_d (the
/// point of L_c at the parameter of X's foot on L_k), so a block whose bound exceeds the best
/// distance found (from the block of the nearest centre first) cannot hold the answer.
inline int64_t table_nearest(const StartTable& t, const double* X, std::vector<double>* work) {
  const int64_t nb = static_cast<int64_t>(t.centre.size());
  if (nb == 0) return table_nearest_brute(t, X);
  work->resize(nb);
  double* lb = work->data();
  const double reach = std::sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]) + t.o_max;
  int64_t first = 0;
  for (int64_t b = 0; b < nb; ++b) {
    const int64_t c = t.centre[b];
    const double v0 = X[0] - t.o[0][c], v1 = X[1] - t.o[1][c], v2 = X[2] - t.o[2][c];
    const double a = v0 * t.d[0][c] + v1 * t.d[1][c] + v2 * t.d[2][c];
    const double r0 = v0 - a * t.d[0][c], r1 = v1 - a * t.d[1][c], r2 = v2 - a * t.d[2][c];
    lb[b] = std::sqrt(r0 * r0 + r1 * r1 + r2 * r2) - t.rho_o[b] - reach * t.rho_d[b];
    if (lb[b] < lb[first]) first = b;
  }
  double bd = std::numeric_limits<double>::infinity();
  int64_t best = std::numeric_limits<int64_t>::max();
  auto visit = [&](int64_t b) {
    for (int64_t i = t.first[b]; i < t.first[b + 1]; ++i) {
      const int64_t k = t.members[i];
      const double d2 = detail::half_line_distance2(t, X, k);
      if (d2 < bd || (d2 == bd && k < best)) {
        bd = d2;
        best = k;
      }
    }
  };
  visit(first);
  for (int64_t b = 0; b < nb; ++b) {
    // a margin far above the rounding of the bound (relative 1e-9 of the reach)
    if (b == first || (std::isfinite(bd) && lb[b] > std::sqrt(bd) + 1e-9 * (reach + 1.0))) continue;
    visit(b);
  }
  return best;
}

/// The table pixel whose line passes nearest X in front of its point (table_nearest). Needs
/// t.m > 0.
inline void table_start(const StartTable& t, const double* X, std::vector<double>* work, double* p) {
  const int64_t best = table_nearest(t, X, work);
  p[0] = t.pixels[2 * best];
  p[1] = t.pixels[2 * best + 1];
}

/// Project X from the start pixel p0 (non-finite: from the table). jac: dp_dX and A.
inline void project_line(const Noncentral& s, const StartTable& t, const double* X, const double* p0, bool jac,
                         std::vector<double>* work, LineProjection* out) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  double p[2] = {p0 ? p0[0] : nan, p0 ? p0[1] : nan};
  if (!(std::isfinite(p[0]) && std::isfinite(p[1]))) {  // per component, as np.where
    double q[2] = {nan, nan};
    if (s.has_base)
      base_start(s, X, q);
    else if (t.m > 0)
      table_start(t, X, work, q);
    for (int k = 0; k < 2; ++k)
      if (!std::isfinite(p[k])) p[k] = q[k];
  }
  const bool converged = solve_point(s, X, p);
  Offset f;
  offset_at(s, X, p, true, &f);
  double j00, j01, j11, g0, g1;
  normal_equations(f, &j00, &j01, &j11, &g0, &g1);
  const double det = j00 * j11 - j01 * j01, tr = j00 + j11;
  bool valid = converged && f.L.inside && f.a > 0 && det > 1e-12 * tr * tr;
  if (valid && s.support) {
    static constexpr int kInner[4] = {5, 6, 9, 10};  // the 4 inner controls of the cell
    for (int k : kInner) valid = valid && s.support[f.L.idx[k]] >= s.min_support;
  }
  double W[4] = {1, 0, 0, 1};  // d pixel / d p (base mode: of the warp)
  out->pix[0] = p[0];
  out->pix[1] = p[1];
  if (s.has_base) {
    double wq[16];
    int64_t iq[16];
    bool in_base;
    warp(s.base, p[0], p[1], out->pix, W, iq, wq, &in_base);
    valid = valid && in_base && (W[0] * W[3] - W[1] * W[2]) > 0;
  }
  out->valid = valid;
  std::copy(f.L.idx, f.L.idx + 16, out->idx);
  std::copy(f.L.w, f.L.w + 16, out->w);
  if (!jac) return;
  if (!valid) {
    std::fill(out->dp_dX, out->dp_dX + 6, nan);
    std::fill(out->A, out->A + 12, nan);
    return;
  }
  // G = -(J^T J)^-1 J^T (2,3), then W G (base mode: through the warp)
  double G0[2][3], G[2][3];
  for (int c = 0; c < 3; ++c) {
    G0[0][c] = -(j11 * f.J[c][0] - j01 * f.J[c][1]) / det;
    G0[1][c] = -(j00 * f.J[c][1] - j01 * f.J[c][0]) / det;
  }
  for (int c = 0; c < 3; ++c) {
    G[0][c] = W[0] * G0[0][c] + W[1] * G0[1][c];
    G[1][c] = W[2] * G0[0][c] + W[3] * G0[1][c];
  }
  const int k_out = s.n_out;
  for (int r = 0; r < 2; ++r) {
    double GP[3], GM[3];
    for (int c = 0; c < 3; ++c) {
      GP[c] = G[r][0] * f.Pd[0][c] + G[r][1] * f.Pd[1][c] + G[r][2] * f.Pd[2][c];
      GM[c] = G[r][0] * f.M[0][c] + G[r][1] * f.M[1][c] + G[r][2] * f.M[2][c];
      out->dp_dX[3 * r + c] = GP[c];
      out->A[k_out * r + c] = GM[c];
    }
    if (s.axial()) {
      const double* ax = s.axis_direction;
      out->A[k_out * r + 3] = -(GP[0] * ax[0] + GP[1] * ax[1] + GP[2] * ax[2]);
    } else {
      for (int c = 0; c < 3; ++c) out->A[k_out * r + 3 + c] = -GP[c];
    }
  }
}

/// Cost, errors and (optionally) the Gauss-Newton blocks of the corner bundle adjustment of a
/// non-central / axial spline: corner_blocks of spline_central.h (its statement and outputs)
/// with d pixel / d control[n_out idx_i + k] = w_i A[:, k], so that
///     U[n_out idx_i + k, n_out idx_l + k'] += w_n w_i w_l (A^T A)[k, k'].
/// Each corner's projection starts from start[n] (pixels, (n,2); nullptr: the table's line).
inline void noncentral_corner_blocks(const Noncentral& s, const StartTable& tab, const Corners& c,
                                     const double* start, int loss, double scale, bool jacobian, bool intrinsics,
                                     Blocks* out) {
  const int64_t P = s.n_params();
  const int K = s.n_out;
  std::vector<double> work;
  LineProjection lp;
  auto project = [&](int64_t n, const double* Xc, double pix[2], const double** dp_dX) {
    project_line(s, tab, Xc, start ? start + 2 * n : nullptr, jacobian, &work, &lp);
    pix[0] = lp.pix[0];
    pix[1] = lp.pix[1];
    *dp_dX = lp.dp_dX;
    return lp.valid;
  };
  auto model_rows = [&](int64_t j, double w, const double wr[2], const double Jp[2][6]) {
    const double* A0 = lp.A;
    const double* A1 = lp.A + K;
    double AtA[6][6];
    for (int a = 0; a < K; ++a)
      for (int b = 0; b < K; ++b) AtA[a][b] = w * (A0[a] * A0[b] + A1[a] * A1[b]);
    double* Wj = out->W + 6 * P * j;
    for (int i = 0; i < 16; ++i) {
      const int64_t bi = K * lp.idx[i];
      const double wi = lp.w[i];
      for (int a = 0; a < K; ++a) {
        const double g0 = wi * A0[a], g1 = wi * A1[a];
        out->gk[bi + a] += g0 * wr[0] + g1 * wr[1];
        double* Wrow = Wj + 6 * (bi + a);
        for (int b = 0; b < 6; ++b) Wrow[b] += w * (g0 * Jp[0][b] + g1 * Jp[1][b]);
      }
      for (int l = 0; l < 16; ++l) {
        const int64_t bl = K * lp.idx[l];
        const double wil = wi * lp.w[l];
        for (int a = 0; a < K; ++a) {
          double* Urow = out->U + (bi + a) * P + bl;
          for (int b = 0; b < K; ++b) Urow[b] += wil * AtA[a][b];
        }
      }
    }
  };
  corner_pass(c, loss, scale, jacobian, intrinsics, out, project, model_rows);
}

}  // namespace spline
}  // namespace raycam
