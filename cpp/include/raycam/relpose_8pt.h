// SPDX-License-Identifier: BSD-3-Clause
// Linear 8-point essential matrix on bearings of two central cameras, and its decomposition.
//
// With bearings y1, y2 from the centres (y2 ~ R y1 + t), the epipolar constraint reads
//     y2^T E y1 = 0,   E = [t]x R,
// one linear equation in the 9 entries of E per correspondence (Longuet-Higgins 1981; the
// linear 8-point method, Hartley & Zisserman 2000, sec. 11.1). E is projected onto the
// essential manifold (singular values (1,1,0)) and decomposed into the four (R, t/|t|)
// candidates; cheirality (positive depths on both rays) picks one.
//
// The scale of t is not observable from central cameras: the result has |t| = 1.
// Preconditions: n >= 8 bearings, unit length. Degenerate: fewer than 8 independent
// equations (e.g. points on a critical surface), pure rotation (t = 0: E = 0).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <cstdint>

#include "raycam/eigen_instances.h"
#include "raycam/pose.h"

namespace raycam {

namespace detail {

// Right singular vectors (columns of V) and singular values (descending) of a tall A, via a
// Householder QR first so that the SVD runs on a small square matrix (accurate and cheap).
// The QR is the dynamic-size SmallQR (raycam/eigen_instances.h: Eigen's Householder QR
// without its blocked branches) whatever Cols is (the rows are dynamic anyway, and the QR
// copies A in both cases): every fixed-size instantiation of Eigen's Householder QR costs tens
// of seconds of -O3 compile time (issue 14), and this way the whole library shares one; the
// SVD of the square R factor is likewise the dynamic-size JacobiSVD, but for Cols = 18.
template <int Cols>
void tall_svd(const Eigen::Matrix<double, Eigen::Dynamic, Cols>& A,
              Eigen::Matrix<double, Cols, 1>* sv, Eigen::Matrix<double, Cols, Cols>* V);

// Depths (s, u) of the closest points of the lines p + s a and q + u b (unit a, b); false if
// the lines are parallel.
inline bool closest_depths(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                           const Eigen::Vector3d& q, const Eigen::Vector3d& b, double* s, double* u) {
  const Eigen::Vector3d w = p - q;
  const double c = a.dot(b), den = 1.0 - c * c;
  if (!(den > 1e-14)) return false;
  const double bw = b.dot(w), aw = a.dot(w);
  *s = (c * bw - aw) / den;
  *u = (bw - c * aw) / den;
  return true;
}

}  // namespace detail

// Four (R, t) candidates with E ~ [t]x R, |t| = 1 (Hartley & Zisserman, result 9.19).
std::array<Pose, 4> decompose_essential(const Eigen::Matrix3d& E);

// Number of correspondences with positive depth on both rays for cam2_from_cam1 = p, with
// ray i: c1 + s y1_i (frame 1) and c2 + u y2_i (frame 2).
inline int64_t count_in_front(const Pose& p, const Eigen::Vector3d* o1, const Eigen::Vector3d* y1,
                              const Eigen::Vector3d* o2, const Eigen::Vector3d* y2, int64_t n) {
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) {
    double s, u;
    if (detail::closest_depths(p.R * o1[i] + p.t, p.R * y1[i], o2[i], y2[i], &s, &u) && s > 0 && u > 0)
      ++count;
  }
  return count;
}

// The linear 8-point method on unit bearings y1, y2 (n >= 8) of cameras centred at c1 (frame
// 1) and c2 (frame 2). Returns cam2_from_cam1 with the centres one unit apart:
// t = c2 - R c1 + b, |b| = 1. *in_front receives the cheirality count of the chosen candidate.
Pose relpose_8pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, int64_t n,
                 const Eigen::Vector3d& c1, const Eigen::Vector3d& c2, int64_t* in_front);

}  // namespace raycam
