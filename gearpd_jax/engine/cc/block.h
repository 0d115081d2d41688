// A block of velocity-Verlet steps with the energy ledger (gearpd_jax.dem.integrate.step), and its
// dual-number pass (BlockJvp's core).
#pragma once

#include "walls.h"

namespace {

// K velocity-Verlet steps with the energy ledger of one member: gearpd_jax.dem.integrate.step, K
// times. Forces (n, 21) per particle: [f_el, f_nd, f_t, tq_t, tq_roll, f_body, tq_body]. Every
// array is updated in place. S = T for the block, Dual<T, K> for its tangents (BlockJvp).
template <typename S>
void block_steps(int64_t n, int64_t np, int64_t nk, S* pos, S* vel, S* w, S* F_out, S* xi,
                 bool* touch, S* path, S* wxi, bool* wtouch, S* sc, int32_t* cnt, const S* r,
                 const S* m, const S* in, const S* occ, const int32_t* ii, const S* par,
                 const S* kin, int32_t law, int32_t rolling, double eps_ov, double eps_fr,
                 int32_t coulomb, int32_t frame, int32_t carrier, int32_t weighted) {
  // The steps keep the forces in rows of kRow >= 21 values, 64-byte aligned: the scatter's wide
  // loads and stores of a row then never straddle cache lines, and the loads of a row written by
  // the previous contact are served from the store buffer (21-value rows at 8-byte alignment made
  // the pair scatter the slowest part of a step).
  constexpr int64_t kRow = 24;
  std::vector<S> fbuf(2 * n * kRow + 64);
  S* F0 = fbuf.data();
  if constexpr (std::is_floating_point_v<S>)  // (a dual number's size need not divide 64)
    while (reinterpret_cast<uintptr_t>(F0) % 64) ++F0;
  S* F1 = F0 + n * kRow;
  for (int64_t i = 0; i < n; ++i) std::copy_n(F_out + kForceCols * i, kForceCols, F0 + kRow * i);
  const S dt = par[kDt], half_dt = S(0.5) * par[kDt];
  const S g0 = par[kGravity], pitch = par[kPitch], angle = par[kAngle];
  Law<S> L{law, rolling != 0, S(eps_ov), S(eps_fr), par[kBeta], par[kMu], par[kMuRoll], dt,
         active_cut<S>(eps_ov), sat_m0(S(eps_fr)), coulomb == kCoulomb_liggghts};
  std::vector<S> dx(n * 6);          // displacements and rotations of the step
  std::vector<S> inv(2 * n);         // 1/m, 1/I
  SlotCache cache;                   // the pair list is fixed for the block's steps
  for (int64_t i = 0; i < n; ++i) {
    inv[2 * i] = S(1) / m[i];
    inv[2 * i + 1] = S(1) / in[i];
  }

  for (int64_t i = 0; i < n; ++i)  // the contacts of step 0 are summed into F1
    for (int q = 0; q < kContactCols; ++q) F1[kRow * i + q] = S(0);

  for (int64_t k = 0; k < nk; ++k) {
    // 1-2. kick and drift
    for (int64_t i = 0; i < n; ++i) {
      const S* f = F0 + kRow * i;
      const S im = inv[2 * i], ii_ = inv[2 * i + 1];
      for (int c = 0; c < 3; ++c) {
        S force = f[c] + f[3 + c] + f[6 + c] + f[15 + c];
        S torque = f[9 + c] + f[12 + c] + f[18 + c];
        vel[3 * i + c] += half_dt * force * im;
        w[3 * i + c] += half_dt * torque * ii_;
        dx[6 * i + c] = dt * vel[3 * i + c];
        dx[6 * i + 3 + c] = dt * w[3 * i + c];
        pos[3 * i + c] += dx[6 * i + c];
      }
      path[i] += norm(load(vel + 3 * i)) * dt;
    }
    sc[sT] += dt;
    const S zdot_half = sc[sZdot] + half_dt * sc[sZddot];
    const S z_new = sc[sZ] + dt * zdot_half;

    // 3. forces at the new instant
    Sums<S> s = eval_contacts<S>(n, np, pos, vel, w, r, m, in, occ, ii, ii + np, xi, touch,
                                 wxi, wtouch, par, L, F1, kRow, &cache, true);
    const S theta = kin[6 * k], omega = kin[6 * k + 1], alpha = kin[6 * k + 2];
    const V3<S> acc{kin[6 * k + 3], kin[6 * k + 4], kin[6 * k + 5]};
    const S base = acc.y + pitch * alpha;
    S a_c;
    V3<S> hole = acc;
    if (carrier) {
      a_c = (s.f_p - par[kCarK] * z_new - par[kCarC] * zdot_half) / par[kCarM];
      hole.y += a_c - base;
    } else {
      a_c = base;
    }
    const S w2 = omega * omega;
    const S sph = sin(theta + angle), cph = cos(theta + angle);
    // 4. body forces, kick and the ledger (trapezoidal works of each force category over the
    // step), one pass over the particles; the old forces' contact columns are then zeroed, as
    // the next step's contacts are summed into that buffer.
    S w_nd = 0, w_t = 0, w_roll = 0, w_body = 0;
    for (int64_t i = 0; i < n; ++i) {
      const S rx = pos[3 * i] + pitch, ry = pos[3 * i + 1];
      S ax, ay;
      if (frame == kFrame_full) {
        ax = -g0 * sph + w2 * rx + alpha * ry + S(2) * omega * vel[3 * i + 1];
        ay = -g0 * cph + w2 * ry - alpha * rx - S(2) * omega * vel[3 * i];
      } else {
        ax = w2 * rx;
        ay = -g0 + w2 * ry;
      }
      S* c = F1 + kRow * i;
      c[15] = m[i] * (ax - hole.x);
      c[16] = m[i] * (ay - hole.y);
      c[17] = m[i] * (S(0) - hole.z);
      c[18] = 0;
      c[19] = 0;
      c[20] = frame == kFrame_full ? in[i] * (-alpha) : S(0);
      const S im = inv[2 * i], ii_ = inv[2 * i + 1];
      for (int q = 0; q < 3; ++q) {
        vel[3 * i + q] += half_dt * (c[q] + c[3 + q] + c[6 + q] + c[15 + q]) * im;
        w[3 * i + q] += half_dt * (c[9 + q] + c[12 + q] + c[18 + q]) * ii_;
      }
      S* a = F0 + kRow * i;
      const S* d = dx.data() + 6 * i;
      S nd = 0, t = 0, roll = 0, body = 0;
      for (int q = 0; q < 3; ++q) {
        nd += (a[3 + q] + c[3 + q]) * d[q];
        t += (a[6 + q] + c[6 + q]) * d[q] + (a[9 + q] + c[9 + q]) * d[3 + q];
        roll += (a[12 + q] + c[12 + q]) * d[3 + q];
        body += (a[15 + q] + c[15 + q]) * d[q] + (a[18 + q] + c[18 + q]) * d[3 + q];
      }
      for (int q = 0; q < kContactCols; ++q) a[q] = S(0);
      const S wt = weighted ? occ[i] : S(1);
      w_nd += wt * nd;
      w_t += wt * t;
      w_roll += wt * roll;
      w_body += wt * body;
    }
    if (carrier) {
      sc[sZddot] = a_c - base;
      sc[sZdot] = zdot_half + half_dt * sc[sZddot];
      sc[sZ] = z_new;
    } else {
      sc[sZddot] = 0;
      sc[sZdot] = zdot_half;
    }
    sc[sDn] -= S(0.5) * w_nd;
    sc[sDt] -= S(0.5) * w_t + (s.u_t - sc[sUt]);
    sc[sDr] -= S(0.5) * w_roll;
    sc[sWbody] += S(0.5) * w_body;
    cnt[0] += s.new_pp;
    cnt[1] += s.new_pw;
    sc[sA2] += a_c * a_c * dt;
    sc[sMaxOv] = std::max(sc[sMaxOv], s.max_ov);
    sc[sUn] = s.u_n;
    sc[sUt] = s.u_t;
    std::swap(F0, F1);
  }
  for (int64_t i = 0; i < n; ++i) std::copy_n(F0 + kRow * i, kForceCols, F_out + kForceCols * i);
}

template <typename T>
struct JvpIo {  // one member's buffers; tan[q] / dout[q] point at direction k0 of member b
  int64_t n, np, nk;
  const T* prim[14];
  const T* tan[14];
  int64_t tstride[14];  // elements between consecutive directions of a tangent
  T* pout[8];           // primal floating outputs (null: not written by this group)
  T* dout[8];
  int64_t dstride[8];
  const bool *touch_in, *wtouch_in;
  const int32_t *cnt_in, *idx;
  bool *touch_out, *wtouch_out;
  int32_t* cnt_out;
};

template <typename T, int K>
void jvp_member(const JvpIo<T>& io, int32_t law, int32_t rolling, double eps_ov, double eps_fr,
                int32_t coulomb, int32_t frame, int32_t carrier, int32_t weighted) {
  using D = Dual<T, K>;
  const int64_t n = io.n, np = io.np, nk = io.nk;
  const int64_t per[14] = {n * 3, n * 3, n * 3, n * kForceCols, n, n, n, n, np * 3, n, n * 9, kNScal,
                           kNBlockPar, nk * 6};
  std::vector<D> a[14];
  for (int q = 0; q < 14; ++q) {
    a[q].resize(per[q]);
    for (int64_t e = 0; e < per[q]; ++e)
      a[q][e] = D::make(io.prim[q][e], [&](int k) { return io.tan[q][k * io.tstride[q] + e]; });
  }
  std::vector<char> touch(np), wtouch(n * 3);
  std::copy_n(io.touch_in, np, reinterpret_cast<bool*>(touch.data()));
  std::copy_n(io.wtouch_in, n * 3, reinterpret_cast<bool*>(wtouch.data()));
  int32_t cnt[2] = {io.cnt_in[0], io.cnt_in[1]};
  block_steps<D>(n, np, nk, a[0].data(), a[1].data(), a[2].data(), a[3].data(), a[8].data(),
                 reinterpret_cast<bool*>(touch.data()), a[9].data(), a[10].data(),
                 reinterpret_cast<bool*>(wtouch.data()), a[11].data(), cnt, a[4].data(),
                 a[5].data(), a[6].data(), a[7].data(), io.idx, a[12].data(), a[13].data(), law,
                 rolling, eps_ov, eps_fr, coulomb, frame, carrier, weighted);
  for (int o = 0; o < 8; ++o) {
    const std::vector<D>& x = a[kJvpOuts[o]];
    if (io.pout[o])
      for (size_t e = 0; e < x.size(); ++e) io.pout[o][e] = x[e].val();
    for (int k = 0; k < K; ++k)
      for (size_t e = 0; e < x.size(); ++e) io.dout[o][k * io.dstride[o] + e] = x[e].der(k);
  }
  if (io.touch_out) {
    std::copy_n(reinterpret_cast<bool*>(touch.data()), np, io.touch_out);
    std::copy_n(reinterpret_cast<bool*>(wtouch.data()), n * 3, io.wtouch_out);
    io.cnt_out[0] = cnt[0];
    io.cnt_out[1] = cnt[1];
  }
}

}  // namespace
