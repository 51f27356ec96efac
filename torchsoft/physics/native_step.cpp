// Fused multi-step kernel of the corner-node lattice (the same physics as step.py).
//
// Layout is batch-innermost: node vectors [3][NX][NY][NZ][B], cell fields padded with
// a zero border [X+2][Y+2][Z+2][B]. Robots are independent, so the batch is cut into
// tiles that are each stepped on their own, many steps at a time, while the tile's
// state stays in cache (threads come from the caller, one tile per call, with the
// GIL released). Every robot runs the same scalar arithmetic in the same order
// whatever tile or SIMD lane it lands in (no fast-math, no FMA contraction), so a
// robot's result does not depend on the rest of the batch.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace {

constexpr int kDirs = 13;
constexpr int kDir[kDirs][3] = {
    {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 0}, {1, -1, 0}, {1, 0, 1}, {1, 0, -1},
    {0, 1, 1}, {0, 1, -1}, {1, 1, 1}, {1, 1, -1}, {1, -1, 1}, {1, -1, -1}};

struct Dims {
  int64_t X, Y, Z, NX, NY, NZ, B;
  int64_t node(int64_t i, int64_t j, int64_t k) const { return ((i * NY) + j) * NZ + k; }
  int64_t cell(int64_t i, int64_t j, int64_t k) const {  // padded cell index
    return ((i * (Y + 2)) + j) * (Z + 2) + k;
  }
  int64_t nodes() const { return NX * NY * NZ; }
  int64_t cells() const { return (X + 2) * (Y + 2) * (Z + 2); }
};

template <typename T>
struct Args {
  Dims d;
  T* x;                // [3][N][B]
  T* v;                // [3][N][B]
  const T* cell_k;     // padded [C][B]
  const T* cell_c;
  const T* amp;        // actuation amplitude per cell
  const T* sin_phase;
  const T* cos_phase;
  const T* inv_mass;   // [N][B]
  const T* movable;
  const T* global_c;
  const T* contact_k;
  const T* contact_c;
  const double* dt64;  // [B]
  const double* freq;  // [B]
  const int64_t* end_steps;  // [B]
  const uint8_t* frozen;     // [B] diverged robots
  double settle;
  T L, gx, gy, gz, mu_s, mu_d;
  int floor;
};

template <typename T>
void run_tile(const Args<T>& a, int64_t b0, int64_t nb, int64_t k0, int64_t nsteps) {
  const Dims& d = a.d;
  const int64_t B = d.B, N = d.nodes(), C = d.cells();
  std::vector<T> force(3 * N * nb), ks(C * nb), sc(nb), cc(nb), act(nb), dt(nb);
  // Up to 4 padded-cell offsets per direction (cells sharing the spring).
  int64_t cell_off[kDirs][4];
  int ncell[kDirs];
  T rest[kDirs];
  for (int q = 0; q < kDirs; ++q) {
    int lo[3], hi[3];
    for (int ax = 0; ax < 3; ++ax) {
      if (kDir[q][ax] == 0) { lo[ax] = 0; hi[ax] = 1; }
      else if (kDir[q][ax] == 1) { lo[ax] = 1; hi[ax] = 1; }
      else { lo[ax] = 0; hi[ax] = 0; }
    }
    ncell[q] = 0;
    for (int i = lo[0]; i <= hi[0]; ++i)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int k = lo[2]; k <= hi[2]; ++k) cell_off[q][ncell[q]++] = d.cell(i, j, k);
    rest[q] = a.L * (T)std::sqrt((double)(kDir[q][0] * kDir[q][0] + kDir[q][1] * kDir[q][1] +
                                           kDir[q][2] * kDir[q][2]));
  }
  const T tiny = (T)(1e-12) * a.L * a.L;
  T* __restrict x = a.x;
  T* __restrict v = a.v;
  for (int64_t s = 0; s < nsteps; ++s) {
    const int64_t k = k0 + s;
    for (int64_t b = 0; b < nb; ++b) {
      const int64_t g = b0 + b;
      const double t = (double)k * a.dt64[g];
      const bool running = k < a.end_steps[g] && !a.frozen[g];
      const double f = a.freq[g] * t;
      const double ang = 2.0 * M_PI * (f - std::floor(f));
      sc[b] = (T)std::sin(ang);
      cc[b] = (T)std::cos(ang);
      act[b] = t >= a.settle - 1e-12 ? (T)1 : (T)0;
      dt[b] = running ? (T)a.dt64[g] : (T)0;
    }
    // k_v * s_v per padded cell (0 on the border, since cell_k is 0 there).
    for (int64_t c = 0; c < C; ++c) {
      const T* kk = a.cell_k + c * B + b0;
      const T* am = a.amp + c * B + b0;
      const T* sp = a.sin_phase + c * B + b0;
      const T* cp = a.cos_phase + c * B + b0;
      T* out = ks.data() + c * nb;
#pragma omp simd
      for (int64_t b = 0; b < nb; ++b)
        out[b] = kk[b] * ((T)1 + am[b] * act[b] * (sp[b] * cc[b] + cp[b] * sc[b]));
    }
    std::memset(force.data(), 0, sizeof(T) * force.size());
    T* __restrict fx = force.data();
    T* __restrict fy = fx + N * nb;
    T* __restrict fz = fy + N * nb;
    for (int64_t i = 0; i < d.NX; ++i)
      for (int64_t j = 0; j < d.NY; ++j)
        for (int64_t kk = 0; kk < d.NZ; ++kk) {
          const int64_t na = d.node(i, j, kk);
          for (int q = 0; q < kDirs; ++q) {
            const int64_t i2 = i + kDir[q][0], j2 = j + kDir[q][1], k2 = kk + kDir[q][2];
            if (i2 < 0 || i2 >= d.NX || j2 < 0 || j2 >= d.NY || k2 < 0 || k2 >= d.NZ) continue;
            const int64_t nbn = d.node(i2, j2, k2);
            // Padded cell (i, j, k) is unpadded cell (i-1, j-1, k-1), the node's lower corner.
            const int64_t base = d.cell(i, j, kk);
            const int nc = ncell[q];
            const T* kp[4]; const T* cp[4]; const T* sp[4];
            for (int u = 0; u < 4; ++u) {
              const int64_t off = (base + cell_off[q][u < nc ? u : 0]) ;
              kp[u] = a.cell_k + off * B + b0;
              cp[u] = a.cell_c + off * B + b0;
              sp[u] = ks.data() + off * nb;
            }
            const T r = rest[q];
            const T* xa0 = x + (0 * N + na) * B + b0; const T* xb0 = x + (0 * N + nbn) * B + b0;
            const T* xa1 = x + (1 * N + na) * B + b0; const T* xb1 = x + (1 * N + nbn) * B + b0;
            const T* xa2 = x + (2 * N + na) * B + b0; const T* xb2 = x + (2 * N + nbn) * B + b0;
            const T* va0 = v + (0 * N + na) * B + b0; const T* vb0 = v + (0 * N + nbn) * B + b0;
            const T* va1 = v + (1 * N + na) * B + b0; const T* vb1 = v + (1 * N + nbn) * B + b0;
            const T* va2 = v + (2 * N + na) * B + b0; const T* vb2 = v + (2 * N + nbn) * B + b0;
            T* fa0 = fx + na * nb; T* fb0 = fx + nbn * nb;
            T* fa1 = fy + na * nb; T* fb1 = fy + nbn * nb;
            T* fa2 = fz + na * nb; T* fb2 = fz + nbn * nb;
            if (nc == 4) {
#pragma omp simd
              for (int64_t b = 0; b < nb; ++b) {
                const T kd = ((kp[0][b] + kp[1][b]) + kp[2][b]) + kp[3][b];
                const T cd = ((cp[0][b] + cp[1][b]) + cp[2][b]) + cp[3][b];
                const T sd = ((sp[0][b] + sp[1][b]) + sp[2][b]) + sp[3][b];
                const T dx = xb0[b] - xa0[b], dy = xb1[b] - xa1[b], dz = xb2[b] - xa2[b];
                const T ux = vb0[b] - va0[b], uy = vb1[b] - va1[b], uz = vb2[b] - va2[b];
                T len2 = (dx * dx + dy * dy) + dz * dz;
                len2 = len2 > tiny ? len2 : tiny;
                const T inv = (T)1 / std::sqrt(len2);
                const T rate = ((dx * ux + dy * uy) + dz * uz) * inv;
                const T coef = kd - (r * sd - cd * rate) * inv;
                fa0[b] += coef * dx; fa1[b] += coef * dy; fa2[b] += coef * dz;
                fb0[b] -= coef * dx; fb1[b] -= coef * dy; fb2[b] -= coef * dz;
              }
            } else if (nc == 2) {
#pragma omp simd
              for (int64_t b = 0; b < nb; ++b) {
                const T kd = kp[0][b] + kp[1][b];
                const T cd = cp[0][b] + cp[1][b];
                const T sd = sp[0][b] + sp[1][b];
                const T dx = xb0[b] - xa0[b], dy = xb1[b] - xa1[b], dz = xb2[b] - xa2[b];
                const T ux = vb0[b] - va0[b], uy = vb1[b] - va1[b], uz = vb2[b] - va2[b];
                T len2 = (dx * dx + dy * dy) + dz * dz;
                len2 = len2 > tiny ? len2 : tiny;
                const T inv = (T)1 / std::sqrt(len2);
                const T rate = ((dx * ux + dy * uy) + dz * uz) * inv;
                const T coef = kd - (r * sd - cd * rate) * inv;
                fa0[b] += coef * dx; fa1[b] += coef * dy; fa2[b] += coef * dz;
                fb0[b] -= coef * dx; fb1[b] -= coef * dy; fb2[b] -= coef * dz;
              }
            } else {
#pragma omp simd
              for (int64_t b = 0; b < nb; ++b) {
                const T kd = kp[0][b];
                const T cd = cp[0][b];
                const T sd = sp[0][b];
                const T dx = xb0[b] - xa0[b], dy = xb1[b] - xa1[b], dz = xb2[b] - xa2[b];
                const T ux = vb0[b] - va0[b], uy = vb1[b] - va1[b], uz = vb2[b] - va2[b];
                T len2 = (dx * dx + dy * dy) + dz * dz;
                len2 = len2 > tiny ? len2 : tiny;
                const T inv = (T)1 / std::sqrt(len2);
                const T rate = ((dx * ux + dy * uy) + dz * uz) * inv;
                const T coef = kd - (r * sd - cd * rate) * inv;
                fa0[b] += coef * dx; fa1[b] += coef * dy; fa2[b] += coef * dz;
                fb0[b] -= coef * dx; fb1[b] -= coef * dy; fb2[b] -= coef * dz;
              }
            }
          }
        }
    // Nodes: floor, damping, gravity, symplectic Euler, friction.
    for (int64_t n = 0; n < N; ++n) {
      const T* im = a.inv_mass + n * B + b0;
      const T* mv = a.movable + n * B + b0;
      const T* gc = a.global_c + n * B + b0;
      const T* kc = a.contact_k + n * B + b0;
      const T* ccn = a.contact_c + n * B + b0;
      T* x0 = x + (0 * N + n) * B + b0; T* x1 = x + (1 * N + n) * B + b0;
      T* x2 = x + (2 * N + n) * B + b0;
      T* v0 = v + (0 * N + n) * B + b0; T* v1 = v + (1 * N + n) * B + b0;
      T* v2 = v + (2 * N + n) * B + b0;
      const T* f0 = fx + n * nb; const T* f1 = fy + n * nb; const T* f2 = fz + n * nb;
#pragma omp simd
      for (int64_t b = 0; b < nb; ++b) {
        T Fx = f0[b] - gc[b] * v0[b];
        T Fy = f1[b] - gc[b] * v1[b];
        T Fz = f2[b] - gc[b] * v2[b];
        T normal = 0;
        if (a.floor) {
          const T depth = x2[b] < (T)0 ? -x2[b] : (T)0;
          const T nrm = kc[b] * depth - ccn[b] * v2[b];
          normal = (depth > (T)0 && nrm > (T)0) ? nrm : (T)0;
          Fz += normal;
        }
        const T h = dt[b];
        T nvx = v0[b] + h * (Fx * im[b] + a.gx * mv[b]);
        T nvy = v1[b] + h * (Fy * im[b] + a.gy * mv[b]);
        const T nvz = v2[b] + h * (Fz * im[b] + a.gz * mv[b]);
        if (a.floor) {
          const bool touching = (x2[b] + h * nvz <= (T)0) && (im[b] > (T)0);
          const T pen = normal * h * im[b];
          const T app = nvz < (T)0 ? -nvz : (T)0;
          const T imp = touching ? (pen > app ? pen : app) : (T)0;
          const T speed = std::sqrt(nvx * nvx + nvy * nvy);
          const T keep = speed <= a.mu_s * imp
                             ? (T)0
                             : (T)1 - a.mu_d * imp / (speed > (T)1e-30 ? speed : (T)1e-30);
          nvx *= keep;
          nvy *= keep;
        }
        v0[b] = nvx; v1[b] = nvy; v2[b] = nvz;
        x0[b] += h * nvx; x1[b] += h * nvy; x2[b] += h * nvz;
      }
    }
  }
}

template <typename T>
void entry(const int64_t* dims, void** p, const double* scal, int64_t k0, int64_t nsteps,
           int64_t b0, int64_t nb) {
  Args<T> a;
  a.d = Dims{dims[0], dims[1], dims[2], dims[0] + 1, dims[1] + 1, dims[2] + 1, dims[3]};
  a.x = (T*)p[0]; a.v = (T*)p[1];
  a.cell_k = (const T*)p[2]; a.cell_c = (const T*)p[3]; a.amp = (const T*)p[4];
  a.sin_phase = (const T*)p[5]; a.cos_phase = (const T*)p[6];
  a.inv_mass = (const T*)p[7]; a.movable = (const T*)p[8]; a.global_c = (const T*)p[9];
  a.contact_k = (const T*)p[10]; a.contact_c = (const T*)p[11];
  a.dt64 = (const double*)p[12]; a.freq = (const double*)p[13];
  a.end_steps = (const int64_t*)p[14]; a.frozen = (const uint8_t*)p[15];
  a.settle = scal[0];
  a.L = (T)scal[1]; a.gx = (T)scal[2]; a.gy = (T)scal[3]; a.gz = (T)scal[4];
  a.mu_s = (T)scal[5]; a.mu_d = (T)scal[6]; a.floor = scal[7] != 0.0;
  run_tile<T>(a, b0, nb, k0, nsteps);
}

}  // namespace

extern "C" {
// Advance robots [b0, b0 + nb) of the batch from step k0 by nsteps steps.
void torchsoft_steps_f32(const int64_t* dims, void** p, const double* scal, int64_t k0,
                         int64_t nsteps, int64_t b0, int64_t nb) {
  entry<float>(dims, p, scal, k0, nsteps, b0, nb);
}
void torchsoft_steps_f64(const int64_t* dims, void** p, const double* scal, int64_t k0,
                         int64_t nsteps, int64_t b0, int64_t nb) {
  entry<double>(dims, p, scal, k0, nsteps, b0, nb);
}
}
