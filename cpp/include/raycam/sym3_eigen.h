// SPDX-License-Identifier: BSD-3-Clause
// Batched eigen decomposition of symmetric 3x3 matrices: the largest eigenvalue and its unit
// eigenvector of each, as the per-pixel ray fits need (calib/ray_sums.py, calib/_common.py:
// the orthogonal-regression line of a pixel's points is the top eigenvector of their scatter).
//
// Each matrix is read from its lower triangle (as LAPACK's dsyevd with UPLO='L', which
// numpy.linalg.eigh calls) and decomposed by Eigen's iterative SelfAdjointEigenSolver
// (Householder tridiagonalisation + implicit symmetric QL), accurate to rounding like LAPACK,
// or by its closed form where the top eigenvalue is well separated (kDirectGap);
// the eigenvector's sign is whatever the solver gives (callers orient it). Matrices are
// independent, so the result does not depend on the thread count.
#pragma once

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdint>
#include <thread>
#include <vector>

namespace raycam {

// the closed form (Eigen's computeDirect) is used where the top eigenvalue exceeds the next by
// this fraction of the largest |eigenvalue|; the iterative solver elsewhere
constexpr double kDirectGap = 1e-2;

// S: n row-major 3x3 matrices; w: n largest eigenvalues; v: n x 3 unit eigenvectors.
// A matrix with a non-finite entry gives NaN.
inline void sym3_top_eigen(const double* S, int64_t n, double* w, double* v, int threads = 1) {
  auto run = [&](int64_t a, int64_t b) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    for (int64_t i = a; i < b; ++i) {
      const double* s = S + 9 * i;
      Eigen::Matrix3d A;
      bool finite = true;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c <= r; ++c) {
          const double x = s[3 * r + c];
          finite = finite && std::isfinite(x);
          A(r, c) = A(c, r) = x;
        }
      if (!finite) {
        w[i] = v[3 * i] = v[3 * i + 1] = v[3 * i + 2] = std::numeric_limits<double>::quiet_NaN();
        continue;
      }
      // the closed form first (a few times faster); where the top eigenvalue is not clearly
      // separated from the next (its eigenvector then loses accuracy), the iterative solver
      es.computeDirect(A, Eigen::ComputeEigenvectors);
      const Eigen::Vector3d& ev = es.eigenvalues();
      const double scale = std::max(std::abs(ev(0)), std::abs(ev(2)));
      if (!(ev(2) - ev(1) > kDirectGap * scale)) es.compute(A, Eigen::ComputeEigenvectors);
      w[i] = es.eigenvalues()(2);  // ascending
      const Eigen::Vector3d e = es.eigenvectors().col(2);
      v[3 * i] = e(0);
      v[3 * i + 1] = e(1);
      v[3 * i + 2] = e(2);
    }
  };
  const int64_t block = 1 << 14;
  const int64_t n_blocks = (n + block - 1) / block;
  const int t = static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(threads, n_blocks)));
  if (t == 1) {
    run(0, n);
    return;
  }
  std::vector<std::thread> pool;
  for (int k = 0; k < t; ++k)
    pool.emplace_back([&, k] {
      for (int64_t b = k; b < n_blocks; b += t) run(b * block, std::min(n, (b + 1) * block));
    });
  for (auto& th : pool) th.join();
}

}  // namespace raycam
