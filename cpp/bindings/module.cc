// SPDX-License-Identifier: BSD-3-Clause
// raycam._core: the native kernels. One bind_<area> function per file in cpp/bindings/.
#include "common.h"

void bind_triangulate(nb::module_& m);
void bind_bundle(nb::module_& m);
void bind_pose(nb::module_& m);
void bind_relpose(nb::module_& m);
void bind_remap(nb::module_& m);
void bind_generic(nb::module_& m);
void bind_spline(nb::module_& m);
void bind_parametric(nb::module_& m);
void bind_batched(nb::module_& m);

NB_MODULE(_core, m) {
  m.doc() = "raycam native kernels (private: use the public raycam API, which validates inputs)";
  bind_triangulate(m);
  bind_bundle(m);
  bind_pose(m);
  bind_relpose(m);
  bind_remap(m);
  bind_generic(m);
  bind_spline(m);
  bind_parametric(m);
  bind_batched(m);
}
