// Part of Tile (native_step.cpp), included inside its body: the voxel update (floor contact and friction, translation, rotation).

  // The voxel update: the translations (with the floor), then the rotations.
  // FRICTION: kFrictionNone (no floor), kFrictionVX1, kFrictionVX2 or kFrictionStickSlip
  // (preset.floor_friction); GROUND: kFloorOwn (the flat floor's own code, step.translate
  // and translate_vx1) or the world translate_ground runs on (kGround*, ground.h);
  // ROT1: the first-order rotation (preset.rotation)
  template <bool COLL, int FRICTION, int GROUND, bool ROT1>
  void voxels() {
    translations<COLL, FRICTION, GROUND>();
    rotations<ROT1>();
  }

  // The translational update, one vector loop across the tile's robots per cell of the
  // grid (the padding cells never move); with self-collision it also tracks the box that
  // bounds each robot's voxel displacements since its near list was built (stale_near).
  template <bool COLL, int FRICTION, int GROUND>
  void translations() {
    constexpr bool FLOOR = FRICTION != kFrictionNone, VX1 = FRICTION == kFrictionVX1;
    // step.translate_ground: contact and friction along the ground's normal; on steps and
    // rough ground each row's depths and normals are computed first (into `stage`), on
    // the flat ground and the slope (constant normals) where they are used
    constexpr bool ON_GROUND = FLOOR && GROUND != kFloorOwn;
    constexpr bool ROW_GROUND = ON_GROUND && (GROUND == kGroundSteps || GROUND == kGroundRough);
    const World<T>& world = a.world;
    const int64_t CN = C * nb;
    const T m = a.m, halfL = (T)(0.5 * (double)a.L),
            halfm = (T)(0.5 * (double)a.m), tiny = (T)1e-30;
    const T gx = a.gx * m, gy = a.gy * m, gz = a.gz * m, mu_s = a.mu_s, mu_d = a.mu_d;
    // Along a row, element r = k nb + b: hr[r] is robot b's step (hm[r] that over m),
    // lo/hi[c][r] the box bounds of the row's voxels at lane b (reduced over k after the
    // loop).
    const int64_t RL = a.d.Z * nb;
    const T* __restrict hr = clock_row.data();
    const T* __restrict hm = hr + 4 * RL;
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
      // the ground's depth and normal at voxel e (on steps and rough ground: this row's)
      T *__restrict gd = stage.data(), *__restrict gnx = gd + RL, *__restrict gny = gnx + RL,
        *__restrict gnz = gny + RL;
      if (ROW_GROUND) {
#pragma omp simd
        for (int64_t e = 0; e < RL; ++e)
          ground::contact<GROUND>(world, x0[e], x1[e], x2[e], halfL * sz[e], gd[e], gnx[e],
                                  gny[e], gnz[e]);
      }
      auto at_ground = [&](const int64_t e, T& depth, T& nx, T& ny, T& nz)
                           __attribute__((always_inline)) {
        if (ROW_GROUND) {
          depth = gd[e]; nx = gnx[e]; ny = gny[e]; nz = gnz[e];
        } else {
          ground::contact<GROUND>(world, x0[e], x1[e], x2[e], halfL * sz[e], depth, nx, ny, nz);
        }
      };
      // whether voxel e touches the floor (VX1: strictly below half its size; VX2 and
      // stick-slip: at it)
      auto touches = [&](const int64_t e) __attribute__((always_inline)) {
        T depth;
        if (ON_GROUND) {
          T nx, ny, nz;
          at_ground(e, depth, nx, ny, nz);
        } else {
          depth = halfL * sz[e] - x2[e];
        }
        return (VX1 ? depth > (T)0 : depth >= (T)0) & (pr[e] != (T)0);
      };
      // CONTACT false: the voxel cannot touch the floor, whose terms then fold away (no sqrt
      // nor div; the same values, bit for bit, as the full update gives a voxel that does
      // not touch; on the ground, up to the sign of a zero)
      auto update = [&](const int64_t e, auto contact) __attribute__((always_inline)) {
          constexpr bool CONTACT = decltype(contact)::value;
          T fx = f0[e], fy = f1[e], fz = f2[e];
          f0[e] = f1[e] = f2[e] = (T)0;  // for the next step's links and contacts
          fx = (fx + gx) - gcv[e] * v0[e];
          fy = (fy + gy) - gcv[e] * v1[e];
          fz = (fz + gz) - gcv[e] * v2[e];
          const T sdt = hr[e] * mv[e];
          T vx = v0[e], vy = v1[e], vz = v2[e];
          if (ON_GROUND) {
            T depth, nx, ny, nz;
            at_ground(e, depth, nx, ny, nz);
            const bool touching =
                CONTACT && ((VX1 ? depth > (T)0 : depth >= (T)0) & (pr[e] != (T)0));
            st[e] = translate_ground<FRICTION, CONTACT>(
                        touching, st[e] != (T)0, fkv[e] * depth, fcv[e], nx, ny, nz, hr[e],
                        mv[e] * hm[e], sdt, fx, fy, fz, vx, vy, vz)
                        ? (T)1 : (T)0;
          } else if (FLOOR && VX1) {  // step.translate_vx1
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
  }

  // step.translate_ground for one voxel: the contact's push along the ground's normal n
  // (normal: k depth), then the friction rule in the tangent plane on the tangential force
  // F_t and velocity v_t; updates the velocity (dt: the robot's step, ax: dt movable / m,
  // sdt: dt movable) and returns the static-friction latch. CONTACT false: no voxel of the
  // vector touches, and the rule's terms are left out (the same values up to the sign of
  // a zero: push and friction are zero).
  template <int FRICTION, bool CONTACT>
  __attribute__((always_inline)) inline bool translate_ground(
      const bool touching, const bool was_static, const T normal, const T c, const T nx,
      const T ny, const T nz, const T dt, const T ax, const T sdt, T fx, T fy, T fz, T& vx,
      T& vy, T& vz) const {
    const T m = a.m, halfm = (T)(0.5 * (double)a.m), tiny = (T)1e-30;
    const T mu_s = a.mu_s, mu_d = a.mu_d;
    const T vn = (vx * nx + vy * ny) + vz * nz;
    const T load = -((fx * nx + fy * ny) + fz * nz);  // what presses the voxel in
    if (CONTACT) {
      const T push = touching ? normal - c * vn : (T)0;
      fx = fx + push * nx; fy = fy + push * ny; fz = fz + push * nz;
    }
    const T fn = (fx * nx + fy * ny) + fz * nz;
    T tx = fx - fn * nx, ty = fy - fn * ny, tz = fz - fn * nz;  // F_t
    T ux = vx - vn * nx, uy = vy - vn * ny, uz = vz - vn * nz;  // v_t
    const T vn1 = vn + ax * fn;
    if (!CONTACT) {
      if (FRICTION == kFrictionVX1) {
        vx = (vn1 * nx + ux) + ax * tx; vy = (vn1 * ny + uy) + ax * ty;
        vz = (vn1 * nz + uz) + ax * tz;
      } else {
        vx = vn1 * nx + (ux + ax * tx); vy = vn1 * ny + (uy + ax * ty);
        vz = vn1 * nz + (uz + ax * tz);
      }
      return false;
    }
    if (FRICTION != kFrictionVX1) {  // held at the last step: its v_t is 0, not the rounding
      const bool rest = was_static & touching;  // of the projection onto a tilted plane
      ux = rest ? (T)0 : ux; uy = rest ? (T)0 : uy; uz = rest ? (T)0 : uz;
    }
    const T ft2 = (tx * tx + ty * ty) + tz * tz, vt2 = (ux * ux + uy * uy) + uz * uz;
    const T speed = std::sqrt(vt2);
    if (FRICTION == kFrictionVX1) {  // translate_vx1 in the tangent plane
      const bool at_rest = vt2 == (T)0;
      const T lim = mu_s * normal;
      const bool held = touching & at_rest & (ft2 < lim * lim);
      const T drag = mu_d * normal;
      const bool stops = touching & !at_rest & !(drag * dt < m * speed);
      const bool sliding = touching & !at_rest & !stops;
      const T kin = sliding ? drag / (speed > tiny ? speed : tiny) : (T)0;
      const bool stat_now = held | stops;
      const T keep = stat_now ? (T)0 : (T)1;
      tx = (tx - kin * ux) * keep; ty = (ty - kin * uy) * keep; tz = (tz - kin * uz) * keep;
      ux = ux * keep; uy = uy * keep; uz = uz * keep;
      vx = (vn1 * nx + ux) + ax * tx; vy = (vn1 * ny + uy) + ax * ty;
      vz = (vn1 * nz + uz) + ax * tz;
      return stat_now;
    }
    T wx, wy, wz;
    bool stat_now;
    if (FRICTION == kFrictionVX2) {  // translate in the tangent plane
      const T lim = mu_s * normal;
      const bool breaks = ft2 > lim * lim;
      const bool held = was_static & touching;
      const bool sliding = touching & !held;
      const T kin = (sliding & (speed > (T)0)) ? mu_d * normal / (speed > tiny ? speed : tiny)
                                               : (T)0;
      const T rx = -kin * ux, ry = -kin * uy, rz = -kin * uz;
      tx = tx + rx; ty = ty + ry; tz = tz + rz;
      wx = ux + ax * tx; wy = uy + ax * ty; wz = uz + ax * tz;  // v_t after the step
      const T work = ((rx * wx + ry * wy) + rz * wz) * sdt;
      const bool stops = halfm * ((wx * wx + wy * wy) + wz * wz) + work <= (T)0;
      stat_now = touching & ((held & !breaks) | stops);
    } else {  // stick-slip: N is the larger of k depth and the load
      const T bearing = ground::maximum(normal, load);
      const T lim = mu_s * bearing;
      const bool fits = ft2 <= lim * lim;
      const bool stuck = touching & fits & ((was_static & touching) | (vt2 == (T)0));
      const bool sliding = touching & !stuck;
      const T pull = std::sqrt(ft2);
      const bool moving = speed > (T)0;
      T along = moving ? speed : pull;
      along = along > tiny ? along : tiny;
      const T kin = (sliding & (moving | (pull > (T)0))) ? mu_d * bearing / along : (T)0;
      const T rx = -kin * (moving ? ux : tx), ry = -kin * (moving ? uy : ty),
              rz = -kin * (moving ? uz : tz);
      wx = ux + ax * (tx + rx); wy = uy + ax * (ty + ry); wz = uz + ax * (tz + rz);
      const bool reverses = sliding & moving & (((wx * ux + wy * uy) + wz * uz) <= (T)0);
      stat_now = stuck | (reverses & fits);
    }
    const T keep = stat_now ? (T)0 : (T)1;
    vx = vn1 * nx + wx * keep; vy = vn1 * ny + wy * keep; vz = vn1 * nz + wz * keep;
    return stat_now;
  }

  // The rotational update: w += dt movable / I (M - c_rot w); q <- normalize(quat(w dt) q)
  template <bool ROT1>
  void rotations() {
    const int64_t CN = C * nb, RL = a.d.Z * nb;
    const T spin_decay = a.spin_decay, tiny = (T)1e-30;
    const T *__restrict hr = clock_row.data(), *__restrict hI = hr + 5 * RL;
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
