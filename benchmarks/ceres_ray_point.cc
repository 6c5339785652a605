// SPDX-License-Identifier: BSD-3-Clause
// The ray-point bundle adjustment of bench_bundle.py in Ceres' C++ API, for the side-by-side
// of issue 14 section 3 at 1e5-1e6 rays (pyceres' Python cost functions take ~2 ms per ray
// and evaluation, which makes 1e5 rays impractical; pyceres ships no C++ cost of this form).
//
// Built on demand by ceres_ray_point.py against the system Ceres (Debian's libceres-dev) into
// a shared library and called through ctypes, so raycam and Ceres run in one process.
//
// The problem is the one of ceres_ray_point.py / bench_bundle.ScipyProblem: ray i is the line
// {C_i + lambda D_i} with 4 parameters x_i = (dd, dc) in a chart at the start,
// D_i = (D0_i + B0_i dd) / |.|, C_i = C0_i + B0_i dc; pose j has a rotation vector w_j
// (R_j = exp(w_j) R0_j) and t_j; pose 0 is constant. One residual block per observation,
// e = (I - D D^T)(R_j P + t_j - C_i), 3 residuals, analytic Jacobians; cost 1/2 sum |e|^2.
// Levenberg-Marquardt with DENSE_SCHUR, the rays eliminated first (explicit ordering).
#include <ceres/ceres.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <vector>

namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat32 = Eigen::Matrix<double, 3, 2>;

Mat3 hat(const Vec3& v) {
  Mat3 K;
  K << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return K;
}

// exp(w) and the SO(3) left Jacobian J_l(w) (d(exp(w) q)/dw = -[exp(w) q]x J_l(w)).
void exp_and_left_jacobian(const Vec3& w, Mat3* E, Mat3* J) {
  const double th2 = w.squaredNorm();
  const Mat3 K = hat(w), K2 = K * K;
  double sa, a, b;  // sin(th)/th, (1 - cos th)/th^2, (th - sin th)/th^3
  if (th2 < 1e-8) {
    sa = 1.0 - th2 / 6.0;
    a = 0.5 - th2 / 24.0;
    b = 1.0 / 6.0 - th2 / 120.0;
  } else {
    const double th = std::sqrt(th2);
    sa = std::sin(th) / th;
    a = (1.0 - std::cos(th)) / th2;
    b = (th - std::sin(th)) / (th2 * th);
  }
  *E = Mat3::Identity() + sa * K + a * K2;
  *J = Mat3::Identity() + a * K + b * K2;
}

class RayPointCost final : public ceres::SizedCostFunction<3, 4, 6> {
 public:
  RayPointCost(const double* D0, const double* C0, const Mat32& B0, const Vec3& Q)
      : D0_(D0), C0_(C0), B0_(B0), Q_(Q) {}

  bool Evaluate(double const* const* x, double* res, double** jac) const override {
    const Eigen::Map<const Eigen::Vector2d> dd(x[0]), dc(x[0] + 2);
    const Eigen::Map<const Vec3> w(x[1]), t(x[1] + 3);
    const Vec3 Du = D0_ + B0_ * dd;
    const double nD = Du.norm();
    const Vec3 D = Du / nD;
    const Vec3 C = C0_ + B0_ * dc;
    Mat3 E, Jl;
    exp_and_left_jacobian(w, &E, &Jl);
    const Vec3 RP = E * Q_;
    const Vec3 v = RP + t - C;
    const double s = D.dot(v);
    Eigen::Map<Vec3> e(res);
    e = v - s * D;
    if (jac == nullptr) return true;
    const Mat3 Pi = Mat3::Identity() - D * D.transpose();
    if (jac[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 4, Eigen::RowMajor>> J(jac[0]);
      const Mat32 PB = Pi * B0_;
      J.leftCols<2>() = -(s * Mat3::Identity() + D * v.transpose()) * PB / nD;
      J.rightCols<2>() = -PB;
    }
    if (jac[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 6, Eigen::RowMajor>> J(jac[1]);
      J.leftCols<3>() = -Pi * hat(RP) * Jl;
      J.rightCols<3>() = Pi;
    }
    return true;
  }

 private:
  Eigen::Map<const Vec3> D0_, C0_;
  Mat32 B0_;
  Vec3 Q_;  // R0_j P
};

class Trace final : public ceres::IterationCallback {
 public:
  Trace(double* out, int cap) : out_(out), cap_(cap), t0_(std::chrono::steady_clock::now()) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (n_ < cap_) {
      const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
      out_[2 * n_] = dt;
      out_[2 * n_ + 1] = s.cost;
      ++n_;
    }
    return ceres::SOLVER_CONTINUE;
  }
  int count() const { return n_; }

 private:
  double* out_;
  int cap_, n_ = 0;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace

// Solves the problem; observations (m) need not be sorted. B0 (n_rays, 3, 2) row-major, the
// chart's basis of each start direction; R0 (n_poses, 3, 3) row-major. In/out: xr (n_rays, 4)
// (zeros on entry), pose (n_poses, 6) = (w, t). stats (12): initial cost, final cost,
// successful steps, unsuccessful steps, total time, linear solver time, residual evaluation
// time, Jacobian evaluation time, termination type, setup time (s), trace entries, usable.
// trace (2 * trace_cap): (wall s since the solve started, cost) per iteration.
extern "C" int rp_ceres_solve(int64_t n_rays, int64_t n_poses, int64_t m, const int64_t* ray_index,
                              const int64_t* pose_index, const double* P, const double* D0,
                              const double* C0, const double* B0, const double* R0, double* xr,
                              double* pose, int max_iterations, double tolerance, int threads,
                              double* stats, double* trace, int trace_cap) {
  const auto t_setup = std::chrono::steady_clock::now();
  ceres::Problem problem;
  std::vector<char> used_ray(static_cast<size_t>(n_rays), 0), used_pose(static_cast<size_t>(n_poses), 0);
  for (int64_t a = 0; a < m; ++a) {
    const int64_t i = ray_index[a], j = pose_index[a];
    const Mat32 B = Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>>(B0 + 6 * i);
    const Vec3 Q = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R0 + 9 * j) *
                   Eigen::Map<const Vec3>(P + 3 * a);
    problem.AddResidualBlock(new RayPointCost(D0 + 3 * i, C0 + 3 * i, B, Q), nullptr, xr + 4 * i,
                             pose + 6 * j);
    used_ray[i] = 1;
    used_pose[j] = 1;
  }
  if (used_pose[0]) problem.SetParameterBlockConstant(pose);
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (int64_t i = 0; i < n_rays; ++i)
    if (used_ray[i]) ordering->AddElementToGroup(xr + 4 * i, 0);
  for (int64_t j = 0; j < n_poses; ++j)
    if (used_pose[j]) ordering->AddElementToGroup(pose + 6 * j, 1);
  ceres::Solver::Options opt;
  opt.linear_solver_type = ceres::DENSE_SCHUR;
  opt.linear_solver_ordering.reset(ordering);
  opt.max_num_iterations = max_iterations;
  opt.function_tolerance = tolerance;
  opt.parameter_tolerance = tolerance;
  opt.gradient_tolerance = 1e-14;
  opt.num_threads = threads;
  opt.logging_type = ceres::SILENT;
  Trace tr(trace, trace_cap);
  opt.callbacks.push_back(&tr);
  ceres::Solver::Summary sum;
  stats[9] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_setup).count();
  ceres::Solve(opt, &problem, &sum);
  stats[0] = sum.initial_cost;
  stats[1] = sum.final_cost;
  stats[2] = sum.num_successful_steps;
  stats[3] = sum.num_unsuccessful_steps;
  stats[4] = sum.total_time_in_seconds;
  stats[5] = sum.linear_solver_time_in_seconds;
  stats[6] = sum.residual_evaluation_time_in_seconds;
  stats[7] = sum.jacobian_evaluation_time_in_seconds;
  stats[8] = static_cast<double>(sum.termination_type);
  stats[10] = tr.count();
  stats[11] = sum.IsSolutionUsable() ? 1.0 : 0.0;
  return sum.IsSolutionUsable() ? 0 : 1;
}
