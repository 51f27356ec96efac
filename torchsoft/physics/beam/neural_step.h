// The closed-loop controller's network in the beam model's fused CPU kernel
// (native_step.cpp): the same float64 operations in the same order as the eager reference,
// torchsoft/control/neural.py (network_step, tanh_exact) laid out by
// torchsoft/physics/beam/neural.py (local_output, touch_sensor, due, update). Compiled
// with -ffp-contract=off, so every product and sum rounds as torch's do.
#pragma once
#include "../exact_math.h"
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace neural {

// One tile's networks: state [C][nb] (hidden units, outputs, touch) and [nb] (t_last), the
// fields [16][C][nb], [6][C][nb], [C][nb] and [nb], laid out as the tile's other rows.
struct Nets {
  std::vector<double> h1, h2, out, touch, last, syn, bonds, count, interval, local, energy;
  std::vector<uint8_t> held;    // floor_grip: in contact at the step's start (VX1)
  std::vector<double> x0, y0;   // and the horizontal place it keeps
};

// Robot lane b's update after the step that started at t (physics/beam/neural.update):
// touch from the voxel's new height z and its step's size factor, the mean of its bonded
// neighbours' outputs before this update, then the network; cells are [C][nb] rows,
// `stride` the cell strides of the +x, +y, +z neighbours.
template <typename T>
void update(Nets& n, int64_t b, int64_t nb, int64_t C, const int64_t stride[3],
            const std::vector<std::pair<int64_t, int64_t>>& cell_rows, const uint8_t* present,
            const T* z, const T* size, T half_L, bool floor, double t, double cpg) {
  const int64_t CN = C * nb;
  for (const auto& [e_lo, e_hi] : cell_rows)
    for (int64_t o = e_lo + b; o < e_hi; o += nb) {
      if (!present[o]) continue;
      double total = 0.0;
      for (int d = 0; d < 6; ++d) {  // towards +x, -x, +y, -y, +z, -z
        if (n.bonds[d * CN + o] == 0.0) continue;
        const int64_t s = stride[d / 2] * nb;
        total = total + n.bonds[d * CN + o] * n.out[d % 2 == 0 ? o + s : o - s];
      }
      const double c = n.count[o];
      n.local[o] = c > 0.0 ? total / c : 0.0;
    }
  for (const auto& [e_lo, e_hi] : cell_rows)
    for (int64_t o = e_lo + b; o < e_hi; o += nb) {
      if (!present[o]) continue;
      const T depth = half_L * size[o] - z[o];
      const double touch = floor && depth > (T)0 ? 1.0 : -1.0;
      const double* w = n.syn.data() + o;
      auto W = [&](int i) { return w[i * CN]; };
      const double h1 = n.h1[o], h2 = n.h2[o], out = n.out[o], local = n.local[o];
      double in1 = 1.0 * W(0), in2 = 1.0 * W(4);
      in1 = in1 + cpg * W(1);
      in2 = in2 + cpg * W(5);
      in1 = in1 + touch * W(2);
      in2 = in2 + touch * W(6);
      in1 = in1 + local * W(3);
      in2 = in2 + local * W(7);
      in1 = in1 + h2 * W(8);
      in2 = in2 + h1 * W(9);
      in1 = in1 + h1 * W(10);
      in2 = in2 + h2 * W(11);
      in1 = in1 + out * W(12);
      in2 = in2 + out * W(13);
      const double n1 = tanh_exact(in1), n2 = tanh_exact(in2);
      n.h1[o] = n1;
      n.h2[o] = n2;
      n.out[o] = tanh_exact(n1 * W(14) + n2 * W(15));
      n.touch[o] = touch;
    }
  n.last[b] = t;
}

// The neural simulator's floor (beam/neural.floor_grip): before the voxel update, which
// voxels penetrate their floor envelope and where they are; after it, those keep their
// horizontal place and lose their horizontal velocity. Every lane of every cell row.
template <typename T>
void grip_before(Nets& n, int64_t nb, int64_t C,
                 const std::vector<std::pair<int64_t, int64_t>>& cell_rows,
                 const uint8_t* present, const T* x, const T* size, T half_L) {
  const int64_t CN = C * nb;
  n.held.resize(CN); n.x0.resize(CN); n.y0.resize(CN);
  for (const auto& [e_lo, e_hi] : cell_rows)
    for (int64_t o = e_lo; o < e_hi; ++o) {
      n.held[o] = present[o] != 0 && half_L * size[o] - x[2 * CN + o] > (T)0;
      n.x0[o] = x[o];
      n.y0[o] = x[CN + o];
    }
}
template <typename T>
void grip_after(const Nets& n, int64_t nb, int64_t C,
                const std::vector<std::pair<int64_t, int64_t>>& cell_rows, T* x, T* v) {
  const int64_t CN = C * nb;
  for (const auto& [e_lo, e_hi] : cell_rows)
    for (int64_t o = e_lo; o < e_hi; ++o) {
      if (!n.held[o]) continue;
      x[o] = (T)n.x0[o]; x[CN + o] = (T)n.y0[o];
      v[o] = (T)0; v[CN + o] = (T)0;
    }
}

// Robot lane b after a settle step under VX1 (beam/neural.settle_equilibrium): stopped dead
// when its kinetic energy is decreasing; its energy after the step enters the history.
template <typename T>
void settle_equilibrium(Nets& n, int64_t b, int64_t nb, int64_t C,
                        const std::vector<std::pair<int64_t, int64_t>>& cell_rows, T* v, T* w,
                        double half_m, double half_i) {
  const int64_t CN = C * nb;
  double* h = n.energy.data();  // [6][nb], newest first
  const bool stop = (h[b] + h[nb + b]) + h[2 * nb + b] < (h[3 * nb + b] + h[4 * nb + b]) + h[5 * nb + b];
  double total = 0.0;
  bool first = true;
  for (const auto& [e_lo, e_hi] : cell_rows)
    for (int64_t o = e_lo + b; o < e_hi; o += nb) {
      if (stop)
        for (int c = 0; c < 3; ++c) v[c * CN + o] = w[c * CN + o] = (T)0;
      const double vx = v[o], vy = v[CN + o], vz = v[2 * CN + o];
      const double wx = w[o], wy = w[CN + o], wz = w[2 * CN + o];
      const double cell = half_m * ((vx * vx + vy * vy) + vz * vz)
                          + half_i * ((wx * wx + wy * wy) + wz * wz);
      total = first ? cell : total + cell;  // as cumsum: the first cell, then the others
      first = false;
    }
  for (int i = 5; i > 0; --i) h[i * nb + b] = h[(i - 1) * nb + b];
  h[b] = total;
}

}  // namespace neural
