// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "raycam/gen_relpose_17pt.h"
#include "raycam/gen_relpose_minimal.h"
#include "raycam/relative_pose.h"
#include "raycam/relpose_5pt.h"

namespace {

using Vec3s = CArr<double, nb::shape<-1, 3>>;

raycam::RelposeData prepare(const char* fn, Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2) {
  const size_t n = o1.shape(0);
  if (d1.shape(0) != n || o2.shape(0) != n || d2.shape(0) != n)
    throw std::invalid_argument(std::string(fn) + ": inconsistent array sizes");
  return raycam::prepare_relpose_data(o1.data(), d1.data(), o2.data(), d2.data(), static_cast<int64_t>(n));
}

using Scales = CArr<double, nb::shape<-1>>;

// The per-ray error scales k (relative_pose.h) as squares; size 0: none (plain angles).
void set_ray_scales(const char* fn, Scales k1, Scales k2, raycam::RelposeData* D) {
  const size_t n = static_cast<size_t>(D->size());
  auto put = [&](const Scales& k, std::vector<double>* out) {
    if (k.shape(0) == 0) return;
    if (k.shape(0) != n) throw std::invalid_argument(std::string(fn) + ": ray scales have the wrong size");
    out->resize(n);
    for (size_t i = 0; i < n; ++i) {
      const double v = k.data()[i];
      if (!(v > 0) || !std::isfinite(v)) throw std::invalid_argument(std::string(fn) + ": ray scales must be finite and > 0");
      (*out)[i] = v * v;
    }
  };
  put(k1, &D->k1sq);
  put(k2, &D->k2sq);
}

using Covs = CArr<double, nb::shape<-1, 3, 3>>;

// The per-ray direction covariances (relative_pose.h, "Sampson"), row-major 3 x 3 each, of the
// rays of D (unit directions); size 0: none (that side's scales). Each must be finite, symmetric
// and positive across its ray (its 2 x 2 block on the ray's tangent plane positive definite; the
// part along the ray is ignored); the messages name the Python arguments.
void set_ray_covariances(const char* fn, Covs c1, Covs c2, raycam::RelposeData* D) {
  const size_t n = static_cast<size_t>(D->size());
  auto put = [&](const Covs& c, const char* name, const std::vector<Eigen::Vector3d>& dirs,
                 std::vector<Eigen::Matrix3d>* out) {
    if (c.shape(0) == 0) return;
    const std::string what = std::string(fn) + ": " + name;
    if (c.shape(0) != n) throw std::invalid_argument(what + " has the wrong size");
    out->resize(n);
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Matrix3d C = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(c.data() + 9 * i);
      auto row = [i] { return " at row " + std::to_string(i); };
      if (!C.allFinite()) throw std::invalid_argument(what + " must be finite, got NaN or inf" + row());
      const double scale = C.cwiseAbs().maxCoeff();
      if (!((C - C.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale))
        throw std::invalid_argument(what + " must be symmetric, got an asymmetric matrix" + row());
      const Eigen::Vector3d& u = dirs[i];
      const Eigen::Vector3d e1 = u.cross(std::abs(u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY()).normalized();
      const Eigen::Vector3d e2 = u.cross(e1);
      const double a = e1.dot(C * e1), b = e1.dot(C * e2), d = e2.dot(C * e2);
      const double tr = a + d, det = a * d - b * b;
      // the smaller eigenvalue of the tangent block
      const double low = 0.5 * (tr - std::sqrt(std::max(tr * tr - 4.0 * det, 0.0)));
      if (!(low > 1e-12 * scale))
        throw std::invalid_argument(what + " must be positive across each ray, got a smallest variance across the ray of " +
                                    std::to_string(low) + row());
      (*out)[i] = C;
    }
  };
  put(c1, "ray_covariances1", D->d1, &D->cov1);
  put(c2, "ray_covariances2", D->d2, &D->cov2);
}

nb::dict pose_dict(const raycam::Pose& p) {
  nb::dict d;
  std::vector<double> t(p.t.data(), p.t.data() + 3);
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Rr = p.R;
  d["R"] = std::vector<double>(Rr.data(), Rr.data() + 9);
  d["t"] = t;
  return d;
}

nb::dict geometry_dict(const raycam::RelposeData& D) {
  nb::dict d;
  d["side_nullity"] = nb::make_tuple(D.side1.nullity, D.side2.nullity);
  d["n_locally_central"] = static_cast<int64_t>(std::count(D.local.begin(), D.local.end(), 1));
  return d;
}

// The testing entries on the scale's covariance: the prepared data (with the per-ray scales k1,
// k2 where given), all pair indices and the pose cam2_from_cam1 moved into the data's normalised frame.
struct ScaleProblem {
  raycam::RelposeData D;
  std::vector<int64_t> all;
  raycam::Pose pose;
  ScaleProblem(const char* fn, Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R,
               CArr<double, nb::shape<3>> t, const Scales* k1, const Scales* k2)
      : D(prepare(fn, o1, d1, o2, d2)) {
    if (k1 != nullptr && k2 != nullptr) set_ray_scales(fn, *k1, *k2, &D);
    raycam::Pose p;
    p.R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R.data());
    p.t = Eigen::Vector3d(t(0), t(1), t(2));
    pose = D.to_normalised(p);
    all.resize(static_cast<size_t>(D.size()));
    for (int64_t i = 0; i < D.size(); ++i) all[static_cast<size_t>(i)] = i;
  }
};

}  // namespace

void bind_relpose(nb::module_& m) {
  m.def(
      "gen_relpose_17pt",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2) {
        raycam::Relpose17Result r;
        raycam::RelposeData D;
        {
          nb::gil_scoped_release nogil;
          D = prepare("gen_relpose_17pt", o1, d1, o2, d2);
          r = raycam::gen_relpose_17pt(D, nullptr, 0, true);
        }
        nb::dict out = geometry_dict(D);
        out["success"] = r.success;
        out["pose"] = pose_dict(r.pose);
        out["scale_observable"] = r.scale_observable;
        out["degeneracy"] = static_cast<int>(r.degeneracy);
        out["null_dim"] = r.null_dim;
        out["expected_null_dim"] = r.expected_null_dim;
        out["sv"] = std::vector<double>(r.sv.data(), r.sv.data() + 18);
        return out;
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(),
      "Linear 17-point generalized relative pose with degeneracy handling (dict result).");
  m.def(
      "gen_relpose_17pt_batch",
      [](CArr<double, nb::shape<-1, -1, 3>> o1, CArr<double, nb::shape<-1, -1, 3>> d1,
         CArr<double, nb::shape<-1, -1, 3>> o2, CArr<double, nb::shape<-1, -1, 3>> d2,
         MArr<double, nb::shape<-1, 3, 3>> R, MArr<double, nb::shape<-1, 3>> t,
         MArr<bool, nb::shape<-1>> success, MArr<bool, nb::shape<-1>> scale_observable,
         MArr<int32_t, nb::shape<-1>> degeneracy) {
        const size_t b = o1.shape(0), n = o1.shape(1);
        for (size_t a : {d1.shape(0), o2.shape(0), d2.shape(0), R.shape(0), t.shape(0),
                         success.shape(0), scale_observable.shape(0), degeneracy.shape(0)})
          if (a != b) throw std::invalid_argument("gen_relpose_17pt_batch: inconsistent array sizes");
        if (d1.shape(1) != n || o2.shape(1) != n || d2.shape(1) != n)
          throw std::invalid_argument("gen_relpose_17pt_batch: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        const size_t stride = 3 * n;
        for (size_t k = 0; k < b; ++k) {
          const raycam::RelposeData D = raycam::prepare_relpose_data(
              o1.data() + k * stride, d1.data() + k * stride, o2.data() + k * stride,
              d2.data() + k * stride, static_cast<int64_t>(n));
          const raycam::Relpose17Result r = raycam::gen_relpose_17pt(D, nullptr, 0, false);
          const bool ok = r.success && r.pose.R.allFinite() && r.pose.t.allFinite();
          success.data()[k] = ok;
          scale_observable.data()[k] = ok && r.scale_observable;
          degeneracy.data()[k] = static_cast<int32_t>(r.degeneracy);
          const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Rr = r.pose.R;
          for (int i = 0; i < 9; ++i) R.data()[9 * k + i] = ok ? Rr.data()[i] : std::nan("");
          for (int i = 0; i < 3; ++i) t.data()[3 * k + i] = ok ? r.pose.t[i] : std::nan("");
        }
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "success"_a.noconvert(),
      "scale_observable"_a.noconvert(), "degeneracy"_a.noconvert(),
      "Linear 17-point generalized relative pose of many problems (b, n, 3) into preallocated "
      "outputs (NaN pose where not success).");
  m.def(
      "_relpose_residual_jacobian",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R,
         CArr<double, nb::shape<3>> t, MArr<double, nb::shape<-1>> r,
         MArr<double, nb::shape<-1, 6>> J, Scales k1, Scales k2, Covs c1, Covs c2) {
        raycam::RelposeData D = prepare("_relpose_residual_jacobian", o1, d1, o2, d2);
        set_ray_scales("_relpose_residual_jacobian", k1, k2, &D);
        set_ray_covariances("_relpose_residual_jacobian", c1, c2, &D);
        if (r.shape(0) != o1.shape(0) || J.shape(0) != o1.shape(0))
          throw std::invalid_argument("_relpose_residual_jacobian: inconsistent array sizes");
        raycam::Pose p;
        p.R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R.data());
        p.t = Eigen::Vector3d(t(0), t(1), t(2));
        Eigen::Matrix<double, 6, 1> Ji;
        bool behind;
        for (int64_t i = 0; i < D.size(); ++i) {
          r.data()[i] = raycam::detail::relpose_residual_jacobian(D, p, i, &behind, &Ji);
          for (int k = 0; k < 6; ++k) J.data()[6 * i + k] = Ji[k];
        }
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "r"_a.noconvert(),
      "J"_a.noconvert(), "ray_scales1"_a.noconvert(), "ray_scales2"_a.noconvert(),
      "ray_covariances1"_a.noconvert(), "ray_covariances2"_a.noconvert(),
      "Testing: the refinement's residuals and analytic Jacobians (w, tau) for a pose in the "
      "normalised frame of the data.");
  m.def(
      "_relpose_scale_sigma",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R, CArr<double, nb::shape<3>> t,
         Scales k1, Scales k2) {
        const ScaleProblem P("_relpose_scale_sigma", o1, d1, o2, d2, R, t, &k1, &k2);
        return raycam::relpose_scale_sigma(P.D, P.all, P.pose);
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "ray_scales1"_a.noconvert(),
      "ray_scales2"_a.noconvert(),
      "Testing: relpose_scale_sigma of all pairs for a pose cam2_from_cam1 in the original frame.");
  m.def(
      "_relpose_scale_influential",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R, CArr<double, nb::shape<3>> t,
         double max_share) {
        const ScaleProblem P("_relpose_scale_influential", o1, d1, o2, d2, R, t, nullptr, nullptr);
        return raycam::relpose_scale_influential(P.D, P.all, P.pose, max_share);
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "max_share"_a,
      "Testing: relpose_scale_influential of all pairs for a pose cam2_from_cam1 in the original frame.");
  m.def(
      "_relpose_refine_mixture",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R, CArr<double, nb::shape<3>> t,
         double tau, int iterations) {
        const ScaleProblem P("_relpose_refine_mixture", o1, d1, o2, d2, R, t, nullptr, nullptr);
        raycam::Pose q = P.pose;
        const double sigma = raycam::relpose_refine_mixture(P.D, tau, iterations, &q);
        nb::dict d = pose_dict(P.D.to_original(q));
        d["sigma"] = sigma;
        return d;
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "tau"_a, "iterations"_a,
      "Testing: relpose_refine_mixture from a pose cam2_from_cam1 in the original frame: the refined "
      "pose (R, t, original frame) and the noise sigma (NaN where it did not run).");
  m.def(
      "_relpose_contested_scale_shift",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R, CArr<double, nb::shape<3>> t,
         double window_rad, double loss_scale, int iterations) {
        const ScaleProblem P("_relpose_contested_scale_shift", o1, d1, o2, d2, R, t, nullptr, nullptr);
        const double window2 = window_rad * window_rad;
        std::vector<int64_t> idx;
        for (int64_t i = 0; i < P.D.size(); ++i)
          if (raycam::detail::relpose_squared_error(P.D, P.pose, i) < window2) idx.push_back(i);
        const raycam::ScaleStats stats =
            raycam::relpose_scale_stats(P.D, idx, P.pose, std::numeric_limits<double>::infinity());
        return raycam::relpose_contested_scale_shift(P.D, idx, P.pose, stats, window2, loss_scale, iterations);
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "window_rad"_a, "loss_scale"_a,
      "iterations"_a,
      "Testing: relpose_contested_scale_shift for a pose cam2_from_cam1 in the original frame, its "
      "window the pairs within window_rad.");
  m.def(
      "relpose_5pt",
      [](CArr<double, nb::shape<5, 3>> y1, CArr<double, nb::shape<5, 3>> y2) {
        Eigen::Vector3d a[5], b[5];
        for (int k = 0; k < 5; ++k) {
          a[k] = Eigen::Vector3d(y1(k, 0), y1(k, 1), y1(k, 2)).normalized();
          b[k] = Eigen::Vector3d(y2(k, 0), y2(k, 1), y2(k, 2)).normalized();
        }
        std::array<raycam::Pose, 10> poses;
        int np;
        {
          nb::gil_scoped_release nogil;
          np = raycam::relpose_5pt(a, b, &poses);
        }
        // one (n, 3, 4) array [R | t] (row-major R): a single allocation per call, where a
        // list of dicts of lists made ~40 Python objects
        // (a vector that the capsule owns once it exists: nothing leaks if the capsule throws)
        auto buf = std::make_unique<std::vector<double>>(static_cast<size_t>(std::max(np, 1)) * 12);
        double* v = buf->data();
        for (int k = 0; k < np; ++k)
          for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) v[12 * k + 4 * r + c] = poses[k].R(r, c);
            v[12 * k + 4 * r + 3] = poses[k].t(r);
          }
        nb::capsule owner(buf.get(), [](void* p) noexcept { delete static_cast<std::vector<double>*>(p); });
        buf.release();
        return nb::ndarray<nb::numpy, double, nb::shape<-1, 3, 4>>(v, {static_cast<size_t>(np), 3, 4}, owner);
      },
      "bearings1"_a.noconvert(), "bearings2"_a.noconvert(),
      "Minimal 5-point essential-matrix relative pose of two central cameras: the poses "
      "(|t| = 1) with all five points in front, as an (n, 3, 4) array of [R | t].");
  m.def(
      "gen_relpose_minimal",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, CArr<double, nb::shape<3, 3>> R0, int max_iterations) {
        const int64_t n = static_cast<int64_t>(o1.shape(0));
        if (n < 6 || n > raycam::detail::kMinimalRelposeMaxPairs)
          throw std::invalid_argument("gen_relpose_minimal: needs 6 to 16 ray pairs");
        raycam::MinimalRelposeResult r;
        {
          nb::gil_scoped_release nogil;
          const raycam::RelposeData D = prepare("gen_relpose_minimal", o1, d1, o2, d2);
          const Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R0.data());
          r = raycam::gen_relpose_minimal(D.d1.data(), D.m1.data(), D.d2.data(), D.m2.data(), static_cast<int>(n), R,
                                          max_iterations);
          r.pose = D.to_original(r.pose);
        }
        nb::dict out;
        out["converged"] = r.converged;
        out["pose"] = pose_dict(r.pose);
        out["cost"] = r.cost;
        out["iterations"] = r.iterations;
        return out;
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "rotation0"_a.noconvert(), "max_iterations"_a,
      "Near-minimal generalized relative pose from 6-16 pairs by rotation-only LM (dict result).");
  m.def(
      "estimate_relative_pose",
      [](Vec3s o1, Vec3s d1, Vec3s o2, Vec3s d2, double max_error_rad, int64_t max_iterations,
         int64_t min_iterations, double success_prob, uint64_t seed, int refine_iterations,
         int lo_iterations, int minimal_pairs, MArr<bool, nb::shape<-1>> inliers, Scales k1, Scales k2,
         bool noise_corrected_ratio, int scales_in, Covs c1, Covs c2) {
        if (inliers.shape(0) != o1.shape(0))
          throw std::invalid_argument("estimate_relative_pose: inliers has the wrong size");
        if (minimal_pairs != 0 && (minimal_pairs < 6 || minimal_pairs > raycam::detail::kMinimalRelposeMaxPairs))
          throw std::invalid_argument("estimate_relative_pose: minimal_pairs must be 0 or in [6, 16]");
        raycam::RelativePoseOptions opt;
        opt.max_error_rad = max_error_rad;
        opt.max_iterations = max_iterations;
        opt.min_iterations = min_iterations;
        opt.success_prob = success_prob;
        opt.seed = seed;
        opt.refine_iterations = refine_iterations;
        opt.lo_iterations = lo_iterations;
        opt.minimal_pairs = minimal_pairs;
        opt.noise_corrected_ratio = noise_corrected_ratio;
        if (scales_in < 0 || scales_in > 2)
          throw std::invalid_argument("estimate_relative_pose: scales_in must be 0 (all), 1 (final) or 2 (refinement)");
        opt.scales_in = static_cast<raycam::RelativePoseOptions::ScalesIn>(scales_in);
        raycam::RelativePoseEstimate r;
        raycam::RelposeData D;
        {
          nb::gil_scoped_release nogil;
          D = prepare("estimate_relative_pose", o1, d1, o2, d2);
          set_ray_scales("estimate_relative_pose", k1, k2, &D);
          set_ray_covariances("estimate_relative_pose", c1, c2, &D);
          r = raycam::estimate_relative_pose(D, opt);
          for (size_t i = 0; i < r.inliers.size(); ++i) inliers.data()[i] = r.inliers[i] != 0;
        }
        nb::dict out = geometry_dict(D);
        out["success"] = r.success;
        out["pose"] = pose_dict(r.pose);
        out["scale_observable"] = r.scale_observable;
        out["degeneracy"] = static_cast<int>(r.degeneracy);
        out["iterations"] = r.stats.iterations;
        out["confident"] = r.stats.confident;
        out["termination_ratio"] = r.stats.termination_ratio;
        out["refinements"] = r.stats.refinements;
        out["models"] = r.stats.models;
        out["solve_s"] = r.stats.solve_s;
        out["score_s"] = r.stats.score_s;
        out["lo_s"] = r.stats.lo_s;
        out["final_s"] = r.final_s;
        out["num_inliers"] = r.stats.num_inliers;
        out["rms_error_rad"] = r.rms_error_rad;
        out["scale_sigma"] = r.scale_sigma;
        out["scale_pairs"] = r.scale_pairs;
        out["scale_shift"] = r.scale_shift;
        out["scale_shift_influential"] = r.scale_shift_influential;
        out["scale_shift_contested"] = r.scale_shift_contested;
        out["scale_refit_sigma"] = r.scale_refit_sigma;
        return out;
      },
      "origins1"_a.noconvert(), "directions1"_a.noconvert(), "origins2"_a.noconvert(),
      "directions2"_a.noconvert(), "max_error_rad"_a, "max_iterations"_a, "min_iterations"_a,
      "success_prob"_a, "seed"_a, "refine_iterations"_a, "lo_iterations"_a,
      "minimal_pairs"_a, "inliers"_a.noconvert(), "ray_scales1"_a.noconvert(), "ray_scales2"_a.noconvert(),
      "noise_corrected_ratio"_a, "scales_in"_a, "ray_covariances1"_a.noconvert(),
      "ray_covariances2"_a.noconvert(),
      "LO-RANSAC generalized relative pose with LM refinement (dict result).");
}
