// SPDX-License-Identifier: BSD-3-Clause
// Generalized relative pose of locally central data from 5 + 1 pairs: five pairs of one camera
// (central 5-point solver, raycam/relpose_5pt.h) and one pair of another camera (metric scale).
//
// Locally central data (every match inside one camera of a rig, gen_relpose_17pt.h): pair i has
// the same origin c in both frames (x2 = R x1 + t, rig frames). Grouping the pairs by that origin,
// a group with centre c is a central camera pair once its origins are shifted to c: with
// x2 - c = R (x1 - c) + t', t' = R c + t - c, so its bearings satisfy y2^T [t']x R y1 = 0 with
// the rig's R. Five pairs of the group give R and the direction u of t' (up to 10 solutions,
// cheirality on the five). One pair j of another group then fixes the scale: t = l u + c - R c
// makes the generalized epipolar constraint t . (R d1_j x d2_j) = -(d2_j . R m1_j + m2_j . R d1_j)
// linear in l, and l > 0 keeps the five in front (no information on l, e.g. pure translation:
// l = 1). With one group only (all rays through one
// point) the data is central and the scale unobservable (gen_relpose_17pt's central path).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "raycam/gen_relpose_17pt.h"
#include "raycam/pose.h"
#include "raycam/relpose_5pt.h"

namespace raycam {

// Pairs grouped by their common origin (same point in frame 1 and frame 2, normalised frame).
struct RelposePairGroups {
  std::vector<int32_t> group;                  // per pair, -1 when o1 and o2 differ
  std::vector<std::vector<int64_t>> members;   // per group
  std::vector<Eigen::Vector3d> centre;         // per group (mean of its origins)
  std::vector<int64_t> base;                   // pairs of groups with >= 5 members
  int64_t num_grouped = 0;
  // a 5 + 1 sample exists: a group with >= 5 pairs and a pair outside it
  bool usable() const { return !base.empty() && members.size() >= 2; }
};

// Groups pairs whose origins coincide within tol (normalised units: the RMS origin distance
// from the centroid is 1). At most max_groups groups; more (e.g. generic rays that happen to
// be locally central) leaves the result unusable.
inline RelposePairGroups group_relpose_pairs(const RelposeData& D, double tol = 1e-7, int max_groups = 64) {
  RelposePairGroups G;
  const int64_t n = D.size();
  G.group.assign(static_cast<size_t>(n), -1);
  for (int64_t i = 0; i < n; ++i) {
    if (!((D.o1[i] - D.o2[i]).norm() <= tol)) continue;
    int32_t g = -1;
    for (size_t k = 0; k < G.centre.size() && g < 0; ++k)
      if ((D.o1[i] - G.centre[k]).norm() <= tol) g = static_cast<int32_t>(k);
    if (g < 0) {
      if (static_cast<int>(G.centre.size()) >= max_groups) return RelposePairGroups{};
      g = static_cast<int32_t>(G.centre.size());
      G.centre.push_back(D.o1[i]);
      G.members.emplace_back();
    }
    G.group[i] = g;
    G.members[g].push_back(i);
    ++G.num_grouped;
  }
  for (const auto& m : G.members)
    if (m.size() >= 5) G.base.insert(G.base.end(), m.begin(), m.end());
  return G;
}

// A 5 + 1 sample: a pair of a group with >= 5 pairs, four more of its group, one grouped pair
// of another group (requires G.usable()).
inline void draw_5p1_sample(const RelposePairGroups& G, std::mt19937_64& gen, int64_t* out) {
  std::uniform_int_distribution<size_t> pick_base(0, G.base.size() - 1);
  const int64_t first = G.base[pick_base(gen)];
  const std::vector<int64_t>& mem = G.members[static_cast<size_t>(G.group[first])];
  out[0] = first;
  std::uniform_int_distribution<size_t> pick_mem(0, mem.size() - 1);
  for (int k = 1; k < 5; ++k) {
    while (true) {
      const int64_t v = mem[pick_mem(gen)];
      bool dup = false;
      for (int j = 0; j < k; ++j) dup |= out[j] == v;
      if (!dup) { out[k] = v; break; }
    }
  }
  std::uniform_int_distribution<int64_t> pick_any(0, static_cast<int64_t>(G.group.size()) - 1);
  while (true) {
    const int64_t v = pick_any(gen);
    if (G.group[v] >= 0 && G.group[v] != G.group[first]) { out[5] = v; return; }
  }
}

namespace detail {

// The metric pose of a central 5-point pose (R, u) of the cameras at c with pair j fixing
// the scale along u; false if the pair puts it at a non-positive or non-finite scale.
inline bool scale_by_pair(const RelposeData& D, int64_t j, const Eigen::Vector3d& c, const Pose& central, Pose* out) {
  const Eigen::Matrix3d& R = central.R;
  const Eigen::Vector3d Rd1 = R * D.d1[j];
  const Eigen::Vector3d nj = Rd1.cross(D.d2[j]);
  const double b = D.d2[j].dot(R * D.m1[j]) + D.m2[j].dot(Rd1);
  const Eigen::Vector3d shift = c - R * c;
  const double den = central.t.dot(nj);
  // den = 0 (e.g. pure translation: every camera moves along t, and pair j's epipolar
  // plane holds t): the pair says nothing about the scale; keep the unit one, which the
  // scoring judges and the final classification reports unobservable
  const double l = std::abs(den) <= 1e-9 * nj.norm() ? 1.0 : -(b + shift.dot(nj)) / den;
  if (!(l > 0) || !std::isfinite(l)) return false;
  *out = Pose{R, l * central.t + shift};
  return true;
}

}  // namespace detail

// The poses (normalised frame) of a 5 + 1 sample: pairs sample[0..5) share the origin c, pair
// sample[5] has another one. Returns their number (<= 10). With keep, a candidate whose metric
// pose (from the unpolished central one) fails keep(pose, ctx) is dropped before the 5-point
// solver polishes it (relpose_5pt's filtered form); the poses returned are the polished ones.
inline int gen_relpose_5p1pt(const RelposeData& D, const int64_t* sample, const Eigen::Vector3d& c,
                             std::array<Pose, 10>* out, Relpose5ptKeep keep = nullptr, const void* ctx = nullptr) {
  Eigen::Vector3d y1[5], y2[5];
  for (int k = 0; k < 5; ++k) { y1[k] = D.d1[sample[k]]; y2[k] = D.d2[sample[k]]; }
  struct Filter {
    const RelposeData* D;
    int64_t j;
    const Eigen::Vector3d* c;
    Relpose5ptKeep keep;
    const void* ctx;
  } const f{&D, sample[5], &c, keep, ctx};
  auto metric_keep = [](const Pose& central, const void* p) {
    const Filter& F = *static_cast<const Filter*>(p);
    Pose m;
    return detail::scale_by_pair(*F.D, F.j, *F.c, central, &m) && (F.keep == nullptr || F.keep(m, F.ctx));
  };
  std::array<Pose, 10> central;
  const int nc = relpose_5pt(y1, y2, &central, metric_keep, &f);
  int count = 0;
  for (int k = 0; k < nc; ++k)
    if (detail::scale_by_pair(D, sample[5], c, central[k], &(*out)[count])) ++count;
  return count;
}

}  // namespace raycam
