// SPDX-License-Identifier: BSD-3-Clause
// The robust generalized relative pose: see raycam/relative_pose.h. Out of line so that the
// RANSAC and its solvers compile in this file only (issue 14).
#include "raycam/relative_pose.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <vector>

namespace raycam {

namespace {
constexpr double kRefineWindowSigmas = 4.0;
// a pair whose own Gauss-Newton share of the scale exceeds this many standard deviations of
// the scale is left out of the stability refit (relpose_scale_influential)
constexpr double kMaxScaleShare = 0.4;
// relpose_contested_scale_shift: the largest first-order relative scale change that a
// contesting pair may need, how many pairs are tried, and the factor by which the refit to it
// must shrink the scale's standard deviation
constexpr double kMaxContestScale = 0.5;
constexpr int kContestPairs = 3;
constexpr double kContestInformation = 3.0;
// relpose_refine_mixture: the band (in noise sigmas) where the chance pairs' density is counted
// (an inlier lies beyond 5 sigma with probability 6e-7), and the EM rounds' bound
constexpr double kChanceBandSigmas[2] = {5.0, 15.0};
constexpr int kMixtureRounds = 10;
constexpr double kMixtureTolerance = 1e-3;  // relative change of sigma that ends the rounds
constexpr double kSqrt2Pi = 2.5066282746310002;

// The pairs idx of D in the frame f (origins centred and divided by its unit, directions, ray
// scales and covariances as they are), and a pose between the normalised frame of D and f.
RelposeData in_frame(const RelposeData& D, const std::vector<int64_t>& idx, const OriginFrame& f) {
  const size_t n = idx.size();
  RelposeData L;
  for (auto* v : {&L.o1, &L.d1, &L.o2, &L.d2}) v->resize(n);
  if (!D.k1sq.empty()) L.k1sq.resize(n);
  if (!D.k2sq.empty()) L.k2sq.resize(n);
  if (!D.cov1.empty()) L.cov1.resize(n);
  if (!D.cov2.empty()) L.cov2.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const int64_t i = idx[k];
    L.o1[k] = (D.o1[i] - f.shift) / f.scale;
    L.o2[k] = (D.o2[i] - f.shift) / f.scale;
    L.d1[k] = D.d1[i];
    L.d2[k] = D.d2[i];
    if (!D.k1sq.empty()) L.k1sq[k] = D.k1sq[i];
    if (!D.k2sq.empty()) L.k2sq[k] = D.k2sq[i];
    if (!D.cov1.empty()) L.cov1[k] = D.cov1[static_cast<size_t>(i)];
    if (!D.cov2.empty()) L.cov2[k] = D.cov2[static_cast<size_t>(i)];
  }
  return L;
}
Pose pose_in_frame(const Pose& p, const OriginFrame& f) { return Pose{p.R, (p.t - f.shift + p.R * f.shift) / f.scale}; }
Pose pose_from_frame(const Pose& q, const OriginFrame& f) { return Pose{q.R, f.scale * q.t + f.shift - q.R * f.shift}; }

// The pairs idx in their own frame (origin_frame: the residual is invariant to it, the
// parametrisation of the rotation not): residuals r, Jacobians J (6 x n), the pose's t there,
// and H = J J^T. ok false for 6 pairs or fewer or coincident origins.
struct ScaleFit {
  bool ok = false;
  OriginFrame frame;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J;
  Eigen::VectorXd r;
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
};

ScaleFit scale_fit(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p) {
  ScaleFit out;
  const int64_t n = static_cast<int64_t>(idx.size());
  if (n <= 6) return out;
  out.frame = origin_frame(n, [&](int64_t k) { return D.o1[idx[k]]; }, [&](int64_t k) { return D.o2[idx[k]]; });
  const OriginFrame& f = out.frame;
  if (f.coincident) return out;  // no metric unit
  const RelposeData L = in_frame(D, idx, f);
  const Pose q = pose_in_frame(p, f);
  out.J.resize(6, n);
  out.r.resize(n);
  Eigen::Matrix<double, 6, 1> Jk;
  bool behind;
  for (int64_t k = 0; k < n; ++k) {
    out.r[k] = detail::relpose_residual_jacobian(L, q, k, &behind, &Jk);
    out.J.col(k) = Jk;
    out.H.selfadjointView<Eigen::Lower>().rankUpdate(Jk);
  }
  out.H = out.H.selfadjointView<Eigen::Lower>();
  out.t = q.t;
  out.ok = true;
  return out;
}

// H^-1 [0; t / |t|] / |t|: the gradient of the relative scale |t| / |t0| through the normal
// equations (a pair's Gauss-Newton step moves the scale by g . J_k r_k). false where H is
// singular or t = 0.
bool scale_gradient(const ScaleFit& F, Eigen::Matrix<double, 6, 1>* g) {
  const double norm_t = F.t.norm();
  if (!(norm_t > 0)) return false;
  const Eigen::FullPivLU<Eigen::Matrix<double, 6, 6>> lu(F.H);
  if (!lu.isInvertible()) return false;
  Eigen::Matrix<double, 6, 1> v;
  v << Eigen::Vector3d::Zero(), F.t / (norm_t * norm_t);
  *g = lu.solve(v);
  return true;
}

}  // namespace

// (relative_pose.h) The Cauchy loss at tau alone keeps the chance pairs inside a wide threshold
// (3-4 px at 1 px noise) at weight 0.5-1, and at 70 % outliers they hold the weak scale off; the
// posterior takes them down where the chance density is high and leaves the fit alone where it
// is low (benchmarks/RESULTS.md, branch w-relwin). (Noise-free data: sigma is floored at 1e-6 tau
// as in the passes before.)
double relpose_refine_mixture(const RelposeData& D, double tau, int iterations, Pose* best) {
  const int64_t n = D.size();
  std::vector<double> e2(static_cast<size_t>(n));
  std::vector<int64_t> win;
  for (int64_t i = 0; i < n; ++i) e2[i] = detail::relpose_squared_error(D, *best, i);
  for (int64_t i = 0; i < n; ++i)
    if (e2[i] < tau * tau) win.push_back(i);
  if (win.size() < 7) return std::numeric_limits<double>::quiet_NaN();
  std::vector<double> a(win.size());
  for (size_t k = 0; k < win.size(); ++k) a[k] = e2[win[k]];
  std::nth_element(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2), a.end());
  double sigma = std::max(1.4826 * std::sqrt(a[a.size() / 2]), 1e-6 * tau);
  for (int round = 0; round < kMixtureRounds; ++round) {
    const double s2 = sigma * sigma, w2 = std::max(tau * tau, kRefineWindowSigmas * kRefineWindowSigmas * s2);
    const double lo2 = kChanceBandSigmas[0] * kChanceBandSigmas[0] * s2, hi2 = kChanceBandSigmas[1] * kChanceBandSigmas[1] * s2;
    int64_t band = 0;
    win.clear();
    for (int64_t i = 0; i < n; ++i) {
      band += e2[i] >= lo2 && e2[i] < hi2;
      if (e2[i] < w2) win.push_back(i);
    }
    // chance pairs per sigma of the signed residual, and the inliers in the window less them
    const double chance = static_cast<double>(band) / (2.0 * (kChanceBandSigmas[1] - kChanceBandSigmas[0]));
    const double inliers = static_cast<double>(win.size()) - chance * 2.0 * std::sqrt(w2 / s2);
    if (win.size() < 7 || !(inliers > 6.0)) break;
    // E step: the posterior inlier probabilities; M step: the pose, then sigma
    const double beta = chance * kSqrt2Pi / inliers;
    std::vector<double> w(win.size());
    for (size_t k = 0; k < win.size(); ++k) {
      const double g = std::exp(-0.5 * e2[win[k]] / s2);
      w[k] = g / (g + beta);
    }
    detail::refine_relpose(D, win, iterations, tau, best, &w);
    double sw = 0.0, swe = 0.0;
    for (int64_t i = 0; i < n; ++i) e2[i] = detail::relpose_squared_error(D, *best, i);
    for (size_t k = 0; k < win.size(); ++k) {
      sw += w[k];
      swe += w[k] * e2[win[k]];
    }
    if (!(sw > 0)) break;
    const double next = std::max(std::sqrt(swe / sw), 1e-6 * tau);
    const bool settled = std::abs(next / sigma - 1.0) < kMixtureTolerance;
    sigma = next;
    if (settled) break;
  }
  return sigma;
}

ScaleStats relpose_scale_stats(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p,
                               double max_share) {
  ScaleStats out;
  const ScaleFit F = scale_fit(D, idx, p);
  out.frame = F.frame;
  Eigen::Matrix<double, 6, 1> g;
  if (!F.ok || !scale_gradient(F, &g)) return out;
  const double s2 = F.r.squaredNorm() / static_cast<double>(F.r.size() - 6);
  const double var = s2 * g.dot(F.H * g);
  if (!(var >= 0 && std::isfinite(var))) return out;
  out.sigma = std::sqrt(var);
  out.profile = g / g.tail<3>().dot(F.t / F.t.squaredNorm());  // g / (u . g), u = [0; t / |t|^2]
  for (size_t k = 0; k < idx.size(); ++k)
    if (std::abs(g.dot(F.J.col(static_cast<Eigen::Index>(k))) * F.r[static_cast<Eigen::Index>(k)]) > max_share * out.sigma)
      out.influential.push_back(idx[k]);
  return out;
}

double relpose_scale_sigma(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p) {
  return relpose_scale_stats(D, idx, p, std::numeric_limits<double>::infinity()).sigma;
}

std::vector<int64_t> relpose_scale_influential(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p,
                                               double max_share) {
  return relpose_scale_stats(D, idx, p, max_share).influential;
}

double relpose_contested_scale_shift(const RelposeData& D, const std::vector<int64_t>& idx, const Pose& p,
                                     const ScaleStats& stats, double window2, double loss_scale, int iterations) {
  if (!std::isfinite(stats.sigma)) return 0.0;
  const OriginFrame& f = stats.frame;
  const int64_t n = D.size();
  std::vector<char> in(static_cast<size_t>(n), 0);
  for (const int64_t i : idx) in[static_cast<size_t>(i)] = 1;
  std::vector<int64_t> outside;
  for (int64_t i = 0; i < n; ++i)
    if (!in[static_cast<size_t>(i)]) outside.push_back(i);
  const RelposeData L = in_frame(D, outside, f);
  const Pose q = pose_in_frame(p, f);
  std::vector<std::pair<double, int64_t>> starts;  // (first-order relative scale change, pair)
  Eigen::Matrix<double, 6, 1> Jk;
  bool behind;
  for (size_t k = 0; k < outside.size(); ++k) {
    const double r = detail::relpose_residual_jacobian(L, q, static_cast<int64_t>(k), &behind, &Jk);
    const double ds = -r / Jk.dot(stats.profile);
    if (!behind && std::abs(ds) < kMaxContestScale) starts.emplace_back(ds, outside[k]);
  }
  const size_t m = std::min<size_t>(starts.size(), kContestPairs);
  std::partial_sort(starts.begin(), starts.begin() + static_cast<std::ptrdiff_t>(m), starts.end(),
                    [](const auto& a, const auto& b) { return std::abs(a.first) < std::abs(b.first); });
  // the sum of min(e^2, window2) over all pairs at x, and the pairs within window2 (one pass)
  auto score_window = [&](const Pose& x, std::vector<int64_t>* w) {
    double sc = 0.0;
    w->clear();
    for (int64_t i = 0; i < n; ++i) {
      const double e2 = detail::relpose_squared_error(D, x, i);
      sc += std::min(e2, window2);
      if (e2 < window2) w->push_back(i);
    }
    return sc;
  };
  auto length = [&](const Pose& x) { return pose_in_frame(x, f).t.norm(); };
  std::vector<int64_t> pairs;
  const double score0 = score_window(p, &pairs), length0 = length(p);
  double shift = 0.0;
  for (size_t s = 0; s < m; ++s) {
    const auto [ds, k] = starts[s];
    const Eigen::Matrix<double, 6, 1> step = ds * stats.profile;
    Pose alt = pose_from_frame(Pose{detail::so3_exp(step.head<3>()) * q.R, q.t + step.tail<3>()}, f);
    score_window(alt, &pairs);
    if (!std::binary_search(pairs.begin(), pairs.end(), k)) pairs.insert(std::lower_bound(pairs.begin(), pairs.end(), k), k);
    detail::refine_relpose(D, pairs, iterations, loss_scale, &alt);
    if (!(detail::relpose_squared_error(D, alt, k) < window2) || score_window(alt, &pairs) > score0 + window2) continue;
    if (!(relpose_scale_sigma(D, pairs, alt) * kContestInformation <= stats.sigma)) continue;
    shift = std::max(shift, std::abs(length(alt) / length0 - 1.0));
  }
  return shift;
}

RelativePoseEstimate estimate_relative_pose(const RelposeData& D, const RelativePoseOptions& opt) {
  RelativePoseEstimate out;
  const int64_t n = D.size();
  std::vector<int64_t> all(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) all[i] = i;
  out.degeneracy = relpose_degeneracy(D, all.data(), n);
  out.inliers.assign(static_cast<size_t>(n), 0);
  if (out.degeneracy == RelDegeneracy::unobservable) return out;
  Pose best;
  best.R.setConstant(std::numeric_limits<double>::quiet_NaN());
  if (opt.minimal_pairs != 0 && (opt.minimal_pairs < 6 || opt.minimal_pairs > detail::kMinimalRelposeMaxPairs))
    throw std::invalid_argument("estimate_relative_pose: minimal_pairs must be 0 (17-point sampler) or in [6, 16]");
  // the 5 + 1 sampler when most pairs stay inside one camera (a few matches across cameras
  // make the data generic, not the 6-pair sampler's ground) and a 5 + 1 sample exists
  RelposePairGroups groups;
  // (sampler "17pt", minimal_pairs = 0, keeps the 17-point sampler on generic data)
  if (out.degeneracy == RelDegeneracy::locally_central || (out.degeneracy == RelDegeneracy::none && opt.minimal_pairs > 0))
    groups = group_relpose_pairs(D);
  const bool use_5p1 = groups.usable() && 2 * groups.num_grouped >= n;
  // where the per-ray scales or covariances weigh (RelativePoseOptions::scales_in): the search on
  // S, the final stage's selections of pairs, reported inliers and scale tests on F (each the
  // plain angle where they do not weigh there), the refinement's residuals on D
  using ScalesIn = RelativePoseOptions::ScalesIn;
  RelposeData plain;
  const bool weighted = !(D.k1sq.empty() && D.k2sq.empty() && !detail::has_covariances(D));
  const bool plain_search = weighted && opt.scales_in != ScalesIn::all;
  const bool plain_final = weighted && opt.scales_in == ScalesIn::refinement;
  if (plain_search) {
    plain = D;
    plain.k1sq.clear();
    plain.k2sq.clear();
    plain.cov1.clear();
    plain.cov2.clear();
  }
  const RelposeData& S = plain_search ? plain : D;
  const RelposeData& F = plain_final ? plain : D;
  const detail::RelposeEstimator est{&S, out.degeneracy, opt.lo_iterations, opt.max_error_rad * opt.max_error_rad,
                                     opt.minimal_pairs, &best, use_5p1 ? &groups : nullptr};
  RansacOptions ro;
  ro.max_iterations = opt.max_iterations;
  ro.min_iterations = opt.min_iterations;
  ro.max_error = opt.max_error_rad;
  ro.success_prob = opt.success_prob;
  ro.seed = opt.seed;
  ro.final_refinement = false;
  ro.noise_corrected_ratio = opt.noise_corrected_ratio;
  out.stats = ransac(est, ro, &best);
  if (!out.stats.success) return out;
  const auto t_final = std::chrono::steady_clock::now();
  const double tau2 = opt.max_error_rad * opt.max_error_rad;
  std::vector<int64_t> inl;
  auto score = [&](const Pose& m) {
    double sc = 0.0;
    for (int64_t i = 0; i < n; ++i) sc += std::min(detail::relpose_squared_error(F, m, i), tau2);
    return sc;
  };
  // The refinement's pairs: those within max(tau, 4 sigma) of the model, sigma the noise level
  // (robust sigma of the inliers at tau). A threshold near the noise level (1 px threshold,
  // 1 px noise) leaves a fifth of the true inliers outside it, and the cut-off ones are the
  // pairs whose errors pull the weak rotation/scale direction back; the Cauchy losses below
  // keep the few chance pairs of the wider window at low weight. No change when tau >= 4 sigma.
  // (benchmarks/RESULTS.md, branch w-relpose3: 1 px, 70 % outliers.)
  double window2 = tau2;
  auto select = [&](double e2_max) {
    inl.clear();
    for (int64_t i = 0; i < n; ++i)
      if (detail::relpose_squared_error(F, best, i) < e2_max) inl.push_back(i);
  };
  for (int pass = 0; pass < 2; ++pass) {  // refine, re-select inliers, refine again
    select(tau2);
    if (static_cast<int>(inl.size()) < relpose_min_pairs(est.mode)) break;
    if (pass == 0) {
      const double sigma = detail::robust_sigma(F, best, inl);
      window2 = std::max(tau2, kRefineWindowSigmas * kRefineWindowSigmas * sigma * sigma);
    }
    if (window2 > tau2) select(window2);
    // Pass 0 uses a Cauchy scale at the noise level (robust sigma of the inliers' errors), so
    // that the few outliers straddling the threshold get little weight: with the loose scale
    // tau they can drag the weakly constrained rotation/scale direction into a
    // self-consistent wrong fit. Pass 1 refines on the re-selected inliers with scale tau.
    // (floored so that noise-free data keep a well-defined loss)
    const double c = pass == 0 ? std::clamp(detail::robust_sigma(D, best, inl), 1e-6 * opt.max_error_rad, opt.max_error_rad)
                               : opt.max_error_rad;
    // the linear solver on all inliers is a second start: LM from a minimal sample's model
    // can stop in a worse local minimum when the scale is weakly constrained
    const Relpose17Result lin = gen_relpose_17pt(D, inl.data(), static_cast<int64_t>(inl.size()), false);
    detail::refine_relpose(D, inl, opt.refine_iterations, c, &best);
    if (lin.success) {
      Pose alt = D.to_normalised(lin.pose);
      detail::refine_relpose(D, inl, opt.refine_iterations, c, &alt);
      if (score(alt) < score(best)) best = alt;
    }
  }
  relpose_refine_mixture(D, opt.max_error_rad, opt.refine_iterations, &best);
  double ss = 0.0;
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double e2 = detail::relpose_squared_error(F, best, i);
    if (e2 < tau2) { out.inliers[i] = 1; ss += e2; ++count; }
  }
  out.stats.num_inliers = count;
  out.stats.inlier_ratio = n ? static_cast<double>(count) / static_cast<double>(n) : 0.0;
  out.rms_error_rad = count ? std::sqrt(ss / static_cast<double>(count)) : out.rms_error_rad;
  // Classification and scale observability on the final inliers.
  inl.clear();
  for (int64_t i = 0; i < n; ++i)
    if (out.inliers[i]) inl.push_back(i);
  out.degeneracy = relpose_degeneracy(D, inl.data(), static_cast<int64_t>(inl.size()));
  if (out.degeneracy == RelDegeneracy::central || out.degeneracy == RelDegeneracy::unobservable) {
    out.scale_observable = false;
    if (out.degeneracy == RelDegeneracy::central) {
      // unit distance between the centres, as the 8-point solver reports
      Pose p = D.to_original(best);
      const Eigen::Vector3d c1 = D.scale * D.side1.center + D.shift, c2 = D.scale * D.side2.center + D.shift;
      const Eigen::Vector3d b = p.t + p.R * c1 - c2;
      if (b.norm() > 0) p.t += b / b.norm() - b;
      best = D.to_normalised(p);
    }
  } else {
    Eigen::Vector3d t;
    detail::solve_translation(D, inl.data(), static_cast<int64_t>(inl.size()), best.R, &t, &out.scale_observable);
  }
  if (out.scale_observable) {
    // The scale's standard deviation on the pairs the refinement fitted (its window), not on
    // the inliers inside tau: at a threshold near the noise level (1 px, 1 px) those are a
    // truncated sample whose residual variance, and so sigma, comes out 1.5x too small
    // (benchmarks/RESULTS.md, branch w-relpose4). On the plain angle where the scales weigh in
    // the refinement only, as the significance test counts.
    select(window2);
    out.scale_pairs = inl;
    const ScaleStats stats = relpose_scale_stats(F, inl, best, kMaxScaleShare);  // one covariance for both
    out.scale_sigma = stats.sigma;
    // Whether the scale hinges on a few pairs: refit without those that alone move it by more
    // than kMaxScaleShare of its sigma, and report how far the scale moves (the pose stays:
    // leaving such pairs out of the estimate raised the grid's scale medians 10-21 %). A few
    // chance pairs inside the window can hold a weakly observed scale in a wrong basin with a
    // small sigma (surround rig, 3 px, 70 % outliers: 59 % off at sigma 0.018, 6 % off
    // without them; benchmarks/RESULTS.md, branch w-relpose4).
    const std::vector<int64_t>& drop = stats.influential;
    if (std::isfinite(out.scale_sigma)) {
      out.scale_shift = out.scale_shift_influential = 0.0;
      out.scale_refit_sigma = out.scale_sigma;
    }
    if (std::isfinite(out.scale_sigma) && !drop.empty()) {
      std::vector<int64_t> keep;
      std::set_difference(inl.begin(), inl.end(), drop.begin(), drop.end(), std::back_inserter(keep));
      Pose alt = best;
      detail::refine_relpose(D, keep, opt.refine_iterations, opt.max_error_rad, &alt);
      // (lengths in the frame of these pairs, built once by the covariance)
      auto length = [&](const Pose& q) { return pose_in_frame(q, stats.frame).t.norm(); };
      out.scale_shift = out.scale_shift_influential = std::abs(length(alt) / length(best) - 1.0);
      // the claim must hold without them too: their refit's sigma (surround rig, 3 px, 70 %
      // outliers: 25 % off at sigma 0.060, shift 0.113, and sigma 0.090 without them;
      // benchmarks/RESULTS.md, branch w-relfail)
      out.scale_refit_sigma = relpose_scale_sigma(F, keep, alt);
    }
    // Whether one pair outside the window holds another scale that fits as well (surround rig,
    // 3 px, 70 % outliers: 20 % off at sigma 0.052 with no cross-camera inlier; the one true
    // cross-camera pair, 21 px off, fits a scale 17 % away as well and with sigma 0.006 there).
    if (std::isfinite(out.scale_sigma)) {
      out.scale_shift_contested = relpose_contested_scale_shift(F, inl, best, stats, window2, opt.max_error_rad,
                                                                opt.refine_iterations);
      out.scale_shift = std::max(out.scale_shift, out.scale_shift_contested);
    }
  }
  out.pose = D.to_original(best);
  out.success = count >= relpose_min_pairs(est.mode);
  out.final_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_final).count();
  return out;
}

}  // namespace raycam
