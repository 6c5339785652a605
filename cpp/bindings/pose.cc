// SPDX-License-Identifier: BSD-3-Clause
// Bindings of the absolute-pose kernels: gp3p (batched) and the robust estimator.
#include "common.h"

#include <stdexcept>
#include <string>

#include "raycam/absolute_pose.h"
#include "raycam/gp3p.h"

namespace {

using Triples = CArr<double, nb::shape<-1, 3, 3>>;
using Vec3s = CArr<double, nb::shape<-1, 3>>;
using Mat3Out = MArr<double, nb::shape<3, 3>>;
using Vec3Out = MArr<double, nb::shape<3>>;

void check_rows(const char* fn, const Vec3s& o, const Vec3s& d, const Vec3s& X) {
  if (d.shape(0) != o.shape(0) || X.shape(0) != o.shape(0))
    throw std::invalid_argument(std::string(fn) + ": inconsistent array sizes");
}

raycam::Pose read_pose(const Mat3Out& R, const Vec3Out& t) {
  raycam::Pose p;
  for (int i = 0; i < 3; ++i) {
    p.t[i] = t.data()[i];
    for (int j = 0; j < 3; ++j) p.R(i, j) = R.data()[3 * i + j];
  }
  return p;
}

void write_pose(const raycam::Pose& p, Mat3Out& R, Vec3Out& t) {
  for (int i = 0; i < 3; ++i) {
    t.data()[i] = p.t[i];
    for (int j = 0; j < 3; ++j) R.data()[3 * i + j] = p.R(i, j);
  }
}

}  // namespace

void bind_pose(nb::module_& m) {
  m.def(
      "gp3p_batch",
      [](Triples origins, Triples directions, Triples points,
         MArr<double, nb::shape<-1, 8, 3, 3>> R, MArr<double, nb::shape<-1, 8, 3>> t,
         MArr<int64_t, nb::shape<-1>> count) {
        const size_t n = origins.shape(0);
        if (directions.shape(0) != n || points.shape(0) != n || R.shape(0) != n ||
            t.shape(0) != n || count.shape(0) != n)
          throw std::invalid_argument("gp3p_batch: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        raycam::gp3p_batch(origins.data(), directions.data(), points.data(),
                           static_cast<int64_t>(n), R.data(), t.data(), count.data());
      },
      "origins"_a.noconvert(), "directions"_a.noconvert(), "points"_a.noconvert(),
      "R"_a.noconvert(), "t"_a.noconvert(), "count"_a.noconvert(),
      "gp3p on n triples into preallocated outputs R (n,8,3,3), t (n,8,3), count (n).");

  m.def(
      "_real_roots",
      [](CArr<double, nb::shape<-1>> c, double lo, double hi) {
        const size_t n = c.shape(0);
        if (n < 1 || n > 9)
          throw std::invalid_argument("_real_roots: needs 1 to 9 coefficients");
        double roots[9], near_double;
        const int k = raycam::detail::real_roots_sturm(c.data(), static_cast<int>(n) - 1, lo, hi,
                                                       roots, &near_double);
        return nb::make_tuple(std::vector<double>(roots, roots + k), near_double);
      },
      "coeffs"_a.noconvert(), "lo"_a, "hi"_a,
      "Testing hook of gp3p's root finder: (real roots of sum_k c[k] x^k in (lo, hi], ascending; "
      "a near-double root there that has no root next to it, or NaN).");

  m.def(
      "estimate_absolute_pose",
      [](Vec3s o, Vec3s d, Vec3s X, double max_angle_rad, int64_t max_iterations,
         int64_t min_iterations, double success_prob, uint64_t seed, bool refine, Mat3Out R,
         Vec3Out t, MArr<bool, nb::shape<-1>> mask) {
        check_rows("estimate_absolute_pose", o, d, X);
        if (mask.shape(0) != o.shape(0))
          throw std::invalid_argument("estimate_absolute_pose: mask has the wrong size");
        if (o.shape(0) < 3)
          throw std::invalid_argument("estimate_absolute_pose: needs at least 3 correspondences");
        raycam::RansacOptions opt;
        opt.max_iterations = max_iterations;
        opt.min_iterations = min_iterations;
        opt.success_prob = success_prob;
        opt.seed = seed;
        raycam::Pose pose = read_pose(R, t);
        raycam::AbsolutePoseSummary s;
        {
          nb::gil_scoped_release nogil;
          s = raycam::estimate_absolute_pose(o.data(), d.data(), X.data(),
                                             static_cast<int64_t>(o.shape(0)), max_angle_rad, opt,
                                             refine, &pose, mask.data());
        }
        write_pose(pose, R, t);
        return nb::make_tuple(s.stats.success, s.stats.iterations, s.stats.num_inliers,
                              s.stats.score, s.rms_angle, s.stats.refinements, s.stats.confident);
      },
      "origins"_a.noconvert(), "directions"_a.noconvert(), "points"_a.noconvert(),
      "max_angle_rad"_a, "max_iterations"_a, "min_iterations"_a, "success_prob"_a, "seed"_a,
      "refine"_a, "R"_a.noconvert(), "t"_a.noconvert(), "mask"_a.noconvert(),
      "LO-RANSAC over gp3p; writes R, t, mask; returns (success, iterations, n_inliers, score, "
      "rms_angle, refinements).");

  m.def(
      "refine_absolute_pose",
      [](Vec3s o, Vec3s d, Vec3s X, int max_iterations, Mat3Out R, Vec3Out t) {
        check_rows("refine_absolute_pose", o, d, X);
        raycam::Pose pose = read_pose(R, t);
        {
          nb::gil_scoped_release nogil;
          raycam::refine_absolute_pose(o.data(), d.data(), X.data(),
                                       static_cast<int64_t>(o.shape(0)), max_iterations, &pose);
        }
        write_pose(pose, R, t);
      },
      "origins"_a.noconvert(), "directions"_a.noconvert(), "points"_a.noconvert(),
      "max_iterations"_a, "R"_a.noconvert(), "t"_a.noconvert(),
      "Levenberg-Marquardt on the angular (tangent-plane) error of all rays, in place.");
}
