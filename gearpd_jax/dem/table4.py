"""The paper's Table 4: the linear spring–dashpot coefficients per particle diameter.

Xiao et al. (2016) list, for 1–9 mm steel spheres at 600 rpm, a normal stiffness k_n and a
tangential stiffness k_s (kN/m), a normal and a tangential damping coefficient c_n and c_s
(N·s/m), and e = 0.7. Contact law ``table4`` (:class:`gearpd_jax.dem.contact.TabulatedSpringDashpot`)
uses these numbers exactly as printed, for particle–particle and particle–wall contacts alike
(the table has one row per diameter), interpolated linearly in d between its rows:
F_n = k_n δ + c_n δ̇, tangential spring k_s with damping c_s.

What the numbers are (``../shared/paper-notes.md``; checked by ``tests/test_table4.py``):

* k_n of rows 2–9 is Eq. 15's constant √(2R) E / (3(1 − ν²)) with E = 210 GPa (not the 206 GPa
  the text gives), read as a linear stiffness; row 1 is 2.1 times below it (a misprint, or what
  the paper's DEM ran: the table is used as printed).
* k_s / k_n = (1 − ν)/(1 − ν/2) = 0.8372 (Eq. 14, ν = 0.28) in every row.
* c_s / c_n = 1 / 0.8372 in every row, so c_s = c_n k_n / k_s reproduces the column to its
  printed digits; the law computes it that way.
* c_n is not Eq. 16's critical damping 2√(m k_n): it is about 2.4 % of it. As a damping ratio
  it gives a restitution of about 0.93 against a wall and 0.90 between two spheres
  (:func:`implied_restitution`), not the 0.7 the table lists beside it. The configuration's
  ``restitution`` is therefore unused under this law.
"""

from __future__ import annotations

import math

import numpy as np

#: Diameters of the rows, mm.
D_MM = np.arange(1.0, 10.0)
#: Normal stiffness k_n, N/m (the table's kN/m × 1e3).
K_N = np.array([1_143_764, 3_396_805, 4_160_219, 4_803_807, 5_370_820, 5_883_438, 6_354_839,
                6_793_609, 7_205_711], dtype=float) * 1e3
#: Tangential stiffness k_s, N/m.
K_S = np.array([957_570, 2_843_837, 3_482_974, 4_021_792, 4_496_500, 4_925_669, 5_320_330,
                5_687_673, 6_032_688], dtype=float) * 1e3
#: Normal damping coefficient c_n, N·s/m.
C_N = np.array([3.276837, 16.20837, 32.91907, 54.46046, 80.49767, 110.7377, 145.0247, 183.1647,
                225.11])
#: Tangential damping coefficient c_s as printed, N·s/m (the law uses c_n k_n / k_s).
C_S = np.array([3.914, 19.36, 39.32, 65.05, 96.15, 132.27, 173.22, 218.78, 268.87])


def coefficients(diameter_m, xp=np):
    """(k_n N/m, k_s N/m, c_n N·s/m) at a diameter in m, linear in d between the table's rows.

    ``xp``: ``numpy`` or ``jax.numpy`` (then differentiable in the diameter). Outside 1–9 mm the
    end rows' segments are not extended: the configuration refuses such a diameter."""
    d_mm = diameter_m * 1e3
    return tuple(xp.interp(d_mm, xp.asarray(D_MM), xp.asarray(col)) for col in (K_N, K_S, C_N))


def implied_restitution(diameter_mm: float, density: float = 7850.0, pair: bool = True) -> float:
    """The restitution the table's (k_n, c_n) give a linear contact: e = exp(−πζ/√(1 − ζ²)),
    ζ = c_n / (2√(m* k_n)), m* = m/2 between two equal spheres (``pair``), m against a wall."""
    k, _, c = coefficients(diameter_mm * 1e-3)
    m = density * math.pi / 6.0 * (diameter_mm * 1e-3) ** 3
    m_eff = 0.5 * m if pair else m
    zeta = float(c) / (2.0 * math.sqrt(m_eff * float(k)))
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))
