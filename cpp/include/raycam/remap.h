// SPDX-License-Identifier: BSD-3-Clause
// Reprojection maps: for every pixel of an output view (pinhole, equirectangular, cylindrical),
// the pixel of a parametric source camera that sees the same direction, as float32 maps for
// cv2.remap.
//
// Output pixel (u, v) -> direction d_out in the output frame:
//   pinhole:          d_out = ((u - cx) / fx, (v - cy) / fy, 1)
//   equirectangular:  lon = (u - cx) / fx, lat = (v - cy) / fy (radians),
//                     d_out = (cos(lat) sin(lon), sin(lat), cos(lat) cos(lon))
//   cylindrical:      lon = (u - cx) / fx, h = (v - cy) / fy, d_out = (sin(lon), h, cos(lon))
// then d_cam = R^T d_out with R = out_from_cam (OpenCV's rectification R), and the source model
// projects d_cam:
//   brown (OpenCV rational): params fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6, extra = {max_r2}
//   kannala-brandt (cv2.fisheye): fx fy cx cy k1 k2 k3 k4, extra = {theta_max}
//   unified (Mei, cv2.omnidir): xi fx fy cx cy k1 k2 p1 p2, extra = {max_r2 of its distortion}
// with the same validity as raycam.models.parametric (Z > 0 and r^2 < max_r2 with a positive
// distortion Jacobian for brown; theta < theta_max for KB; s_z > -min(xi, 1/xi) for unified).
// Pixels (0, 0) = centre of the top-left pixel on both sides. Invalid output pixels get NaN in
// both maps (cv2.remap then uses the border value).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

// The Brown-Conrady row loop vectorises; on x86-64 with GCC or Clang it is also compiled for
// AVX2 + FMA and that copy is used when the CPU has them (checked at run time), about 3x
// faster than the SSE2 baseline.
#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)
#define RAYCAM_REMAP_AVX2 1
#define RAYCAM_ALWAYS_INLINE __attribute__((always_inline)) inline
#else
#define RAYCAM_REMAP_AVX2 0
#define RAYCAM_ALWAYS_INLINE inline
#endif

namespace raycam {

enum class RemapOutput : int { Pinhole = 0, Equirectangular = 1, Cylindrical = 2 };
enum class RemapSource : int { Brown = 0, KannalaBrandt = 1, Unified = 2 };

namespace remap_detail {

// OpenCV's rational Brown-Conrady on normalised coordinates; false outside the one-to-one region.
inline bool brown_distort(double x, double y, const double* k, double max_r2, double* xd, double* yd) {
  const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3], k3 = k[4], k4 = k[5], k5 = k[6], k6 = k[7];
  const double r2 = x * x + y * y;
  if (!(r2 < max_r2)) return false;
  const double A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6));
  const double rad = A / B;
  const double dA = k1 + r2 * (2 * k2 + 3 * k3 * r2);
  const double dB = k4 + r2 * (2 * k5 + 3 * k6 * r2);
  const double drad = (dA * B - A * dB) / (B * B);
  const double xy = x * y;
  *xd = x * rad + 2 * p1 * xy + p2 * (r2 + 2 * x * x);
  *yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * xy;
  const double j00 = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x;
  const double j01 = 2 * xy * drad + 2 * p1 * x + 2 * p2 * y;
  const double j11 = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x;
  return j00 * j11 - j01 * j01 > 0;
}

// Project a camera-frame direction through the source model; false where not valid.
inline bool project(RemapSource src, const double* p, const double* extra, double X, double Y, double Z,
                    double* u, double* v) {
  switch (src) {
    case RemapSource::Brown: {
      if (!(Z > 0)) return false;
      double xd, yd;
      if (!brown_distort(X / Z, Y / Z, p + 4, extra[0], &xd, &yd)) return false;
      *u = p[0] * xd + p[2];
      *v = p[1] * yd + p[3];
      return true;
    }
    case RemapSource::KannalaBrandt: {
      const double rho = std::sqrt(X * X + Y * Y);
      if (!(rho * rho + Z * Z > 0)) return false;
      const double t = std::atan2(rho, Z);
      if (!(t < extra[0])) return false;
      const double t2 = t * t;
      const double td = t * (1 + t2 * (p[4] + t2 * (p[5] + t2 * (p[6] + t2 * p[7]))));
      const double c = rho > 0 ? X / rho : 0.0, s = rho > 0 ? Y / rho : 0.0;
      *u = p[0] * td * c + p[2];
      *v = p[1] * td * s + p[3];
      return true;
    }
    case RemapSource::Unified: {
      const double n = std::sqrt(X * X + Y * Y + Z * Z);
      if (!(n > 0)) return false;
      const double xi = p[0];
      const double w = xi > 0 ? std::min(xi, 1.0 / xi) : 0.0;
      const double sx = X / n, sy = Y / n, sz = Z / n;
      if (!(sz > -w)) return false;
      const double mz = sz + xi;
      if (!(mz > 0)) return false;
      const double k[8] = {p[5], p[6], p[7], p[8], 0.0, 0.0, 0.0, 0.0};
      double xd, yd;
      if (!brown_distort(sx / mz, sy / mz, k, extra[0], &xd, &yd)) return false;
      *u = p[1] * xd + p[3];
      *v = p[2] * yd + p[4];
      return true;
    }
  }
  return false;
}

}  // namespace remap_detail

namespace remap_detail {

// Branch-free Brown-Conrady projection of one camera-frame point (the hot loop of the common
// undistortion map): written so that the compiler can vectorise the row loop.
RAYCAM_ALWAYS_INLINE void brown_pixel(const double* p, double max_r2, double X, double Y, double Z, double* u, double* v) {
  const double k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7], k3 = p[8], k4 = p[9], k5 = p[10], k6 = p[11];
  const double iz = 1.0 / Z;
  const double x = X * iz, y = Y * iz;
  const double r2 = x * x + y * y;
  const double A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6));
  const double iB = 1.0 / B;
  const double rad = A * iB;
  const double dA = k1 + r2 * (2 * k2 + 3 * k3 * r2);
  const double dB = k4 + r2 * (2 * k5 + 3 * k6 * r2);
  const double drad = (dA * B - A * dB) * iB * iB;
  const double xy = x * y;
  const double xd = x * rad + 2 * p1 * xy + p2 * (r2 + 2 * x * x);
  const double yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * xy;
  const double j00 = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x;
  const double j01 = 2 * xy * drad + 2 * p1 * x + 2 * p2 * y;
  const double j11 = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x;
  // NaN unless Z > 0, r2 < max_r2 and a positive Jacobian determinant: a select, no branch
  const double bad = (Z > 0 ? 0.0 : 1.0) + (r2 < max_r2 ? 0.0 : 1.0) + (j00 * j11 - j01 * j01 > 0 ? 0.0 : 1.0);
  const double keep = bad == 0.0 ? 1.0 : std::numeric_limits<double>::quiet_NaN();
  *u = (p[0] * xd + p[2]) * keep;
  *v = (p[1] * yd + p[3]) * keep;
}

template <RemapOutput Out>
RAYCAM_ALWAYS_INLINE void out_direction(double a, double b, double cb, double sb, double* dx, double* dy, double* dz) {
  if constexpr (Out == RemapOutput::Pinhole) {
    *dx = a; *dy = b; *dz = 1.0;
  } else if constexpr (Out == RemapOutput::Equirectangular) {
    *dx = cb * std::sin(a); *dy = sb; *dz = cb * std::cos(a);
  } else {
    *dx = std::sin(a); *dy = b; *dz = std::cos(a);
  }
}

template <RemapOutput Out, RemapSource Src>
RAYCAM_ALWAYS_INLINE int64_t fill(const double* op, const double* R, int64_t width, int64_t height, const double* sp,
             const double* extra, float* map_x, float* map_y) {
  const double ifx = 1.0 / op[0], ify = 1.0 / op[1], cx = op[2], cy = op[3];
  const float nan = std::numeric_limits<float>::quiet_NaN();
  // the output column's coordinate is the same on every row: computed once (this also keeps
  // integer-to-double conversions out of the row loop, which lets the compiler vectorise it)
  std::vector<double> as(static_cast<size_t>(width));
  for (int64_t c = 0; c < width; ++c) as[c] = (static_cast<double>(c) - cx) * ifx;
  const double* a_row = as.data();
  for (int64_t r = 0; r < height; ++r) {
    const double b = (static_cast<double>(r) - cy) * ify;
    const double cb = std::cos(b), sb = std::sin(b);
    float* mx = map_x + r * width;
    float* my = map_y + r * width;
    for (int64_t c = 0; c < width; ++c) {
      double dx, dy, dz;
      out_direction<Out>(a_row[c], b, cb, sb, &dx, &dy, &dz);
      // d_cam = R^T d_out
      const double X = R[0] * dx + R[3] * dy + R[6] * dz;
      const double Y = R[1] * dx + R[4] * dy + R[7] * dz;
      const double Z = R[2] * dx + R[5] * dy + R[8] * dz;
      double u, v;
      if constexpr (Src == RemapSource::Brown) {
        brown_pixel(sp, extra[0], X, Y, Z, &u, &v);  // NaN where not valid
        mx[c] = static_cast<float>(u);
        my[c] = static_cast<float>(v);
      } else {
        const bool ok = project(Src, sp, extra, X, Y, Z, &u, &v);
        mx[c] = ok ? static_cast<float>(u) : nan;
        my[c] = ok ? static_cast<float>(v) : nan;
      }
    }
  }
  int64_t n_valid = 0;
  for (int64_t i = 0; i < width * height; ++i) n_valid += (map_x[i] == map_x[i]);
  return n_valid;
}

#if RAYCAM_REMAP_AVX2
template <RemapOutput Out>
__attribute__((target("avx2,fma"))) int64_t fill_brown_avx2(const double* op, const double* R, int64_t w, int64_t h,
                                                           const double* sp, const double* extra, float* mx,
                                                           float* my) {
  return fill<Out, RemapSource::Brown>(op, R, w, h, sp, extra, mx, my);
}
#endif

template <RemapOutput Out>
int64_t fill_src(RemapSource src, const double* op, const double* R, int64_t w, int64_t h, const double* sp,
                 const double* extra, float* mx, float* my) {
  switch (src) {
    case RemapSource::Brown:
#if RAYCAM_REMAP_AVX2
      if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
        return fill_brown_avx2<Out>(op, R, w, h, sp, extra, mx, my);
#endif
      return fill<Out, RemapSource::Brown>(op, R, w, h, sp, extra, mx, my);
    case RemapSource::KannalaBrandt: return fill<Out, RemapSource::KannalaBrandt>(op, R, w, h, sp, extra, mx, my);
    case RemapSource::Unified: return fill<Out, RemapSource::Unified>(op, R, w, h, sp, extra, mx, my);
  }
  throw std::invalid_argument("remap_map: unknown source model");
}

}  // namespace remap_detail

// Fill map_x, map_y (height x width, row-major) for an output view of kind `out` with
// out_params = {fx, fy, cx, cy}, rotation R (row-major 3x3, out_from_cam) and a source model.
// Preconditions: fx, fy non-zero; arrays of the stated sizes. Returns the number of valid pixels.
inline int64_t remap_map(RemapOutput out, const double* out_params, const double* R, int64_t width,
                         int64_t height, RemapSource src, const double* src_params, const double* src_extra,
                         float* map_x, float* map_y) {
  using namespace remap_detail;
  if (width <= 0 || height <= 0) throw std::invalid_argument("remap_map: width and height must be positive");
  if (out_params[0] == 0 || out_params[1] == 0) throw std::invalid_argument("remap_map: fx, fy must be non-zero");
  switch (out) {
    case RemapOutput::Pinhole:
      return fill_src<RemapOutput::Pinhole>(src, out_params, R, width, height, src_params, src_extra, map_x, map_y);
    case RemapOutput::Equirectangular:
      return fill_src<RemapOutput::Equirectangular>(src, out_params, R, width, height, src_params, src_extra, map_x,
                                                    map_y);
    case RemapOutput::Cylindrical:
      return fill_src<RemapOutput::Cylindrical>(src, out_params, R, width, height, src_params, src_extra, map_x,
                                                map_y);
  }
  throw std::invalid_argument("remap_map: unknown output kind");
}

}  // namespace raycam
