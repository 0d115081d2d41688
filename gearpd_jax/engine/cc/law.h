// The contact laws (gearpd_jax.dem.contact): one contact's forces, torques, history and energies.
#pragma once

#include "vec.h"

namespace {

// gearpd_jax.dem.smooth.smooth_relu / smooth_saturation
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
  if (law == kLaw_HertzMindlin) {
    T rd = p.r_eff * d;
    T sqrt_rd = rd > 0 ? sqrt(rd) : T(0);
    T s_n = T(2) * p.e_star * sqrt_rd;
    k_t = T(8) * p.g_star * sqrt_rd;
    f_el = T(4.0 / 3.0) * p.e_star * sqrt_rd * d;
    T sm = s_n * p.m_eff, km = k_t * p.m_eff;
    gamma_n = T(-2 * kSqrt56) * L.beta * (sm > 0 ? sqrt(sm) : T(0));
    gamma_t = T(-2 * kSqrt56) * L.beta * (km > 0 ? sqrt(km) : T(0));
    u_n = T(8.0 / 15.0) * p.e_star * sqrt_rd * d * d;
  } else if (law == kLaw_LinearSpringDashpot) {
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
  if (sw.law == kLaw_HertzMindlin) {
    GEARPD_LAW(kLaw_HertzMindlin)
  } else if (sw.law == kLaw_LinearSpringDashpot) {
    GEARPD_LAW(kLaw_LinearSpringDashpot)
  } else {
    GEARPD_LAW(kLaw_TabulatedSpringDashpot)
  }
#undef GEARPD_LAW
}

// One contact with the law's switches read at run time (the scalar loops of the dual numbers).
template <typename T>
__attribute__((always_inline)) inline Out<T> contact(const Law<T>& L, const Props<T>& p, T delta,
                                                     V3<T> n, V3<T> v_rel, V3<T> w_rel, V3<T> xi) {
  return contact_k<0, false, false, false, true>(L, p, delta, n, v_rel, w_rel, xi);
}

}  // namespace
