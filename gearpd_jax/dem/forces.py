"""All contact forces of one instant: particle pairs and the hole's walls.

:func:`contacts_reference` gathers over the pair list, evaluates the vectorised law of
:mod:`gearpd_jax.dem.contact` and scatters back, in pure JAX: the specification and the
differentiable path. :func:`contacts` applies it to a :class:`~gearpd_jax.dem.model.Model`;
:mod:`gearpd_jax.engine.contacts` computes the same :class:`Contacts` in one C++ loop (the
rollout's backend chooses, :func:`gearpd_jax.rollout.resolve_backend`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from gearpd_jax.dem.cavity import wall_geometry
from gearpd_jax.dem.contact import (
    ContactGeometry,
    ContactProps,
    TabulatedSpringDashpot,
)
from gearpd_jax.dem.smooth import safe_div, safe_norm


class Contacts(NamedTuple):
    """Per-particle sums (N, 3): elastic, normal-damping and tangential forces (N), tangential
    and rolling torques (N·m); new pair and wall histories (m) and touching flags; stored
    normal/tangential energies (J), the largest δ/R* of a live contact, the force of the particles
    on the walls along y (N), and the numbers of new pair and wall contacts."""

    f_el: Array
    f_nd: Array
    f_t: Array
    tq_t: Array
    tq_roll: Array
    pair_xi: Array
    pair_touching: Array
    wall_xi: Array
    wall_touching: Array
    u_n: Array
    u_t: Array
    max_overlap_ratio: Array
    wall_force_y: Array
    new_pp: Array
    new_pw: Array


def _cross(a, b):
    return jnp.cross(a, b)


def contacts_reference(law, cavity, par: dict, pos, vel, angvel, r, m, inertia, occ, idx, xi,
                       touching, wall_xi, wall_touching) -> Contacts:
    """Pure-JAX contact forces (the specification). ``occ`` (N,) slot weights or None."""
    n = pos.shape[0]
    i, j = idx[0], idx[1]
    valid = j < n
    ic = jnp.minimum(i, n - 1)
    jc = jnp.minimum(j, n - 1)
    # One packed gather per side.
    packed = jnp.concatenate([pos, vel, angvel, r[:, None], m[:, None], inertia[:, None]], axis=1)
    gi, gj = packed[ic], packed[jc]
    dvec = gi[:, 0:3] - gj[:, 0:3]
    dist = safe_norm(dvec)
    nrm = dvec * safe_div(1.0, dist)[:, None]
    ri, rj = gi[:, 9], gj[:, 9]
    delta = jnp.where(valid, ri + rj - dist, -1.0)
    # Lever arms to the contact point in the middle of the overlap: they add up to the centre
    # distance, so contact torques conserve angular momentum exactly.
    half = 0.5 * jnp.maximum(delta, 0.0)
    li, lj = ri - half, rj - half
    vi, vj, wi, wj = gi[:, 3:6], gj[:, 3:6], gi[:, 6:9], gj[:, 6:9]
    v_rel = vi - vj + _cross(wi, -li[:, None] * nrm) - _cross(wj, lj[:, None] * nrm)
    mi, mj = gi[:, 10], gj[:, 10]
    ii, ij = gi[:, 11], gj[:, 11]
    props = ContactProps(
        r_eff=ri * rj / (ri + rj), m_eff=mi * mj / (mi + mj), e_star=par["e_pp"],
        g_star=par["g_pp"], kt_ratio=par["kt_pp"], beta=par["beta"], mu=par["mu"],
        mu_roll=par["mu_roll"], i_eff=ii * ij / (ii + ij),
    )
    out = law(ContactGeometry(delta, nrm, v_rel, wi - wj), props, xi, par["dt"])
    n_x_ft = _cross(nrm, out.f_t)
    seg = n + 1
    # One packed scatter per side: [f_el, f_nd, f_t, tq_t, tq_roll] on i, and on j.
    on_i = jnp.concatenate([out.f_el, out.f_nd, out.f_t, -li[:, None] * n_x_ft, out.tq_roll], axis=1)
    on_j = jnp.concatenate([-out.f_el, -out.f_nd, -out.f_t, -lj[:, None] * n_x_ft, -out.tq_roll], axis=1)
    if occ is not None:  # design relaxation (see Model.occupancy): force on i scaled by w_j
        w_i, w_j = occ[ic], occ[jc]
        on_i, on_j = on_i * w_j[:, None], on_j * w_i[:, None]
    summed = jax.ops.segment_sum(on_i, i, seg)[:n] + jax.ops.segment_sum(on_j, j, seg)[:n]
    f_el, f_nd, f_t, tq_t, tq_roll = (summed[:, 3 * k:3 * k + 3] for k in range(5))
    pair_touching = out.touching & valid
    if occ is None:
        new_pp = jnp.sum(pair_touching & ~touching)
        u_n = jnp.sum(out.u_n)
        u_t = jnp.sum(out.u_t)
        max_ov = jnp.max(out.overlap_ratio, initial=0.0)
    else:
        w_ij = w_i * w_j
        new_pp = jnp.sum(pair_touching & ~touching & (w_ij > 0))
        u_n = jnp.sum(w_ij * out.u_n)
        u_t = jnp.sum(w_ij * out.u_t)
        max_ov = jnp.max(jnp.where(w_ij > 0, out.overlap_ratio, 0.0), initial=0.0)

    # -- walls: the same kernel, R* = R_i, m* = m_i -----------------------------------------
    wd, wn = wall_geometry(cavity, pos, r)
    rw = jnp.broadcast_to(r[:, None], wd.shape)
    lw = rw - 0.5 * jnp.maximum(wd, 0.0)
    vw = vel[:, None, :] + _cross(angvel[:, None, :], -lw[..., None] * wn)
    ww = jnp.broadcast_to(angvel[:, None, :], wn.shape)
    wprops = ContactProps(
        r_eff=rw, m_eff=jnp.broadcast_to(m[:, None], wd.shape), e_star=par["e_pw"],
        g_star=par["g_pw"], kt_ratio=par["kt_pw"], beta=par["beta"], mu=par["mu"],
        mu_roll=par["mu_roll"], i_eff=jnp.broadcast_to(inertia[:, None], wd.shape),
    )
    wout = law(ContactGeometry(wd, wn, vw, ww), wprops, wall_xi, par["dt"])
    f_el = f_el + jnp.sum(wout.f_el, axis=1)
    f_nd = f_nd + jnp.sum(wout.f_nd, axis=1)
    f_t = f_t + jnp.sum(wout.f_t, axis=1)
    tq_t = tq_t + jnp.sum(-lw[..., None] * _cross(wn, wout.f_t), axis=1)
    tq_roll = tq_roll + jnp.sum(wout.tq_roll, axis=1)
    f_wall_y = wout.f_el[..., 1] + wout.f_nd[..., 1] + wout.f_t[..., 1]
    if occ is None:
        new_pw = jnp.sum(wout.touching & ~wall_touching)
        u_n = u_n + jnp.sum(wout.u_n)
        u_t = u_t + jnp.sum(wout.u_t)
        max_ov = jnp.maximum(max_ov, jnp.max(wout.overlap_ratio, initial=0.0))
        f_p = -jnp.sum(f_wall_y)
    else:
        w_w = occ[:, None]
        new_pw = jnp.sum(wout.touching & ~wall_touching & (w_w > 0))
        u_n = u_n + jnp.sum(w_w * wout.u_n)
        u_t = u_t + jnp.sum(w_w * wout.u_t)
        max_ov = jnp.maximum(max_ov, jnp.max(jnp.where(w_w > 0, wout.overlap_ratio, 0.0), initial=0.0))
        f_p = -jnp.sum(occ[:, None] * f_wall_y)
    return Contacts(f_el, f_nd, f_t, tq_t, tq_roll, out.xi, pair_touching, wout.xi,
                    wout.touching, u_n, u_t, max_ov, f_p, new_pp.astype(jnp.int32),
                    new_pw.astype(jnp.int32))


def param_values(model) -> dict:
    """The contact law's parameters for ``model`` by name (arrays, traced where the model is).

    Under :class:`TabulatedSpringDashpot` the slots ``e_*``, ``g_*`` and ``kt_*`` hold Table 4's
    k_n, c_n and k_s/k_n at the bed's (monodisperse) diameter; otherwise the effective moduli
    E*, G* and the tangential ratio of the material pair."""
    if isinstance(model.law, TabulatedSpringDashpot):
        from gearpd_jax.dem.table4 import coefficients  # noqa: PLC0415

        k_n, k_s, c_n = coefficients(2.0 * jnp.mean(model.radius), jnp)
        e_pp = e_pw = k_n
        g_pp = g_pw = c_n
        kt_pp = kt_pw = k_s / k_n
    else:
        e_pp, g_pp, kt_pp = model.pp_moduli()
        e_pw, g_pw, kt_pw = model.pw_moduli()
    c = model.cavity
    return dict(e_pp=e_pp, g_pp=g_pp, kt_pp=kt_pp, e_pw=e_pw, g_pw=g_pw, kt_pw=kt_pw,
                beta=model.beta, mu=model.friction, mu_roll=model.rolling_friction, dt=model.dt,
                cavity_radius=c.radius, cavity_depth=c.depth)


def contacts(model, pos, vel, angvel, idx, xi, touching, wall_xi, wall_touching) -> Contacts:
    """All contact forces of ``model`` at one instant, in pure JAX (the specification)."""
    return contacts_reference(model.law, model.cavity, param_values(model), pos, vel, angvel,
                              model.radius, model.mass, model.inertia, model.occupancy, idx,
                              xi, touching, wall_xi, wall_touching)
