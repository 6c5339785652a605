// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"
#include "corners.h"

#include <stdexcept>
#include <string>

#include "raycam/parametric.h"

namespace {

using Vec = CArr<double, nb::shape<-1>>;
using Out = MArr<double, nb::shape<-1>>;

/// The model of raycam.models.parametric's `_native()`: kind 0 PinholeBrown (P 9 or 12),
/// 1 KannalaBrandt (8), 2 KannalaBrandtAxial (10), 3 UnifiedOmni (5 or 9).
raycam::parametric::Model model(const char* func, int kind, Vec params, double limit) {
  const int P = static_cast<int>(params.shape(0));
  const bool ok = (kind == 0 && (P == 9 || P == 12)) || (kind == 1 && P == 8) || (kind == 2 && P == 10) ||
                  (kind == 3 && (P == 5 || P == 9));
  if (!ok)
    throw std::invalid_argument(std::string(func) + ": kind " + std::to_string(kind) + " takes no " +
                                std::to_string(P) + " params");
  return raycam::parametric::Model{static_cast<raycam::parametric::Kind>(kind), P, params.data(), limit};
}

}  // namespace

void bind_parametric(nb::module_& m) {
  m.def(
      "parametric_fold",
      [](int kind, Vec coeffs) {
        const int n = static_cast<int>(coeffs.shape(0));
        if (!((kind == 0 && n == 8) || (kind == 1 && n == 4)))
          throw std::invalid_argument(
              "parametric_fold: kind 0 takes Brown's 8 coefficients, kind 1 Kannala-Brandt's 4");
        return kind == 0 ? raycam::parametric::brown_max_r2(coeffs.data())
                         : raycam::parametric::kb_theta_max(coeffs.data());
      },
      "kind"_a, "coeffs"_a.noconvert(),
      "The fold of a radial profile: Brown's max r^2 (kind 0, k1 k2 p1 p2 k3 k4 k5 k6) or "
      "Kannala-Brandt's theta_max (kind 1, k1..k4), as parametric._first_fold.");

  m.def(
      "parametric_corner_blocks",
      [](int kind, Vec params, double limit, CArr<double, nb::shape<-1, 3>> points,
         CArr<double, nb::shape<-1, 2>> pixels, CArr<int64_t, nb::shape<-1>> view,
         CArr<double, nb::shape<-1, 3, 3>> R, CArr<double, nb::shape<-1, 3>> t, int loss, double loss_scale,
         bool jacobian, bool intrinsics, Out errors, Out U, Out gk, Out W, Out Vb, Out gp) {
        const char* func = "parametric_corner_blocks";
        const auto md = model(func, kind, params, limit);
        raycam::spline::Corners c;
        raycam::spline::Blocks b;
        corner_arrays(func, md.n_params, points, pixels, view, R, t, loss, jacobian, intrinsics, errors, U, gk, W,
                      Vb, gp, &c, &b);
        {
          nb::gil_scoped_release nogil;
          raycam::parametric::corner_blocks(md, c, loss, loss_scale, jacobian, intrinsics, &b);
        }
        return b.cost;
      },
      "kind"_a, "params"_a.noconvert(), "limit"_a, "points"_a.noconvert(), "pixels"_a.noconvert(),
      "view"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "loss"_a, "loss_scale"_a, "jacobian"_a,
      "intrinsics"_a, "errors"_a.noconvert(), "U"_a.noconvert(), "gk"_a.noconvert(), "W"_a.noconvert(),
      "Vb"_a.noconvert(), "gp"_a.noconvert(),
      "spline_central_corner_blocks for a parametric model (kind, params, fold limit: parametric.h).");

  m.def(
      "parametric_project",
      [](int kind, Vec params, double limit, CArr<double, nb::shape<-1, 3>> points,
         MArr<double, nb::shape<-1, 2>> pixels, MArr<bool, nb::shape<-1>> valid, Out dp_dP, Out dp_dk) {
        const char* func = "parametric_project";
        const auto md = model(func, kind, params, limit);
        const int64_t n = static_cast<int64_t>(points.shape(0)), P = md.n_params;
        const bool jac = dp_dP.shape(0) != 0;
        if (static_cast<int64_t>(pixels.shape(0)) != n || static_cast<int64_t>(valid.shape(0)) != n ||
            (jac && (static_cast<int64_t>(dp_dP.shape(0)) != 6 * n ||
                     static_cast<int64_t>(dp_dk.shape(0)) != 2 * P * n)))
          throw std::invalid_argument(std::string(func) + ": inconsistent array sizes");
        nb::gil_scoped_release nogil;
        raycam::parametric::Projection pp;
        for (int64_t i = 0; i < n; ++i) {
          raycam::parametric::project(md, points.data() + 3 * i, jac, &pp);
          pixels.data()[2 * i] = pp.pix[0];
          pixels.data()[2 * i + 1] = pp.pix[1];
          valid.data()[i] = pp.valid;
          if (!jac) continue;
          std::copy(pp.dp, pp.dp + 6, dp_dP.data() + 6 * i);
          std::copy(pp.dk, pp.dk + 2 * P, dp_dk.data() + 2 * P * i);
        }
      },
      "kind"_a, "params"_a.noconvert(), "limit"_a, "points"_a.noconvert(), "pixels"_a.noconvert(),
      "valid"_a.noconvert(), "dp_dP"_a.noconvert(), "dp_dk"_a.noconvert(),
      "Project points (N,3) with a parametric model: pixels (N,2), valid (N,) and, unless dp_dP is "
      "empty, d pixel / d point (N,2,3) and d pixel / d params (N,2,P) (not masked: the caller "
      "ignores rows that are not valid).");
}
