"""Energy ledger and collision counts, accumulated every step.

Works are trapezoidal over each step's displacement, per particle and per force category:
``W_k = Σ_i ½ (F_k,i(t_n) + F_k,i(t_{n+1})) · Δx_i`` (and likewise torques · Δφ). Summing per
particle equals summing per contact (Newton's third law; walls do not move in the hole frame).
With velocity Verlet this gives an exact identity for the "shadow" kinetic energy
``K̃ = Σ ½ m v² − dt²/(8m) |F|²`` (and its rotational twin):

.. math::  ΔK̃ = W_{el} + W_{nd} + W_t + W_{roll} + W_{body}

so the balance error measures only how well the trapezoidal elastic work matches the stored
Hertz energy (a quadrature error that vanishes as dt²). Categories:

* normal damping dissipation D_n = −W_nd;
* tangential dissipation (damping and Coulomb sliding) D_t = −W_t − ΔU_t, the work of the
  tangential contact forces not stored in the tangential springs U_t = Σ ½ k_t |ξ|²;
* rolling dissipation D_roll = −W_roll;
* work input W_body: gravity and the frame's inertial forces (centrifugal, Euler, Coriolis,
  the hole's translation), the only work done on the particles in the hole frame.

Balance: ``ΔK̃ + ΔU_n + ΔU_t = W_body − D_n − D_t − D_roll``; the relative error is reported over
the total dissipation.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array


class Ledger(eqx.Module):
    """Accumulated energies (J), counts, and run-health flags (all arrays)."""

    dissip_normal: Array
    dissip_tangential: Array
    dissip_rolling: Array
    work_body: Array
    collisions_pp: Array
    collisions_pw: Array
    carrier_a2: Array  # ∫ a_carrier² dt, (m/s²)²·s, for the damping effect De (Eq. 17)
    max_overlap_ratio: Array
    overflow: Array
    skin_violation: Array

    @staticmethod
    def zeros(dtype) -> Ledger:
        z = jnp.zeros((), dtype)
        zi = jnp.zeros((), jnp.int32)
        f = jnp.zeros((), bool)
        return Ledger(z, z, z, z, zi, zi, z, z, f, f)

    @property
    def dissipated(self):
        """Total dissipated energy, J."""
        return self.dissip_normal + self.dissip_tangential + self.dissip_rolling

    def reset_energies(self) -> Ledger:
        """Zero the accumulated energies and counts (after settling); keep the health flags."""
        z = jnp.zeros_like(self.dissip_normal)
        zi = jnp.zeros_like(self.collisions_pp)
        return Ledger(z, z, z, z, zi, zi, z, self.max_overlap_ratio, self.overflow, self.skin_violation)


def trapezoid_work(f_old, f_new, dx):
    """Σ ½ (f_old + f_new) · dx over all particles and components, J."""
    return 0.5 * jnp.sum((f_old + f_new) * dx)
