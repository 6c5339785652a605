// SPDX-License-Identifier: BSD-3-Clause
// The one compiled copy of the Eigen decompositions declared in raycam/eigen_instances.h.
#include "raycam/eigen_instances.h"

template class Eigen::JacobiSVD<Eigen::Matrix3d>;
template class Eigen::JacobiSVD<Eigen::MatrixXd>;
template class Eigen::HouseholderQR<Eigen::MatrixXd>;
template class Eigen::ColPivHouseholderQR<Eigen::MatrixXd>;
