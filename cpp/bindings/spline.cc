// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"

#include <stdexcept>

#include "raycam/spline_central.h"

namespace {

using Vec = CArr<double, nb::shape<-1>>;
using Out = MArr<double, nb::shape<-1>>;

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
        const int64_t n = static_cast<int64_t>(points.shape(0));
        const int64_t V = static_cast<int64_t>(R.shape(0));
        const int64_t P = s.n_params();
        if (loss < 0 || loss > 2) throw std::invalid_argument("spline_central_corner_blocks: loss must be 0, 1 or 2");
        if (static_cast<int64_t>(pixels.shape(0)) != n || static_cast<int64_t>(view.shape(0)) != n ||
            static_cast<int64_t>(t.shape(0)) != V || static_cast<int64_t>(errors.shape(0)) != n)
          throw std::invalid_argument("spline_central_corner_blocks: inconsistent array sizes");
        for (int64_t i = 0; i < n; ++i)
          if (view.data()[i] < 0 || view.data()[i] >= V)
            throw std::invalid_argument("spline_central_corner_blocks: view out of range");
        if (jacobian && (static_cast<int64_t>(Vb.shape(0)) != 36 * V || static_cast<int64_t>(gp.shape(0)) != 6 * V))
          throw std::invalid_argument("spline_central_corner_blocks: Vb, gp must hold 36 V and 6 V values");
        if (jacobian && intrinsics &&
            (static_cast<int64_t>(U.shape(0)) != P * P || static_cast<int64_t>(gk.shape(0)) != P ||
             static_cast<int64_t>(W.shape(0)) != 6 * P * V))
          throw std::invalid_argument("spline_central_corner_blocks: U, gk, W must hold P^2, P and 6 P V values");
        raycam::spline::Corners c{points.data(), pixels.data(), view.data(), n, R.data(), t.data(), V};
        raycam::spline::Blocks b;
        b.errors = errors.data();
        b.U = U.data();
        b.gk = gk.data();
        b.W = W.data();
        b.Vb = Vb.data();
        b.gp = gp.data();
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
}
