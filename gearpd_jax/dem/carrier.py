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
    """

    mass: Array
    stiffness: Array
    damping: Array

    def __init__(self, mass=2.546, stiffness=8179.2, damping=0.2886):
        # Defaults: the paper's Table 4 values at 600 rpm.
        self.mass = jnp.asarray(mass, dtype=float)
        self.stiffness = jnp.asarray(stiffness, dtype=float)
        self.damping = jnp.asarray(damping, dtype=float)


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


def empty_carrier_a2(p: CarrierParams, excitation, pitch_radius, dt, t0, n_steps: int,
                     settle_steps: int = 0):
    """∫ a_hole² dt (m²/s³) of the carrier without particles over ``n_steps`` after
    ``settle_steps``, with the same velocity-Verlet scheme as the particle run (for Eq. 17)."""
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
    zddot0 = -base_accel(excitation.kinematics(t0), pitch_radius) + zero
    settled, _ = jax.lax.scan(body, (t0 + zero, zero, zero, zddot0, zero), None,
                              length=settle_steps)
    t, z, zdot, zddot, _ = settled
    measured, _ = jax.lax.scan(body, (t, z, zdot, zddot, zero), None, length=n_steps)
    return measured[4]
