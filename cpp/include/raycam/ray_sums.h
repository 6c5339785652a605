// SPDX-License-Identifier: BSD-3-Clause
// Per-pixel running moment sums of posed points (calib/ray_sums.py, RaySums.add): one image's
// observed points are mapped to the reference frame by its pose and added to each pixel's
// count, first and second moments in one pass (NumPy needed a gather and a scatter of every
// (3,3) block: ~70 ms per 1 MP image against a few here).
#pragma once

#include <cstdint>

namespace raycam {

// For every pixel i with V[i]: x = R P[i] + t (R row-major); non-central (central == false) a
// pixel's first point becomes its shift c[i]; y = x - c[i]; n[i] += 1, s1[i] += y,
// s2[i] += y y^T (row-major 3x3), dirty[i] = true. Arrays: P, c, s1 (N,3); s2 (N,3,3); n, V,
// dirty (N,).
inline void ray_sums_add(const double* P, const bool* V, int64_t N, const double* R, const double* t,
                         bool central, int64_t* n, double* c, double* s1, double* s2, bool* dirty) {
  for (int64_t i = 0; i < N; ++i) {
    if (!V[i]) continue;
    const double* p = P + 3 * i;
    double x[3], y[3];
    for (int a = 0; a < 3; ++a) x[a] = R[3 * a] * p[0] + R[3 * a + 1] * p[1] + R[3 * a + 2] * p[2] + t[a];
    double* ci = c + 3 * i;
    if (!central && n[i] == 0)
      for (int a = 0; a < 3; ++a) ci[a] = x[a];
    for (int a = 0; a < 3; ++a) y[a] = x[a] - ci[a];
    n[i] += 1;
    double* m1 = s1 + 3 * i;
    double* m2 = s2 + 9 * i;
    for (int a = 0; a < 3; ++a) {
      m1[a] += y[a];
      for (int b = 0; b < 3; ++b) m2[3 * a + b] += y[a] * y[b];
    }
    dirty[i] = true;
  }
}

}  // namespace raycam
