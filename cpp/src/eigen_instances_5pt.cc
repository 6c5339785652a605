// SPDX-License-Identifier: BSD-3-Clause
// The one compiled copy of the 5-point solver's fixed-size Eigen decompositions declared in
// raycam/eigen_instances.h.
#include "raycam/eigen_instances.h"

template class Eigen::HessenbergDecomposition<Eigen::Matrix<double, 10, 10>>;
