// SPDX-License-Identifier: BSD-3-Clause
// LO-RANSAC with MSAC scoring, generic over an estimator.
//
// Estimator concept (all methods const, no allocation in the hot loop where avoidable):
//   using Model = ...;                                   // e.g. raycam::Pose
//   int sample_size() const;                              // minimal sample size
//   int64_t num_data() const;                             // number of correspondences
//   void generate_models(const int64_t* sample, std::vector<Model>* models) const;
//                                                         // clear *models, append 0..k models
//   double squared_error(const Model& m, int64_t i) const;  // residual^2 of datum i
//   void refine(const std::vector<int64_t>& inliers, Model* m) const;
//                                                         // local optimisation on the inliers
//                                                         // (may leave *m unchanged)
// Optional:
//   void draw_sample(std::mt19937_64& gen, int64_t* out) const;
//                                                         // a structured sample of sample_size()
//                                                         // distinct indices (default: uniform)
//
// Scoring (MSAC, Torr & Zisserman 2000): score = sum_i min(e_i^2, tau^2); lower is better.
// A hypothesis' score is accumulated only while it can still beat the best one (the partial
// sum of non-negative terms already at the best score decides "no"), which changes no result.
// Local optimisation (Chum et al. 2003, as in PoseLib): whenever a sample gives a new best
// model it is refined on its inliers and kept if the score improves. The number of iterations
// adapts to the inlier ratio w: stop after k >= log(1 - p) / log(1 - w^s) iterations, bounded by
// [min_iterations, max_iterations], so no input can make the loop run forever.
// With RansacOptions::noise_corrected_ratio, w is not the share of the data inside tau but an
// estimate of the true inliers' share (ransac_true_inliers): with a threshold near the noise
// level a good part of the true inliers falls outside tau, and a sample of them is as good as
// any other clean sample, so the share inside tau would ask for too many iterations (at
// 1 px noise and a 1 px threshold, 75 % of the true inliers inside it: (1/0.75)^6 = 5.5x).
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <type_traits>
#include <utility>
#include <vector>

namespace raycam {

struct RansacOptions {
  int64_t max_iterations = 10000;
  int64_t min_iterations = 20;
  double max_error = 1.0;        // inlier threshold tau, in the estimator's residual units
  double success_prob = 0.9999;  // p: probability of drawing one all-inlier sample
  uint64_t seed = 0;
  bool final_refinement = true;  // refine the best model on its final inlier set
  // the adaptive bound (and `confident`) use the estimated share of true inliers
  // (detail::ransac_true_inliers) instead of the share inside max_error
  bool noise_corrected_ratio = false;
};

struct RansacStats {
  int64_t iterations = 0;
  int64_t num_inliers = 0;
  int64_t refinements = 0;
  double inlier_ratio = 0.0;
  // the ratio the adaptive bound used last (inlier_ratio, or with noise_corrected_ratio the
  // estimated true inliers' share of the best model)
  double termination_ratio = 0.0;
  double score = std::numeric_limits<double>::infinity();
  bool success = false;
  // The iterations run reach the count the best model's inlier ratio requires for
  // success_prob. False when max_iterations stopped the loop first (too many outliers, or a
  // poor best model): the result may then be wrong, and callers report it.
  bool confident = false;
  // where the loop's time went (seconds): drawing samples and solving them, scoring their
  // models (models: how many), local optimisation (refinements: how many)
  int64_t models = 0;
  double solve_s = 0.0, score_s = 0.0, lo_s = 0.0;
};

namespace detail {

// Required iterations for an all-inlier sample of size s with probability p at ratio w.
inline int64_t ransac_required_iterations(double w, int s, double p, int64_t lo, int64_t hi) {
  if (w <= 0.0) return hi;
  if (w >= 1.0) return lo;
  const double ws = std::pow(w, s);
  if (ws <= 0.0) return hi;
  const double k = std::log(1.0 - p) / std::log1p(-ws);
  if (!(k < static_cast<double>(hi))) return hi;
  return std::max(lo, static_cast<int64_t>(std::ceil(k)));
}

// s distinct indices in [0, n) (rejection sampling: s is small, n >= s).
inline void draw_sample(std::mt19937_64& gen, int64_t n, int s, int64_t* out) {
  std::uniform_int_distribution<int64_t> dist(0, n - 1);
  for (int k = 0; k < s; ++k) {
    while (true) {
      const int64_t v = dist(gen);
      bool dup = false;
      for (int j = 0; j < k; ++j) dup |= (out[j] == v);
      if (!dup) { out[k] = v; break; }
    }
  }
}

// Whether the estimator draws its own samples (Estimator::draw_sample).
template <class E, class = void>
struct has_draw_sample : std::false_type {};
template <class E>
struct has_draw_sample<E, std::void_t<decltype(std::declval<const E&>().draw_sample(
                              std::declval<std::mt19937_64&>(), std::declval<int64_t*>()))>> : std::true_type {};

// The MSAC score of m; stops early, returning a value >= bound (and a partial count), once the
// partial sum reaches bound (the terms are non-negative: the full score could not be lower).
template <class Estimator>
double msac_score(const Estimator& est, const typename Estimator::Model& m, double tau2,
                  int64_t* n_inliers, double bound = std::numeric_limits<double>::infinity()) {
  const int64_t n = est.num_data();
  double score = 0.0;
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double e = est.squared_error(m, i);
    if (e < tau2) { score += e; ++count; } else { score += tau2; }
    if ((i & 31) == 31 && score >= bound) break;
  }
  *n_inliers = count;
  return score;
}

// The number of true inliers of m, estimated for the adaptive bound: the data within 3 tau,
// less the chance data among them. Wrong data land anywhere, so near the model their errors
// e = sqrt(e^2) have a flat density and the band [3 tau, 4 tau) holds as many chance data as
// each tau-wide band below it; true inliers of noise sigma <= tau lie beyond 3 tau with
// probability 0.3 %. So n(3 tau) - 3 n([3 tau, 4 tau)). A larger noise puts true inliers in the
// band too and lowers the estimate (more iterations, the safe side); never below n(tau).
template <class Estimator>
int64_t ransac_true_inliers(const Estimator& est, const typename Estimator::Model& m, double tau2) {
  const int64_t n = est.num_data();
  int64_t n1 = 0, n3 = 0, n4 = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double e = est.squared_error(m, i);
    n1 += e < tau2;
    n3 += e < 9.0 * tau2;
    n4 += e < 16.0 * tau2;
  }
  return std::max(n1, n3 - 3 * (n4 - n3));
}

template <class Estimator>
void collect_inliers(const Estimator& est, const typename Estimator::Model& m, double tau2,
                     std::vector<int64_t>* inliers) {
  inliers->clear();
  const int64_t n = est.num_data();
  for (int64_t i = 0; i < n; ++i)
    if (est.squared_error(m, i) < tau2) inliers->push_back(i);
}

}  // namespace detail

// Runs LO-RANSAC; writes the best model to *best and returns statistics. If no sample gave a
// model (or num_data < sample_size) success is false and *best is untouched.
template <class Estimator>
RansacStats ransac(const Estimator& est, const RansacOptions& opt,
                   typename Estimator::Model* best) {
  using Model = typename Estimator::Model;
  RansacStats stats;
  const int64_t n = est.num_data();
  const int s = est.sample_size();
  if (n < s || s <= 0) return stats;
  const double tau2 = opt.max_error * opt.max_error;
  std::mt19937_64 gen(opt.seed);
  std::vector<int64_t> sample(static_cast<size_t>(s));
  std::vector<Model> models;
  std::vector<int64_t> inliers;
  int64_t needed = opt.max_iterations;
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
  for (stats.iterations = 0; stats.iterations < std::min(needed, opt.max_iterations);
       ++stats.iterations) {
    const Clock::time_point t0 = Clock::now();
    if constexpr (detail::has_draw_sample<Estimator>::value) est.draw_sample(gen, sample.data());
    else detail::draw_sample(gen, n, s, sample.data());
    est.generate_models(sample.data(), &models);
    Clock::time_point t1 = Clock::now();
    stats.solve_s += seconds(t0, t1);
    stats.models += static_cast<int64_t>(models.size());
    for (Model& m : models) {
      int64_t count = 0;
      const double score = detail::msac_score(est, m, tau2, &count, stats.score);
      const Clock::time_point t2 = Clock::now();
      stats.score_s += seconds(t1, t2);
      t1 = t2;
      if (score >= stats.score) continue;
      // New best: local optimisation on its inliers.
      Model refined = m;
      detail::collect_inliers(est, m, tau2, &inliers);
      if (static_cast<int64_t>(inliers.size()) >= s) {
        est.refine(inliers, &refined);
        ++stats.refinements;
        int64_t count_r = 0;
        const double score_r = detail::msac_score(est, refined, tau2, &count_r);
        if (score_r < score) {
          *best = refined; stats.score = score_r; stats.num_inliers = count_r;
        } else {
          *best = m; stats.score = score; stats.num_inliers = count;
        }
      } else {
        *best = m; stats.score = score; stats.num_inliers = count;
      }
      stats.success = true;
      const int64_t counted = opt.noise_corrected_ratio ? detail::ransac_true_inliers(est, *best, tau2) : stats.num_inliers;
      const double w = static_cast<double>(counted) / static_cast<double>(n);
      stats.termination_ratio = w;
      needed = detail::ransac_required_iterations(w, s, opt.success_prob, opt.min_iterations,
                                                  opt.max_iterations);
      const Clock::time_point t3 = Clock::now();
      stats.lo_s += seconds(t1, t3);
      t1 = t3;
    }
  }
  if (stats.success && opt.final_refinement) {
    detail::collect_inliers(est, *best, tau2, &inliers);
    if (static_cast<int64_t>(inliers.size()) >= s) {
      Model refined = *best;
      est.refine(inliers, &refined);
      int64_t count_r = 0;
      const double score_r = detail::msac_score(est, refined, tau2, &count_r);
      if (score_r <= stats.score) { *best = refined; stats.score = score_r; stats.num_inliers = count_r; }
    }
  }
  stats.inlier_ratio = static_cast<double>(stats.num_inliers) / static_cast<double>(n);
  if (!opt.noise_corrected_ratio) stats.termination_ratio = stats.inlier_ratio;
  stats.confident = stats.success &&
                    detail::ransac_required_iterations(stats.termination_ratio, s, opt.success_prob, opt.min_iterations,
                                                       std::numeric_limits<int64_t>::max() / 2) <= stats.iterations;
  return stats;
}

}  // namespace raycam
