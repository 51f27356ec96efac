// Quaternions, vectors and rotations of the beam kernel, as quaternion.py computes them
// (the same operations in the same order), for native_step.cpp.
#pragma once
#include "../exact_math.h"
#include <cmath>
#include <cstdint>

template <typename T>
struct Q4 { T w, x, y, z; };
template <typename T>
struct V3 { T x, y, z; };

template <typename T>
inline Q4<T> mul(const Q4<T>& a, const Q4<T>& b) {
  // (aw bw - u.v, aw v + bw u + u x v), u = a's vector part, v = b's
  return {a.w * b.w - ((a.x * b.x + a.y * b.y) + a.z * b.z),
          (a.w * b.x + b.w * a.x) + (a.y * b.z - a.z * b.y),
          (a.w * b.y + b.w * a.y) + (a.z * b.x - a.x * b.z),
          (a.w * b.z + b.w * a.z) + (a.x * b.y - a.y * b.x)};
}
template <typename T>
inline Q4<T> conj(const Q4<T>& a) { return {a.w, -a.x, -a.y, -a.z}; }
// mul(b, conj(a)) for an `a` with a.x = 0 (the chord alignment): the same sums with the
// zero terms dropped (equal up to the sign of a zero).
template <typename T>
inline Q4<T> mul_conj_x0(const Q4<T>& b, const Q4<T>& a) {
  return {b.w * a.w + (b.y * a.y + b.z * a.z), a.w * b.x + (b.z * a.y - b.y * a.z),
          (a.w * b.y - b.w * a.y) + b.x * a.z, (a.w * b.z - b.w * a.z) - b.x * a.y};
}
// The rotation matrix of a unit quaternion (quaternion.to_matrix), row-major.
template <typename T>
struct M3 {
  T m[9];
  explicit M3(const Q4<T>& q) {
    const T x2 = (T)2 * q.x, y2 = (T)2 * q.y, z2 = (T)2 * q.z;
    const T xx = q.x * x2, yy = q.y * y2, zz = q.z * z2;
    const T xy = q.x * y2, xz = q.x * z2, yz = q.y * z2;
    const T wx = q.w * x2, wy = q.w * y2, wz = q.w * z2;
    m[0] = (T)1 - (yy + zz); m[1] = xy - wz; m[2] = xz + wy;
    m[3] = xy + wz; m[4] = (T)1 - (xx + zz); m[5] = yz - wx;
    m[6] = xz - wy; m[7] = yz + wx; m[8] = (T)1 - (xx + yy);
  }
};
template <typename T>
inline V3<T> apply(const M3<T>& r, const V3<T>& v) {
  return {(r.m[0] * v.x + r.m[1] * v.y) + r.m[2] * v.z, (r.m[3] * v.x + r.m[4] * v.y) + r.m[5] * v.z,
          (r.m[6] * v.x + r.m[7] * v.y) + r.m[8] * v.z};
}
template <typename T>
inline V3<T> rotate_inverse(const Q4<T>& q, const V3<T>& v) {  // q* v q: v - w t + u x t
  const T tx = (T)2 * (q.y * v.z - q.z * v.y);
  const T ty = (T)2 * (q.z * v.x - q.x * v.z);
  const T tz = (T)2 * (q.x * v.y - q.y * v.x);
  return {(v.x - q.w * tx) + (q.y * tz - q.z * ty), (v.y - q.w * ty) + (q.z * tx - q.x * tz),
          (v.z - q.w * tz) + (q.x * ty - q.y * tx)};
}
// q P_d, P_d the link axis frame (identity; +90 deg about z; -90 deg about y): the Hamilton
// product with P_d's zeros dropped, the remaining terms in the product's order.
template <int DAX, typename T>
inline Q4<T> link_frame(const Q4<T>& q) {
  const T H = (T)0.70710678118654752440;
  if (DAX == 0) return q;
  if (DAX == 1)
    return {q.w * H - q.z * H, q.x * H + q.y * H, q.y * H - q.x * H, q.w * H + q.z * H};
  return {q.w * H + q.y * H, q.x * H + q.z * H, q.y * H - q.w * H, q.z * H - q.x * H};
}

// The rotation vector of a unit quaternion, as quaternion.to_rotation_vector: two half-angle
// steps bring tan(phi/8) <= 0.199 into atan's series. X0: a quaternion whose x is +0 (the
// chord alignment), its terms dropped: 0 * 0 + y * y is y * y bit for bit, and the x of
// the result (0 times the factor) is left out.
template <typename T, bool X0 = false>
inline V3<T> rotvec(const Q4<T>& q, T tiny) {
  const T w = std::fabs(q.w);
  const T s2 = X0 ? q.y * q.y + q.z * q.z : (q.x * q.x + q.y * q.y) + q.z * q.z;
  if constexpr (sizeof(T) == 4) {  // one step to tan(phi/4) <= tan(pi/8), q taken as unit
    // (1 + w)(1 + sqrt(1 + s2 / (1 + w)^2)) is (1 + w) + sqrt(2 (1 + w)) for |q| = 1
    const T a = (T)1 + w;
    const T inv = (T)1 / (a + std::sqrt((T)2 * a));
    const T factor = std::copysign((T)8 * series((s2 * inv) * inv, kAtanF32) * inv, q.w);
    return {X0 ? (T)0 : q.x * factor, q.y * factor, q.z * factor};
  }
  const T r = std::sqrt(s2 + w * w);
  const T rw0 = r + w;
  const T rw = rw0 > tiny ? rw0 : tiny;  // >= 1 for a unit q; a zero q gives the zero vector
  const T t1 = std::sqrt(s2) / rw;
  const T g1 = (T)1 + std::sqrt((T)1 + t1 * t1);
  const T t2 = t1 / g1;
  const T g2 = (T)1 + std::sqrt((T)1 + t2 * t2);
  const T t3 = t2 / g2;
  const T factor = std::copysign((T)16 * series(t3 * t3, kAtan) / ((rw * g1) * g2), q.w);
  return {X0 ? (T)0 : q.x * factor, q.y * factor, q.z * factor};
}
