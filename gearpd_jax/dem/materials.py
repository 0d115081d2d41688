"""Effective contact properties and the closed forms used to choose and check the time step.

All SI: Young's modulus E (Pa), Poisson ratio ν (-), density ρ (kg/m³), radius R (m), mass (kg).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jax import Array


class Material(eqx.Module):
    """Elastic solid (arrays, differentiable).

    Attributes:
        youngs: Young's modulus E, Pa.
        poisson: Poisson ratio ν.
        density: ρ, kg/m³.
    """

    youngs: Array
    poisson: Array
    density: Array

    def __init__(self, youngs=206e9, poisson=0.28, density=7850.0):
        self.youngs = jnp.asarray(youngs, dtype=float)
        self.poisson = jnp.asarray(poisson, dtype=float)
        self.density = jnp.asarray(density, dtype=float)

    @property
    def shear(self):
        """Shear modulus G = E / (2(1+ν)), Pa."""
        return self.youngs / (2.0 * (1.0 + self.poisson))


def effective_youngs(a: Material, b: Material):
    """E* = [(1-ν_a²)/E_a + (1-ν_b²)/E_b]^-1 (Pa)."""
    return 1.0 / ((1 - a.poisson**2) / a.youngs + (1 - b.poisson**2) / b.youngs)


def effective_shear(a: Material, b: Material):
    """G* = [2(2-ν_a)(1+ν_a)/E_a + 2(2-ν_b)(1+ν_b)/E_b]^-1 (Pa), as in LIGGGHTS / Mindlin."""
    return 1.0 / (
        2 * (2 - a.poisson) * (1 + a.poisson) / a.youngs
        + 2 * (2 - b.poisson) * (1 + b.poisson) / b.youngs
    )


def tangential_ratio(a: Material, b: Material):
    """Eq. 14 of the paper: k_s / k_n = [(1-ν_a)/G_a + (1-ν_b)/G_b] / [(1-ν_a/2)/G_a + (1-ν_b/2)/G_b]."""
    num = (1 - a.poisson) / a.shear + (1 - b.poisson) / b.shear
    den = (1 - a.poisson / 2) / a.shear + (1 - b.poisson / 2) / b.shear
    return num / den


def damping_beta(restitution):
    """β = ln e / sqrt(ln² e + π²) (≤ 0). With the Hertz–Mindlin damping of LIGGGHTS and the
    tensile end of the contact kept, this reproduces the restitution e exactly at any speed;
    for the linear law ζ = -β is the damping ratio that gives e exactly."""
    le = jnp.log(restitution)
    return le / jnp.sqrt(le * le + jnp.pi**2)


def hertz_contact_time(r_eff, m_eff, e_eff, v_impact):
    """Duration of an elastic Hertz impact, s: t_c = 2.868 (m*² / (R* E*² v))^{1/5}.

    Also the exact duration with the restitution-exact damping up to a factor of order 1
    (tested). Host-side helper (accepts floats or arrays).
    """
    return 2.8683 * (m_eff**2 / (r_eff * e_eff**2 * v_impact)) ** 0.2


def hertz_peak_overlap(r_eff, m_eff, e_eff, v_impact):
    """Peak overlap of an elastic Hertz impact, m: δ_max = (15 m* v² / (16 E* √R*))^{2/5}."""
    return (15.0 * m_eff * v_impact**2 / (16.0 * e_eff * r_eff**0.5)) ** 0.4


def hertz_peak_force(r_eff, m_eff, e_eff, v_impact):
    """Peak force of an elastic Hertz impact, N: F_max = 4/3 E* √R* δ_max^{3/2}."""
    return 4.0 / 3.0 * e_eff * r_eff**0.5 * hertz_peak_overlap(r_eff, m_eff, e_eff, v_impact) ** 1.5


def rayleigh_time(radius, material: Material) -> float:
    """Rayleigh wave time step bound, s: T_R = π R sqrt(ρ/G) / (0.1631 ν + 0.8766)."""
    nu = float(material.poisson)
    g = float(material.shear)
    return math.pi * radius * math.sqrt(float(material.density) / g) / (0.1631 * nu + 0.8766)


def linear_contact_time(k, m_eff, restitution):
    """Duration of a linear spring–dashpot contact with damping ratio ζ = -β, s: π / ω_d."""
    zeta = -damping_beta(restitution)
    return math.pi / (math.sqrt(k / m_eff) * math.sqrt(1.0 - float(zeta) ** 2))
