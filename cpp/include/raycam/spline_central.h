// SPDX-License-Identifier: BSD-3-Clause
// The continuous central camera of raycam.models.spline.SplineCentral: projection, and the
// normal-equation blocks of its corner bundle adjustment (raycam.calib.corner_bundle).
//
// Projection of a camera-frame point P (the Python module docstring has the full statement):
//     P' = R_f P                              (R_f the frame rotation spline_from_camera)
//     q  = (P'_x, P'_y) / (|P'| + P'_z)       stereographic coordinates
//     pixel = (fx q_x + cx, fy q_y + cy) + sum_{16} w_i(q) c_i
// with w_i the tensor-product uniform cubic B-spline weights of the 4 x 4 control points c_i of
// q's cell (continued linearly beyond the domain, so the map is C1 everywhere). Valid iff
// |P'| > 0, |P'| + P'_z > 1e-9 |P'|, q inside the domain and det(d pixel / d q) > 0.
//
// Corner blocks: for corners n (target point X_n of view j(n), observed pixel o_n) with poses
// x_cam = R_j X + t_j, residual r_n = pixel(R_j X_n + t_j) - o_n, squared error e_n = |r_n|^2,
// loss rho (squared, Huber or Cauchy of scale c on the Euclidean error, as corner_bundle._rho)
// and IRLS weight w_n = rho'(e_n); a corner that does not project costs rho(1e6) and adds
// nothing else. The Gauss-Newton blocks over the parameters k (the control values, u and v
// interleaved) and the pose increments (x_cam = exp(dw) R X + t + dt, order [dw, dt]) are
//     U = sum_n w_n Jk_n^T Jk_n,  gk = sum_n Jk_n^T w_n r_n,
//     W_j = sum_{n in j} w_n Jk_n^T Jp_n,  V_j = sum_{n in j} w_n Jp_n^T Jp_n,
//     gp_j = sum_{n in j} Jp_n^T w_n r_n,
// with d pixel_k / d c_{i,k} = w_i (the same weights for u and v, so U = A kron I_2 with
// A = sum_n w_n w(q_n) w(q_n)^T) and Jp = [ (R X) x a_k , a_k ] for the rows a_k of
// d pixel / d x_cam. Reference (NumPy oracle): corner_bundle._evaluate on the model's dense
// Jacobian.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace raycam {
namespace spline {

/// The structure and parameters of a SplineCentral (pointers are borrowed).
struct Central {
  double x0 = 0, y0 = 0, hx = 1, hy = 1;
  int64_t nx = 4, ny = 4;
  double fx = 1, fy = 1, cx = 0, cy = 0;
  const double* frame = nullptr;    ///< row-major 3x3 spline_from_camera, or nullptr (identity)
  const double* control = nullptr;  ///< (ny * nx * 2): u, v of control b * nx + a
  int64_t n_params() const { return 2 * nx * ny; }
};

/// One point's projection with its compact Jacobians.
struct PointProjection {
  double pix[2];
  bool valid;
  double dp_dP[6];  ///< row-major (2,3): d pixel / d camera-frame point
  int64_t idx[16];  ///< flat control indices b * nx + a, row b (y) major
  double w[16];     ///< B-spline weights: d pixel_k / d control[2 idx + k]
};

namespace detail {

/// Uniform cubic weights and d/dt along one axis (t in knot intervals from the domain start,
/// the domain [0, n - 3]); linear continuation beyond it. Returns the first control index.
inline int64_t axis(double t, int64_t n, double w[4], double dw[4], bool* inside) {
  if (std::isnan(t)) {  // no cell: NaN weights, outside (never an index from NaN)
    for (int k = 0; k < 4; ++k) w[k] = dw[k] = std::numeric_limits<double>::quiet_NaN();
    *inside = false;
    return 0;
  }
  const double hi = static_cast<double>(n - 3);
  const double tc = std::min(std::max(t, 0.0), hi);
  const int64_t i = std::min(static_cast<int64_t>(std::floor(tc)), n - 4);
  const double s = tc - static_cast<double>(i), s2 = s * s, s3 = s2 * s, m = 1.0 - s;
  dw[0] = -m * m / 2.0;
  dw[1] = (3 * s2 - 4 * s) / 2.0;
  dw[2] = (-3 * s2 + 2 * s + 1) / 2.0;
  dw[3] = s2 / 2.0;
  const double ext = t - tc;
  w[0] = m * m * m / 6.0 + dw[0] * ext;
  w[1] = (3 * s3 - 6 * s2 + 4) / 6.0 + dw[1] * ext;
  w[2] = (-3 * s3 + 3 * s2 + 3 * s + 1) / 6.0 + dw[2] * ext;
  w[3] = s3 / 6.0 + dw[3] * ext;
  *inside = t >= 0.0 && t <= hi;
  return i;
}

/// A corner's pose rows Jp = [RX x a_k, a_k] (a_k row k of d pixel / d x_cam, dp_dP (2,3)
/// row-major) and their share of the pose blocks: Vb (6,6) += w Jp^T Jp, gp (6) += Jp^T wr.
inline void pose_blocks(const double* RX, const double* dp_dP, double w, const double* wr, double Jp[2][6],
                        double* Vb, double* gp) {
  for (int k = 0; k < 2; ++k) {
    const double* a = dp_dP + 3 * k;
    Jp[k][0] = RX[1] * a[2] - RX[2] * a[1];
    Jp[k][1] = RX[2] * a[0] - RX[0] * a[2];
    Jp[k][2] = RX[0] * a[1] - RX[1] * a[0];
    Jp[k][3] = a[0];
    Jp[k][4] = a[1];
    Jp[k][5] = a[2];
  }
  for (int a = 0; a < 6; ++a) {
    gp[a] += Jp[0][a] * wr[0] + Jp[1][a] * wr[1];
    for (int b = 0; b < 6; ++b) Vb[6 * a + b] += w * (Jp[0][a] * Jp[0][b] + Jp[1][a] * Jp[1][b]);
  }
}

/// x_cam = R_j X_n + t_j of corner n, with RX = R_j X_n.
inline void corner_in_camera(const double* R, const double* t, const double* X, double* RX, double* Xc) {
  for (int r = 0; r < 3; ++r) {
    RX[r] = R[3 * r] * X[0] + R[3 * r + 1] * X[1] + R[3 * r + 2] * X[2];
    Xc[r] = RX[r] + t[r];
  }
}

}  // namespace detail

/// The warp of stereographic coordinates q: pixel = (fx q0 + cx, fy q1 + cy) + sum_16 w_i c_i,
/// J = d pixel / d q (row-major 2x2), the cell's control indices and weights, q in the domain.
inline void warp(const Central& s, double q0, double q1, double pix[2], double J[4], int64_t idx[16], double w[16],
                 bool* inside) {
  double wx[4], dwx[4], wy[4], dwy[4];
  bool inx, iny;
  const int64_t ix = detail::axis((q0 - s.x0) / s.hx, s.nx, wx, dwx, &inx);
  const int64_t iy = detail::axis((q1 - s.y0) / s.hy, s.ny, wy, dwy, &iny);
  double pu = 0, pv = 0, j00 = 0, j01 = 0, j10 = 0, j11 = 0;
  for (int b = 0; b < 4; ++b) {
    for (int a = 0; a < 4; ++a) {
      const int k = 4 * b + a;
      const int64_t id = (iy + b) * s.nx + ix + a;
      const double wk = wy[b] * wx[a], dx = wy[b] * (dwx[a] / s.hx), dy = (dwy[b] / s.hy) * wx[a];
      const double cu = s.control[2 * id], cv = s.control[2 * id + 1];
      idx[k] = id;
      w[k] = wk;
      pu += wk * cu;
      pv += wk * cv;
      j00 += cu * dx;
      j01 += cu * dy;
      j10 += cv * dx;
      j11 += cv * dy;
    }
  }
  J[0] = j00 + s.fx;
  J[1] = j01;
  J[2] = j10;
  J[3] = j11 + s.fy;
  pix[0] = s.fx * q0 + s.cx + pu;
  pix[1] = s.fy * q1 + s.cy + pv;
  *inside = inx && iny;
}

/// Project one camera-frame point; dp_dP only when `jacobian`.
inline void project_point(const Central& s, const double* P, bool jacobian, PointProjection* out) {
  double Q[3] = {P[0], P[1], P[2]};
  if (s.frame) {
    const double* F = s.frame;
    for (int r = 0; r < 3; ++r) Q[r] = F[3 * r] * P[0] + F[3 * r + 1] * P[1] + F[3 * r + 2] * P[2];
  }
  const double nrm = std::sqrt(Q[0] * Q[0] + Q[1] * Q[1] + Q[2] * Q[2]);
  const double sum = nrm + Q[2];
  const bool ok = nrm > 0 && sum > 1e-9 * nrm;
  const double ss = ok ? sum : 1.0;
  const double q0 = Q[0] / ss, q1 = Q[1] / ss;
  double J[4];
  bool inside;
  warp(s, q0, q1, out->pix, J, out->idx, out->w, &inside);
  const double j00 = J[0], j01 = J[1], j10 = J[2], j11 = J[3];
  out->valid = ok && inside && (j00 * j11 - j01 * j10) > 0;
  if (!jacobian) return;
  // dq/dQ = [I_2 | 0] / ss - q ds^T / ss with ds = Q / |Q| + e_z
  const double ns = ok ? nrm : 1.0;
  const double ds[3] = {Q[0] / ns, Q[1] / ns, Q[2] / ns + 1.0};
  double dq[2][3];
  for (int c = 0; c < 3; ++c) {
    dq[0][c] = (c == 0 ? 1.0 / ss : 0.0) - q0 * ds[c] / ss;
    dq[1][c] = (c == 1 ? 1.0 / ss : 0.0) - q1 * ds[c] / ss;
  }
  double dpQ[2][3];
  for (int c = 0; c < 3; ++c) {
    dpQ[0][c] = j00 * dq[0][c] + j01 * dq[1][c];
    dpQ[1][c] = j10 * dq[0][c] + j11 * dq[1][c];
  }
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) {
      if (s.frame) {
        const double* F = s.frame;
        out->dp_dP[3 * r + c] = dpQ[r][0] * F[c] + dpQ[r][1] * F[3 + c] + dpQ[r][2] * F[6 + c];
      } else {
        out->dp_dP[3 * r + c] = dpQ[r][c];
      }
    }
}

/// The q of a pixel: Newton with backtracking on warp(q) = pixel (at most `iters` steps, each
/// step halved up to 29 times until the residual does not grow) from q (updated in place);
/// converged iff |warp(q) - pixel| <= 2e-13 (1 + max |pixel_k|). As raycam.models._newton.newton_2d.
inline bool warp_newton(const Central& s, const double* pixel, double* q, int iters = 60) {
  constexpr int kHalvings = 30;
  const double tol = 2e-13 * (1.0 + std::max(std::abs(pixel[0]), std::abs(pixel[1])));
  double pix[2], J[4], w[16], pn[2], Jn[4], zn[2];
  int64_t idx[16];
  bool inside;
  auto residual = [&](const double* z, double* F, double* Jz) {
    warp(s, z[0], z[1], F, Jz, idx, w, &inside);
    const double r0 = F[0] - pixel[0], r1 = F[1] - pixel[1];
    F[0] = r0;
    F[1] = r1;
    return std::sqrt(r0 * r0 + r1 * r1);
  };
  for (int it = 0; it < iters; ++it) {
    const double err = residual(q, pix, J);
    if (err <= tol) return true;
    const double det = J[0] * J[3] - J[1] * J[2];
    const bool good = std::abs(det) > 1e-300;
    const double st0 = good ? (J[3] * pix[0] - J[1] * pix[1]) / det : 0.0;
    const double st1 = good ? (J[0] * pix[1] - J[2] * pix[0]) / det : 0.0;
    double alpha = 1.0;
    for (int k = 0; k < kHalvings; ++k) {
      zn[0] = q[0] - alpha * st0;
      zn[1] = q[1] - alpha * st1;
      if (!(residual(zn, pn, Jn) > err)) break;
      alpha *= 0.5;
    }
    q[0] = zn[0];
    q[1] = zn[1];
    if (!(good && std::hypot(alpha * st0, alpha * st1) > 0)) break;
  }
  return residual(q, pix, J) <= tol;
}

/// The q of a pixel as SplineCentral._pixels_to_q: Newton from (pixel - c) / f, else from the
/// table start (tq, tp: m q values and their pixels) whose pixel is nearest; valid iff
/// converged, in the domain and det(d pixel / d q) > 0.
inline bool pixel_to_q(const Central& s, const double* pixel, const double* tq, const double* tp, int64_t m,
                       double* q) {
  if (!(std::isfinite(pixel[0]) && std::isfinite(pixel[1]))) {
    q[0] = q[1] = std::numeric_limits<double>::quiet_NaN();
    return false;
  }
  q[0] = (pixel[0] - s.cx) / s.fx;
  q[1] = (pixel[1] - s.cy) / s.fy;
  bool ok = warp_newton(s, pixel, q);
  if (!ok && m > 0) {
    int64_t best = 0;
    double bd = INFINITY;
    for (int64_t k = 0; k < m; ++k) {
      const double du = tp[2 * k] - pixel[0], dv = tp[2 * k + 1] - pixel[1], d2 = du * du + dv * dv;
      if (d2 < bd) {
        bd = d2;
        best = k;
      }
    }
    double q2[2] = {tq[2 * best], tq[2 * best + 1]};
    if (warp_newton(s, pixel, q2)) {
      q[0] = q2[0];
      q[1] = q2[1];
      ok = true;
    }
  }
  double pix[2], J[4], w[16];
  int64_t idx[16];
  bool inside;
  warp(s, q[0], q[1], pix, J, idx, w, &inside);
  return ok && inside && (J[0] * J[3] - J[1] * J[2]) > 0;
}

/// Loss rho(e2) and IRLS weight rho'(e2): 0 squared, 1 Huber, 2 Cauchy (scale c, pixels).
inline void loss_weight(double e2, int loss, double c, double* rho, double* weight) {
  if (loss == 0) {
    *rho = e2;
    *weight = 1.0;
  } else if (loss == 1) {
    const double e = std::sqrt(e2);
    if (e <= c) {
      *rho = e2;
      *weight = 1.0;
    } else {
      *rho = 2 * c * e - c * c;
      *weight = c / std::max(e, 1e-300);
    }
  } else {
    const double a = 1.0 + e2 / (c * c);
    *rho = c * c * std::log(a);
    *weight = 1.0 / a;
  }
}

/// Inputs of corner_blocks: n corners sorted by view (view[n] in [0, n_views)).
struct Corners {
  const double* points;  ///< (n,3) target points
  const double* pixels;  ///< (n,2) observed pixels
  const int64_t* view;   ///< (n,)
  int64_t n;
  const double* R;  ///< (n_views,3,3) cam_from_target
  const double* t;  ///< (n_views,3)
  int64_t n_views;
};

/// Outputs of corner_blocks (caller-allocated; the blocks only when jacobian, U/gk/W only when
/// intrinsics, and they must be zeroed by the caller).
struct Blocks {
  double cost = 0;   ///< sum of rho over projected corners + rho(1e6) per unprojectable one
  double* errors;    ///< (n,) Euclidean pixel error, +inf where not projectable
  double* U;         ///< (P,P)
  double* gk;        ///< (P,)
  double* W;         ///< (n_views,P,6)
  double* Vb;        ///< (n_views,6,6)
  double* gp;        ///< (n_views,6)
};

/// The pass over the corners every model's corner_blocks shares: for corner n of view j,
/// x_cam = R_j X_n + t_j, the model's `project(n, Xc, pix, &dp_dP) -> valid` (pix (2); dp_dP
/// row-major (2,3) d pixel / d x_cam, read only with `jacobian`), the residual, loss, error and
/// cost (rho(1e6) per corner that does not project, which adds nothing else), then with
/// `jacobian` the pose blocks and, with `intrinsics`, `model_rows(j, w, wr, Jp)`: the model's
/// own share of U, gk and W_j (w the IRLS weight, wr = w r, Jp the corner's pose rows).
/// Sets out->cost and out->errors.
template <class Project, class ModelRows>
void corner_pass(const Corners& c, int loss, double scale, bool jacobian, bool intrinsics, Blocks* out,
                 Project&& project, ModelRows&& model_rows) {
  double penalty, unused;
  loss_weight(1e6, loss, scale, &penalty, &unused);
  double cost = 0;
  int64_t n_bad = 0;
  for (int64_t n = 0; n < c.n; ++n) {
    const int64_t j = c.view[n];
    double RX[3], Xc[3], pix[2];
    const double* dp_dP = nullptr;
    detail::corner_in_camera(c.R + 9 * j, c.t + 3 * j, c.points + 3 * n, RX, Xc);
    const bool valid = project(n, Xc, pix, &dp_dP);
    const double r0 = pix[0] - c.pixels[2 * n], r1 = pix[1] - c.pixels[2 * n + 1];
    if (!(valid && std::isfinite(r0) && std::isfinite(r1))) {
      ++n_bad;
      out->errors[n] = INFINITY;
      continue;
    }
    const double e2 = r0 * r0 + r1 * r1;
    double rho, w;
    loss_weight(e2, loss, scale, &rho, &w);
    cost += rho;
    out->errors[n] = std::sqrt(e2);
    if (!jacobian) continue;
    double Jp[2][6];
    const double wr[2] = {w * r0, w * r1};
    detail::pose_blocks(RX, dp_dP, w, wr, Jp, out->Vb + 36 * j, out->gp + 6 * j);
    if (intrinsics) model_rows(j, w, wr, Jp);
  }
  out->cost = cost + penalty * static_cast<double>(n_bad);
}

/// Cost, errors and (optionally) the Gauss-Newton blocks of the corner bundle adjustment.
inline void corner_blocks(const Central& s, const Corners& c, int loss, double scale, bool jacobian,
                          bool intrinsics, Blocks* out) {
  const int64_t P = s.n_params(), nc = s.nx * s.ny;
  Eigen::MatrixXd A;
  if (jacobian && intrinsics) A.setZero(nc, nc);
  PointProjection pp;
  auto project = [&](int64_t, const double* Xc, double pix[2], const double** dp_dP) {
    project_point(s, Xc, jacobian, &pp);
    pix[0] = pp.pix[0];
    pix[1] = pp.pix[1];
    *dp_dP = pp.dp_dP;
    return pp.valid;
  };
  auto model_rows = [&](int64_t j, double w, const double wr[2], const double Jp[2][6]) {
    double* Wj = out->W + 6 * P * j;
    for (int i = 0; i < 16; ++i) {
      const int64_t id = pp.idx[i];
      const double wi = pp.w[i], ww = w * wi;
      out->gk[2 * id] += wi * wr[0];
      out->gk[2 * id + 1] += wi * wr[1];
      double* Wu = Wj + 6 * (2 * id);
      double* Wv = Wu + 6;
      for (int b = 0; b < 6; ++b) {
        Wu[b] += ww * Jp[0][b];
        Wv[b] += ww * Jp[1][b];
      }
      for (int k = 0; k < 16; ++k) A(id, pp.idx[k]) += ww * pp.w[k];
    }
  };
  corner_pass(c, loss, scale, jacobian, intrinsics, out, project, model_rows);
  if (!(jacobian && intrinsics)) return;
  for (int64_t a = 0; a < nc; ++a)
    for (int64_t b = 0; b < nc; ++b) {
      out->U[(2 * a) * P + 2 * b] = A(a, b);
      out->U[(2 * a + 1) * P + 2 * b + 1] = A(a, b);
    }
}

}  // namespace spline
}  // namespace raycam
