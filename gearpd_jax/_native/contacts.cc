// gearpd-jax: all contact forces of one step in one pass (XLA FFI custom call, CPU).
//
// The specification is the pure-JAX reference, gearpd_jax._integrate.contacts_reference
// (particle pairs from the half pair list, then the three walls of the cylindrical hole), with
// the contact laws of gearpd_jax._contact. Each contact is evaluated once and writes all its
// outputs; the tests compare every output with the reference. Forward-mode tangents run the same
// templated code on dual numbers (BlockJvp); reverse mode differentiates the reference.
//
// The pair loop (float types) first keeps the active pairs, then evaluates the contact law on
// kLanes of them at a time with the law's switches as template parameters, so the compiler turns
// the lane loop into SIMD code; the scattering of forces and sums stays one contact at a time, in
// the list's order. Built as C++20 (template lambdas dispatch the switches).
//
// Batched calls (jax.vmap with vmap_method="broadcast_all") stack members on leading axes; the
// kernel loops over them.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

// Forward-mode dual numbers: the same templated step code run on Dual<T, K> gives the tangents
// of every output in K directions at once (the JVP of the block for K tangents, one primal pass),
// with branches taken on the primal values, as JAX's jvp of the reference does (jnp.where /
// comparisons act on primals; the tangents follow the branch).
// A dual number is one SIMD vector: lane 0 the value, lane 1 + k the tangent in direction k,
// padding lanes (up to a power of two) unused (each lane depends only on itself and lane 0, so
// they never reach the others). One vector operation then updates the value and all K tangents.
template <int K>
constexpr int dual_lanes() { return K + 1 <= 2 ? 2 : (K + 1 <= 4 ? 4 : 8); }

template <typename T, int K = 1>
struct Dual {
  static constexpr int N = dual_lanes<K>();
  typedef T vec __attribute__((vector_size(N * sizeof(T))));
  vec x;
  Dual() = default;
  template <typename U, typename = std::enable_if_t<std::is_arithmetic_v<U>>>
  Dual(U c) : x(vec{}) {  // NOLINT: constants convert implicitly
    x[0] = T(c);
  }
  T val() const { return x[0]; }
  T der(int k) const { return x[1 + k]; }
  // a value with tangent g(k) in direction k
  template <typename G>
  static Dual make(T v, G g) {
    Dual r(0);
    r.x[0] = v;
    for (int k = 0; k < K; ++k) r.x[1 + k] = g(k);
    return r;
  }
  static Dual of(vec y) {
    Dual r;
    r.x = y;
    return r;
  }
  static vec tangents(vec y) {  // lane 0 zeroed
    y[0] = T(0);
    return y;
  }
  static Dual with_value(vec y, T v) {
    y[0] = v;
    return of(y);
  }
  friend Dual operator+(Dual a, Dual b) { return of(a.x + b.x); }
  friend Dual operator-(Dual a, Dual b) { return of(a.x - b.x); }
  friend Dual operator-(Dual a) { return of(-a.x); }
  friend Dual operator*(Dual a, Dual b) {  // lane 0: a b; lane k: a_k b + a b_k
    return of(a.x * b.x[0] + a.x[0] * tangents(b.x));
  }
  friend Dual operator/(Dual a, Dual b) {  // lane 0: a / b; lane k: (a_k - (a / b) b_k) / b
    const T q = a.x[0] / b.x[0];
    return of((a.x - q * tangents(b.x)) / b.x[0]);
  }
  Dual& operator+=(Dual b) { x += b.x; return *this; }
  Dual& operator-=(Dual b) { x -= b.x; return *this; }
  Dual& operator*=(Dual b) { *this = *this * b; return *this; }
  friend bool operator<(Dual a, Dual b) { return a.x[0] < b.x[0]; }
  friend bool operator>(Dual a, Dual b) { return a.x[0] > b.x[0]; }
  friend bool operator<=(Dual a, Dual b) { return a.x[0] <= b.x[0]; }
  friend bool operator>=(Dual a, Dual b) { return a.x[0] >= b.x[0]; }
  friend bool operator==(Dual a, Dual b) { return a.x[0] == b.x[0]; }
  friend bool operator!=(Dual a, Dual b) { return a.x[0] != b.x[0]; }
  friend Dual sqrt(Dual a) {
    const T s = std::sqrt(a.x[0]);
    return with_value(a.x / (T(2) * s), s);
  }
  friend Dual exp(Dual a) {
    const T e = std::exp(a.x[0]);
    return with_value(e * a.x, e);
  }
  friend Dual log1p(Dual a) { return with_value(a.x / (T(1) + a.x[0]), std::log1p(a.x[0])); }
  friend Dual fabs(Dual a) {  // jnp.abs: sign(x) t, 0 at 0
    return a.x[0] < 0 ? -a : (a.x[0] > 0 ? a : Dual(0));
  }
  friend Dual sin(Dual a) { return with_value(std::cos(a.x[0]) * a.x, std::sin(a.x[0])); }
  friend Dual cos(Dual a) { return with_value(-std::sin(a.x[0]) * a.x, std::cos(a.x[0])); }
};
using std::cos;
using std::exp;
using std::fabs;
using std::log1p;
using std::sin;
using std::sqrt;

// The primal value of a number (the branches of the dual numbers' loops are tests on it).
template <typename T>
inline T value_of(T x) { return x; }
template <typename T, int K>
inline T value_of(const Dual<T, K>& x) { return x.val(); }

constexpr double kSqrt56 = 0.9128709291752768;  // sqrt(5/6)

template <typename T>
struct V3 {
  T x, y, z;
};
template <typename T>
inline V3<T> operator+(V3<T> a, V3<T> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <typename T>
inline V3<T> operator-(V3<T> a, V3<T> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <typename T>
inline V3<T> operator*(T s, V3<T> a) { return {s * a.x, s * a.y, s * a.z}; }
template <typename T>
inline T dot(V3<T> a, V3<T> b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <typename T>
inline V3<T> cross(V3<T> a, V3<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <typename T>
inline T norm(V3<T> a) {
  T s = dot(a, a);
  return s > 0 ? sqrt(s) : T(0);
}
template <typename T>
inline T safe_div(T a, T b) { return b != 0 ? a / b : T(0); }
template <typename T>
inline V3<T> load(const T* p) { return {p[0], p[1], p[2]}; }
template <typename T>
inline void store(T* p, V3<T> a) { p[0] = a.x; p[1] = a.y; p[2] = a.z; }
template <typename T>
inline void add(T* p, V3<T> a) { p[0] += a.x; p[1] += a.y; p[2] += a.z; }

// gearpd_jax._smooth.smooth_relu / smooth_saturation
template <typename T>
inline T smooth_relu(T x, T eps) {
  if (eps == 0) return x > 0 ? x : T(0);
  T u = x / eps;  // eps * logaddexp(u, 0)
  return eps * (std::max(u, T(0)) + log1p(exp(-fabs(u))));
}
template <typename T>
inline T sat_m0(T eps) { return T(0.5) * (T(1) - sqrt(T(1) + eps * eps)); }
template <typename T>
inline T smooth_sat_nz(T x, T eps, T m0) {  // eps != 0; m0 = sat_m0(eps), hoisted out of the loop
  T m = T(0.5) * (x + T(1) - sqrt((x - T(1)) * (x - T(1)) + eps * eps));
  return (m - m0) / (T(1) - m0);
}
template <typename T>
inline T smooth_sat(T x, T eps, T m0) {
  if (eps == 0) return std::min(x, T(1));
  return smooth_sat_nz(x, eps, m0);
}

template <typename T>
struct Props {
  T r_eff, m_eff, i_eff, e_star, g_star, kt_ratio;
};

template <typename T>
struct Law {
  int law;      // 0 Hertz-Mindlin, 1 linear spring-dashpot, 2 Table 4 spring-dashpot
  bool rolling;
  T eps_ov, eps_fr, beta, mu, mu_roll, dt;
  T cut;  // a contact is active (keeps its history, exerts force) for delta > cut
  T m0;   // sat_m0(eps_fr)
  bool liggghts;  // Coulomb cap (AbstractContactLaw.coulomb): 1 "liggghts", 0 "trial"
};

// AbstractContactLaw: active = delta > -30 eps with overlap smoothing, delta > 0 without.
template <typename T>
inline T active_cut(double eps_ov) { return eps_ov > 0 ? T(-30) * T(eps_ov) : T(0); }

template <typename T>
struct Out {
  V3<T> f_el, f_nd, f_t, tq_roll, xi;
  T u_n, u_t, ratio;
  bool touching, active;
};

// The law's switches as the contact code branches on them (see contact_k).
struct Switches {
  int law;
  bool sharp_ov, sharp_fr, roll;
};
template <typename T>
inline Switches switches(const Law<T>& L) {
  return {L.law, L.eps_ov == 0, L.eps_fr == 0, L.rolling && L.mu_roll != 0};
}

// AbstractContactLaw.__call__ for one contact. The law's switches are template parameters so
// that the lane loop below is free of control flow (the compiler then runs it in SIMD lanes):
// LAW 0 Hertz-Mindlin / 1 linear / 2 Table 4, SHARP_OV overlap smoothing off, SHARP_FR Coulomb smoothing
// off, ROLL rolling resistance on (mu_roll != 0: with mu_roll = 0 the reference's torque is 0).
// DYN: the switches are read from L at run time instead (one instantiation, for the dual
// numbers' scalar loops, where branches cost little beside the arithmetic).
template <int LAW, bool SHARP_OV, bool SHARP_FR, bool ROLL, bool DYN = false, typename T>
__attribute__((always_inline)) inline Out<T> contact_k(const Law<T>& L, const Props<T>& p, T delta,
                                                       V3<T> n, V3<T> v_rel, V3<T> w_rel, V3<T> xi) {
  const Switches sw = DYN ? switches(L) : Switches{LAW, SHARP_OV, SHARP_FR, ROLL};
  const int law = sw.law;
  const bool sharp_ov = sw.sharp_ov, sharp_fr = sw.sharp_fr, roll = sw.roll;
  Out<T> o;
  T d;
  if (sharp_ov) {
    d = delta > 0 ? delta : T(0);
  } else {
    d = smooth_relu(delta, L.eps_ov);
  }
  o.active = delta > L.cut;
  o.touching = delta > 0;
  T f_el, gamma_n, k_t, gamma_t, u_n;
  if (law == 0) {
    T rd = p.r_eff * d;
    T sqrt_rd = rd > 0 ? sqrt(rd) : T(0);
    T s_n = T(2) * p.e_star * sqrt_rd;
    k_t = T(8) * p.g_star * sqrt_rd;
    f_el = T(4.0 / 3.0) * p.e_star * sqrt_rd * d;
    T sm = s_n * p.m_eff, km = k_t * p.m_eff;
    gamma_n = T(-2 * kSqrt56) * L.beta * (sm > 0 ? sqrt(sm) : T(0));
    gamma_t = T(-2 * kSqrt56) * L.beta * (km > 0 ? sqrt(km) : T(0));
    u_n = T(8.0 / 15.0) * p.e_star * sqrt_rd * d * d;
  } else if (law == 1) {
    T k = T(4.0 / 3.0) * p.e_star * sqrt(p.r_eff);
    T zeta = -L.beta;
    k_t = p.kt_ratio * k;
    T on = d > 0 ? T(1) : T(0);
    gamma_n = T(2) * zeta * sqrt(p.m_eff * k) * on;
    gamma_t = T(2) * zeta * sqrt(p.m_eff * k_t) * on;
    f_el = k * d;
    u_n = T(0.5) * k * d * d;
  } else {
    // Table 4 (TabulatedSpringDashpot): e_star carries k_n (N/m), g_star c_n (N s/m),
    // kt_ratio k_s/k_n; c_s = c_n / (k_s/k_n)
    T k = p.e_star;
    k_t = p.kt_ratio * k;
    T on = d > 0 ? T(1) : T(0);
    gamma_n = p.g_star * on;
    gamma_t = p.g_star / p.kt_ratio * on;
    f_el = k * d;
    u_n = T(0.5) * k * d * d;
  }
  T ddot = -dot(v_rel, n);
  T f_nd = gamma_n * ddot;
  T fn = f_el + f_nd;

  T xi_norm0 = norm(xi);
  V3<T> xi_p = xi - dot(xi, n) * n;
  xi_p = safe_div(xi_norm0, norm(xi_p)) * xi_p;
  V3<T> v_t = v_rel - dot(v_rel, n) * n;
  V3<T> xi_trial = xi_p + L.dt * v_t;
  // Coulomb cap: "liggghts" caps the spring alone at mu |F_n| and adds the damping only while
  // sticking; "trial" caps spring + damping at mu max(F_n, 0). Selects, not branches.
  const bool lig = L.liggghts;
  V3<T> f_s = T(-1) * (k_t * xi_trial);
  V3<T> f_d = T(-1) * (gamma_t * v_t);
  V3<T> f_sd = f_s + f_d;
  V3<T> f_trial{lig ? f_s.x : f_sd.x, lig ? f_s.y : f_sd.y, lig ? f_s.z : f_sd.z};
  T ftm = norm(f_trial);
  T fn_abs = fabs(fn), fn_pos = std::max(fn, T(0));
  T limit = L.mu * (lig ? fn_abs : fn_pos);
  T x = safe_div(ftm, limit);
  T sat;
  if (sharp_fr) {
    sat = std::min(x, T(1));
  } else {
    sat = smooth_sat_nz(x, L.eps_fr, L.m0);
  }
  T lam = ftm > 0 ? safe_div(limit * sat, ftm) : T(1);
  lam = limit > 0 ? lam : T(0);
  // the sticking weight of the damping (_contact.stick_weight): [x <= 1], smoothed over eps_fr
  T stick;
  if (sharp_fr) {
    stick = x <= T(1) ? T(1) : T(0);
  } else {
    T u = T(1) - x;
    stick = T(0.5) * (T(1) + u / sqrt(u * u + L.eps_fr * L.eps_fr));
  }
  stick = (lig && limit > 0) ? stick : T(0);
  V3<T> f_t = lam * f_trial + stick * f_d;
  // selects, not branches (an inactive contact's outputs are zero)
  o.xi = V3<T>{o.active ? lam * xi_trial.x : T(0), o.active ? lam * xi_trial.y : T(0),
               o.active ? lam * xi_trial.z : T(0)};
  T u_t = T(0.5) * k_t * dot(o.xi, o.xi);

  V3<T> tq{0, 0, 0};
  if (roll) {
    T w_norm = norm(w_rel);
    T cap = L.mu_roll * p.r_eff * std::max(fn, T(0));
    T xr = safe_div(p.i_eff * w_norm / L.dt, cap);
    T satr;
    if (sharp_fr) {
      satr = std::min(xr, T(1));
    } else {
      satr = smooth_sat_nz(xr, L.eps_fr, L.m0);
    }
    T mag = cap * satr;
    tq = T(-1) * (mag * safe_div(T(1), w_norm)) * w_rel;
  }
  auto sel = [&](V3<T> v) {
    return V3<T>{o.active ? v.x : T(0), o.active ? v.y : T(0), o.active ? v.z : T(0)};
  };
  o.f_el = sel(f_el * n);
  o.f_nd = sel(f_nd * n);
  o.f_t = sel(f_t);
  o.tq_roll = sel(tq);
  o.u_n = o.active ? u_n : T(0);
  o.u_t = o.active ? u_t : T(0);
  o.ratio = o.touching ? delta / p.r_eff : T(0);
  return o;
}

// Calls f.template operator()<LAW, SHARP_OV, SHARP_FR, ROLL>() for the law's switches.
template <typename T, typename Fn>
inline void with_law(const Law<T>& L, Fn&& f) {
  const Switches sw = switches(L);
  const bool sov = sw.sharp_ov, sfr = sw.sharp_fr, roll = sw.roll;
#define GEARPD_LAW(LAW)                                                          \
  if (sov && sfr && roll) f.template operator()<LAW, true, true, true>();        \
  else if (sov && sfr) f.template operator()<LAW, true, true, false>();          \
  else if (sov && roll) f.template operator()<LAW, true, false, true>();         \
  else if (sov) f.template operator()<LAW, true, false, false>();                \
  else if (sfr && roll) f.template operator()<LAW, false, true, true>();         \
  else if (sfr) f.template operator()<LAW, false, true, false>();                \
  else if (roll) f.template operator()<LAW, false, false, true>();               \
  else f.template operator()<LAW, false, false, false>();
  if (sw.law == 0) {
    GEARPD_LAW(0)
  } else if (sw.law == 1) {
    GEARPD_LAW(1)
  } else {
    GEARPD_LAW(2)
  }
#undef GEARPD_LAW
}

// One contact with the law's switches read at run time (the scalar loops of the dual numbers).
template <typename T>
__attribute__((always_inline)) inline Out<T> contact(const Law<T>& L, const Props<T>& p, T delta,
                                                     V3<T> n, V3<T> v_rel, V3<T> w_rel, V3<T> xi) {
  return contact_k<0, false, false, false, true>(L, p, delta, n, v_rel, w_rel, xi);
}

// Parameter vector layout (must match gearpd_jax._native.PARAMS).
enum { kEpp, kGpp, kKtpp, kEpw, kGpw, kKtpw, kBeta, kMu, kMuRoll, kDt, kCavR, kCavDepth, kNPar };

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
                      T* F, int64_t stride = 15, SlotCache* cache = nullptr,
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

template <ffi::DataType DT>
ffi::Error Contacts(ffi::Buffer<DT> pos_b, ffi::Buffer<DT> vel_b, ffi::Buffer<DT> angvel_b,
                    ffi::Buffer<DT> r_b, ffi::Buffer<DT> m_b, ffi::Buffer<DT> inertia_b,
                    ffi::Buffer<DT> occ_b, ffi::Buffer<ffi::S32> idx_b, ffi::Buffer<DT> xi_b,
                    ffi::Buffer<ffi::PRED> touch_b, ffi::Buffer<DT> wxi_b,
                    ffi::Buffer<ffi::PRED> wtouch_b, ffi::Buffer<DT> par_b,
                    ffi::ResultBuffer<DT> forces_r, ffi::ResultBuffer<DT> xi_r,
                    ffi::ResultBuffer<ffi::PRED> touch_r, ffi::ResultBuffer<DT> wxi_r,
                    ffi::ResultBuffer<ffi::PRED> wtouch_r, ffi::ResultBuffer<DT> fsum_r,
                    ffi::ResultBuffer<ffi::S32> isum_r, int32_t law, int32_t rolling,
                    double eps_ov, double eps_fr, int32_t coulomb) {
  using T = ffi::NativeType<DT>;
  auto rdims = r_b.dimensions();
  auto xdims = xi_b.dimensions();
  if (rdims.size() < 1 || xdims.size() < 2) return ffi::Error::InvalidArgument("bad ranks");
  const int64_t n = rdims.back();
  const int64_t np = xdims[xdims.size() - 2];
  if (n == 0) return ffi::Error::Success();
  const int64_t nb = r_b.element_count() / n;
  if (pos_b.element_count() != nb * n * 3 || xi_b.element_count() != nb * np * 3 ||
      idx_b.element_count() != nb * 2 * np || par_b.element_count() != nb * kNPar ||
      occ_b.element_count() != nb * n || wxi_b.element_count() != nb * n * 9)
    return ffi::Error::InvalidArgument("gearpd contacts: inconsistent shapes");

  for (int64_t b = 0; b < nb; ++b) {
    const T* par = par_b.typed_data() + b * kNPar;
    T* xi_o = xi_r->typed_data() + b * np * 3;
    bool* touch_o = touch_r->typed_data() + b * np;
    T* wxi_o = wxi_r->typed_data() + b * n * 9;
    bool* wtouch_o = wtouch_r->typed_data() + b * n * 3;
    std::copy_n(xi_b.typed_data() + b * np * 3, np * 3, xi_o);
    std::copy_n(touch_b.typed_data() + b * np, np, touch_o);
    std::copy_n(wxi_b.typed_data() + b * n * 9, n * 9, wxi_o);
    std::copy_n(wtouch_b.typed_data() + b * n * 3, n * 3, wtouch_o);
    const int32_t* ii = idx_b.typed_data() + b * 2 * np;
    Law<T> L{law, rolling != 0, T(eps_ov), T(eps_fr), par[kBeta], par[kMu], par[kMuRoll], par[kDt],
           active_cut<T>(eps_ov), sat_m0(T(eps_fr)), coulomb == 1};
    Sums<T> s = eval_contacts<T>(
        n, np, pos_b.typed_data() + b * n * 3, vel_b.typed_data() + b * n * 3,
        angvel_b.typed_data() + b * n * 3, r_b.typed_data() + b * n, m_b.typed_data() + b * n,
        inertia_b.typed_data() + b * n, occ_b.typed_data() + b * n, ii, ii + np, xi_o, touch_o,
        wxi_o, wtouch_o, par, L, forces_r->typed_data() + b * n * 15);
    T* fsum = fsum_r->typed_data() + b * 4;
    int32_t* isum = isum_r->typed_data() + b * 2;
    fsum[0] = s.u_n;
    fsum[1] = s.u_t;
    fsum[2] = s.max_ov;
    fsum[3] = s.f_p;
    isum[0] = s.new_pp;
    isum[1] = s.new_pw;
  }
  return ffi::Error::Success();
}

// Extra parameters of a block (after the contact parameters).
enum { kGravity = kNPar, kPitch, kAngle, kCarM, kCarK, kCarC, kNBlockPar };
// Scalar state: time, carrier, stored energies and the energy ledger.
enum { sT, sZ, sZdot, sZddot, sUn, sUt, sDn, sDt, sDr, sWbody, sA2, sMaxOv, kNScal };

// K velocity-Verlet steps with the energy ledger of one member: gearpd_jax._integrate.step, K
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
  for (int64_t i = 0; i < n; ++i) std::copy_n(F_out + 21 * i, 21, F0 + kRow * i);
  const S dt = par[kDt], half_dt = S(0.5) * par[kDt];
  const S g0 = par[kGravity], pitch = par[kPitch], angle = par[kAngle];
  Law<S> L{law, rolling != 0, S(eps_ov), S(eps_fr), par[kBeta], par[kMu], par[kMuRoll], dt,
         active_cut<S>(eps_ov), sat_m0(S(eps_fr)), coulomb == 1};
  std::vector<S> dx(n * 6);          // displacements and rotations of the step
  std::vector<S> inv(2 * n);         // 1/m, 1/I
  SlotCache cache;                   // the pair list is fixed for the block's steps
  for (int64_t i = 0; i < n; ++i) {
    inv[2 * i] = S(1) / m[i];
    inv[2 * i + 1] = S(1) / in[i];
  }

  for (int64_t i = 0; i < n; ++i)  // the contacts of step 0 are summed into F1
    for (int q = 0; q < 15; ++q) F1[kRow * i + q] = S(0);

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
      if (frame == 0) {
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
      c[20] = frame == 0 ? in[i] * (-alpha) : S(0);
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
      for (int q = 0; q < 15; ++q) a[q] = S(0);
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
  for (int64_t i = 0; i < n; ++i) std::copy_n(F0 + kRow * i, 21, F_out + 21 * i);
}

// K velocity-Verlet steps (block_steps) for every member of a batch.
template <ffi::DataType DT>
ffi::Error Block(ffi::Buffer<DT> pos_b, ffi::Buffer<DT> vel_b, ffi::Buffer<DT> angvel_b,
                 ffi::Buffer<DT> forces_b, ffi::Buffer<DT> r_b, ffi::Buffer<DT> m_b,
                 ffi::Buffer<DT> inertia_b, ffi::Buffer<DT> occ_b, ffi::Buffer<ffi::S32> idx_b,
                 ffi::Buffer<DT> xi_b, ffi::Buffer<ffi::PRED> touch_b, ffi::Buffer<DT> path_b,
                 ffi::Buffer<DT> wxi_b, ffi::Buffer<ffi::PRED> wtouch_b, ffi::Buffer<DT> scal_b,
                 ffi::Buffer<ffi::S32> cnt_b, ffi::Buffer<DT> par_b, ffi::Buffer<DT> kin_b,
                 ffi::ResultBuffer<DT> pos_r, ffi::ResultBuffer<DT> vel_r,
                 ffi::ResultBuffer<DT> angvel_r, ffi::ResultBuffer<DT> forces_r,
                 ffi::ResultBuffer<DT> xi_r, ffi::ResultBuffer<ffi::PRED> touch_r,
                 ffi::ResultBuffer<DT> path_r, ffi::ResultBuffer<DT> wxi_r,
                 ffi::ResultBuffer<ffi::PRED> wtouch_r, ffi::ResultBuffer<DT> scal_r,
                 ffi::ResultBuffer<ffi::S32> cnt_r, int32_t law, int32_t rolling, double eps_ov,
                 double eps_fr, int32_t coulomb, int32_t frame, int32_t carrier,
                 int32_t weighted) {
  using T = ffi::NativeType<DT>;
  auto rdims = r_b.dimensions();
  auto xdims = xi_b.dimensions();
  auto kdims = kin_b.dimensions();
  if (rdims.size() < 1 || xdims.size() < 2 || kdims.size() < 2)
    return ffi::Error::InvalidArgument("bad ranks");
  const int64_t n = rdims.back();
  const int64_t np = xdims[xdims.size() - 2];
  const int64_t nk = kdims[kdims.size() - 2];
  if (n == 0) return ffi::Error::Success();
  const int64_t nb = r_b.element_count() / n;
  if (pos_b.element_count() != nb * n * 3 || forces_b.element_count() != nb * n * 21 ||
      xi_b.element_count() != nb * np * 3 || idx_b.element_count() != nb * 2 * np ||
      par_b.element_count() != nb * kNBlockPar || kin_b.element_count() != nb * nk * 6 ||
      scal_b.element_count() != nb * kNScal || cnt_b.element_count() != nb * 2 ||
      occ_b.element_count() != nb * n || wxi_b.element_count() != nb * n * 9)
    return ffi::Error::InvalidArgument("gearpd block: inconsistent shapes");

  for (int64_t b = 0; b < nb; ++b) {
    T* pos = pos_r->typed_data() + b * n * 3;
    T* vel = vel_r->typed_data() + b * n * 3;
    T* w = angvel_r->typed_data() + b * n * 3;
    T* F0 = forces_r->typed_data() + b * n * 21;
    T* xi = xi_r->typed_data() + b * np * 3;
    bool* touch = touch_r->typed_data() + b * np;
    T* path = path_r->typed_data() + b * n;
    T* wxi = wxi_r->typed_data() + b * n * 9;
    bool* wtouch = wtouch_r->typed_data() + b * n * 3;
    T* sc = scal_r->typed_data() + b * kNScal;
    int32_t* cnt = cnt_r->typed_data() + b * 2;
    std::copy_n(pos_b.typed_data() + b * n * 3, n * 3, pos);
    std::copy_n(vel_b.typed_data() + b * n * 3, n * 3, vel);
    std::copy_n(angvel_b.typed_data() + b * n * 3, n * 3, w);
    std::copy_n(forces_b.typed_data() + b * n * 21, n * 21, F0);
    std::copy_n(xi_b.typed_data() + b * np * 3, np * 3, xi);
    std::copy_n(touch_b.typed_data() + b * np, np, touch);
    std::copy_n(path_b.typed_data() + b * n, n, path);
    std::copy_n(wxi_b.typed_data() + b * n * 9, n * 9, wxi);
    std::copy_n(wtouch_b.typed_data() + b * n * 3, n * 3, wtouch);
    std::copy_n(scal_b.typed_data() + b * kNScal, kNScal, sc);
    std::copy_n(cnt_b.typed_data() + b * 2, 2, cnt);
    const T* r = r_b.typed_data() + b * n;
    const T* m = m_b.typed_data() + b * n;
    const T* in = inertia_b.typed_data() + b * n;
    const T* occ = occ_b.typed_data() + b * n;
    const int32_t* ii = idx_b.typed_data() + b * 2 * np;
    const T* par = par_b.typed_data() + b * kNBlockPar;
    const T* kin = kin_b.typed_data() + b * nk * 6;
    block_steps<T>(n, np, nk, pos, vel, w, F0, xi, touch, path, wxi, wtouch, sc,
                   cnt, r, m, in, occ, ii, par, kin, law, rolling, eps_ov, eps_fr, coulomb, frame, carrier,
                   weighted);
  }
  return ffi::Error::Success();
}

// The tangent of Block (forward mode), primal and K tangent directions in one pass of the same
// steps on Dual<T, K> numbers. Arguments: Block's 18 (members on leading axes, M in all), then the
// tangents of its 14 floating inputs in order (pos, vel, angvel, forces, r, m, inertia, occ, xi,
// path, wxi, scal, par, kin), each (M, K, ...): K directions per member. Results: Block's 11
// (the primal block, as the dual pass computes it) and the tangents of its 8 floating outputs
// (pos, vel, angvel, forces, xi, path, wxi, scal), each (M, K, ...). Directions are run kMaxDir
// at a time (the primal is recomputed per group; its outputs are written by the first group).
constexpr int kMaxDir = 4;
constexpr int kJvpOuts[8] = {0, 1, 2, 3, 8, 9, 10, 11};  // Block's floating outputs among its inputs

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
  const int64_t per[14] = {n * 3, n * 3, n * 3, n * 21, n, n, n, n, np * 3, n, n * 9, kNScal,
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

template <ffi::DataType DT>
ffi::Error BlockJvp(ffi::Buffer<DT> pos_b, ffi::Buffer<DT> vel_b, ffi::Buffer<DT> angvel_b,
                    ffi::Buffer<DT> forces_b, ffi::Buffer<DT> r_b, ffi::Buffer<DT> m_b,
                    ffi::Buffer<DT> inertia_b, ffi::Buffer<DT> occ_b, ffi::Buffer<ffi::S32> idx_b,
                    ffi::Buffer<DT> xi_b, ffi::Buffer<ffi::PRED> touch_b, ffi::Buffer<DT> path_b,
                    ffi::Buffer<DT> wxi_b, ffi::Buffer<ffi::PRED> wtouch_b, ffi::Buffer<DT> scal_b,
                    ffi::Buffer<ffi::S32> cnt_b, ffi::Buffer<DT> par_b, ffi::Buffer<DT> kin_b,
                    ffi::RemainingArgs tangents, ffi::ResultBuffer<DT> pos_r,
                    ffi::ResultBuffer<DT> vel_r, ffi::ResultBuffer<DT> angvel_r,
                    ffi::ResultBuffer<DT> forces_r, ffi::ResultBuffer<DT> xi_r,
                    ffi::ResultBuffer<ffi::PRED> touch_r, ffi::ResultBuffer<DT> path_r,
                    ffi::ResultBuffer<DT> wxi_r, ffi::ResultBuffer<ffi::PRED> wtouch_r,
                    ffi::ResultBuffer<DT> scal_r, ffi::ResultBuffer<ffi::S32> cnt_r,
                    ffi::ResultBuffer<DT> dpos_r, ffi::ResultBuffer<DT> dvel_r,
                    ffi::ResultBuffer<DT> dangvel_r, ffi::ResultBuffer<DT> dforces_r,
                    ffi::ResultBuffer<DT> dxi_r, ffi::ResultBuffer<DT> dpath_r,
                    ffi::ResultBuffer<DT> dwxi_r, ffi::ResultBuffer<DT> dscal_r, int32_t law,
                    int32_t rolling, double eps_ov, double eps_fr, int32_t coulomb,
                    int32_t frame, int32_t carrier, int32_t weighted) {
  using T = ffi::NativeType<DT>;
  auto rdims = r_b.dimensions();
  auto xdims = xi_b.dimensions();
  auto kdims = kin_b.dimensions();
  if (rdims.size() < 1 || xdims.size() < 2 || kdims.size() < 2)
    return ffi::Error::InvalidArgument("bad ranks");
  const int64_t n = rdims.back();
  const int64_t np = xdims[xdims.size() - 2];
  const int64_t nk = kdims[kdims.size() - 2];
  if (n == 0) return ffi::Error::Success();
  const int64_t nb = r_b.element_count() / n;
  if (pos_b.element_count() != nb * n * 3 || forces_b.element_count() != nb * n * 21 ||
      xi_b.element_count() != nb * np * 3 || idx_b.element_count() != nb * 2 * np ||
      par_b.element_count() != nb * kNBlockPar || kin_b.element_count() != nb * nk * 6 ||
      scal_b.element_count() != nb * kNScal || cnt_b.element_count() != nb * 2 ||
      occ_b.element_count() != nb * n || wxi_b.element_count() != nb * n * 9)
    return ffi::Error::InvalidArgument("gearpd block jvp: inconsistent shapes");
  const ffi::Buffer<DT>* primal[14] = {&pos_b, &vel_b, &angvel_b, &forces_b, &r_b,    &m_b,   &inertia_b,
                                       &occ_b, &xi_b,  &path_b,   &wxi_b,    &scal_b, &par_b, &kin_b};
  if (tangents.size() != 14) return ffi::Error::InvalidArgument("gearpd block jvp: expected 14 tangents");
  const T* tan[14];
  int64_t ndir = -1;
  for (int q = 0; q < 14; ++q) {
    auto t = tangents.get<ffi::Buffer<DT>>(q);
    if (!t.has_value()) return t.error();
    const int64_t pc = primal[q]->element_count();
    if (pc == 0 || t->element_count() % pc != 0)
      return ffi::Error::InvalidArgument("gearpd block jvp: a tangent's size is not K times its primal's");
    const int64_t kq = t->element_count() / pc;
    if (ndir >= 0 && kq != ndir)
      return ffi::Error::InvalidArgument("gearpd block jvp: the tangents have different direction counts");
    ndir = kq;
    tan[q] = t->typed_data();
  }
  ffi::Result<ffi::Buffer<DT>>* pres[8] = {&pos_r, &vel_r, &angvel_r, &forces_r, &xi_r, &path_r, &wxi_r, &scal_r};
  ffi::Result<ffi::Buffer<DT>>* dres[8] = {&dpos_r, &dvel_r, &dangvel_r, &dforces_r, &dxi_r, &dpath_r, &dwxi_r, &dscal_r};
  for (int64_t b = 0; b < nb; ++b) {
    for (int64_t k0 = 0; k0 < ndir; k0 += kMaxDir) {
      JvpIo<T> io;
      io.n = n, io.np = np, io.nk = nk;
      for (int q = 0; q < 14; ++q) {
        const int64_t pq = primal[q]->element_count() / nb;  // one member's elements
        io.prim[q] = primal[q]->typed_data() + b * pq;
        io.tan[q] = tan[q] + (b * ndir + k0) * pq;
        io.tstride[q] = pq;
      }
      for (int o = 0; o < 8; ++o) {
        const int64_t pq = primal[kJvpOuts[o]]->element_count() / nb;
        io.pout[o] = k0 == 0 ? (*pres[o])->typed_data() + b * pq : nullptr;
        io.dout[o] = (*dres[o])->typed_data() + (b * ndir + k0) * pq;
        io.dstride[o] = pq;
      }
      io.touch_in = touch_b.typed_data() + b * np;
      io.wtouch_in = wtouch_b.typed_data() + b * n * 3;
      io.cnt_in = cnt_b.typed_data() + b * 2;
      io.idx = idx_b.typed_data() + b * 2 * np;
      io.touch_out = k0 == 0 ? touch_r->typed_data() + b * np : nullptr;
      io.wtouch_out = k0 == 0 ? wtouch_r->typed_data() + b * n * 3 : nullptr;
      io.cnt_out = k0 == 0 ? cnt_r->typed_data() + b * 2 : nullptr;
      const int64_t kc = std::min<int64_t>(kMaxDir, ndir - k0);
      auto run = [&]<int K>() { jvp_member<T, K>(io, law, rolling, eps_ov, eps_fr, coulomb, frame, carrier, weighted); };
      if (kc == 1) run.template operator()<1>();
      else if (kc == 2) run.template operator()<2>();
      else if (kc == 3) run.template operator()<3>();
      else run.template operator()<4>();
    }
  }
  return ffi::Error::Success();
}

// Half pair list of every pair closer than the cutoff, sorted by key i (n + 1) + j (i < j),
// padded with (n, n) and key n (n + 1) + n; src[k] is the slot of the same pair in the old
// (sorted) list, or -1. Cell list over the positions' bounding box, cells >= cutoff.
// gearpd_jax._pairs.rebuild (jax-md's cell list + sort + history lookup) is the reference.
// keep[b]: the old list is still complete (no particle travelled far since it was built; the
// caller decides, see _pairs.rebuild_native): it is returned as it is (src the identity).
template <ffi::DataType DT>
ffi::Error Rebuild(ffi::Buffer<DT> pos_b, ffi::Buffer<ffi::S32> oldkey_b, ffi::Buffer<DT> cut_b,
                   ffi::Buffer<ffi::PRED> keep_b, ffi::ResultBuffer<ffi::S32> idx_r,
                   ffi::ResultBuffer<ffi::S32> key_r, ffi::ResultBuffer<ffi::S32> src_r,
                   ffi::ResultBuffer<ffi::PRED> over_r) {
  using T = ffi::NativeType<DT>;
  auto pdims = pos_b.dimensions();
  auto kdims = oldkey_b.dimensions();
  if (pdims.size() < 2 || kdims.size() < 1) return ffi::Error::InvalidArgument("bad ranks");
  const int64_t n = pdims[pdims.size() - 2];
  const int64_t np = kdims.back();
  if (n == 0) return ffi::Error::Success();
  const int64_t nb = pos_b.element_count() / (3 * n);
  if (oldkey_b.element_count() != nb * np || cut_b.element_count() != nb ||
      keep_b.element_count() != nb)
    return ffi::Error::InvalidArgument("gearpd rebuild: inconsistent shapes");
  const int64_t pad = n * (n + 1) + n;
  std::vector<int32_t> head, next(n), cand;
  std::vector<int64_t> cell(n);
  for (int64_t b = 0; b < nb; ++b) {
    const T* pos = pos_b.typed_data() + b * n * 3;
    const int32_t* oldkey = oldkey_b.typed_data() + b * np;
    const T cut = cut_b.typed_data()[b];
    int32_t* ii = idx_r->typed_data() + b * 2 * np;
    int32_t* jj = ii + np;
    int32_t* key = key_r->typed_data() + b * np;
    int32_t* src = src_r->typed_data() + b * np;
    if (keep_b.typed_data()[b]) {
      for (int64_t k = 0; k < np; ++k) {
        const int64_t kk = oldkey[k];
        const bool pair = kk < pad;
        ii[k] = static_cast<int32_t>(pair ? kk / (n + 1) : n);
        jj[k] = static_cast<int32_t>(pair ? kk % (n + 1) : n);
        key[k] = static_cast<int32_t>(pair ? kk : pad);
        src[k] = pair ? static_cast<int32_t>(k) : -1;
      }
      over_r->typed_data()[b] = false;
      continue;
    }
    bool overflow = false;
    T lo[3], hi[3];
    for (int c = 0; c < 3; ++c) { lo[c] = pos[c]; hi[c] = pos[c]; }
    for (int64_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) {
        T x = pos[3 * i + c];
        if (!(x == x)) continue;  // NaN: the driver's NaN check reports it
        lo[c] = std::min(lo[c], x);
        hi[c] = std::max(hi[c], x);
      }
    // cells at least `cut` wide; at most ~ 64 n cells (a blown-up bed gets coarse cells)
    int64_t dim[3];
    T size[3];
    for (int c = 0; c < 3; ++c) {
      T ext = hi[c] - lo[c];
      if (!(ext == ext)) ext = 0;
      int64_t d = std::max<int64_t>(1, static_cast<int64_t>(ext / cut));
      d = std::min<int64_t>(d, 4 * static_cast<int64_t>(std::cbrt(double(n))) + 4);
      dim[c] = d;
      size[c] = ext > 0 ? ext / T(d) : T(1);
    }
    head.assign(dim[0] * dim[1] * dim[2], -1);
    int64_t cxyz[3];
    for (int64_t i = 0; i < n; ++i) {
      for (int c = 0; c < 3; ++c) {
        T x = pos[3 * i + c];
        int64_t q = (x == x) ? static_cast<int64_t>((x - lo[c]) / size[c]) : 0;
        cxyz[c] = std::min<int64_t>(std::max<int64_t>(q, 0), dim[c] - 1);
      }
      cell[i] = (cxyz[0] * dim[1] + cxyz[1]) * dim[2] + cxyz[2];
    }
    for (int64_t i = n - 1; i >= 0; --i) {  // linked lists per cell
      next[i] = head[cell[i]];
      head[cell[i]] = static_cast<int32_t>(i);
    }
    const T cut2 = cut * cut;
    int64_t count = 0, o = 0;
    for (int64_t i = 0; i < n; ++i) {
      const int64_t c = cell[i];
      const int64_t cz = c % dim[2], cy = (c / dim[2]) % dim[1], cx = c / (dim[1] * dim[2]);
      cand.clear();
      for (int64_t ax = std::max<int64_t>(cx - 1, 0); ax <= std::min(cx + 1, dim[0] - 1); ++ax)
        for (int64_t ay = std::max<int64_t>(cy - 1, 0); ay <= std::min(cy + 1, dim[1] - 1); ++ay)
          for (int64_t az = std::max<int64_t>(cz - 1, 0); az <= std::min(cz + 1, dim[2] - 1); ++az)
            for (int32_t j = head[(ax * dim[1] + ay) * dim[2] + az]; j >= 0; j = next[j]) {
              if (j <= i) continue;
              T dx = pos[3 * i] - pos[3 * j], dy = pos[3 * i + 1] - pos[3 * j + 1],
                dz = pos[3 * i + 2] - pos[3 * j + 2];
              if (dx * dx + dy * dy + dz * dz < cut2) cand.push_back(j);
            }
      std::sort(cand.begin(), cand.end());
      for (int32_t j : cand) {
        if (count < np) {
          const int64_t kk = i * (n + 1) + j;
          ii[count] = static_cast<int32_t>(i);
          jj[count] = j;
          key[count] = static_cast<int32_t>(kk);
          while (o < np && oldkey[o] < kk) ++o;  // old keys are sorted
          src[count] = (o < np && oldkey[o] == kk) ? static_cast<int32_t>(o) : -1;
        } else {
          overflow = true;
        }
        ++count;
      }
    }
    for (int64_t k = std::min(count, np); k < np; ++k) {
      ii[k] = static_cast<int32_t>(n);
      jj[k] = static_cast<int32_t>(n);
      key[k] = static_cast<int32_t>(pad);
      src[k] = -1;
    }
    over_r->typed_data()[b] = overflow;
  }
  return ffi::Error::Success();
}

}  // namespace

#define GEARPD_BIND(DT)                                                                       \
  ffi::Ffi::Bind()                                                                            \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::S32>>()                                                           \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::S32>>()                                                           \
      .Attr<int32_t>("law")                                                                   \
      .Attr<int32_t>("rolling")                                                               \
      .Attr<double>("eps_overlap")                                                            \
      .Attr<double>("eps_friction")                                                           \
      .Attr<int32_t>("coulomb")

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdContactsF64, Contacts<ffi::F64>, GEARPD_BIND(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdContactsF32, Contacts<ffi::F32>, GEARPD_BIND(ffi::F32));

#define GEARPD_BIND_BLOCK(DT)                                                                 \
  ffi::Ffi::Bind()                                                                            \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::S32>>()                                                           \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::S32>>()                                                           \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::S32>>()                                                           \
      .Attr<int32_t>("law")                                                                   \
      .Attr<int32_t>("rolling")                                                               \
      .Attr<double>("eps_overlap")                                                            \
      .Attr<double>("eps_friction")                                                           \
      .Attr<int32_t>("coulomb")                                                               \
      .Attr<int32_t>("frame")                                                                 \
      .Attr<int32_t>("carrier")                                                               \
      .Attr<int32_t>("weighted")

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockF64, Block<ffi::F64>, GEARPD_BIND_BLOCK(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockF32, Block<ffi::F32>, GEARPD_BIND_BLOCK(ffi::F32));

#define GEARPD_BIND_BLOCK_JVP(DT)                                                             \
  ffi::Ffi::Bind()                                                                            \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::S32>>()                                                           \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::S32>>()                                                           \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .RemainingArgs()                                                                        \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<ffi::S32>>()                                                           \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Ret<ffi::Buffer<DT>>()                                                                 \
      .Attr<int32_t>("law")                                                                   \
      .Attr<int32_t>("rolling")                                                               \
      .Attr<double>("eps_overlap")                                                            \
      .Attr<double>("eps_friction")                                                           \
      .Attr<int32_t>("coulomb")                                                               \
      .Attr<int32_t>("frame")                                                                 \
      .Attr<int32_t>("carrier")                                                               \
      .Attr<int32_t>("weighted")

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockJvpF64, BlockJvp<ffi::F64>, GEARPD_BIND_BLOCK_JVP(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockJvpF32, BlockJvp<ffi::F32>, GEARPD_BIND_BLOCK_JVP(ffi::F32));

#define GEARPD_BIND_REBUILD(DT)                                                               \
  ffi::Ffi::Bind()                                                                            \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::S32>>()                                                           \
      .Arg<ffi::Buffer<DT>>()                                                                 \
      .Arg<ffi::Buffer<ffi::PRED>>()                                                          \
      .Ret<ffi::Buffer<ffi::S32>>()                                                           \
      .Ret<ffi::Buffer<ffi::S32>>()                                                           \
      .Ret<ffi::Buffer<ffi::S32>>()                                                           \
      .Ret<ffi::Buffer<ffi::PRED>>()

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdRebuildF64, Rebuild<ffi::F64>, GEARPD_BIND_REBUILD(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdRebuildF32, Rebuild<ffi::F32>, GEARPD_BIND_REBUILD(ffi::F32));
