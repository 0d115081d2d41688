"""The model PyTree: everything a rollout needs that is not the dynamic state.

Array fields are the differentiable parameters (radii, restitution, friction, materials,
cavity, excitation, carrier, dt); static fields set shapes and compiled code (contact law, its
smoothing and Coulomb form, frame, pair-list skin, cadence and box). Changing an array field
never recompiles.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from gearpd_jax.dem.carrier import CarrierParams
from gearpd_jax.dem.cavity import Cavity
from gearpd_jax.dem.contact import AbstractContactLaw, HertzMindlin
from gearpd_jax.dem.excitation import AbstractExcitation
from gearpd_jax.dem.materials import (
    Material,
    damping_beta,
    effective_shear,
    effective_youngs,
    tangential_ratio,
)


class Model(eqx.Module):
    """A particle damper in one hole (SI units).

    Attributes:
        radius: particle radii, shape (N,), m.
        material: particle material.
        wall_material: cavity wall material (the gear's steel).
        restitution: coefficient of restitution e (particle–particle and particle–wall).
        friction: sliding friction coefficient μ.
        rolling_friction: rolling friction coefficient μ_r (torque μ_r R* F_n).
        cavity: the hole.
        gravity: g0, m/s².
        excitation: the gear's kinematics (see :mod:`gearpd_jax.dem.excitation`).
        carrier: equivalent carrier (Eq. 2) or None for a rigidly moving hole.
        dt: time step, s.
        occupancy: slot weights w (N,) in [0, 1], or None (every slot a whole particle, the
            default; bit-identical to a model without the field). The design relaxation of
            :mod:`gearpd_jax.design.objective`: slot i is a sphere whose mass, moment of inertia and
            every contact force it takes part in are multiplied by w_i (a pair contact i–j by
            w_i w_j, a wall contact by w_i, the body forces through the mass). Divided through
            by w_i, the slot's equation of motion keeps its full mass and sees pair forces
            scaled by the partner's weight w_j, walls and body forces unscaled, so a slot with
            w = 0 still moves (pushed by whole particles and walls) but exerts nothing; the
            energy ledger, the stored contact energies, the kinetic energy, the carrier's
            reaction and the collision counts weight slot i by w_i (pairs by w_i w_j). With
            weights in {0, 1} the whole particles' dynamics and every ledger entry are exactly
            those of the model without the zero-weight slots. The pair-list skin check skips
            zero-weight slots (they cannot affect anything, see ``_pairs.skin_violated``).
        law: contact law (static: its smoothing scales and its Coulomb form ``coulomb``,
            ``"liggghts"`` or ``"trial"``, select compiled code; see :mod:`gearpd_jax.dem.contact`).
        frame: ``"full"`` or ``"paper"`` (see :mod:`gearpd_jax.dem.frame`).
        skin: pair-list skin, m; cutoff = 2 r_max + skin.
        rebuild_every: steps between pair-list rebuilds.
        r_max: largest radius the pair list is built for, m (static).
        box: extent of the pair-list box, m (static); the hole's centre sits at ``box / 2``.
        capacity_multiplier: jax-md pair capacity head-room.
    """

    radius: Array
    material: Material
    wall_material: Material
    restitution: Array
    friction: Array
    rolling_friction: Array
    cavity: Cavity
    gravity: Array
    excitation: AbstractExcitation
    carrier: CarrierParams | None
    dt: Array
    occupancy: Array | None = None
    law: AbstractContactLaw = eqx.field(default_factory=HertzMindlin)
    frame: str = eqx.field(static=True, default="full")
    skin: float = eqx.field(static=True, default=1e-4)
    rebuild_every: int = eqx.field(static=True, default=20)
    r_max: float = eqx.field(static=True, default=1.5e-3)
    box: tuple = eqx.field(static=True, default=(0.02, 0.02, 0.04))
    capacity_multiplier: float = eqx.field(static=True, default=1.25)
    @property
    def n(self) -> int:
        return self.radius.shape[0]

    @property
    def mass(self):
        """Particle masses (N,), kg."""
        return self.material.density * 4.0 / 3.0 * jnp.pi * self.radius**3

    @property
    def inertia(self):
        """Moments of inertia of solid spheres (N,), kg·m²."""
        return 0.4 * self.mass * self.radius**2

    @property
    def cutoff(self) -> float:
        return 2.0 * self.r_max + self.skin

    @property
    def origin_shift(self):
        """Translation from hole-frame coordinates to the pair-list box, m."""
        return 0.5 * jnp.asarray(self.box, dtype=self.radius.dtype)

    @property
    def beta(self):
        return damping_beta(self.restitution)

    def pp_moduli(self):
        """(E*, G*, k_s/k_n) particle–particle."""
        m = self.material
        return effective_youngs(m, m), effective_shear(m, m), tangential_ratio(m, m)

    def pw_moduli(self):
        """(E*, G*, k_s/k_n) particle–wall."""
        m, w = self.material, self.wall_material
        return effective_youngs(m, w), effective_shear(m, w), tangential_ratio(m, w)
