"""A block of velocity-Verlet steps in the native kernel (CPU).

:func:`gearpd_jax.dem.integrate.run_blocks` runs ``model.rebuild_every`` steps between pair-list
rebuilds. With the native kernel the whole block — kicks, drift, contacts, body forces, the
carrier, the energy ledger — is one FFI call (``Block``, ``cc/block.h``), so XLA's
per-step kernels are gone. Its specification is the JAX step (:func:`gearpd_jax.dem.integrate.step`
``rebuild_every`` times on the JAX backend), and the block is a ``jax.custom_jvp``. Its tangent
rule, by the backend's ``tangent`` (:class:`~gearpd_jax.engine.backend.NativeBackend`):

* ``"reference"`` (default): the jvp of that JAX block, so ``jvp``/``grad`` (and checkpointing,
  ``vmap``) behave exactly as with the JAX kernel, at the JAX kernel's cost (~100x a native
  forward run);
* ``"native"``: ``BlockJvp``, the same C++ steps on dual numbers: the block's outputs and their
  tangents in K directions from one pass (branches on the primals as in JAX's jvp; the primal is
  the dual pass's, equal to the forward block's to rounding). A ``custom_vmap`` turns a vmap over
  tangents alone (``jacfwd``, or ``vmap`` of ``jvp`` with ``out_axes=None`` for the value) into
  directions of one call, with the primal left unbatched, so the value and K derivatives cost one
  pass (~1.5 forward runs for one direction, ~2 for three at N = 29 and N = 304,
  docs/performance.md); any other vmap (ensemble members) becomes members of the call. Forward mode
  only (``jvp``, ``jacfwd``, ``vmap`` of them): JAX cannot transpose an FFI call, so ``grad`` /
  ``vjp`` need ``"reference"``. (``jax.custom_derivatives.linear_call`` would give the native
  tangent a reference transpose, but JAX has no vmap rule for it, and with one registered here
  grad-of-vmap-of-scan still failed; not used.)

The frame's kinematics (θ, ω, α, a_hole) at the block's step times are tabulated in JAX first,
so any :class:`~gearpd_jax.AbstractExcitation` works unchanged.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap

from gearpd_jax.dem.carrier import CarrierState
from gearpd_jax.dem.forces import param_values
from gearpd_jax.dem.integrate import JAX, Forces, State, step
from gearpd_jax.dem.ledger import Ledger
from gearpd_jax.engine import build as _native
from gearpd_jax.engine import layout as L
from gearpd_jax.engine.contacts import law_attrs


def _kinematics_table(model, t0, k, dtype):
    ts = t0 + model.dt * jnp.arange(1, k + 1, dtype=dtype)
    kin = jax.vmap(model.excitation.kinematics)(ts)
    acc = jnp.broadcast_to(kin.accel, (k, 3))
    cols = [jnp.broadcast_to(kin.theta, (k,)), jnp.broadcast_to(kin.omega, (k,)),
            jnp.broadcast_to(kin.alpha, (k,))]
    return jnp.concatenate([jnp.stack(cols, axis=1), acc], axis=1).astype(dtype)


def _inputs(model, s):
    """Block's floating inputs (the 14 its tangent kernel differentiates) and the others."""
    dtype = s.pos.dtype
    n = model.n
    f = s.forces
    forces = jnp.concatenate([getattr(f, name) for name in L.FORCES], 1)
    led = s.ledger
    c = s.carrier
    values = dict(t=s.t, z=c.z, zdot=c.zdot, zddot=c.zddot, u_n=s.u_n, u_t=s.u_t,
                  dissip_normal=led.dissip_normal, dissip_tangential=led.dissip_tangential,
                  dissip_rolling=led.dissip_rolling, work_body=led.work_body,
                  carrier_a2=led.carrier_a2, max_overlap_ratio=led.max_overlap_ratio)
    scal = jnp.stack([jnp.asarray(values[k], dtype) for k in L.SCALARS])
    cnt = jnp.stack([led.collisions_pp, led.collisions_pw]).astype(jnp.int32)
    pv = param_values(model)
    car = model.carrier
    pv |= dict(gravity=model.gravity, pitch_radius=model.cavity.pitch_radius,
               angle=model.cavity.angle, carrier_mass=1.0 if car is None else car.mass,
               carrier_stiffness=0.0 if car is None else car.stiffness,
               carrier_damping=0.0 if car is None else car.damping)
    par = jnp.stack([jnp.asarray(pv[q], dtype) for q in (*L.PARAMS, *L.BLOCK_PARAMS)])
    kin = _kinematics_table(model, s.t, model.rebuild_every, dtype)
    occ = model.occupancy
    occ = jnp.ones((n,), dtype) if occ is None else occ.astype(dtype)
    p = s.pairs
    floats = (s.pos, s.vel, s.angvel, forces, model.radius.astype(dtype), model.mass.astype(dtype),
              model.inertia.astype(dtype), occ, p.xi, p.path.astype(dtype), s.wall_xi, scal, par, kin)
    others = (p.idx.astype(jnp.int32), p.touching, s.wall_touching, cnt)
    return floats, others


def _block_args(floats, others):
    pos, vel, angvel, forces, r, m, inertia, occ, xi, path, wxi, scal, par, kin = floats
    idx, touching, wall_touching, cnt = others
    return (pos, vel, angvel, forces, r, m, inertia, occ, idx, xi, touching, path, wxi,
            wall_touching, scal, cnt, par, kin)


def _attrs(model):
    return law_attrs(model.law) | dict(
        frame=np.int32(L.FRAMES[model.frame]), carrier=np.int32(model.carrier is not None),
        weighted=np.int32(model.occupancy is not None))


def _float_shapes(model, s):
    """Shapes of Block's 8 floating outputs (pos, vel, angvel, forces, xi, path, wall_xi, scal)."""
    dtype = s.pos.dtype
    n, npair = model.n, s.pairs.xi.shape[0]
    sd = jax.ShapeDtypeStruct
    return (sd((n, 3), dtype), sd((n, 3), dtype), sd((n, 3), dtype), sd((n, 3 * len(L.FORCES)), dtype),
            sd((npair, 3), dtype), sd((n,), dtype), sd((n, 3, 3), dtype), sd((len(L.SCALARS),), dtype))


def _state(model, s, fl, ints):
    """The block's State from its 8 floating outputs ``fl`` and (touching, wall_touching, counts)."""
    pos, vel, angvel, fo, xi, path, wall_xi, sc = fl
    touching, wall_touching, cn = ints
    p, c, led = s.pairs, s.carrier, s.ledger
    forces = Forces(**{name: fo[:, L.force_columns(name)] for name in L.FORCES})
    like = lambda x, ref: x.astype(jnp.asarray(ref).dtype)  # noqa: E731
    v = {k: sc[q] for q, k in enumerate(L.SCALARS)}
    pairs = eqx.tree_at(lambda q: (q.xi, q.touching, q.path), p, (xi, touching, like(path, p.path)))
    carrier = CarrierState(like(v["z"], c.z), like(v["zdot"], c.zdot), like(v["zddot"], c.zddot))
    ledger = Ledger(like(v["dissip_normal"], led.dissip_normal),
                    like(v["dissip_tangential"], led.dissip_tangential),
                    like(v["dissip_rolling"], led.dissip_rolling),
                    like(v["work_body"], led.work_body),
                    like(cn[0], led.collisions_pp), like(cn[1], led.collisions_pw),
                    like(v["carrier_a2"], led.carrier_a2),
                    like(v["max_overlap_ratio"], led.max_overlap_ratio),
                    led.overflow, led.skin_violation)
    return State(like(v["t"], s.t), pos, vel, angvel, forces, pairs, wall_xi, wall_touching,
                 carrier, like(v["u_n"], s.u_n), like(v["u_t"], s.u_t), ledger)


def _call(model, s):
    dtype = s.pos.dtype
    n, npair = model.n, s.pairs.xi.shape[0]
    sd = jax.ShapeDtypeStruct
    fshapes = _float_shapes(model, s)
    res = (*fshapes[:5], sd((npair,), bool), fshapes[5], fshapes[6], sd((n, 3), bool), fshapes[7],
           sd((2,), jnp.int32))
    call = jax.ffi.ffi_call(_native.target("Block", dtype), res, vmap_method="broadcast_all")
    floats, others = _inputs(model, s)
    out = call(*_block_args(floats, others), **_attrs(model))
    pos, vel, angvel, fo, xi, touching, path, wall_xi, wall_touching, sc, cn = out
    return _state(model, s, (pos, vel, angvel, fo, xi, path, wall_xi, sc), (touching, wall_touching, cn))


def reference_block(model, s):
    """The block's specification: ``model.rebuild_every`` pure-JAX steps."""
    return jax.lax.fori_loop(0, model.rebuild_every, lambda i, x: step(model, x, JAX), s)


# -- the tangent ------------------------------------------------------------------------------
# model.tangent == "native": forward mode runs BlockJvp (the block on dual numbers,
# cc/block.h), the value and all directions in one pass. An FFI call has no transpose, so reverse mode
# (grad, vjp) needs model.tangent == "reference" (the default): the tangent is then the jvp of
# the pure-JAX reference, which JAX can transpose.


def _jvp_kernel(model, dtype):
    """``g((floats, others), tangents) -> (Block's 11 outputs, the 8 output tangents)``: one
    BlockJvp call, members on a leading axis M of every primal input and output, K directions
    after it in the tangents, (M, K, ...). A ``custom_vmap``: a vmap over tangents alone (jacfwd's
    directions) becomes more directions of the same call, with the primal outputs left unbatched
    (one primal pass for all directions); any other vmap becomes more members."""
    attrs = _attrs(model)
    target = _native.target("BlockJvp", dtype)

    @custom_vmap
    def g(prim, tans):
        floats, others = prim
        sd = jax.ShapeDtypeStruct
        m = floats[0].shape[0]
        res = tuple(sd(x.shape, x.dtype) for x in (*floats[:4], floats[8], others[1], floats[9],
                                                 floats[10], others[2], floats[11], others[3]))
        res += tuple(sd(tans[q].shape[:2] + floats[q].shape[1:], floats[q].dtype)
                     for q in (0, 1, 2, 3, 8, 9, 10, 11))
        assert all(t.shape[0] == m and t.shape[1] == tans[0].shape[1] for t in tans)
        call = jax.ffi.ffi_call(target, res, vmap_method="broadcast_all")
        out = call(*_block_args(floats, others), *tans, **attrs)
        return tuple(out[:11]), tuple(out[11:])

    @g.def_vmap
    def _rule(size, in_batched, prim, tans):
        p_b, t_b = in_batched
        lead = lambda x, b: x if b else jnp.broadcast_to(x, (size,) + x.shape)
        if not any(jax.tree.leaves(p_b)):  # directions: (B, M, K, ...) -> (M, B K, ...)
            folded = tuple(jnp.moveaxis(lead(x, b), 0, 1) for x, b in zip(tans, t_b))
            folded = tuple(x.reshape((x.shape[0], -1) + x.shape[3:]) for x in folded)
            out, dout = g(prim, folded)
            dout = tuple(jnp.moveaxis(x.reshape((x.shape[0], size, -1) + x.shape[2:]), 1, 0)
                         for x in dout)
            return (out, dout), ((False,) * len(out), (True,) * len(dout))
        merge = lambda x, b: lead(x, b).reshape((-1,) + x.shape[2 if b else 1:])
        prim2 = jax.tree.map(merge, prim, p_b)
        out, dout = g(prim2, tuple(merge(x, b) for x, b in zip(tans, t_b)))
        split = lambda x: x.reshape((size, -1) + x.shape[1:])
        return (tuple(map(split, out)), tuple(map(split, dout))), \
            ((True,) * len(out), (True,) * len(dout))

    return g


def _native_jvp(model, s, t_model, t_s):
    """The block's output State and its tangent from one BlockJvp call (the primal as the dual
    pass computes it), for input tangents t_model, t_s."""
    floats, others = _inputs(model, s)
    _, dfloats = jax.jvp(lambda m, st: _inputs(m, st)[0], (model, s), (t_model, t_s))
    g = _jvp_kernel(model, s.pos.dtype)
    out, dout = g(jax.tree.map(lambda x: x[None], (floats, others)), tuple(x[None, None] for x in dfloats))
    pos, vel, angvel, fo, xi, touching, path, wall_xi, wall_touching, sc, cn = (x[0] for x in out)
    fl = (pos, vel, angvel, fo, xi, path, wall_xi, sc)
    state = _state(model, s, fl, (touching, wall_touching, cn))
    ints = (s.pairs.touching, s.wall_touching, jnp.zeros((2,), jnp.int32))
    zeros = tuple(jnp.zeros_like(x) for x in fl)
    _, t_state = jax.jvp(lambda f: _state(model, s, f, ints), (zeros,), (tuple(x[0, 0] for x in dout),))
    return state, t_state


TANGENTS = ("reference", "native")


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def native_block(tangent, model, s):
    """``model.rebuild_every`` steps from state ``s`` in one native call; ``tangent`` (one of
    :data:`TANGENTS`) says how it is differentiated (see the module doc)."""
    return _call(model, s)


@native_block.defjvp
def _native_block_jvp(tangent, primals, tangents):
    if tangent == "native":
        return _native_jvp(*primals, *tangents)
    out = native_block(tangent, *primals)
    _, tan = jax.jvp(reference_block, primals, tangents)
    return out, tan
