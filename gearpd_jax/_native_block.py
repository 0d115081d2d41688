"""A block of velocity-Verlet steps in the native kernel (CPU).

:func:`gearpd_jax._integrate.run_blocks` runs ``model.rebuild_every`` steps between pair-list
rebuilds. With the native kernel the whole block — kicks, drift, contacts, body forces, the
carrier, the energy ledger — is one FFI call (``Block`` in ``_native/contacts.cc``), so XLA's
per-step kernels are gone. Its specification is the JAX step (:func:`gearpd_jax._integrate.step`
``rebuild_every`` times with ``kernel="jax"``), and the block is a ``jax.custom_jvp`` whose tangent
rule differentiates that JAX block: forward rollouts run native, ``jvp``/``grad`` (and
checkpointing, ``vmap``) behave exactly as with the JAX kernel.

The frame's kinematics (θ, ω, α, a_hole) at the block's step times are tabulated in JAX first,
so any :class:`~gearpd_jax.AbstractExcitation` works unchanged.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _native
from ._carrier import CarrierState
from ._forces import PARAMS, _LAW_IDS, _param_values, native_supports
from ._ledger import Ledger

_FRAMES = {"full": 0, "paper": 1}


def block_supported(model) -> bool:
    """Whether :func:`native_block` runs this model (native kernel selected and applicable)."""
    dtype = model.radius.dtype
    return (_native.resolve(model.kernel) == "native" and native_supports(model)
            and dtype in (jnp.float32, jnp.float64) and model.frame in _FRAMES)


def _kinematics_table(model, t0, k, dtype):
    ts = t0 + model.dt * jnp.arange(1, k + 1, dtype=dtype)
    kin = jax.vmap(model.excitation.kinematics)(ts)
    acc = jnp.broadcast_to(kin.accel, (k, 3))
    cols = [jnp.broadcast_to(kin.theta, (k,)), jnp.broadcast_to(kin.omega, (k,)),
            jnp.broadcast_to(kin.alpha, (k,))]
    return jnp.concatenate([jnp.stack(cols, axis=1), acc], axis=1).astype(dtype)


def _call(model, s):
    from ._integrate import Forces, State

    dtype = s.pos.dtype
    n = model.n
    k = model.rebuild_every
    f = s.forces
    forces = jnp.concatenate([f.f_el, f.f_nd, f.f_t, f.tq_t, f.tq_roll, f.f_body, f.tq_body], 1)
    led = s.ledger
    c = s.carrier
    scal = jnp.stack([jnp.asarray(x, dtype) for x in (
        s.t, c.z, c.zdot, c.zddot, s.u_n, s.u_t, led.dissip_normal, led.dissip_tangential,
        led.dissip_rolling, led.work_body, led.carrier_a2, led.max_overlap_ratio)])
    cnt = jnp.stack([led.collisions_pp, led.collisions_pw]).astype(jnp.int32)
    pv = _param_values(model)
    car = model.carrier
    extra = [model.gravity, model.cavity.pitch_radius, model.cavity.angle,
             1.0 if car is None else car.mass, 0.0 if car is None else car.stiffness,
             0.0 if car is None else car.damping]
    par = jnp.stack([jnp.asarray(pv[q], dtype) for q in PARAMS] + [jnp.asarray(x, dtype) for x in extra])
    kin = _kinematics_table(model, s.t, k, dtype)
    occ = model.occupancy
    occ = jnp.ones((n,), dtype) if occ is None else occ.astype(dtype)
    p = s.pairs
    sd = jax.ShapeDtypeStruct
    npair = p.xi.shape[0]
    res = (sd((n, 3), dtype), sd((n, 3), dtype), sd((n, 3), dtype), sd((n, 21), dtype),
           sd((npair, 3), dtype), sd((npair,), bool), sd((n,), dtype), sd((n, 3, 3), dtype),
           sd((n, 3), bool), sd((12,), dtype), sd((2,), jnp.int32))
    call = jax.ffi.ffi_call(_native.target("Block", dtype), res, vmap_method="broadcast_all")
    law = model.law
    out = call(s.pos, s.vel, s.angvel, forces, model.radius.astype(dtype),
               model.mass.astype(dtype), model.inertia.astype(dtype), occ,
               p.idx.astype(jnp.int32), p.xi, p.touching, p.path.astype(dtype), s.wall_xi,
               s.wall_touching, scal, cnt, par, kin,
               law=np.int32(_LAW_IDS[type(law)]), rolling=np.int32(bool(law.rolling)),
               eps_overlap=np.float64(law.overlap_smoothing),
               eps_friction=np.float64(law.friction_smoothing),
               frame=np.int32(_FRAMES[model.frame]), carrier=np.int32(car is not None),
               weighted=np.int32(model.occupancy is not None))
    pos, vel, angvel, fo, xi, touching, path, wall_xi, wall_touching, sc, cn = out
    forces = Forces(*(fo[:, 3 * q:3 * q + 3] for q in (0, 1, 2, 5, 3, 4, 6)))
    like = lambda x, ref: x.astype(jnp.asarray(ref).dtype)  # noqa: E731
    pairs = eqx.tree_at(lambda q: (q.xi, q.touching, q.path), p, (xi, touching, like(path, p.path)))
    carrier = CarrierState(like(sc[1], c.z), like(sc[2], c.zdot), like(sc[3], c.zddot))
    ledger = Ledger(like(sc[6], led.dissip_normal), like(sc[7], led.dissip_tangential),
                    like(sc[8], led.dissip_rolling), like(sc[9], led.work_body),
                    like(cn[0], led.collisions_pp), like(cn[1], led.collisions_pw),
                    like(sc[10], led.carrier_a2), like(sc[11], led.max_overlap_ratio),
                    led.overflow, led.skin_violation)
    return State(like(sc[0], s.t), pos, vel, angvel, forces, pairs, wall_xi, wall_touching,
                 carrier, like(sc[4], s.u_n), like(sc[5], s.u_t), ledger)


def reference_block(model, s):
    """The block's specification: ``model.rebuild_every`` JAX steps."""
    from ._integrate import step

    ref = dataclasses.replace(model, kernel="jax")
    return jax.lax.fori_loop(0, model.rebuild_every, lambda i, x: step(ref, x), s)


@jax.custom_jvp
def native_block(model, s):
    """``model.rebuild_every`` steps from state ``s`` in one native call (see module doc)."""
    return _call(model, s)


@native_block.defjvp
def _native_block_jvp(primals, tangents):
    out = native_block(*primals)
    _, tan = jax.jvp(reference_block, primals, tangents)
    return out, tan
