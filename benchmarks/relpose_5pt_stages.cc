// SPDX-License-Identifier: BSD-3-Clause
// Where the time of one relpose_5pt call goes: the solver compiled with its stage timers
// (RAYCAM_5PT_STAGES, see cpp/src/relpose_5pt.cc) on random noise-free samples.
// Build and run (benchmarks/bench_relpose_5pt.py does both):
//   g++ -O3 -std=c++17 -DRAYCAM_5PT_STAGES -Icpp/include -I<eigen3> \
//       benchmarks/relpose_5pt_stages.cc cpp/src/{relpose_8pt,eigen_instances}.cc \
//       -o /tmp/relpose_5pt_stages && /tmp/relpose_5pt_stages 20000 [poses.bin]
#include "../cpp/src/relpose_5pt.cc"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <random>

int main(int argc, char** argv) {
  const int n = argc > 1 ? std::atoi(argv[1]) : 20000;
  std::mt19937_64 rng(12345);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<std::array<Eigen::Vector3d, 10>> samples(static_cast<size_t>(n));
  for (auto& s : samples) {
    const Eigen::Vector3d w(g(rng), g(rng), g(rng));
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.3 * w.norm(), w.normalized()).toRotationMatrix();
    const Eigen::Vector3d t(g(rng), g(rng), g(rng));
    for (int k = 0; k < 5; ++k) {
      const Eigen::Vector3d X(g(rng), g(rng), 4.0 + g(rng));
      s[static_cast<size_t>(k)] = X.normalized();
      s[static_cast<size_t>(k + 5)] = (R * X + t).normalized();
    }
  }
  // the calls in batches of 500: each stage's (and the total's) least-disturbed batch counts,
  // since the machine is shared (other jobs only ever add time)
  const int batch = 500, nb = std::max(1, n / batch);
  std::array<raycam::Pose, 10> out;
  std::array<double, 10> best;
  best.fill(1e30);
  double best_total = 1e30;
  int64_t sols = 0;
  for (int b = 0; b < nb; ++b) {
    raycam::stages5::seconds.fill(0.0);
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = b * batch; i < (b + 1) * batch; ++i)
      sols += raycam::relpose_5pt(samples[static_cast<size_t>(i)].data(), samples[static_cast<size_t>(i)].data() + 5, &out);
    best_total = std::min(best_total, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / batch);
    for (size_t k = 0; k < 10; ++k) best[k] = std::min(best[k], raycam::stages5::seconds[k] / batch);
  }
  const char* names[10] = {"null space (QR 9x5)", "constraint matrix 10x20", "elimination (LU 10x10)",
                           "action matrix, balance, Hessenberg", "characteristic polynomial",
                           "real roots (Sturm, Newton)", "back-substitution (y, z)",
                           "decomposition, cheirality", "polishing (Gauss-Newton)", "rotation projection (SVD)"};
  double staged = 0.0;
  for (size_t k = 0; k < 10; ++k) {
    std::printf("%-38s %8.3f us\n", names[k], 1e6 * best[k]);
    staged += best[k];
  }
  std::printf("%-38s %8.3f us (least-disturbed batch of %d, timers included; sum of the stages' %.3f us)\n",
              "total per call", 1e6 * best_total, batch, 1e6 * staged);
  std::printf("poses per call %.3f\n", static_cast<double>(sols) / (nb * batch));
  if (argc > 2) {  // the poses of every call (count, then R row-major and t), to compare builds
    FILE* f = std::fopen(argv[2], "wb");
    for (const auto& s : samples) {
      const double k = raycam::relpose_5pt(s.data(), s.data() + 5, &out);
      std::fwrite(&k, sizeof k, 1, f);
      for (int j = 0; j < 10; ++j) {
        double v[12] = {0};
        if (j < k) {
          for (int e = 0; e < 9; ++e) v[e] = out[static_cast<size_t>(j)].R(e / 3, e % 3);
          for (int e = 0; e < 3; ++e) v[9 + e] = out[static_cast<size_t>(j)].t(e);
        }
        std::fwrite(v, sizeof(double), 12, f);
      }
    }
    std::fclose(f);
  }
  return 0;
}
