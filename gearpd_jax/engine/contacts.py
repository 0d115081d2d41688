"""All contacts of one instant in the native kernel (``Contacts`` in ``cc/``), one C++ loop.

The call is a ``jax.custom_jvp`` whose tangent rule differentiates the specification,
:func:`gearpd_jax.dem.forces.contacts_reference`: ``jvp``, ``grad``, ``vmap`` and
``jax.checkpoint`` behave as with the pure-JAX kernel; the forward pass is the kernel's, the
tangents (and reverse-mode cotangents) the reference's. Under differentiation the reference's
primal runs as well, so gradients do not get faster; plain rollouts do.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from gearpd_jax.dem.forces import Contacts, contacts_reference, param_values
from gearpd_jax.engine import build as _native
from gearpd_jax.engine import layout as L


def supports(model) -> bool:
    """Whether the native kernel implements this model's law, parameter shapes and frame."""
    if type(model.law).__name__ not in L.LAWS or model.frame not in L.FRAMES:
        return False
    if model.radius.dtype not in (jnp.float32, jnp.float64):
        return False
    return all(jnp.ndim(v) == 0 for v in param_values(model).values())


def law_attrs(law) -> dict:
    """The FFI attributes of a contact law (its switches)."""
    return dict(law=np.int32(L.LAWS[type(law).__name__]), rolling=np.int32(bool(law.rolling)),
                eps_overlap=np.float64(law.overlap_smoothing),
                eps_friction=np.float64(law.friction_smoothing),
                coulomb=np.int32(L.COULOMB[law.coulomb]))


def param_vector(model, dtype):
    """The contact-parameter vector in :data:`layout.PARAMS` order."""
    pv = param_values(model)
    return jnp.stack([jnp.asarray(pv[k], dtype) for k in L.PARAMS])


def _ffi(law, dtype, arrays):
    pos, xi = arrays[0], arrays[8]
    n, p = pos.shape[0], xi.shape[0]
    sd = jax.ShapeDtypeStruct
    res = (sd((n, 3 * L.CONTACT_FORCES), dtype), sd((p, 3), dtype), sd((p,), bool),
           sd((n, 3, 3), dtype), sd((n, 3), bool), sd((len(L.SUMS),), dtype),
           sd((len(L.COUNTS),), jnp.int32))
    call = jax.ffi.ffi_call(_native.target("Contacts", dtype), res, vmap_method="broadcast_all")
    return call(*arrays, **law_attrs(law))


def _unpack(outs) -> Contacts:
    forces, xi, touch, wxi, wtouch, fsum, isum = outs
    rows = {name: forces[:, L.force_columns(name)] for name in L.FORCES[:L.CONTACT_FORCES]}
    sums = dict(zip(L.SUMS, fsum)) | dict(zip(L.COUNTS, isum))
    return Contacts(rows["f_el"], rows["f_nd"], rows["f_t"], rows["tq_t"], rows["tq_roll"], xi,
                    touch, wxi, wtouch, sums["u_n"], sums["u_t"], sums["max_overlap_ratio"],
                    sums["wall_force_y"], sums["new_pp"], sums["new_pw"])


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _native_contacts(law, has_occ, pos, vel, angvel, r, m, inertia, occ, idx, xi, touching,
                     wall_xi, wall_touching, par):
    arrays = (pos, vel, angvel, r, m, inertia, occ, idx, xi, touching, wall_xi, wall_touching, par)
    return _unpack(_ffi(law, pos.dtype, arrays))


class _Walls(NamedTuple):  # what wall_geometry reads of a Cavity
    radius: Array
    depth: Array


def _reference_flat(law, has_occ, pos, vel, angvel, r, m, inertia, occ, idx, xi, touching,
                    wall_xi, wall_touching, par):
    pd = {k: par[q] for q, k in enumerate(L.PARAMS)}
    cav = _Walls(pd["cavity_radius"], pd["cavity_depth"])
    return contacts_reference(law, cav, pd, pos, vel, angvel, r, m, inertia,
                              occ if has_occ else None, idx, xi, touching, wall_xi, wall_touching)


@_native_contacts.defjvp
def _native_contacts_jvp(law, has_occ, primals, tangents):
    out = _native_contacts(law, has_occ, *primals)
    _, tan = jax.jvp(functools.partial(_reference_flat, law, has_occ), primals, tangents)
    return out, tan


def contacts(model, pos, vel, angvel, idx, xi, touching, wall_xi, wall_touching) -> Contacts:
    """:func:`gearpd_jax.dem.forces.contacts` by the native kernel (same arguments, same result)."""
    dtype = pos.dtype
    occ = model.occupancy
    has_occ = occ is not None
    occ = jnp.ones((model.n,), dtype) if occ is None else occ.astype(dtype)
    return _native_contacts(model.law, has_occ, pos, vel, angvel, model.radius.astype(dtype),
                            model.mass.astype(dtype), model.inertia.astype(dtype), occ,
                            idx.astype(jnp.int32), xi, touching, wall_xi, wall_touching,
                            param_vector(model, dtype))
