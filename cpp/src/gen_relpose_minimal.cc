// SPDX-License-Identifier: BSD-3-Clause
// The near-minimal generalized relative pose: see raycam/gen_relpose_minimal.h (out of line,
// issue 14).
#include "raycam/gen_relpose_minimal.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>

namespace raycam {

namespace detail {

double minimal_relpose_cost(const Eigen::Vector3d* d1, const Eigen::Vector3d* m1,
                            const Eigen::Vector3d* d2, const Eigen::Vector3d* m2, int k,
                            const Eigen::Matrix3d& R, Eigen::Vector3d* p, Eigen::Vector3d* q,
                            Eigen::Vector3d* a, double* b, Eigen::Matrix3d* AtA_inv,
                            Eigen::Vector3d* t) {
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
  for (int i = 0; i < k; ++i) {
    p[i] = R * d1[i];
    q[i] = R * m1[i];
    a[i] = p[i].cross(d2[i]);
    b[i] = d2[i].dot(q[i]) + m2[i].dot(p[i]);
    AtA += a[i] * a[i].transpose();
    Atb += b[i] * a[i];
  }
  bool invertible = false;
  double det = 0.0;
  AtA.computeInverseAndDetWithCheck(*AtA_inv, det, invertible, 1e-14 * std::pow(AtA.trace(), 3) + 1e-300);
  if (!invertible) return std::numeric_limits<double>::infinity();
  *t = -(*AtA_inv) * Atb;
  double f = 0.0;
  for (int i = 0; i < k; ++i) {
    const double e = a[i].dot(*t) + b[i];
    f += e * e;
  }
  return f;
}

}  // namespace detail

MinimalRelposeResult gen_relpose_minimal(const Eigen::Vector3d* d1, const Eigen::Vector3d* m1,
                                         const Eigen::Vector3d* d2, const Eigen::Vector3d* m2,
                                         int k, const Eigen::Matrix3d& R0,
                                         int max_iterations, double step_tol) {
  MinimalRelposeResult res;
  if (k < 6 || k > detail::kMinimalRelposeMaxPairs) return res;
  Eigen::Vector3d p[detail::kMinimalRelposeMaxPairs], q[detail::kMinimalRelposeMaxPairs];
  Eigen::Vector3d a[detail::kMinimalRelposeMaxPairs];
  double b[detail::kMinimalRelposeMaxPairs];
  Eigen::Matrix3d R = R0, Ainv;
  Eigen::Vector3d t;
  double f = detail::minimal_relpose_cost(d1, m1, d2, m2, k, R, p, q, a, b, &Ainv, &t);
  if (!std::isfinite(f)) return res;
  double lambda = 1e-6;
  for (int it = 0; it < max_iterations; ++it) {
    res.iterations = it + 1;
    // projected normal equations at (R, t(R)); p, q, a hold the values at R
    Eigen::Matrix3d JJ = Eigen::Matrix3d::Zero(), JA = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int i = 0; i < k; ++i) {
      const Eigen::Vector3d j = p[i].cross(d2[i].cross(t)) + q[i].cross(d2[i]) + p[i].cross(m2[i]);
      const double e = a[i].dot(t) + b[i];
      JJ += j * j.transpose();
      JA += j * a[i].transpose();
      g += e * j;
    }
    const Eigen::Matrix3d H = JJ - JA * Ainv * JA.transpose();
    bool accepted = false;
    Eigen::Vector3d w;
    for (int tries = 0; tries < 6 && !accepted; ++tries) {
      Eigen::Matrix3d Hd = H;
      Hd.diagonal() += lambda * (H.diagonal().array().abs() + 1e-12 * H.trace()).matrix();
      w = -Hd.ldlt().solve(g);
      const double wn = w.norm();
      if (!(wn < 1e3)) { lambda *= 10.0; continue; }
      if (wn > 0.5) w *= 0.5 / wn;  // trust region on the rotation step
      const Eigen::Matrix3d Rc = detail::so3_exp(w) * R;
      Eigen::Matrix3d Ainv_c;
      Eigen::Vector3d t_c;
      Eigen::Vector3d pc[detail::kMinimalRelposeMaxPairs], qc[detail::kMinimalRelposeMaxPairs];
      Eigen::Vector3d ac[detail::kMinimalRelposeMaxPairs];
      double bc[detail::kMinimalRelposeMaxPairs];
      const double fc = detail::minimal_relpose_cost(d1, m1, d2, m2, k, Rc, pc, qc, ac, bc, &Ainv_c, &t_c);
      if (fc <= f) {
        accepted = true;
        R = Rc; t = t_c; f = fc; Ainv = Ainv_c;
        for (int i = 0; i < k; ++i) { p[i] = pc[i]; q[i] = qc[i]; a[i] = ac[i]; b[i] = bc[i]; }
        lambda = std::max(lambda * 0.1, 1e-12);
      } else {
        lambda *= 10.0;
      }
    }
    // no descent left (a stationary point within rounding) or a negligible step
    if (!accepted || w.norm() < step_tol || f == 0.0) {
      res.converged = true;
      break;
    }
  }
  // re-orthonormalise (the exponential map keeps R on SO(3) up to rounding)
  const Eigen::Quaterniond qn(R);
  res.pose = Pose{qn.normalized().toRotationMatrix(), t};
  res.cost = f;
  return res;
}

}  // namespace raycam
