// SPDX-License-Identifier: BSD-3-Clause
// Robust generalized relative pose: LO-RANSAC (raycam/ransac.h) over the near-minimal solver
// (raycam/gen_relpose_minimal.h) for generic rays, or the linear 17-point solver and its
// reductions (raycam/gen_relpose_17pt.h) for degenerate ones, then Levenberg-Marquardt on an
// angular error with a Cauchy loss (scale: the noise level, then the inlier threshold).
// Arbitrary rays: one origin per ray, no rig structure assumed.
//
// Output cam2_from_cam1 with R (o1 + l1 d1) + t = o2 + l2 d2 for the inliers (l1, l2 > 0).
//
// Error of a pair for (R, t): ray 1 moved into frame 2 (o1' = R o1 + t, d1' = R d1) and ray 2
// have closest points at depths s (on ray 1) and u (on ray 2), r apart along the common normal.
// Moving the two rays by angles a1, a2 about their origins closes the gap when
// a1 s + a2 u = r; the smallest a1^2 + a2^2 doing so is the first-order angular error
//     e^2 = r^2 / (s^2 + u^2)   [rad^2]. Pairs with s <= 0
// or u <= 0 (behind a camera) get e^2 = kBehind. Nearly parallel rays (points at infinity)
// get e^2 = 1 - (d1'.d2)^2, the squared sine of their angle.
// This is also the Sampson error of the generalized epipolar residual g = w.(d1' x d2) with
// respect to the two unit directions on their tangent planes (|dg/dd1| = s sin, |dg/dd2| =
// u sin, g = r sin to first order), so each ray's angle counts alike.
// Per-ray scales (RelposeData::k1sq, k2sq): when ray i's angular noise is k_i times the
// reference (e.g. the angle of one pixel at that ray over the angle of one pixel at the image
// centre), the same first-order argument in units of each ray's noise gives
//     e^2 = r^2 / (k1^2 s^2 + k2^2 u^2),
// an error that weights the pairs as a pixel error does, with the threshold in reference
// radians (thr_px / f for the centre pixel's f). Scoring, LO and the final refinement use it.
// Sampson (RelposeData::cov1, cov2): with a covariance S_i of each ray's direction (in frame 1
// for side 1; squared reference radians), only its variance along the common normal of the
// pair moves the gap: closing r takes a1 s + a2 u = r with a_j the angles of the rays towards
// each other, so the first-order ML error (the Sampson error of g under these covariances, with
// g's gradients s n and -u n, n = d1' x d2, those at the rays' nearest meeting configuration) is
//     e^2 = r^2 / (s^2 n^T S1' n + u^2 n^T S2 n) |n|^2 / |n|^2 = g^2 / (s^2 N1 + u^2 N2),
// N1 = n^T R S1 R^T n, N2 = n^T S2 n: the scales' error with k1^2 = N1 / |n|^2, k2^2 = N2 / |n|^2,
// which depend on R. S = k^2 I (or k^2 (I - d d^T)) gives the scales' error; pixel noise through
// a camera's Jacobian gives the anisotropic S (a pinhole pixel theta off the axis: cos^2(theta)
// radially, cos(theta) tangentially, times 1 / f).
//
// Sampling: the class of the whole data set picks the solver. Generic rays (degeneracy none):
// minimal_pairs pairs (default 6) for gen_relpose_minimal, started from RANSAC's best model so
// far, the identity and one of the 24 cube-group rotations in turn (the first start whose
// solution passes the probe wins). Both sides central: 8 pairs (8-point essential matrix).
// Pairs grouped by camera (same origin in both frames; gen_relpose_5p1pt.h), when at least
// half of the pairs are (locally central data, or nearly: a few matches across cameras):
// 5 pairs of one camera + 1 of another, no probe pair.
// Otherwise 17 pairs (17-point, reduced per sample when the sample is locally central or a
// side is axial). Each sample has one more probe pair (T(1,1) pre-test). Refinement: the linear
// 17-point solution on all inliers is a second LM start. Where the scale is observable, its
// standard deviation on the refinement's pairs (relpose_scale_sigma) and a refit without the
// pairs that alone move it by more than 0.4 sigma (relpose_scale_influential), whose relative
// change of the scale is reported (scale_shift). The iteration count is bounded by
// max_iterations, so every input terminates: samples that give no model count as iterations.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <array>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include "raycam/gen_relpose_17pt.h"
#include "raycam/gen_relpose_5p1pt.h"
#include "raycam/gen_relpose_minimal.h"
#include "raycam/pose.h"
#include "raycam/ransac.h"

namespace raycam {

struct RelativePoseOptions {
  double max_error_rad = 1e-3;   // inlier threshold on the angular error e
  int64_t max_iterations = 10000;
  int64_t min_iterations = 20;
  double success_prob = 0.999;
  uint64_t seed = 0;
  int refine_iterations = 20;    // LM iterations of the final refinement
  int lo_iterations = 3;         // LM iterations inside local optimisation
  // pairs per sample of the near-minimal solver (gen_relpose_minimal.h) for generic rays;
  // 0 samples the linear 17-point solver instead. Degenerate data always uses the latter.
  int minimal_pairs = 6;
  // the adaptive bound counts the estimated true inliers, not those inside max_error_rad
  // (RansacOptions::noise_corrected_ratio, raycam/ransac.h)
  bool noise_corrected_ratio = true;
  // with per-ray scales or covariances (RelposeData::k1sq, k2sq, cov1, cov2), where they weigh:
  // all (scoring, local optimisation, the final stage), final (the search on the plain angle, the
  // final stage with them: its selection of pairs, refinement, reported inliers and scale tests)
  // or refinement (the final refinement's LM only: every selection of pairs on the plain angle)
  enum class ScalesIn { all = 0, final_stage = 1, refinement = 2 };
  ScalesIn scales_in = ScalesIn::all;
};

struct RelativePoseEstimate {
  bool success = false;
  Pose pose;                     // cam2_from_cam1, original frame
  bool scale_observable = false;
  RelDegeneracy degeneracy = RelDegeneracy::none;
  std::vector<char> inliers;
  RansacStats stats;
  double rms_error_rad = std::numeric_limits<double>::quiet_NaN();
  double final_s = 0.0;  // seconds in the final refinement and classification after RANSAC
  // relative standard deviation of the metric scale (relpose_scale_sigma on scale_pairs);
  // NaN where the scale is not observable
  double scale_sigma = std::numeric_limits<double>::quiet_NaN();
  std::vector<int64_t> scale_pairs;  // the pairs of the final refinement's window
  // the largest relative change of the scale among the refits that test it (0 when none
  // applies; NaN where scale_sigma is not finite): without the pairs of outsized influence on
  // it, and to a contesting pair (relpose_contested_scale_shift)
  double scale_shift = std::numeric_limits<double>::quiet_NaN();
  // its two parts: the refit without the influential pairs (0 where there are none) and the
  // contesting pairs' (relpose_contested_scale_shift); NaN where scale_sigma is not finite
  double scale_shift_influential = std::numeric_limits<double>::quiet_NaN();
  double scale_shift_contested = std::numeric_limits<double>::quiet_NaN();
  // scale_sigma at the refit without the pairs of outsized influence (scale_sigma where there
  // are none; NaN where scale_sigma is not finite)
  double scale_refit_sigma = std::numeric_limits<double>::quiet_NaN();
};

namespace detail {

constexpr double kBehind = 1e6;

// e^2 without square roots (the scoring hot loop): r^2 = (w.(d1' x d2))^2 / den and
// s = (c bw - aw) / den, u = (bw - c aw) / den.
inline double ray_k1sq(const RelposeData& D, int64_t i) { return D.k1sq.empty() ? 1.0 : D.k1sq[static_cast<size_t>(i)]; }
inline double ray_k2sq(const RelposeData& D, int64_t i) { return D.k2sq.empty() ? 1.0 : D.k2sq[static_cast<size_t>(i)]; }

// The squared noise scales k1^2, k2^2 of pair i's rays along the common normal n = R d1 x d2
// (nn = |n|^2 > 0): n^T R S1 R^T n / nn and n^T S2 n / nn where the covariances are given
// ("Sampson" above), else the per-ray scales (1 without them).
inline void ray_noise(const RelposeData& D, const Eigen::Matrix3d& R, int64_t i, const Eigen::Vector3d& n, double nn,
                      double* a1, double* a2) {
  const size_t j = static_cast<size_t>(i);
  if (D.cov1.empty()) {
    *a1 = ray_k1sq(D, i);
  } else {
    const Eigen::Vector3d m = R.transpose() * n;
    *a1 = m.dot(D.cov1[j] * m) / nn;
  }
  *a2 = D.cov2.empty() ? ray_k2sq(D, i) : n.dot(D.cov2[j] * n) / nn;
}
inline bool has_covariances(const RelposeData& D) { return !(D.cov1.empty() && D.cov2.empty()); }

inline double relpose_squared_error(const RelposeData& D, const Pose& p, int64_t i) {
  const Eigen::Vector3d d1 = p.R * D.d1[i];
  const Eigen::Vector3d w = p.R * D.o1[i] + p.t - D.o2[i];
  const Eigen::Vector3d& d2 = D.d2[i];
  const double c = d1.dot(d2), den = 1.0 - c * c;
  if (!(den > 1e-12)) return std::max(den, 0.0);
  const double bw = d2.dot(w), aw = d1.dot(w);
  const double ps = c * bw - aw, pu = bw - c * aw;  // s * den, u * den
  if (!(ps > 0 && pu > 0)) return kBehind;
  const Eigen::Vector3d n = d1.cross(d2);
  const double g = w.dot(n);
  if (!has_covariances(D)) return g * g * den / (ray_k1sq(D, i) * ps * ps + ray_k2sq(D, i) * pu * pu);
  double a1, a2;
  ray_noise(D, p.R, i, n, n.squaredNorm(), &a1, &a2);
  return g * g * den / (a1 * ps * ps + a2 * pu * pu);
}

inline double relpose_residual(const RelposeData& D, const Pose& p, int64_t i, bool* behind) {
  const Eigen::Vector3d o1 = p.R * D.o1[i] + p.t, d1 = p.R * D.d1[i];
  const Eigen::Vector3d& o2 = D.o2[i];
  const Eigen::Vector3d& d2 = D.d2[i];
  const Eigen::Vector3d w = o1 - o2;
  const double c = d1.dot(d2), den = 1.0 - c * c;
  *behind = false;
  if (!(den > 1e-12)) return std::sqrt(std::max(den, 0.0));
  const double bw = d2.dot(w), aw = d1.dot(w);
  const double s = (c * bw - aw) / den, u = (bw - c * aw) / den;
  *behind = !(s > 0 && u > 0);
  const Eigen::Vector3d n = d1.cross(d2);
  const double r = w.dot(n) / std::sqrt(den);
  if (!has_covariances(D)) return r / std::sqrt(ray_k1sq(D, i) * s * s + ray_k2sq(D, i) * u * u);
  double a1, a2;
  ray_noise(D, p.R, i, n, n.squaredNorm(), &a1, &a2);
  return r / std::sqrt(a1 * s * s + a2 * u * u);
}

// The residual and its derivative J (6) with respect to (w, tau) of the perturbation
// R <- exp([w]x) R, t <- t + tau. With p = R o1, d = R d1, w = p + t - o2 the perturbation moves
// d by w x d and w by w x p + tau; r = g sqrt(den) / sqrt(ps^2 + pu^2) with g = w.(d x d2),
// den = 1 - c^2, ps = c bw - aw, pu = bw - c aw (c = d.d2, bw = d2.w, aw = d.w), each
// differentiated in closed form. With covariances the noise scales a_j = N_j / |n|^2 (ray_noise)
// move with R too (rotation vector om): dN1 = 2 (v1.dn + om.(v1 x n)) with v1 = R S1 R^T n (the
// covariance turns with R), dN2 = 2 v2.dn with v2 = S2 n, dn = (om x d) x d2 = d (om.d2) - c om,
// and d|n|^2 = -2 c dc.
inline double relpose_residual_jacobian(const RelposeData& D, const Pose& pose, int64_t i, bool* behind,
                                        Eigen::Matrix<double, 6, 1>* J) {
  const Eigen::Vector3d p = pose.R * D.o1[i], d = pose.R * D.d1[i];
  const Eigen::Vector3d& d2 = D.d2[i];
  const Eigen::Vector3d w = p + pose.t - D.o2[i];
  const double c = d.dot(d2), den = 1.0 - c * c;
  *behind = false;
  J->setZero();
  const Eigen::Vector3d n = d.cross(d2);
  if (!(den > 1e-12)) {  // parallel rays: r = sqrt(den), dr = -c dc / sqrt(den)
    const double r = std::sqrt(std::max(den, 0.0));
    if (r > 0) J->head<3>() = -c / r * n;
    return r;
  }
  const double bw = d2.dot(w), aw = d.dot(w), g = w.dot(n);
  const double ps = c * bw - aw, pu = bw - c * aw;
  *behind = !(ps > 0 && pu > 0);
  using V6 = Eigen::Matrix<double, 6, 1>;
  auto lin = [&](const Eigen::Vector3d& rot, const Eigen::Vector3d& trans) {
    V6 v;
    v << rot, trans;
    return v;
  };
  const V6 dc = lin(n, Eigen::Vector3d::Zero());
  const V6 dg = lin(p.cross(n) + aw * d2 - c * w, n);
  const V6 dbw = lin(p.cross(d2), d2);
  const V6 daw = lin(d.cross(w) + p.cross(d), d);
  const V6 dps = bw * dc + c * dbw - daw;
  const V6 dpu = dbw - aw * dc - c * daw;
  const bool cov = has_covariances(D);
  double a1 = ray_k1sq(D, i), a2 = ray_k2sq(D, i);
  // with covariances: v_j = S_j' n (S1' = R S1 R^T), a_j = n.v_j / nn and their rotation
  // derivatives da_j = dN_j / nn + 2 c a_j dc / nn
  Eigen::Vector3d da1 = Eigen::Vector3d::Zero(), da2 = Eigen::Vector3d::Zero();
  if (cov) {
    const double nn = n.squaredNorm();
    if (!D.cov1.empty()) {
      const Eigen::Vector3d v = pose.R * (D.cov1[static_cast<size_t>(i)] * (pose.R.transpose() * n));
      a1 = n.dot(v) / nn;
      da1 = (2.0 * (v.dot(d) * d2 - c * v + v.cross(n)) + 2.0 * c * a1 * n) / nn;
    }
    if (!D.cov2.empty()) {
      const Eigen::Vector3d v = D.cov2[static_cast<size_t>(i)] * n;
      a2 = n.dot(v) / nn;
      da2 = (2.0 * (v.dot(d) * d2 - c * v) + 2.0 * c * a2 * n) / nn;
    }
  }
  const double q = a1 * ps * ps + a2 * pu * pu, sq = std::sqrt(q), sden = std::sqrt(den);
  const double r = g * sden / sq;
  // dr = dg sden / sq + g (-c dc / sden) / sq - g sden (a1 ps dps + a2 pu dpu) / q^(3/2)
  *J = (sden / sq) * dg - (g * c / (sden * sq)) * dc - (g * sden / (q * sq)) * (a1 * ps * dps + a2 * pu * dpu);
  // - g sden (ps^2 da1 + pu^2 da2) / (2 q^(3/2)) (rotation only)
  if (cov) J->head<3>() -= (0.5 * g * sden / (q * sq)) * (ps * ps * da1 + pu * pu * da2);
  return r;
}

// Levenberg-Marquardt on the robust cost sum_i w_i c^2 log(1 + e_i^2 / c^2) (Cauchy loss, scale
// c) over the pairs idx (pose in the normalised frame), by iteratively reweighted Gauss-Newton
// with weights w_i / (1 + e_i^2 / c^2); w_i the fixed pair weights (weights[k] for idx[k]; 1
// without them); analytic Jacobian in (rotation vector applied on the left, t)
// (relpose_residual_jacobian).
inline double refine_relpose(const RelposeData& D, const std::vector<int64_t>& idx, int iterations,
                             double loss_scale, Pose* pose, const std::vector<double>* weights = nullptr) {
  const int64_t n = static_cast<int64_t>(idx.size());
  const double c2 = loss_scale * loss_scale;
  auto pair_weight = [&](int64_t k) { return weights ? (*weights)[static_cast<size_t>(k)] : 1.0; };
  Eigen::VectorXd r(n), rp(n);
  // the residual is blind to cheirality (a mirrored pose fits as well), so a step may not
  // put more pairs behind a camera: with a free scale (central data) LM could else jump to -t
  int64_t n_behind = 0;
  auto eval = [&](const Pose& p, Eigen::VectorXd* out, int64_t* behind_count = nullptr) {
    double cost = 0.0;
    bool behind;
    int64_t nb = 0;
    for (int64_t k = 0; k < n; ++k) {
      (*out)(k) = relpose_residual(D, p, idx[k], &behind);
      const double e2 = (*out)(k) * (*out)(k);
      cost += pair_weight(k) * (c2 * std::log1p(e2 / c2));
      nb += behind;
    }
    if (behind_count) *behind_count = nb;
    return cost;
  };
  auto perturb = [](const Pose& p, const Eigen::Matrix<double, 6, 1>& dx) {
    return Pose{so3_exp(dx.head<3>()) * p.R, p.t + dx.tail<3>()};
  };
  double cost = eval(*pose, &r, &n_behind);
  double lambda = 1e-4;
  for (int it = 0; it < iterations && n >= 6; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero(), Jk;
    bool behind;
    for (int64_t k = 0; k < n; ++k) {
      const double rk = relpose_residual_jacobian(D, *pose, idx[k], &behind, &Jk);
      const double wk = pair_weight(k) * (1.0 / (1.0 + rk * rk / c2));
      H.selfadjointView<Eigen::Lower>().rankUpdate(Jk, wk);
      g += (wk * rk) * Jk;
    }
    H = H.selfadjointView<Eigen::Lower>();
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> Hd = H;
      Hd.diagonal() += lambda * (H.diagonal().array() + 1e-12).matrix();
      const Eigen::Matrix<double, 6, 1> dx = -Hd.ldlt().solve(g);
      const Pose cand = perturb(*pose, dx);
      int64_t nb = 0;
      const double cc = eval(cand, &rp, &nb);
      if (cc < cost && nb <= n_behind) {
        const double rel = (cost - cc) / std::max(cost, 1e-300);
        *pose = cand; r = rp; cost = cc; n_behind = nb; lambda = std::max(lambda * 0.1, 1e-12); improved = true;
        if (rel < 1e-12) return cost;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  return cost;
}

// The 24 rotations of the cube (signed permutation matrices with determinant 1), identity first.
inline const std::array<Eigen::Matrix3d, 24>& cube_rotations() {
  static const std::array<Eigen::Matrix3d, 24> rots = [] {
    std::array<Eigen::Matrix3d, 24> out;
    const int perms[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {0, 2, 1}, {2, 1, 0}, {1, 0, 2}};
    size_t c = 0;
    for (const auto& pm : perms)
      for (int signs = 0; signs < 8; ++signs) {
        Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
        for (int r = 0; r < 3; ++r) M(r, pm[r]) = (signs >> r) & 1 ? -1.0 : 1.0;
        if (M.determinant() > 0) out[c++] = M;
      }
    return out;
  }();
  return rots;
}

// 1.4826 x the median absolute error of the pairs idx (the standard deviation for Gaussian
// errors, insensitive to a minority of outliers).
inline double robust_sigma(const RelposeData& D, const Pose& p, const std::vector<int64_t>& idx) {
  std::vector<double> a(idx.size());
  bool behind;
  for (size_t k = 0; k < idx.size(); ++k) a[k] = std::abs(relpose_residual(D, p, idx[k], &behind));
  if (a.empty()) return 0.0;
  std::nth_element(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2), a.end());
  return 1.4826 * a[a.size() / 2];
}

struct RelposeEstimator {
  using Model = Pose;  // normalised frame
  const RelposeData* D;
  RelDegeneracy mode;
  int lo_iterations;
  double tau2;
  int minimal_pairs;        // > 0: near-minimal sampler (generic data only)
  const Pose* best = nullptr;  // RANSAC's best model so far (non-finite R before the first)
  const RelposePairGroups* groups = nullptr;  // set: the 5 + 1 sampler (pairs grouped by camera)
  mutable int64_t calls = 0;   // samples solved so far (cycles the extra start)

  bool minimal() const { return mode == RelDegeneracy::none && minimal_pairs > 0; }
  bool five_one() const { return groups != nullptr; }
  int solver_pairs() const { return five_one() ? 6 : minimal() ? minimal_pairs : relpose_min_pairs(mode); }
  // The solver's pairs plus one probe pair: a model is kept only if the probe is an inlier
  // (the T(1,1) pre-test of Matas & Chum 2004). Counting the probe in the sample size keeps
  // the adaptive iteration bound exact: a sample passes iff all of its pairs are inliers.
  // The 5 + 1 sampler has no probe: its models are few and cheap, and at 30 % inliers a
  // seventh pair would triple the samples needed.
  int sample_size() const { return solver_pairs() + (five_one() ? 0 : 1); }
  int64_t num_data() const { return D->size(); }
  void draw_sample(std::mt19937_64& gen, int64_t* out) const {
    if (five_one()) draw_5p1_sample(*groups, gen, out);
    else detail::draw_sample(gen, D->size(), sample_size(), out);
  }
  void generate_models(const int64_t* sample, std::vector<Pose>* models) const {
    models->clear();
    const int s = solver_pairs();
    if (five_one()) {
      std::array<Pose, 10> poses;
      // the scale pair in front (a pre-test on the unpolished pose, so that the ~98 % of
      // candidates it rejects are not polished), then again on the polished pose
      struct Pair { const RelposeData* D; int64_t j; } const pre{D, sample[5]};
      auto in_front = [](const Pose& m, const void* p) {
        const Pair& q = *static_cast<const Pair*>(p);
        return relpose_squared_error(*q.D, m, q.j) < kBehind;
      };
      const int np = gen_relpose_5p1pt(*D, sample, groups->centre[static_cast<size_t>(groups->group[sample[0]])], &poses,
                                       in_front, &pre);
      for (int k = 0; k < np; ++k)
        if (squared_error(poses[k], sample[5]) < kBehind) models->push_back(poses[k]);
      return;
    }
    if (!minimal()) {
      const Relpose17Result r = gen_relpose_17pt(*D, sample, s, false);
      if (!r.success) return;
      const Pose m = D->to_normalised(r.pose);
      if (squared_error(m, sample[s]) < tau2) models->push_back(m);
      return;
    }
    Eigen::Vector3d d1[kMinimalRelposeMaxPairs], m1[kMinimalRelposeMaxPairs];
    Eigen::Vector3d d2[kMinimalRelposeMaxPairs], m2[kMinimalRelposeMaxPairs];
    for (int k = 0; k < s; ++k) {
      const int64_t i = sample[k];
      d1[k] = D->d1[i]; m1[k] = D->m1[i]; d2[k] = D->d2[i]; m2[k] = D->m2[i];
    }
    // starts: the best model so far (once there is one), the identity, and one of the 23
    // other rotations of the cube group in turn (every rotation lies within 62.8 deg of one
    // of the 24, so large rotations are reached too; docs/relative_pose.md)
    Eigen::Matrix3d starts[3];
    int ns = 0;
    if (best != nullptr && best->R.allFinite()) starts[ns++] = best->R;
    starts[ns++] = Eigen::Matrix3d::Identity();
    const std::array<Eigen::Matrix3d, 24>& cube = cube_rotations();
    starts[ns++] = cube[1 + static_cast<size_t>(calls++ % 23)];
    for (int j = 0; j < ns; ++j) {
      const MinimalRelposeResult r = gen_relpose_minimal(d1, m1, d2, m2, s, starts[j]);
      if (!r.converged || !r.pose.t.allFinite()) continue;
      bool in_front = true;
      for (int k = 0; k < s && in_front; ++k) in_front = squared_error(r.pose, sample[k]) < kBehind;
      if (in_front && squared_error(r.pose, sample[s]) < tau2) { models->push_back(r.pose); return; }
    }
  }
  double squared_error(const Pose& m, int64_t i) const { return relpose_squared_error(*D, m, i); }
  // The scale of a 5 + 1 model along its camera's translation direction, chosen by consensus
  // of all pairs outside that camera (the group holding most of the model's inliers): with R and
  // u fixed, t = l u + c - R c, pair i meets its ray at l_i (GEC linear in l) and stays within
  // tau over l_i +- tau / |de_i/dl| (first order); the l inside most intervals wins (a sweep),
  // if it scores better. One pair fixes a 5 + 1 sample's scale, often badly under noise: this
  // lets an all-inlier sample reach the pose from the first LO.
  void rescale_by_consensus(const std::vector<int64_t>& inliers, Pose* m) const {
    const RelposePairGroups& G = *groups;
    std::vector<int64_t> cnt(G.members.size(), 0);
    for (int64_t i : inliers)
      if (G.group[i] >= 0) ++cnt[static_cast<size_t>(G.group[i])];
    const int32_t g = static_cast<int32_t>(std::max_element(cnt.begin(), cnt.end()) - cnt.begin());
    const Eigen::Matrix3d& R = m->R;
    const Eigen::Vector3d shift = G.centre[static_cast<size_t>(g)] - R * G.centre[static_cast<size_t>(g)];
    const double l0 = (m->t - shift).norm();
    if (!(l0 > 0)) return;
    const Eigen::Vector3d u = (m->t - shift) / l0;
    const double tau = std::sqrt(tau2);
    std::vector<std::pair<double, int>> ev;
    ev.reserve(2 * static_cast<size_t>(D->size()));
    for (int64_t i = 0; i < D->size(); ++i) {
      if (G.group[i] == g) continue;
      const Eigen::Vector3d Rd1 = R * D->d1[i];
      const Eigen::Vector3d ni = Rd1.cross(D->d2[i]);
      const double den = u.dot(ni);
      if (!(std::abs(den) > 1e-9 * ni.norm())) continue;
      const double li = -(D->d2[i].dot(R * D->m1[i]) + D->m2[i].dot(Rd1) + shift.dot(ni)) / den;
      if (!(li > 0) || !std::isfinite(li)) continue;
      const double h = 1e-3 * li;
      const double e2 = squared_error(Pose{R, (li + h) * u + shift}, i);
      if (!(e2 > 0) || e2 >= kBehind) continue;
      const double half = tau * h / std::sqrt(e2);
      ev.emplace_back(li - half, 1);
      ev.emplace_back(li + half, -1);
    }
    if (ev.empty()) return;
    std::sort(ev.begin(), ev.end(), [](const auto& a, const auto& b) { return a.first < b.first || (a.first == b.first && a.second > b.second); });
    int cur = 0, best_count = 0;
    double best_l = l0;
    for (size_t k = 0; k + 1 < ev.size(); ++k) {
      cur += ev[k].second;
      if (cur > best_count) { best_count = cur; best_l = 0.5 * (ev[k].first + ev[k + 1].first); }
    }
    const Pose cand{R, best_l * u + shift};
    int64_t n_old = 0, n_new = 0;
    if (msac_score(*this, cand, tau2, &n_new) < msac_score(*this, *m, tau2, &n_old)) *m = cand;
  }
  void refine(const std::vector<int64_t>& inliers, Pose* m) const {
    if (!five_one()) {
      refine_relpose(*D, inliers, lo_iterations, std::sqrt(tau2), m);
      return;
    }
    // a 5 + 1 model's scale rests on one pair, so its first inliers are mostly those of one
    // camera: rescale by consensus, then re-select and refine while the inlier set grows
    rescale_by_consensus(inliers, m);
    std::vector<int64_t> cur;
    collect_inliers(*this, *m, tau2, &cur);
    size_t prev = 0;
    for (int round = 0; round < 4 && cur.size() > prev; ++round) {
      prev = cur.size();
      refine_relpose(*D, cur, lo_iterations, std::sqrt(tau2), m);
      collect_inliers(*this, *m, tau2, &cur);
    }
  }
};

}  // namespace detail

// Relative standard deviation of the metric scale of p (cam2_from_cam1 in the normalised frame
// of D) on the pairs idx: the Gauss-Newton covariance s^2 (J^T J)^-1 of the residuals
// relpose_residual, with s^2 = |r|^2 / (n - 6) their variance, in the frame of these pairs'
// origins (origin_frame: centroid, RMS distance), projected on the direction of t there and
// divided by |t|. inf for 6 pairs or fewer, coincident origins, t = 0 or a singular J^T J.
double relpose_scale_sigma(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p);

// The pairs of idx whose own Gauss-Newton share of the relative scale at p, |g . J_k| |r_k|
// with g the scale's gradient through the normal equations, exceeds max_share times the scale's
// standard deviation (relpose_scale_sigma): the pairs that alone move a weakly observed scale.
// Empty where relpose_scale_sigma is inf.
std::vector<int64_t> relpose_scale_influential(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p,
                                               double max_share);

// Both of the above from one covariance: sigma (inf as there), the influential pairs (empty
// where sigma is inf), the origin frame of the pairs idx that the covariance was taken in
// (origin_frame; default for 6 pairs or fewer) and the scale's profile there: the step of
// (rotation vector on the left, t in that frame) per unit of relative scale along which the
// other parameters follow the scale through the normal equations (zero where sigma is inf).
struct ScaleStats {
  double sigma = std::numeric_limits<double>::infinity();
  std::vector<int64_t> influential;
  OriginFrame frame;
  Eigen::Matrix<double, 6, 1> profile = Eigen::Matrix<double, 6, 1>::Zero();
};
ScaleStats relpose_scale_stats(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p,
                               double max_share);

// Whether the scale at p hinges on one pair outside the pairs idx (p cam2_from_cam1 in the
// normalised frame of D, stats = relpose_scale_stats(D, idx, p, .), window2 the squared error
// bound of idx): the pairs outside whose residual the scale's profile zeroes within a relative
// scale change of 0.5 (first order; at most the 3 nearest) are each a start: the pose moved
// along the profile, refitted (LM, Cauchy scale loss_scale) on the pairs within window2 there and
// the contesting pair. The largest relative change of the scale to a refit that takes the pair
// in, fits all pairs about as well as p (its sum of min(e^2, window2) within one window2 of
// p's) and determines the scale with at most a third of stats.sigma (the one pair then carries
// most of the scale's information); 0 where no start does. iterations: the refits' LM bound.
double relpose_contested_scale_shift(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p,
                                     const ScaleStats& stats, double window2, double loss_scale, int iterations);

// The final fit of the estimator (p cam2_from_cam1 in the normalised frame of D, refined in
// place), EM on a mixture of inliers, whose residual e is Gaussian of the noise sigma, and chance
// pairs (wrong matches), whose e is locally uniform around 0 with a density counted in the band
// 5-15 sigma where no inlier lies. Each round takes the pairs within max(tau, 4 sigma), weighs
// each by its posterior probability of being an inlier, g / (g + beta) with g = exp(-e^2 / 2
// sigma^2) and beta the chance density over the inliers' density at e = 0, refits the pose on
// the weighted Cauchy loss of scale tau (refine_relpose with these pair weights; LM, at most
// iterations; the inliers' own heavy tail keeps the Cauchy loss) and takes sigma as the
// posterior-weighted RMS residual, until sigma settles (1e-3 relative; at most 10 rounds). sigma
// starts as the robust sigma of the pairs within tau. Returns the last sigma; NaN where it did
// not run (fewer than 7 pairs within tau) and p is unchanged.
double relpose_refine_mixture(const RelposeData& D, double tau, int iterations, Pose* p);

// The robust estimator on prepared data (see prepare_relpose_data).
RelativePoseEstimate estimate_relative_pose(const RelposeData& D, const RelativePoseOptions& opt);

}  // namespace raycam
