// SPDX-License-Identifier: BSD-3-Clause
#include "common.h"

#include <stdexcept>

#include "raycam/triangulate.h"

namespace {

using Rays3 = CArr<double, nb::shape<-1, -1, 3>>;
using Vec3s = CArr<double, nb::shape<-1, 3>>;

nb::tuple issue_tuple(const raycam::InputIssue& issue) {
  return nb::make_tuple(issue.index, issue.reason);
}

}  // namespace

void bind_triangulate(nb::module_& m) {
  m.def(
      "triangulate_midpoint",
      [](Rays3 origins, Rays3 directions, double min_eigenvalue, MArr<double, nb::shape<-1, 3>> X,
         MArr<bool, nb::shape<-1>> valid, nb::object rms_obj) {
        const int64_t n = static_cast<int64_t>(origins.shape(0));
        const int k = static_cast<int>(origins.shape(1));
        if (directions.shape(0) != origins.shape(0) || directions.shape(1) != origins.shape(1) ||
            X.shape(0) != origins.shape(0) || valid.shape(0) != origins.shape(0))
          throw std::invalid_argument("triangulate_midpoint: inconsistent array sizes");
        if (k < 2) throw std::invalid_argument("triangulate_midpoint: needs K >= 2 rays per point");
        double* rms = nullptr;
        if (!rms_obj.is_none()) {
          auto r = nb::cast<MArr<double, nb::shape<-1>>>(rms_obj);
          if (r.shape(0) != origins.shape(0))
            throw std::invalid_argument("triangulate_midpoint: rms has the wrong size");
          rms = r.data();
        }
        raycam::InputIssue issue;
        {
          nb::gil_scoped_release nogil;
          issue = raycam::triangulate_midpoint(origins.data(), directions.data(), n, k,
                                               min_eigenvalue, X.data(), valid.data(), rms);
        }
        return issue_tuple(issue);
      },
      "origins"_a.noconvert(), "directions"_a.noconvert(), "min_eigenvalue"_a, "X"_a.noconvert(),
      "valid"_a.noconvert(), "rms"_a.none(),
      "Dense mid-point triangulation into preallocated outputs; returns (bad_index, reason).");

  m.def(
      "triangulate_midpoint_tracks",
      [](Vec3s origins, Vec3s directions, CArr<int64_t, nb::shape<-1>> track, double min_eigenvalue,
         MArr<double, nb::shape<-1, 3>> X, MArr<bool, nb::shape<-1>> valid, nb::object rms_obj) {
        const int64_t m_rays = static_cast<int64_t>(origins.shape(0));
        const int64_t n = static_cast<int64_t>(X.shape(0));
        if (directions.shape(0) != origins.shape(0) || track.shape(0) != origins.shape(0) ||
            valid.shape(0) != X.shape(0))
          throw std::invalid_argument("triangulate_midpoint_tracks: inconsistent array sizes");
        double* rms = nullptr;
        if (!rms_obj.is_none()) {
          auto r = nb::cast<MArr<double, nb::shape<-1>>>(rms_obj);
          if (r.shape(0) != X.shape(0))
            throw std::invalid_argument("triangulate_midpoint_tracks: rms has the wrong size");
          rms = r.data();
        }
        raycam::InputIssue issue;
        {
          nb::gil_scoped_release nogil;
          issue = raycam::triangulate_midpoint_tracks(origins.data(), directions.data(),
                                                      track.data(), m_rays, n, min_eigenvalue,
                                                      X.data(), valid.data(), rms);
        }
        return issue_tuple(issue);
      },
      "origins"_a.noconvert(), "directions"_a.noconvert(), "track"_a.noconvert(),
      "min_eigenvalue"_a, "X"_a.noconvert(), "valid"_a.noconvert(), "rms"_a.none(),
      "Ragged mid-point triangulation into preallocated outputs; returns (bad_index, reason).");
}
