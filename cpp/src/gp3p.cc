// SPDX-License-Identifier: BSD-3-Clause
// gp3p: see raycam/gp3p.h for the equations and the elimination.
#include "raycam/gp3p.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace raycam {
namespace detail {
namespace {

constexpr int kMaxDeg = 8;

// Univariate polynomial sum_k c[k] x^k, degree <= 8.
struct Poly {
  double c[kMaxDeg + 1] = {0};
  int deg = 0;
};

// a b, degrees known at compile time (unrolled; the elimination has fixed shapes).
template <int DA, int DB>
inline Poly mul(const Poly& a, const Poly& b) {
  static_assert(DA + DB <= kMaxDeg, "degree");
  Poly r;
  r.deg = DA + DB;
  for (int i = 0; i <= DA; ++i)
    for (int j = 0; j <= DB; ++j) r.c[i + j] += a.c[i] * b.c[j];
  return r;
}

template <int D>
inline void axpy(double s, const Poly& x, Poly* y) {  // y += s x, deg x = D
  for (int i = 0; i <= D; ++i) y->c[i] += s * x.c[i];
  y->deg = std::max(y->deg, D);
}

inline double max_abs(const double* c, int deg) {
  double m = 0.0;
  for (int k = 0; k <= deg; ++k) m = std::max(m, std::abs(c[k]));
  return m;
}

// Sign changes of v[0..n-1], zeros skipped (the careful path).
inline int sign_changes_skipping_zeros(const double* v, int n) {
  int c = 0;
  double prev = 0.0;
  for (int i = 0; i < n; ++i) {
    if (v[i] == 0.0) continue;
    c += (prev != 0.0 && (v[i] > 0) != (prev > 0));
    prev = v[i];
  }
  return c;
}

inline uint64_t sign_bit(double x) {
  uint64_t u;
  std::memcpy(&u, &x, sizeof u);
  return u >> 63;
}

// Sturm sequence s_0 = c, s_1 = c', s_{i+1} = -rem(s_{i-1}, s_i), each member scaled to unit
// max coefficient. Kept as the quotients of the divisions: s_{i-1} = q_i s_i - m_{i+1} s_{i+1}
// (m_{i+1} > 0 the scale), so the sequence is evaluated bottom-up from its last two members in
// O(degree). Generically every q_i is linear and the last member a constant.
struct Sturm {
  double s[kMaxDeg + 1][kMaxDeg + 1];  // the members, s[i][k] x^k
  int deg[kMaxDeg + 1];
  double q[kMaxDeg + 1][kMaxDeg + 1];  // q[i]: the quotient of s_{i-1} by s_i, degree qdeg[i]
  int qdeg[kMaxDeg + 1];
  double m[kMaxDeg + 1];
  int len = 0;
  bool generic = true;  // degrees n, n - 1, ..., 0 (so every quotient linear)

  Sturm(const double* c, int n) {
    const double m0 = max_abs(c, n);
    for (int k = 0; k <= n; ++k) s[0][k] = c[k] / m0;
    deg[0] = n;
    for (int k = 1; k <= n; ++k) s[1][k - 1] = k * s[0][k];
    deg[1] = n - 1;
    m[1] = normalise(1);
    len = 2;
    while (deg[len - 1] > 0) {
      const double* a = s[len - 2];
      const double* b = s[len - 1];
      double* r = s[len];  // receives -rem(a, b)
      const int da = deg[len - 2], db = deg[len - 1];
      const double inv_lead = 1.0 / b[db];
      if (da == db + 1) {  // the generic case, a linear quotient q1 x + q0
        const double q1 = a[da] * inv_lead;
        const double q0 = (a[db] - q1 * b[db - 1]) * inv_lead;
        q[len - 1][0] = q0;
        q[len - 1][1] = q1;
        r[0] = q0 * b[0] - a[0];
        for (int j = 1; j < db; ++j) r[j] = q0 * b[j] + q1 * b[j - 1] - a[j];
      } else {
        double w[kMaxDeg + 1];
        std::copy(a, a + da + 1, w);
        for (int k = da; k >= db; --k) {
          const double qk = w[k] * inv_lead;
          q[len - 1][k - db] = qk;
          for (int j = 0; j <= db; ++j) w[k - db + j] -= qk * b[j];
        }
        for (int j = 0; j < db; ++j) r[j] = -w[j];
        generic = false;
      }
      qdeg[len - 1] = da - db;
      int dr = db - 1;
      while (dr >= 0 && std::abs(r[dr]) <= 1e-13) --dr;  // members have unit max coefficient
      if (dr < 0) break;  // exact gcd: a multiple root; the sequence ends here
      deg[len] = dr;
      m[len] = normalise(len);
      ++len;
    }
    generic &= len == n + 1;  // degrees n, n - 1, ..., 0: every member one below the last
  }

  double normalise(int i) {
    const double mi = max_abs(s[i], deg[i]);
    const double inv = 1.0 / mi;  // > 0: zero remainders are never kept
    for (int k = 0; k <= deg[i]; ++k) s[i][k] *= inv;
    return mi;
  }

  // Sign changes of the sequence at x; *f0 = s_0(x) as the recurrence gives it.
  int changes(double x, double* f0) const {
    if (generic) return len == kMaxDeg + 1 ? changes_generic(kMaxDeg + 1, x, f0)  // unrolled
                                           : changes_generic(len, x, f0);
    double v[kMaxDeg + 1];
    const int L = len;
    {
      for (int i = L - 2; i < L; ++i) {
        double y = s[i][deg[i]];
        for (int k = deg[i] - 1; k >= 0; --k) y = y * x + s[i][k];
        v[i] = y;
      }
      for (int i = L - 2; i >= 1; --i) {
        double y = q[i][qdeg[i]];
        for (int k = qdeg[i] - 1; k >= 0; --k) y = y * x + q[i][k];
        v[i - 1] = y * v[i] - m[i + 1] * v[i + 1];
      }
      if (v[L - 1] == 0.0) {  // x is a multiple root: the gcd (last member) vanishes too
        *f0 = v[0];
        return sign_changes_skipping_zeros(v, L);
      }
    }
    *f0 = v[0];
    // Sign bits: a zero v_i inside the sequence adds exactly one change, as it must, since the
    // recurrence then gives v_{i-1} = -m_{i+1} v_{i+1}; a zero v_0 (x a root) is skipped.
    int c = 0;
    for (int i = (v[0] == 0.0); i < L - 1; ++i)
      c += static_cast<int>(sign_bit(v[i]) ^ sign_bit(v[i + 1]));
    return c;
  }

  // The same for a generic sequence of length L (linear quotients, constant last member), the
  // recurrence and the sign count fused.
  inline int changes_generic(int L, double x, double* f0) const {
    double v1 = s[L - 1][0], v0 = s[L - 2][0] + s[L - 2][1] * x;  // v_{i+1}, v_i
    uint64_t c = sign_bit(v0) ^ sign_bit(v1);
    for (int i = L - 2; i >= 1; --i) {
      const double vn = (q[i][0] + q[i][1] * x) * v0 - m[i + 1] * v1;
      c += sign_bit(vn) ^ sign_bit(v0);
      v1 = v0;
      v0 = vn;
    }
    *f0 = v0;
    if (v0 == 0.0) c -= sign_bit(v0) ^ sign_bit(v1);  // x is a root: v_0 is skipped
    return static_cast<int>(c);
  }

  // Sign changes at +infinity (the leading coefficients of the members).
  int changes_at_infinity() const {
    double v[kMaxDeg + 1];
    for (int i = 0; i < len; ++i) v[i] = s[i][deg[i]];
    return sign_changes_skipping_zeros(v, len);
  }
};

// f and f' of the polynomial c (zero-padded to degree 8; dc = its derivative, degree 7) by
// Estrin's scheme: a shallower dependency chain than Horner's, which the Newton loop waits on.
inline double estrin8(const double* c, const double* dc, double x, double* df) {
  const double x2 = x * x, x4 = x2 * x2;
  *df = ((dc[0] + dc[1] * x) + (dc[2] + dc[3] * x) * x2) +
        ((dc[4] + dc[5] * x) + (dc[6] + dc[7] * x) * x2) * x4;
  return ((c[0] + c[1] * x) + (c[2] + c[3] * x) * x2) +
         ((c[4] + c[5] * x) + (c[6] + c[7] * x) * x2) * x4 + c[8] * (x4 * x4);
}

// The single root of c (padded to degree 8, dc its derivative) in (a, b], given the signs of
// f(a) and f(b) (fa, fb: opposite, or fb = 0, or fa = 0 when the root lies strictly inside):
// Newton with a bisection safeguard, started at the midpoint.
double polish_bracketed(const double* c, const double* dc, double a, double b, double fa,
                        double fb) {
  if (fb == 0.0) return b;
  const bool neg_left = fa != 0.0 ? fa < 0.0 : fb > 0.0;  // the sign of f left of the root
  double x = 0.5 * (a + b);
  for (int it = 0; it < 100; ++it) {
    double df;
    const double f = estrin8(c, dc, x, &df);
    if (f == 0.0) return x;
    if ((f < 0.0) == neg_left) a = x; else b = x;
    const double xn = x - f / df;  // NaN or inf when df = 0: fails the test below
    const double tol = 1e-9 * std::abs(x);
    if (xn >= a && xn <= b) {
      // Quadratic convergence: after a Newton step below 1e-9 |x| the new iterate is accurate
      // to ~1e-18 |x| (the depth Newton in gp3p finishes anyway). Tested before any bisection:
      // a converged iterate may sit on the bracket's end.
      if (std::abs(xn - x) <= tol) return xn;
      x = xn;
    } else {
      x = 0.5 * (a + b);  // bisection
      if (b - a <= 2.0 * tol) return x;
    }
  }
  return x;
}

}  // namespace

// Bound on the moduli of the roots of sum_k c[k] x^k (Fujiwara: 2 max_k |c_k/c_n|^(1/(n-k)),
// c_0 halved) or, with positive_only, on its positive roots (only the coefficients of sign
// opposite to c_n count). Rounded up to a power of two from the binary exponents (no pow), so
// within a factor 2 of the bound itself; 0 if there is no such root.
double root_bound(const double* c, int n, bool positive_only) {
  int e_max = std::numeric_limits<int>::min();
  for (int k = 0; k < n; ++k) {
    double r = c[k] / c[n];
    if (positive_only ? !(r < 0.0) : r == 0.0) continue;
    r = std::abs(r);
    if (k == 0 && !positive_only) r *= 0.5;
    int e;
    std::frexp(r, &e);  // r < 2^e
    const int m = n - k;
    const int q = e >= 0 ? (e + m - 1) / m : -((-e) / m);  // ceil(e / m)
    e_max = std::max(e_max, q);
  }
  if (e_max == std::numeric_limits<int>::min()) return 0.0;
  return std::ldexp(2.0, e_max);
}

int real_roots_sturm(const double* c_in, int n, double lo, double hi, double* roots,
                     double* near_double) {
  if (near_double) *near_double = std::numeric_limits<double>::quiet_NaN();
  const double m = max_abs(c_in, n);
  if (!(m > 0.0) || !std::isfinite(m)) return 0;
  while (n > 0 && std::abs(c_in[n]) <= 1e-14 * m) --n;
  if (n == 0) return 0;
  double c[kMaxDeg + 1] = {0}, dc[kMaxDeg] = {0};
  const double inv_m = 1.0 / m;
  for (int k = 0; k <= n; ++k) c[k] = c_in[k] * inv_m;
  for (int k = 1; k <= n; ++k) dc[k - 1] = k * c[k];
  // A finite hi from the caller is used as it is; otherwise Fujiwara's bound.
  const bool hi_is_bound = !std::isfinite(hi);
  if (hi_is_bound) hi = root_bound(c, n, lo >= 0.0) * (1.0 + 1e-12);
  lo = std::max(lo, -hi);
  if (!(lo < hi)) return 0;
  const Sturm st(c, n);
  // (a, b] with the sign counts va, vb and the values of c (from the sequence) at its ends.
  struct Interval { double a, b, fa, fb; int va, vb, depth; };
  Interval stack[64 * kMaxDeg];
  int top = 0, found = 0;
  Interval all{lo, hi, 0.0, 0.0, 0, 0, 0};
  all.va = st.changes(lo, &all.fa);
  if (hi_is_bound) {  // V(hi) = V(+inf) when hi bounds the roots; c has the sign of c_n there
    all.vb = st.changes_at_infinity();
    all.fb = c[n];
  } else {
    all.vb = st.changes(hi, &all.fb);
  }
  stack[top++] = all;
  while (top > 0 && found < kMaxDeg) {
    const Interval iv = stack[--top];
    const int k = iv.va - iv.vb;  // distinct roots in (a, b]
    if (k <= 0) continue;
    // One root and a sign change: polish. One root without (an even multiplicity, or a sign
    // lost to rounding next to an end): keep bisecting, like a cluster of roots.
    if (k == 1 && (iv.fa * iv.fb < 0.0 || iv.fb == 0.0 || iv.fa == 0.0)) {
      roots[found++] = polish_bracketed(c, dc, iv.a, iv.b, iv.fa, iv.fb);
      continue;
    }
    const double mid = 0.5 * (iv.a + iv.b);
    if (iv.depth >= 60 || iv.b - iv.a <= 1e-15 * std::max(1.0, std::abs(mid))) {
      roots[found++] = mid;  // a cluster below resolution: one root
      continue;
    }
    double fm;
    const int vm = st.changes(mid, &fm);
    if (top + 2 > 64 * kMaxDeg) break;
    stack[top++] = {mid, iv.b, fm, iv.fb, vm, iv.vb, iv.depth + 1};
    stack[top++] = {iv.a, mid, iv.fa, fm, iv.va, vm, iv.depth + 1};
  }
  // A tiny last remainder (the constant member's scale) says that the linear member before it is
  // nearly gcd(c, c'): its root is nearly a double root. Reported when no root was found there
  // (rounding turned the double root into a complex pair within ~1e-3 of the real axis).
  if (near_double && st.generic && st.len >= 3 && st.m[st.len - 1] < 1e-6) {
    const double* g = st.s[st.len - 2];
    const double x = -g[0] / g[1];
    bool seen = false;
    for (int i = 0; i < found; ++i)
      seen |= std::abs(roots[i] - x) <= 1e-6 * std::max(1.0, std::abs(x));
    if (x > lo && x <= hi && !seen) *near_double = x;
  }
  // Left halves are taken first, so the roots come out ascending (insertion sort for safety).
  for (int i = 1; i < found; ++i)
    for (int j = i; j > 0 && roots[j] < roots[j - 1]; --j) std::swap(roots[j], roots[j - 1]);
  return found;
}

}  // namespace detail

namespace {

// Orthonormal frame on a triangle: e1 along y1 -> y2, e3 normal to the triangle.
inline bool triangle_frame(const Eigen::Vector3d y[3], Eigen::Matrix3d* F) {
  const Eigen::Vector3d a = y[1] - y[0], b = y[2] - y[0];
  const Eigen::Vector3d n = a.cross(b);
  const double na = a.norm(), nn = n.norm();
  if (!(na > 0.0) || !(nn > 0.0)) return false;
  F->col(0) = a / na;
  F->col(2) = n / nn;
  F->col(1) = F->col(2).cross(F->col(0));
  return true;
}

// Newton on the six perpendicular residuals B_i^T (R X_i + t - o_i) = 0.
void polish_pose(const Eigen::Vector3d o[3], const Eigen::Vector3d d[3], const Eigen::Vector3d X[3],
                 Pose* pose) {
  Eigen::Vector3d b1[3], b2[3];
  for (int i = 0; i < 3; ++i) detail::tangent_basis(d[i], &b1[i], &b2[i]);
  auto residual = [&](const Pose& p, Eigen::Matrix<double, 6, 1>* r) {
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d v = p.R * X[i] + p.t - o[i];
      (*r)(2 * i) = b1[i].dot(v);
      (*r)(2 * i + 1) = b2[i].dot(v);
    }
    return r->squaredNorm();
  };
  Eigen::Matrix<double, 6, 1> r;
  double err = residual(*pose, &r);
  for (int it = 0; it < 3 && err > 0.0; ++it) {
    Eigen::Matrix<double, 6, 6> J;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d y = pose->R * X[i];
      // d(R X + t) = w x (R X) + dt
      J.block<1, 3>(2 * i, 0) = y.cross(b1[i]).transpose();
      J.block<1, 3>(2 * i, 3) = b1[i].transpose();
      J.block<1, 3>(2 * i + 1, 0) = y.cross(b2[i]).transpose();
      J.block<1, 3>(2 * i + 1, 3) = b2[i].transpose();
    }
    const Eigen::PartialPivLU<Eigen::Matrix<double, 6, 6>> lu(J);
    const Eigen::Matrix<double, 6, 1> step = -lu.solve(r);
    if (!step.allFinite()) return;
    Pose cand;
    cand.R = detail::so3_exp(step.head<3>()) * pose->R;
    cand.t = pose->t + step.tail<3>();
    Eigen::Matrix<double, 6, 1> rc;
    const double err_c = residual(cand, &rc);
    if (!(err_c < err)) return;
    *pose = cand; r = rc; err = err_c;
  }
}

// The octic F(l1) of the header. G = res_l3(e_13, e_23) = (q1 - q2)^2 + (p1 - p2)(p1 q2 - p2 q1),
// expanded as a sum of products f(l1) g(l2):
//   G = q1^2 + q2^2 + q1 (p2^2 - 2 q2) + p1^2 q2 - p1 q1 p2 - p1 p2 q2 = sum_k r_k(l1) l2^k,
// deg r_k = 4 - k; then reduced modulo e_12 from the top (l2^k = l2^(k-2) (l2^2 - e_12) leaves
// r_{k-1} -= p r_k, r_{k-2} -= q r_k) to G = A l2 + B, and F = B^2 - p A B + q A^2.
detail::Poly octic(const detail::Poly& p, const detail::Poly& q, const detail::Poly& p1,
                   const detail::Poly& q1, const double p2[2], const double q2[3]) {
  using detail::axpy;
  using detail::mul;
  using detail::Poly;
  const double q2q2[5] = {q2[0] * q2[0], 2 * q2[0] * q2[1], q2[1] * q2[1] + 2 * q2[0], 2 * q2[1], 1.0};
  const double w2[3] = {p2[0] * p2[0] - 2 * q2[0], 2 * p2[0] * p2[1] - 2 * q2[1], p2[1] * p2[1] - 2};
  const double p2q2[4] = {p2[0] * q2[0], p2[0] * q2[1] + p2[1] * q2[0], p2[0] + p2[1] * q2[1], p2[1]};
  const Poly q1q1 = mul<2, 2>(q1, q1), p1p1 = mul<1, 1>(p1, p1), p1q1 = mul<1, 2>(p1, q1);
  Poly r[5];
  for (int k = 0; k < 5; ++k) {
    r[k].deg = 4 - k;
    r[k].c[0] = q2q2[k];
  }
  for (int k = 0; k <= 2; ++k) {
    axpy<2>(w2[k], q1, &r[k]);
    axpy<2>(q2[k], p1p1, &r[k]);
  }
  for (int k = 0; k <= 1; ++k) axpy<3>(-p2[k], p1q1, &r[k]);
  for (int k = 0; k <= 3; ++k) axpy<1>(-p2q2[k], p1, &r[k]);
  axpy<4>(1.0, q1q1, &r[0]);
  // r_4 = 1
  axpy<1>(-1.0, p, &r[3]);
  axpy<2>(-1.0, q, &r[2]);
  axpy<2>(-1.0, mul<1, 1>(p, r[3]), &r[2]);
  axpy<3>(-1.0, mul<2, 1>(q, r[3]), &r[1]);
  axpy<3>(-1.0, mul<1, 2>(p, r[2]), &r[1]);
  axpy<4>(-1.0, mul<2, 2>(q, r[2]), &r[0]);
  const Poly& A = r[1];
  const Poly& B = r[0];
  Poly F = mul<4, 4>(B, B);
  axpy<8>(-1.0, mul<1, 7>(p, mul<3, 4>(A, B)), &F);
  axpy<8>(1.0, mul<2, 6>(q, mul<3, 3>(A, A)), &F);
  return F;
}

}  // namespace

int gp3p(const Eigen::Vector3d o_in[3], const Eigen::Vector3d d_in[3], const Eigen::Vector3d X[3],
         Pose out[8]) {
  Eigen::Vector3d d[3];
  for (int i = 0; i < 3; ++i) {
    const double nd = d_in[i].norm();
    if (!(nd > 0.0) || !std::isfinite(nd)) return 0;
    d[i] = d_in[i] / nd;
  }
  const double D12 = (X[0] - X[1]).squaredNorm(), D13 = (X[0] - X[2]).squaredNorm(),
               D23 = (X[1] - X[2]).squaredNorm();
  const double s2 = std::max({D12, D13, D23});
  if (!(s2 > 0.0) || !std::isfinite(s2)) return 0;
  // Collinear world points: the rotation about their line is free.
  if ((X[1] - X[0]).cross(X[2] - X[0]).squaredNorm() <= 1e-20 * s2 * s2) return 0;
  const double s = std::sqrt(s2), inv_s = 1.0 / s;
  const Eigen::Vector3d oc = (o_in[0] + o_in[1] + o_in[2]) / 3.0;
  Eigen::Vector3d o[3];
  for (int i = 0; i < 3; ++i) o[i] = (o_in[i] - oc) * inv_s;
  const Eigen::Vector3d o12 = o[0] - o[1], o13 = o[0] - o[2], o23 = o[1] - o[2];
  const double Dn[3] = {D12 / s2, D13 / s2, D23 / s2};
  const double e12 = o12.squaredNorm() - Dn[0], e13 = o13.squaredNorm() - Dn[1],
               e23 = o23.squaredNorm() - Dn[2];
  const double c12 = d[0].dot(d[1]), c13 = d[0].dot(d[2]), c23 = d[1].dot(d[2]);
  // e_23 = e23 + l2^2 + l3^2 + 2 g2 l2 - 2 g3 l3 - 2 c23 l2 l3
  const double g2 = d[1].dot(o23), g3 = d[2].dot(o23);

  // e_12 = l2^2 + p(l1) l2 + q(l1), e_13 = l3^2 + p1(l1) l3 + q1(l1),
  // e_23 = l3^2 + p2(l2) l3 + q2(l2).
  using detail::Poly;
  Poly p, q, p1, q1;
  p.deg = 1; p.c[0] = -2.0 * d[1].dot(o12); p.c[1] = -2.0 * c12;
  q.deg = 2; q.c[0] = e12; q.c[1] = 2.0 * d[0].dot(o12); q.c[2] = 1.0;
  p1.deg = 1; p1.c[0] = -2.0 * d[2].dot(o13); p1.c[1] = -2.0 * c13;
  q1.deg = 2; q1.c[0] = e13; q1.c[1] = 2.0 * d[0].dot(o13); q1.c[2] = 1.0;
  const double p2[2] = {-2.0 * g3, -2.0 * c23};
  const double q2[3] = {e23, 2.0 * g2, 1.0};
  const Poly F = octic(p, q, p1, q1, p2, q2);

  // Real solutions have P_1 = o_1 + l1 d_1 within sqrt(D_1j) of ray j, so
  // l1 |d_1 x d_j| <= sqrt(D_1j) + |o_1j x d_j| (j = 2, 3) bounds the roots worth isolating.
  double hi = std::numeric_limits<double>::infinity();
  const double sin12 = d[0].cross(d[1]).norm(), sin13 = d[0].cross(d[2]).norm();
  if (sin12 > 0.0) hi = std::min(hi, (std::sqrt(Dn[0]) + o12.cross(d[1]).norm()) / sin12);
  if (sin13 > 0.0) hi = std::min(hi, (std::sqrt(Dn[1]) + o13.cross(d[2]).norm()) / sin13);
  double roots[detail::kMaxDeg + 1], near_double;
  int nr = detail::real_roots_sturm(F.c, F.deg, 0.0, hi * (1.0 + 1e-6), roots, &near_double);
  const int n_simple = nr;  // roots[n_simple], if any, is a near-double root: checked harder
  if (std::isfinite(near_double)) roots[nr++] = near_double;

  Eigen::Matrix3d FX = Eigen::Matrix3d::Identity();
  if (!triangle_frame(X, &FX)) return 0;
  const Eigen::Vector3d Xc = (X[0] + X[1] + X[2]) / 3.0;
  auto quad_roots = [](double b, double c, double* x) {  // x^2 + b x + c = 0 (real parts)
    const double disc = std::max(0.25 * b * b - c, 0.0);
    const double h = -0.5 * b - std::copysign(std::sqrt(disc), b);
    x[0] = h;
    x[1] = (h != 0.0) ? c / h : 0.0;
  };
  int count = 0;
  for (int k = 0; k < nr; ++k) {
    double l[3] = {roots[k], 0.0, 0.0};
    double l2s[2], l3s[2];
    quad_roots(p.c[0] + p.c[1] * l[0], q.c[0] + l[0] * (q.c[1] + l[0]), l2s);
    quad_roots(p1.c[0] + p1.c[1] * l[0], q1.c[0] + l[0] * (q1.c[1] + l[0]), l3s);
    double best = std::numeric_limits<double>::infinity();
    for (double a : l2s)
      for (double b : l3s) {
        const double e =
            std::abs(e23 + a * (a + 2.0 * g2) + b * (b - 2.0 * g3) - 2.0 * c23 * a * b);
        if (e < best) { best = e; l[1] = a; l[2] = b; }
      }
    // Depths are accurate to ~1e-8 here even next to a double root; clearly negative ones stay so.
    if (!(best < 1e-4) || l[1] < -1e-6 || l[2] < -1e-6) continue;
    // Newton on the three distance equations e_ij(l) = 0 (polishes the octic's root too). The
    // Jacobian is 2 [a1 b1 0; a2 0 c2; 0 b3 c3]; solved by Cramer's rule. A step that raises
    // the residual above its rounding level is undone: next to a double root (a singular
    // Jacobian) a step from rounding-level residuals would throw the depths away.
    bool converged = false;
    double prev_l[3] = {l[0], l[1], l[2]}, prev_r = std::numeric_limits<double>::infinity();
    for (int it = 0; it < 3 && !converged; ++it) {
      const Eigen::Vector3d v12 = o12 + l[0] * d[0] - l[1] * d[1];
      const Eigen::Vector3d v13 = o13 + l[0] * d[0] - l[2] * d[2];
      const Eigen::Vector3d v23 = o23 + l[1] * d[1] - l[2] * d[2];
      const double r1 = 0.5 * (v12.squaredNorm() - Dn[0]), r2 = 0.5 * (v13.squaredNorm() - Dn[1]),
                   r3 = 0.5 * (v23.squaredNorm() - Dn[2]);
      const double rmax = std::max({std::abs(r1), std::abs(r2), std::abs(r3)});
      converged = rmax <= 0.5e-16;  // lengths are normalised to ~1
      if (converged) break;
      if (!(rmax <= 4.0 * prev_r + 1e-15)) {
        std::copy(prev_l, prev_l + 3, l);
        break;
      }
      std::copy(l, l + 3, prev_l);
      prev_r = rmax;
      const double a1 = d[0].dot(v12), b1 = -d[1].dot(v12), a2 = d[0].dot(v13),
                   c2 = -d[2].dot(v13), b3 = d[1].dot(v23), c3 = -d[2].dot(v23);
      const double det = -(a1 * c2 * b3 + b1 * a2 * c3);
      if (!(std::abs(det) > 1e-300)) break;
      const double inv = 1.0 / det;
      const double s1 = (b1 * (c2 * r3 - c3 * r2) - c2 * b3 * r1) * inv;
      const double s2n = (a1 * (c3 * r2 - c2 * r3) - a2 * c3 * r1) * inv;
      const double s3 = (a2 * (b3 * r1 - b1 * r3) - a1 * b3 * r2) * inv;
      if (!std::isfinite(s1 + s2n + s3)) break;
      l[0] -= s1; l[1] -= s2n; l[2] -= s3;
      converged = std::max({std::abs(s1), std::abs(s2n), std::abs(s3)}) <=
                  1e-15 * (std::abs(l[0]) + std::abs(l[1]) + std::abs(l[2]));
    }
    if (!(l[0] > 0.0 && l[1] > 0.0 && l[2] > 0.0)) continue;
    if (k == n_simple) {  // a near-double root must solve the distance equations, not nearly
      const double r1 = (o12 + l[0] * d[0] - l[1] * d[1]).squaredNorm() - Dn[0],
                   r2 = (o13 + l[0] * d[0] - l[2] * d[2]).squaredNorm() - Dn[1],
                   r3 = (o23 + l[1] * d[1] - l[2] * d[2]).squaredNorm() - Dn[2];
      if (!(std::max({std::abs(r1), std::abs(r2), std::abs(r3)}) <= 1e-12)) continue;
    }
    Eigen::Vector3d Pc[3];
    for (int i = 0; i < 3; ++i) Pc[i] = o_in[i] + (l[i] * s) * d[i];
    Eigen::Matrix3d FP;
    if (!triangle_frame(Pc, &FP)) continue;
    Pose& pose = out[count];
    pose.R = FP * FX.transpose();
    pose.t = (Pc[0] + Pc[1] + Pc[2]) / 3.0 - pose.R * Xc;
    // With the distance equations met the triangles are congruent and the frames map X_i onto
    // P_i exactly. Otherwise Newton on the six perpendicular residuals if any is left.
    if (!converged) {
      double res2 = 0.0;
      for (int i = 0; i < 3; ++i)
        res2 = std::max(res2, (pose.R * X[i] + pose.t - o_in[i]).cross(d[i]).squaredNorm());
      if (res2 > 1e-26 * s2) polish_pose(o_in, d, X, &pose);
    }
    bool dup = false;
    for (int j = 0; j < count; ++j)
      dup |= (out[j].R - pose.R).cwiseAbs().maxCoeff() < 1e-9 &&
             (out[j].t - pose.t).cwiseAbs().maxCoeff() < 1e-9 * s;
    count += !dup;
  }
  return count;
}

int gp3p(const Eigen::Vector3d o[3], const Eigen::Vector3d d[3], const Eigen::Vector3d X[3],
         std::vector<Pose>* out) {
  Pose sols[8];
  const int k = gp3p(o, d, X, sols);
  out->assign(sols, sols + k);
  return k;
}

void gp3p_batch(const double* origins, const double* directions, const double* points, int64_t n,
                double* R, double* t, int64_t* count) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Pose sols[8];
  for (int64_t i = 0; i < n; ++i) {
    Eigen::Vector3d o[3], d[3], X[3];
    for (int j = 0; j < 3; ++j) {
      o[j] = Eigen::Map<const Eigen::Vector3d>(origins + 9 * i + 3 * j);
      d[j] = Eigen::Map<const Eigen::Vector3d>(directions + 9 * i + 3 * j);
      X[j] = Eigen::Map<const Eigen::Vector3d>(points + 9 * i + 3 * j);
    }
    const int k = gp3p(o, d, X, sols);
    count[i] = k;
    double* Ri = R + 72 * i;
    double* ti = t + 24 * i;
    Eigen::Map<Eigen::Matrix<double, 72, 1>>(Ri).setConstant(nan);
    Eigen::Map<Eigen::Matrix<double, 24, 1>>(ti).setConstant(nan);
    for (int j = 0; j < k; ++j) {
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(Ri + 9 * j) = sols[j].R;
      Eigen::Map<Eigen::Vector3d>(ti + 3 * j) = sols[j].t;
    }
  }
}

}  // namespace raycam
