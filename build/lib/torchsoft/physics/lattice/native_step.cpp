// Fused multi-step kernel of the corner-node lattice: the same physics as step.py.
//
// The batch is cut into tiles of robots. A call copies one tile's state and fields
// into local buffers laid out [field][node][robot], steps it many times while it
// stays in cache, and copies the state back. In that layout a row of nodes along z,
// for all of the tile's robots, is one contiguous run, and so is the matching row of
// cells: each spring family is one long vector loop per (x, y) row, with no gathers.
//
// Threads come from the caller (one tile per call; ctypes releases the GIL). Every
// robot runs the same IEEE arithmetic in the same order whatever tile or SIMD lane it
// lands in (no fast-math, no FMA contraction), so its result does not depend on the
// rest of the batch.
#include "../robot_clock.h"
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
  int64_t node(int64_t i, int64_t j, int64_t k) const { return (i * NY + j) * NZ + k; }
  // Padded cell (i, j, k) is cell (i-1, j-1, k-1); the border holds zeros.
  int64_t cell(int64_t i, int64_t j, int64_t k) const { return (i * (Y + 2) + j) * (Z + 2) + k; }
  int64_t nodes() const { return NX * NY * NZ; }
  int64_t cells() const { return (X + 2) * (Y + 2) * (Z + 2); }
};

template <typename T>
struct Args {
  Dims d;
  T* x;  // [3][N][B]
  T* v;  // [3][N][B]
  const T *cell_k, *cell_c, *amp, *sin_phase, *cos_phase;               // padded [C][B]
  const T *inv_mass, *movable, *global_c, *contact_k, *contact_c;      // [N][B]
  const double *dt64, *freq;  // [B]
  const int64_t* end_steps;   // [B]
  const uint8_t* frozen;      // [B] diverged robots
  double settle;
  T L, gx, gy, gz, mu_s, mu_d;
  bool floor;
};

// Copy rows [rows][B] -> [rows][nb] for robots b0..b0+nb (and back).
template <typename T>
void gather(const T* src, T* dst, int64_t rows, int64_t B, int64_t b0, int64_t nb) {
  for (int64_t r = 0; r < rows; ++r) std::memcpy(dst + r * nb, src + r * B + b0, sizeof(T) * nb);
}
template <typename T>
void scatter(const T* src, T* dst, int64_t rows, int64_t B, int64_t b0, int64_t nb) {
  for (int64_t r = 0; r < rows; ++r) std::memcpy(dst + r * B + b0, src + r * nb, sizeof(T) * nb);
}

// One spring family along one contiguous run of n elements: nodes a, b = a + off.
// When the run's b nodes are its own a nodes (off < n: springs along the row) the force
// is computed into p first and applied to a and b in two further loops, since one fused
// loop could not vectorise; otherwise (FUSED) a and b are updated in the same loop.
// Either way each node of the run gets exactly one update, so both give the same bits.
template <typename T, int NC, bool FUSED>
inline void springs(int64_t n, const T* __restrict x, const T* __restrict v, T* __restrict f,
                    T* __restrict p, int64_t N, int64_t a, int64_t off,
                    const T* __restrict k, const T* __restrict c, const T* __restrict ks,
                    const int64_t* cells, T r, T tiny) {
  const T *xa0 = x + a, *xa1 = x + N + a, *xa2 = x + 2 * N + a;
  const T *va0 = v + a, *va1 = v + N + a, *va2 = v + 2 * N + a;
  T *fa0 = f + a, *fa1 = f + N + a, *fa2 = f + 2 * N + a;
  T *__restrict fb0 = fa0 + off, *__restrict fb1 = fa1 + off, *__restrict fb2 = fa2 + off;
  const T *k0 = k + cells[0], *k1 = k + cells[NC > 1 ? 1 : 0], *k2 = k + cells[NC > 2 ? 2 : 0],
          *k3 = k + cells[NC > 3 ? 3 : 0];
  const T *c0 = c + cells[0], *c1 = c + cells[NC > 1 ? 1 : 0], *c2 = c + cells[NC > 2 ? 2 : 0],
          *c3 = c + cells[NC > 3 ? 3 : 0];
  const T *s0 = ks + cells[0], *s1 = ks + cells[NC > 1 ? 1 : 0],
          *s2 = ks + cells[NC > 2 ? 2 : 0], *s3 = ks + cells[NC > 3 ? 3 : 0];
#pragma omp simd
  for (int64_t e = 0; e < n; ++e) {
    T kd = k0[e], cd = c0[e], sd = s0[e];
    if (NC > 1) { kd = kd + k1[e]; cd = cd + c1[e]; sd = sd + s1[e]; }
    if (NC > 2) { kd = (kd + k2[e]) + k3[e]; cd = (cd + c2[e]) + c3[e]; sd = (sd + s2[e]) + s3[e]; }
    const T dx = xa0[e + off] - xa0[e], dy = xa1[e + off] - xa1[e], dz = xa2[e + off] - xa2[e];
    const T ux = va0[e + off] - va0[e], uy = va1[e + off] - va1[e], uz = va2[e + off] - va2[e];
    T len2 = (dx * dx + dy * dy) + dz * dz;
    len2 = len2 > tiny ? len2 : tiny;
    const T inv = (T)1 / std::sqrt(len2);
    const T rate = ((dx * ux + dy * uy) + dz * uz) * inv;
    const T coef = kd - (r * sd - cd * rate) * inv;
    const T px = coef * dx, py = coef * dy, pz = coef * dz;
    if (FUSED) {
      fa0[e] += px; fa1[e] += py; fa2[e] += pz;
      fb0[e] -= px; fb1[e] -= py; fb2[e] -= pz;
    } else {
      p[e] = px; p[n + e] = py; p[2 * n + e] = pz;
    }
  }
  if (FUSED) return;
#pragma omp simd
  for (int64_t e = 0; e < n; ++e) {
    fa0[e] += p[e]; fa1[e] += p[n + e]; fa2[e] += p[2 * n + e];
  }
#pragma omp simd
  for (int64_t e = 0; e < n; ++e) {
    fb0[e] -= p[e]; fb1[e] -= p[n + e]; fb2[e] -= p[2 * n + e];
  }
}

template <typename T>
void run_tile(const Args<T>& a, int64_t b0, int64_t nb, int64_t k0, int64_t nsteps) {
  const Dims& d = a.d;
  const int64_t B = d.B, N = d.nodes(), C = d.cells(), NN = N * nb;
  std::vector<T> x(3 * NN), v(3 * NN), f(3 * NN);
  std::vector<T> ck(C * nb), cc(C * nb), amp(C * nb), sp(C * nb), cp(C * nb), ks(C * nb);
  std::vector<T> im(NN), mv(NN), gc(NN), kc(NN), fc(NN);
  std::vector<T> sinc(nb), cosc(nb), act(nb), dt(nb), pull(3 * d.NZ * nb);
  gather(a.x, x.data(), 3 * N, B, b0, nb);
  gather(a.v, v.data(), 3 * N, B, b0, nb);
  gather(a.cell_k, ck.data(), C, B, b0, nb);
  gather(a.cell_c, cc.data(), C, B, b0, nb);
  gather(a.amp, amp.data(), C, B, b0, nb);
  gather(a.sin_phase, sp.data(), C, B, b0, nb);
  gather(a.cos_phase, cp.data(), C, B, b0, nb);
  gather(a.inv_mass, im.data(), N, B, b0, nb);
  gather(a.movable, mv.data(), N, B, b0, nb);
  gather(a.global_c, gc.data(), N, B, b0, nb);
  gather(a.contact_k, kc.data(), N, B, b0, nb);
  gather(a.contact_c, fc.data(), N, B, b0, nb);

  // Per direction: the padded-cell offsets (relative to node (i, j, k)) of the up to 4
  // voxels that share the spring, and the rest length.
  int64_t cell_off[kDirs][4];
  int ncell[kDirs];
  T rest[kDirs];
  for (int q = 0; q < kDirs; ++q) {
    int lo[3], hi[3];
    for (int ax = 0; ax < 3; ++ax) {
      lo[ax] = kDir[q][ax] == 1 ? 1 : 0;   // d=0: cells n-1, n; d=+1: cell n; d=-1: cell n-1
      hi[ax] = kDir[q][ax] == -1 ? 0 : 1;
    }
    ncell[q] = 0;
    for (int i = lo[0]; i <= hi[0]; ++i)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int k = lo[2]; k <= hi[2]; ++k) cell_off[q][ncell[q]++] = d.cell(i, j, k);
    const int n2 = kDir[q][0] * kDir[q][0] + kDir[q][1] * kDir[q][1] + kDir[q][2] * kDir[q][2];
    rest[q] = a.L * (T)std::sqrt((double)n2);
  }
  const T tiny = (T)1e-12 * a.L * a.L;

  for (int64_t s = 0; s < nsteps; ++s) {
    const int64_t step = k0 + s;
    for (int64_t b = 0; b < nb; ++b) {
      const int64_t g = b0 + b;
      robot_clock(step, a.dt64[g], a.freq[g], a.settle, a.end_steps[g], a.frozen[g] != 0, sinc[b],
                  cosc[b], act[b], dt[b]);
    }
    for (int64_t c = 0; c < C; ++c) {  // k_v * s_v: the k-weighted rest-length numerator
      T* out = ks.data() + c * nb;
      const T *kk = ck.data() + c * nb, *am = amp.data() + c * nb, *sv = sp.data() + c * nb,
              *cv = cp.data() + c * nb;
#pragma omp simd
      for (int64_t b = 0; b < nb; ++b)
        out[b] = kk[b] * ((T)1 + am[b] * act[b] * (sv[b] * cosc[b] + cv[b] * sinc[b]));
    }
    std::fill(f.begin(), f.end(), (T)0);
    const T *xs = x.data(), *vs = v.data(), *kcell = ck.data(), *ccell = cc.data(),
            *kscell = ks.data();
    T *fs = f.data(), *ps = pull.data();
    for (int64_t i = 0; i < d.NX; ++i)
      for (int64_t j = 0; j < d.NY; ++j)
        for (int q = 0; q < kDirs; ++q) {
          const int di = kDir[q][0], dj = kDir[q][1], dk = kDir[q][2];
          if (i + di >= d.NX || j + dj < 0 || j + dj >= d.NY) continue;
          const int64_t klo = dk < 0 ? 1 : 0, khi = dk > 0 ? d.NZ - 1 : d.NZ;
          const int64_t na = d.node(i, j, klo) * nb;
          const int64_t off = (di * d.NY * d.NZ + dj * d.NZ + dk) * nb;
          const int64_t base = d.cell(i, j, klo);
          int64_t cells[4];
          for (int u = 0; u < ncell[q]; ++u) cells[u] = (base + cell_off[q][u]) * nb;
          const int64_t n = (khi - klo) * nb;
          const bool apart = off >= n;  // the b nodes are another row's
#define TORCHSOFT_SPRINGS(NC, FUSED)                                                  \
  springs<T, NC, FUSED>(n, xs, vs, fs, ps, NN, na, off, kcell, ccell, kscell, cells, rest[q], \
                        tiny)
          switch (ncell[q] * 2 + (apart ? 1 : 0)) {
            case 9: TORCHSOFT_SPRINGS(4, true); break;
            case 8: TORCHSOFT_SPRINGS(4, false); break;
            case 5: TORCHSOFT_SPRINGS(2, true); break;
            case 4: TORCHSOFT_SPRINGS(2, false); break;
            case 3: TORCHSOFT_SPRINGS(1, true); break;
            default: TORCHSOFT_SPRINGS(1, false);
          }
#undef TORCHSOFT_SPRINGS
        }
    // Nodes: global damping, floor, gravity, symplectic Euler, Coulomb friction.
    for (int64_t n = 0; n < N; ++n) {
      const int64_t o = n * nb;
      T *x0 = x.data() + o, *x1 = x0 + NN, *x2 = x1 + NN;
      T *v0 = v.data() + o, *v1 = v0 + NN, *v2 = v1 + NN;
      const T *f0 = f.data() + o, *f1 = f0 + NN, *f2 = f1 + NN;
      const T *imn = im.data() + o, *mvn = mv.data() + o, *gcn = gc.data() + o,
              *kcn = kc.data() + o, *fcn = fc.data() + o;
#pragma omp simd
      for (int64_t b = 0; b < nb; ++b) {
        const T Fx = f0[b] - gcn[b] * v0[b];
        const T Fy = f1[b] - gcn[b] * v1[b];
        T Fz = f2[b] - gcn[b] * v2[b];
        T normal = 0;
        if (a.floor) {
          const T depth = x2[b] < (T)0 ? -x2[b] : (T)0;
          const T nrm = kcn[b] * depth - fcn[b] * v2[b];
          normal = (depth > (T)0 && nrm > (T)0) ? nrm : (T)0;
          Fz = Fz + normal;
        }
        const T h = dt[b];
        T nvx = v0[b] + h * (Fx * imn[b] + a.gx * mvn[b]);
        T nvy = v1[b] + h * (Fy * imn[b] + a.gy * mvn[b]);
        const T nvz = v2[b] + h * (Fz * imn[b] + a.gz * mvn[b]);
        if (a.floor) {
          const bool touching = (x2[b] + h * nvz <= (T)0) && (imn[b] > (T)0);
          const T pen = normal * h * imn[b];
          const T app = nvz < (T)0 ? -nvz : (T)0;
          const T imp = touching ? (pen > app ? pen : app) : (T)0;
          const T speed = std::sqrt(nvx * nvx + nvy * nvy);
          const T keep = speed <= a.mu_s * imp
                             ? (T)0
                             : (T)1 - a.mu_d * imp / (speed > (T)1e-30 ? speed : (T)1e-30);
          nvx = nvx * keep;
          nvy = nvy * keep;
        }
        v0[b] = nvx; v1[b] = nvy; v2[b] = nvz;
        x0[b] = x0[b] + h * nvx; x1[b] = x1[b] + h * nvy; x2[b] = x2[b] + h * nvz;
      }
    }
  }
  scatter(x.data(), a.x, 3 * N, B, b0, nb);
  scatter(v.data(), a.v, 3 * N, B, b0, nb);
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
