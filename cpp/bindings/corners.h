// SPDX-License-Identifier: BSD-3-Clause
// The corner bundle adjustment's arrays (raycam.calib.corner_bundle), checked and pointed at by
// the kernels' Corners and Blocks (spline_central.h), for every model's corner_blocks binding.
#pragma once

#include <stdexcept>
#include <string>

#include "common.h"
#include "raycam/spline_central.h"

using CornerOut = MArr<double, nb::shape<-1>>;

/// Check the corner bundle's inputs and outputs (func names the kernel) and point c, b at them.
inline void corner_arrays(const char* func, int64_t P, CArr<double, nb::shape<-1, 3>> points,
                          CArr<double, nb::shape<-1, 2>> pixels, CArr<int64_t, nb::shape<-1>> view,
                          CArr<double, nb::shape<-1, 3, 3>> R, CArr<double, nb::shape<-1, 3>> t, int loss,
                          bool jacobian, bool intrinsics, CornerOut errors, CornerOut U, CornerOut gk, CornerOut W,
                          CornerOut Vb, CornerOut gp, raycam::spline::Corners* c, raycam::spline::Blocks* b) {
  const std::string f(func);
  const int64_t n = static_cast<int64_t>(points.shape(0));
  const int64_t V = static_cast<int64_t>(R.shape(0));
  if (loss < 0 || loss > 2) throw std::invalid_argument(f + ": loss must be 0, 1 or 2");
  if (static_cast<int64_t>(pixels.shape(0)) != n || static_cast<int64_t>(view.shape(0)) != n ||
      static_cast<int64_t>(t.shape(0)) != V || static_cast<int64_t>(errors.shape(0)) != n)
    throw std::invalid_argument(f + ": inconsistent array sizes");
  for (int64_t i = 0; i < n; ++i)
    if (view.data()[i] < 0 || view.data()[i] >= V) throw std::invalid_argument(f + ": view out of range");
  if (jacobian && (static_cast<int64_t>(Vb.shape(0)) != 36 * V || static_cast<int64_t>(gp.shape(0)) != 6 * V))
    throw std::invalid_argument(f + ": Vb, gp must hold 36 V and 6 V values");
  if (jacobian && intrinsics &&
      (static_cast<int64_t>(U.shape(0)) != P * P || static_cast<int64_t>(gk.shape(0)) != P ||
       static_cast<int64_t>(W.shape(0)) != 6 * P * V))
    throw std::invalid_argument(f + ": U, gk, W must hold P^2, P and 6 P V values");
  *c = raycam::spline::Corners{points.data(), pixels.data(), view.data(), n, R.data(), t.data(), V};
  b->errors = errors.data();
  b->U = U.data();
  b->gk = gk.data();
  b->W = W.data();
  b->Vb = Vb.data();
  b->gp = gp.data();
}
