// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"

#include <stdexcept>

#include "raycam/remap.h"

void bind_remap(nb::module_& m) {
  m.def(
      "remap_map",
      [](int out_kind, CArr<double, nb::shape<4>> out_params, CArr<double, nb::shape<3, 3>> R, int src_kind,
         CArr<double, nb::shape<-1>> src_params, CArr<double, nb::shape<-1>> src_extra,
         MArr<float, nb::shape<-1, -1>> map_x, MArr<float, nb::shape<-1, -1>> map_y) {
        if (out_kind < 0 || out_kind > 2) throw std::invalid_argument("remap_map: unknown output kind");
        static const size_t n_params[3] = {12, 8, 9};
        if (src_kind < 0 || src_kind > 2) throw std::invalid_argument("remap_map: unknown source model");
        if (src_params.shape(0) != n_params[src_kind])
          throw std::invalid_argument("remap_map: wrong number of source parameters");
        if (src_extra.shape(0) < 1) throw std::invalid_argument("remap_map: src_extra needs one value");
        if (map_y.shape(0) != map_x.shape(0) || map_y.shape(1) != map_x.shape(1))
          throw std::invalid_argument("remap_map: map_x and map_y must have one shape");
        const int64_t h = static_cast<int64_t>(map_x.shape(0)), w = static_cast<int64_t>(map_x.shape(1));
        int64_t n;
        {
          nb::gil_scoped_release nogil;
          n = raycam::remap_map(static_cast<raycam::RemapOutput>(out_kind), out_params.data(), R.data(), w, h,
                                static_cast<raycam::RemapSource>(src_kind), src_params.data(), src_extra.data(),
                                map_x.data(), map_y.data());
        }
        return n;
      },
      "out_kind"_a, "out_params"_a.noconvert(), "R"_a.noconvert(), "src_kind"_a, "src_params"_a.noconvert(),
      "src_extra"_a.noconvert(), "map_x"_a.noconvert(), "map_y"_a.noconvert(),
      "Fill float32 remap tables (H,W) in place; returns the number of valid pixels (raycam/remap.h).");
}
