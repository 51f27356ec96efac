// The ground under the beam kernel's voxels: how deep each contact sphere reaches into it
// and the ground's unit normal there, as physics/world.py's `ground` computes them (the
// same operations in the same order, each Python float cast to T as torch casts a scalar),
// for tile_voxels.inc. A world's kind is a template value (kGround*), its parameters
// (metres, or sin and cos of the slope) are a World<T>.
#pragma once
#include <cmath>
#include <cstdint>

// The translational update's floor: 0 the flat floor's own code (step.translate,
// translate_vx1), else translate_ground on 1 + the world's kind (world.WORLDS).
constexpr int kFloorOwn = 0, kGroundFlat = 1, kGroundSlope = 2, kGroundSteps = 3,
              kGroundRough = 4, kGrounds = 5;

template <typename T>
struct World {
  T slope_sin, slope_cos;  // slope: sin and cos of its angle
  T rise, run, start, far;  // steps: metres (far: world.FAR, the floor's edge before them)
  T top, inv;               // rough: height L, 1 / (wavelength L)
  uint32_t seed;            // rough: world.seed mod 2^32
};

namespace ground {

// torch.clamp_min(x, 0) (NaN stays NaN), torch.maximum (NaN if either is)
template <typename T>
inline T clamp0(T x) { return x < (T)0 ? (T)0 : x; }
template <typename T>
inline T maximum(T a, T b) { return (a > b) | (a != a) ? a : b; }

// world.cell_heights: u_ij in [0.25, 1) from the integer hash of the cell (i, j) (low 32
// bits: torch's int64 products masked to 32 bits are uint32 products). Every step is
// exact in float32 too (u has 19 significant bits), so u is computed in T.
template <typename T>
inline T cell_height(T fi, T fj, uint32_t seed) {
  const uint32_t i = (uint32_t)(int64_t)fi, j = (uint32_t)(int64_t)fj;
  uint32_t n = i * 374761393u + j * 668265263u + seed * 2147483629u;  // world._HASH
  n = (n ^ (n >> 13)) * 1274126177u;
  n = n ^ (n >> 16);
  return (T)0.25 + (T)0.75 * ((T)(int32_t)(n & 0xFFFFu) / (T)65536);  // world.LOW
}

// world.bump: b(t) = 16 t^2 (1 - t)^2 and b'(t) = 32 t (1 - t)(1 - 2 t)
template <typename T>
inline void bump(T t, T& b, T& db) {
  const T s = t * ((T)1 - t);
  b = (T)16 * (s * s);
  db = ((T)32 * s) * ((T)1 - (T)2 * t);
}

// world._quadrant: the signed distance of (x, z) to {x >= x_edge, z <= z_top} and the
// normal's x and z.
template <typename T>
inline void quadrant(T x, T z, T x_edge, T z_top, T& d, T& nx, T& nz) {
  const T dx = x_edge - x, dz = z - z_top;
  const T px = clamp0(dx), pz = clamp0(dz);
  const bool outside = (dx > (T)0) | (dz > (T)0);
  const T d_out = std::sqrt(px * px + pz * pz);
  const T safe = outside ? d_out : (T)1;
  const bool wall = dx > dz;
  d = outside ? d_out : (wall ? dx : dz);
  nx = outside ? -px / safe : (wall ? (T)-1 : (T)0);
  nz = outside ? pz / safe : (wall ? (T)0 : (T)1);
}

// world.ground for one contact sphere of `radius` at (px, py, pz): depth (> 0 in contact)
// and the unit normal (nx, ny, nz).
template <int KIND, typename T>
__attribute__((always_inline)) inline void contact(const World<T>& g, T px, T py, T pz,
                                                   T radius, T& depth, T& nx, T& ny, T& nz) {
  if constexpr (KIND == kGroundSlope) {
    depth = radius - (g.slope_cos * pz - g.slope_sin * px);
    nx = -g.slope_sin; ny = (T)0; nz = g.slope_cos;
  } else if constexpr (KIND == kGroundSteps) {
    T k = std::floor((px - g.start) / g.run) + (T)1;  // the tread under x
    k = clamp0(k);
    const T edge = g.start + (k - (T)1) * g.run;
    T d0, nx0, nz0, d1, nx1, nz1;
    quadrant(px, pz, k > (T)0 ? edge : -g.far, k * g.rise, d0, nx0, nz0);
    quadrant(px, pz, edge + g.run, (k + (T)1) * g.rise, d1, nx1, nz1);
    const bool nearer = d1 < d0;
    depth = radius - (nearer ? d1 : d0);
    nx = nearer ? nx1 : nx0; ny = (T)0; nz = nearer ? nz1 : nz0;
  } else if constexpr (KIND == kGroundRough) {  // world.rough_height, then the tangent plane
    const T gx = px * g.inv, gy = py * g.inv;
    const T fx = std::floor(gx), fy = std::floor(gy);
    const T top = g.top * cell_height(fx, fy, g.seed);
    T bx, dbx, by, dby;
    bump(gx - fx, bx, dbx);
    bump(gy - fy, by, dby);
    const T h = top * (bx * by);
    const T hx = (top * (dbx * by)) * g.inv, hy = (top * (bx * dby)) * g.inv;
    const T inv = (T)1 / std::sqrt(((T)1 + hx * hx) + hy * hy);
    depth = radius - (pz - h) * inv;
    nx = -hx * inv; ny = -hy * inv; nz = inv;
  } else {  // the flat ground z = 0
    depth = radius - pz;
    nx = (T)0; ny = (T)0; nz = (T)1;
  }
}

}  // namespace ground
