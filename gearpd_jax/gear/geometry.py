"""Spur-gear pair geometry and inertia (the paper's pair by default).

Standard (unshifted) involute spur gears at the standard centre distance, as in Xiao et al.
(2016), Sec. 3.1: module 4.5 mm, 24/24 teeth, pressure angle 20°, addendum coefficient 1,
40Cr steel (E = 206 GPa, ν = 0.28, ρ = 7800 kg/m³); the face width, 30 mm, is given for the test
gear (Sec. 5.1). The dedendum coefficient (1.25, i.e. tip clearance c* = 0.25), the bore radius,
the holes' pitch radius and depth are not in the paper; they are documented assumptions (see
``docs/gear.md``).

All lengths are in metres, angles in radians, speeds of the driving gear in rpm. Gear 1 is the
driving gear, gear 2 the driven (damping) gear that carries the lightening holes.

Formulas: base radius :math:`r_b = r\\cos\\alpha`, tip radius :math:`r_a = r + h_a^* m`, root
radius :math:`r_f = r - h_f^* m`, base pitch :math:`p_b = \\pi m \\cos\\alpha`, path of contact

.. math::  g_\\alpha = \\sqrt{r_{a1}^2 - r_{b1}^2} + \\sqrt{r_{a2}^2 - r_{b2}^2} - a\\sin\\alpha,

transverse contact ratio :math:`\\varepsilon_\\alpha = g_\\alpha / p_b` (1.602 for the paper's
pair), mesh frequency :math:`f_m = z_1 n / 60` (240 Hz, period 0.0042 s, at 600 rpm).
"""

from __future__ import annotations

import dataclasses
import math
import operator

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

_TWENTY_DEGREES = math.radians(20.0)

_TRACER_ERRORS = (
    jax.errors.TracerArrayConversionError,
    jax.errors.ConcretizationTypeError,
    jax.errors.TracerBoolConversionError,
)


def _is_concrete(x) -> bool:
    """True if ``x`` has a value on the host (not a tracer inside jit/grad/vmap)."""
    try:
        np.asarray(x)
    except _TRACER_ERRORS:
        return False
    return True


def _check_positive(name: str, value) -> None:
    """ValueError naming the argument for a non-positive concrete value (tracers pass)."""
    if _is_concrete(value):
        v = jnp.asarray(value)
        if v.ndim != 0:
            raise ValueError(f"{name} must be a scalar, got shape {v.shape}")
        if not bool(jnp.isfinite(v)) or float(v) <= 0.0:
            raise ValueError(f"{name} must be a positive finite number, got {float(v)!r}")


class GearPair(eqx.Module):
    """A pair of standard involute spur gears in mesh (frozen PyTree).

    Array fields are differentiable; tooth and hole counts are static.

    Attributes:
        module: module m, m (4.5e-3).
        pressure_angle: reference pressure angle α, rad (20°).
        addendum_coeff: addendum coefficient h_a* (1).
        dedendum_coeff: dedendum coefficient h_f* = h_a* + c* (1.25, tip clearance c* = 0.25).
        face_width: face width b, m (30e-3, the paper's test gear).
        youngs_modulus: E, Pa (206e9, 40Cr).
        poisson_ratio: ν (0.28).
        density: ρ, kg/m³ (7800).
        bore_radius: radius of the shaft bore, m (10e-3; assumption).
        hole_diameter: diameter of each lightening hole in the driven gear, m (15e-3).
        hole_pitch_radius: distance of the hole centres from the gear axis, m (30e-3; assumption).
        hole_depth: depth of each hole (web thickness), m (10e-3; assumption).
        n_teeth_driving: z1 (24), static.
        n_teeth_driven: z2 (24), static.
        n_holes: number of lightening holes in the driven gear (8), static.
    """

    module: Array
    pressure_angle: Array
    addendum_coeff: Array
    dedendum_coeff: Array
    face_width: Array
    youngs_modulus: Array
    poisson_ratio: Array
    density: Array
    bore_radius: Array
    hole_diameter: Array
    hole_pitch_radius: Array
    hole_depth: Array
    n_teeth_driving: int = eqx.field(static=True)
    n_teeth_driven: int = eqx.field(static=True)
    n_holes: int = eqx.field(static=True)

    def __init__(
        self,
        module=4.5e-3,
        pressure_angle=_TWENTY_DEGREES,
        addendum_coeff=1.0,
        dedendum_coeff=1.25,
        face_width=30e-3,
        youngs_modulus=206e9,
        poisson_ratio=0.28,
        density=7800.0,
        bore_radius=10e-3,
        hole_diameter=15e-3,
        hole_pitch_radius=30e-3,
        hole_depth=10e-3,
        n_teeth_driving: int = 24,
        n_teeth_driven: int = 24,
        n_holes: int = 8,
    ):
        for name, z in (("n_teeth_driving", n_teeth_driving), ("n_teeth_driven", n_teeth_driven)):
            if isinstance(z, bool) or int(z) != z or int(z) < 12:
                # Below ~12 teeth standard 20° gears undercut; the tooth model assumes none.
                raise ValueError(f"{name} must be an integer >= 12, got {z!r}")
        if isinstance(n_holes, bool) or int(n_holes) != n_holes or int(n_holes) < 0:
            raise ValueError(f"n_holes must be a non-negative integer, got {n_holes!r}")
        for name, v in (
            ("module", module),
            ("pressure_angle", pressure_angle),
            ("addendum_coeff", addendum_coeff),
            ("dedendum_coeff", dedendum_coeff),
            ("face_width", face_width),
            ("youngs_modulus", youngs_modulus),
            ("density", density),
            ("bore_radius", bore_radius),
        ):
            _check_positive(name, v)
        if _is_concrete(poisson_ratio) and not (0.0 <= float(poisson_ratio) < 0.5):
            raise ValueError(f"poisson_ratio must be in [0, 0.5), got {float(poisson_ratio)!r}")
        if _is_concrete(pressure_angle) and not (0.0 < float(pressure_angle) < math.pi / 4):
            raise ValueError(
                f"pressure_angle must be in (0, π/4) rad, got {float(pressure_angle)!r}"
            )
        for name, v in (
            ("hole_diameter", hole_diameter),
            ("hole_pitch_radius", hole_pitch_radius),
            ("hole_depth", hole_depth),
        ):
            if _is_concrete(v) and float(v) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {float(v)!r}")
        self.module = jnp.asarray(module, dtype=float)
        self.pressure_angle = jnp.asarray(pressure_angle, dtype=float)
        self.addendum_coeff = jnp.asarray(addendum_coeff, dtype=float)
        self.dedendum_coeff = jnp.asarray(dedendum_coeff, dtype=float)
        self.face_width = jnp.asarray(face_width, dtype=float)
        self.youngs_modulus = jnp.asarray(youngs_modulus, dtype=float)
        self.poisson_ratio = jnp.asarray(poisson_ratio, dtype=float)
        self.density = jnp.asarray(density, dtype=float)
        self.bore_radius = jnp.asarray(bore_radius, dtype=float)
        self.hole_diameter = jnp.asarray(hole_diameter, dtype=float)
        self.hole_pitch_radius = jnp.asarray(hole_pitch_radius, dtype=float)
        self.hole_depth = jnp.asarray(hole_depth, dtype=float)
        self.n_teeth_driving = int(n_teeth_driving)
        self.n_teeth_driven = int(n_teeth_driven)
        self.n_holes = int(n_holes)
        if _is_concrete(self.module) and _is_concrete(self.bore_radius):
            rf = min(self.root_radii())
            if float(self.bore_radius) >= float(rf):
                raise ValueError(
                    f"bore_radius ({float(self.bore_radius)!r} m) must be below the root radius "
                    f"({float(rf)!r} m)"
                )
            self._check_holes()

    def _check_holes(self) -> None:
        if self.n_holes == 0 or not all(
            _is_concrete(v) for v in (self.hole_diameter, self.hole_pitch_radius)
        ):
            return
        rh, rp = 0.5 * float(self.hole_diameter), float(self.hole_pitch_radius)
        rf = float(self.root_radii()[1])
        if rp - rh < float(self.bore_radius) or rp + rh > rf:
            raise ValueError(
                f"hole_pitch_radius ({rp!r} m) with hole_diameter ({2 * rh!r} m) must keep the "
                f"holes between the bore ({float(self.bore_radius)!r} m) and the root circle "
                f"({rf!r} m)"
            )
        if self.hole_ligaments()["neighbour"] < 0:
            raise ValueError(
                f"n_holes: {self.n_holes} holes of {2 * rh!r} m at {rp!r} m overlap their "
                f"neighbours (centres {2 * rp * math.sin(math.pi / self.n_holes)!r} m apart)")

    def hole_ligaments(self, diameter=None, pitch_radius=None) -> dict[str, float]:
        """The driven gear's material left around its lightening holes, m (host floats):
        ``bore`` from the hole to the shaft bore (r_p − D/2 − r_bore), ``root`` from the hole
        to the root circle (r_f − r_p − D/2) and ``neighbour`` between two adjacent holes
        (2 r_p sin(π / n_holes) − D; ``inf`` for fewer than two holes); ``diameter`` and
        ``pitch_radius`` (m) default to the gear's."""
        d = float(self.hole_diameter if diameter is None else diameter)
        rp = float(self.hole_pitch_radius if pitch_radius is None else pitch_radius)
        rf = float(self.root_radii()[1])
        between = (2 * rp * math.sin(math.pi / self.n_holes) - d if self.n_holes > 1
                   else math.inf)
        return {"bore": rp - 0.5 * d - float(self.bore_radius), "root": rf - rp - 0.5 * d,
                "neighbour": between}

    def with_holes(self, diameter=None, pitch_radius=None, depth=None, n_holes=None) -> GearPair:
        """A copy with the driven gear's lightening holes changed (m; ``n_holes`` their
        number; ``None`` keeps a value).

        Raises:
            ValueError: naming the argument for a negative value, holes outside the web or
            holes that overlap their neighbours.
        """
        new = self
        if n_holes is not None and int(n_holes) != self.n_holes:
            new = dataclasses.replace(self, n_holes=int(n_holes))
        for name, field, value in (
            ("hole_diameter", "hole_diameter", diameter),
            ("hole_pitch_radius", "hole_pitch_radius", pitch_radius),
            ("hole_depth", "hole_depth", depth),
        ):
            if value is None:
                continue
            if _is_concrete(value) and not float(value) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")
            new = eqx.tree_at(
                operator.attrgetter(field), new, jnp.asarray(value, dtype=float)
            )
        new._check_holes()
        return new

    # --- radii (driving, driven) -------------------------------------------------------------
    @property
    def teeth(self) -> tuple[int, int]:
        """(z1, z2)."""
        return self.n_teeth_driving, self.n_teeth_driven

    @property
    def ratio(self) -> float:
        """Speed ratio z2/z1 (driving speed / driven speed)."""
        return self.n_teeth_driven / self.n_teeth_driving

    def pitch_radii(self) -> tuple[Array, ...]:
        """Reference (pitch) radii r = m z / 2, m."""
        return tuple(0.5 * self.module * z for z in self.teeth)

    def base_radii(self) -> tuple[Array, ...]:
        """Base-circle radii r_b = r cos α, m."""
        c = jnp.cos(self.pressure_angle)
        return tuple(r * c for r in self.pitch_radii())

    def tip_radii(self) -> tuple[Array, ...]:
        """Tip (addendum) radii r_a = r + h_a* m, m."""
        return tuple(r + self.addendum_coeff * self.module for r in self.pitch_radii())

    def root_radii(self) -> tuple[Array, ...]:
        """Root (dedendum) radii r_f = r − h_f* m, m."""
        return tuple(r - self.dedendum_coeff * self.module for r in self.pitch_radii())

    # --- mesh geometry -------------------------------------------------------------------------
    @property
    def center_distance(self) -> Array:
        """Standard centre distance a = m (z1 + z2) / 2, m."""
        return 0.5 * self.module * (self.n_teeth_driving + self.n_teeth_driven)

    @property
    def base_pitch(self) -> Array:
        """Base pitch p_b = π m cos α, m (the spacing of successive tooth pairs on the line of
        action)."""
        return jnp.pi * self.module * jnp.cos(self.pressure_angle)

    def tip_path_lengths(self) -> tuple[Array, ...]:
        """Distances from each gear's base-circle tangent point to where its tip circle cuts the
        line of action, :math:`\\sqrt{r_a^2 - r_b^2}`, m."""
        return tuple(jnp.sqrt(ra**2 - rb**2) for ra, rb in zip(self.tip_radii(), self.base_radii()))

    @property
    def line_of_action_length(self) -> Array:
        """Length T1T2 of the line of action between the base-circle tangent points, a sin α, m."""
        return self.center_distance * jnp.sin(self.pressure_angle)

    @property
    def path_of_contact(self) -> Array:
        """Length g_α of the path of contact AE, m."""
        l1, l2 = self.tip_path_lengths()
        return l1 + l2 - self.line_of_action_length

    @property
    def contact_ratio(self) -> Array:
        """Transverse contact ratio ε_α = g_α / p_b (1.602 for the paper's pair)."""
        return self.path_of_contact / self.base_pitch

    def mesh_frequency(self, rpm) -> Array:
        """Tooth-mesh frequency f_m = z1 n / 60, Hz, for a driving-gear speed ``rpm``."""
        return self.n_teeth_driving * jnp.asarray(rpm, dtype=float) / 60.0

    def mesh_period(self, rpm) -> Array:
        """Tooth-mesh period 1 / f_m, s (0.0042 s at 600 rpm)."""
        return 1.0 / self.mesh_frequency(rpm)

    # --- mass properties -----------------------------------------------------------------------
    def _blank(self, which: int) -> tuple[Array, ...]:
        """Mass (kg) and polar inertia (kg·m²) of gear ``which`` (0 driving, 1 driven) before
        holes: a solid disc from the bore to the root circle, plus the toothed annulus between
        root and tip circles counted at half density (teeth fill about half the annulus)."""
        rho, b = self.density, self.face_width
        rf, ra, r0 = self.root_radii()[which], self.tip_radii()[which], self.bore_radius
        m_disc = rho * jnp.pi * (rf**2 - r0**2) * b
        i_disc = 0.5 * m_disc * (rf**2 + r0**2)
        m_teeth = 0.5 * rho * jnp.pi * (ra**2 - rf**2) * b
        i_teeth = 0.5 * m_teeth * (ra**2 + rf**2)
        return m_disc + m_teeth, i_disc + i_teeth

    def _holes(self) -> tuple[Array, ...]:
        """Mass (kg) and polar inertia (kg·m², parallel-axis theorem) of the material removed by
        the driven gear's lightening holes."""
        r = 0.5 * self.hole_diameter
        m_one = self.density * jnp.pi * r**2 * self.hole_depth
        i_one = m_one * (0.5 * r**2 + self.hole_pitch_radius**2)
        return self.n_holes * m_one, self.n_holes * i_one

    def masses(self) -> tuple[Array, ...]:
        """(driving, driven) gear masses, kg; the driven one without its lightening holes."""
        m1, _ = self._blank(0)
        m2, _ = self._blank(1)
        mh, _ = self._holes()
        return m1, m2 - mh

    def inertias(self) -> tuple[Array, ...]:
        """(driving, driven) polar moments of inertia about the gear axes, kg·m²."""
        _, i1 = self._blank(0)
        _, i2 = self._blank(1)
        _, ih = self._holes()
        return i1, i2 - ih

    def equivalent_mass(self, rigid_drive: bool = True) -> Array:
        """Mass of the mesh mode along the line of action, kg.

        With the driving gear's motion prescribed (``rigid_drive``) only the driven gear moves:
        :math:`m_e = I_2 / r_{b2}^2`; with both gears free,
        :math:`m_e = (r_{b1}^2/I_1 + r_{b2}^2/I_2)^{-1}`.
        """
        i1, i2 = self.inertias()
        rb1, rb2 = self.base_radii()
        if rigid_drive:
            return i2 / rb2**2
        return 1.0 / (rb1**2 / i1 + rb2**2 / i2)
