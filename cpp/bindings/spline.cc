// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"
#include "corners.h"

#include <stdexcept>
#include <string>
#include <vector>

#include "raycam/spline_central.h"
#include "raycam/spline_noncentral.h"

namespace {

using Vec = CArr<double, nb::shape<-1>>;
using Out = MArr<double, nb::shape<-1>>;
using Pix = CArr<double, nb::shape<-1, 2>>;
using Pts = CArr<double, nb::shape<-1, 3>>;

raycam::spline::Central central(double x0, double y0, double hx, double hy, int64_t nx, int64_t ny,
                                double fx, double fy, double cx, double cy, Vec frame, Vec control) {
  if (nx < 4 || ny < 4 || !(hx > 0) || !(hy > 0))
    throw std::invalid_argument("spline_central: the grid needs nx, ny >= 4 and hx, hy > 0");
  if (static_cast<int64_t>(control.shape(0)) != 2 * nx * ny)
    throw std::invalid_argument("spline_central: control must hold 2 nx ny values");
  if (frame.shape(0) != 0 && frame.shape(0) != 9)
    throw std::invalid_argument("spline_central: frame must be empty or a 3x3 matrix (9 values)");
  return raycam::spline::Central{x0, y0, hx, hy, nx, ny, fx, fy, cx, cy,
                                 frame.shape(0) ? frame.data() : nullptr, control.data()};
}

/// The model: axis empty (non-central, 6 outputs) or [axis_point, axis_direction] (axial, 4).
raycam::spline::Noncentral noncentral(const char* func, double x0, double y0, double hx, double hy, int64_t nx,
                                      int64_t ny, Vec control, Vec axis, Vec base) {
  const std::string f(func);
  if (nx < 4 || ny < 4 || !(hx > 0) || !(hy > 0))
    throw std::invalid_argument(f + ": the grid needs nx, ny >= 4 and hx, hy > 0");
  if (axis.shape(0) != 0 && axis.shape(0) != 6)
    throw std::invalid_argument(f + ": axis must be empty or hold axis_point and axis_direction (6 values)");
  raycam::spline::Noncentral s;
  s.x0 = x0;
  s.y0 = y0;
  s.hx = hx;
  s.hy = hy;
  s.nx = nx;
  s.ny = ny;
  s.n_out = axis.shape(0) ? 4 : 6;
  if (static_cast<int64_t>(control.shape(0)) != s.n_params())
    throw std::invalid_argument(f + ": control must hold " + std::to_string(s.n_out) + " nx ny values");
  s.control = control.data();
  for (int r = 0; r < 3 && axis.shape(0); ++r) {
    s.axis_point[r] = axis.data()[r];
    s.axis_direction[r] = axis.data()[3 + r];
  }
  if (base.shape(0) != 0) {  // [fx, fy, cx, cy, frame (9, row-major), control (2 nx ny)] on the same grid
    if (static_cast<int64_t>(base.shape(0)) != 13 + 2 * nx * ny)
      throw std::invalid_argument(f + ": base must be empty or hold fx, fy, cx, cy, a 3x3 frame and 2 nx ny controls");
    const double* b = base.data();
    s.has_base = true;
    s.base = raycam::spline::Central{x0, y0, hx, hy, nx, ny, b[0], b[1], b[2], b[3], b + 4, b + 13};
  }
  return s;
}


void set_support(raycam::spline::Noncentral* s, const char* func, Vec support, double min_support) {
  if (support.shape(0) != 0 && static_cast<int64_t>(support.shape(0)) != s->nx * s->ny)
    throw std::invalid_argument(std::string(func) + ": support must be empty or hold nx ny values");
  if (support.shape(0)) {
    s->support = support.data();
    s->min_support = min_support;
  }
}

void check_table(const char* func, Pix pixels, Pts origins, Pts directions) {
  if (origins.shape(0) != pixels.shape(0) || directions.shape(0) != pixels.shape(0))
    throw std::invalid_argument(std::string(func) + ": the table's arrays differ in length");
}

/// The start table (pixels (M,2), origins and unit directions (M,3)) as structure of arrays,
/// in blocks of one knot interval of the model's grid.
raycam::spline::StartTable start_table(const raycam::spline::Noncentral& s, Pix pixels, Pts origins,
                                       Pts directions) {
  raycam::spline::StartTable t;
  t.pixels = pixels.data();
  t.m = static_cast<int64_t>(pixels.shape(0));
  for (int r = 0; r < 3; ++r) {
    t.o[r].resize(t.m);
    t.d[r].resize(t.m);
    for (int64_t k = 0; k < t.m; ++k) {
      t.o[r][k] = origins.data()[3 * k + r];
      t.d[r][k] = directions.data()[3 * k + r];
    }
  }
  raycam::spline::build_blocks(&t, s.hx, s.hy);
  return t;
}

}  // namespace

void bind_spline(nb::module_& m) {
  m.def(
      "spline_central_corner_blocks",
      [](double x0, double y0, double hx, double hy, int64_t nx, int64_t ny, double fx, double fy,
         double cx, double cy, Vec frame, Vec control, CArr<double, nb::shape<-1, 3>> points,
         CArr<double, nb::shape<-1, 2>> pixels, CArr<int64_t, nb::shape<-1>> view,
         CArr<double, nb::shape<-1, 3, 3>> R, CArr<double, nb::shape<-1, 3>> t, int loss,
         double loss_scale, bool jacobian, bool intrinsics, Out errors, Out U, Out gk, Out W, Out Vb,
         Out gp) {
        const auto s = central(x0, y0, hx, hy, nx, ny, fx, fy, cx, cy, frame, control);
        raycam::spline::Corners c;
        raycam::spline::Blocks b;
        corner_arrays("spline_central_corner_blocks", s.n_params(), points, pixels, view, R, t, loss, jacobian,
                      intrinsics, errors, U, gk, W, Vb, gp, &c, &b);
        {
          nb::gil_scoped_release nogil;
          raycam::spline::corner_blocks(s, c, loss, loss_scale, jacobian, intrinsics, &b);
        }
        return b.cost;
      },
      "x0"_a, "y0"_a, "hx"_a, "hy"_a, "nx"_a, "ny"_a, "fx"_a, "fy"_a, "cx"_a, "cy"_a,
      "frame"_a.noconvert(), "control"_a.noconvert(), "points"_a.noconvert(), "pixels"_a.noconvert(),
      "view"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "loss"_a, "loss_scale"_a,
      "jacobian"_a, "intrinsics"_a, "errors"_a.noconvert(), "U"_a.noconvert(), "gk"_a.noconvert(),
      "W"_a.noconvert(), "Vb"_a.noconvert(), "gp"_a.noconvert(),
      "Cost of a SplineCentral's corner bundle adjustment, per-corner errors and (zeroed outputs) "
      "its Gauss-Newton blocks U (P,P), gk (P,), W (V,P,6), V (V,6,6), gp (V,6).");

  m.def(
      "spline_central_project",
      [](double x0, double y0, double hx, double hy, int64_t nx, int64_t ny, double fx, double fy,
         double cx, double cy, Vec frame, Vec control, CArr<double, nb::shape<-1, 3>> points,
         MArr<double, nb::shape<-1, 2>> pixels, MArr<bool, nb::shape<-1>> valid, Out dp_dP,
         MArr<int64_t, nb::shape<-1, 16>> indices, MArr<double, nb::shape<-1, 16>> weights) {
        const auto s = central(x0, y0, hx, hy, nx, ny, fx, fy, cx, cy, frame, control);
        const int64_t n = static_cast<int64_t>(points.shape(0));
        const bool jac = dp_dP.shape(0) != 0;
        if (static_cast<int64_t>(pixels.shape(0)) != n || static_cast<int64_t>(valid.shape(0)) != n ||
            static_cast<int64_t>(indices.shape(0)) != n || static_cast<int64_t>(weights.shape(0)) != n ||
            (jac && static_cast<int64_t>(dp_dP.shape(0)) != 6 * n))
          throw std::invalid_argument("spline_central_project: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        raycam::spline::PointProjection pp;
        for (int64_t i = 0; i < n; ++i) {
          raycam::spline::project_point(s, points.data() + 3 * i, jac, &pp);
          pixels.data()[2 * i] = pp.pix[0];
          pixels.data()[2 * i + 1] = pp.pix[1];
          valid.data()[i] = pp.valid;
          if (jac) std::copy(pp.dp_dP, pp.dp_dP + 6, dp_dP.data() + 6 * i);
          std::copy(pp.idx, pp.idx + 16, indices.data() + 16 * i);
          std::copy(pp.w, pp.w + 16, weights.data() + 16 * i);
        }
      },
      "x0"_a, "y0"_a, "hx"_a, "hy"_a, "nx"_a, "ny"_a, "fx"_a, "fy"_a, "cx"_a, "cy"_a,
      "frame"_a.noconvert(), "control"_a.noconvert(), "points"_a.noconvert(), "pixels"_a.noconvert(),
      "valid"_a.noconvert(), "dp_dP"_a.noconvert(), "indices"_a.noconvert(), "weights"_a.noconvert(),
      "SplineCentral projection into preallocated outputs: pixels (N,2), valid (N,), dp_dP (6N, or "
      "empty: no Jacobian), indices and weights (N,16) of the compact parameter Jacobian.");

  m.def(
      "spline_central_pixels_to_q",
      [](double x0, double y0, double hx, double hy, int64_t nx, int64_t ny, double fx, double fy, double cx,
         double cy, Vec frame, Vec control, Pix table_q, Pix table_pixels, Pix pixels,
         MArr<double, nb::shape<-1, 2>> q, MArr<bool, nb::shape<-1>> valid) {
        const auto s = central(x0, y0, hx, hy, nx, ny, fx, fy, cx, cy, frame, control);
        const size_t n = pixels.shape(0);
        if (table_q.shape(0) != table_pixels.shape(0) || q.shape(0) != n || valid.shape(0) != n)
          throw std::invalid_argument("spline_central_pixels_to_q: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        const int64_t m = static_cast<int64_t>(table_q.shape(0));
        for (size_t i = 0; i < n; ++i)
          valid.data()[i] = raycam::spline::pixel_to_q(s, pixels.data() + 2 * i, table_q.data(),
                                                       table_pixels.data(), m, q.data() + 2 * i);
      },
      "x0"_a, "y0"_a, "hx"_a, "hy"_a, "nx"_a, "ny"_a, "fx"_a, "fy"_a, "cx"_a, "cy"_a,
      "frame"_a.noconvert(), "control"_a.noconvert(), "table_q"_a.noconvert(), "table_pixels"_a.noconvert(),
      "pixels"_a.noconvert(), "q"_a.noconvert(), "valid"_a.noconvert(),
      "SplineCentral's inverse warp into preallocated outputs: q (N,2) and valid (N,) of pixels (N,2), "
      "restarting from the table (table_q, table_pixels (M,2)) where Newton from (pixel - c) / f fails.");

  m.def(
      "spline_noncentral_rays",
      [](double x0, double y0, double hx, double hy, int64_t nx, int64_t ny, Vec control, Vec axis, Vec base,
         Pix pixels, MArr<double, nb::shape<-1, 3>> origins, MArr<double, nb::shape<-1, 3>> directions,
         MArr<bool, nb::shape<-1>> valid) {
        const auto s = noncentral("spline_noncentral_rays", x0, y0, hx, hy, nx, ny, control, axis, base);
        const size_t n = pixels.shape(0);
        if (origins.shape(0) != n || directions.shape(0) != n || valid.shape(0) != n)
          throw std::invalid_argument("spline_noncentral_rays: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        for (size_t i = 0; i < n; ++i)
          valid.data()[i] = raycam::spline::ray_at(s, pixels.data() + 2 * i, origins.data() + 3 * i,
                                                   directions.data() + 3 * i);
      },
      "x0"_a, "y0"_a, "hx"_a, "hy"_a, "nx"_a, "ny"_a, "control"_a.noconvert(), "axis"_a.noconvert(),
      "base"_a.noconvert(), "pixels"_a.noconvert(), "origins"_a.noconvert(), "directions"_a.noconvert(), "valid"_a.noconvert(),
      "SplineNoncentral / SplineAxial ray lookup into preallocated outputs: origins, unit directions "
      "(N,3), NaN where not valid (N,).");

  m.def(
      "spline_noncentral_project",
      [](double x0, double y0, double hx, double hy, int64_t nx, int64_t ny, Vec control, Vec axis, Vec base,
         Vec support, double min_support, Pix table_pixels, Pts table_origins, Pts table_directions, Pts points,
         Pix start,
         MArr<double, nb::shape<-1, 2>> pixels, MArr<bool, nb::shape<-1>> valid, Out dp_dX, Out A, Out dk,
         MArr<int64_t, nb::shape<-1, 16>> indices, MArr<double, nb::shape<-1, 16>> weights) {
        auto s = noncentral("spline_noncentral_project", x0, y0, hx, hy, nx, ny, control, axis, base);
        const int64_t n = static_cast<int64_t>(points.shape(0));
        const int64_t P = s.n_params();
        set_support(&s, "spline_noncentral_project", support, min_support);
        check_table("spline_noncentral_project", table_pixels, table_origins, table_directions);
        const bool jac = dp_dX.shape(0) != 0;
        if ((start.shape(0) != 0 && static_cast<int64_t>(start.shape(0)) != n) ||
            static_cast<int64_t>(pixels.shape(0)) != n || static_cast<int64_t>(valid.shape(0)) != n ||
            static_cast<int64_t>(indices.shape(0)) != n || static_cast<int64_t>(weights.shape(0)) != n ||
            (jac && static_cast<int64_t>(dp_dX.shape(0)) != 6 * n) ||
            (jac && static_cast<int64_t>(A.shape(0)) != 2 * s.n_out * n) ||
            (dk.shape(0) != 0 && (!jac || static_cast<int64_t>(dk.shape(0)) != 2 * P * n)))
          throw std::invalid_argument("spline_noncentral_project: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        const auto t = start_table(s, table_pixels, table_origins, table_directions);
        const int k_out = s.n_out;
        std::vector<double> work;
        raycam::spline::LineProjection lp;
        for (int64_t i = 0; i < n; ++i) {
          raycam::spline::project_line(s, t, points.data() + 3 * i, start.shape(0) ? start.data() + 2 * i : nullptr,
                                       jac, &work, &lp);
          pixels.data()[2 * i] = lp.pix[0];
          pixels.data()[2 * i + 1] = lp.pix[1];
          valid.data()[i] = lp.valid;
          std::copy(lp.idx, lp.idx + 16, indices.data() + 16 * i);
          std::copy(lp.w, lp.w + 16, weights.data() + 16 * i);
          if (!jac) continue;
          std::copy(lp.dp_dX, lp.dp_dX + 6, dp_dX.data() + 6 * i);
          std::copy(lp.A, lp.A + 2 * k_out, A.data() + 2 * k_out * i);
          if (!dk.shape(0) || !lp.valid) continue;
          for (int r = 0; r < 2; ++r) {
            double* row = dk.data() + (2 * i + r) * P;
            for (int j = 0; j < 16; ++j)
              for (int c = 0; c < k_out; ++c) row[k_out * lp.idx[j] + c] += lp.w[j] * lp.A[k_out * r + c];
          }
        }
      },
      "x0"_a, "y0"_a, "hx"_a, "hy"_a, "nx"_a, "ny"_a, "control"_a.noconvert(), "axis"_a.noconvert(),
      "base"_a.noconvert(), "support"_a.noconvert(), "min_support"_a, "table_pixels"_a.noconvert(),
      "table_origins"_a.noconvert(), "table_directions"_a.noconvert(), "points"_a.noconvert(), "start"_a.noconvert(), "pixels"_a.noconvert(),
      "valid"_a.noconvert(), "dp_dX"_a.noconvert(), "A"_a.noconvert(), "dk"_a.noconvert(), "indices"_a.noconvert(),
      "weights"_a.noconvert(),
      "SplineNoncentral / SplineAxial projection into preallocated outputs: pixels (N,2), valid (N,); "
      "with a Jacobian (dp_dX of 6N values, else empty) A (2 n_out N), the dense dk (2 P N zeros, or "
      "empty) filled on valid rows; indices, weights (N,16) always. start: (N,2) or (0,2); its "
      "non-finite values are taken from the table line nearest the point.");

  m.def(
      "spline_noncentral_table_start",
      [](double hx, double hy, Pix table_pixels, Pts table_origins, Pts table_directions, Pts points,
         MArr<double, nb::shape<-1, 2>> start) {
        check_table("spline_noncentral_table_start", table_pixels, table_origins, table_directions);
        if (table_pixels.shape(0) == 0 || start.shape(0) != points.shape(0) || !(hx > 0) || !(hy > 0))
          throw std::invalid_argument("spline_noncentral_table_start: needs a table, hx, hy > 0 and one output per point");
        raycam::spline::Noncentral s;
        s.hx = hx;
        s.hy = hy;
        nb::gil_scoped_release nogil;
        const auto t = start_table(s, table_pixels, table_origins, table_directions);
        std::vector<double> work;
        for (size_t i = 0; i < points.shape(0); ++i)
          raycam::spline::table_start(t, points.data() + 3 * i, &work, start.data() + 2 * i);
      },
      "hx"_a, "hy"_a, "table_pixels"_a.noconvert(), "table_origins"_a.noconvert(),
      "table_directions"_a.noconvert(), "points"_a.noconvert(), "start"_a.noconvert(),
      "The start pixels of spline_noncentral_project (the table line nearest each point, in front of "
      "it; the pruned search over blocks of hx x hy pixels), for the tests.");

  m.def(
      "spline_noncentral_corner_blocks",
      [](double x0, double y0, double hx, double hy, int64_t nx, int64_t ny, Vec control, Vec axis, Vec base,
         Vec support, double min_support, Pix table_pixels, Pts table_origins, Pts table_directions, Pix start,
         Pts points,
         Pix pixels, CArr<int64_t, nb::shape<-1>> view, CArr<double, nb::shape<-1, 3, 3>> R,
         CArr<double, nb::shape<-1, 3>> t, int loss, double loss_scale, bool jacobian, bool intrinsics, Out errors,
         Out U, Out gk, Out W, Out Vb, Out gp) {
        const char* func = "spline_noncentral_corner_blocks";
        auto s = noncentral(func, x0, y0, hx, hy, nx, ny, control, axis, base);
        set_support(&s, func, support, min_support);
        check_table(func, table_pixels, table_origins, table_directions);
        if (start.shape(0) != 0 && start.shape(0) != points.shape(0))
          throw std::invalid_argument(std::string(func) + ": start must be empty or hold one pixel per corner");
        raycam::spline::Corners c;
        raycam::spline::Blocks b;
        corner_arrays(func, s.n_params(), points, pixels, view, R, t, loss, jacobian, intrinsics, errors, U, gk, W,
                      Vb, gp, &c, &b);
        {
          nb::gil_scoped_release nogil;
          const auto tab = start_table(s, table_pixels, table_origins, table_directions);
          raycam::spline::noncentral_corner_blocks(s, tab, c, start.shape(0) ? start.data() : nullptr, loss,
                                                   loss_scale, jacobian, intrinsics, &b);
        }
        return b.cost;
      },
      "x0"_a, "y0"_a, "hx"_a, "hy"_a, "nx"_a, "ny"_a, "control"_a.noconvert(), "axis"_a.noconvert(),
      "base"_a.noconvert(), "support"_a.noconvert(), "min_support"_a, "table_pixels"_a.noconvert(),
      "table_origins"_a.noconvert(), "table_directions"_a.noconvert(), "start"_a.noconvert(), "points"_a.noconvert(), "pixels"_a.noconvert(),
      "view"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "loss"_a, "loss_scale"_a, "jacobian"_a,
      "intrinsics"_a, "errors"_a.noconvert(), "U"_a.noconvert(), "gk"_a.noconvert(), "W"_a.noconvert(),
      "Vb"_a.noconvert(), "gp"_a.noconvert(),
      "spline_central_corner_blocks for a SplineNoncentral / SplineAxial: each corner projected from "
      "start (pixels (M,2), or (0,2): the table's nearest line).");
}
