// SPDX-License-Identifier: BSD-3-Clause
// The ray-point bundle adjustment of the non-central model (one line per ray, DOF 4),
// compiled here only: see raycam/ray_point_ba.h (detail::Entry).
#include "raycam/ray_point_ba.h"

namespace raycam {
namespace ba {
namespace detail {

template struct Entry<4>;

}  // namespace detail
}  // namespace ba
}  // namespace raycam
