// The pair-list rebuild by a cell list (gearpd_jax.dem.pairs.rebuild is the reference).
#pragma once

#include "common.h"

namespace {

// Half pair list of every pair closer than the cutoff, sorted by key i (n + 1) + j (i < j),
// padded with (n, n) and key n (n + 1) + n; src[k] is the slot of the same pair in the old
// (sorted) list, or -1. Cell list over the positions' bounding box, cells >= cutoff.
// gearpd_jax.dem.pairs.rebuild (jax-md's cell list + sort + history lookup) is the reference.
// keep[b]: the old list is still complete (no particle travelled far since it was built; the
// caller decides, see gearpd_jax.engine.rebuild.rebuild_native): it is returned as it is (src the identity).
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
