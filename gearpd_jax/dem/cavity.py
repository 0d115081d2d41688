"""The lightening hole: a closed cylinder whose walls are analytic surfaces.

Hole frame (see :mod:`gearpd_jax.dem.excitation`): origin at the hole centre, ``z`` along the hole
axis (parallel to the gear axis), ``x`` radially outward. Three walls: the mantle
``sqrt(x²+y²) = radius`` and the end plates ``z = ±depth/2``. A wall is a contact partner of
infinite radius, at rest in the hole frame, so it uses the particle contact kernel with
R* = R_i and m* = m_i.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from gearpd_jax.dem.smooth import safe_div, safe_norm

N_WALLS = 3


class Cavity(eqx.Module):
    """Cylindrical hole (arrays, differentiable).

    Attributes:
        radius: inner radius of the hole, m (paper: 7.5 mm).
        depth: axial length between the cover plates, m (default 30 mm, the face width).
        pitch_radius: distance of the hole centre from the gear axis, m (default 30 mm).
        angle: angular position of the hole on the gear, rad (gravity's phase offset; the
            8 holes of the paper's gear sit at multiples of π/4).
    """

    radius: Array
    depth: Array
    pitch_radius: Array
    angle: Array

    def __init__(self, radius=7.5e-3, depth=30e-3, pitch_radius=30e-3, angle=0.0):
        self.radius = jnp.asarray(radius, dtype=float)
        self.depth = jnp.asarray(depth, dtype=float)
        self.pitch_radius = jnp.asarray(pitch_radius, dtype=float)
        self.angle = jnp.asarray(angle, dtype=float)

    @property
    def volume(self):
        """Cavity volume π R² L, m³."""
        return jnp.pi * self.radius**2 * self.depth


def wall_geometry(cav: Cavity, pos: Array, radius: Array):
    """Overlaps (N, 3) and unit normals (N, 3, 3) pointing from each wall into the particle.

    Wall order: mantle, bottom plate (z = -depth/2), top plate (z = +depth/2).
    """
    rho_vec = pos.at[:, 2].set(0.0)
    rho = safe_norm(rho_vec)
    n_mantle = -rho_vec * safe_div(1.0, rho)[:, None]
    # A particle exactly on the axis cannot touch the mantle (radius < hole radius); any unit
    # normal will do there.
    n_mantle = jnp.where((rho > 0)[:, None], n_mantle, jnp.array([-1.0, 0.0, 0.0], pos.dtype))
    half = 0.5 * cav.depth
    d_mantle = radius + rho - cav.radius
    d_bottom = radius - (pos[:, 2] + half)
    d_top = radius - (half - pos[:, 2])
    ez = jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0], pos.dtype), pos.shape)
    delta = jnp.stack([d_mantle, d_bottom, d_top], axis=1)
    normal = jnp.stack([n_mantle, ez, -ez], axis=1)
    return delta, normal
