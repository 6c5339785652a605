// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"

#include <stdexcept>

#include "raycam/generic_camera.h"

namespace {

using Fields = CArr<double, nb::shape<-1, -1>>;
using Vec3 = CArr<double, nb::shape<3>>;

raycam::GridCamera grid_camera(Fields F, CArr<bool, nb::shape<-1>> mask, double u0, double v0,
                               double step, int64_t nu, int64_t nv, int kind, Vec3 point,
                               Vec3 axis) {
  raycam::GridCamera g;
  if (kind < 0 || kind > 2) throw std::invalid_argument("generic grid: kind must be 0, 1 or 2");
  g.kind = static_cast<raycam::GenericKind>(kind);
  const int want_k = kind == 0 ? 3 : kind == 1 ? 4 : 6;
  if (static_cast<int>(F.shape(1)) != want_k)
    throw std::invalid_argument("generic grid: F has the wrong number of fields for the kind");
  if (nu < 1 || nv < 1 || static_cast<int64_t>(F.shape(0)) != nu * nv ||
      static_cast<int64_t>(mask.shape(0)) != nu * nv)
    throw std::invalid_argument("generic grid: F and mask must have nu * nv rows");
  if (!(step > 0)) throw std::invalid_argument("generic grid: step must be > 0");
  g.F = F.data();
  g.mask = reinterpret_cast<const uint8_t*>(mask.data());
  g.k = want_k;
  g.u0 = u0;
  g.v0 = v0;
  g.step = step;
  g.nu = nu;
  g.nv = nv;
  g.point = Eigen::Vector3d(point(0), point(1), point(2));
  g.axis = Eigen::Vector3d(axis(0), axis(1), axis(2));
  return g;
}

}  // namespace

void bind_generic(nb::module_& m) {
  m.def(
      "generic_grid_rays",
      [](Fields F, CArr<bool, nb::shape<-1>> mask, double u0, double v0, double step, int64_t nu,
         int64_t nv, int kind, Vec3 point, Vec3 axis, CArr<double, nb::shape<-1, 2>> pixels,
         MArr<double, nb::shape<-1, 3>> origins, MArr<double, nb::shape<-1, 3>> directions,
         MArr<bool, nb::shape<-1>> valid) {
        const auto g = grid_camera(F, mask, u0, v0, step, nu, nv, kind, point, axis);
        const int64_t n = static_cast<int64_t>(pixels.shape(0));
        if (origins.shape(0) != pixels.shape(0) || directions.shape(0) != pixels.shape(0) ||
            valid.shape(0) != pixels.shape(0))
          throw std::invalid_argument("generic_grid_rays: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        raycam::grid_rays(g, pixels.data(), n, origins.data(), directions.data(), valid.data());
      },
      "F"_a.noconvert(), "mask"_a.noconvert(), "u0"_a, "v0"_a, "step"_a, "nu"_a, "nv"_a,
      "kind"_a, "point"_a.noconvert(), "axis"_a.noconvert(), "pixels"_a.noconvert(),
      "origins"_a.noconvert(), "directions"_a.noconvert(), "valid"_a.noconvert(),
      "Interpolated rays of a grid generic camera into preallocated outputs.");

  m.def(
      "generic_grid_project",
      [](Fields F, CArr<bool, nb::shape<-1>> mask, double u0, double v0, double step, int64_t nu,
         int64_t nv, int kind, Vec3 point, Vec3 axis, CArr<int64_t, nb::shape<-1>> table,
         int64_t table_n, Vec3 table_center, CArr<double, nb::shape<-1, 3>> points,
         double max_distance, MArr<double, nb::shape<-1, 2>> pixels,
         MArr<double, nb::shape<-1>> distance, MArr<bool, nb::shape<-1>> valid,
         MArr<double, nb::shape<-1, 2, 3>> dpixel_dpoint) {
        const auto g = grid_camera(F, mask, u0, v0, step, nu, nv, kind, point, axis);
        const int64_t n = static_cast<int64_t>(points.shape(0));
        if (pixels.shape(0) != points.shape(0) || distance.shape(0) != points.shape(0) ||
            valid.shape(0) != points.shape(0))
          throw std::invalid_argument("generic_grid_project: inconsistent array sizes");
        const bool want_jac = dpixel_dpoint.shape(0) != 0;
        if (want_jac && dpixel_dpoint.shape(0) != points.shape(0))
          throw std::invalid_argument(
              "generic_grid_project: dpixel_dpoint must have shape (0, 2, 3) or (n, 2, 3)");
        if (table_n < 0 || static_cast<int64_t>(table.shape(0)) != 6 * table_n * table_n)
          throw std::invalid_argument("generic_grid_project: table must hold 6 n^2 bins");
        for (size_t i = 0; i < table.shape(0); ++i)
          if (table(i) < -1 || table(i) >= nu * nv)
            throw std::invalid_argument("generic_grid_project: table holds a bad sample index");
        raycam::StartTable T;
        T.bins = table.data();
        T.n = table_n;
        T.center = Eigen::Vector3d(table_center(0), table_center(1), table_center(2));
        nb::gil_scoped_release nogil;
        raycam::grid_project(g, T, points.data(), n, max_distance, pixels.data(), distance.data(),
                             valid.data(), want_jac ? dpixel_dpoint.data() : nullptr);
      },
      "F"_a.noconvert(), "mask"_a.noconvert(), "u0"_a, "v0"_a, "step"_a, "nu"_a, "nv"_a,
      "kind"_a, "point"_a.noconvert(), "axis"_a.noconvert(), "table"_a.noconvert(),
      "table_n"_a, "table_center"_a.noconvert(), "points"_a.noconvert(), "max_distance"_a,
      "pixels"_a.noconvert(), "distance"_a.noconvert(), "valid"_a.noconvert(),
      "dpixel_dpoint"_a.noconvert(),
      "Projection of points by a grid generic camera (one start from the direction table, "
      "damped Gauss-Newton) into preallocated outputs; max_distance < 0: the default tolerance; "
      "dpixel_dpoint (n, 2, 3) receives d(u, v)/dX, or pass a (0, 2, 3) array to skip it.");
}
