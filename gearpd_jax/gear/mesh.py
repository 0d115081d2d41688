"""Time-varying mesh stiffness of a spur-gear pair.

Two models, both pure functions of a :class:`~gearpd_jax.gear.geometry.GearPair` (differentiable with
respect to its array fields):

* **Potential-energy method** (default). Each tooth is a non-uniform cantilever on the gear
  body. Its compliance along the line of action is the sum of bending, shear and axial
  compression terms (Yang & Lin 1987; Tian 2004; written as integrals over the involute
  parameter α following Tian/Wu et al. 2008), a straight segment between root and base circle
  when the root circle lies below the base circle (a simplification of Ma et al. 2014), the
  fillet-foundation (gear body) term of Sainsot, Velex & Duverger (2004) and the Hertzian
  contact term of Yang & Lin, :math:`k_h = \\pi E b / (4(1-\\nu^2))`. A tooth pair's stiffness is

  .. math::  \\frac{1}{k_{pair}} = \\frac{1}{k_h} + \\sum_{i=1,2}
     \\Big(\\frac{1}{k_{b,i}} + \\frac{1}{k_{s,i}} + \\frac{1}{k_{a,i}} + \\frac{1}{k_{f,i}}\\Big)

  and the mesh stiffness is the sum over the pairs in contact.

* **ISO 6336-1 (method B)**: the single-pair stiffness c′ and the mesh stiffness
  :math:`c_{\\gamma\\alpha} = c'(0.75\\varepsilon_\\alpha + 0.25)` (per unit face width), used as
  a rectangular wave whose single-contact level is :math:`c' b` and double-contact level
  :math:`1.75\\,c' b` — the only levels for which its mean is :math:`c_{\\gamma\\alpha} b`.

**Mesh phase.** ``phase`` counts base pitches rolled by the driving gear,
:math:`s = z_1 \\theta_1 / (2\\pi)`. At integer ``phase`` a new tooth pair enters contact at the
start A of the path of contact; pair j sits at :math:`u_j = (\\{s\\} + j)\\,p_b` along AE.

**Smoothing.** A pair's contact is switched on and off by
:math:`w(u) = \\tfrac14[1+\\tanh(u/\\delta)][1+\\tanh((g_\\alpha-u)/\\delta)]` with
:math:`\\delta = ` ``transition_width`` :math:`\\cdot p_b`. The 10–90 % rise spans
:math:`2.2\\,\\delta` along the line of action, i.e. 2.2 · ``transition_width`` of a mesh period.
``transition_width`` → 0 recovers the sharp single/double transitions; at exactly 0 the windows
are sharp steps (not differentiable with respect to the phase at the transitions).

Units: stiffness N/m; ISO per-width stiffness N/m² (1 N/(mm·µm) = 1e9 N/m²).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from gearpd_jax.gear.geometry import GearPair

# Gauss–Legendre rule for the tooth integrals: the integrands are smooth on [-α1, α2], 24 points
# converge to ~1e-10 relative.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)

# Sainsot et al. (2004), Table 2: X* = A/θf² + B hf² + C hf/θf + D/θf + E hf + F for
# X* in (L*, M*, P*, Q*). Fitted for 1.4 <= hf <= 7 and 0.01 <= θf <= 0.12 rad.
_SAINSOT = np.array(
    [
        [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],
        [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],
        [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],
        [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],
    ]
)

# Number of tooth pairs summed in the mesh stiffness: pairs j = -1 .. 3 cover contact ratios
# below 3 including the smoothing tails before entry and after exit.
_PAIRS = np.arange(-1, 4)

STIFFNESS_MODELS = ("potential_energy", "iso")


class ToothCompliance(NamedTuple):
    """Compliances (m/N) of one tooth pair at a contact position, by mechanism.

    Each per-gear field is a pair ``(driving, driven)`` of arrays with the shape of ``u``.
    """

    hertz: Array
    bending: tuple[Array, Array]
    shear: tuple[Array, Array]
    axial: tuple[Array, Array]
    fillet: tuple[Array, Array]

    def total(self) -> Array:
        """Total pair compliance 1/k_pair, m/N."""
        c = self.hertz
        for part in (self.bending, self.shear, self.axial, self.fillet):
            c = c + part[0] + part[1]
        return c


def _involute(a):
    return jnp.tan(a) - a


def _half_base_angle(gear: GearPair, z: int) -> Array:
    """α2: half the tooth's angular thickness at the base circle, π/(2z) + inv α0, rad."""
    return jnp.pi / (2.0 * z) + _involute(gear.pressure_angle)


def roll_angles(gear: GearPair, u) -> tuple[Array, Array]:
    """Roll angles φ (rad) of the contact point on the driving and driven tooth at position
    ``u`` (m) along the path of contact, measured from its start A (the driving gear's root
    side, the driven gear's tip)."""
    u = jnp.asarray(u, dtype=float)
    rb1, rb2 = gear.base_radii()
    _, l2 = gear.tip_path_lengths()
    t1a = gear.line_of_action_length - l2
    return (t1a + u) / rb1, (l2 - u) / rb2


def _tooth_compliances(gear: GearPair, z: int, rb: Array, rf: Array, phi: Array):
    """Bending, shear, axial and fillet compliances (m/N) of one tooth loaded at roll angle
    ``phi`` (rad) along the line of action."""
    e, nu, b = gear.youngs_modulus, gear.poisson_ratio, gear.face_width
    a2 = _half_base_angle(gear, z)
    a1 = phi - a2  # angle between the load and the normal to the tooth centre line
    c1, s1 = jnp.cos(a1), jnp.sin(a1)

    # Involute part: the tooth section at parameter α ∈ [-α1, α_top] has half-thickness
    # rb [sin α + (α2 − α) cos α]. If the root circle is above the base circle the involute
    # (and the cantilever) starts at the root circle instead, at roll angle φf.
    phi_f = jnp.sqrt(jnp.maximum((rf / rb) ** 2 - 1.0, 0.0))
    a_top = a2 - phi_f
    half = 0.5 * (a_top + a1)
    mid = 0.5 * (a_top - a1)
    al = half[..., None] * _GL_X + mid[..., None]
    w = half[..., None] * _GL_W
    c1e, s1e = c1[..., None], s1[..., None]
    lever = a2 - al
    ca, sa = jnp.cos(al), jnp.sin(al)
    h = sa + lever * ca  # half-thickness / rb
    bend = 3.0 * (1.0 + c1e * (lever * sa - ca)) ** 2 * lever * ca / (2.0 * h**3)
    shear = 1.2 * (1.0 + nu) * lever * ca * c1e**2 / h
    axial = lever * ca * s1e**2 / (2.0 * h)
    el = e * b
    inv_kb = jnp.sum(w * bend, axis=-1) / el
    inv_ks = jnp.sum(w * shear, axis=-1) / el
    inv_ka = jnp.sum(w * axial, axis=-1) / el

    # Straight segment between the root circle and the base circle (half-thickness hb), loaded
    # by the moment rb (1 − cos α1 cos α2) F + cos α1 F y at depth y below the base circle.
    hb = rb * (jnp.sin(a_top) + phi_f * jnp.cos(a_top))
    d1 = jnp.maximum(rb * jnp.cos(a2) - jnp.sqrt(jnp.maximum(rf**2 - hb**2, 0.0)), 0.0)
    m0 = rb * (1.0 - c1 * jnp.cos(a2))
    i_b = 2.0 * hb**3 * b / 3.0
    inv_kb = inv_kb + (d1 * (m0**2 + m0 * c1 * d1 + (c1 * d1) ** 2 / 3.0)) / (e * i_b)
    inv_ks = inv_ks + 1.2 * (1.0 + nu) * c1**2 * d1 / (e * hb * b)
    inv_ka = inv_ka + s1**2 * d1 / (2.0 * e * hb * b)

    # Fillet foundation (Sainsot et al. 2004): uf from the root chord to where the load line
    # crosses the tooth centre line (at rb / cos α1 from the gear centre), Sf the root arc.
    theta_f = jnp.arcsin(jnp.clip(hb / rf, 0.0, 1.0))
    hf = rf / gear.bore_radius
    basis = jnp.stack([1.0 / theta_f**2, hf**2, hf / theta_f, 1.0 / theta_f, hf, jnp.ones_like(hf)])
    lstar, mstar, pstar, qstar = jnp.asarray(_SAINSOT) @ basis
    uf = rb / c1 - rf * jnp.cos(theta_f)
    sf = 2.0 * rf * theta_f
    inv_kf = (
        c1**2
        / el
        * (lstar * (uf / sf) ** 2 + mstar * uf / sf + pstar * (1.0 + qstar * (s1 / c1) ** 2))
    )
    return inv_kb, inv_ks, inv_ka, inv_kf


@eqx.filter_jit
def tooth_pair_compliance(gear: GearPair, u) -> ToothCompliance:
    """Compliances of one tooth pair in contact at ``u`` (m) along the path of contact AE.

    Args:
        gear: the gear pair.
        u: contact position(s) measured from the start of contact A, m; any shape, valid in
            [0, g_α] (values outside are clipped to the path).

    Returns:
        A :class:`ToothCompliance` (m/N) with the shape of ``u``.
    """
    u = jnp.clip(jnp.asarray(u, dtype=float), 0.0, gear.path_of_contact)
    phi1, phi2 = roll_angles(gear, u)
    rb1, rb2 = gear.base_radii()
    rf1, rf2 = gear.root_radii()
    g1 = _tooth_compliances(gear, gear.n_teeth_driving, rb1, rf1, phi1)
    g2 = _tooth_compliances(gear, gear.n_teeth_driven, rb2, rf2, phi2)
    hertz = 4.0 * (1.0 - gear.poisson_ratio**2) / (jnp.pi * gear.youngs_modulus * gear.face_width)
    return ToothCompliance(
        hertz=jnp.broadcast_to(hertz, u.shape),
        bending=(g1[0], g2[0]),
        shear=(g1[1], g2[1]),
        axial=(g1[2], g2[2]),
        fillet=(g1[3], g2[3]),
    )


@eqx.filter_jit
def tooth_pair_stiffness(gear: GearPair, u) -> Array:
    """Stiffness (N/m) of one tooth pair in contact at ``u`` (m) along AE (potential energy)."""
    return 1.0 / tooth_pair_compliance(gear, u).total()


@eqx.filter_jit
def contact_window(gear: GearPair, u, transition_width) -> Array:
    """Smoothed indicator (0..1) that a pair at ``u`` (m from A) is in contact.

    ``transition_width`` (fraction of the base pitch) sets δ = width · p_b; at 0 the window is
    the sharp indicator of 0 <= u <= g_α.
    """
    u = jnp.asarray(u, dtype=float)
    g = gear.path_of_contact
    delta = jnp.asarray(transition_width, dtype=float) * gear.base_pitch
    sharp = jnp.where((u >= 0.0) & (u <= g), 1.0, 0.0)
    safe = jnp.where(delta > 0, delta, 1.0)
    smooth = 0.25 * (1.0 + jnp.tanh(u / safe)) * (1.0 + jnp.tanh((g - u) / safe))
    return jnp.where(delta > 0, smooth, sharp)


def _pair_positions(gear: GearPair, phase):
    phase = jnp.asarray(phase, dtype=float)
    frac = phase - jnp.floor(phase)
    return (frac[..., None] + jnp.asarray(_PAIRS, dtype=float)) * gear.base_pitch


@eqx.filter_jit
def pairs_in_contact(gear: GearPair, phase, transition_width=0.01) -> Array:
    """Smoothed number of tooth pairs in contact at mesh ``phase`` (1 or 2 for 1 < ε_α < 2)."""
    u = _pair_positions(gear, phase)
    return jnp.sum(contact_window(gear, u, transition_width), axis=-1)


@eqx.filter_jit
def mesh_stiffness(gear: GearPair, phase, transition_width=0.01, model="potential_energy") -> Array:
    """Mesh stiffness k (N/m) along the line of action at mesh ``phase``.

    Args:
        gear: the gear pair.
        phase: mesh phase s = z1 θ1 / (2π) (base pitches rolled; any shape). k is periodic in s
            with period 1, i.e. periodic in time with the mesh period.
        transition_width: smoothing of the single/double transitions, fraction of the base
            pitch (default 0.01: a 10–90 % rise over 2.2 % of a mesh period). 0 = sharp.
        model: ``"potential_energy"`` (default) or ``"iso"`` (ISO 6336 c′ / c_γα wave).

    Returns:
        k with the shape of ``phase``, N/m.
    """
    if model not in STIFFNESS_MODELS:
        raise ValueError(f"model must be one of {STIFFNESS_MODELS}, got {model!r}")
    if model == "iso":
        n = pairs_in_contact(gear, phase, transition_width)
        c_prime, _ = iso_stiffness(gear)
        return c_prime * gear.face_width * (1.0 + 0.75 * (n - 1.0))
    u = _pair_positions(gear, phase)
    k_pair = tooth_pair_stiffness(gear, u)
    return jnp.sum(contact_window(gear, u, transition_width) * k_pair, axis=-1)


@eqx.filter_jit
def mesh_stiffness_at(
    gear: GearPair, t, rpm, transition_width=0.01, model="potential_energy"
) -> Array:
    """k(t) (N/m) at time ``t`` (s) for a driving gear turning at constant ``rpm`` from phase 0."""
    phase = gear.mesh_frequency(rpm) * jnp.asarray(t, dtype=float)
    return mesh_stiffness(gear, phase, transition_width, model)


@eqx.filter_jit
def mean_mesh_stiffness(
    gear: GearPair, transition_width=0.01, model="potential_energy", n=512
) -> Array:
    """Mean of k over one mesh period (N/m), by the periodic trapezoidal rule on ``n`` points."""
    phase = jnp.arange(n, dtype=float) / n
    return jnp.mean(mesh_stiffness(gear, phase, transition_width, model))


@eqx.filter_jit
def single_double_stiffness(gear: GearPair) -> tuple[Array, Array]:
    """Potential-energy mesh stiffness (N/m) in the middle of the single-contact zone and of the
    first double-contact zone (sharp transitions): the lower and upper levels of k."""
    eps = gear.contact_ratio
    # Double contact for {s} in [0, ε−1], single for {s} in [ε−1, 1].
    s_single = 0.5 * ((eps - 1.0) + 1.0)
    s_double = 0.5 * (eps - 1.0)
    k = mesh_stiffness(gear, jnp.stack([s_single, s_double]), transition_width=0.0)
    return k[0], k[1]


@eqx.filter_jit
def iso_stiffness(
    gear: GearPair, basic_rack_dedendum_coeff=None, c_m=0.8, c_r=1.0
) -> tuple[Array, Array]:
    """ISO 6336-1 (method B) single-pair stiffness c′ and mesh stiffness c_γα, N/m².

    .. math::
        q' = C_1 + \\frac{C_2}{z_1} + \\frac{C_3}{z_2} \\quad (x_1 = x_2 = 0),\\qquad
        c' = \\frac{1}{q'} C_M C_R C_B,\\qquad c_{\\gamma\\alpha} = c'(0.75\\varepsilon_\\alpha + 0.25)

    with C1 = 0.04723, C2 = 0.15551, C3 = 0.25791 (mm·µm/N), C_M = 0.8 (theoretical-to-measured
    factor), C_R = 1 (solid blank) and the basic-rack factor
    :math:`C_B = [1 + 0.5(1.2 - h_{fP}/m)][1 - 0.02(20° - \\alpha)]`.

    Args:
        gear: the pair (spur, unshifted, steel/steel; the ISO constants are for E ≈ 206 GPa and
            scale with E/206 GPa here).
        basic_rack_dedendum_coeff: h_fP/m of the basic rack; default the gear's dedendum
            coefficient (1.25, C_B = 0.975, c′ = 12.1 N/(mm·µm)). With 1.2 (C_B = 1) the
            familiar c′ = 12.4 and c_γα = 18.0 N/(mm·µm) of this pair result.
        c_m: C_M (0.8).
        c_r: gear-blank factor C_R (1 for solid gears).

    Returns:
        (c′, c_γα) per unit face width, N/m² (multiply by the face width for N/m).
    """
    hfp = gear.dedendum_coeff if basic_rack_dedendum_coeff is None else basic_rack_dedendum_coeff
    z1, z2 = gear.teeth
    q = 0.04723 + 0.15551 / z1 + 0.25791 / z2  # mm·µm/N
    c_b = (1.0 + 0.5 * (1.2 - hfp)) * (1.0 - 0.02 * (20.0 - jnp.degrees(gear.pressure_angle)))
    c_prime = 1e9 / q * c_m * c_r * c_b * gear.youngs_modulus / 206e9
    return c_prime, c_prime * (0.75 * gear.contact_ratio + 0.25)


@eqx.filter_jit
def _chebyshev_compliance(gear: GearPair, degree: int) -> Array:
    """Chebyshev coefficients of the pair compliance on [0, g_α] from ``degree`` nodes."""
    j = np.arange(degree)
    x = np.cos(np.pi * (j + 0.5) / degree)
    f = tooth_pair_compliance(gear, 0.5 * gear.path_of_contact * (1.0 + jnp.asarray(x))).total()
    basis = np.cos(np.pi * np.outer(j, j + 0.5) / degree) * (2.0 / degree)
    basis[0] *= 0.5
    return jnp.asarray(basis) @ f


class MeshStiffness(eqx.Module):
    """k(phase) precomputed for repeated evaluation (the ODE right-hand side).

    The pair compliance along AE is smooth, so it is replaced by a Chebyshev expansion fitted
    once at ``degree`` Chebyshev nodes (relative error ~1e-9 at degree 24, checked in the tests);
    each call then costs a Clenshaw sum per tooth pair instead of the tooth integrals.
    Differentiable with respect to the gear parameters through the fitted coefficients.

    Attributes:
        coeffs: Chebyshev coefficients of the pair compliance (m/N) on [0, g_α], shape (degree,).
        path_of_contact: g_α, m.
        base_pitch: p_b, m.
        transition_width: smoothing width, fraction of p_b.
        iso_levels: (c′ b, 1.75 c′ b) in N/m, used when ``model == "iso"``.
        model: ``"potential_energy"`` or ``"iso"`` (static).
    """

    coeffs: Array
    path_of_contact: Array
    base_pitch: Array
    transition_width: Array
    iso_single: Array
    model: str = eqx.field(static=True)

    def __init__(self, gear: GearPair, transition_width=0.01, model="potential_energy", degree=24):
        if model not in STIFFNESS_MODELS:
            raise ValueError(f"model must be one of {STIFFNESS_MODELS}, got {model!r}")
        g = gear.path_of_contact
        self.coeffs = _chebyshev_compliance(gear, degree)
        self.path_of_contact = g
        self.base_pitch = gear.base_pitch
        self.transition_width = jnp.asarray(transition_width, dtype=float)
        self.iso_single = iso_stiffness(gear)[0] * gear.face_width
        self.model = model

    def _window(self, u):
        g = self.path_of_contact
        delta = self.transition_width * self.base_pitch
        safe = jnp.where(delta > 0, delta, 1.0)
        smooth = 0.25 * (1.0 + jnp.tanh(u / safe)) * (1.0 + jnp.tanh((g - u) / safe))
        sharp = jnp.where((u >= 0.0) & (u <= g), 1.0, 0.0)
        return jnp.where(delta > 0, smooth, sharp)

    def pair_compliance(self, u) -> Array:
        """Pair compliance (m/N) at ``u`` (m along AE, clipped to the path), Clenshaw sum."""
        x = 2.0 * jnp.clip(u, 0.0, self.path_of_contact) / self.path_of_contact - 1.0
        b1 = jnp.zeros_like(x)
        b2 = jnp.zeros_like(x)
        for c in self.coeffs[:0:-1]:
            b1, b2 = 2.0 * x * b1 - b2 + c, b1
        return x * b1 - b2 + self.coeffs[0]

    def __call__(self, phase) -> Array:
        """Mesh stiffness (N/m) at mesh phase ``phase`` (any shape)."""
        phase = jnp.asarray(phase, dtype=float)
        frac = phase - jnp.floor(phase)
        u = (frac[..., None] + jnp.asarray(_PAIRS, dtype=float)) * self.base_pitch
        w = self._window(u)
        if self.model == "iso":
            n = jnp.sum(w, axis=-1)
            return self.iso_single * (1.0 + 0.75 * (n - 1.0))
        return jnp.sum(w / self.pair_compliance(u), axis=-1)
