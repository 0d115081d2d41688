// Particle-wall contacts (mantle, bottom, top), and all contacts of one member at one instant.
#pragma once

#include "pairs.h"

namespace {

// The wall contacts (mantle, bottom plate, top plate; R* = R_i, m* = m_i) for plain float
// types, in lanes like the pairs: slot q = 3 i + k of particle i and wall k. Sums in the order of
// the scalar loop (particle by particle, walls in order).
template <int LAW, bool SOV, bool SFR, bool ROLL, typename T>
void wall_contacts_lanes(int64_t n, const T* pos, const T* vel, const T* w, const T* r,
                         const T* m, const T* in, const T* occ, T* wxi, bool* wtouch, const T* par,
                         const Law<T>& L, T* F, int64_t stride, Sums<T>& s, T& f_wall_y,
                         SlotCache& cache) {
  const T cav_r = par[kCavR], half_depth = T(0.5) * par[kCavDepth];
  cache.wact.resize(3 * n + kLanes);
  int32_t* const act = cache.wact.data();
  uint8_t* const hist = cache.whist.data();
  const T cut = L.cut;
  int64_t na = 0;
  constexpr int kChunk = 64;
  for (int64_t b = 0; b < n; b += kChunk) {
    const int cnt = int(std::min<int64_t>(kChunk, n - b));
    alignas(64) T dl[3 * kChunk];  // slot order: particle b + l, wall k at 3 l + k
    for (int l = 0; l < cnt; ++l) {
      const int64_t i = b + l;
      const T x = pos[3 * i], y = pos[3 * i + 1], z = pos[3 * i + 2], ri = r[i];
      const T rho2 = x * x + y * y;
      dl[3 * l] = ri + (rho2 > 0 ? sqrt(rho2) : T(0)) - cav_r;
      dl[3 * l + 1] = ri - (z + half_depth);
      dl[3 * l + 2] = ri - (half_depth - z);
    }
    const int32_t q0 = int32_t(3 * b);
    na = keep_active(3 * cnt, dl, cut, [&](int l) { return q0 + l; }, act, na, hist, wxi, wtouch);
  }
  const T Epw = par[kEpw], Gpw = par[kGpw], Ktpw = par[kKtpw];
  T u_n = s.u_n, u_t = s.u_t, max_ov = s.max_ov, fy = f_wall_y;  // locals (see the pair loop)
  int32_t new_pw = s.new_pw;
  for (int64_t b = 0; b < na; b += kLanes) {
    const int cnt = int(std::min<int64_t>(kLanes, na - b));
    alignas(64) T in_[16][kLanes];
    for (int l = 0; l < kLanes; ++l) {
      const int64_t q = act[b + std::min(l, cnt - 1)], i = q / 3;
      for (int c = 0; c < 3; ++c) {
        in_[c][l] = pos[3 * i + c];
        in_[3 + c][l] = vel[3 * i + c];
        in_[6 + c][l] = w[3 * i + c];
        in_[9 + c][l] = wxi[3 * q + c];
      }
      in_[12][l] = r[i];
      in_[13][l] = m[i];
      in_[14][l] = in[i];
      in_[15][l] = T(q - 3 * i);
    }
    alignas(64) T out[22][kLanes];
    for (int l = 0; l < kLanes; ++l) {
      const T x = in_[0][l], y = in_[1][l], z = in_[2][l], ri = in_[12][l], wall = in_[15][l];
      const T rho2 = x * x + y * y;
      const T rho = rho2 > 0 ? sqrt(rho2) : T(0);
      const T inv_rho = rho > 0 ? T(-1) / rho : T(0);
      const bool mantle = wall == T(0), bottom = wall == T(1);
      const V3<T> nk{mantle ? (rho > 0 ? inv_rho * x : T(-1)) : T(0),
                     mantle ? inv_rho * y : T(0),
                     mantle ? T(0) : (bottom ? T(1) : T(-1))};
      const T delta = mantle ? ri + rho - cav_r : (bottom ? ri - (z + half_depth) : ri - (half_depth - z));
      const T lw = ri - T(0.5) * std::max(delta, T(0));
      const V3<T> wi{in_[6][l], in_[7][l], in_[8][l]};
      const V3<T> vw = V3<T>{in_[3][l], in_[4][l], in_[5][l]} + cross(wi, (-lw) * nk);
      Props<T> p{ri, in_[13][l], in_[14][l], Epw, Gpw, Ktpw};
      Out<T> o = contact_k<LAW, SOV, SFR, ROLL>(L, p, delta, nk, vw, wi,
                                                 V3<T>{in_[9][l], in_[10][l], in_[11][l]});
      const V3<T> tq = (-lw) * cross(nk, o.f_t);
      put_lane(out, l, o, tq);
    }
    for (int l = 0; l < cnt; ++l) {
      const int64_t q = act[b + l], i = q / 3;
      auto v3 = [&](int c) { return V3<T>{out[3 * c][l], out[3 * c + 1][l], out[3 * c + 2][l]}; };
      const V3<T> f_el = v3(0), f_nd = v3(1), f_t = v3(2);
      store(wxi + 3 * q, v3(5));
      const bool was = wtouch[q], touching = out[21][l] != 0;
      wtouch[q] = touching;
      T* Fi = F + stride * i;
      add(Fi + 0, f_el);
      add(Fi + 3, f_nd);
      add(Fi + 6, f_t);
      add(Fi + 9, v3(3));
      if constexpr (ROLL) add(Fi + 12, v3(4));
      const T wocc = occ[i];
      fy += wocc * (f_el.y + f_nd.y + f_t.y);
      new_pw += (touching && !was && wocc > 0);
      u_n += wocc * out[18][l];
      u_t += wocc * out[19][l];
      if (wocc > 0) max_ov = std::max(max_ov, out[20][l]);
    }
  }
  s.u_n = u_n;
  s.u_t = u_t;
  s.max_ov = max_ov;
  s.new_pw = new_pw;
  f_wall_y = fy;
}

// All contacts of one member at one instant. F (n, 15) receives per particle
// [f_el, f_nd, f_t, tq_t, tq_roll]; histories and touching flags are updated in place (each
// slot is read before it is written, by its own contact only).
template <typename T>
Sums<T> eval_contacts(int64_t n, int64_t np, const T* pos, const T* vel, const T* w, const T* r,
                      const T* m, const T* in, const T* occ, const int32_t* ii, const int32_t* jj,
                      T* xi, bool* touch, T* wxi, bool* wtouch, const T* par, const Law<T>& L,
                      T* F, int64_t stride = kContactCols, SlotCache* cache = nullptr,
                      bool zeroed = false) {
  // one contiguous fill, unless the caller zeroed the contact columns (the block overwrites the
  // body-force columns 15-20 afterwards)
  if (!zeroed) std::fill(F, F + stride * n, T(0));
  Sums<T> s{0, 0, 0, 0, 0, 0};
  T f_wall_y = 0;
  SlotCache once;  // a single evaluation (Contacts) stores every slot
  SlotCache& c = cache ? *cache : once;

  // -- particle pairs (half list, padding j = n) --
  if constexpr (std::is_floating_point_v<T>) {
    with_law(L, [&]<int LAW, bool SOV, bool SFR, bool ROLL>() {
      pair_contacts_lanes<LAW, SOV, SFR, ROLL>(n, np, pos, vel, w, r, m, in, occ, ii, jj, xi, touch,
                                               par, L, F, stride, s, c);
    });
  } else {
    pair_contacts_scalar(n, np, pos, vel, w, r, m, in, occ, ii, jj, xi, touch, par, L, F, stride, s, c);
  }

  // -- walls: mantle, bottom plate, top plate; R* = R_i, m* = m_i --
  if (!c.primed) c.whist.assign(3 * n, 1);
  if constexpr (std::is_floating_point_v<T>) {
    with_law(L, [&]<int LAW, bool SOV, bool SFR, bool ROLL>() {
      wall_contacts_lanes<LAW, SOV, SFR, ROLL>(n, pos, vel, w, r, m, in, occ, wxi, wtouch, par, L,
                                               F, stride, s, f_wall_y, c);
    });
    s.f_p = -f_wall_y;
    c.primed = true;
    return s;
  }
  const T cav_r = par[kCavR], half_depth = T(0.5) * par[kCavDepth];
  const auto cut_v = value_of(L.cut), cav_v = value_of(cav_r), hd_v = value_of(half_depth);
  for (int64_t i = 0; i < n; ++i) {
    {  // the walls' tests on the primal values first, with a margin (they decide what is skipped)
      const auto xv = value_of(pos[3 * i]), yv = value_of(pos[3 * i + 1]), zv = value_of(pos[3 * i + 2]);
      const auto rv = value_of(r[i]), rho2 = xv * xv + yv * yv, margin = decltype(rv)(1e-6) * rv;
      const auto rho = rho2 > 0 ? std::sqrt(rho2) : decltype(rho2)(0);
      if (rv + rho - cav_v + margin <= cut_v && rv - (zv + hd_v) + margin <= cut_v &&
          rv - (hd_v - zv) + margin <= cut_v) {  // none active
        for (int k = 0; k < 3; ++k) retire(c.whist[3 * i + k], wxi + 9 * i + 3 * k, wtouch[3 * i + k]);
        continue;
      }
    }
    V3<T> x = load(pos + 3 * i), v = load(vel + 3 * i), wi = load(w + 3 * i);
    T ri = r[i];
    V3<T> rho_vec{x.x, x.y, 0};
    T rho = norm(rho_vec);
    V3<T> n_m = rho > 0 ? (T(-1) / rho) * rho_vec : V3<T>{-1, 0, 0};
    const T deltas[3] = {ri + rho - cav_r, ri - (x.z + half_depth), ri - (half_depth - x.z)};
    const V3<T> normals[3] = {n_m, {0, 0, 1}, {0, 0, -1}};
    Props<T> p{ri, m[i], in[i], par[kEpw], par[kGpw], par[kKtpw]};
    T* Fi = F + stride * i;
    T wocc = occ[i];
    for (int k = 0; k < 3; ++k) {
      if (!(deltas[k] > L.cut)) {  // not active (see the pair loop)
        retire(c.whist[3 * i + k], wxi + 9 * i + 3 * k, wtouch[3 * i + k]);
        continue;
      }
      c.whist[3 * i + k] = 1;
      T lw = ri - T(0.5) * std::max(deltas[k], T(0));
      V3<T> nk = normals[k];
      V3<T> vw = v + cross(wi, (-lw) * nk);
      Out<T> o = contact(L, p, deltas[k], nk, vw, wi, load(wxi + 9 * i + 3 * k));
      store(wxi + 9 * i + 3 * k, o.xi);
      const bool was = wtouch[3 * i + k];
      wtouch[3 * i + k] = o.touching;
      add(Fi + 0, o.f_el);
      add(Fi + 3, o.f_nd);
      add(Fi + 6, o.f_t);
      add(Fi + 9, (-lw) * cross(nk, o.f_t));
      add(Fi + 12, o.tq_roll);
      f_wall_y += wocc * (o.f_el.y + o.f_nd.y + o.f_t.y);
      if (o.touching && !was && wocc > 0) ++s.new_pw;
      s.u_n += wocc * o.u_n;
      s.u_t += wocc * o.u_t;
      if (wocc > 0) s.max_ov = std::max(s.max_ov, o.ratio);
    }
  }
  s.f_p = -f_wall_y;  // force of the particles on the walls along y
  c.primed = true;
  return s;
}

}  // namespace
