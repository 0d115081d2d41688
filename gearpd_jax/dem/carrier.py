"""The paper's equivalent single-degree-of-freedom carrier (Xiao et al. 2016, Eq. 2).

The hole rides on a mass–spring–damper along the tangential direction ``y`` of the hole frame:

.. math::  M_e \\ddot z + C_e \\dot z + K_e z = F_p(t) - M_e\\, a_{base}(t)

``z`` (m) is the hole's displacement relative to the rigidly rotating frame, ``F_p`` the
``y``-component of the forces the particles exert on the walls (the reaction of the wall
contact forces), ``a_base = accel_y + R_h α`` the tangential acceleration the excitation imposes
at the hole centre (a shaker's, plus the gear's angular acceleration at the pitch radius R_h). The
particles, which already feel the rotation (Euler term) and the shaker, feel in addition the
carrier's relative acceleration ``-z̈``. The hole's absolute tangential acceleration
``a_base + z̈ = (F_p − K_e z − C_e ż)/M_e`` with and without particles gives the damping effect
De (Eq. 17).

The carrier's damping is light (ζ ≈ 1e-3 in the paper's fits: a decay time 1/(ζ ω_n) of 20 to
90 s), so a carrier started at rest rings at its natural frequency for far longer than any DEM
run, and that start-up ringing, not the damper, sets both runs' rms. :func:`periodic_start`
gives the state (z0, ż0) on the carrier's periodic response to the imposed motion (without
particles); both the particle run and the empty run of Eq. 17 start there (``z0``, ``zdot0`` of
:class:`CarrierParams`), so the empty run is periodic from t = 0 and the particle run carries
only the vibration the particles cause.

The speed-dependent defaults Me(ω), Ke(ω), Ce(ω) from the paper's fits live in
``_carrier_params.py``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array


class CarrierParams(eqx.Module):
    """Equivalent carrier parameters (arrays, differentiable).

    Attributes:
        mass: equivalent mass Me, kg.
        stiffness: equivalent stiffness Ke, N/m.
        damping: equivalent damping Ce, N·s/m.
        z0: displacement at the start of a run, m (0: at rest; see :func:`periodic_start`).
        zdot0: velocity at the start of a run, m/s.
    """

    mass: Array
    stiffness: Array
    damping: Array
    z0: Array
    zdot0: Array

    def __init__(self, mass=2.546, stiffness=8179.2, damping=0.2886, z0=0.0, zdot0=0.0):
        # Defaults: the paper's Table 4 values at 600 rpm.
        self.mass = jnp.asarray(mass, dtype=float)
        self.stiffness = jnp.asarray(stiffness, dtype=float)
        self.damping = jnp.asarray(damping, dtype=float)
        self.z0 = jnp.asarray(z0, dtype=float)
        self.zdot0 = jnp.asarray(zdot0, dtype=float)


class CarrierState(eqx.Module):
    """Carrier state: displacement z (m), velocity (m/s), acceleration z̈ (m/s²)."""

    z: Array
    zdot: Array
    zddot: Array

    @staticmethod
    def zeros(dtype=float) -> CarrierState:
        zero = jnp.zeros((), dtype)
        return CarrierState(zero, zero, zero)


def base_accel(kin, pitch_radius) -> Array:
    """Tangential acceleration the excitation imposes at the hole centre, m/s²."""
    return kin.accel[1] + pitch_radius * kin.alpha


def periodic_start(p: CarrierParams, excitation, pitch_radius, period: float, t0=0.0,
                   substeps: int = 4000) -> tuple[Array, Array]:
    """(z0 m, ż0 m/s) at ``t0`` on the carrier's periodic response, without particles, to an
    imposed motion of period ``period`` (s; the gear's mesh period, a shaker's period).

    Shooting on the linear equation of motion: one period of RK4 (``substeps`` steps) from
    zero and from the two unit states gives the affine map s(t0 + T) = Φ s(t0) + r, and the
    periodic state solves (I − Φ) s = r. Its error against the DEM's velocity-Verlet orbit is
    of order (ω dt)² for the frequencies ω the motion contains. Pure and differentiable in the
    carrier's parameters."""
    import jax  # noqa: PLC0415

    t0 = jnp.asarray(t0, dtype=jnp.result_type(p.mass))
    h = period / substeps
    ts = t0 + 0.5 * h * jnp.arange(2 * substeps + 1, dtype=t0.dtype)
    kin = jax.vmap(excitation.kinematics)(ts)
    f = -(kin.accel[:, 1] + pitch_radius * kin.alpha)  # forcing per unit mass on z, m/s²
    a = jnp.stack([jnp.stack([jnp.zeros_like(p.mass), jnp.ones_like(p.mass)]),
                   jnp.stack([-p.stiffness / p.mass, -p.damping / p.mass])])
    # columns: the forced response from rest, then the free responses from (1, 0) and (0, 1)
    load = jnp.asarray([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=a.dtype)

    def rhs(s, fk):
        return a @ s + fk * load

    def rk4(s, fs):
        f0, f1, f2 = fs
        k1 = rhs(s, f0)
        k2 = rhs(s + 0.5 * h * k1, f1)
        k3 = rhs(s + 0.5 * h * k2, f1)
        k4 = rhs(s + h * k3, f2)
        return s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), None

    s0 = jnp.concatenate([jnp.zeros((2, 1), a.dtype), jnp.eye(2, dtype=a.dtype)], axis=1)
    s1, _ = jax.lax.scan(rk4, s0, (f[0:-1:2], f[1::2], f[2::2]))
    z = jnp.linalg.solve(jnp.eye(2, dtype=a.dtype) - s1[:, 1:], s1[:, 0])
    return z[0], z[1]


def empty_carrier_a2(p: CarrierParams, excitation, pitch_radius, dt, t0, n_steps: int,
                     settle_steps: int = 0):
    """∫ a_hole² dt (m²/s³) of the carrier without particles over ``n_steps`` after
    ``settle_steps``, from the state (``p.z0``, ``p.zdot0``) at ``t0``, with the same
    velocity-Verlet scheme as the particle run (for Eq. 17)."""
    import jax  # noqa: PLC0415

    def a_abs(z, zdot):
        return (-p.stiffness * z - p.damping * zdot) / p.mass

    def body(carry, _):
        t, z, zdot, zddot, acc = carry
        zdot_half = zdot + 0.5 * dt * zddot
        z = z + dt * zdot_half
        t = t + dt
        a = a_abs(z, zdot_half)
        zddot = a - base_accel(excitation.kinematics(t), pitch_radius)
        zdot = zdot_half + 0.5 * dt * zddot
        return (t, z, zdot, zddot, acc + a**2 * dt), None

    zero = jnp.zeros((), jnp.result_type(dt))
    z0, zdot0 = p.z0 + zero, p.zdot0 + zero
    zddot0 = a_abs(z0, zdot0) - base_accel(excitation.kinematics(t0), pitch_radius)
    settled, _ = jax.lax.scan(body, (t0 + zero, z0, zdot0, zddot0, zero), None,
                              length=settle_steps)
    t, z, zdot, zddot, _ = settled
    measured, _ = jax.lax.scan(body, (t, z, zdot, zddot, zero), None, length=n_steps)
    return measured[4]
