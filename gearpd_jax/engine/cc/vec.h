// Three-vectors and the gradient-safe primitives of gearpd_jax.dem.smooth.
#pragma once

#include "dual.h"

namespace {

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

}  // namespace
