"""Equivalent carrier parameters (Eqs. 7-12) against the paper's Tables 1, 2 and 5.

Also pins down the inconsistencies of the published parameters documented in
``gearpd_jax/_carrier_params.py`` and ``docs/gear.md``.
"""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest

from gearpd_jax.dem.carrier import CarrierParams
from gearpd_jax.gear import carrier_params as cp

# Table 1 and Table 2 (0..800 rpm, step 100).
T12_RPM = np.arange(0.0, 900.0, 100.0)
T1_ME = np.array([1.643, 1.699, 1.852, 2.062, 2.273, 2.438, 2.546, 2.586, 2.486])
T2_KE = 1e3 * np.array([3.8502, 4.0425, 4.5937, 5.4240, 6.3902, 7.3352, 8.1792, 8.8345, 8.9740])
T2_CE = np.array([0.1591, 0.1658, 0.1845, 0.2115, 0.2411, 0.2675, 0.2886, 0.3023, 0.2987])
# Table 5 (200..1200 rpm, step 200); its Ke column is printed as "kg/m" but is kN/m.
T5_RPM = np.arange(200.0, 1300.0, 200.0)
T5_ME = np.array([1.9496, 2.2594, 2.4692, 2.5790, 2.5890, 2.4990])
T5_KE = 1e3 * np.array([4.5942, 6.3852, 8.1959, 8.9909, 7.7349, 3.3924])
T5_CE = np.array([0.1850, 0.2401, 0.2896, 0.2988, 0.2329, 0.0572])


def test_tables_1_and_2_within_1p5_percent():
    p = cp.carrier_params_at(T12_RPM)
    assert isinstance(p, CarrierParams)
    np.testing.assert_allclose(p.mass, T1_ME, rtol=0.015)
    np.testing.assert_allclose(p.stiffness, T2_KE, rtol=0.015)
    np.testing.assert_allclose(p.damping, T2_CE, rtol=0.015)
    # Eq. 10 with −5.735e−9 actually reproduces Table 1 to 0.61 %.
    np.testing.assert_allclose(cp.mass_eq10(T12_RPM), T1_ME, rtol=0.0061)


def test_table_5_within_1p5_percent_and_its_mass_is_a_quadratic():
    p = cp.carrier_params_at(T5_RPM, me_fit="table5")
    np.testing.assert_allclose(p.mass, T5_ME, rtol=0.015)
    np.testing.assert_allclose(p.stiffness, T5_KE, rtol=0.015)
    np.testing.assert_allclose(p.damping, T5_CE, rtol=0.015)
    np.testing.assert_allclose(cp.mass_table5(T5_RPM), T5_ME, rtol=2e-4)
    # Constant second difference −0.1 kg per 200 rpm; extrapolated Me(0) = 1.5398 kg.
    np.testing.assert_allclose(np.diff(T5_ME, 2), -0.1, atol=5e-4)
    assert float(cp.mass_table5(0.0)) == pytest.approx(1.5398, abs=1e-12)
    # "auto" takes Table 5 from 1000 rpm on.
    auto = cp.carrier_params_at(T5_RPM[-2:])
    np.testing.assert_allclose(auto.mass, T5_ME[-2:], rtol=2e-4)


def test_table_5_mass_is_not_eq10():
    # Inconsistency 1: Eq. 10 and Table 5 disagree, grossly above Eq. 10's 0-800 rpm range.
    eq10 = np.asarray(cp.mass_eq10(T5_RPM))
    np.testing.assert_allclose(eq10[[2, 4, 5]], [2.56, 1.76, 0.10], atol=0.01)
    assert abs(eq10[2] / T5_ME[2] - 1) > 0.03
    assert eq10[-1] < 0.05 * T5_ME[-1]


def test_table_2_damping_is_two_per_mille_of_critical():
    # Inconsistency 2: Ce = 2 ζ sqrt(Ke Me) with ζ = 0.001 at all nine speeds of Tables 1-2,
    # not ζ(e = 0.75) of Eq. 11's text.
    zeta = T2_CE / (2 * np.sqrt(T2_KE * T1_ME))
    np.testing.assert_allclose(zeta, 1e-3, rtol=5e-4)
    z_e = float(cp.damping_ratio_from_restitution(0.75))
    assert z_e == pytest.approx(-np.log(0.75) / np.sqrt(np.pi**2 + np.log(0.75) ** 2), rel=1e-12)
    assert z_e > 50 * zeta.max()
    # Inconsistency 5: Table 5 breaks that relation above 800 rpm.
    zeta5 = T5_CE / (2 * np.sqrt(T5_KE * T5_ME))
    assert zeta5[-1] < 0.5e-3


def test_eq7_eq8_functions_and_the_papers_frequencies():
    # Round trip: two FE models of one carrier (Ke, Me) with container masses M1, M2.
    ke, me, m1, m2 = 8000.0, 2.5, 0.0, 0.3
    f1 = np.sqrt(ke / (me + m1)) / (2 * np.pi)
    f2 = np.sqrt(ke / (me + m2)) / (2 * np.pi)
    assert float(cp.mass_from_frequencies(f1, f2, m1, m2)) == pytest.approx(me, rel=1e-12)
    assert float(cp.stiffness_from_frequency(f1, me, m1)) == pytest.approx(ke, rel=1e-12)
    c = float(cp.damping_from_frequency(f1, me, 0.01, m1))
    assert c == pytest.approx(2 * 0.01 * np.sqrt(ke * me), rel=1e-12)
    # Inconsistency 3: Table 2's Ke is not 4π² f_I1² Me (Eq. 7 with M1 = 0): the implied
    # frequency sqrt(Ke/Me)/2π is 6 % above Eq. 9's f_I1 at rest and 25 % below it at 800 rpm.
    f_implied = np.sqrt(T2_KE / T1_ME) / (2 * np.pi)
    np.testing.assert_allclose(f_implied[[0, 6, 8]], [7.70, 9.02, 9.56], atol=0.01)
    f_eq9 = np.asarray(cp.f_i1(T12_RPM))
    np.testing.assert_allclose(f_eq9[[0, 6, 8]], [7.296, 10.113, 12.684], atol=1e-3)
    assert f_implied[0] > 1.05 * f_eq9[0] and f_implied[-1] < 0.76 * f_eq9[-1]
    # Inconsistency 4: Eq. 8 with Eq. 9 (f_I2 > f_I1), M1 = 0 and a container M2 > 0 is negative.
    assert float(cp.mass_from_frequencies(cp.f_i1(600.0), cp.f_i2(600.0), 0.0, 0.2)) < 0
    assert np.all(np.asarray(cp.f_i2(T12_RPM)) > np.asarray(cp.f_i1(T12_RPM)))


def test_auto_mass_is_continuous_and_differentiable():
    n = jnp.linspace(0.0, 1200.0, 2401)
    me = np.asarray(cp.equivalent_mass(n))
    assert np.max(np.abs(np.diff(me))) < 2e-3  # no jump at 800 or 1000 rpm
    np.testing.assert_allclose(cp.equivalent_mass(800.0), cp.mass_eq10(800.0), rtol=1e-12)
    np.testing.assert_allclose(cp.equivalent_mass(1000.0), cp.mass_table5(1000.0), rtol=1e-12)
    for r in (300.0, 850.0, 950.0, 1100.0):
        for fn in (
            lambda x: cp.carrier_params_at(x).mass,
            lambda x: cp.carrier_params_at(x).stiffness,
        ):
            g = float(jax.grad(fn)(r))
            fd = (float(fn(r + 1e-3)) - float(fn(r - 1e-3))) / 2e-3
            assert g == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_bad_input_raises_naming_the_argument():
    for bad in (-1.0, 1300.0, np.array([100.0, 1500.0]), float("nan")):
        with pytest.raises(ValueError, match="rpm"):
            cp.carrier_params_at(bad)
    with pytest.raises(ValueError, match="me_fit"):
        cp.carrier_params_at(600.0, me_fit="eq11")
