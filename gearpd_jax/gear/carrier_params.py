"""Speed-dependent equivalent-carrier parameters from the paper's fits (Xiao et al. 2016, Eqs. 7–12).

Speeds ``rpm`` are the gear's rotational speed in rev/min, as in the paper's fits. All functions
are pure ``jax.numpy`` and differentiable with respect to ``rpm``.

* Eq. 9, first natural frequencies of the FE gear models (Hz):
  :math:`f_{I1} = 3.447\\mathrm{e}{-9}\\,n^3 + 5.371\\mathrm{e}{-6}\\,n^2 + 2.322\\mathrm{e}{-4}\\,n + 7.296`,
  :math:`f_{I2} = 3.649\\mathrm{e}{-9}\\,n^3 + 5.512\\mathrm{e}{-6}\\,n^2 + 2.795\\mathrm{e}{-4}\\,n + 7.555`.
* Eq. 10, equivalent mass (kg), fitted to Table 1 over 0–800 rpm (the leading coefficient's
  exponent is lost in print; −5.735e−9 reproduces Table 1 within 0.61 %):
  :math:`M_e = -5.735\\mathrm{e}{-9}\\,n^3 + 5.633\\mathrm{e}{-6}\\,n^2 + 2.223\\mathrm{e}{-4}\\,n + 1.636`.
  Extrapolated it collapses (0.10 kg at 1200 rpm), so it must not be used above 800 rpm.
* Table 5's Me column (200–1200 rpm) is an exact quadratic, second difference −0.1 kg per
  200 rpm: :math:`M_e = 1.5398 + 2.299\\mathrm{e}{-3}\\,n - 1.25\\mathrm{e}{-6}\\,n^2`
  (matches the six printed values to 0.016 %).
* Eq. 12, stiffness and damping fits (kN/m and N·s/m), valid 0–1200 rpm; they reproduce Table 2
  and Table 5's Ke and Ce columns within 0.6 %:
  :math:`K_e = -2.157\\mathrm{e}{-8}\\,n^3 + 2.613\\mathrm{e}{-5}\\,n^2 - 6.834\\mathrm{e}{-4}\\,n + 3.85827`,
  :math:`C_e = -7.226\\mathrm{e}{-10}\\,n^3 + 7.962\\mathrm{e}{-7}\\,n^2 + 4.677\\mathrm{e}{-7}\\,n + 0.1588`.
* Eqs. 7, 8 and 11 as functions (:func:`stiffness_from_frequency`, :func:`mass_from_frequencies`,
  :func:`damping_from_frequency`) to derive one's own parameters from two FE frequencies.

Inconsistencies of the published parameters (checked in ``tests/test_carrier_params.py``):

1. Table 5's Me is not Eq. 10 (2.47 vs 2.56 kg at 600 rpm, 2.50 vs 0.10 kg at 1200 rpm).
2. Table 2's Ce is :math:`2\\zeta\\sqrt{K_e M_e}` with Table 1's Me and ζ = 0.001 at all nine
   speeds (to 0.03 %), not the ζ ≈ 0.09 of the restitution coefficient 0.75 quoted with Eq. 11.
3. Table 2's Ke is not :math:`4\\pi^2 f_{I1}^2 M_e` (Eq. 7 with M1 = 0, the paper's gear 1):
   :math:`\\sqrt{K_e/M_e}/2\\pi` runs 7.70–9.56 Hz while Eq. 9 gives 7.30–12.68 Hz
   (6 % above at rest, 25 % below at 800 rpm).
4. Eq. 8 with Eq. 9 (f_I2 > f_I1) and M1 = 0 gives a negative Me for any positive container mass
   M2: adding a container must lower the frequency, so the two fits are labelled the other way
   round; and the container mass implied then varies with speed (0.12 kg at 0, 0.20 kg at
   600 rpm).
5. Table 5's Ce above 800 rpm no longer satisfies item 2 (ζ falls to 3e−4 at 1200 rpm).

``me_fit="auto"`` (the default of :func:`carrier_params_at`) uses Eq. 10 up to 800 rpm (its fitted
range, Table 1 — also the 2.546 kg of Table 4 used for the paper's 600 rpm DEM runs), Table 5's
quadratic from 1000 rpm (the values of the paper's speed sweep, Fig. 19), and a C¹ smoothstep
blend of the two between 800 and 1000 rpm so the mass stays differentiable in speed.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array

from gearpd_jax.dem.carrier import CarrierParams
from gearpd_jax.gear.geometry import _is_concrete

#: Speed range of the paper's fits (Eq. 12 turns negative just above 1290 rpm), rpm.
RPM_RANGE = (0.0, 1200.0)
#: Upper end of Eq. 9–10's fitted range (Table 1), rpm.
EQ10_MAX_RPM = 800.0
#: End of the blend from Eq. 10 to Table 5 in ``me_fit="auto"``, rpm.
TABLE5_FROM_RPM = 1000.0

ME_FITS = ("auto", "eq10", "table5")


def _poly(c, n):
    n = jnp.asarray(n, dtype=float)
    return ((c[0] * n + c[1]) * n + c[2]) * n + c[3]


def _check_rpm(rpm) -> None:
    if _is_concrete(rpm):
        v = np.asarray(rpm, dtype=float)
        if not np.all(np.isfinite(v)) or np.any(v < RPM_RANGE[0]) or np.any(v > RPM_RANGE[1]):
            raise ValueError(
                f"rpm must lie in [{RPM_RANGE[0]:g}, {RPM_RANGE[1]:g}] rev/min, the range of the "
                f"paper's fits (Eq. 9-12), got {rpm!r}"
            )


def f_i1(rpm) -> Array:
    """Eq. 9: first natural frequency of gear 1 (holes as containers), Hz."""
    return _poly((3.447e-9, 5.371e-6, 2.322e-4, 7.296), rpm)


def f_i2(rpm) -> Array:
    """Eq. 9: first natural frequency of gear 2 (added containers), Hz."""
    return _poly((3.649e-9, 5.512e-6, 2.795e-4, 7.555), rpm)


def mass_eq10(rpm) -> Array:
    """Eq. 10: equivalent mass Me, kg (fitted 0–800 rpm; do not extrapolate)."""
    return _poly((-5.735e-9, 5.633e-6, 2.223e-4, 1.636), rpm)


def mass_table5(rpm) -> Array:
    """Table 5's equivalent mass as the exact quadratic it is, kg (200–1200 rpm printed)."""
    n = jnp.asarray(rpm, dtype=float)
    return 1.5398 + 2.299e-3 * n - 1.25e-6 * n**2


def equivalent_mass(rpm, me_fit: str = "auto") -> Array:
    """Equivalent carrier mass Me (kg) by ``me_fit``: ``"eq10"``, ``"table5"`` or ``"auto"``
    (Eq. 10 ≤ 800 rpm, Table 5 ≥ 1000 rpm, C¹ blend between)."""
    if me_fit not in ME_FITS:
        raise ValueError(f"me_fit must be one of {ME_FITS}, got {me_fit!r}")
    if me_fit == "eq10":
        return mass_eq10(rpm)
    if me_fit == "table5":
        return mass_table5(rpm)
    n = jnp.asarray(rpm, dtype=float)
    s = jnp.clip((n - EQ10_MAX_RPM) / (TABLE5_FROM_RPM - EQ10_MAX_RPM), 0.0, 1.0)
    w = s * s * (3.0 - 2.0 * s)
    return (1.0 - w) * mass_eq10(n) + w * mass_table5(n)


def stiffness_eq12(rpm) -> Array:
    """Eq. 12: equivalent stiffness Ke, N/m (the fit is printed in kN/m)."""
    return 1e3 * _poly((-2.157e-8, 2.613e-5, -6.834e-4, 3.85827), rpm)


def damping_eq12(rpm) -> Array:
    """Eq. 12: equivalent damping Ce, N·s/m."""
    return _poly((-7.226e-10, 7.962e-7, 4.677e-7, 0.1588), rpm)


def stiffness_from_frequency(f_hz, me, m_added=0.0) -> Array:
    """Eq. 7 / 11: :math:`K_e = 4\\pi^2 f^2 (M_e + M)`, N/m, from a natural frequency (Hz),
    the equivalent mass and the container mass (kg)."""
    return 4.0 * jnp.pi**2 * jnp.asarray(f_hz) ** 2 * (jnp.asarray(me) + m_added)


def damping_from_frequency(f_hz, me, zeta, m_added=0.0) -> Array:
    """Eq. 11: :math:`C_e = 4\\pi\\zeta f (M_e + M)`, N·s/m."""
    return 4.0 * jnp.pi * zeta * jnp.asarray(f_hz) * (jnp.asarray(me) + m_added)


def mass_from_frequencies(f1_hz, f2_hz, m1, m2) -> Array:
    """Eq. 8: :math:`M_e = (f_2^2 M_2 - f_1^2 M_1)/(f_1^2 - f_2^2)`, kg, from the first natural
    frequencies (Hz) of the same gear carrying container masses M1 and M2 (kg). Positive only
    when the heavier model has the lower frequency."""
    f1, f2 = jnp.asarray(f1_hz) ** 2, jnp.asarray(f2_hz) ** 2
    return (f2 * m2 - f1 * m1) / (f1 - f2)


def damping_ratio_from_restitution(e) -> Array:
    """Damping ratio of a linear spring–dashpot impact with restitution ``e`` (0 < e <= 1):
    :math:`\\zeta = -\\ln e / \\sqrt{\\pi^2 + \\ln^2 e}` (0.113 for e = 0.7, 0.091 for 0.75)."""
    le = jnp.log(jnp.asarray(e, dtype=float))
    return -le / jnp.sqrt(jnp.pi**2 + le**2)


def carrier_params_at(rpm, me_fit: str = "auto") -> CarrierParams:
    """Equivalent carrier parameters at a gear speed from the paper's fits.

    Mass from :func:`equivalent_mass` (``me_fit``: ``"auto"`` = Eq. 10 up to 800 rpm, Table 5's
    quadratic from 1000 rpm, smooth blend in between; ``"eq10"``; ``"table5"``), stiffness and
    damping from Eq. 12 at every speed.

    Args:
        rpm: gear speed, rev/min, in [0, 1200] (scalar or array; differentiable).
        me_fit: which mass fit to use.

    Returns:
        :class:`~gearpd_jax.dem.carrier.CarrierParams` (kg, N/m, N·s/m), arrays of ``rpm``'s shape.

    Raises:
        ValueError: naming ``rpm`` outside [0, 1200] or ``me_fit`` if unknown.
    """
    if me_fit not in ME_FITS:
        raise ValueError(f"me_fit must be one of {ME_FITS}, got {me_fit!r}")
    _check_rpm(rpm)
    return CarrierParams(
        mass=equivalent_mass(rpm, me_fit),
        stiffness=stiffness_eq12(rpm),
        damping=damping_eq12(rpm),
    )
