// gearpd-jax: all contact forces of one step in one pass (XLA FFI custom call, CPU).
//
// The specification is the pure-JAX reference, gearpd_jax.dem.forces.contacts_reference
// (particle pairs from the half pair list, then the three walls of the cylindrical hole), with
// the contact laws of gearpd_jax.dem.contact. Each contact is evaluated once and writes all its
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
//
// Sources: common.h (includes, the generated layout), dual.h, vec.h, law.h, pairs.h, walls.h,
// block.h, rebuild.h; this file holds the FFI handlers and their bindings.

#include "block.h"
#include "rebuild.h"

namespace {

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
           active_cut<T>(eps_ov), sat_m0(T(eps_fr)), coulomb == kCoulomb_liggghts};
    Sums<T> s = eval_contacts<T>(
        n, np, pos_b.typed_data() + b * n * 3, vel_b.typed_data() + b * n * 3,
        angvel_b.typed_data() + b * n * 3, r_b.typed_data() + b * n, m_b.typed_data() + b * n,
        inertia_b.typed_data() + b * n, occ_b.typed_data() + b * n, ii, ii + np, xi_o, touch_o,
        wxi_o, wtouch_o, par, L, forces_r->typed_data() + b * n * kContactCols);
    T* fsum = fsum_r->typed_data() + b * kNSums;
    int32_t* isum = isum_r->typed_data() + b * kNCounts;
    fsum[kSum_u_n] = s.u_n;
    fsum[kSum_u_t] = s.u_t;
    fsum[kSum_max_overlap_ratio] = s.max_ov;
    fsum[kSum_wall_force_y] = s.f_p;
    isum[kCount_new_pp] = s.new_pp;
    isum[kCount_new_pw] = s.new_pw;
  }
  return ffi::Error::Success();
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
  if (pos_b.element_count() != nb * n * 3 || forces_b.element_count() != nb * n * kForceCols ||
      xi_b.element_count() != nb * np * 3 || idx_b.element_count() != nb * 2 * np ||
      par_b.element_count() != nb * kNBlockPar || kin_b.element_count() != nb * nk * 6 ||
      scal_b.element_count() != nb * kNScal || cnt_b.element_count() != nb * 2 ||
      occ_b.element_count() != nb * n || wxi_b.element_count() != nb * n * 9)
    return ffi::Error::InvalidArgument("gearpd block: inconsistent shapes");

  for (int64_t b = 0; b < nb; ++b) {
    T* pos = pos_r->typed_data() + b * n * 3;
    T* vel = vel_r->typed_data() + b * n * 3;
    T* w = angvel_r->typed_data() + b * n * 3;
    T* F0 = forces_r->typed_data() + b * n * kForceCols;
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
    std::copy_n(forces_b.typed_data() + b * n * kForceCols, n * kForceCols, F0);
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
  if (pos_b.element_count() != nb * n * 3 || forces_b.element_count() != nb * n * kForceCols ||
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

}  // namespace

// The bindings GEARPD_BIND_* are generated from gearpd_jax/engine/layout.py (HANDLERS).

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdContactsF64, Contacts<ffi::F64>, GEARPD_BIND_CONTACTS(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdContactsF32, Contacts<ffi::F32>, GEARPD_BIND_CONTACTS(ffi::F32));

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockF64, Block<ffi::F64>, GEARPD_BIND_BLOCK(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockF32, Block<ffi::F32>, GEARPD_BIND_BLOCK(ffi::F32));

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockJvpF64, BlockJvp<ffi::F64>, GEARPD_BIND_BLOCKJVP(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdBlockJvpF32, BlockJvp<ffi::F32>, GEARPD_BIND_BLOCKJVP(ffi::F32));

XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdRebuildF64, Rebuild<ffi::F64>, GEARPD_BIND_REBUILD(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(GearpdRebuildF32, Rebuild<ffi::F32>, GEARPD_BIND_REBUILD(ffi::F32));
