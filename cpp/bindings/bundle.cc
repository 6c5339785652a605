// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"

#include <stdexcept>

#include "raycam/ray_point_ba.h"

namespace {

using I64s = CArr<int64_t, nb::shape<-1>>;
using Vec3s = CArr<double, nb::shape<-1, 3>>;

struct Views {
  raycam::ba::Problem pb;
  raycam::ba::Params p;
};

Views make_views(bool central, I64s ray_start, I64s obs_pose, Vec3s obs_point,
                 MArr<double, nb::shape<-1, 3>> D, MArr<double, nb::shape<-1, 3>> C,
                 MArr<double, nb::shape<-1, 3, 3>> R, MArr<double, nb::shape<-1, 3>> t,
                 MArr<double, nb::shape<3>> O) {
  const int64_t nr = static_cast<int64_t>(D.shape(0));
  const int64_t np = static_cast<int64_t>(R.shape(0));
  const int64_t m = static_cast<int64_t>(obs_pose.shape(0));
  if (static_cast<int64_t>(ray_start.shape(0)) != nr + 1 || obs_point.shape(0) != obs_pose.shape(0) ||
      static_cast<int64_t>(t.shape(0)) != np || (!central && static_cast<int64_t>(C.shape(0)) != nr) ||
      np < 1)
    throw std::invalid_argument("ray_point_ba: inconsistent array sizes");
  const int64_t* rs = ray_start.data();
  if (rs[0] != 0 || rs[nr] != m)
    throw std::invalid_argument("ray_point_ba: ray_start must run from 0 to the number of observations");
  for (int64_t i = 0; i < nr; ++i)
    if (rs[i + 1] < rs[i]) throw std::invalid_argument("ray_point_ba: ray_start must be non-decreasing");
  for (int64_t a = 0; a < m; ++a)
    if (obs_pose.data()[a] < 0 || obs_pose.data()[a] >= np)
      throw std::invalid_argument("ray_point_ba: obs_pose out of range");
  Views v;
  v.pb.n_rays = nr;
  v.pb.n_poses = np;
  v.pb.ray_start = rs;
  v.pb.obs_pose = obs_pose.data();
  v.pb.obs_point = obs_point.data();
  v.p.D = D.data();
  v.p.C = central ? nullptr : C.data();
  v.p.R = R.data();
  v.p.t = t.data();
  v.p.O = O.data();
  return v;
}

raycam::ba::Options make_options(bool central, int max_iterations, int loss, double loss_scale,
                                 double ftol, double gtol, double xtol, double mu0, int threads) {
  raycam::ba::Options o;
  o.central = central;
  o.max_iterations = max_iterations;
  o.loss = loss;
  o.loss_scale = loss_scale;
  o.function_tolerance = ftol;
  o.gradient_tolerance = gtol;
  o.parameter_tolerance = xtol;
  o.initial_damping = mu0;
  if (threads < 1) throw std::invalid_argument("ray_point_ba: threads must be >= 1");
  o.threads = threads;
  return o;
}

}  // namespace

void bind_bundle(nb::module_& m) {
  m.def(
      "ray_point_ba",
      [](bool central, I64s ray_start, I64s obs_pose, Vec3s obs_point,
         MArr<double, nb::shape<-1, 3>> D, MArr<double, nb::shape<-1, 3>> C,
         MArr<double, nb::shape<-1, 3, 3>> R, MArr<double, nb::shape<-1, 3>> t,
         MArr<double, nb::shape<3>> O, MArr<double, nb::shape<-1>> dist, MArr<double, nb::shape<-1>> lam,
         int max_iterations,
         int loss, double loss_scale, double ftol, double gtol, double xtol, double mu0, int threads) {
        Views v = make_views(central, ray_start, obs_pose, obs_point, D, C, R, t, O);
        if (dist.shape(0) != obs_pose.shape(0) || lam.shape(0) != obs_pose.shape(0))
          throw std::invalid_argument("ray_point_ba: dist and lam must have one entry per observation");
        const auto opt =
            make_options(central, max_iterations, loss, loss_scale, ftol, gtol, xtol, mu0, threads);
        raycam::ba::Report r;
        {
          nb::gil_scoped_release nogil;
          r = raycam::ba::ray_point_ba(v.pb, v.p, opt, dist.data(), lam.data());
        }
        const double* st = r.stage_cpu_s;
        return nb::make_tuple(r.iterations, r.accepted, r.initial_cost, r.final_cost, r.status,
                              nb::make_tuple(st[0], st[1], st[2], st[3], st[4], st[5]));
      },
      "central"_a, "ray_start"_a.noconvert(), "obs_pose"_a.noconvert(), "obs_point"_a.noconvert(),
      "D"_a.noconvert(), "C"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "O"_a.noconvert(),
      "dist"_a.noconvert(), "lam"_a.noconvert(), "max_iterations"_a, "loss"_a, "loss_scale"_a, "function_tolerance"_a,
      "gradient_tolerance"_a, "parameter_tolerance"_a, "initial_damping"_a, "threads"_a = 1,
      "Ray-point LM bundle adjustment in place (observations sorted by ray), on `threads` threads "
      "(final distances and positions along the rays into dist and lam), "
      "over fixed ray blocks (the result does not depend on it); returns "
      "(iterations, accepted, initial_cost, final_cost, status, stage CPU seconds: (linearize, "
      "schur, solve, back_substitute, trial, cost)).");

  m.def(
      "ray_point_ba_step",
      [](bool central, I64s ray_start, I64s obs_pose, Vec3s obs_point,
         MArr<double, nb::shape<-1, 3>> D, MArr<double, nb::shape<-1, 3>> C,
         MArr<double, nb::shape<-1, 3, 3>> R, MArr<double, nb::shape<-1, 3>> t,
         MArr<double, nb::shape<3>> O, int loss, double loss_scale, double mu,
         MArr<double, nb::shape<-1, -1>> d_rays, MArr<double, nb::shape<-1>> d_glob, int threads) {
        Views v = make_views(central, ray_start, obs_pose, obs_point, D, C, R, t, O);
        const int64_t dof = central ? 2 : 4;
        const int64_t G = 6 * (v.pb.n_poses - 1) + (central ? 3 : 0);
        if (static_cast<int64_t>(d_rays.shape(0)) != v.pb.n_rays ||
            static_cast<int64_t>(d_rays.shape(1)) != dof || static_cast<int64_t>(d_glob.shape(0)) != G)
          throw std::invalid_argument("ray_point_ba_step: step arrays have the wrong size");
        const auto opt = make_options(central, 1, loss, loss_scale, 0, 0, 0, mu, threads);
        bool ok = false;
        double F;
        {
          nb::gil_scoped_release nogil;
          F = raycam::ba::ray_point_ba_step(v.pb, v.p, opt, mu, d_rays.data(), d_glob.data(), &ok);
        }
        return nb::make_tuple(F, ok);
      },
      "central"_a, "ray_start"_a.noconvert(), "obs_pose"_a.noconvert(), "obs_point"_a.noconvert(),
      "D"_a.noconvert(), "C"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "O"_a.noconvert(),
      "loss"_a, "loss_scale"_a, "mu"_a, "d_rays"_a.noconvert(), "d_glob"_a.noconvert(), "threads"_a = 1,
      "One damped Schur-complement step (for tests); returns (cost, ok).");

  m.def(
      "ray_point_information",
      [](bool central, I64s ray_start, I64s obs_pose, Vec3s obs_point,
         MArr<double, nb::shape<-1, 3>> D, MArr<double, nb::shape<-1, 3>> C,
         MArr<double, nb::shape<-1, 3, 3>> R, MArr<double, nb::shape<-1, 3>> t,
         MArr<double, nb::shape<3>> O, MArr<double, nb::shape<-1, -1>> S, int threads) {
        Views v = make_views(central, ray_start, obs_pose, obs_point, D, C, R, t, O);
        const int64_t G = 6 * (v.pb.n_poses - 1) + (central ? 3 : 0);
        if (static_cast<int64_t>(S.shape(0)) != G || static_cast<int64_t>(S.shape(1)) != G)
          throw std::invalid_argument("ray_point_information: S has the wrong size");
        const auto opt = make_options(central, 0, raycam::ba::kSquared, 1.0, 0, 0, 0, 0, threads);
        double F;
        {
          nb::gil_scoped_release nogil;
          F = raycam::ba::ray_point_information(v.pb, v.p, opt, S.data());
        }
        return F;
      },
      "central"_a, "ray_start"_a.noconvert(), "obs_pose"_a.noconvert(), "obs_point"_a.noconvert(),
      "D"_a.noconvert(), "C"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "O"_a.noconvert(),
      "S"_a.noconvert(), "threads"_a = 1,
      "The poses' information (undamped Gauss-Newton matrix, rays eliminated by their blocks' "
      "pseudo-inverses, squared loss) into S (G x G); returns the cost 1/2 sum |e|^2.");
}
