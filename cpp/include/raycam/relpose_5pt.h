// SPDX-License-Identifier: BSD-3-Clause
// Minimal 5-point relative pose of two central cameras (essential matrix), in the style of
// Nistér 2004 and Stewénius, Engels & Nistér 2006 (Gröbner basis / action matrix).
//
// With unit bearings y1, y2 (y2 ~ R y1 + t) each pair gives y2^T E y1 = 0, E = [t]x R. Five
// pairs leave a 4-dimensional null space: E = x X + y Y + z Z + W. E is essential iff
//     det(E) = 0   and   2 E E^T E - trace(E E^T) E = 0,
// ten cubic equations in (x, y, z), i.e. a 10 x 20 coefficient matrix over the monomials of
// degree <= 3. Generically its 10 x 10 block of cubic monomials is invertible: eliminating it
// expresses every cubic monomial in the basis b = (1, x, y, z, x^2, xy, xz, y^2, yz, z^2), the
// standard monomials of the (grevlex) Gröbner basis, with 10 solutions. Multiplication by x
// maps b into cubic monomials that contain x and basis monomials, so it is a 10 x 10 action
// matrix A with A b = x b at every solution: its real eigenvalues are the x of the real
// solutions, (y, z) follow linearly. The polynomial products use a small helper (Poly3).
//
// Bearings are lines through the centre: any direction on the sphere works (wide FOV, behind
// the image plane). Cheirality (positive depth along both bearings) picks (R, t) out of each
// essential's four decompositions. Output: up to 10 essentials; poses with |t| = 1.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdint>
#include <vector>

#include "raycam/pose.h"
#include "raycam/relpose_8pt.h"
#include "raycam/so3.h"

namespace raycam {
namespace detail {

// Polynomials in (x, y, z) of degree <= 3, coefficients on the monomials in graded order:
// 1 | x y z | x^2 xy xz y^2 yz z^2 | x^3 x^2y x^2z xy^2 xyz xz^2 y^3 y^2z yz^2 z^3.
// The degree is a template parameter, so that a product's loops have constant bounds and
// constant indices (the product table is computed at compile time): the compiler unrolls them
// into the explicit expansion.
constexpr int kPoly3Terms[4] = {1, 4, 10, 20};  // monomials of degree <= d

struct Poly3Table {
  int idx[20][20];  // index of the product of monomials i and j (-1: degree > 3)
  constexpr Poly3Table() : idx() {
    int ex[20][3] = {};
    int k = 0;
    for (int d = 0; d <= 3; ++d)
      for (int a = d; a >= 0; --a)
        for (int b = d - a; b >= 0; --b) {
          ex[k][0] = a; ex[k][1] = b; ex[k][2] = d - a - b;
          ++k;
        }
    for (int i = 0; i < 20; ++i)
      for (int j = 0; j < 20; ++j) {
        idx[i][j] = -1;
        for (int m = 0; m < 20; ++m)
          if (ex[m][0] == ex[i][0] + ex[j][0] && ex[m][1] == ex[i][1] + ex[j][1] &&
              ex[m][2] == ex[i][2] + ex[j][2])
            idx[i][j] = m;
      }
  }
};
inline constexpr Poly3Table kPoly3Table{};

template <int D>
struct Poly3 {
  static_assert(D >= 0 && D <= 3, "Poly3: degree 0 to 3");
  std::array<double, 20> c{};

  static Poly3 linear(double cx, double cy, double cz, double c1) {
    Poly3 p;
    p.c[0] = c1; p.c[1] = cx; p.c[2] = cy; p.c[3] = cz;
    return p;
  }
  template <int E>
  Poly3<D + E> operator*(const Poly3<E>& q) const {
    Poly3<D + E> r;
    for (int i = 0; i < kPoly3Terms[D]; ++i)
      for (int j = 0; j < kPoly3Terms[E]; ++j) r.c[kPoly3Table.idx[i][j]] += c[i] * q.c[j];
    return r;
  }
  template <int E>
  Poly3<(D > E ? D : E)> operator+(const Poly3<E>& q) const {
    Poly3<(D > E ? D : E)> r;
    for (int k = 0; k < kPoly3Terms[(D > E ? D : E)]; ++k) r.c[k] = c[k] + q.c[k];
    return r;
  }
  template <int E>
  Poly3<(D > E ? D : E)> operator-(const Poly3<E>& q) const {
    Poly3<(D > E ? D : E)> r;
    for (int k = 0; k < kPoly3Terms[(D > E ? D : E)]; ++k) r.c[k] = c[k] - q.c[k];
    return r;
  }
  Poly3 scaled(double s) const {
    Poly3 r = *this;
    for (int k = 0; k < kPoly3Terms[D]; ++k) r.c[k] *= s;
    return r;
  }
};

}  // namespace detail

// The essential matrices (up to 10, unit Frobenius norm) of five bearing pairs y1[k], y2[k]
// (unit length). Returns their number; none for degenerate samples.
int relpose_5pt_essentials(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2,
                           std::array<Eigen::Matrix3d, 10>* out);

// The four (R, t) with E ~ [t]x R, |t| = 1, of an exact essential matrix (singular values
// (s, s, 0), as the 5-point solver returns) without an SVD: t spans the left null space of E
// (the largest cross product of two columns), and with E scaled to E = [t]x R, cof(E) = t t^T R
// and [t]x E = (t t^T - I) R give R = cof(E) - [t]x E; the twisted pair (t -> -t) has
// cof(E) + [t]x E. (For a noisy E, e.g. from 8 pairs, decompose_essential projects first.)
std::array<Pose, 4> decompose_exact_essential(const Eigen::Matrix3d& E0);

// The poses (R, t with |t| = 1, cam2_from_cam1 of centred cameras) of five bearing pairs:
// each essential's decomposition with all five points in front of both cameras (the first
// pair's cheirality picks the candidate, the other four confirm). Returns their number (<= 10).
int relpose_5pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, std::array<Pose, 10>* out);

// The same, but a candidate is polished and returned only if keep(its unpolished pose, ctx) holds:
// a RANSAC pre-test (e.g. the scale pair of the 5 + 1 sampler, which rejects ~98 % of the
// candidates) then saves their polishing, a fifth of the solver's time (issue 14). The poses
// returned are those relpose_5pt returns, minus the rejected ones.
using Relpose5ptKeep = bool (*)(const Pose& unpolished, const void* ctx);
int relpose_5pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, std::array<Pose, 10>* out,
                Relpose5ptKeep keep, const void* ctx);

}  // namespace raycam
