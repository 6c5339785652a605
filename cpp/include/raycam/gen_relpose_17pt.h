// SPDX-License-Identifier: BSD-3-Clause
// Linear 17-point generalized relative pose (Pless 2003; seed section 4.2), with the
// degenerate ray geometries detected and reduced instead of answered wrongly.
//
// Output: cam2_from_cam1 = (R, t), x2 = R x1 + t, such that each ray pair meets:
//     R (o1 + l1 d1) + t = o2 + l2 d2.
// In Plücker [d, m] (m = o x d) this is the generalized epipolar constraint (GEC)
//     L2^T [[E, R], [R, 0]] L1 = d2^T E d1 + d2^T R m1 + m2^T R d1 = 0,   E = [t]x R,
// linear in the 18 entries of (E, R): A x = 0 with A (n x 18), x = [vec E; vec R] (row-major).
// The generic method takes the null vector of A (n >= 17), reads R off the R block (projected
// to SO(3); its mean singular value fixes the scale and its determinant the sign of x) and t
// from E R^T = [t]x (least squares: the skew part).
//
// Degeneracies (the null space of A grows; measured values in docs/relative_pose.md):
//  * Lines meeting all rays of one side form a linear space of dimension p (null space of
//    the n x 6 matrix with rows [m_i, d_i]): p = 0 generic, 1 axial, >= 3 central. For
//    a1, a2 meeting all rays of side 1, 2, the vector (E, R) = (d_a2 m_a1^T + m_a2 d_a1^T,
//    d_a2 d_a1^T) satisfies every GEC, so null(A) gains p1 * p2 dimensions.
//  * "Locally central" pairs (Li, Hartley & Kim, CVPR 2008): both rays of a pair pass through
//    the same point in their own frames (each match inside one camera of a rig), i.e. the
//    reciprocal product d1.m2 + d2.m1 vanishes; then (E, R) = (0, I) is in null(A).
// Handling: both sides central -> 8-point essential matrix on bearings (scale unobservable,
// |baseline| = 1); locally central (not axial) -> E block is parasite-free: decompose it, pick
// R by fitting the R block to alpha R + beta I, then t by least squares on the GEC with R
// fixed (linear in t); axial side (p = 1, not locally central) -> the R block restricted to
// the plane orthogonal to the axis is parasite-free and gives R (two candidates, cheirality
// decides), then t as before. With R fixed the GEC reads t . (R d1 x d2) = -(d2.R m1 +
// m2.R d1); the scale of t is observable iff [A_t | b] has a one-dimensional null space.
// Any other combination (e.g. locally central axial rigs, two-line cameras on both sides) is
// reported as unobservable, without a pose.
//
// All computations run in a normalised frame (common shift and scale of all origins), so the
// tolerances below are relative.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "raycam/pose.h"
#include "raycam/relpose_8pt.h"
#include "raycam/so3.h"

namespace raycam {

enum class RelDegeneracy : int {
  none = 0,             // generic rays: the 17-point method applies
  central = 1,          // both sides central: essential matrix, scale unobservable
  locally_central = 2,  // every pair inside one camera: reduced problem
  axial = 3,            // an axial side (rig of 2 cameras, axial + central): reduced problem
  unobservable = 4,     // a degeneracy without a reduction here: no pose
};

struct RelposeTolerances {
  double side_nullity = 1e-9;    // sv_j / sv_max of the [m d] matrix counted as zero
  double locally_central = 1e-9;  // |d1.m2 + d2.m1| (normalised) counted as zero
  double null_space = 1e-8;       // sv_j / sv_max of A counted as zero (reported only)
  double scale = 1e-7;            // sv ratio below which the scale of t is unobservable
};

// The lines meeting all rays of one side.
struct SideGeometry {
  int nullity = 0;                 // p: 0 generic, 1 axial, 2 two lines, >= 3 central
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // least-squares point (central sides)
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();    // unit axis direction (axial sides)
  Eigen::Matrix<double, 6, 1> sv = Eigen::Matrix<double, 6, 1>::Zero();  // descending
};

// The normalised frame of a set of origins: x' = (x - shift) / scale with shift their centroid
// and scale their RMS distance from it. Coincident origins (one central camera at one place:
// the RMS distance at rounding level) keep the unit, since dividing by rounding noise would
// scramble them. The one home of the normalisation: prepare_relpose_data and the scale's
// covariance (relative_pose.h) use it. origin1(k), origin2(k), k < pairs: the two origins of
// pair k.
struct OriginFrame {
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();
  double scale = 1.0;
  bool coincident = false;  // no metric unit: scale kept at 1
};

template <class Origin1, class Origin2>
OriginFrame origin_frame(int64_t pairs, Origin1&& origin1, Origin2&& origin2) {
  OriginFrame f;
  const double m = static_cast<double>(std::max<int64_t>(2 * pairs, 1));
  for (int64_t k = 0; k < pairs; ++k) f.shift += origin1(k) + origin2(k);
  f.shift /= m;
  double ss = 0.0;
  for (int64_t k = 0; k < pairs; ++k) ss += (origin1(k) - f.shift).squaredNorm() + (origin2(k) - f.shift).squaredNorm();
  const double s = std::sqrt(ss / m);
  f.coincident = !(s > 1e-9 * (1.0 + f.shift.norm()));
  f.scale = f.coincident ? 1.0 : s;
  return f;
}

// Ray pairs in the normalised frame x' = (x - shift) / scale (same for both sides).
struct RelposeData {
  std::vector<Eigen::Vector3d> o1, d1, m1, o2, d2, m2;
  std::vector<char> local;  // pair is locally central
  // Squared per-ray error scales k^2 of the robust estimator's error (relative_pose.h): ray i
  // of side 1 has angular noise k1_i times the reference one. Empty: all 1 (plain angle).
  std::vector<double> k1sq, k2sq;
  // Per-ray direction covariances (relative_pose.h, "Sampson"): cov1[i] in frame 1, cov2[i] in
  // frame 2, symmetric, in squared reference radians (k^2 I is the scale k). Empty: that side's
  // k1sq / k2sq. The normalisation moves origins only, so they hold in the normalised frame.
  std::vector<Eigen::Matrix3d> cov1, cov2;
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();
  double scale = 1.0;
  SideGeometry side1, side2;
  RelposeTolerances tol;
  int64_t size() const { return static_cast<int64_t>(o1.size()); }

  // pose in the normalised frame <-> original frame: t = s t' + c - R c.
  Pose to_original(const Pose& p) const { return Pose{p.R, scale * p.t + shift - p.R * shift}; }
  Pose to_normalised(const Pose& p) const { return Pose{p.R, (p.t - shift + p.R * shift) / scale}; }
};

struct Relpose17Result {
  bool success = false;
  Pose pose;                      // cam2_from_cam1, original frame
  bool scale_observable = false;
  RelDegeneracy degeneracy = RelDegeneracy::none;
  int null_dim = -1;              // measured dim null(A) (-1 if not measured, n < 18)
  int expected_null_dim = 1;      // 1 + p1 p2 (+1 locally central); 9 + 1 when central
  Eigen::Matrix<double, 18, 1> sv = Eigen::Matrix<double, 18, 1>::Zero();  // of A, descending
};

namespace detail {

SideGeometry side_geometry(const std::vector<Eigen::Vector3d>& o,
                           const std::vector<Eigen::Vector3d>& d,
                           const std::vector<Eigen::Vector3d>& m, double tol);

inline Eigen::Matrix3d block(const Eigen::Matrix<double, 18, 1>& x, int which) {
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(x.data() + 9 * which);
}

// One GEC row: coefficients of vec E (d2 d1^T) and vec R (d2 m1^T + m2 d1^T), row-major.
inline void gec_row(const RelposeData& D, int64_t i, double* row) {
  const Eigen::Vector3d &d1 = D.d1[i], &m1 = D.m1[i], &d2 = D.d2[i], &m2 = D.m2[i];
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) {
      row[3 * j + k] = d2(j) * d1(k);
      row[9 + 3 * j + k] = d2(j) * m1(k) + m2(j) * d1(k);
    }
}

// t with R fixed: t . (R d1 x d2) = -(d2.R m1 + m2.R d1). Returns the GEC residual RMS.
double solve_translation(const RelposeData& D, const int64_t* idx, int64_t n,
                         const Eigen::Matrix3d& R, Eigen::Vector3d* t, bool* observable);

// R from an R block B = g R + v a^T (a unit): B b = g R b for b orthogonal to a. Two
// candidates (the sign of g is unknown): R and R rotated by pi about a.
void rotations_from_axial_block(const Eigen::Matrix3d& B, const Eigen::Vector3d& a,
                                Eigen::Matrix3d out[2]);

}  // namespace detail

// Normalises the rays (shift to the centroid of all origins, scale to unit RMS distance) and
// classifies both sides and every pair. o*, d*: n x 3 row-major; directions any non-zero length.
RelposeData prepare_relpose_data(const double* o1, const double* d1, const double* o2,
                                 const double* d2, int64_t n,
                                 const RelposeTolerances& tol = RelposeTolerances());

// Which reduction a set of pairs needs (from the side geometry and the pairs' locality).
RelDegeneracy relpose_degeneracy(const RelposeData& D, const int64_t* idx, int64_t n);

// Minimum number of pairs the solver needs for a degeneracy class.
inline int relpose_min_pairs(RelDegeneracy g) { return g == RelDegeneracy::central ? 8 : 17; }

// The linear solver on the pairs idx[0..n) of D (all pairs if idx is null). measure: compute
// the singular values of A and its null-space dimension (n >= 18) for the report.
Relpose17Result gen_relpose_17pt(const RelposeData& D, const int64_t* idx, int64_t n,
                                 bool measure = true);

}  // namespace raycam
