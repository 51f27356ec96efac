// Part of Tile (native_step.cpp), included inside its body: the voxel update (floor contact and friction, translation, rotation).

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
