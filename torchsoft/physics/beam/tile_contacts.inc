// Part of Tile (native_step.cpp), included inside its body: the self-collision contact forces.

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
