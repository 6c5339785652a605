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
struct Poly3 {
  static constexpr int kTerms[4] = {1, 4, 10, 20};  // monomials of degree <= d
  std::array<double, 20> c{};
  int deg = 0;

  // exponents (a, b, c) of monomial k, and the index of the product of monomials i and j
  static const std::array<std::array<int, 20>, 20>& product_table() {
    static const std::array<std::array<int, 20>, 20> tab = [] {
      std::array<std::array<int, 3>, 20> ex{};
      int k = 0;
      for (int d = 0; d <= 3; ++d)
        for (int a = d; a >= 0; --a)
          for (int b = d - a; b >= 0; --b) ex[k++] = {a, b, d - a - b};
      std::array<std::array<int, 20>, 20> t{};
      for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j) {
          t[i][j] = -1;
          for (int m = 0; m < 20; ++m)
            if (ex[m][0] == ex[i][0] + ex[j][0] && ex[m][1] == ex[i][1] + ex[j][1] &&
                ex[m][2] == ex[i][2] + ex[j][2])
              t[i][j] = m;
        }
      return t;
    }();
    return tab;
  }

  static Poly3 linear(double cx, double cy, double cz, double c1) {
    Poly3 p;
    p.c[0] = c1; p.c[1] = cx; p.c[2] = cy; p.c[3] = cz;
    p.deg = 1;
    return p;
  }
  Poly3 operator*(const Poly3& q) const {
    const auto& tab = product_table();
    Poly3 r;
    r.deg = deg + q.deg;  // callers keep it <= 3
    for (int i = 0; i < kTerms[deg]; ++i)
      for (int j = 0; j < kTerms[q.deg]; ++j) r.c[tab[i][j]] += c[i] * q.c[j];
    return r;
  }
  Poly3 operator+(const Poly3& q) const {
    Poly3 r;
    r.deg = std::max(deg, q.deg);
    for (int k = 0; k < 20; ++k) r.c[k] = c[k] + q.c[k];
    return r;
  }
  Poly3 operator-(const Poly3& q) const { return *this + q.scaled(-1.0); }
  Poly3 scaled(double s) const {
    Poly3 r = *this;
    for (double& v : r.c) v *= s;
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

}  // namespace raycam
