// Part of Tile (native_step.cpp), included inside its body: the volumetric stress's voxel terms and the link rows (forces and moments).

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
