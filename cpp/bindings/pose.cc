// SPDX-License-Identifier: BSD-3-Clause
// Bindings of the absolute-pose kernels: gp3p (batched) and the robust estimator.
#include "common.h"

#include <stdexcept>

#include "raycam/gp3p.h"

namespace {

using Triples = CArr<double, nb::shape<-1, 3, 3>>;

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
}
