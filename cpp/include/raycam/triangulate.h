// SPDX-License-Identifier: BSD-3-Clause
// n-ray mid-point triangulation (seed section 5).
//
// For rays o_k + lambda_k d_k the point X minimising sum_k dist(X, ray_k)^2 solves
//     A X = b,   A = sum_k P_k,   b = sum_k P_k o_k,   P_k = I - d_k d_k^T / (d_k^T d_k),
// a 3x3 symmetric system (the seed's (3+n)x(3+n) system with the lambdas eliminated).
// Directions need not be unit length. The solve uses the adjugate (Cramer's rule), in
// coordinates centred on one origin of the point's rays, so that the rounding error scales
// with the rays' spread rather than with their distance from the world origin.
//
// Degeneracy: A is singular when all rays are parallel. The smallest eigenvalue of A is
// estimated as det(A) / (sum of the principal 2x2 minors of A), which is a lower bound that is
// tight when that eigenvalue is small; for two rays meeting at angle theta it is 1 - |cos theta|.
// A point is valid iff this estimate exceeds `min_eigenvalue`. Invalid points are NaN.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

namespace raycam {

// Problem found in the inputs: `index` is the first bad ray (-1 if none).
struct InputIssue {
  int64_t index = -1;
  int reason = 0;  // 1 = non-finite value, 2 = zero direction, 3 = track index out of range
};

namespace detail {

struct NormalEq {
  double a00 = 0, a01 = 0, a02 = 0, a11 = 0, a12 = 0, a22 = 0, b0 = 0, b1 = 0, b2 = 0;
  double c[3] = {0, 0, 0};  // the origin of the local frame (the first ray's origin)
  bool has_ref = false;

  // Adds one ray; returns 0 if fine, else the InputIssue reason.
  inline int add(const double* o_world, const double* d) {
    const double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    const double oo = o_world[0] + o_world[1] + o_world[2];
    if (!std::isfinite(dd + oo)) return 1;
    if (dd == 0.0) return 2;
    if (!has_ref) { c[0] = o_world[0]; c[1] = o_world[1]; c[2] = o_world[2]; has_ref = true; }
    const double o[3] = {o_world[0] - c[0], o_world[1] - c[1], o_world[2] - c[2]};
    const double s = 1.0 / dd;
    const double e0 = d[0] * s, e1 = d[1] * s, e2 = d[2] * s;
    a00 += 1.0 - d[0] * e0;
    a01 -= d[0] * e1;
    a02 -= d[0] * e2;
    a11 += 1.0 - d[1] * e1;
    a12 -= d[1] * e2;
    a22 += 1.0 - d[2] * e2;
    const double od = o[0] * e0 + o[1] * e1 + o[2] * e2;  // (o . d) / dd
    b0 += o[0] - d[0] * od;
    b1 += o[1] - d[1] * od;
    b2 += o[2] - d[2] * od;
    return 0;
  }

  // Writes X; returns whether the system is well conditioned.
  inline bool solve(double min_eigenvalue, double* X) const {
    const double c00 = a11 * a22 - a12 * a12;
    const double c01 = a02 * a12 - a01 * a22;
    const double c02 = a01 * a12 - a02 * a11;
    const double c11 = a00 * a22 - a02 * a02;
    const double c12 = a01 * a02 - a00 * a12;
    const double c22 = a00 * a11 - a01 * a01;
    const double det = a00 * c00 + a01 * c01 + a02 * c02;
    const double minors = c00 + c11 + c22;
    if (!(minors > 0.0) || !(det > min_eigenvalue * minors)) {
      X[0] = X[1] = X[2] = std::numeric_limits<double>::quiet_NaN();
      return false;
    }
    const double inv = 1.0 / det;
    X[0] = c[0] + (c00 * b0 + c01 * b1 + c02 * b2) * inv;
    X[1] = c[1] + (c01 * b0 + c11 * b1 + c12 * b2) * inv;
    X[2] = c[2] + (c02 * b0 + c12 * b1 + c22 * b2) * inv;
    return true;
  }
};

// Squared distance from X to the line through o with direction d: |v x d|^2 / |d|^2 with
// v = X - o (the cross product avoids the cancellation of |v|^2 - (v.d)^2 / |d|^2).
inline double ray_distance_sq(const double* X, const double* o, const double* d) {
  const double v0 = X[0] - o[0], v1 = X[1] - o[1], v2 = X[2] - o[2];
  const double c0 = v1 * d[2] - v2 * d[1], c1 = v2 * d[0] - v0 * d[2], c2 = v0 * d[1] - v1 * d[0];
  return (c0 * c0 + c1 * c1 + c2 * c2) / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

template <int K>
inline InputIssue dense_impl(const double* o, const double* d, int64_t n, int k_runtime,
                             double min_eigenvalue, double* X, bool* valid, double* rms) {
  const int k = K > 0 ? K : k_runtime;
  InputIssue issue;
  for (int64_t i = 0; i < n; ++i) {
    NormalEq eq;
    const double* oi = o + 3 * k * i;
    const double* di = d + 3 * k * i;
    int bad = 0;
    for (int j = 0; j < k; ++j) bad |= eq.add(oi + 3 * j, di + 3 * j);
    if (bad) {
      // Find the exact ray and reason only on the (rare) failure path.
      for (int j = 0; j < k; ++j) {
        NormalEq probe;
        const int r = probe.add(oi + 3 * j, di + 3 * j);
        if (r) return InputIssue{i * k + j, r};
      }
    }
    double* Xi = X + 3 * i;
    valid[i] = eq.solve(min_eigenvalue, Xi);
    if (rms) {
      if (!valid[i]) {
        rms[i] = std::numeric_limits<double>::quiet_NaN();
      } else {
        double s = 0.0;
        for (int j = 0; j < k; ++j) s += ray_distance_sq(Xi, oi + 3 * j, di + 3 * j);
        rms[i] = std::sqrt(s / k);
      }
    }
  }
  return issue;
}

// Two rays per point: the closed form of the mid-point of the common perpendicular (the same
// point as the normal equations, in about half the flops), centred on the first origin. The
// validity test is the normal equations' one written in c^2 = cos^2 of the angle:
// det(A) / minors(A) = 2 (1 - c^2) / (5 - c^2) for A = 2 I - u1 u1^T - u2 u2^T.
inline InputIssue dense_two(const double* o, const double* d, int64_t n, double min_eigenvalue,
                            double* X, bool* valid, double* rms) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int64_t i = 0; i < n; ++i) {
    const double* o1 = o + 6 * i;
    const double* o2 = o1 + 3;
    const double* d1 = d + 6 * i;
    const double* d2 = d1 + 3;
    const double a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2];
    const double c = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2];
    const double w0 = o1[0] - o2[0], w1 = o1[1] - o2[1], w2 = o1[2] - o2[2];
    if (!std::isfinite(a + c + o1[0] + o1[1] + o1[2] + w0 + w1 + w2) || a == 0.0 || c == 0.0) {
      for (int j = 0; j < 2; ++j) {  // the exact ray and reason, on the (rare) failure path
        NormalEq probe;
        const int r = probe.add(o + 6 * i + 3 * j, d + 6 * i + 3 * j);
        if (r) return InputIssue{2 * i + j, r};
      }
    }
    const double b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2];
    const double e = d1[0] * w0 + d1[1] * w1 + d1[2] * w2;
    const double f = d2[0] * w0 + d2[1] * w1 + d2[2] * w2;
    const double ac = a * c, den = ac - b * b;
    const double cs = b * b / ac;
    double* Xi = X + 3 * i;
    const bool ok = den > 0.0 && 2.0 * (1.0 - cs) > min_eigenvalue * (5.0 - cs);
    valid[i] = ok;
    if (!ok) {
      Xi[0] = Xi[1] = Xi[2] = nan;
      if (rms) rms[i] = nan;
      continue;
    }
    const double inv = 0.5 / den;
    const double s = (b * f - c * e) * inv, u = (a * f - b * e) * inv;  // half depths
    Xi[0] = o1[0] + s * d1[0] - 0.5 * w0 + u * d2[0];
    Xi[1] = o1[1] + s * d1[1] - 0.5 * w1 + u * d2[1];
    Xi[2] = o1[2] + s * d1[2] - 0.5 * w2 + u * d2[2];
    if (rms) rms[i] = std::sqrt(0.5 * (ray_distance_sq(Xi, o1, d1) + ray_distance_sq(Xi, o2, d2)));
  }
  return InputIssue{};
}

}  // namespace detail

// Dense form: origins and directions are (n, k, 3) row-major, k >= 2 rays per point.
// Outputs X (n, 3), valid (n), and optionally rms (n) = RMS ray-point distance (nullptr to skip).
inline InputIssue triangulate_midpoint(const double* origins, const double* directions, int64_t n,
                                       int k, double min_eigenvalue, double* X, bool* valid,
                                       double* rms) {
  switch (k) {
    case 2: return detail::dense_two(origins, directions, n, min_eigenvalue, X, valid, rms);
    case 3: return detail::dense_impl<3>(origins, directions, n, k, min_eigenvalue, X, valid, rms);
    case 4: return detail::dense_impl<4>(origins, directions, n, k, min_eigenvalue, X, valid, rms);
    case 5: return detail::dense_impl<5>(origins, directions, n, k, min_eigenvalue, X, valid, rms);
    default: return detail::dense_impl<0>(origins, directions, n, k, min_eigenvalue, X, valid, rms);
  }
}

// Ragged form: m rays (origins, directions (m, 3)), track[r] in [0, n) names the point of ray r.
// Points with fewer than 2 rays are invalid.
inline InputIssue triangulate_midpoint_tracks(const double* origins, const double* directions,
                                              const int64_t* track, int64_t m, int64_t n,
                                              double min_eigenvalue, double* X, bool* valid,
                                              double* rms) {
  // Accumulate the normal equations in X-sized scratch: 9 doubles + a count per point.
  struct Acc { detail::NormalEq eq; int64_t count = 0; };
  Acc* acc = new Acc[static_cast<size_t>(n)];
  for (int64_t r = 0; r < m; ++r) {
    const int64_t p = track[r];
    if (p < 0 || p >= n) { delete[] acc; return InputIssue{r, 3}; }
    const int bad = acc[p].eq.add(origins + 3 * r, directions + 3 * r);
    if (bad) { delete[] acc; return InputIssue{r, bad}; }
    ++acc[p].count;
  }
  for (int64_t i = 0; i < n; ++i) {
    if (acc[i].count < 2) {
      X[3 * i] = X[3 * i + 1] = X[3 * i + 2] = std::numeric_limits<double>::quiet_NaN();
      valid[i] = false;
    } else {
      valid[i] = acc[i].eq.solve(min_eigenvalue, X + 3 * i);
    }
  }
  if (rms) {
    for (int64_t i = 0; i < n; ++i) rms[i] = 0.0;
    for (int64_t r = 0; r < m; ++r) {
      const int64_t p = track[r];
      rms[p] += detail::ray_distance_sq(X + 3 * p, origins + 3 * r, directions + 3 * r);
    }
    for (int64_t i = 0; i < n; ++i)
      rms[i] = valid[i] ? std::sqrt(rms[i] / static_cast<double>(acc[i].count))
                        : std::numeric_limits<double>::quiet_NaN();
  }
  delete[] acc;
  return InputIssue{};
}

}  // namespace raycam
