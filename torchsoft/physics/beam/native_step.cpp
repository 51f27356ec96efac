// Fused multi-step kernel of the beam model: the same physics as step.py, links.py and
// collision.py (the eager path is the reference; docs/beam.md).
//
// The batch is cut into tiles of robots. A call copies one tile's state and fields into
// local buffers laid out [field][cell or link][robot], steps it many times while it stays
// in cache, and copies the state back. In that layout a row of links along z, for all the
// tile's robots, is one contiguous run: each link axis is one long vector loop per (x, y)
// row, SIMD across robots, with no gathers. Self-collision keeps a per-robot near list
// [slot][robot] (rebuilt for a robot once its voxels have moved so far that a pair off the
// list could touch, collision.py; the positions it was built at persist between calls),
// processed slot by
// slot with a vector gather across robots: each lane touches only its own robot's cells.
//
// Every robot runs the same IEEE arithmetic in the same order whatever tile or SIMD lane it
// lands in (no fast-math, no FMA contraction; atan, sin and cos are polynomials evaluated
// the same way in every lane), so its result does not depend on the rest of the batch.
#include "../exact_math.h"
#include "../robot_clock.h"
#include "neural_step.h"
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>
#include <vector>

// Built with -DTORCHSOFT_PROFILE (native.library() under TORCHSOFT_PROFILE=1), the step
// loop times its stages (native.STAGES) into per-stage totals summed over the threads,
// read and reset by torchsoft_beam_stage_ns; otherwise the timers compile to nothing.
#ifdef TORCHSOFT_PROFILE
#include <atomic>
#include <chrono>
static std::atomic<long long> g_stage_ns[7];
#define STAGE_START auto stage_t_ = std::chrono::steady_clock::now();
#define STAGE_START_AGAIN stage_t_ = std::chrono::steady_clock::now();
#define STAGE_END(i)                                                                   \
  {                                                                                    \
    const auto now_ = std::chrono::steady_clock::now();                                \
    g_stage_ns[i] += std::chrono::duration_cast<std::chrono::nanoseconds>(now_ - stage_t_) \
                         .count();                                                     \
    stage_t_ = now_;                                                                   \
  }
#else
#define STAGE_START
#define STAGE_START_AGAIN
#define STAGE_END(i)
#endif

namespace {

struct Dims {
  int64_t X, Y, Z, B, P;  // grid, batch, candidate pairs per robot (padded)
  int64_t CY() const { return Y + 1; }
  int64_t CZ() const { return Z + 1; }
  int64_t cells() const { return (X + 1) * (Y + 1) * (Z + 1); }
  int64_t links() const { return X * Y * Z; }
  int64_t cell(int64_t i, int64_t j, int64_t k) const { return (i * (Y + 1) + j) * (Z + 1) + k; }
};

template <typename T>
struct Args {
  Dims d;
  // state, in and out: cells [C][B], links [NL][B]
  T *x, *v, *q, *w;        // [3|4][C][B]
  uint8_t* stat;           // [C][B]
  T *ext, *rot_a, *rot_b;  // [3][NL][B], [3][3][NL][B], [3][3][NL][B]
  int32_t *near, *near_count;  // [P][B] candidate slots of each robot's near list, [B]
  T* near_x;                   // [3][C][B] the voxel centres each near list was built at
  // fields
  const T *link_E, *link_sE;                                          // [3][NL][B]
  const T *damp, *gc, *gcr, *fk, *fc, *amp, *sph, *cph, *movable;     // [C][B]
  const uint8_t* present;                                             // [C][B]
  const T *c_k, *c_c;                                  // robot-major [B][P]
  const int32_t *cand_first, *cand_second, *cand_count;  // robot-major [B][P], [B]
  const int32_t* cand_runs;  // [B][C + 1]: robot b's candidates with first voxel c are
                             // cand_runs[b][c] .. cand_runs[b][c + 1] - 1 (candidate_runs)
  const double *dt64, *freq;  // [B]
  const int64_t* end_steps;   // [B]
  uint8_t* frozen;            // [B] in and out: the divergence checks halt robots
  const T* margin2;           // [B] collision.near_margin
  const T* reach;             // [B] collision.contact_reach
  T* vs;                      // [3][C][B] state: strains shared onto the voxels (volume.py)
  const T *share, *tension;   // [2][3][C][B], [3][C][B] body.strain_weights
  double settle;
  T L, gx, gy, gz, mu_s, mu_d, m, inertia;
  T area, a2, b2, b3, sq_a1, sq_a2, sq_b2, sq_b3;
  T watch2, far2, moved2, envelope;
  T nu, one_minus_nu, minus_nu, e_hat;  // the volumetric stress (volume.py)
  bool floor, collide, vol, fresh;  // fresh: build the near lists at the first step
  // the divergence checks (check_diverged): every check_every steps (0: none) and at each
  // robot's last step, a robot with a non-finite state or a link strained past max_strain
  int64_t check_every;
  T max_strain;
  // the preset's named behaviours (physics/preset.py; step.py): the muscles' lag in steps,
  // the axial strain over L, the floor's friction rule (kFriction*), the first-order
  // rotation (spin_decay = its factor / I) and the neural simulator's floor grip and
  // settle equilibrium
  int64_t actuation_lag;
  bool strain_over_length, first_order_rotation, neural_grip, neural_equilibrium;
  int friction;
  T spin_decay;
  // the closed-loop controller (neural_step.h): state [C][B] and [B], fields [16|6|1][C][B]
  bool neural;
  double *nh1, *nh2, *nout, *ntouch, *nlast;
  const double *nsyn, *nbonds, *ncount, *ninterval;
  double* nenergy;         // [6][B] the settle's kinetic-energy history (equilibrium)
  double half_m, half_i;   // m / 2, I / 2 in float64, for that energy
};

// A tile's rows hold `lanes` robots: its `real` ones, then copies of its first robot up to
// the tile's lane count (Tile::lanes; they are frozen and never written back). Between two
// types the values are flags (the floor's static flags: bytes outside, 0 or 1 in T inside,
// so that the vector loops mix no byte lanes with float lanes): nonzero becomes 1.
template <typename S, typename D>
void copy_row(const S* src, D* dst, int64_t n) {
  if constexpr (std::is_same_v<S, D>) std::memcpy(dst, src, sizeof(D) * n);
  else for (int64_t b = 0; b < n; ++b) dst[b] = src[b] != (S)0 ? (D)1 : (D)0;
}
template <typename S, typename D>
void gather(const S* src, D* dst, int64_t rows, int64_t B, int64_t b0, int64_t real,
            int64_t lanes) {
  for (int64_t r = 0; r < rows; ++r) {
    D* row = dst + r * lanes;
    copy_row(src + r * B + b0, row, real);
    for (int64_t b = real; b < lanes; ++b) row[b] = row[0];
  }
}
template <typename S, typename D>
void scatter(const S* src, D* dst, int64_t rows, int64_t B, int64_t b0, int64_t real,
             int64_t lanes) {
  for (int64_t r = 0; r < rows; ++r) copy_row(src + r * lanes, dst + r * B + b0, real);
}
// Robots per SIMD vector: 64-byte vectors with AVX-512, 32-byte ones otherwise. A tile
// has at least one vector's lanes (for the link rows' order of additions, links_row), and
// either exactly its robots or that padded to whole vectors, whichever its link rows make
// cheaper (Tile::lanes): a row of n links of a 13-robot tile is 13 n elements, whole
// vectors and a remainder that the compiler's epilogue computes with the same IEEE
// operations lane by lane (no FMA contraction), so a robot's result does not depend on its
// tile either way.
template <typename T>
#ifdef __AVX512F__
constexpr int64_t kVector = 64 / sizeof(T);
#else
constexpr int64_t kVector = 32 / sizeof(T);
#endif

// preset.floor_friction, as passed by native.py (FRICTIONS there)
constexpr int kFrictionNone = 0, kFrictionVX1 = 1, kFrictionVX2 = 2;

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
  const T t1 = std::sqrt(s2) / (r + w);
  const T g1 = (T)1 + std::sqrt((T)1 + t1 * t1);
  const T t2 = t1 / g1;
  const T g2 = (T)1 + std::sqrt((T)1 + t2 * t2);
  const T t3 = t2 / g2;
  const T rw = r + w;
  const T factor = std::copysign((T)16 * series(t3 * t3, kAtan) / (((rw > tiny ? rw : tiny) * g1) * g2),
                                 q.w);
  return {X0 ? (T)0 : q.x * factor, q.y * factor, q.z * factor};
}

template <typename T>
struct Tile {
  const Args<T>& a;
  int64_t b0, real, nb = 0, C, NL, P;  // nb: lanes (lanes()), `real` robots and any filler
  int64_t cap = 0;                   // slots held per lane by the near-list arrays
  std::vector<T> x, v, q, w, ext, ra, rb;  // state
  std::vector<uint8_t> present;
  // the floor's static flags and the voxels' presence as 0 or 1 in T: the vector loops
  // then mix no byte lanes with float lanes
  std::vector<T> stat, filled;
  std::vector<T> lE, lsE, damp, gc, gcr, fk, fc, amp, sph, cph, mov;  // fields
  std::vector<T> size, force, moment, stage;  // per step; per link row
  std::vector<T> box_row;
  // dt, act, sin, cos, dt / m and dt / I of each robot repeated along a row, [6][Z][nb]
  static constexpr int64_t kClock = 6;
  std::vector<T> clock_row;
  std::vector<int32_t> nf, ns, count, near;  // collision: the near list's cells
  std::vector<T> nk, nc;                     // and its pairs' stiffness and damping
  // Each robot's near list is kept in order of slack: the pair's distance when the list
  // was built less the robot's contact reach (contacts); `touches`: one robot's touching
  // pairs at a step.
  std::vector<T> slack;
  struct Touch { int64_t p, ia, ib; T fx, fy, fz; };
  std::vector<Touch> touches;
  struct SlackKey { T slack; int32_t p, s; };
  std::vector<SlackKey> order;  // sort_near's keys
  std::vector<int32_t> tmp_i;
  std::vector<T> tmp_t;
  std::vector<uint8_t> far_ok;
  // per robot, see rebuild_near: the far list's candidates with their cells, k and c
  struct FarPair { int32_t p, i, j; T k, c; };
  struct NearPair { T slack; int32_t p, i, j; T k, c; };
  std::vector<NearPair> fresh;  // one robot's near list while rebuild_near sorts it
  std::vector<std::vector<FarPair>> far;
  std::vector<T> xref, xnear, margin2, box, far_box;  // boxes: [lo|hi][3][nb], bound_box
  std::vector<T> px, py, pz;  // one robot's voxel centres while its lists are rebuilt
  static constexpr int64_t kChunk = 4096;
  std::vector<uint8_t> flag = std::vector<uint8_t>(kChunk);
  std::vector<int32_t> kept_chunk = std::vector<int32_t>(kChunk);  // the offsets a chunk keeps
  bool collide = false;
  std::vector<uint8_t> need;
  // the volumetric stress: the strains shared onto the voxels (state), their weights and
  // tension flags, and per step the voxels' transverse strain sums and cross-sections
  std::vector<T> vs, kneg, kpos, tens, across, section;
  // Per link axis and (i, j) row, the k range that holds a link of any robot of the tile:
  // the others give exactly zero (their slots in `link` stay zero) and are skipped.
  struct Run { int d; int64_t i, j, k_lo, k_hi; };
  std::vector<Run> runs;
  // The element ranges [begin, end) of the grid's cells, one per (i, j) row: the padding
  // cells at the high end of each axis never move and are skipped by the voxel update.
  std::vector<std::pair<int64_t, int64_t>> cell_rows;
  neural::Nets nets;  // the closed-loop controller's networks (a.neural)

  Tile(const Args<T>& args, int64_t b0_, int64_t real_) : a(args), b0(b0_), real(real_) {
    const Dims& d = a.d;
    C = d.cells(); NL = d.links(); P = d.P;
    const int64_t B = d.B;
    for (int dd = 0; dd < 3; ++dd)
      for (int64_t i = 0; i < d.X; ++i)
        for (int64_t j = 0; j < d.Y; ++j) {
          int64_t k_lo = d.Z, k_hi = 0;
          for (int64_t k = 0; k < d.Z; ++k) {
            const T* e = a.link_E + (dd * NL + (i * d.Y + j) * d.Z + k) * B + b0;
            bool any = false;
            for (int64_t b = 0; b < real; ++b) any = any || e[b] > (T)0;
            if (any) { k_lo = k < k_lo ? k : k_lo; k_hi = k + 1; }
          }
          if (k_lo < k_hi) runs.push_back({dd, i, j, k_lo, k_hi});
        }
    nb = lanes();
    auto load = [&](std::vector<T>& dst, const T* src, int64_t rows) {
      dst.resize(rows * nb); gather(src, dst.data(), rows, B, b0, real, nb);
    };
    load(x, a.x, 3 * C); load(v, a.v, 3 * C); load(q, a.q, 4 * C); load(w, a.w, 3 * C);
    load(ext, a.ext, 3 * NL); load(ra, a.rot_a, 9 * NL); load(rb, a.rot_b, 9 * NL);
    present.resize(C * nb); gather(a.present, present.data(), C, B, b0, real, nb);
    filled.resize(C * nb); gather(a.present, filled.data(), C, B, b0, real, nb);
    stat.resize(C * nb); gather(a.stat, stat.data(), C, B, b0, real, nb);
    load(lE, a.link_E, 3 * NL); load(lsE, a.link_sE, 3 * NL);
    load(damp, a.damp, C); load(gc, a.gc, C); load(gcr, a.gcr, C); load(fk, a.fk, C);
    load(fc, a.fc, C); load(amp, a.amp, C); load(sph, a.sph, C); load(cph, a.cph, C);
    load(mov, a.movable, C);
    size.assign(C * nb, (T)1); force.resize(3 * C * nb); moment.resize(3 * C * nb);
    stage.assign(17 * d.Z * nb, (T)0);  // links_row's 17 fields (the voxels' turns use 4)
    for (int64_t i = 0; i < d.X; ++i)
      for (int64_t j = 0; j < d.Y; ++j)
        cell_rows.push_back({d.cell(i, j, 0) * nb, d.cell(i, j, d.Z) * nb});
    clock_row.resize(kClock * d.Z * nb); box_row.resize(6 * d.Z * nb);
    if (a.neural) {
      auto load64 = [&](std::vector<double>& dst, const double* src, int64_t rows) {
        dst.resize(rows * nb); gather(src, dst.data(), rows, B, b0, real, nb);
      };
      load64(nets.h1, a.nh1, C); load64(nets.h2, a.nh2, C); load64(nets.out, a.nout, C);
      load64(nets.touch, a.ntouch, C); load64(nets.last, a.nlast, 1);
      load64(nets.syn, a.nsyn, 16 * C); load64(nets.bonds, a.nbonds, 6 * C);
      load64(nets.count, a.ncount, C); load64(nets.interval, a.ninterval, 1);
      load64(nets.energy, a.nenergy, 6);
      nets.local.assign(C * nb, 0.0);
    }
    if (a.vol) {
      load(vs, a.vs, 3 * C); load(kneg, a.share, 3 * C); load(kpos, a.share + 3 * C * B, 3 * C);
      load(tens, a.tension, 3 * C);
      across.assign(3 * C * nb, (T)0); section.assign(3 * C * nb, (T)1);  // as the padding's
    }
    if (a.collide && P > 0) {
      collide = true;
      count.assign(nb, 0);  // the filler lanes have no contacts
      std::memcpy(count.data(), a.near_count + b0, sizeof(int32_t) * real);
      // The near lists hold the slots in use only (a few hundred at most, of the up to
      // 10^5 candidates), growing when a rebuild needs more; slots past a robot's count
      // keep cell 0: valid to load, never stored.
      grow(longest());
      gather(a.near, near.data(), cap, B, b0, real, nb);
      load(xnear, a.near_x, 3 * C); load(margin2, a.margin2, 1);
      expand_near();  // (the pairs' slack from the centres the lists were built at)
      far.resize(nb); far_ok.assign(nb, 0); xref.assign(3 * C * nb, (T)0);
      need.assign(nb, 0); box.assign(6 * nb, (T)0); far_box.assign(6 * nb, (T)0);
      px.resize(C); py.resize(C); pz.resize(C);
    }
  }

  // The tile's lanes: its robots, or that padded to whole vectors where the link rows'
  // remainders would cost more. A row of k links on nb lanes is nb k elements: whole
  // vectors and a remainder that the loops' scalar epilogue computes element by element,
  // each element costing about 1.2 vectors (AVX2 EPYC, one thread, the link stage: 13
  // dense R=10 bodies ran 4% faster unpadded, whose rows are 9-10 links; 15 legged R=10
  // robots 6-12% and 13 legged R=5 ones 15-25% faster padded to 16 lanes, their rows being
  // short; 1.2 chooses each of them right).
  int64_t lanes() const {
    constexpr int64_t V = kVector<T>;
    if (real <= V) return V;
    const int64_t padded = (real + V - 1) / V * V;
    double exact = 0, whole = 0;
    for (const Run& r : runs) {
      const int64_t n = real * (r.k_hi - r.k_lo);
      exact += (double)(n / V) + 1.2 * (double)(n % V);
      whole += (double)(padded * (r.k_hi - r.k_lo) / V);
    }
    return exact < whole ? real : padded;
  }

  void store() {
    const int64_t B = a.d.B;
    scatter(x.data(), a.x, 3 * C, B, b0, real, nb); scatter(v.data(), a.v, 3 * C, B, b0, real, nb);
    scatter(q.data(), a.q, 4 * C, B, b0, real, nb); scatter(w.data(), a.w, 3 * C, B, b0, real, nb);
    scatter(stat.data(), a.stat, C, B, b0, real, nb);
    scatter(ext.data(), a.ext, 3 * NL, B, b0, real, nb);
    scatter(ra.data(), a.rot_a, 9 * NL, B, b0, real, nb); scatter(rb.data(), a.rot_b, 9 * NL, B, b0, real, nb);
    if (a.vol) scatter(vs.data(), a.vs, 3 * C, B, b0, real, nb);
    if (a.neural) {
      scatter(nets.h1.data(), a.nh1, C, B, b0, real, nb);
      scatter(nets.h2.data(), a.nh2, C, B, b0, real, nb);
      scatter(nets.out.data(), a.nout, C, B, b0, real, nb);
      scatter(nets.touch.data(), a.ntouch, C, B, b0, real, nb);
      scatter(nets.last.data(), a.nlast, 1, B, b0, real, nb);
      scatter(nets.energy.data(), a.nenergy, 6, B, b0, real, nb);
    }
    if (collide) {
      scatter(near.data(), a.near, longest(), B, b0, real, nb);
      scatter(xnear.data(), a.near_x, 3 * C, B, b0, real, nb);
      std::memcpy(a.near_count + b0, count.data(), sizeof(int32_t) * real);
    }
  }

  // The longest near list of the tile's robots, and room for `slots` slots in every lane.
  int64_t longest() const {
    int32_t most = 0;
    for (int64_t b = 0; b < real; ++b) most = count[b] > most ? count[b] : most;
    return most;
  }
  void grow(int64_t slots) {
    if (slots <= cap) return;
    cap = slots > 2 * cap ? slots : (2 * cap < P ? 2 * cap : P);
    near.resize(cap * nb, 0); nf.resize(cap * nb, 0); ns.resize(cap * nb, 0);
    nk.resize(cap * nb, (T)0); nc.resize(cap * nb, (T)0); slack.resize(cap * nb, (T)0);
  }
  // The near list's entries (cells, k, c) from its candidate slots.
  void expand_near() {
    const int64_t CN = C * nb;
    for (int64_t b = 0; b < real; ++b)
      for (int64_t s = 0; s < count[b]; ++s) {
        set_near(b, s, near[s * nb + b]);
        const int64_t o = s * nb + b, i = (int64_t)nf[o] * nb + b, j = (int64_t)ns[o] * nb + b;
        const T dx = xnear[j] - xnear[i], dy = xnear[CN + j] - xnear[CN + i],
                dz = xnear[2 * CN + j] - xnear[2 * CN + i];
        slack[o] = std::sqrt((dx * dx + dy * dy) + dz * dz) - a.reach[b0 + b];
      }
    for (int64_t b = 0; b < real; ++b) sort_near(b);
  }
  // Robot b's near list in order of slack (ties by candidate), all its per-slot rows.
  void sort_near(int64_t b) {
    const int64_t n = count[b];
    order.resize(n);
    for (int64_t s = 0; s < n; ++s) order[s] = {slack[s * nb + b], near[s * nb + b], (int32_t)s};
    std::sort(order.begin(), order.end(), [](const SlackKey& u, const SlackKey& w) {
      return u.slack < w.slack || (u.slack == w.slack && u.p < w.p);
    });
    bool sorted = true;
    for (int64_t s = 0; s < n && sorted; ++s) sorted = order[s].s == s;
    if (sorted) return;
    tmp_i.resize(n); tmp_t.resize(n);
    auto permute_i = [&](std::vector<int32_t>& row) {
      for (int64_t s = 0; s < n; ++s) tmp_i[s] = row[order[s].s * nb + b];
      for (int64_t s = 0; s < n; ++s) row[s * nb + b] = tmp_i[s];
    };
    auto permute_t = [&](std::vector<T>& row) {
      for (int64_t s = 0; s < n; ++s) tmp_t[s] = row[order[s].s * nb + b];
      for (int64_t s = 0; s < n; ++s) row[s * nb + b] = tmp_t[s];
    };
    permute_i(nf); permute_i(ns); permute_t(nk); permute_t(nc); permute_t(slack);
    permute_i(near);
  }
  // Slot s of robot b's near list is candidate p.
  void set_near(int64_t b, int64_t s, int32_t p) {
    const int64_t o = s * nb + b, q_ = (b0 + b) * P + p;
    near[o] = p; nf[o] = a.cand_first[q_]; ns[o] = a.cand_second[q_];
    nk[o] = a.c_k[q_]; nc[o] = a.c_c[q_];
  }

  // The box that bounds each robot's voxel displacements since `ref_x` ([lo|hi][3][nb]
  // into `out`), from the current positions. A pair's distance has changed by at most its
  // diagonal (a common translation does not widen it). voxels() tracks the near list's box
  // as it moves the voxels; this builds it at a call's first step (rebuild_near keeps the far list's).
  void bound_box(const T* ref_x, T* out) {
    const int64_t CN = C * nb;
    const T* X0 = x.data();
    T *lo = out, *hi = lo + 3 * nb;
    std::fill(lo, lo + 3 * nb, std::numeric_limits<T>::infinity());
    std::fill(hi, hi + 3 * nb, -std::numeric_limits<T>::infinity());
    for (const auto& [e_lo, e_hi] : cell_rows)
      for (int64_t o = e_lo; o < e_hi; o += nb)
        for (int comp = 0; comp < 3; ++comp) {
          const T *X_ = X0 + comp * CN + o, *N_ = ref_x + comp * CN + o;
          const T* pr = filled.data() + o;
          T *l = lo + comp * nb, *h = hi + comp * nb;
#pragma omp simd
          for (int64_t b = 0; b < nb; ++b) {
            const T d = X_[b] - N_[b];
            l[b] = (pr[b] != (T)0) & (d < l[b]) ? d : l[b];
            h[b] = (pr[b] != (T)0) & (d > h[b]) ? d : h[b];
          }
        }
  }
  // The squared diagonal of robot b's box.
  T diagonal2(const T* bx, int64_t b) const {
    T span2 = (T)0;
    for (int comp = 0; comp < 3; ++comp) {
      const T w_ = bx[(3 + comp) * nb + b] - bx[comp * nb + b];
      span2 = span2 + (w_ > (T)0 ? w_ * w_ : (T)0);
    }
    return span2;
  }

  // Which robots' near lists must be rebuilt (all at a fresh start): those whose voxel
  // displacements since the list was built span a box with a diagonal past the margin
  // (collision.moved_off). Returns whether any.
  bool stale_near(bool first_step, bool all) {
    if (first_step) bound_box(xnear.data(), box.data());
    bool any = false;
    for (int64_t b = 0; b < real; ++b) {
      need[b] = all || diagonal2(box.data(), b) > margin2[b];
      any = any || need[b];
    }
    return any;
  }

  // The near lists of the robots that `need` one: the candidates whose centres lie within
  // the watch radius, in candidate order (collision.near_list). Scanning every candidate
  // (10^5 per robot at 10^3 voxels) would dominate, so each robot keeps a "far" list, the
  // candidates within watch + 3 L when it was made (native.FAR_MARGIN), and filters only
  // that while the box of its voxel displacements since has a diagonal below 2.94 L: a pair
  // off the far list is then still more than watch + 0.06 L away, so it cannot be near. A
  // robot's lists depend on its own state only.
  void rebuild_near() {
    const int64_t CN = C * nb;
    const T *X0 = x.data(), *X1 = X0 + CN, *X2 = X1 + CN;
    const T watch2 = a.watch2, far2 = a.far2, moved2 = a.moved2;
    const T *R0 = xref.data(), *R1 = R0 + CN, *R2 = R1 + CN;
    const uint8_t* pr = present.data();
    for (int64_t b = 0; b < real; ++b) {
      if (!need[b]) continue;
      // this robot's voxel centres, compact, and the box of its voxels' displacements since
      // its far list was made (one pass over its lane: a pass over the tile's lanes reads
      // every robot's, as the lanes share cache lines)
      T lo0 = std::numeric_limits<T>::infinity(), lo1 = lo0, lo2 = lo0;
      T hi0 = -lo0, hi1 = -lo0, hi2 = -lo0;
      for (int64_t c = 0; c < C; ++c) {
        const int64_t o = c * nb + b;
        px[c] = X0[o]; py[c] = X1[o]; pz[c] = X2[o];
        if (pr[o] == 0) continue;
        const T d0 = X0[o] - R0[o], d1 = X1[o] - R1[o], d2 = X2[o] - R2[o];
        lo0 = d0 < lo0 ? d0 : lo0; hi0 = d0 > hi0 ? d0 : hi0;
        lo1 = d1 < lo1 ? d1 : lo1; hi1 = d1 > hi1 ? d1 : hi1;
        lo2 = d2 < lo2 ? d2 : lo2; hi2 = d2 > hi2 ? d2 : hi2;
      }
      far_box[b] = lo0; far_box[nb + b] = lo1; far_box[2 * nb + b] = lo2;
      far_box[3 * nb + b] = hi0; far_box[4 * nb + b] = hi1; far_box[5 * nb + b] = hi2;
      // and its candidates, robot-major
      const int64_t row = (b0 + b) * P;  // this robot's candidates, robot-major
      const int32_t* __restrict second = a.cand_second + row;
      const T *__restrict px_ = px.data(), *__restrict py_ = py.data(), *__restrict pz_ = pz.data();
      auto dist2 = [&](int32_t i, int32_t j) {
        const T dx = px_[j] - px_[i], dy = py_[j] - py_[i], dz = pz_[j] - pz_[i];
        return (dx * dx + dy * dy) + dz * dz;
      };
      std::vector<FarPair>& fl = far[b];
      if (!far_ok[b] || !(diagonal2(far_box.data(), b) <= moved2)) {
        int32_t* __restrict kept = kept_chunk.data();
        uint8_t* __restrict fg = flag.data();
        fl.clear();
        // The candidates come in runs that share their first voxel i (candidates() lists
        // them in (i, j) order; where each run starts is cand_runs, so that no scan reads
        // the first voxels): per run, i's centre is loaded once and only the second
        // voxels' are gathered; the flags come from a vector loop, and the indices of the
        // pairs within the far radius are kept without a branch (14% of them at R = 10: a
        // branch on each would mispredict often), one store a candidate; then the chunk's
        // kept pairs join the far list while their second voxels are still in cache.
        const int32_t* __restrict runs = a.cand_runs + (b0 + b) * (C + 1);
        for (int32_t i = 0; i < C; ++i) {
          const int64_t p0 = runs[i], p1 = runs[i + 1];
          if (p0 == p1) continue;
          const T xi = px_[i], yi = py_[i], zi = pz_[i];
          for (int64_t c0 = p0; c0 < p1; c0 += kChunk) {
            const int64_t n_ = p1 - c0 < kChunk ? p1 - c0 : kChunk;
            const int32_t* __restrict s0 = second + c0;
#pragma omp simd
            for (int64_t p = 0; p < n_; ++p) {
              const int32_t j = s0[p];
              const T dx = px_[j] - xi, dy = py_[j] - yi, dz = pz_[j] - zi;
              fg[p] = (dx * dx + dy * dy) + dz * dz < far2;
            }
            int64_t n_kept = 0;
            for (int64_t p = 0; p < n_; ++p) {
              kept[n_kept] = (int32_t)p;
              n_kept += fg[p];
            }
            for (int64_t f = 0; f < n_kept; ++f) {
              const int64_t p = c0 + kept[f];
              fl.push_back({(int32_t)p, i, s0[kept[f]], a.c_k[row + p], a.c_c[row + p]});
            }
          }
        }
        for (int64_t c = 0; c < C; ++c) {
          xref[c * nb + b] = px[c]; xref[CN + c * nb + b] = py[c]; xref[2 * CN + c * nb + b] = pz[c];
        }
        far_ok[b] = 1;
      }
      // The list is filtered and sorted compact, then written once into its lane (whose
      // slots are a cache line apart), in sort_near's order.
      const T reach = a.reach[b0 + b];
      fresh.clear();
      for (const FarPair& e : fl) {
        const T d2 = dist2(e.i, e.j);
        if (d2 < watch2) fresh.push_back({std::sqrt(d2) - reach, e.p, e.i, e.j, e.k, e.c});
      }
      std::sort(fresh.begin(), fresh.end(), [](const NearPair& u, const NearPair& w) {
        return u.slack < w.slack || (u.slack == w.slack && u.p < w.p);
      });
      const int64_t n = (int64_t)fresh.size();
      grow(n);
      for (int64_t s = 0; s < n; ++s) {
        const int64_t o = s * nb + b;
        const NearPair& e = fresh[s];
        near[o] = e.p; nf[o] = e.i; ns[o] = e.j; nk[o] = e.k; nc[o] = e.c; slack[o] = e.slack;
      }
      count[b] = (int32_t)n;
      for (int64_t c = 0; c < C; ++c) {
        xnear[c * nb + b] = px[c]; xnear[CN + c * nb + b] = py[c]; xnear[2 * CN + c * nb + b] = pz[c];
      }
    }
  }

  // The voxels' transverse strain sums and cross-sections of the volumetric stress
  // (volume.transverse) from the strains their links shared onto them at the previous
  // step; then those are cleared for this step's links to add theirs. The padding cells
  // keep 0 and 1, as the eager path computes for them.
  void volume_terms() {
    const int64_t CN = C * nb;
    const T minus_nu = a.minus_nu;
    for (const auto& [e_lo, e_hi] : cell_rows) {
      const T *__restrict s0 = vs.data() + e_lo, *__restrict s1 = s0 + CN, *__restrict s2 = s1 + CN;
      const T *__restrict t0 = tens.data() + e_lo, *__restrict t1 = t0 + CN,
              *__restrict t2 = t1 + CN;
      T *__restrict c0 = across.data() + e_lo, *__restrict c1 = c0 + CN, *__restrict c2 = c1 + CN;
      T *__restrict a0_ = section.data() + e_lo, *__restrict a1_ = a0_ + CN,
        *__restrict a2_ = a1_ + CN;
      const int64_t n = e_hi - e_lo;
#pragma omp simd
      for (int64_t e = 0; e < n; ++e) {
        const T pulled = (t0[e] * s0[e] + t1[e] * s1[e]) + t2[e] * s2[e];
        const T free_ = pow_neg((T)1 + pulled, minus_nu) - (T)1;
        const T p0 = t0[e] != (T)0 ? s0[e] : free_, p1 = t1[e] != (T)0 ? s1[e] : free_,
                p2 = t2[e] != (T)0 ? s2[e] : free_;
        c0[e] = p1 + p2; c1[e] = p0 + p2; c2[e] = p0 + p1;
        a0_[e] = ((T)1 + p1) * ((T)1 + p2);
        a1_[e] = ((T)1 + p0) * ((T)1 + p2);
        a2_[e] = ((T)1 + p0) * ((T)1 + p1);
      }
    }
    std::fill(vs.begin(), vs.end(), (T)0);
  }

  // Self-collision forces, added onto the voxels' link forces. A pair's distance has
  // changed since its near list was built by at most the diagonal of the box that bounds
  // the robot's voxel displacements since (stale_near's `box`, at worst from before a
  // rebuild this step: larger, so still a bound). So only the pairs whose slack (their
  // distance then less the robot's contact reach) is within that diagonal can touch: a
  // prefix of the list, which is kept in order of slack, a few dozen pairs of hundreds.
  // Robot by robot (the prefixes differ too much in length for lanes across robots), the
  // few that touch get their forces, added in candidate order: the sums are those of
  // checking every pair in candidate order, as the eager path does.
  void contacts() {
    const int64_t CN = C * nb;
    const T *X0 = x.data(), *V0 = v.data(), *S = size.data();
    const T envelope = a.envelope;
    T* F0 = force.data();
    const T* sl = slack.data();
    for (int64_t b = 0; b < real; ++b) {
      const T moved = std::sqrt(diagonal2(box.data(), b)) * (T)1.001 + (T)1e-4 * a.L;
      touches.clear();
      for (int64_t s = 0, o = b; s < count[b] && sl[o] <= moved; ++s, o += nb) {
        const int64_t ia = (int64_t)nf[o] * nb + b, ib = (int64_t)ns[o] * nb + b;
        const T dx = X0[ib] - X0[ia], dy = X0[CN + ib] - X0[CN + ia],
                dz = X0[2 * CN + ib] - X0[2 * CN + ia];
        const T r = std::sqrt((dx * dx + dy * dy) + dz * dz);
        const T overlap = envelope * (S[ia] + S[ib]) - r;
        if (!(overlap > (T)0)) continue;
        const T rr = r > (T)1e-30 ? r : (T)1e-30;
        const T ux = dx / rr, uy = dy / rr, uz = dz / rr;
        const T approach = ((V0[ia] - V0[ib]) * ux + (V0[CN + ia] - V0[CN + ib]) * uy) +
                           (V0[2 * CN + ia] - V0[2 * CN + ib]) * uz;
        const T mag = nk[o] * overlap + nc[o] * approach;
        touches.push_back({near[o], ia, ib, ux * mag, uy * mag, uz * mag});
      }
      if (touches.size() > 1)
        std::sort(touches.begin(), touches.end(),
                  [](const Touch& u, const Touch& w) { return u.p < w.p; });
      for (const Touch& t : touches) {
        F0[t.ib] += t.fx; F0[CN + t.ib] += t.fy; F0[2 * CN + t.ib] += t.fz;
        F0[t.ia] -= t.fx; F0[CN + t.ia] -= t.fy; F0[2 * CN + t.ia] -= t.fz;
      }
    }
  }

  // One link axis over one row of Z links for all robots: forces, moments, history; then
  // each link's two ends added onto its voxels. The row goes through four short vector
  // loops (the chord and its alignment; the frames; the two rotation vectors; forces)
  // that pass their results through `stage`. A link's chains of dependent sqrt, div and
  // polynomial steps are latency-bound: in a long loop body the instructions that wait on
  // them fill the out-of-order scheduler and the next iteration cannot start (llvm-mca,
  // znver3: the chord and frame loop took 110 cycles a vector where its throughput allows
  // 31), while a short loop's iterations overlap. So the chord's sqrt-sqrt-div chain has a
  // loop of its own, and the frames (qa al*, its conjugate times qb) are formed in the
  // next, from the link-frame quaternions loaded again. The arithmetic is the same either
  // way, bit for bit.
  template <int DAX, bool VOL, bool STRAIN_L>
  void links_row(int64_t l0, int64_t ca, int64_t cb_off, int64_t k_lo, int64_t k_hi) {
    const int64_t CN = C * nb, LN = NL * nb, LA = 3 * LN;
    const int64_t lo = DAX * LN + l0 * nb;  // this row's offset in a [3][NL][nb] link field
    const int64_t a0 = ca * nb, b0_ = ca * nb + cb_off;
    const T *__restrict X = x.data(), *__restrict Qd = q.data(), *__restrict S = size.data(),
            *__restrict D = damp.data();
    const T *__restrict E = lE.data() + lo, *__restrict sE = lsE.data() + lo;
    T *__restrict he = ext.data() + lo, *__restrict h1 = ra.data() + lo,
      *__restrict h2 = rb.data() + lo;
    const int64_t RS = a.d.Z * nb;  // one field of `stage`, [field][Z][nb]
    T *__restrict al_ = stage.data(), *__restrict p2_ = al_ + 3 * RS,
      *__restrict wq_ = p2_ + 4 * RS, *__restrict len_ = wq_ + 4 * RS,
      *__restrict t1_ = len_ + RS, *__restrict t2_ = t1_ + 2 * RS;  // t1: y, z
    T *__restrict F = force.data(), *__restrict M = moment.data();
    const T tiny = (T)1e-30, halfL = (T)(0.5 * (double)a.L);
    const T area = a.area, ca2 = a.a2, cb2 = a.b2, cb3 = a.b3, sq_a1 = a.sq_a1, sq_a2 = a.sq_a2,
            sq_b2 = a.sq_b2, sq_b3 = a.sq_b3;
    const T nu = a.nu, one_minus_nu = a.one_minus_nu, e_hat = a.e_hat, axial_L = a.L;
    // the volumetric terms of this axis (volume.link_ends), and the strains shared out
    const T *__restrict AC = VOL ? across.data() + DAX * CN : nullptr,
            *__restrict SC = VOL ? section.data() + DAX * CN : nullptr,
            *__restrict KN = VOL ? kneg.data() + DAX * CN : nullptr,
            *__restrict KP = VOL ? kpos.data() + DAX * CN : nullptr;
    T* __restrict VS = VOL ? vs.data() + DAX * CN : nullptr;
    const int64_t e0 = k_lo * nb, n = (k_hi - k_lo) * nb;
    // ivdep, not omp simd: GCC privatises the quaternion temporaries of an omp simd loop
    // into arrays and then gives up on the float version.
    // 1. the chord in the a-end's link frame, its length and al, the rotation that aligns
    //    it with +x
#pragma GCC ivdep
    for (int64_t o = 0; o < n; ++o) {
      const int64_t ia = a0 + e0 + o, ib = b0_ + e0 + o;
      const Q4<T> qa = link_frame<DAX>(Q4<T>{Qd[ia], Qd[CN + ia], Qd[2 * CN + ia], Qd[3 * CN + ia]});
      const V3<T> dd = rotate_inverse(qa, V3<T>{X[ib] - X[ia], X[CN + ib] - X[CN + ia],
                                              X[2 * CN + ib] - X[2 * CN + ia]});
      T len2 = (dd.x * dd.x + dd.y * dd.y) + dd.z * dd.z;
      len2 = len2 > tiny ? len2 : tiny;
      const T len = std::sqrt(len2);
      const T aw = len + dd.x, ay = dd.z, az = -dd.y;  // quaternion.align_to_x
      // its x term 0 * 0 dropped: aw * aw + 0 is aw * aw, bit for bit
      T n2 = (aw * aw + ay * ay) + az * az;
      n2 = n2 > tiny ? n2 : tiny;
      const T ni = (T)1 / std::sqrt(n2);
      al_[o] = aw * ni; al_[RS + o] = ay * ni; al_[2 * RS + o] = az * ni;
      len_[o] = len;
    }
    // 2. the frames: wq = qa al* is the link frame's rotation back to the world and
    //    p2 = wq* qb the b-end's rotation in it
#pragma GCC ivdep
    for (int64_t o = 0; o < n; ++o) {
      const int64_t ia = a0 + e0 + o, ib = b0_ + e0 + o;
      const Q4<T> qa = link_frame<DAX>(Q4<T>{Qd[ia], Qd[CN + ia], Qd[2 * CN + ia], Qd[3 * CN + ia]});
      const Q4<T> qb = link_frame<DAX>(Q4<T>{Qd[ib], Qd[CN + ib], Qd[2 * CN + ib], Qd[3 * CN + ib]});
      const Q4<T> al{al_[o], (T)0, al_[RS + o], al_[2 * RS + o]};
      const Q4<T> wq = mul_conj_x0(qa, al), p2 = mul(conj(wq), qb);
      p2_[o] = p2.w; p2_[RS + o] = p2.x; p2_[2 * RS + o] = p2.y; p2_[3 * RS + o] = p2.z;
      wq_[o] = wq.w; wq_[RS + o] = wq.x; wq_[2 * RS + o] = wq.y; wq_[3 * RS + o] = wq.z;
    }
    // 3. the ends' rotation vectors t1 (of al) and t2 (of p2)
#pragma GCC ivdep
    for (int64_t o = 0; o < n; ++o) {
      const V3<T> t1 = rotvec<T, true>(Q4<T>{al_[o], (T)0, al_[RS + o], al_[2 * RS + o]}, tiny);
      const V3<T> t2 = rotvec(Q4<T>{p2_[o], p2_[RS + o], p2_[2 * RS + o], p2_[3 * RS + o]}, tiny);
      t1_[o] = t1.y; t1_[RS + o] = t1.z;
      t2_[o] = t2.x; t2_[RS + o] = t2.y; t2_[2 * RS + o] = t2.z;
    }
    // 4. the beam's forces and moments with damping, rotated back to the world
#pragma GCC ivdep
    for (int64_t o = 0; o < n; ++o) {
      const int64_t e = e0 + o, ia = a0 + e, ib = b0_ + e;
      // t1 turns about the chord's normal only (its x, like its history's, is zero: the
      // terms with it are left out, equal but for the sign of a zero)
      const V3<T> t1{(T)0, t1_[o], t1_[RS + o]};
      const V3<T> t2{t2_[o], t2_[RS + o], t2_[2 * RS + o]};
      const T len = len_[o];
      const T rest = halfL * (S[ia] + S[ib]);
      const T ex = len - rest;
      const T strain = ex / rest;
      const T Ee = E[e], se = sE[e];
      const T b2 = Ee * cb2, b3 = Ee * cb3, a2 = Ee * ca2;
      const T by = t1.y + t2.y, bz = t1.z + t2.z;  // bend = t1 + t2
      T fa_x;
      if (VOL) {  // as links.link_forces; the strain shared out as volume.voxel_strain
        const T across_ = (T)0.5 * (AC[ia] + AC[ib]), section_ = (T)0.5 * (SC[ia] + SC[ib]);
        const T stress = e_hat * (one_minus_nu * strain + nu * across_);
        fa_x = Ee * area * (section_ * stress);
        VS[ib] += KN[ib] * strain;
        VS[ia] += KP[ia] * strain;
      } else if (STRAIN_L) {
        fa_x = Ee * axial_L * ex;  // E L^2 e / L
      } else {
        fa_x = Ee * area * strain;
      }
      const T fa_y = -b2 * bz, fa_z = b2 * by;
      V3<T> ma{a2 * t2.x, -b3 * (t1.y + by), -b3 * (t1.z + bz)};
      V3<T> mb{-ma.x, -b3 * (t2.y + by), -b3 * (t2.z + bz)};
      // damping on the half-changes since the last step
      const T de = (T)0.5 * (ex - he[e]);
      const T r1y = (T)0.5 * (t1.y - h1[LA + e]),
              r1z = (T)0.5 * (t1.z - h1[2 * LA + e]);
      const T r2x = (T)0.5 * (t2.x - h2[e]), r2y = (T)0.5 * (t2.y - h2[LA + e]),
              r2z = (T)0.5 * (t2.z - h2[2 * LA + e]);
      const T r12y = r1y + r2y, r12z = r1z + r2z;
      const T qb2 = se * sq_b2, qb3 = se * sq_b3;
      const T px = se * sq_a1 * de, py = -qb2 * r12z, pz = qb2 * r12y;
      const T tw = se * sq_a2 * r2x;
      const T Da = D[ia], Db = D[ib];
      const V3<T> fb{-fa_x - Db * px, -fa_y - Db * py, -fa_z - Db * pz};
      const V3<T> fa{fa_x + Da * px, fa_y + Da * py, fa_z + Da * pz};
      const T hA = (T)0.5 * Da, hB = (T)0.5 * Db;
      ma.x = ma.x - hA * -tw;
      ma.y = ma.y - hA * (qb3 * (r1y + r12y));
      ma.z = ma.z - hA * (qb3 * (r1z + r12z));
      mb.x = mb.x - hB * tw;
      mb.y = mb.y - hB * (qb3 * (r2y + r12y));
      mb.z = mb.z - hB * (qb3 * (r2z + r12z));
      const M3<T> world(Q4<T>{wq_[o], wq_[RS + o], wq_[2 * RS + o], wq_[3 * RS + o]});
      const V3<T> Fa = apply(world, fa), Ma = apply(world, ma);
      const V3<T> Fb = apply(world, fb), Mb = apply(world, mb);
      he[e] = ex;
      h1[LA + e] = t1.y; h1[2 * LA + e] = t1.z;
      h2[e] = t2.x; h2[LA + e] = t2.y; h2[2 * LA + e] = t2.z;
      // The ends onto the voxels in the eager order (step.gather_links): link axes x, y,
      // z in turn, rows in grid order, each voxel getting its -axis link's b-end before its
      // own link's a-end. Along a z row the b-end of link k is the a-end of link k + 1, one
      // vector later or more (nb is at least a vector's lanes): the vector loop and its
      // epilogue keep that order.
      F[ia] += Fa.x; F[CN + ia] += Fa.y; F[2 * CN + ia] += Fa.z;
      M[ia] += Ma.x; M[CN + ia] += Ma.y; M[2 * CN + ia] += Ma.z;
      F[ib] += Fb.x; F[CN + ib] += Fb.y; F[2 * CN + ib] += Fb.z;
      M[ib] += Mb.x; M[CN + ib] += Mb.y; M[2 * CN + ib] += Mb.z;
    }
  }

  // The voxel update, one vector loop across the tile's robots per cell of the grid (the
  // padding cells never move); with self-collision it also tracks the box that bounds each
  // robot's voxel displacements since its near list was built (stale_near).
  // FRICTION: kFrictionNone (no floor), kFrictionVX1 or kFrictionVX2 (preset.floor_friction);
  // ROT1: the first-order rotation (preset.rotation)
  template <bool COLL, int FRICTION, bool ROT1>
  void voxels() {
    constexpr bool FLOOR = FRICTION != kFrictionNone, VX1 = FRICTION == kFrictionVX1;
    const int64_t CN = C * nb;
    const T spin_decay = a.spin_decay;
    const T m = a.m, halfL = (T)(0.5 * (double)a.L),
            halfm = (T)(0.5 * (double)a.m), tiny = (T)1e-30;
    const T gx = a.gx * m, gy = a.gy * m, gz = a.gz * m, mu_s = a.mu_s, mu_d = a.mu_d;
    // Along a row, element r = k nb + b: hr[r] is robot b's step (hm[r], hI[r] that over m
    // and over I), lo/hi[c][r] the box bounds of the row's voxels at lane b (reduced over
    // k after the loop).
    const int64_t RL = a.d.Z * nb;
    const T* __restrict hr = clock_row.data();
    const T *__restrict hm = hr + 4 * RL, *__restrict hI = hr + 5 * RL;
    T* __restrict lo = box_row.data();
    T* __restrict hi = lo + 3 * RL;
    if (COLL) {
      std::fill(box_row.begin(), box_row.begin() + 3 * RL, std::numeric_limits<T>::infinity());
      std::fill(box_row.begin() + 3 * RL, box_row.end(), -std::numeric_limits<T>::infinity());
    }
    for (const auto& [e_lo, e_hi] : cell_rows) {
      T *__restrict x0 = x.data() + e_lo, *__restrict x1 = x0 + CN, *__restrict x2 = x1 + CN;
      T *__restrict v0 = v.data() + e_lo, *__restrict v1 = v0 + CN, *__restrict v2 = v1 + CN;
      T *__restrict f0 = force.data() + e_lo, *__restrict f1 = f0 + CN, *__restrict f2 = f1 + CN;
      const T *__restrict gcv = gc.data() + e_lo, *__restrict mv = mov.data() + e_lo,
              *__restrict sz = size.data() + e_lo, *__restrict fkv = fk.data() + e_lo,
              *__restrict fcv = fc.data() + e_lo;
      const T* __restrict n0 = COLL ? xnear.data() + e_lo : x0;
      T* __restrict st = stat.data() + e_lo;
      const T* __restrict pr = filled.data() + e_lo;
      // CONTACT false: the voxel cannot touch the floor, whose terms then fold away (no sqrt
      // nor div; the same values, bit for bit, as the full update gives a voxel that does
      // not touch)
      // whether voxel e touches the floor (VX1: strictly below half its size; VX2: at it)
      auto touches = [&](const int64_t e) __attribute__((always_inline)) {
        const T depth = halfL * sz[e] - x2[e];
        return (VX1 ? depth > (T)0 : depth >= (T)0) & (pr[e] != (T)0);
      };
      auto update = [&](const int64_t e, auto contact) __attribute__((always_inline)) {
          constexpr bool CONTACT = decltype(contact)::value;
          T fx = f0[e], fy = f1[e], fz = f2[e];
          f0[e] = f1[e] = f2[e] = (T)0;  // for the next step's links and contacts
          fx = (fx + gx) - gcv[e] * v0[e];
          fy = (fy + gy) - gcv[e] * v1[e];
          fz = (fz + gz) - gcv[e] * v2[e];
          const T sdt = hr[e] * mv[e];
          T vx = v0[e], vy = v1[e], vz = v2[e];
          if (FLOOR && VX1) {  // step.translate_vx1
            const T depth = halfL * sz[e] - x2[e];
            const bool touching = CONTACT && touches(e);
            const T normal = fkv[e] * depth;
            fz = fz + (touching ? normal - fcv[e] * vz : (T)0);
            const bool at_rest = (vx == (T)0) & (vy == (T)0);
            const T lim = mu_s * normal;
            const bool held = touching & at_rest & (fx * fx + fy * fy < lim * lim);
            const T speed = std::sqrt(vx * vx + vy * vy);
            const T drag = mu_d * normal;
            const bool stops = touching & !at_rest & !(drag * hr[e] < m * speed);
            const bool sliding = touching & !at_rest & !stops;
            const T kin = sliding ? drag / (speed > tiny ? speed : tiny) : (T)0;
            const bool stat_now = held | stops;
            fx = stat_now ? (T)0 : fx - kin * vx;
            fy = stat_now ? (T)0 : fy - kin * vy;
            const T ax = mv[e] * hm[e];  // dt movable / m: movable is 0 or 1
            vx = (stat_now ? (T)0 : vx) + ax * fx;
            vy = (stat_now ? (T)0 : vy) + ax * fy;
            vz = vz + ax * fz;
            st[e] = stat_now ? (T)1 : (T)0;
          } else if (FLOOR) {  // bools combine with & and |: no branches in the vector loop
            const T depth = halfL * sz[e] - x2[e];
            const bool touching = CONTACT && touches(e);
            const T normal = fkv[e] * depth;
            fz = fz + (touching ? normal - fcv[e] * vz : (T)0);
            const T lim = mu_s * normal;
            const bool breaks = fx * fx + fy * fy > lim * lim;
            const bool was_static = (st[e] != (T)0) & touching;
            bool stat_now = was_static & !breaks;
            const bool sliding = touching & !was_static;
            const T speed = std::sqrt(vx * vx + vy * vy);
            const T kin = (sliding & (speed > (T)0))
                              ? mu_d * normal / (speed > tiny ? speed : tiny) : (T)0;
            const T frx = -kin * vx, fry = -kin * vy;
            fx = fx + frx; fy = fy + fry;
            const T ax = mv[e] * hm[e];  // dt movable / m: movable is 0 or 1
            vx = vx + ax * fx; vy = vy + ax * fy; vz = vz + ax * fz;
            const T work = (frx * vx + fry * vy) * sdt;
            const bool stops = halfm * (vx * vx + vy * vy) + work <= (T)0;
            stat_now = touching & (stat_now | stops);
            vx = stat_now ? (T)0 : vx;
            vy = stat_now ? (T)0 : vy;
            st[e] = stat_now ? (T)1 : (T)0;
          } else {
            const T ax = mv[e] * hm[e];  // dt movable / m: movable is 0 or 1
            vx = vx + ax * fx; vy = vy + ax * fy; vz = vz + ax * fz;
          }
          v0[e] = vx; v1[e] = vy; v2[e] = vz;
          const T px = x0[e] + sdt * vx, py = x1[e] + sdt * vy, pz = x2[e] + sdt * vz;
          x0[e] = px; x1[e] = py; x2[e] = pz;
          if (COLL) {
            const bool in = pr[e] != (T)0;
            const T dx = px - n0[e], dy = py - n0[CN + e], dz = pz - n0[2 * CN + e];
            lo[e] = in & (dx < lo[e]) ? dx : lo[e];
            lo[RL + e] = in & (dy < lo[RL + e]) ? dy : lo[RL + e];
            lo[2 * RL + e] = in & (dz < lo[2 * RL + e]) ? dz : lo[2 * RL + e];
            hi[e] = in & (dx > hi[e]) ? dx : hi[e];
            hi[RL + e] = in & (dy > hi[RL + e]) ? dy : hi[RL + e];
            hi[2 * RL + e] = in & (dz > hi[2 * RL + e]) ? dz : hi[2 * RL + e];
          }
      };
      using Yes = std::true_type;
      using No = std::false_type;
      if (!FLOOR) {
#pragma omp simd
        for (int64_t e = 0; e < RL; ++e) update(e, No());
        continue;
      }
      // One SIMD vector of voxels at a time, with the floor's terms only where one of them
      // touches it: in most vectors (all but the lowest layers) none does.
      constexpr int64_t V = kVector<T>;
      int64_t e0 = 0;
      for (; e0 + V <= RL; e0 += V) {
        int any = 0;
#pragma omp simd reduction(| : any)
        for (int64_t e = e0; e < e0 + V; ++e)
          any |= (int)touches(e);
        if (any) {
#pragma omp simd
          for (int64_t e = e0; e < e0 + V; ++e) update(e, Yes());
        } else {
#pragma omp simd
          for (int64_t e = e0; e < e0 + V; ++e) update(e, No());
        }
      }
      for (int64_t e = e0; e < RL; ++e) update(e, Yes());
    }
    if (COLL) {
      T *__restrict blo = box.data(), *__restrict bhi = blo + 3 * nb;
      for (int comp = 0; comp < 3; ++comp)
        for (int64_t b = 0; b < nb; ++b) {
          T l_ = lo[comp * RL + b], h_ = hi[comp * RL + b];
          for (int64_t k = 1; k < a.d.Z; ++k) {
            const T lk = lo[comp * RL + k * nb + b], hk = hi[comp * RL + k * nb + b];
            l_ = lk < l_ ? lk : l_;
            h_ = hk > h_ ? hk : h_;
          }
          blo[comp * nb + b] = l_; bhi[comp * nb + b] = h_;
        }
    }
    // rotation: w += dt movable / I (M - c_rot w); q <- normalize(quat(w dt) q)
    for (const auto& [e_lo, e_hi] : cell_rows) {
      T *__restrict w0 = w.data() + e_lo, *__restrict w1 = w0 + CN, *__restrict w2 = w1 + CN;
      T *__restrict m0 = moment.data() + e_lo, *__restrict m1 = m0 + CN, *__restrict m2 = m1 + CN;
      const T *__restrict gr = gcr.data() + e_lo, *__restrict mv = mov.data() + e_lo;
      T *__restrict q0 = q.data() + e_lo, *__restrict q1 = q0 + CN, *__restrict q2 = q1 + CN,
        *__restrict q3 = q2 + CN;
      // two vector loops, as the link rows (links_row): the turn's quaternion, then the
      // product and its normalisation
      T *__restrict tw = stage.data(), *__restrict tx = tw + RL, *__restrict ty = tx + RL,
        *__restrict tz = ty + RL;
#pragma GCC ivdep
      for (int64_t e = 0; e < RL; ++e) {
        const T mx = m0[e], my = m1[e], mz = m2[e];
        m0[e] = m1[e] = m2[e] = (T)0;  // for the next step's links
        if (ROT1) {  // w <- (w + M dt / I)(1 - 10 c dt / I); q <- q + (dt/2)(0, w) q
          const T rate = mv[e] * hI[e];  // (dt movable) / I, bit for bit
          const T decay = (T)1 - spin_decay * (gr[e] * hr[e]);
          const T nx = (w0[e] + rate * mx) * decay;
          const T ny = (w1[e] + rate * my) * decay;
          const T nz = (w2[e] + rate * mz) * decay;
          w0[e] = nx; w1[e] = ny; w2[e] = nz;
          const T hh = (T)0.5 * hr[e];
          const T hx = hh * nx, hy = hh * ny, hz = hh * nz;
          const T bw = q0[e], bx = q1[e], by = q2[e], bz = q3[e];
          tw[e] = bw + ((T)0 * bw - ((hx * bx + hy * by) + hz * bz));  // as mul()
          tx[e] = bx + (((T)0 * bx + bw * hx) + (hy * bz - hz * by));
          ty[e] = by + (((T)0 * by + bw * hy) + (hz * bx - hx * bz));
          tz[e] = bz + (((T)0 * bz + bw * hz) + (hx * by - hy * bx));
        } else {
          const T rate = mv[e] * hI[e];  // (dt movable) / I, bit for bit
          const T nx = w0[e] + rate * (mx - gr[e] * w0[e]);
          const T ny = w1[e] + rate * (my - gr[e] * w1[e]);
          const T nz = w2[e] + rate * (mz - gr[e] * w2[e]);
          w0[e] = nx; w1[e] = ny; w2[e] = nz;
          const T rx = nx * hr[e], ry = ny * hr[e], rz = nz * hr[e];
          const T h2 = (T)0.25 * ((rx * rx + ry * ry) + rz * rz);  // (|w dt| / 2)^2
          const T sh = (T)0.5 * series(h2, kSinc);
          tw[e] = series(h2, kCos); tx[e] = rx * sh; ty[e] = ry * sh; tz[e] = rz * sh;
        }
      }
#pragma GCC ivdep
      for (int64_t e = 0; e < RL; ++e) {
          if (ROT1) {  // the first-order update, normalized
            const T qw = tw[e], qx = tx[e], qy = ty[e], qz = tz[e];
            T n2 = ((qw * qw + qx * qx) + qy * qy) + qz * qz;
            n2 = n2 > tiny ? n2 : tiny;
            const T inv = (T)1 / std::sqrt(n2);
            q0[e] = qw * inv; q1[e] = qx * inv; q2[e] = qy * inv; q3[e] = qz * inv;
            continue;
          }
          const T aw = tw[e], ax = tx[e], ay = ty[e], az = tz[e];
          const T bw = q0[e], bx = q1[e], by = q2[e], bz = q3[e];
          const T qw = aw * bw - ((ax * bx + ay * by) + az * bz);  // as mul()
          const T qx = (aw * bx + bw * ax) + (ay * bz - az * by);
          const T qy = (aw * by + bw * ay) + (az * bx - ax * bz);
          const T qz = (aw * bz + bw * az) + (ax * by - ay * bx);
          T n2 = ((qw * qw + qx * qx) + qy * qy) + qz * qz;
          n2 = n2 > tiny ? n2 : tiny;
          const T inv = (T)1 / std::sqrt(n2);
          q0[e] = qw * inv; q1[e] = qx * inv; q2[e] = qy * inv; q3[e] = qz * inv;
      }
    }
  }

  // The stages' variants, chosen by the preset's behaviours once a call (not a ladder of
  // branches): a link row by its axial law and direction, the voxel update by collision,
  // floor friction and rotation.
  using LinkRow = void (Tile::*)(int64_t, int64_t, int64_t, int64_t, int64_t);
  template <bool VOL, bool STRAIN_L>
  static constexpr LinkRow kRows[3] = {&Tile::template links_row<0, VOL, STRAIN_L>,
                                       &Tile::template links_row<1, VOL, STRAIN_L>,
                                       &Tile::template links_row<2, VOL, STRAIN_L>};
  using VoxelUpdate = void (Tile::*)();
  template <bool COLL, int FRICTION>
  static constexpr VoxelUpdate kUpdates[2] = {&Tile::template voxels<COLL, FRICTION, false>,
                                              &Tile::template voxels<COLL, FRICTION, true>};

  void run(int64_t k0, int64_t nsteps) {
    // [volumetric stress, strain over L, strain over the rest length][direction]
    static constexpr const LinkRow* kLinkRows[3] = {kRows<true, false>, kRows<false, true>,
                                                   kRows<false, false>};
    // [collision][friction][first-order rotation]
    static constexpr const VoxelUpdate* kVoxels[2][3] = {
        {kUpdates<false, kFrictionNone>, kUpdates<false, kFrictionVX1>,
         kUpdates<false, kFrictionVX2>},
        {kUpdates<true, kFrictionNone>, kUpdates<true, kFrictionVX1>,
         kUpdates<true, kFrictionVX2>}};
    const Dims& d = a.d;
    const int64_t CY = d.CY(), CZ = d.CZ();
    const int64_t stride[3] = {CY * CZ * nb, CZ * nb, nb};
    for (int64_t s = 0; s < nsteps; ++s) {
      const int64_t step = k0 + s;
      STAGE_START
      const int64_t RL = d.Z * nb;
      T* clk = clock_row.data();  // row k = 0 from the clock, then copied along the row
      for (int64_t b = 0; b < nb; ++b) {
        T &dt = clk[b], &act = clk[RL + b], &sn = clk[2 * RL + b], &cs = clk[3 * RL + b];
        T &dt_m = clk[4 * RL + b], &dt_i = clk[5 * RL + b];
        if (b >= real) { dt = act = sn = cs = dt_m = dt_i = (T)0; continue; }
        const int64_t g = b0 + b;
        robot_clock(step, a.dt64[g], a.freq[g], a.settle, a.end_steps[g], a.frozen[g] != 0, sn,
                    cs, act, dt);
        if (a.actuation_lag > 0) {  // the size factors of a step before (model.actuation_lag)
          T unused;
          robot_clock(step - a.actuation_lag, a.dt64[g], a.freq[g], a.settle, a.end_steps[g],
                      a.frozen[g] != 0, sn, cs, act, unused);
        }
        dt_m = dt / a.m; dt_i = dt / a.inertia;  // once a robot, not once a voxel
      }
      for (int64_t f = 0; f < kClock; ++f)
        for (int64_t k = 1; k < d.Z; ++k)
          std::memcpy(clk + f * RL + k * nb, clk + f * RL, sizeof(T) * nb);
      // the voxels' rest sizes (the padding cells keep 1 and are never read)
      if (a.neural) neural_sizes();
      else for (const auto& [e_lo, e_hi] : cell_rows) {
        T* __restrict out = size.data() + e_lo;
        const T *__restrict am = amp.data() + e_lo, *__restrict sv = sph.data() + e_lo,
                *__restrict cv_ = cph.data() + e_lo, *__restrict ac = clk + RL,
                *__restrict sn = clk + 2 * RL, *__restrict cs = clk + 3 * RL;
#pragma omp simd
        for (int64_t r = 0; r < RL; ++r) {
          const T s_ = (T)1 + am[r] * ac[r] * (sv[r] * cs[r] + cv_[r] * sn[r]);
          out[r] = s_ > (T)0.1 ? s_ : (T)0.1;  // step.MIN_SIZE
        }
      }
      STAGE_END(0)
      if (a.vol) volume_terms();
      STAGE_END(6)
      const LinkRow* row = kLinkRows[a.vol ? 0 : a.strain_over_length ? 1 : 2];
      for (const Run& r : runs) {
        const int64_t l0 = (r.i * d.Y + r.j) * d.Z, ca = d.cell(r.i, r.j, 0);
        (this->*row[r.d])(l0, ca, stride[r.d], r.k_lo, r.k_hi);
      }
      STAGE_END(1)
      if (collide) {
        if (stale_near(s == 0, s == 0 && a.fresh)) rebuild_near();
        STAGE_END(2)
        contacts();
        STAGE_END(3)
      }
      const bool grip = a.neural && a.neural_grip && a.floor;  // neural_step.h, floor_grip
      if (grip)
        neural::grip_before<T>(nets, nb, C, cell_rows, present.data(), x.data(), size.data(),
                               (T)(0.5 * (double)a.L));
      (this->*kVoxels[collide][a.floor ? a.friction : kFrictionNone][a.first_order_rotation])();
      if (grip) neural::grip_after<T>(nets, nb, C, cell_rows, x.data(), v.data());
      if (a.neural) network_updates(step);
      if (a.check_every > 0) check_diverged(step + 1);
      STAGE_END(4)
    }
  }

  // The robots due a divergence check with their state at step k (every check_every
  // steps, and at the robot's last step: its state stays so after), as simulate.py's
  // model.contain checks them; one that fails is halted (frozen) for the rest of the call,
  // and the caller resets it. A robot's check reads its own lane only.
  void check_diverged(int64_t k) {
    const bool periodic = k % a.check_every == 0;
    for (int64_t b = 0; b < real; ++b) {
      const int64_t g = b0 + b;
      if (a.frozen[g] != 0 || !(periodic || k == a.end_steps[g])) continue;
      if (diverged(b)) a.frozen[g] = 1;
    }
  }

  // Whether lane b's state holds a non-finite entry, or a link strained past max_strain:
  // |length / L - 1|, with the length between the two voxel centres (model.max_strain).
  bool diverged(int64_t b) const {
    const int64_t CN = C * nb;
    for (const std::vector<T>* f : {&x, &v, &w})
      for (int64_t e = b; e < 3 * CN; e += nb)
        if (!std::isfinite((*f)[e])) return true;
    for (int64_t e = b; e < 4 * CN; e += nb)
      if (!std::isfinite(q[e])) return true;
    const Dims& d = a.d;
    const int64_t stride[3] = {d.CY() * d.CZ(), d.CZ(), 1};
    const T *X0 = x.data(), *X1 = X0 + CN, *X2 = X1 + CN;
    for (const Run& r : runs) {
      const int64_t l0 = (r.i * d.Y + r.j) * d.Z, ca = d.cell(r.i, r.j, 0);
      for (int64_t k = r.k_lo; k < r.k_hi; ++k) {
        if (!(lE[(r.d * NL + l0 + k) * nb + b] > (T)0)) continue;
        const int64_t i0 = (ca + k) * nb + b, i1 = i0 + stride[r.d] * nb;
        const T dx = X0[i1] - X0[i0], dy = X1[i1] - X1[i0], dz = X2[i1] - X2[i0];
        const T strain = std::fabs(std::sqrt((dx * dx + dy * dy) + dz * dz) / a.L - (T)1);
        if (strain > a.max_strain) return true;
      }
    }
    return false;
  }

  // The closed-loop controller's sizes 1 + a out (beam/neural.neural_size), at least 0.1.
  void neural_sizes() {
    for (const auto& [e_lo, e_hi] : cell_rows) {
      T* __restrict out = size.data() + e_lo;
      const T* __restrict am = amp.data() + e_lo;
      const double* __restrict o = nets.out.data() + e_lo;
#pragma omp simd
      for (int64_t r = 0; r < e_hi - e_lo; ++r) {
        const T s_ = (T)1 + am[r] * (T)o[r];
        out[r] = s_ > (T)0.1 ? s_ : (T)0.1;  // step.MIN_SIZE
      }
    }
  }

  // After the step that started at `step`: the networks of the robots that are due
  // (t - t_last >= T / 5; beam/neural.due), with the CPG sin(2 pi frac(f t)) from the C
  // library, as the eager path's math.sin.
  void network_updates(int64_t step) {
    const Dims& d = a.d;
    const int64_t stride[3] = {d.CY() * d.CZ(), d.CZ(), 1};
    const T half_L = (T)(0.5 * (double)a.L);
    for (int64_t b = 0; b < real; ++b) {
      const int64_t g = b0 + b;
      const double t = (double)step * a.dt64[g];
      const bool running = step < a.end_steps[g] && a.frozen[g] == 0;
      if (!(running && t - nets.last[b] >= nets.interval[b])) continue;
      const double cycles = a.freq[g] * t;
      const double cpg = std::sin(2.0 * M_PI * (cycles - std::floor(cycles)));
      neural::update<T>(nets, b, nb, C, stride, cell_rows, present.data(),
                        x.data() + 2 * C * nb, size.data(), half_L, a.floor, t, cpg);
    }
    if (!a.neural_equilibrium) return;
    for (int64_t b = 0; b < real; ++b) {  // the settle's equilibrium mode (beam/neural.py)
      const int64_t g = b0 + b;
      const bool running = step < a.end_steps[g] && a.frozen[g] == 0;
      if (running && (double)step * a.dt64[g] < a.settle)
        neural::settle_equilibrium<T>(nets, b, nb, C, cell_rows, v.data(), w.data(), a.half_m,
                                      a.half_i);
    }
  }
};

// The kernel's parameters, each by name, in one list: it makes the struct Params and the
// layout string that the Python side builds its ctypes mirror from (native.params_type),
// so a field cannot be matched by position. Grid and batch sizes, then the state and field
// arrays (pointers), then the scalars (doubles, rounded to the state's type here; flags
// and counts as int64). Units and meanings: Args above.
#define TORCHSOFT_BEAM_PARAMS(F)                                                          \
  F(int64_t, X) F(int64_t, Y) F(int64_t, Z) F(int64_t, B) F(int64_t, P)                   \
  F(void*, x) F(void*, v) F(void*, q) F(void*, w) F(void*, stat)                          \
  F(void*, ext) F(void*, rot_a) F(void*, rot_b)                                           \
  F(void*, near) F(void*, near_count) F(void*, near_x)                                    \
  F(void*, link_E) F(void*, link_sE) F(void*, damp) F(void*, gc) F(void*, gcr)            \
  F(void*, fk) F(void*, fc) F(void*, amp) F(void*, sph) F(void*, cph) F(void*, movable)   \
  F(void*, present) F(void*, c_k) F(void*, c_c) F(void*, dt64) F(void*, freq)             \
  F(void*, end_steps) F(void*, frozen) F(void*, margin2)                                  \
  F(void*, cand_first) F(void*, cand_second) F(void*, cand_count) F(void*, cand_runs)     \
  F(void*, vs) F(void*, share) F(void*, tension) F(void*, reach)                          \
  F(void*, nh1) F(void*, nh2) F(void*, nout) F(void*, ntouch) F(void*, nlast)             \
  F(void*, nsyn) F(void*, nbonds) F(void*, ncount) F(void*, ninterval) F(void*, nenergy)  \
  F(double, settle) F(double, L) F(double, gx) F(double, gy) F(double, gz)                \
  F(double, mu_s) F(double, mu_d) F(double, m) F(double, inertia)                         \
  F(double, area) F(double, a2) F(double, b2) F(double, b3)                               \
  F(double, sq_a1) F(double, sq_a2) F(double, sq_b2) F(double, sq_b3)                     \
  F(double, watch2) F(double, far2) F(double, moved2) F(double, envelope)                 \
  F(int64_t, floor) F(int64_t, collide) F(int64_t, vol) F(double, nu) F(double, e_hat)    \
  F(int64_t, actuation_lag) F(int64_t, strain_over_length) F(int64_t, friction)          \
  F(int64_t, first_order_rotation) F(double, spin_decay)                                  \
  F(int64_t, neural_grip) F(int64_t, neural_equilibrium)                                  \
  F(int64_t, neural) F(double, half_m) F(double, half_i)                                  \
  F(int64_t, check_every) F(double, max_strain) F(int64_t, fresh)

struct Params {
#define TORCHSOFT_FIELD(type, name) type name;
  TORCHSOFT_BEAM_PARAMS(TORCHSOFT_FIELD)
#undef TORCHSOFT_FIELD
};

template <typename T>
void entry(const Params& p, int64_t k0, int64_t nsteps, int64_t b0, int64_t nb) {
  Args<T> a;
  a.d = Dims{p.X, p.Y, p.Z, p.B, p.P};
  a.x = (T*)p.x; a.v = (T*)p.v; a.q = (T*)p.q; a.w = (T*)p.w;
  a.stat = (uint8_t*)p.stat;
  a.ext = (T*)p.ext; a.rot_a = (T*)p.rot_a; a.rot_b = (T*)p.rot_b;
  a.near = (int32_t*)p.near; a.near_count = (int32_t*)p.near_count; a.near_x = (T*)p.near_x;
  a.link_E = (const T*)p.link_E; a.link_sE = (const T*)p.link_sE;
  a.damp = (const T*)p.damp; a.gc = (const T*)p.gc; a.gcr = (const T*)p.gcr;
  a.fk = (const T*)p.fk; a.fc = (const T*)p.fc; a.amp = (const T*)p.amp;
  a.sph = (const T*)p.sph; a.cph = (const T*)p.cph; a.movable = (const T*)p.movable;
  a.present = (const uint8_t*)p.present;
  a.c_k = (const T*)p.c_k; a.c_c = (const T*)p.c_c;
  a.dt64 = (const double*)p.dt64; a.freq = (const double*)p.freq;
  a.end_steps = (const int64_t*)p.end_steps; a.frozen = (uint8_t*)p.frozen;
  a.margin2 = (const T*)p.margin2;
  a.cand_first = (const int32_t*)p.cand_first; a.cand_second = (const int32_t*)p.cand_second;
  a.cand_count = (const int32_t*)p.cand_count; a.cand_runs = (const int32_t*)p.cand_runs;
  a.vs = (T*)p.vs; a.share = (const T*)p.share; a.tension = (const T*)p.tension;
  a.reach = (const T*)p.reach;
  a.nh1 = (double*)p.nh1; a.nh2 = (double*)p.nh2; a.nout = (double*)p.nout;
  a.ntouch = (double*)p.ntouch; a.nlast = (double*)p.nlast;
  a.nsyn = (const double*)p.nsyn; a.nbonds = (const double*)p.nbonds;
  a.ncount = (const double*)p.ncount; a.ninterval = (const double*)p.ninterval;
  a.nenergy = (double*)p.nenergy;
  a.settle = p.settle;
  a.L = (T)p.L; a.gx = (T)p.gx; a.gy = (T)p.gy; a.gz = (T)p.gz;
  a.mu_s = (T)p.mu_s; a.mu_d = (T)p.mu_d; a.m = (T)p.m; a.inertia = (T)p.inertia;
  a.area = (T)p.area; a.a2 = (T)p.a2; a.b2 = (T)p.b2; a.b3 = (T)p.b3;
  a.sq_a1 = (T)p.sq_a1; a.sq_a2 = (T)p.sq_a2; a.sq_b2 = (T)p.sq_b2; a.sq_b3 = (T)p.sq_b3;
  a.watch2 = (T)p.watch2; a.far2 = (T)p.far2; a.moved2 = (T)p.moved2;
  a.envelope = (T)p.envelope;
  a.floor = p.floor != 0; a.collide = p.collide != 0; a.vol = p.vol != 0;
  // (1 - nu) and -nu in double, then rounded, as Python's
  a.nu = (T)p.nu; a.one_minus_nu = (T)(1.0 - p.nu); a.minus_nu = (T)(-p.nu);
  a.e_hat = (T)p.e_hat;
  a.actuation_lag = p.actuation_lag; a.strain_over_length = p.strain_over_length != 0;
  a.friction = (int)p.friction; a.first_order_rotation = p.first_order_rotation != 0;
  a.spin_decay = (T)p.spin_decay;
  a.neural_grip = p.neural_grip != 0; a.neural_equilibrium = p.neural_equilibrium != 0;
  a.neural = p.neural != 0; a.half_m = p.half_m; a.half_i = p.half_i;
  a.check_every = p.check_every; a.max_strain = (T)p.max_strain;
  a.fresh = p.fresh != 0;
  STAGE_START
  Tile<T> tile(a, b0, nb);
  STAGE_END(5)
  tile.run(k0, nsteps);
  STAGE_START_AGAIN
  tile.store();
  STAGE_END(5)
}

}  // namespace

extern "C" {
#ifdef TORCHSOFT_PROFILE
// The stages' nanoseconds since the last call, summed over threads, into out[7]; resets.
void torchsoft_beam_stage_ns(double* out) {
  for (int i = 0; i < 7; ++i) out[i] = (double)g_stage_ns[i].exchange(0);
}
#endif
// Advance robots [b0, b0 + nb) of the batch from step k0 by nsteps steps.
void torchsoft_beam_steps_f32(const Params* p, int64_t k0, int64_t nsteps, int64_t b0,
                              int64_t nb) {
  entry<float>(*p, k0, nsteps, b0, nb);
}
void torchsoft_beam_steps_f64(const Params* p, int64_t k0, int64_t nsteps, int64_t b0,
                              int64_t nb) {
  entry<double>(*p, k0, nsteps, b0, nb);
}
// Params as "type name;" for each field in order, and its size: native.params_type
// builds the ctypes.Structure from the first and checks it against the second.
const char* torchsoft_beam_params_layout() {
#define TORCHSOFT_NAME(type, name) #type " " #name ";"
  return TORCHSOFT_BEAM_PARAMS(TORCHSOFT_NAME);
#undef TORCHSOFT_NAME
}
int64_t torchsoft_beam_params_size() { return (int64_t)sizeof(Params); }

}

// Self-collision candidates of one robot (as collision.candidate_pairs): pairs i < j of
// surface voxels (flat indices into the unpadded [X][Y][Z] grid) more than `depth` links
// apart through the body, in (i, j) order, written as padded-cell indices. Returns their
// number; with first == nullptr only counts.
static int64_t candidates(const int64_t* dims, const uint8_t* present, int64_t b,
                          int64_t depth, int32_t* first, int32_t* second) {
  const int64_t X = dims[0], Y = dims[1], Z = dims[2], B = dims[3], N = X * Y * Z;
  auto in = [&](int64_t x, int64_t y, int64_t z) {
    return x >= 0 && y >= 0 && z >= 0 && x < X && y < Y && z < Z &&
           present[((x * Y + y) * Z + z) * B + b];
  };
  static const int step[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  std::vector<uint8_t> surface(N, 0);
  for (int64_t x = 0; x < X; ++x)
    for (int64_t y = 0; y < Y; ++y)
      for (int64_t z = 0; z < Z; ++z) {
        if (!in(x, y, z)) continue;
        bool inner = true;
        for (const auto& s : step) inner = inner && in(x + s[0], y + s[1], z + s[2]);
        surface[(x * Y + y) * Z + z] = !inner;
      }
  std::vector<int8_t> dist(N, -1);
  std::vector<int64_t> frontier, next, seen;
  int64_t count = 0;
  for (int64_t i = 0; i < N; ++i) {
    if (!surface[i]) continue;
    frontier.assign(1, i); seen.assign(1, i); dist[i] = 0;
    for (int64_t d = 1; d <= depth && !frontier.empty(); ++d) {
      next.clear();
      for (const int64_t c : frontier) {
        const int64_t x = c / (Y * Z), y = (c / Z) % Y, z = c % Z;
        for (const auto& s : step) {
          if (!in(x + s[0], y + s[1], z + s[2])) continue;
          const int64_t n = ((x + s[0]) * Y + y + s[1]) * Z + z + s[2];
          if (dist[n] >= 0) continue;
          dist[n] = (int8_t)d; next.push_back(n); seen.push_back(n);
        }
      }
      frontier.swap(next);
    }
    for (int64_t j = i + 1; j < N; ++j) {
      if (!surface[j] || dist[j] >= 0) continue;
      if (first != nullptr) {
        auto padded = [&](int64_t c) {
          return (int32_t)(((c / (Y * Z)) * (Y + 1) + (c / Z) % Y) * (Z + 1) + c % Z);
        };
        first[count] = padded(i); second[count] = padded(j);
      }
      ++count;
    }
    for (const int64_t c : seen) dist[c] = -1;
  }
  return count;
}

// Where each robot's runs of candidates with the same first voxel start, from its valid
// candidates (sorted by first voxel, as candidates() lists them): runs[b][c] for c in
// [0, cells] is the number of robot b's candidates whose first voxel is below c.
extern "C" void torchsoft_beam_candidate_runs(const int32_t* first, const int32_t* count,
                                              int64_t B, int64_t P, int64_t cells,
                                              int32_t* runs) {
  for (int64_t b = 0; b < B; ++b) {
    const int32_t* f = first + b * P;
    int32_t* r = runs + b * (cells + 1);
    int64_t p = 0;
    for (int64_t c = 0; c <= cells; ++c) {
      while (p < count[b] && f[p] < c) ++p;
      r[c] = (int32_t)p;
    }
  }
}

// candidates() for robots [b_lo, b_hi): given `counts`, their counts into counts[b]; else
// their pairs into rows b of first and second ([B][P], robot-major).
extern "C" void torchsoft_beam_candidates(const int64_t* dims, const uint8_t* present,
                                          int64_t b_lo, int64_t b_hi, int64_t depth,
                                          int64_t P, int64_t* counts, int32_t* first,
                                          int32_t* second) {
  for (int64_t b = b_lo; b < b_hi; ++b) {
    if (counts != nullptr) counts[b] = candidates(dims, present, b, depth, nullptr, nullptr);
    else if (P > 0) candidates(dims, present, b, depth, first + b * P, second + b * P);
  }
}
