// Particle pairs: active-pair selection, the scalar loop (dual numbers) and the SIMD lane loop.
#pragma once

#include "law.h"

namespace {

// Everything one contact evaluation of a member reads and writes.
template <typename T>
struct Sums {
  T u_n, u_t, max_ov, f_p;
  int32_t new_pp, new_pw;
};

// pair_geometry's far-pair test, before the square root (exact: active <=> dist < reach, with
// reach = r_i + r_j - cut); also run on the primal values of dual numbers.
template <typename U>
inline bool far_pair(U reach, U d2) { return reach > 0 && d2 > U(1.0001) * reach * reach; }

// A slot that is not active this step: zero history, not touching. hist: it was active at the
// last step (else it holds nothing to clear, and is not stored again).
template <typename T>
inline void retire(uint8_t& hist, T* xi, bool& touch) {
  if (hist) {
    store(xi, V3<T>{0, 0, 0});
    touch = false;
    hist = 0;
  }
}

// Slot k of the half pair list: is it a real pair (padding has j = n) whose contact is active?
// Every output of an inactive pair is zero.
template <typename T>
struct PairGeo {
  V3<T> dvec;
  T dist, delta;
  bool active;
};
template <typename T>
inline PairGeo<T> pair_geometry(int64_t n, int64_t i, int64_t j, const T* pos, const T* r,
                                const Law<T>& L) {
  PairGeo<T> g{{0, 0, 0}, 0, 0, false};
  if (!(j < n) || i < 0 || i >= n) return g;
  g.dvec = load(pos + 3 * i) - load(pos + 3 * j);
  const T ri = r[i], rj = r[j];
  const T reach = ri + rj - L.cut, d2 = dot(g.dvec, g.dvec);
  if (far_pair(reach, d2)) return g;
  g.dist = d2 > 0 ? sqrt(d2) : T(0);
  g.delta = ri + rj - g.dist;
  g.active = g.delta > L.cut;
  return g;
}

// What a block's steps remember about its pair and wall slots between steps (one member, one
// pair list). `live`: the slots of real pairs (padding, j = n, is zeroed at the first step and
// never touched again); `phist` / `whist`: the slot may hold a nonzero history or touching flag
// (it was active at the last step). An inactive slot's outputs are zero, so a slot that was
// inactive at the last step needs no store; the first step (`primed` false) stores every slot.
struct SlotCache {
  std::vector<int32_t> live, pact, wact;  // pact / wact: this step's active pair / wall slots
  std::vector<int32_t> li, lj;            // the live slots' particles
  std::vector<double> lsum;               // and their r_i + r_j (a T value, exact as double)
  std::vector<uint8_t> phist, whist;
  bool primed = false;
};

// One chunk of a slot pass: appends the slots slot(l) with margin[l] > cut (active) to act[na...]
// without a branch on the (unpredictable) test, and zeroes the history and touching flag of the
// slots that just became inactive (hist: active at the last step). Returns the new count.
template <typename T, typename Slot>
inline int64_t keep_active(int cnt, const T* margin, T cut, Slot slot, int32_t* act, int64_t na,
                           uint8_t* hist, T* xi, bool* touch) {
  for (int l = 0; l < cnt; ++l) {
    act[na] = slot(l);
    na += margin[l] > cut;
  }
  for (int l = 0; l < cnt; ++l) {
    const int32_t k = slot(l);
    const uint8_t a = margin[l] > cut;
    if (hist[k] > a) {
      store(xi + 3 * k, V3<T>{0, 0, 0});
      touch[k] = false;
    }
    hist[k] = a;
  }
  return na;
}

// The contacts of the pair list, one at a time (the dual numbers of the tangent). pair_geometry's
// far-pair test runs first on the primal values (the same test, so the same decision), and a
// slot that was inactive at the last step is not stored again (see SlotCache).
template <typename T>
void pair_contacts_scalar(int64_t n, int64_t np, const T* pos, const T* vel, const T* w,
                          const T* r, const T* m, const T* in, const T* occ, const int32_t* ii,
                          const int32_t* jj, T* xi, bool* touch, const T* par, const Law<T>& L,
                          T* F, int64_t stride, Sums<T>& s, SlotCache& c) {
  if (!c.primed) c.phist.assign(np, 1);
  uint8_t* const hist = c.phist.data();
  const auto cut = value_of(L.cut);
  for (int64_t k = 0; k < np; ++k) {
    const int64_t i = ii[k], j = jj[k];
    PairGeo<T> g{{0, 0, 0}, 0, 0, false};
    if (j < n && i >= 0 && i < n) {
      const auto dx = value_of(pos[3 * i]) - value_of(pos[3 * j]),
                 dy = value_of(pos[3 * i + 1]) - value_of(pos[3 * j + 1]),
                 dz = value_of(pos[3 * i + 2]) - value_of(pos[3 * j + 2]);
      const auto reach = value_of(r[i]) + value_of(r[j]) - cut, d2 = dx * dx + dy * dy + dz * dz;
      if (!far_pair(reach, d2)) g = pair_geometry(n, i, j, pos, r, L);
    }
    if (!g.active) {
      retire(hist[k], xi + 3 * k, touch[k]);
      continue;
    }
    hist[k] = 1;
    const T ri = r[i], rj = r[j], delta = g.delta;
    V3<T> nrm = safe_div(T(1), g.dist) * g.dvec;
    T half = T(0.5) * std::max(delta, T(0));
    T li = ri - half, lj = rj - half;
    V3<T> wi = load(w + 3 * i), wj = load(w + 3 * j);
    V3<T> v_rel = load(vel + 3 * i) - load(vel + 3 * j) + cross(wi, (-li) * nrm) -
                  cross(wj, lj * nrm);
    T mi = m[i], mj = m[j], Ii = in[i], Ij = in[j];
    Props<T> p{ri * rj / (ri + rj), mi * mj / (mi + mj), Ii * Ij / (Ii + Ij),
               par[kEpp], par[kGpp], par[kKtpp]};
    Out<T> o = contact(L, p, delta, nrm, v_rel, wi - wj, load(xi + 3 * k));
    store(xi + 3 * k, o.xi);
    const bool was = touch[k];
    touch[k] = o.touching;
    V3<T> nxf = cross(nrm, o.f_t);
    T wi_occ = occ[i], wj_occ = occ[j], wij = wi_occ * wj_occ;
    T* Fi = F + stride * i;
    T* Fj = F + stride * j;
    add(Fi + 0, wj_occ * o.f_el);
    add(Fi + 3, wj_occ * o.f_nd);
    add(Fi + 6, wj_occ * o.f_t);
    add(Fi + 9, (-li * wj_occ) * nxf);
    add(Fi + 12, wj_occ * o.tq_roll);
    add(Fj + 0, (-wi_occ) * o.f_el);
    add(Fj + 3, (-wi_occ) * o.f_nd);
    add(Fj + 6, (-wi_occ) * o.f_t);
    add(Fj + 9, (-lj * wi_occ) * nxf);
    add(Fj + 12, (-wi_occ) * o.tq_roll);
    if (o.touching && !was && wij > 0) ++s.new_pp;
    s.u_n += wij * o.u_n;
    s.u_t += wij * o.u_t;
    if (wij > 0) s.max_ov = std::max(s.max_ov, o.ratio);
  }
}

// The same contacts for plain float types, kLanes at a time: a first pass keeps the active pairs
// (an inactive pair's outputs are all zero; the test is pair_geometry's, run over lanes of
// gathered positions), the contact law then runs over lanes of gathered inputs (one SIMD
// register per quantity: the law is a chain of divisions and square roots, so one contact at a
// time leaves the core waiting on latency), and the results are scattered back one contact at a
// time in the list's order.
constexpr int kLanes = 8;

// Lane l of a lane loop's output rows: forces f_el, f_nd, f_t (rows 0-8), the tangential torque
// term (9-11), rolling torque (12-14), history (15-17), u_n, u_t, overlap ratio, touching (18-21).
template <typename T, int R>
__attribute__((always_inline)) inline void put_lane(T (&out)[R][kLanes], int l, const Out<T>& o,
                                                    V3<T> tq) {
  out[0][l] = o.f_el.x, out[1][l] = o.f_el.y, out[2][l] = o.f_el.z;
  out[3][l] = o.f_nd.x, out[4][l] = o.f_nd.y, out[5][l] = o.f_nd.z;
  out[6][l] = o.f_t.x, out[7][l] = o.f_t.y, out[8][l] = o.f_t.z;
  out[9][l] = tq.x, out[10][l] = tq.y, out[11][l] = tq.z;
  out[12][l] = o.tq_roll.x, out[13][l] = o.tq_roll.y, out[14][l] = o.tq_roll.z;
  out[15][l] = o.xi.x, out[16][l] = o.xi.y, out[17][l] = o.xi.z;
  out[18][l] = o.u_n;
  out[19][l] = o.u_t;
  out[20][l] = o.ratio;
  out[21][l] = o.touching ? T(1) : T(0);
}

template <int LAW, bool SOV, bool SFR, bool ROLL, typename T>
void pair_contacts_lanes(int64_t n, int64_t np, const T* pos, const T* vel, const T* w,
                         const T* r, const T* m, const T* in, const T* occ, const int32_t* ii,
                         const int32_t* jj, T* xi, bool* touch, const T* par, const Law<T>& L,
                         T* F, int64_t stride, Sums<T>& s, SlotCache& cache) {
  if (!cache.primed) {
    cache.live.clear();
    cache.phist.assign(np, 1);
    cache.li.clear();
    cache.lj.clear();
    cache.lsum.clear();
    for (int64_t k = 0; k < np; ++k) {
      if (jj[k] < n && ii[k] >= 0 && ii[k] < n) {
        cache.live.push_back(int32_t(k));
        cache.li.push_back(ii[k]);
        cache.lj.push_back(jj[k]);
        cache.lsum.push_back(double(r[ii[k]] + r[jj[k]]));
      } else {
        store(xi + 3 * k, V3<T>{0, 0, 0});
        touch[k] = false;
        cache.phist[k] = 0;
      }
    }
  }
  const int64_t nl = int64_t(cache.live.size());
  cache.pact.resize(nl + kLanes);
  int32_t* const act = cache.pact.data();
  const int32_t* const live = cache.live.data();
  const int32_t* const li = cache.li.data();
  const int32_t* const lj = cache.lj.data();
  const double* const lsum = cache.lsum.data();
  uint8_t* const hist = cache.phist.data();
  const T cut = L.cut;
  int64_t na = 0;
  constexpr int kChunk = 64;
  for (int64_t b = 0; b < nl; b += kChunk) {
    const int cnt = int(std::min<int64_t>(kChunk, nl - b));
    alignas(64) T delta[kChunk];
    for (int l = 0; l < cnt; ++l) {  // pair_geometry's test without its early exits
      const int64_t i = li[b + l], j = lj[b + l];
      const T dx = pos[3 * i] - pos[3 * j], dy = pos[3 * i + 1] - pos[3 * j + 1],
              dz = pos[3 * i + 2] - pos[3 * j + 2];
      const T d2 = dx * dx + dy * dy + dz * dz;
      delta[l] = T(lsum[b + l]) - (d2 > 0 ? sqrt(d2) : T(0));
    }
    na = keep_active(cnt, delta, cut, [&](int l) { return live[b + l]; }, act, na, hist, xi, touch);
  }
  const T Epp = par[kEpp], Gpp = par[kGpp], Ktpp = par[kKtpp];
  // the sums in locals (the bool stores below may alias a reference's members)
  T u_n = s.u_n, u_t = s.u_t, max_ov = s.max_ov;
  int32_t new_pp = s.new_pp;
  for (int64_t b = 0; b < na; b += kLanes) {
    const int cnt = int(std::min<int64_t>(kLanes, na - b));
    alignas(64) T in_[21][kLanes];  // gathered inputs, one row per quantity
    for (int l = 0; l < kLanes; ++l) {
      const int64_t k = act[b + std::min(l, cnt - 1)];  // spare lanes repeat the last contact
      const int64_t i = ii[k], j = jj[k];
      __builtin_prefetch(F + stride * j, 1);  // the scatter's rows, fetched while the law runs
      __builtin_prefetch(F + stride * j + 8, 1);
      for (int c = 0; c < 3; ++c) {
        in_[c][l] = pos[3 * i + c] - pos[3 * j + c];
        in_[3 + c][l] = vel[3 * i + c] - vel[3 * j + c];
        in_[6 + c][l] = w[3 * i + c];
        in_[9 + c][l] = w[3 * j + c];
        in_[12 + c][l] = xi[3 * k + c];
      }
      in_[15][l] = r[i];
      in_[16][l] = r[j];
      in_[17][l] = m[i];
      in_[18][l] = m[j];
      in_[19][l] = in[i];
      in_[20][l] = in[j];
    }
    alignas(64) T out[24][kLanes];
    for (int l = 0; l < kLanes; ++l) {
      V3<T> dvec{in_[0][l], in_[1][l], in_[2][l]};
      const T ri = in_[15][l], rj = in_[16][l];
      const T d2 = dot(dvec, dvec);
      T dist = d2 > 0 ? sqrt(d2) : T(0);
      V3<T> nrm = safe_div(T(1), dist) * dvec;
      T delta = ri + rj - dist;
      T half = T(0.5) * std::max(delta, T(0));
      T li = ri - half, lj = rj - half;
      V3<T> wi{in_[6][l], in_[7][l], in_[8][l]}, wj{in_[9][l], in_[10][l], in_[11][l]};
      V3<T> v_rel = V3<T>{in_[3][l], in_[4][l], in_[5][l]} + cross(wi, (-li) * nrm) -
                    cross(wj, lj * nrm);
      const T mi = in_[17][l], mj = in_[18][l], Ii = in_[19][l], Ij = in_[20][l];
      Props<T> p{ri * rj / (ri + rj), mi * mj / (mi + mj), Ii * Ij / (Ii + Ij), Epp, Gpp, Ktpp};
      Out<T> o = contact_k<LAW, SOV, SFR, ROLL>(L, p, delta, nrm, v_rel, wi - wj,
                                                 V3<T>{in_[12][l], in_[13][l], in_[14][l]});
      V3<T> nxf = cross(nrm, o.f_t);
      put_lane(out, l, o, nxf);
      out[22][l] = li;
      out[23][l] = lj;
    }
    for (int l = 0; l < cnt; ++l) {
      const int64_t k = act[b + l];
      const int64_t i = ii[k], j = jj[k];
      auto v3 = [&](int q) { return V3<T>{out[3 * q][l], out[3 * q + 1][l], out[3 * q + 2][l]}; };
      const V3<T> f_el = v3(0), f_nd = v3(1), f_t = v3(2), nxf = v3(3);
      store(xi + 3 * k, v3(5));
      const bool was = touch[k], touching = out[21][l] != 0;
      touch[k] = touching;
      const T li = out[22][l], lj = out[23][l];
      T wi_occ = occ[i], wj_occ = occ[j], wij = wi_occ * wj_occ;
      T* Fi = F + stride * i;
      add(Fi + 0, wj_occ * f_el);
      add(Fi + 3, wj_occ * f_nd);
      add(Fi + 6, wj_occ * f_t);
      add(Fi + 9, (-li * wj_occ) * nxf);
      T* Fj = F + stride * j;
      add(Fj + 0, (-wi_occ) * f_el);
      add(Fj + 3, (-wi_occ) * f_nd);
      add(Fj + 6, (-wi_occ) * f_t);
      add(Fj + 9, (-lj * wi_occ) * nxf);
      if constexpr (ROLL) {
        const V3<T> tq = v3(4);
        add(Fi + 12, wj_occ * tq);
        add(Fj + 12, (-wi_occ) * tq);
      }
      new_pp += (touching && !was && wij > 0);
      u_n += wij * out[18][l];
      u_t += wij * out[19][l];
      if (wij > 0) max_ov = std::max(max_ov, out[20][l]);
    }
  }
  s.u_n = u_n;
  s.u_t = u_t;
  s.max_ov = max_ov;
  s.new_pp = new_pp;
}

}  // namespace
