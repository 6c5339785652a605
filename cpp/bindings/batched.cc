// SPDX-License-Identifier: BSD-3-Clause
// Batched small kernels over many independent problems (one call, no Python loop).
#include "common.h"

#include <stdexcept>

#include "raycam/sym3_eigen.h"

void bind_batched(nb::module_& m) {
  m.def(
      "sym3_top_eigen",
      [](CArr<double, nb::shape<-1, 3, 3>> S, MArr<double, nb::shape<-1>> w, MArr<double, nb::shape<-1, 3>> v,
         int threads) {
        if (w.shape(0) != S.shape(0) || v.shape(0) != S.shape(0))
          throw std::invalid_argument("sym3_top_eigen: inconsistent array sizes");
        if (threads < 1) throw std::invalid_argument("sym3_top_eigen: threads must be >= 1");
        nb::gil_scoped_release nogil;
        raycam::sym3_top_eigen(S.data(), static_cast<int64_t>(S.shape(0)), w.data(), v.data(), threads);
      },
      "S"_a.noconvert(), "w"_a.noconvert(), "v"_a.noconvert(), "threads"_a = 1,
      "Largest eigenvalue and its unit eigenvector of each symmetric 3x3 matrix (lower triangle), into "
      "preallocated outputs.");
}
