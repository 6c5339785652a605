// SPDX-License-Identifier: BSD-3-Clause
// gp3p: generalized three-point absolute pose (seed section 4.1).
//
// Given three rays (origins o_i, directions d_i, in the camera/rig frame) and the three world
// points X_i they see, finds every rigid cam_from_world = (R, t) with
//     o_i + lambda_i d_i = R X_i + t,   lambda_i > 0,   i = 1, 2, 3.
// Central P3P is the special case o_1 = o_2 = o_3 (at most 4 solutions in front of the camera);
// a generic triple has up to 8.
//
// Elimination (our own, in the seed's depth formulation). With d_i unit and o_ij = o_i - o_j,
// the pose is eliminated by the three pairwise distances D_ij = |X_i - X_j|:
//     e_ij(l_i, l_j) = |o_ij + l_i d_i - l_j d_j|^2 - D_ij^2 = 0,
// each monic in either of its two depths. Writing e_13 = l3^2 + p1(l1) l3 + q1(l1) and
// e_23 = l3^2 + p2(l2) l3 + q2(l2), the resultant in l3 of two monic quadratics is
//     G(l1, l2) = (q1 - q2)^2 + (p1 - p2)(p1 q2 - p2 q1)        (total degree 4).
// Reducing G modulo e_12 = l2^2 + p(l1) l2 + q(l1) leaves G = A(l1) l2 + B(l1), and the
// resultant in l2 of e_12 with that line is the univariate octic
//     F(l1) = B^2 - p A B + q A^2                                (degree <= 8 = 2 * 4, Bezout).
// Roots and depths:
//  - Only l1 in the range where real solutions can exist is searched: P_1 must lie within D_1j
//    of line j, so l1 |d_1 x d_j| <= D_1j + |o_1j x d_j| (j = 2, 3) bounds it from above.
//  - Real roots of F in (0, that bound] are isolated with a Sturm sequence, kept as the
//    quotients of its divisions (s_{i-1} = q_i s_i - m_{i+1} s_{i+1}) and so evaluated bottom-up
//    in O(8) operations, and polished by Newton with a bisection safeguard.
//  - Double roots: where rounding turned a double root of F into a complex pair next to the
//    real axis, the Sturm chain's last remainder is tiny and the root of its linear member
//    (nearly gcd(F, F')) is tried too, kept only if it solves the distance equations.
//  - l2 and l3 are the roots of e_12 and e_13 that satisfy e_23 best; then Newton on the three
//    distance equations (a sparse 3x3 Jacobian, Cramer's rule), a step being undone if it raises
//    the residual above its rounding level (the Jacobian is singular at a double root).
// The pose maps the world triangle X_i onto the camera-frame triangle P_i = o_i + l_i d_i
// (orthonormal frames built on both triangles), exact when the distance equations hold; when
// the depth Newton did not converge, Newton steps on the six perpendicular residuals
// B_i^T (R X_i + t - o_i) (B_i: an orthonormal basis of d_i's normal plane), the original
// equations with the depths eliminated. Fixed-size storage only: no allocation per problem.
//
// Conditioning: origins are centred and all lengths divided by the largest D_ij before the
// elimination. No step divides by the spread of the origins, so near-central triples are as
// well conditioned as central ones.
//
// Preconditions: directions non-zero (not necessarily unit), inputs finite.
// Degeneracies (0 solutions are returned): collinear or coincident world points (a rotation
// about their line is free), an identically vanishing octic. A true pose at a double root of F
// (two solutions merging) is found to ~sqrt(machine epsilon), as its conditioning allows.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <vector>

#include "raycam/pose.h"
#include "raycam/so3.h"

namespace raycam {

// o, d, X: three 3-vectors each. Writes the solutions to out[0..k) and returns k (0..8).
int gp3p(const Eigen::Vector3d o[3], const Eigen::Vector3d d[3], const Eigen::Vector3d X[3],
         Pose out[8]);
// The same into a vector (cleared first).
int gp3p(const Eigen::Vector3d o[3], const Eigen::Vector3d d[3], const Eigen::Vector3d X[3],
         std::vector<Pose>* out);

// Batched form over n problems stored row-major: origins, directions, points (n, 3, 3).
// Outputs R (n, 8, 3, 3), t (n, 8, 3) (NaN beyond the count) and count (n).
void gp3p_batch(const double* origins, const double* directions, const double* points, int64_t n,
                double* R, double* t, int64_t* count);

namespace detail {
// Unit vectors b1, b2 spanning the plane orthogonal to the unit vector d (b1 x b2 = d).
inline void tangent_basis(const Eigen::Vector3d& d, Eigen::Vector3d* b1, Eigen::Vector3d* b2) {
  const Eigen::Vector3d h = std::abs(d.x()) < 0.6 ? Eigen::Vector3d::UnitX()
                            : std::abs(d.y()) < 0.6 ? Eigen::Vector3d::UnitY()
                                                    : Eigen::Vector3d::UnitZ();
  *b1 = d.cross(h).normalized();
  *b2 = d.cross(*b1);
}

// Real roots of the polynomial sum_k c[k] x^k (degree <= 8) in (lo, hi], ascending (a multiple
// root once); returns their number. Sturm-sequence isolation + safeguarded Newton. Exposed for
// testing (raycam._core._real_roots).
// near_double (optional): set to a point of (lo, hi] where c nearly has a double root but no
// root was found (rounding made it a complex pair close to the real axis), else NaN.
int real_roots_sturm(const double* c, int degree, double lo, double hi, double* roots,
                     double* near_double = nullptr);
// Upper bound on the moduli of the roots (Fujiwara), or on the positive roots only.
double root_bound(const double* c, int degree, bool positive_only);
}  // namespace detail

}  // namespace raycam
