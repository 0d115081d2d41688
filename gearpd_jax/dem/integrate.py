"""Force evaluation, the velocity-Verlet step, and the scan that owns the time loop.

Step (velocity Verlet, translation and rotation; damping and friction see the half-step
velocities, as in LIGGGHTS):

1. kick  v½ = v + ½ dt F/m,  ω½ = ω + ½ dt T/I  (carrier likewise);
2. drift x' = x + dt v½ (spin enters only through the contact velocities);
3. forces F'(x', v½, ω½, t + dt): contacts, walls, body forces, carrier;
4. kick  v' = v½ + ½ dt F'/m.

The loop is ``lax.scan`` over blocks of ``rebuild_every`` steps: each block starts with a forced
pair-list rebuild, and each block is ``jax.checkpoint``-ed so reverse mode stores one state per
block, not per step.

A :class:`Backend` says how contacts, rebuilds and blocks are computed. :data:`JAX` (this module)
is the specification; :mod:`gearpd_jax.engine` supplies the native one, and
:func:`gearpd_jax.rollout.resolve_backend` picks between them once per rollout.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from gearpd_jax.dem import pairs as _pairs
from gearpd_jax.dem.carrier import CarrierState, base_accel
from gearpd_jax.dem.cavity import N_WALLS
from gearpd_jax.dem.forces import Contacts, contacts
from gearpd_jax.dem.frame import body_acceleration, euler_angular_acceleration
from gearpd_jax.dem.ledger import Ledger, trapezoid_work
from gearpd_jax.dem.model import Model
from gearpd_jax.dem.smooth import safe_norm


class Forces(eqx.Module):
    """Per-particle forces (N, 3) in N and torques (N, 3) in N·m, by category."""

    f_el: Array
    f_nd: Array
    f_t: Array
    f_body: Array
    tq_t: Array
    tq_roll: Array
    tq_body: Array

    @property
    def force(self):
        return self.f_el + self.f_nd + self.f_t + self.f_body

    @property
    def torque(self):
        return self.tq_t + self.tq_roll + self.tq_body


class State(eqx.Module):
    """Dynamic state. Positions (N, 3) m in the hole frame, velocities m/s and spins rad/s
    relative to it; ``forces`` are those at the current positions (needed by the next kick and
    by the trapezoidal ledger); ``u_n``, ``u_t`` the stored contact energies, J."""

    t: Array
    pos: Array
    vel: Array
    angvel: Array
    forces: Forces
    pairs: _pairs.PairState
    wall_xi: Array
    wall_touching: Array
    carrier: CarrierState
    u_n: Array
    u_t: Array
    ledger: Ledger


class _Eval(eqx.Module):
    forces: Forces
    pair_xi: Array
    pair_touching: Array
    wall_xi: Array
    wall_touching: Array
    u_n: Array
    u_t: Array
    carrier_accel: Array
    new_pp: Array
    new_pw: Array
    max_overlap_ratio: Array


class Backend(eqx.Module):
    """How a rollout computes the contacts of one instant, rebuilds the pair list and runs a
    block of ``rebuild_every`` steps. This class is the pure-JAX specification; subclasses
    (:class:`gearpd_jax.engine.backend.NativeBackend`) must give the same numbers. A backend
    holds no arrays, so it is static under ``jit``."""

    name = "jax"

    def contacts(self, model, pos, vel, angvel, idx, xi, touching, wall_xi,
                 wall_touching) -> Contacts:
        return contacts(model, pos, vel, angvel, idx, xi, touching, wall_xi, wall_touching)

    def rebuild(self, model, s):
        """(pairs, overflow, skin violated) of a forced rebuild at ``s.pos``."""
        return _pairs.rebuild(s.pairs, shifted(model, s.pos), model.skin, model.occupancy)

    def block(self, model, s):
        return jax.lax.fori_loop(0, model.rebuild_every, lambda k, x: step(model, x, self), s)


#: The specification backend.
JAX = Backend()


def evaluate(model: Model, pos, vel, angvel, t, pairs: _pairs.PairState, wall_xi, wall_touching,
             carrier_z, carrier_zdot, backend: Backend = JAX) -> _Eval:
    """All forces at one instant (pure)."""
    n = model.n
    dtype = pos.dtype
    m = model.mass
    inertia = model.inertia
    c_ = backend.contacts(model, pos, vel, angvel, pairs.idx, pairs.xi, pairs.touching, wall_xi,
                          wall_touching)

    # -- frame and carrier ------------------------------------------------------------------
    kin = model.excitation.kinematics(t)
    hole_accel = jnp.asarray(kin.accel, dtype)
    if model.carrier is not None:
        c = model.carrier
        # Force of the particles on the walls along y (reaction of the wall contacts).
        f_p = c_.wall_force_y
        a_c = (f_p - c.stiffness * carrier_z - c.damping * carrier_zdot) / c.mass
        # Particles feel the carrier's motion relative to the rotating, shaken frame.
        hole_accel = hole_accel.at[1].add(a_c - base_accel(kin, model.cavity.pitch_radius))
    else:
        a_c = base_accel(kin, model.cavity.pitch_radius)
    a_body = body_acceleration(model.frame, kin, pos, vel, model.cavity.pitch_radius,
                               model.cavity.angle, model.gravity, hole_accel)
    f_body = m[:, None] * a_body
    tq_body = inertia[:, None] * euler_angular_acceleration(model.frame, kin, n, dtype)

    forces = Forces(c_.f_el, c_.f_nd, c_.f_t, f_body, c_.tq_t, c_.tq_roll, tq_body)
    return _Eval(forces, c_.pair_xi, c_.pair_touching, c_.wall_xi, c_.wall_touching, c_.u_n,
                 c_.u_t, a_c, c_.new_pp, c_.new_pw, c_.max_overlap_ratio)




def step(model: Model, s: State, backend: Backend = JAX) -> State:
    """One velocity-Verlet step with the energy ledger (pure)."""
    dt = model.dt
    m = model.mass[:, None]
    inertia = model.inertia[:, None]
    f0 = s.forces
    v_half = s.vel + 0.5 * dt * f0.force / m
    w_half = s.angvel + 0.5 * dt * f0.torque / inertia
    dx = dt * v_half
    dphi = dt * w_half
    pos = s.pos + dx
    t = s.t + dt

    c = s.carrier
    zdot_half = c.zdot + 0.5 * dt * c.zddot
    z = c.z + dt * zdot_half

    pairs = eqx.tree_at(lambda p: p.path, s.pairs, s.pairs.path + safe_norm(v_half) * dt)
    ev = evaluate(model, pos, v_half, w_half, t, pairs, s.wall_xi, s.wall_touching, z, zdot_half,
                  backend)
    f1 = ev.forces
    vel = v_half + 0.5 * dt * f1.force / m
    angvel = w_half + 0.5 * dt * f1.torque / inertia

    if model.carrier is not None:
        zddot = ev.carrier_accel - base_accel(model.excitation.kinematics(t), model.cavity.pitch_radius)
        zdot = zdot_half + 0.5 * dt * zddot
    else:
        zddot = jnp.zeros_like(c.zddot)
        zdot = zdot_half
        z = c.z
    carrier = CarrierState(z, zdot, zddot)

    led = s.ledger
    if model.occupancy is None:
        work = trapezoid_work
    else:  # slot i's works count with its weight w_i (see Model.occupancy)
        w_occ = model.occupancy[:, None]

        def work(a, b, d):
            return trapezoid_work(w_occ * a, w_occ * b, d)

    w_t = work(f0.f_t, f1.f_t, dx) + work(f0.tq_t, f1.tq_t, dphi)
    led = Ledger(
        dissip_normal=led.dissip_normal - work(f0.f_nd, f1.f_nd, dx),
        dissip_tangential=led.dissip_tangential - w_t - (ev.u_t - s.u_t),
        dissip_rolling=led.dissip_rolling - work(f0.tq_roll, f1.tq_roll, dphi),
        work_body=led.work_body + work(f0.f_body, f1.f_body, dx)
        + work(f0.tq_body, f1.tq_body, dphi),
        collisions_pp=led.collisions_pp + ev.new_pp.astype(led.collisions_pp.dtype),
        collisions_pw=led.collisions_pw + ev.new_pw.astype(led.collisions_pw.dtype),
        carrier_a2=led.carrier_a2 + ev.carrier_accel**2 * dt,
        max_overlap_ratio=jnp.maximum(led.max_overlap_ratio, ev.max_overlap_ratio),
        overflow=led.overflow,
        skin_violation=led.skin_violation,
    )
    pairs = eqx.tree_at(lambda p: (p.xi, p.touching), pairs, (ev.pair_xi, ev.pair_touching))
    return State(t, pos, vel, angvel, f1, pairs, ev.wall_xi, ev.wall_touching, carrier,
                 ev.u_n, ev.u_t, led)


def shifted(model: Model, pos):
    return pos + model.origin_shift


def rebuild_pairs(model: Model, s: State, backend: Backend = JAX) -> State:
    """Pair-list rebuild inside jit; raises the sticky overflow / skin flags."""
    pairs, overflow, violated = backend.rebuild(model, s)
    led = eqx.tree_at(lambda l: (l.overflow, l.skin_violation), s.ledger,
                      (s.ledger.overflow | overflow, s.ledger.skin_violation | violated))
    return eqx.tree_at(lambda st: (st.pairs, st.ledger), s, (pairs, led))


class Record(eqx.Module):
    """Per-block time series row (SI)."""

    t: Array
    dissip_normal: Array
    dissip_tangential: Array
    dissip_rolling: Array
    work_body: Array
    kinetic: Array
    rotational: Array
    elastic: Array
    carrier_accel: Array
    carrier_a2: Array
    collisions_pp: Array
    collisions_pw: Array


def energies(model: Model, s: State, shadow: bool = True):
    """(translational, rotational) kinetic energy, J; ``shadow`` subtracts dt²/(8m)|F|²."""
    m = model.mass
    inertia = model.inertia
    occ = model.occupancy  # a slot's energy counts with its weight (see Model.occupancy)

    def total(x):
        return jnp.sum(x if occ is None else occ * x)
    kin = 0.5 * total(m * jnp.sum(s.vel**2, axis=1))
    rot = 0.5 * total(inertia * jnp.sum(s.angvel**2, axis=1))
    if shadow:
        dt2 = model.dt**2 / 8.0
        kin = kin - dt2 * total(jnp.sum(s.forces.force**2, axis=1) / m)
        rot = rot - dt2 * total(jnp.sum(s.forces.torque**2, axis=1) / inertia)
    return kin, rot


def record(model: Model, s: State) -> Record:
    led = s.ledger
    kin, rot = energies(model, s, shadow=False)
    a_c = s.carrier.zddot + base_accel(model.excitation.kinematics(s.t), model.cavity.pitch_radius)
    return Record(s.t, led.dissip_normal, led.dissip_tangential, led.dissip_rolling,
                  led.work_body, kin, rot, s.u_n + s.u_t, a_c, led.carrier_a2,
                  led.collisions_pp, led.collisions_pw)


def run_blocks(model: Model, s: State, n_blocks: int, checkpoint: bool = True,
               backend: Backend = JAX):
    """``n_blocks`` blocks of ``model.rebuild_every`` steps; returns (state, per-block records)."""

    def block(st, _):
        st = backend.block(model, rebuild_pairs(model, st, backend))
        return st, record(model, st)

    if checkpoint:
        block = jax.checkpoint(block)
    return jax.lax.scan(block, s, None, length=n_blocks)


def initial_state(model: Model, pos, pairs: _pairs.PairState, vel=None, t0=0.0,
                  backend: Backend = JAX) -> State:
    """Particles at rest (or with ``vel``) at positions ``pos`` (N, 3), the carrier at its
    params' (``z0``, ``zdot0``), forces evaluated."""
    n = model.n
    dtype = model.radius.dtype
    pos = jnp.asarray(pos, dtype)
    vel = jnp.zeros((n, 3), dtype) if vel is None else jnp.asarray(vel, dtype)
    angvel = jnp.zeros((n, 3), dtype)
    wall_xi = jnp.zeros((n, N_WALLS, 3), dtype)
    wall_touching = jnp.zeros((n, N_WALLS), bool)
    carrier = CarrierState.zeros(dtype)
    if model.carrier is not None:
        carrier = CarrierState(jnp.asarray(model.carrier.z0, dtype),
                               jnp.asarray(model.carrier.zdot0, dtype), carrier.zddot)
    t = jnp.asarray(t0, dtype)
    ev = evaluate(model, pos, vel, angvel, t, pairs, wall_xi, wall_touching, carrier.z, carrier.zdot,
                  backend)
    if model.carrier is not None:
        carrier = CarrierState(carrier.z, carrier.zdot,
                               ev.carrier_accel - base_accel(model.excitation.kinematics(t),
                                                             model.cavity.pitch_radius))
    pairs = eqx.tree_at(lambda p: (p.xi, p.touching), pairs, (ev.pair_xi, ev.pair_touching))
    return State(t, pos, vel, angvel, ev.forces, pairs, ev.wall_xi, ev.wall_touching, carrier,
                 ev.u_n, ev.u_t, Ledger.zeros(dtype))
