// SPDX-License-Identifier: BSD-3-Clause
// The minimal 5-point relative pose: see raycam/relpose_5pt.h. Out of line so that its Eigen
// decompositions compile in this file only (issue 14).
//
// The real eigenvalues of the 10 x 10 action matrix are the real roots of its characteristic
// polynomial: a Hessenberg reduction, the polynomial by cofactor expansion along the last
// column of each leading block, and its real roots isolated by a Sturm sequence and polished
// by bracketed Newton steps. This replaces a general (real Schur) eigensolver, which was most
// of the solver's time (issue 14: ~80 of ~150 us per call on the loaded machine), and all
// matrices are fixed-size (no allocation per call).
#include "raycam/relpose_5pt.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

// Stage timers for benchmarks/relpose_5pt_stages.cc only (compiled with RAYCAM_5PT_STAGES);
// in the module the macros expand to nothing.
#ifdef RAYCAM_5PT_STAGES
#include <chrono>
namespace raycam::stages5 {
inline std::array<double, 10> seconds{};
inline std::chrono::steady_clock::time_point last;
inline void mark(int k) {
  const auto now = std::chrono::steady_clock::now();
  if (k >= 0) seconds[static_cast<size_t>(k)] += std::chrono::duration<double>(now - last).count();
  last = std::chrono::steady_clock::now();
}
}  // namespace raycam::stages5
#define RC5_MARK(k) ::raycam::stages5::mark(k)
#else
#define RC5_MARK(k) ((void)0)
#endif

namespace raycam {
namespace {

constexpr int kDeg = 10;
using Poly = std::array<double, kDeg + 1>;  // ascending coefficients

// Fixed-size dense kernels of the solver, written out: at these sizes Eigen's QR and LU take
// their dynamic-block paths (issue 14, w-relpose3's profile of the 1 px, 70 % cell: the 6 x 5
// back-substitution QR, the 10 x 10 LU solve and the 9 x 9 Q were 36 % of a RANSAC
// iteration). The same algorithms as Eigen's (Householder with beta = -sign(a_kk) |a|,
// partial pivoting), so the results agree to rounding.

// Householder QR of the R x C matrix A (R > C) in place: on return A's upper triangle is R and
// column k below the diagonal, with v0[k], is reflector k's vector v (H_k = I - w v v^T with
// w[k] = 2 / |v|^2). False if a column is zero below its diagonal (rank deficient).
template <int R, int C>
bool householder_qr(double (&A)[R][C], double (&v0)[C], double (&w)[C]) {
  for (int k = 0; k < C; ++k) {
    double nrm2 = 0.0;
    for (int i = k; i < R; ++i) nrm2 += A[i][k] * A[i][k];
    if (!(nrm2 > 0.0)) return false;
    const double akk = A[k][k], alpha = akk >= 0.0 ? -std::sqrt(nrm2) : std::sqrt(nrm2);
    v0[k] = akk - alpha;
    w[k] = 2.0 / (-2.0 * alpha * v0[k]);  // |v|^2 = nrm2 - akk^2 + (akk - alpha)^2
    for (int j = k + 1; j < C; ++j) {
      double d = v0[k] * A[k][j];
      for (int i = k + 1; i < R; ++i) d += A[i][k] * A[i][j];
      const double f = d * w[k];
      A[k][j] -= f * v0[k];
      for (int i = k + 1; i < R; ++i) A[i][j] -= f * A[i][k];
    }
    A[k][k] = alpha;
  }
  return true;
}

// x <- H_k x for reflector k of householder_qr.
template <int R, int C>
void apply_reflector(const double (&A)[R][C], const double (&v0)[C], const double (&w)[C], int k, double (&x)[R]) {
  double d = v0[k] * x[k];
  for (int i = k + 1; i < R; ++i) d += A[i][k] * x[i];
  const double f = d * w[k];
  x[k] -= f * v0[k];
  for (int i = k + 1; i < R; ++i) x[i] -= f * A[i][k];
}

// The least-squares solution u of the R x C system A u = b (A, b overwritten); false if rank
// deficient or not finite.
template <int R, int C>
bool householder_lstsq(double (&A)[R][C], double (&b)[R], double (&u)[C]) {
  double v0[C], w[C];
  if (!householder_qr(A, v0, w)) return false;
  for (int k = 0; k < C; ++k) apply_reflector(A, v0, w, k, b);
  for (int k = C - 1; k >= 0; --k) {
    double r = b[k];
    for (int j = k + 1; j < C; ++j) r -= A[k][j] * u[j];
    u[k] = r / A[k][k];
    if (!std::isfinite(u[k])) return false;
  }
  return true;
}

// X = C^-1 B for 10 x 10 C and B (Gaussian elimination with partial pivoting on [C | B],
// multiplying by each pivot's reciprocal); false when |det C| <= 1e-300 (as PartialPivLU's
// determinant) or X is not finite.
bool lu_solve_10(const Eigen::Matrix<double, 10, 10>& Cm, const Eigen::Matrix<double, 10, 10>& Bm,
                 Eigen::Matrix<double, 10, 10>* X) {
  double a[10][20];
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) { a[i][j] = Cm(i, j); a[i][10 + j] = Bm(i, j); }
  double det = 1.0, inv[10];
  for (int k = 0; k < 10; ++k) {
    int p = k;
    for (int i = k + 1; i < 10; ++i)
      if (std::abs(a[i][k]) > std::abs(a[p][k])) p = i;
    if (p != k) {
      for (int j = k; j < 20; ++j) std::swap(a[k][j], a[p][j]);
      det = -det;
    }
    const double piv = a[k][k];
    det *= piv;
    if (piv == 0.0) return false;
    inv[k] = 1.0 / piv;
    for (int i = k + 1; i < 10; ++i) {
      const double l = a[i][k] * inv[k];
      for (int j = k + 1; j < 20; ++j) a[i][j] -= l * a[k][j];
    }
  }
  if (!(std::abs(det) > 1e-300)) return false;
  // back-substitution, all ten right-hand sides at once (rows of x are contiguous)
  double x[10][10];
  for (int k = 9; k >= 0; --k) {
    double r[10];
    for (int c = 0; c < 10; ++c) r[c] = a[k][10 + c];
    for (int j = k + 1; j < 10; ++j)
      for (int c = 0; c < 10; ++c) r[c] -= a[k][j] * x[j][c];
    for (int c = 0; c < 10; ++c) x[k][c] = r[c] * inv[k];
  }
  for (int i = 0; i < 10; ++i)
    for (int c = 0; c < 10; ++c) (*X)(i, c) = x[i][c];
  return X->allFinite();
}

double horner(const Poly& p, int deg, double x) {
  double v = p[static_cast<size_t>(deg)];
  for (int k = deg - 1; k >= 0; --k) v = v * x + p[static_cast<size_t>(k)];
  return v;
}

// det(H - l I) of an upper Hessenberg H: q_k (the leading k x k block) expanded along its last
// column, q_k = (h_kk - l) q_{k-1} + sum_{i<k} (-1)^(k-i) h_ik (h_{i+1,i} ... h_{k,k-1}) q_{i-1}.
Poly hessenberg_charpoly(const Eigen::Matrix<double, kDeg, kDeg>& H) {
  std::array<Poly, kDeg + 1> q{};
  q[0][0] = 1.0;
  for (int k = 1; k <= kDeg; ++k) {
    Poly& qk = q[static_cast<size_t>(k)];
    const Poly& prev = q[static_cast<size_t>(k - 1)];
    const double hkk = H(k - 1, k - 1);
    for (int j = 0; j < k; ++j) {
      qk[static_cast<size_t>(j)] += hkk * prev[static_cast<size_t>(j)];
      qk[static_cast<size_t>(j + 1)] -= prev[static_cast<size_t>(j)];
    }
    double prod = 1.0, sign = 1.0;
    for (int i = k - 1; i >= 1; --i) {
      prod *= H(i, i - 1);
      sign = -sign;
      const double f = sign * H(i - 1, k - 1) * prod;
      if (f == 0.0) continue;
      const Poly& qi = q[static_cast<size_t>(i - 1)];
      for (int j = 0; j < i; ++j) qk[static_cast<size_t>(j)] += f * qi[static_cast<size_t>(j)];
    }
  }
  return q[kDeg];
}

// Sturm sequence of p (degree kDeg): p, p', and the negated remainders, each scaled to a
// largest coefficient of 1 (a positive scale keeps the signs).
struct SturmChain {
  std::array<Poly, kDeg + 1> s{};
  std::array<int, kDeg + 1> deg{};
  int len = 0;

  explicit SturmChain(const Poly& p) {
    s[0] = p;
    deg[0] = kDeg;
    for (int j = 1; j <= kDeg; ++j) s[1][static_cast<size_t>(j - 1)] = j * p[static_cast<size_t>(j)];
    deg[1] = kDeg - 1;
    len = 2;
    normalise(0);
    normalise(1);
    while (len <= kDeg && deg[static_cast<size_t>(len - 1)] > 0) {
      Poly r = s[static_cast<size_t>(len - 2)];
      int dr = deg[static_cast<size_t>(len - 2)];
      const Poly& b = s[static_cast<size_t>(len - 1)];
      const int db = deg[static_cast<size_t>(len - 1)];
      for (; dr >= db; --dr) {  // r <- r - (r_dr / b_db) x^(dr - db) b
        const double f = r[static_cast<size_t>(dr)] / b[static_cast<size_t>(db)];
        for (int j = 0; j <= db; ++j) r[static_cast<size_t>(dr - db + j)] -= f * b[static_cast<size_t>(j)];
        r[static_cast<size_t>(dr)] = 0.0;
      }
      // drop leading coefficients that are cancellation noise
      double scale = 0.0;
      for (int j = 0; j <= db; ++j) scale = std::max(scale, std::abs(s[static_cast<size_t>(len - 2)][static_cast<size_t>(j)]));
      while (dr >= 0 && std::abs(r[static_cast<size_t>(dr)]) <= 1e-13 * scale) --dr;
      if (dr < 0) break;  // p has a multiple root: the chain ends at the gcd
      for (double& v : r) v = -v;
      s[static_cast<size_t>(len)] = r;
      deg[static_cast<size_t>(len)] = dr;
      normalise(len);
      ++len;
    }
  }
  void normalise(int k) {
    double m = 0.0;
    for (int j = 0; j <= deg[static_cast<size_t>(k)]; ++j) m = std::max(m, std::abs(s[static_cast<size_t>(k)][static_cast<size_t>(j)]));
    if (m > 0)
      for (double& v : s[static_cast<size_t>(k)]) v /= m;
  }
  // sign changes of the chain at x
  int changes(double x) const {
    int count = 0;
    double last = 0.0;
    for (int k = 0; k < len; ++k) {
      const double v = horner(s[static_cast<size_t>(k)], deg[static_cast<size_t>(k)], x);
      if (v == 0.0) continue;
      if (last != 0.0 && (v > 0) != (last > 0)) ++count;
      last = v;
    }
    return count;
  }
};

// p(x) and p'(x) (dp: p's derivative) by the same two Horner recurrences as horner(), fused in
// one loop so that the two dependency chains overlap (the same roundings).
void horner2(const Poly& p, const Poly& dp, double x, double* fx, double* dx) {
  double v = p[kDeg], d = dp[kDeg - 1];
  for (int k = kDeg - 1; k >= 1; --k) {
    v = v * x + p[static_cast<size_t>(k)];
    d = d * x + dp[static_cast<size_t>(k - 1)];
  }
  *fx = v * x + p[0];
  *dx = d;
}

// The root of p in (lo, hi), where the chain counts exactly one: Newton steps kept inside the
// bracket, bisection when a step leaves it or does not shrink below half the step before last.
double polish_root(const Poly& p, const Poly& dp, double lo, double hi) {
  double flo = horner(p, kDeg, lo);
  double x = 0.5 * (lo + hi);
  // the step before the last: far from the roots Newton on a degree-10 polynomial shrinks its
  // steps by ~10 % only; a step not below half of that one is replaced by a bisection
  double step_old = hi - lo, step = step_old;
  for (int it = 0; it < 100; ++it) {
    double fx, d;
    horner2(p, dp, x, &fx, &d);
    if (fx == 0.0) return x;
    if ((fx > 0) == (flo > 0)) { lo = x; flo = fx; } else { hi = x; }
    double xn = d != 0.0 ? x - fx / d : 0.5 * (lo + hi);
    if (!(xn > lo && xn < hi) || 2.0 * std::abs(xn - x) > std::abs(step_old)) xn = 0.5 * (lo + hi);
    step_old = step;
    step = xn - x;
    if (std::abs(xn - x) <= 4.0 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(x)) ||
        hi - lo <= 4.0 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(x)))
      return xn;
    // a Newton step of 1e-8 (relative) leaves the next one at the rounding level: take that
    // one unchecked and stop (the roots kept are polished on the constraints afterwards)
    if (d != 0.0 && std::abs(xn - x) <= 1e-8 * std::max(1.0, std::abs(x))) {
      double f2, d2;
      horner2(p, dp, xn, &f2, &d2);
      const double xf = d2 != 0.0 ? xn - f2 / d2 : xn;
      return xf > lo && xf < hi ? xf : xn;
    }
    x = xn;
  }
  return x;
}

// The distinct real roots of p (degree kDeg, leading coefficient non-zero), ascending.
int real_roots(const Poly& p, std::array<double, kDeg>* roots) {
  const double lead = p[kDeg];
  if (!(std::abs(lead) > 0) || !std::isfinite(lead)) return 0;
  // Fujiwara: every root within 2 max_k |a_(n-k) / a_n|^(1/k) (a_0 halved), much tighter than
  // Cauchy's 1 + max |a_k / a_n| when the coefficients are large: fewer bisections
  double bound = 0.0;
  for (int k = 1; k <= kDeg; ++k) {
    double a = std::abs(p[static_cast<size_t>(kDeg - k)] / lead);
    if (k == kDeg) a *= 0.5;
    if (a > 0) bound = std::max(bound, std::pow(a, 1.0 / k));
  }
  bound = 2.0 * (1.0 + 1e-6) * bound + 1e-300;  // a margin: the chain counts roots inside
  if (!std::isfinite(bound)) return 0;
  const SturmChain chain(p);
  Poly dp{};
  for (int j = 1; j <= kDeg; ++j) dp[static_cast<size_t>(j - 1)] = j * p[static_cast<size_t>(j)];
  struct Interval { double lo, hi; int clo, chi, depth; };
  std::array<Interval, 128> stack;
  int top = 0, count = 0;
  stack[top++] = {-bound, bound, chain.changes(-bound), chain.changes(bound), 0};
  while (top > 0) {
    const Interval iv = stack[--top];
    const int n = iv.clo - iv.chi;
    if (n <= 0) continue;
    if (n == 1) {
      (*roots)[static_cast<size_t>(count++)] = polish_root(p, dp, iv.lo, iv.hi);
      continue;
    }
    const double mid = 0.5 * (iv.lo + iv.hi);
    if (iv.depth >= 60 || top + 2 > static_cast<int>(stack.size())) {  // a cluster: one root for it
      (*roots)[static_cast<size_t>(count++)] = mid;
      continue;
    }
    const int cm = chain.changes(mid);
    stack[top++] = {mid, iv.hi, cm, iv.chi, iv.depth + 1};
    stack[top++] = {iv.lo, mid, iv.clo, cm, iv.depth + 1};
    if (count >= kDeg) break;
  }
  std::sort(roots->begin(), roots->begin() + count);
  return count;
}

// Diagonal similarity D^-1 A D with powers of two (Parlett & Reinsch) so that each row and
// column have comparable norms: the eigenvalues are unchanged and the characteristic
// polynomial of the balanced matrix is computed more accurately.
void balance(Eigen::Matrix<double, kDeg, kDeg>* A) {
  for (int sweep = 0; sweep < 10; ++sweep) {
    bool changed = false;
    for (int i = 0; i < kDeg; ++i) {
      double c = 0.0, r = 0.0;
      for (int j = 0; j < kDeg; ++j)
        if (j != i) { c += std::abs((*A)(j, i)); r += std::abs((*A)(i, j)); }
      if (c == 0.0 || r == 0.0) continue;
      double f = 1.0;
      const double total = c + r;
      while (c < r / 2.0) { c *= 2.0; r /= 2.0; f *= 2.0; }
      while (c > 2.0 * r) { c /= 2.0; r *= 2.0; f /= 2.0; }
      if (c + r < 0.95 * total) {
        A->row(i) /= f;
        A->col(i) *= f;
        changed = true;
      }
    }
    if (!changed) break;
  }
}

// Upper Hessenberg form of A in place by Householder similarities (the algorithm of Eigen's
// HessenbergDecomposition: reflector i zeroes column i below the subdiagonal, applied on the
// left to the trailing block and on the right to the trailing columns), written out for the
// fixed size and column by column; the reflectors are not kept (only H's entries on and above
// its subdiagonal are read afterwards).
void hessenberg_in_place(Eigen::Matrix<double, kDeg, kDeg>* Ap) {
  Eigen::Matrix<double, kDeg, kDeg>& A = *Ap;
  for (int i = 0; i + 2 < kDeg; ++i) {
    const double c0 = A(i + 1, i);
    double tail = 0.0;
    for (int r = i + 2; r < kDeg; ++r) tail += A(r, i) * A(r, i);
    if (tail <= std::numeric_limits<double>::min()) continue;  // already reduced: no reflector
    const double beta = c0 >= 0.0 ? -std::sqrt(c0 * c0 + tail) : std::sqrt(c0 * c0 + tail);
    const double tau = (beta - c0) / beta, inv = 1.0 / (c0 - beta);
    double ess[kDeg];  // the reflector's vector (1, ess[i+2..]) over rows/columns i+1..
    for (int r = i + 2; r < kDeg; ++r) { ess[r] = A(r, i) * inv; A(r, i) = 0.0; }
    A(i + 1, i) = beta;
    // left: rows i+1.. of columns i+1..
    for (int j = i + 1; j < kDeg; ++j) {
      double t = A(i + 1, j);
      for (int r = i + 2; r < kDeg; ++r) t += ess[r] * A(r, j);
      t *= tau;
      A(i + 1, j) -= t;
      for (int r = i + 2; r < kDeg; ++r) A(r, j) -= ess[r] * t;
    }
    // right: columns i+1.. of every row
    Eigen::Matrix<double, kDeg, 1> t = A.col(i + 1);
    for (int c = i + 2; c < kDeg; ++c) t += ess[c] * A.col(c);
    t *= tau;
    A.col(i + 1) -= t;
    for (int c = i + 2; c < kDeg; ++c) A.col(c) -= ess[c] * t;
  }
}

// Gauss-Newton steps on the ten cubic constraints M m(x, y, z) = 0 (m: the 20 monomials in
// Poly3's order) from a root (x, y, z) read off the action matrix: the root to nearly the
// working precision, whatever the accuracy of the eigenvalue.
void polish_xyz(const Eigen::Matrix<double, 10, 20>& M, double* x, double* y, double* z) {
  using Vec10 = Eigen::Matrix<double, 10, 1>;
  // M m(v): the 20 monomials of Poly3's order, written out, times M's columns
  auto residual = [&M](const Eigen::Vector3d& v) -> Vec10 {
    const double X = v(0), Y = v(1), Z = v(2);
    const double xx = X * X, xy = X * Y, xz = X * Z, yy = Y * Y, yz = Y * Z, zz = Z * Z;
    Eigen::Matrix<double, 20, 1> m;
    m << 1.0, X, Y, Z, xx, xy, xz, yy, yz, zz, xx * X, xx * Y, xx * Z, X * yy, xy * Z, X * zz, yy * Y, yy * Z,
        Y * zz, zz * Z;
    return M * m;
  };
  // the Jacobian M dm/dv: each column the sum over the ten monomials that contain its variable
  // (the other ten derivatives are zero)
  auto jacobian = [&M](const Eigen::Vector3d& v) -> Eigen::Matrix<double, 10, 3> {
    const double X = v(0), Y = v(1), Z = v(2);
    const double xx = X * X, xy = X * Y, xz = X * Z, yy = Y * Y, yz = Y * Z, zz = Z * Z;
    Eigen::Matrix<double, 10, 3> J;
    J.col(0) = M.col(1) + (2 * X) * M.col(4) + Y * M.col(5) + Z * M.col(6) + (3 * xx) * M.col(10) +
               (2 * xy) * M.col(11) + (2 * xz) * M.col(12) + yy * M.col(13) + yz * M.col(14) + zz * M.col(15);
    J.col(1) = M.col(2) + X * M.col(5) + (2 * Y) * M.col(7) + Z * M.col(8) + xx * M.col(11) +
               (2 * xy) * M.col(13) + xz * M.col(14) + (3 * yy) * M.col(16) + (2 * yz) * M.col(17) + zz * M.col(18);
    J.col(2) = M.col(3) + X * M.col(6) + Y * M.col(8) + (2 * Z) * M.col(9) + xx * M.col(12) + xy * M.col(14) +
               (2 * xz) * M.col(15) + yy * M.col(17) + (2 * yz) * M.col(18) + (3 * zz) * M.col(19);
    return J;
  };
  Eigen::Vector3d v(*x, *y, *z);
  Vec10 r = residual(v);
  double cost = r.squaredNorm();
  for (int it = 0; it < 3 && cost > 0; ++it) {
    const Eigen::Matrix<double, 10, 3> J = jacobian(v);
    const Eigen::Matrix3d JtJ = J.transpose() * J;
    const Eigen::Vector3d step = JtJ.ldlt().solve(-J.transpose() * r);
    if (!step.allFinite()) break;
    const Eigen::Vector3d vn = v + step;
    const Vec10 rn = residual(vn);
    if (!(rn.squaredNorm() < cost)) break;
    v = vn;
    r = rn;
    cost = rn.squaredNorm();
    // Gauss-Newton converges quadratically: after a step of 1e-9 the next one is at the
    // rounding level, so it is not taken (it cost a second Jacobian per root)
    if (step.norm() <= 1e-9 * (1.0 + v.norm())) break;
  }
  *x = v(0); *y = v(1); *z = v(2);
}

// The solver's state for one sample: the null-space basis Q (E = x X + y Y + z Z + W from its
// last four columns), the constraint matrix M, and per real root its (x, y, z) and essential.
struct Essentials5 {
  int count = 0;
  std::array<Eigen::Vector3d, 10> xyz;
  std::array<Eigen::Matrix3d, 10> E;  // unit Frobenius norm
  Eigen::Matrix<double, 10, 20> M;
  Eigen::Matrix<double, 9, 9> Q;

  Eigen::Matrix3d essential(const Eigen::Vector3d& v) const {
    Eigen::Matrix3d Ek;
    for (int e = 0; e < 9; ++e) Ek(e / 3, e % 3) = v(0) * Q(e, 5) + v(1) * Q(e, 6) + v(2) * Q(e, 7) + Q(e, 8);
    return Ek;
  }
  // root k polished (polish_xyz), as a unit essential; false if it did not stay finite
  bool polished(int k, Eigen::Matrix3d* Ek) const {
    Eigen::Vector3d v = xyz[static_cast<size_t>(k)];
    polish_xyz(M, &v(0), &v(1), &v(2));
    *Ek = essential(v);
    const double nrm = Ek->norm();
    if (!(nrm > 0) || !Ek->allFinite()) return false;
    *Ek /= nrm;
    return true;
  }
};

// Fills *S with the real roots, unpolished (the cheirality test of relpose_5pt needs no more;
// the roots it keeps are polished there).
void essentials_unpolished(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, Essentials5* S) {
  using P1 = detail::Poly3<1>;
  using P2 = detail::Poly3<2>;
  using P3 = detail::Poly3<3>;
  RC5_MARK(-1);
  S->count = 0;
  Eigen::Matrix<double, 10, 20>& M = S->M;  // (the polynomial part below fills it)
  // null space of the 5 x 9 system: the last 4 columns of Q in A^T = Q R
  double At[9][5], v0[5], w[5];
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) At[3 * j + i][k] = y2[k](j) * y1[k](i);
  if (!householder_qr(At, v0, w)) return;
  // columns 5..8 of Q = H_0 ... H_4 (the others are not used)
  for (int c = 5; c < 9; ++c) {
    double q[9] = {};
    q[c] = 1.0;
    for (int k = 4; k >= 0; --k) apply_reflector(At, v0, w, k, q);
    for (int e = 0; e < 9; ++e) S->Q(e, c) = q[e];
  }
  const Eigen::Matrix<double, 9, 9>& Q = S->Q;
  RC5_MARK(0);
  // E(x, y, z), row-major entries as linear polynomials
  std::array<P1, 9> E;
  for (int e = 0; e < 9; ++e) E[e] = P1::linear(Q(e, 5), Q(e, 6), Q(e, 7), Q(e, 8));
  auto at = [&](int r, int c) -> const P1& { return E[3 * r + c]; };
  std::array<P2, 9> EEt;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EEt[3 * r + c] = at(r, 0) * at(c, 0) + at(r, 1) * at(c, 1) + at(r, 2) * at(c, 2);
  const P2 tr = EEt[0] + EEt[4] + EEt[8];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const P3 p = (EEt[3 * r] * at(0, c) + EEt[3 * r + 1] * at(1, c) + EEt[3 * r + 2] * at(2, c)).scaled(2.0) -
                      tr * at(r, c);
      for (int k = 0; k < 20; ++k) M(3 * r + c, k) = p.c[k];
    }
  const P3 det = at(0, 0) * (at(1, 1) * at(2, 2) - at(1, 2) * at(2, 1)) -
                    at(0, 1) * (at(1, 0) * at(2, 2) - at(1, 2) * at(2, 0)) +
                    at(0, 2) * (at(1, 0) * at(2, 1) - at(1, 1) * at(2, 0));
  for (int k = 0; k < 20; ++k) M(9, k) = det.c[k];
  RC5_MARK(1);
  // eliminate the cubic monomials (columns 10..19): cubic = G b
  const Eigen::Matrix<double, 10, 10> C = M.rightCols<10>(), Bq = M.leftCols<10>();
  Eigen::Matrix<double, 10, 10> G;
  if (!lu_solve_10(C, Bq, &G)) return;
  G = -G;
  RC5_MARK(2);
  // action matrix of x on b = (1, x, y, z, x^2, xy, xz, y^2, yz, z^2):
  // x b = (x, x^2, xy, xz, x^3, x^2y, x^2z, xy^2, xyz, xz^2)
  Eigen::Matrix<double, 10, 10> A = Eigen::Matrix<double, 10, 10>::Zero();
  A(0, 1) = A(1, 4) = A(2, 5) = A(3, 6) = 1.0;
  A.bottomRows<6>() = G.topRows<6>();
  // its real eigenvalues: the real roots of the characteristic polynomial (see the top of
  // this file). For a real eigenvalue x the eigenvector is b = (1, x, y, z, x^2, xy, xz, y^2,
  // yz, z^2), and rows 4..9 of A b = x b are 6 linear equations in (y, z, y^2, yz, z^2)
  Eigen::Matrix<double, 10, 10> Ab = A;
  balance(&Ab);
  hessenberg_in_place(&Ab);
  const Eigen::Matrix<double, 10, 10>& H = Ab;
  RC5_MARK(3);
  const Poly cp = hessenberg_charpoly(H);
  RC5_MARK(4);
  std::array<double, kDeg> xs{};
  const int nx = real_roots(cp, &xs);
  RC5_MARK(5);
  double Sy[6][5], rhs[6], u[5];
  for (int k = 0; k < nx; ++k) {
    const double x = xs[static_cast<size_t>(k)];
    for (int r = 0; r < 6; ++r) {
      const auto g = G.row(r);
      Sy[r][0] = g(2) + g(5) * x; Sy[r][1] = g(3) + g(6) * x; Sy[r][2] = g(7); Sy[r][3] = g(8); Sy[r][4] = g(9);
      rhs[r] = -(g(0) + g(1) * x + g(4) * x * x);
    }
    rhs[0] += x * x * x;
    Sy[1][0] -= x * x; Sy[2][1] -= x * x; Sy[3][2] -= x; Sy[4][3] -= x; Sy[5][4] -= x;
    if (!householder_lstsq(Sy, rhs, u)) continue;
    const Eigen::Vector3d v(x, u[0], u[1]);
    const Eigen::Matrix3d Ek = S->essential(v);
    const double nrm = Ek.norm();
    if (!(nrm > 0) || !Ek.allFinite()) continue;
    S->xyz[static_cast<size_t>(S->count)] = v;
    S->E[static_cast<size_t>(S->count++)] = Ek / nrm;
  }
  RC5_MARK(6);
}

}  // namespace

int relpose_5pt_essentials(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2,
                           std::array<Eigen::Matrix3d, 10>* out) {
  Essentials5 S;
  essentials_unpolished(y1, y2, &S);
  int count = 0;
  for (int k = 0; k < S.count; ++k)
    if (S.polished(k, &(*out)[static_cast<size_t>(count)])) ++count;
  return count;
}

std::array<Pose, 4> decompose_exact_essential(const Eigen::Matrix3d& E0) {
  const Eigen::Matrix3d E = E0 * (std::sqrt(2.0) / E0.norm());
  const Eigen::Vector3d c01 = E.col(0).cross(E.col(1)), c02 = E.col(0).cross(E.col(2)), c12 = E.col(1).cross(E.col(2));
  Eigen::Vector3d t = c01;
  if (c02.squaredNorm() > t.squaredNorm()) t = c02;
  if (c12.squaredNorm() > t.squaredNorm()) t = c12;
  t.normalize();
  Eigen::Matrix3d cof;
  cof.col(0) = E.col(1).cross(E.col(2));
  cof.col(1) = E.col(2).cross(E.col(0));
  cof.col(2) = E.col(0).cross(E.col(1));
  const Eigen::Matrix3d tE = detail::hat(t) * E;
  const Eigen::Matrix3d Ra = cof - tE, Rb = cof + tE;
  return {Pose{Ra, t}, Pose{Ra, -t}, Pose{Rb, t}, Pose{Rb, -t}};
}

int relpose_5pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, std::array<Pose, 10>* out) {
  return relpose_5pt(y1, y2, out, nullptr, nullptr);
}

int relpose_5pt(const Eigen::Vector3d* y1, const Eigen::Vector3d* y2, std::array<Pose, 10>* out,
                Relpose5ptKeep keep, const void* ctx) {
  Essentials5 S;
  essentials_unpolished(y1, y2, &S);
  int count = 0;
  auto in_front = [&](const Pose& p, int k) {
    double s, u;
    return detail::closest_depths(p.t, p.R * y1[k], Eigen::Vector3d::Zero(), y2[k], &s, &u) && s > 0 && u > 0;
  };
  for (int e = 0; e < S.count; ++e) {
    const std::array<Pose, 4> cand = decompose_exact_essential(S.E[static_cast<size_t>(e)]);
    for (size_t j = 0; j < cand.size(); ++j) {
      if (!in_front(cand[j], 0)) continue;
      bool ok = true;
      for (int k = 1; k < 5 && ok; ++k) ok = in_front(cand[j], k);
      if (!ok || (keep != nullptr && !keep(cand[j], ctx))) break;
      RC5_MARK(7);
      // the root kept, polished: the same decomposition of the polished essential (unless
      // the polishing moved it so far that the first point is no longer in front)
      Pose q = cand[j];
      Eigen::Matrix3d Ep;
      if (S.polished(e, &Ep)) {
        const Pose qp = decompose_exact_essential(Ep)[j];
        if (qp.R.allFinite() && qp.t.allFinite() && in_front(qp, 0)) q = qp;
      }
      RC5_MARK(8);
      // a root left inexact gives a slightly non-orthogonal R: project it (the nearest
      // rotation, from the SVD) so that every candidate is a pose
      if (!((q.R * q.R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-12)) {
        const Eigen::JacobiSVD<Eigen::Matrix3d> svd(q.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
        Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
        D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
        q.R = svd.matrixU() * D * svd.matrixV().transpose();
        if (!q.R.allFinite()) break;
      }
      RC5_MARK(9);
      (*out)[count++] = q;
      break;
    }
  }
  RC5_MARK(7);
  return count;
}

}  // namespace raycam
