// Forward-mode dual numbers and the primal value of a number (the branches' tests).
#pragma once

#include "common.h"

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

}  // namespace
