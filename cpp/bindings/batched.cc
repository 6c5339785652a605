// SPDX-License-Identifier: BSD-3-Clause
// Batched small kernels over many independent problems (one call, no Python loop).
#include "common.h"

#include <stdexcept>

#include "raycam/ray_sums.h"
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

  m.def(
      "ray_sums_add",
      [](CArr<double, nb::shape<-1, 3>> P, CArr<bool, nb::shape<-1>> V, CArr<double, nb::shape<3, 3>> R,
         CArr<double, nb::shape<3>> t, bool central, MArr<int64_t, nb::shape<-1>> n, MArr<double, nb::shape<-1, 3>> c,
         MArr<double, nb::shape<-1, 3>> s1, MArr<double, nb::shape<-1, 3, 3>> s2, MArr<bool, nb::shape<-1>> dirty) {
        const size_t N = P.shape(0);
        if (V.shape(0) != N || n.shape(0) != N || c.shape(0) != N || s1.shape(0) != N || s2.shape(0) != N ||
            dirty.shape(0) != N)
          throw std::invalid_argument("ray_sums_add: inconsistent array sizes");
        nb::gil_scoped_release nogil;
        raycam::ray_sums_add(P.data(), V.data(), static_cast<int64_t>(N), R.data(), t.data(), central, n.data(),
                             c.data(), s1.data(), s2.data(), dirty.data());
      },
      "P"_a.noconvert(), "V"_a.noconvert(), "R"_a.noconvert(), "t"_a.noconvert(), "central"_a, "n"_a.noconvert(),
      "c"_a.noconvert(), "s1"_a.noconvert(), "s2"_a.noconvert(), "dirty"_a.noconvert(),
      "Add one posed image's points to the per-pixel moment sums in place (RaySums.add).");
}
