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
//
// Files: ../exact_math.h (series, pow_neg, tanh), geometry.h (quaternions and rotations),
// neural_step.h (the closed-loop controller), and the step's stages, parts of Tile:
// tile_near_lists.inc, tile_links.inc, tile_contacts.inc, tile_voxels.inc. This file holds
// the tile (its buffers, copies in and out, the step loop) and the entry points.
#include "../exact_math.h"
#include "../robot_clock.h"
#include "geometry.h"
#include "ground.h"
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
  // the ground: kFloorOwn or 1 + the world's kind (ground.h), and its parameters
  int ground;
  World<T> world;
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
constexpr int kFrictionNone = 0, kFrictionVX1 = 1, kFrictionVX2 = 2, kFrictionStickSlip = 3,
              kFrictions = 4;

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

  // The step's stages, a file each, included here inside Tile: the near lists' upkeep, the
  // link rows (with the volumetric stress's voxel terms), the contacts, the voxel update.
#include "tile_near_lists.inc"
#include "tile_links.inc"
#include "tile_contacts.inc"
#include "tile_voxels.inc"

  // The stages' variants, chosen by the preset's behaviours once a call (not a ladder of
  // branches): a link row by its axial law and direction, the voxel update by collision,
  // floor friction and rotation.
  using LinkRow = void (Tile::*)(int64_t, int64_t, int64_t, int64_t, int64_t);
  template <bool VOL, bool STRAIN_L>
  static constexpr LinkRow kRows[3] = {&Tile::template links_row<0, VOL, STRAIN_L>,
                                       &Tile::template links_row<1, VOL, STRAIN_L>,
                                       &Tile::template links_row<2, VOL, STRAIN_L>};
  // (Without a floor the ground is not read: one variant. Stick-slip friction has no code of
  // the flat floor's own: kFloorOwn runs it on the flat ground.)
  using VoxelUpdate = void (Tile::*)();
  template <bool COLL, int FRICTION, int GROUND,
            int G = FRICTION == kFrictionNone ? kFloorOwn
                    : FRICTION == kFrictionStickSlip && GROUND == kFloorOwn ? kGroundFlat
                                                                             : GROUND>
  static constexpr VoxelUpdate kUpdates[2] = {&Tile::template voxels<COLL, FRICTION, G, false>,
                                              &Tile::template voxels<COLL, FRICTION, G, true>};
  template <bool COLL, int FRICTION>
  static constexpr const VoxelUpdate* kOnGrounds[kGrounds] = {
      kUpdates<COLL, FRICTION, kFloorOwn>, kUpdates<COLL, FRICTION, kGroundFlat>,
      kUpdates<COLL, FRICTION, kGroundSlope>, kUpdates<COLL, FRICTION, kGroundSteps>,
      kUpdates<COLL, FRICTION, kGroundRough>};

  void run(int64_t k0, int64_t nsteps) {
    // [volumetric stress, strain over L, strain over the rest length][direction]
    static constexpr const LinkRow* kLinkRows[3] = {kRows<true, false>, kRows<false, true>,
                                                   kRows<false, false>};
    // [collision][friction][ground][first-order rotation]
    static constexpr const VoxelUpdate* const* kVoxels[2][kFrictions] = {
        {kOnGrounds<false, kFrictionNone>, kOnGrounds<false, kFrictionVX1>,
         kOnGrounds<false, kFrictionVX2>, kOnGrounds<false, kFrictionStickSlip>},
        {kOnGrounds<true, kFrictionNone>, kOnGrounds<true, kFrictionVX1>,
         kOnGrounds<true, kFrictionVX2>, kOnGrounds<true, kFrictionStickSlip>}};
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
      (this->*kVoxels[collide][a.floor ? a.friction : kFrictionNone][a.ground]
                     [a.first_order_rotation])();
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
  F(int64_t, ground) F(double, slope_sin) F(double, slope_cos) F(double, rise)            \
  F(double, run) F(double, start) F(double, far) F(double, bump_top) F(double, cell_inv)  \
  F(int64_t, cell_seed)                                                                   \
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
  a.ground = (int)p.ground;
  a.world = World<T>{(T)p.slope_sin, (T)p.slope_cos, (T)p.rise, (T)p.run, (T)p.start,
                     (T)p.far, (T)p.bump_top, (T)p.cell_inv, (uint32_t)p.cell_seed};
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
