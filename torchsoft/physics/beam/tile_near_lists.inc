// Part of Tile (native_step.cpp), included inside its body: the self-collision near lists (their upkeep, rebuild and staleness test).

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
