// SPDX-License-Identifier: BSD-3-Clause
// Ray-point bundle adjustment for generic (ray-based) calibration (seed section 3.3,
// calibration_math.md section 6).
//
// Minimises, over the rays and the calibration-object poses 1..n-1 (pose 0 is the gauge and
// stays fixed),
//     F = 1/2 sum_ij rho(|e_ij|^2),   e_ij = (I - D_i D_i^T) (R_j P_ij + t_j - C_i),
// the seed's cost E = sum |C_i + lambda_ij D_i - R_j P_ij - t_j|^2 with lambda_ij eliminated in
// closed form (lambda* = D_i^T v_ij). rho is the identity, Huber or Cauchy (scale k):
//     Huber   rho(s) = s                     (s <= k^2),  2 k sqrt(s) - k^2  otherwise
//     Cauchy  rho(s) = k^2 log(1 + s / k^2)
// and is handled by iteratively re-weighted least squares (weights rho'(s), no rho'' term).
//
// Models: non-central (each ray a line {C_i + lambda D_i}, |D_i| = 1, C_i . D_i = 0: 4 DOF) or
// central (every ray through the common centre O: C_i = O, 2 DOF per ray + 3 for O).
// Residuals are the 2-vectors r_ij = B_i^T v_ij (|r_ij| = |e_ij|), B_i (3x2) an orthonormal
// basis of D_i^perp. Local updates (section 6.2):
//     R_j <- exp([dw_j]x) R_j,  t_j <- t_j + dt_j,  D_i <- (D_i + B_i dd_i) / |.|,
//     C_i <- C_i + B_i dc_i, then C_i <- C_i - (C_i . D_i) D_i,  O <- O + dO.
// With X = R_j P + t_j, v = X - C, s = D^T v the Jacobians of r at the current point are
//     dr/ddw = -B^T [R_j P]x,  dr/ddt = B^T,  dr/ddd = -s I_2,  dr/ddc = -I_2,  dr/dO = -B^T,
// (the B-frame projection of section 6.3; it drops a term D (v^T B) of the size of the
// residual, so the gradient is exact and J^T J is a Gauss-Newton matrix.)
//
// Solver: Levenberg-Marquardt with Marquardt scaling (H + mu diag(H)); each step eliminates the
// per-ray blocks V_i by the Schur complement
//     S = U - sum_i W_i^T V_i^-1 W_i,   S dg = -g_g + sum_i W_i^T V_i^-1 g_i,
//     d_i = -V_i^-1 (g_i + W_i dg),
// S is dense of size 6(n-1) (+3 for O) and solved by Cholesky (Eigen LLT). Each ray is
// linearised once per parameter state (BlockLin: about 140 bytes per ray and 48 per
// observation), and that serves the Schur pass of every damping tried and the back
// substitution; a pose Jacobian is rebuilt from the stored R_j P (18 products) where needed.
//
// Threads: the rays are cut into fixed contiguous blocks whose boundaries depend on the number
// of rays only (ray_blocks); each block accumulates its own partial sums (S, U, g, cost, ...)
// and the partials are added in block order, so the result is bit-identical for any number of
// threads (Options::threads, 1 = serial in the calling thread).
//
// Preconditions (checked by the Python caller): observations sorted by ray, ray_start (n_rays+1)
// the offsets of each ray's observations; every ray has >= 3 observations (non-central) or >= 2
// (central), with distinct depths along the ray, else V_i is singular; every free pose sees
// >= 3 non-collinear points of bundle rays. A singular V_i or S (degenerate data) is regularised
// by the damping (diag(H) clamped to >= 1e-6), a failed factorisation raises the damping, and a
// run that cannot decrease the cost stops with kNoDecrease; the caller reports each ray's depth
// spread so that rays with (nearly) coincident depths, whose direction is undetermined, show.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <thread>
#include <vector>

#include "raycam/so3.h"

namespace raycam {
namespace ba {

enum Loss : int { kSquared = 0, kHuber = 1, kCauchy = 2 };

enum Status : int {
  kMaxIterations = 0,
  kConvergedFunction = 1,  // relative cost decrease <= function_tolerance
  kConvergedGradient = 2,  // max |gradient| <= gradient_tolerance
  kConvergedStep = 3,      // |step| <= parameter_tolerance (|theta| + parameter_tolerance)
  kNoDecrease = 4,         // damping exceeded its bound without a decrease
};

struct Options {
  bool central = false;
  int max_iterations = 100;
  int loss = kSquared;
  double loss_scale = 1.0;
  double function_tolerance = 1e-12;
  double gradient_tolerance = 1e-14;
  double parameter_tolerance = 1e-12;
  double initial_damping = 1e-4;
  int threads = 1;  // worker threads over the ray blocks (the result does not depend on it)
};

struct Report {
  int iterations = 0;  // linear solves (accepted and rejected steps)
  int accepted = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int status = kMaxIterations;
};

// Observations, sorted by ray (views into caller memory).
struct Problem {
  int64_t n_rays = 0, n_poses = 0;
  const int64_t* ray_start = nullptr;  // (n_rays + 1)
  const int64_t* obs_pose = nullptr;   // (m)
  const double* obs_point = nullptr;   // (m, 3) object coordinates P_ij
};

// Parameters (views into caller memory, updated in place).
struct Params {
  double* D = nullptr;  // (n_rays, 3) unit directions
  double* C = nullptr;  // (n_rays, 3) points on the rays, C . D = 0 (non-central only)
  double* R = nullptr;  // (n_poses, 3, 3) row-major, x_ref = R P + t
  double* t = nullptr;  // (n_poses, 3)
  double* O = nullptr;  // (3) centre (central only)
};

namespace detail {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat32 = Eigen::Matrix<double, 3, 2>;
using Mat23 = Eigen::Matrix<double, 2, 3>;
using Mat26 = Eigen::Matrix<double, 2, 6>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// Orthonormal basis of d^perp (d unit); Duff et al., "Building an orthonormal basis,
// revisited" (JCGT 2017); continuous except across d_z = 0.
inline Mat32 tangent_basis(const Vec3& d) {
  const double sign = std::copysign(1.0, d.z());
  const double a = -1.0 / (sign + d.z());
  const double b = d.x() * d.y() * a;
  Mat32 B;
  B.col(0) << 1.0 + sign * d.x() * d.x() * a, sign * b, -sign * d.x();
  B.col(1) << b, sign + d.y() * d.y() * a, -d.y();
  return B;
}

using raycam::detail::hat;
using raycam::detail::so3_exp;

// Fixed block partition of n rays: at most kMaxBlocks blocks of >= kMinBlockRays rays. It
// depends on n only, never on the thread count (the summation order is part of the result).
constexpr int64_t kMinBlockRays = 2048;
constexpr int64_t kMaxBlocks = 64;
inline int64_t ray_blocks(int64_t n) {
  return std::max<int64_t>(1, std::min(kMaxBlocks, (n + kMinBlockRays - 1) / kMinBlockRays));
}
inline int64_t block_begin(int64_t n, int64_t nb, int64_t b) { return n * b / nb; }

// f(b) for every block b in [0, nb), on up to `threads` threads (the caller's among them).
template <class F>
void for_each_block(int64_t nb, int threads, const F& f) {
  const int64_t T = std::max<int64_t>(1, std::min<int64_t>(threads, nb));
  if (T == 1) {
    for (int64_t b = 0; b < nb; ++b) f(b);
    return;
  }
  std::atomic<int64_t> next{0};
  auto work = [&]() {
    for (int64_t b = next++; b < nb; b = next++) f(b);
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<size_t>(T - 1));
  for (int64_t k = 1; k < T; ++k) pool.emplace_back(work);
  work();
  for (auto& th : pool) th.join();
}

// IRLS weight rho'(s) and loss rho(s) of a squared residual norm s.
inline double loss_weight(int loss, double k, double s, double* rho) {
  switch (loss) {
    case kHuber: {
      if (s <= k * k) { *rho = s; return 1.0; }
      const double r = std::sqrt(s);
      *rho = 2.0 * k * r - k * k;
      return k / r;
    }
    case kCauchy: {
      const double q = s / (k * k);
      *rho = k * k * std::log1p(q);
      return 1.0 / (1.0 + q);
    }
    default: *rho = s; return 1.0;
  }
}

// Marquardt scaling, clamped as in common practice so that empty directions stay damped.
inline double clamp_diag(double h) { return std::min(std::max(h, 1e-6), 1e32); }

// One ray's linearisation. Its Jacobian has the Kronecker form Jr_a = -(u_a^T (x) I_2) with
// u_a = (s_a, 1) (non-central: [dd | dc]) or u_a = (s_a) (central), so with K = DOF / 2
//     V = A (x) I_2,  A = sum_a w_a u_a u_a^T (K x K),   g = vec(G),  G = -sum_a w_a r_a u_a^T,
//     W_a = -w_a (u_a (x) Jp_a)  (the coupling to pose j_a, Jp_a the 2x6 pose Jacobian),
// and the Schur terms reduce to K x K algebra and 2x6 products:
//     W_a^T V^-1 W_b = w_a w_b (u_a^T A^-1 u_b) Jp_a^T Jp_b,  W_a^T V^-1 g = -w_a Jp_a^T (G A^-1 u_a).
// Central rays also couple to O through JO = -B^T: W_O = q (x) B^T with q = sum_a w_a u_a.
template <int K>
struct RayLin {
  using MatK = Eigen::Matrix<double, K, K>;
  using VecK = Eigen::Matrix<double, K, 1>;
  MatK A;
  Eigen::Matrix<double, 2, K> G;
  VecK q;                               // sum w u (central O coupling)
  Mat32 B;                              // tangent basis of the ray
  std::vector<Vec3> RP;                 // R_j P_a per observation with a free pose
  std::vector<VecK> wu;                 // w_a u_a for those observations
  std::vector<int64_t> col;             // first global column of their pose
};

// The linearisation of a block of rays, kept while the parameters stay: a rejected LM step
// changes only the damping, so its Schur complement and every back substitution reuse it
// instead of linearising each ray again. Per ray A, G, q, B and the range of its observations;
// per observation with a free pose R_j P (its pose Jacobian is rebuilt from it, bit for bit),
// w u and the pose's first column; the block's U and g_g and max |g_i| (damping-free).
template <int K>
struct BlockLin {
  std::vector<Eigen::Matrix<double, K, K>> A;
  std::vector<Eigen::Matrix<double, 2, K>> G;
  std::vector<Eigen::Matrix<double, K, 1>> q;
  std::vector<Mat32> B;
  std::vector<int64_t> start;  // (rays + 1) offsets into RP, wu, col
  std::vector<Vec3> RP;
  std::vector<Eigen::Matrix<double, K, 1>> wu;
  std::vector<int64_t> col;
  Eigen::MatrixXd U;
  Eigen::VectorXd gg;
  double gmax = 0.0;
};

// The 2 x 6 Jacobian of a residual B^T v with respect to its pose (dw, dt): [-B^T [RP]x, B^T].
inline Mat26 pose_jacobian(const Mat32& B, const Vec3& RP) {
  const Mat23 Bt = B.transpose();
  Mat26 Jp;
  Jp.leftCols<3>() = -Bt * hat(RP);
  Jp.rightCols<3>() = Bt;
  return Jp;
}

template <int DOF>
class Solver {
 public:
  static constexpr bool kCentral = (DOF == 2);
  static constexpr int K = DOF / 2;
  using Lin = RayLin<K>;
  using MatK = typename Lin::MatK;
  using VecK = typename Lin::VecK;
  using VecV = Eigen::Matrix<double, DOF, 1>;

  Solver(const Problem& pb, const Params& p, const Options& o)
      : pb_(pb), p_(p), opt_(o), nfree_(pb.n_poses - 1),
        G_(6 * (pb.n_poses - 1) + (kCentral ? 3 : 0)) {}

  int64_t global_size() const { return G_; }

  // Cost 1/2 sum rho at parameters (D, C, R, t, O); optionally the per-observation distances.
  double cost(const double* D, const double* C, const double* R, const double* t, const double* O,
              double* dist) const {
    const int64_t nb = ray_blocks(pb_.n_rays);
    std::vector<double> part(static_cast<size_t>(nb), 0.0);
    for_each_block(nb, opt_.threads, [&](int64_t b) {
      part[b] = cost_block(block_begin(pb_.n_rays, nb, b), block_begin(pb_.n_rays, nb, b + 1), D, C, R,
                           t, O, dist);
    });
    double F = 0.0;
    for (double x : part) F += x;
    return 0.5 * F;
  }

  // sum rho over the observations of rays [i0, i1).
  double cost_block(int64_t i0, int64_t i1, const double* D, const double* C, const double* R,
                    const double* t, const double* O, double* dist) const {
    double F = 0.0;
    for (int64_t i = i0; i < i1; ++i) {
      const Vec3 d(D + 3 * i);
      const Vec3 c = kCentral ? Vec3(O) : Vec3(C + 3 * i);
      for (int64_t a = pb_.ray_start[i]; a < pb_.ray_start[i + 1]; ++a) {
        const int64_t j = pb_.obs_pose[a];
        const Eigen::Map<const RowMat3> Rj(R + 9 * j);
        const Vec3 v = Rj * Vec3(pb_.obs_point + 3 * a) + Vec3(t + 3 * j) - c;
        const double s = d.cross(v).squaredNorm();
        double rho;
        loss_weight(opt_.loss, opt_.loss_scale, s, &rho);
        F += rho;
        if (dist) dist[a] = std::sqrt(s);
      }
    }
    return F;
  }

  double cost_current(double* dist) const { return cost(p_.D, p_.C, p_.R, p_.t, p_.O, dist); }

  // Linearise ray i at the current parameters into L; accumulates U and g_g when given.
  void linearize_ray(int64_t i, Lin& L, Eigen::MatrixXd* U, Eigen::VectorXd* gg) const {
    const Vec3 d(p_.D + 3 * i);
    const Vec3 c = kCentral ? Vec3(p_.O) : Vec3(p_.C + 3 * i);
    L.B = tangent_basis(d);
    const Mat23 Bt = L.B.transpose();
    L.A.setZero();
    L.G.setZero();
    L.q.setZero();
    L.RP.clear();
    L.wu.clear();
    L.col.clear();
    const int64_t o = 6 * nfree_;
    for (int64_t a = pb_.ray_start[i]; a < pb_.ray_start[i + 1]; ++a) {
      const int64_t j = pb_.obs_pose[a];
      const Eigen::Map<const RowMat3> Rj(p_.R + 9 * j);
      const Vec3 RP = Rj * Vec3(pb_.obs_point + 3 * a);
      const Vec3 v = RP + Vec3(p_.t + 3 * j) - c;
      const double s = d.dot(v);
      const Vec2 r = Bt * v;
      double rho;
      const double w = loss_weight(opt_.loss, opt_.loss_scale, r.squaredNorm(), &rho);
      VecK u;
      u(0) = s;
      if constexpr (K == 2) u(1) = 1.0;
      const VecK wu = w * u;
      L.A.noalias() += wu * u.transpose();
      L.G.noalias() -= r * wu.transpose();
      L.q += wu;
      Mat26 Jp;
      if (j > 0) {
        Jp = pose_jacobian(L.B, RP);
        const int64_t col = 6 * (j - 1);
        L.RP.push_back(RP);
        L.wu.push_back(wu);
        L.col.push_back(col);
        if (U) {
          U->block<6, 6>(col, col).noalias() += w * Jp.transpose() * Jp;
          gg->segment<6>(col).noalias() += w * Jp.transpose() * r;
        }
      }
      if (kCentral && U) {  // JO = -B^T
        U->block<3, 3>(o, o).noalias() += w * L.B * Bt;
        gg->segment<3>(o).noalias() -= w * L.B * r;
        if (j > 0) {
          const Eigen::Matrix<double, 3, 6> UOj = -w * L.B * Jp;
          U->block<3, 6>(o, 6 * (j - 1)) += UOj;
          U->block<6, 3>(6 * (j - 1), o) += UOj.transpose();
        }
      }
    }
  }

  // The linearisation of rays [i0, i1) into bl (U, g_g and max |g_i| of the block included).
  void linearize_block(int64_t i0, int64_t i1, BlockLin<K>& bl) const {
    Lin L;
    L.RP.reserve(64);
    L.wu.reserve(64);
    L.col.reserve(64);
    const size_t nr = static_cast<size_t>(i1 - i0);
    bl.A.resize(nr);
    bl.G.resize(nr);
    bl.q.resize(nr);
    bl.B.resize(nr);
    bl.start.assign(1, 0);
    bl.start.reserve(nr + 1);
    const size_t m = static_cast<size_t>(pb_.ray_start[i1] - pb_.ray_start[i0]);
    bl.RP.clear();
    bl.RP.reserve(m);
    bl.wu.clear();
    bl.wu.reserve(m);
    bl.col.clear();
    bl.col.reserve(m);
    bl.U = Eigen::MatrixXd::Zero(G_, G_);
    bl.gg = Eigen::VectorXd::Zero(G_);
    bl.gmax = 0.0;
    for (int64_t i = i0; i < i1; ++i) {
      linearize_ray(i, L, &bl.U, &bl.gg);
      bl.gmax = std::max(bl.gmax, L.G.cwiseAbs().maxCoeff());
      const size_t r = static_cast<size_t>(i - i0);
      bl.A[r] = L.A;
      bl.G[r] = L.G;
      bl.q[r] = L.q;
      bl.B[r] = L.B;
      bl.RP.insert(bl.RP.end(), L.RP.begin(), L.RP.end());
      bl.wu.insert(bl.wu.end(), L.wu.begin(), L.wu.end());
      bl.col.insert(bl.col.end(), L.col.begin(), L.col.end());
      bl.start.push_back(static_cast<int64_t>(bl.col.size()));
    }
  }

  // Every block's linearisation at the current parameters (once per parameter change).
  void ensure_linearized() const {
    if (lin_valid_) return;
    const int64_t n = pb_.n_rays, nb = ray_blocks(n);
    lin_.resize(static_cast<size_t>(nb));
    for_each_block(nb, opt_.threads, [&](int64_t b) {
      linearize_block(block_begin(n, nb, b), block_begin(n, nb, b + 1), lin_[b]);
    });
    lin_valid_ = true;
  }

  // A with Marquardt damping: diag(V) = (A_00, A_00, A_11, A_11), so the damping keeps the form.
  static MatK damp(const MatK& A, double mu) {
    MatK Ad = A;
    for (int k = 0; k < K; ++k) Ad(k, k) += mu * clamp_diag(A(k, k));
    return Ad;
  }

  // Inverse of a damped A (1x1 or 2x2); false if not positive definite.
  static bool inverse(const MatK& A, MatK* Ainv) {
    if constexpr (K == 1) {
      if (!(A(0, 0) > 0.0)) return false;
      (*Ainv)(0, 0) = 1.0 / A(0, 0);
    } else {
      const double det = A(0, 0) * A(1, 1) - A(0, 1) * A(1, 0);
      if (!(A(0, 0) > 0.0) || !(det > 0.0)) return false;
      *Ainv << A(1, 1) / det, -A(0, 1) / det, -A(1, 0) / det, A(0, 0) / det;
    }
    return true;
  }

  // Pseudo-inverse of an undamped A (1x1 or 2x2, symmetric positive semi-definite): the
  // eigenvalues at or below 1e-12 of the largest are dropped (a ray whose points share one
  // depth has an undetermined direction; only what the ray determines is eliminated).
  static void pseudo_inverse(const MatK& A, MatK* Ai) {
    if constexpr (K == 1) {
      (*Ai)(0, 0) = (A(0, 0) > 1e-12 * std::max(A(0, 0), 1e-300)) ? 1.0 / A(0, 0) : 0.0;
    } else {
      Eigen::SelfAdjointEigenSolver<MatK> es;
      es.computeDirect(A);
      const VecK lam = es.eigenvalues();
      const double top = 1e-12 * std::max(lam(K - 1), 1e-300);
      Ai->setZero();
      for (int k = 0; k < K; ++k)
        if (lam(k) > top) Ai->noalias() += (1.0 / lam(k)) * es.eigenvectors().col(k) * es.eigenvectors().col(k).transpose();
    }
  }

  // The information about the global parameters (poses 1.., centre) at the current
  // parameters: the Gauss-Newton matrix with every ray eliminated, S = U - sum_i W_i^T V_i^+ W_i
  // (undamped; V_i^+ from pseudo_inverse), both triangles, into S_out (G x G, row-major).
  // With the squared loss this is J^T J reduced to the poses (pose_uncertainty).
  void information(double* S_out) const {
    const int64_t n = pb_.n_rays, nb = ray_blocks(n);
    ensure_linearized();
    std::vector<Eigen::MatrixXd> Sb(static_cast<size_t>(nb));
    for_each_block(nb, opt_.threads, [&](int64_t b) {
      Sb[b] = Eigen::MatrixXd::Zero(G_, G_);
      Eigen::VectorXd rhs = Eigen::VectorXd::Zero(G_);
      schur_block(-1.0, lin_[b], Sb[b], rhs);
    });
    Eigen::MatrixXd U = Eigen::MatrixXd::Zero(G_, G_), S = Eigen::MatrixXd::Zero(G_, G_);
    for (int64_t b = 0; b < nb; ++b) {  // fixed block order
      U += lin_[b].U;
      S += Sb[b];
    }
    S += U;  // S holds the lower triangle of the Schur terms; U is full
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> out(S_out, G_, G_);
    out = S.selfadjointView<Eigen::Lower>();
  }

  // The damped Gauss-Newton step at the current parameters. Outputs d_rays (n_rays x DOF),
  // d_glob (G); returns false if a block or S is not positive definite. Also returns the
  // gradient max norm, g . delta and delta^T diag delta (for the predicted decrease).
  bool step(double mu, double* d_rays, double* d_glob, double* grad_max, double* g_dot_d,
            double* dDd) const {
    const int64_t n = pb_.n_rays, nb = ray_blocks(n);
    ensure_linearized();  // U, g_g, max |g_i| per block: the same for every damping
    // per block: S (- sum W^T V^-1 W), rhs (+ sum W^T V^-1 g), success
    struct Part {
      Eigen::MatrixXd S;
      Eigen::VectorXd rhs;
      bool ok = true;
    };
    std::vector<Part> parts(static_cast<size_t>(nb));
    for_each_block(nb, opt_.threads, [&](int64_t b) {
      Part& P = parts[b];
      P.S = Eigen::MatrixXd::Zero(G_, G_);
      P.rhs = Eigen::VectorXd::Zero(G_);
      P.ok = schur_block(mu, lin_[b], P.S, P.rhs);
    });
    Eigen::MatrixXd U = Eigen::MatrixXd::Zero(G_, G_);
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(G_, G_);
    Eigen::VectorXd gg = Eigen::VectorXd::Zero(G_);
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(G_);
    double gmax = 0.0;
    for (int64_t b = 0; b < nb; ++b) {  // fixed block order
      const Part& P = parts[b];
      if (!P.ok) return false;
      U += lin_[b].U;
      S += P.S;
      gg += lin_[b].gg;
      rhs += P.rhs;
      gmax = std::max(gmax, lin_[b].gmax);
    }
    parts.clear();
    if (G_ > 0) gmax = std::max(gmax, gg.cwiseAbs().maxCoeff());
    S += U;  // (U's upper triangle is added too; LLT reads only the lower one)
    Eigen::VectorXd diagU = U.diagonal();
    double gd = 0.0, dd = 0.0;
    Eigen::Map<Eigen::VectorXd> dg(d_glob, G_);
    if (G_ > 0) {
      for (int64_t k = 0; k < G_; ++k) S(k, k) += mu * clamp_diag(diagU(k));
      rhs -= gg;
      Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> lltS(S);  // S holds its lower triangle only
      if (lltS.info() != Eigen::Success) return false;
      dg = lltS.solve(rhs);
      gd += gg.dot(dg);
      for (int64_t k = 0; k < G_; ++k) dd += clamp_diag(diagU(k)) * dg(k) * dg(k);
    }
    std::vector<double> gdp(static_cast<size_t>(nb), 0.0), ddp(static_cast<size_t>(nb), 0.0);
    const Eigen::VectorXd dgv = dg;
    for_each_block(nb, opt_.threads, [&](int64_t b) {
      back_substitute(block_begin(n, nb, b), mu, lin_[b], dgv, d_rays, &gdp[b], &ddp[b]);
    });
    for (int64_t b = 0; b < nb; ++b) {
      gd += gdp[b];
      dd += ddp[b];
    }
    *grad_max = gmax;
    *g_dot_d = gd;
    *dDd = dd;
    return true;
  }

  // The Schur terms of a block of rays (linearised in bl) added to S and rhs;
  // false if a ray's block is not positive definite. mu < 0: undamped, with the pseudo-inverse
  // of each ray's block (information).
  bool schur_block(double mu, const BlockLin<K>& bl, Eigen::MatrixXd& S,
                   Eigen::VectorXd& rhs) const {
    std::vector<Mat26> Jp;
    std::vector<VecK> Aw;  // A^-1 w_a u_a
    Jp.reserve(64);
    Aw.reserve(64);
    const int64_t o = 6 * nfree_;
    for (size_t r = 0; r < bl.A.size(); ++r) {
      MatK Ai;
      if (mu < 0.0)
        pseudo_inverse(bl.A[r], &Ai);
      else if (!inverse(damp(bl.A[r], mu), &Ai))
        return false;
      const Eigen::Matrix<double, 2, K> Y = bl.G[r] * Ai;  // V^-1 g as 2 x K
      const int64_t a0 = bl.start[r];
      const size_t k = static_cast<size_t>(bl.start[r + 1] - a0);
      const VecK* wu = bl.wu.data() + a0;
      const int64_t* col = bl.col.data() + a0;
      Jp.resize(k);
      Aw.resize(k);
      for (size_t a = 0; a < k; ++a) {
        Jp[a] = pose_jacobian(bl.B[r], bl.RP[a0 + a]);
        Aw[a] = Ai * wu[a];
      }
      for (size_t a = 0; a < k; ++a) {
        const Eigen::Matrix<double, 6, 2> JaT = Jp[a].transpose();
        rhs.segment<6>(col[a]).noalias() -= JaT * (Y * wu[a]);
        for (size_t b = a; b < k; ++b) {  // the lower block triangle only (what LLT reads)
          const double cab = wu[a].dot(Aw[b]);
          const Eigen::Matrix<double, 6, 6> blk = cab * JaT * Jp[b];
          if (col[a] >= col[b])
            S.block<6, 6>(col[a], col[b]) -= blk;
          else
            S.block<6, 6>(col[b], col[a]) -= blk.transpose();
        }
      }
      if (kCentral) {  // W_O = q (x) B^T
        const Mat32& B = bl.B[r];
        const VecK Aq = Ai * bl.q[r];
        rhs.segment<3>(o).noalias() += B * (Y * bl.q[r]);
        S.block<3, 3>(o, o).noalias() -= bl.q[r].dot(Aq) * B * B.transpose();
        for (size_t a = 0; a < k; ++a) {
          const Eigen::Matrix<double, 3, 6> blk = -Aq.dot(wu[a]) * B * Jp[a];
          S.block<3, 6>(o, col[a]) -= blk;  // lower triangle (o is the last block)
        }
      }
    }
    return true;
  }

  // Back substitution of the block of rays starting at i0: d_i = -V^-1 (g_i + W_i dg), as
  // 2 x K: -(G + sum W_a dg_a) A^-1; adds the rays' g . delta and delta^T diag delta to gd, dd.
  void back_substitute(int64_t i0, double mu, const BlockLin<K>& bl, const Eigen::VectorXd& dg,
                       double* d_rays, double* gd, double* dd) const {
    const int64_t o = 6 * nfree_;
    for (size_t r = 0; r < bl.A.size(); ++r) {
      const int64_t i = i0 + static_cast<int64_t>(r);
      Eigen::Matrix<double, 2, K> Bm = bl.G[r];
      for (int64_t a = bl.start[r]; a < bl.start[r + 1]; ++a)
        Bm.noalias() -= (pose_jacobian(bl.B[r], bl.RP[a]) * dg.template segment<6>(bl.col[a])) *
                        bl.wu[a].transpose();
      if (kCentral) Bm.noalias() += (bl.B[r].transpose() * dg.template segment<3>(o)) * bl.q[r].transpose();
      MatK Ai;
      inverse(damp(bl.A[r], mu), &Ai);  // succeeded in the Schur pass
      const Eigen::Matrix<double, 2, K> Di = -Bm * Ai;
      for (int kk = 0; kk < K; ++kk) {
        Eigen::Map<Vec2>(d_rays + DOF * i + 2 * kk) = Di.col(kk);
        *gd += bl.G[r].col(kk).dot(Di.col(kk));
        *dd += clamp_diag(bl.A[r](kk, kk)) * Di.col(kk).squaredNorm();
      }
    }
  }

  // Parameters after the step, written to the candidate buffers.
  void apply(const double* d_rays, const double* d_glob, double* D, double* C, double* R,
             double* t, double* O) const {
    const int64_t nb = ray_blocks(pb_.n_rays);
    for_each_block(nb, opt_.threads, [&](int64_t b) {
      apply_rays(block_begin(pb_.n_rays, nb, b), block_begin(pb_.n_rays, nb, b + 1), d_rays, D, C);
    });
    std::copy(p_.R, p_.R + 9, R);
    std::copy(p_.t, p_.t + 3, t);
    for (int64_t j = 1; j < pb_.n_poses; ++j) {
      const double* dj = d_glob + 6 * (j - 1);
      const Eigen::Map<const RowMat3> Rj(p_.R + 9 * j);
      Eigen::Map<RowMat3>(R + 9 * j) = so3_exp(Vec3(dj)) * Rj;
      Eigen::Map<Vec3>(t + 3 * j) = Vec3(p_.t + 3 * j) + Vec3(dj + 3);
    }
    if (kCentral) {
      Eigen::Map<Vec3> Om(O);
      Om = Vec3(p_.O) + Vec3(d_glob + 6 * nfree_);
    }
  }

  // The rays [i0, i1) after the step.
  void apply_rays(int64_t i0, int64_t i1, const double* d_rays, double* D, double* C) const {
    for (int64_t i = i0; i < i1; ++i) {
      const Vec3 d(p_.D + 3 * i);
      const Mat32 B = tangent_basis(d);
      const Vec2 dd(d_rays + DOF * i);
      const Vec3 dn = (d + B * dd).normalized();
      Eigen::Map<Vec3>(D + 3 * i) = dn;
      if (!kCentral) {
        const Vec2 dc(d_rays + DOF * i + 2);
        Vec3 c = Vec3(p_.C + 3 * i) + B * dc;
        c -= c.dot(dn) * dn;
        Eigen::Map<Vec3>(C + 3 * i) = c;
      }
    }
  }

  // Norm of the position-like parameters (+1 per unit vector), for the step test.
  double theta_norm() const {
    double s = 0.0;
    for (int64_t i = 0; i < pb_.n_rays; ++i) {
      s += 1.0;
      if (!kCentral) s += Vec3(p_.C + 3 * i).squaredNorm();
    }
    for (int64_t j = 1; j < pb_.n_poses; ++j) s += 3.0 + Vec3(p_.t + 3 * j).squaredNorm();
    if (kCentral) s += Vec3(p_.O).squaredNorm();
    return std::sqrt(s);
  }

  Report run(double* dist) {
    Report rep;
    const int64_t nr = pb_.n_rays, np = pb_.n_poses;
    std::vector<double> dr(static_cast<size_t>(DOF * nr)), dgl(static_cast<size_t>(G_));
    std::vector<double> D2(3 * nr), C2(kCentral ? 0 : 3 * nr), R2(9 * np), t2(3 * np);
    double O2[3] = {0, 0, 0};
    double F = cost_current(nullptr);
    rep.initial_cost = F;
    double mu = opt_.initial_damping, nu = 2.0;
    bool relinearize = true;
    double gmax = 0.0;
    while (rep.iterations < opt_.max_iterations) {
      double gd = 0.0, dDd = 0.0, gm = 0.0;
      const bool ok = step(mu, dr.data(), dgl.data(), &gm, &gd, &dDd);
      if (relinearize) {
        gmax = gm;
        relinearize = false;
        if (gmax <= opt_.gradient_tolerance) { rep.status = kConvergedGradient; break; }
      }
      ++rep.iterations;
      if (!ok) {
        mu *= nu;
        nu *= 2.0;
        if (mu > 1e32) { rep.status = kNoDecrease; break; }
        continue;
      }
      double step2 = 0.0;
      for (double x : dr) step2 += x * x;
      for (double x : dgl) step2 += x * x;
      const double th = theta_norm();
      if (std::sqrt(step2) <= opt_.parameter_tolerance * (th + opt_.parameter_tolerance)) {
        rep.status = kConvergedStep;
        break;
      }
      apply(dr.data(), dgl.data(), D2.data(), kCentral ? nullptr : C2.data(), R2.data(),
            t2.data(), O2);
      const double Fn = cost(D2.data(), kCentral ? nullptr : C2.data(), R2.data(), t2.data(),
                             O2, nullptr);
      const double pred = 0.5 * (mu * dDd - gd);
      const double rho = (pred > 0.0) ? (F - Fn) / pred : -1.0;
      if (Fn < F && rho > 0.0) {
        std::copy(D2.begin(), D2.end(), p_.D);
        if (!kCentral) std::copy(C2.begin(), C2.end(), p_.C);
        std::copy(R2.begin(), R2.end(), p_.R);
        std::copy(t2.begin(), t2.end(), p_.t);
        if (kCentral) std::copy(O2, O2 + 3, p_.O);
        lin_valid_ = false;  // new parameters: linearise again
        ++rep.accepted;
        const double dec = F - Fn;
        F = Fn;
        relinearize = true;
        mu *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
        nu = 2.0;
        if (dec <= opt_.function_tolerance * (F + dec)) { rep.status = kConvergedFunction; break; }
      } else {
        mu *= nu;
        nu *= 2.0;
        if (mu > 1e32) { rep.status = kNoDecrease; break; }
      }
    }
    rep.final_cost = cost_current(dist);
    return rep;
  }

 private:
  Problem pb_;
  Params p_;
  Options opt_;
  int64_t nfree_;
  int64_t G_;
  mutable std::vector<BlockLin<K>> lin_;  // the linearisation at the current parameters
  mutable bool lin_valid_ = false;
};

}  // namespace detail

// Runs the bundle adjustment in place on p; dist (m, may be nullptr) receives the final
// ray-point distance |e_ij| of every observation (in the sorted order).
inline Report ray_point_ba(const Problem& pb, Params p, const Options& opt, double* dist) {
  if (opt.central) return detail::Solver<2>(pb, p, opt).run(dist);
  return detail::Solver<4>(pb, p, opt).run(dist);
}

// One damped step (for tests): d_rays (n_rays x DOF), d_glob (6(n-1) [+3]); returns the cost
// and false in ok if a factorisation failed.
inline double ray_point_ba_step(const Problem& pb, Params p, const Options& opt, double mu,
                                double* d_rays, double* d_glob, bool* ok) {
  double gm, gd, dd;
  if (opt.central) {
    detail::Solver<2> s(pb, p, opt);
    *ok = s.step(mu, d_rays, d_glob, &gm, &gd, &dd);
    return s.cost_current(nullptr);
  }
  detail::Solver<4> s(pb, p, opt);
  *ok = s.step(mu, d_rays, d_glob, &gm, &gd, &dd);
  return s.cost_current(nullptr);
}

// The information about the poses (and centre) at p: the undamped Gauss-Newton matrix with
// the rays eliminated (Solver::information), G x G row-major into S; returns the cost 1/2 sum
// rho. opt.loss should be kSquared for the plain J^T J.
inline double ray_point_information(const Problem& pb, Params p, const Options& opt, double* S) {
  if (opt.central) {
    detail::Solver<2> s(pb, p, opt);
    s.information(S);
    return s.cost_current(nullptr);
  }
  detail::Solver<4> s(pb, p, opt);
  s.information(S);
  return s.cost_current(nullptr);
}

}  // namespace ba
}  // namespace raycam
