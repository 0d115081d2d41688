"""Mesh stiffness: ISO 6336 values, potential-energy integrals, periodicity, smoothing."""

import jax

jax.config.update("jax_enable_x64", True)

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from gearpd_jax.gear import mesh as ms
from gearpd_jax.gear.geometry import GearPair

GEAR = GearPair()
N_PER_MM_UM = 1e9  # 1 N/(mm·µm) in N/m²
# One compilation per function instead of op-by-op dispatch on large arrays.
mesh_k = jax.jit(ms.mesh_stiffness, static_argnames="model")
pairs_k = jax.jit(ms.pairs_in_contact)


def test_iso_single_and_mesh_stiffness_hand_values():
    # ISO 6336-1 method B, x = 0, z = 24/24: q' = C1 + C2/z1 + C3/z2, c' = C_M C_R C_B / q'.
    q = 0.04723 + 0.15551 / 24 + 0.25791 / 24
    eps = float(GEAR.contact_ratio)
    c_b1, c_g1 = ms.iso_stiffness(GEAR, basic_rack_dedendum_coeff=1.2)  # C_B = 1
    assert float(c_b1) / N_PER_MM_UM == pytest.approx(0.8 / q, rel=1e-12)
    assert float(c_b1) / N_PER_MM_UM == pytest.approx(12.4, abs=0.05)  # the issue's ≈12.4
    assert float(c_g1) / N_PER_MM_UM == pytest.approx(0.8 / q * (0.75 * eps + 0.25), rel=1e-12)
    assert float(c_g1) / N_PER_MM_UM == pytest.approx(18.0, abs=0.05)  # the issue's ≈18.0
    # With the gear's own dedendum (h_fP = 1.25 m): C_B = 1 + 0.5 (1.2 − 1.25) = 0.975.
    c_p, _ = ms.iso_stiffness(GEAR)
    assert float(c_p) / N_PER_MM_UM == pytest.approx(0.8 * 0.975 / q, rel=1e-12)


def _tian_integrals(alpha1, alpha2, e, nu, b):
    """Bending, shear, axial compliances by scipy quadrature of Tian's (2004) integrands."""

    def h(a):
        return math.sin(a) + (alpha2 - a) * math.cos(a)

    c1, s1 = math.cos(alpha1), math.sin(alpha1)
    kb = quad(
        lambda a: (
            3
            * (1 + c1 * ((alpha2 - a) * math.sin(a) - math.cos(a))) ** 2
            * (alpha2 - a)
            * math.cos(a)
            / (2 * h(a) ** 3)
        ),
        -alpha1,
        alpha2,
    )[0]
    ks = quad(
        lambda a: 1.2 * (1 + nu) * (alpha2 - a) * math.cos(a) * c1**2 / h(a), -alpha1, alpha2
    )[0]
    ka = quad(lambda a: (alpha2 - a) * math.cos(a) * s1**2 / (2 * h(a)), -alpha1, alpha2)[0]
    return kb / (e * b), ks / (e * b), ka / (e * b)


def test_tooth_compliances_against_independent_quadrature_and_closed_forms():
    e, nu, b = 206e9, 0.28, 30e-3
    rb = float(GEAR.base_radii()[0])
    rf = float(GEAR.root_radii()[0])
    alpha2 = math.pi / 48 + math.tan(ALPHA0) - ALPHA0
    u = 0.3 * float(GEAR.path_of_contact)
    c = ms.tooth_pair_compliance(GEAR, u)
    phi1 = float(ms.roll_angles(GEAR, u)[0])
    alpha1 = phi1 - alpha2
    kb, ks, ka = _tian_integrals(alpha1, alpha2, e, nu, b)
    # The root segment (root circle below base circle) adds closed-form beam terms.
    hb = rb * math.sin(alpha2)
    d1 = rb * math.cos(alpha2) - math.sqrt(rf**2 - hb**2)
    m0 = rb * (1 - math.cos(alpha1) * math.cos(alpha2))
    i_b = 2 * hb**3 * b / 3
    kb += quad(lambda y: (m0 + math.cos(alpha1) * y) ** 2, 0, d1)[0] / (e * i_b)
    ks += 1.2 * (1 + nu) * math.cos(alpha1) ** 2 * d1 / (e * hb * b)
    ka += math.sin(alpha1) ** 2 * d1 / (2 * e * hb * b)
    assert float(c.bending[0]) == pytest.approx(kb, rel=1e-9)
    assert float(c.shear[0]) == pytest.approx(ks, rel=1e-9)
    assert float(c.axial[0]) == pytest.approx(ka, rel=1e-9)
    # Hertz (Yang & Lin): k_h = π E b / (4 (1 − ν²)).
    assert 1.0 / float(c.hertz) == pytest.approx(math.pi * e * b / (4 * (1 - nu**2)), rel=1e-12)
    # Sainsot fillet foundation evaluated by hand at the same point.
    tf = math.asin(hb / rf)
    hf = rf / 10e-3
    coef = ms._SAINSOT
    x = [coef[i] @ np.array([1 / tf**2, hf**2, hf / tf, 1 / tf, hf, 1.0]) for i in range(4)]
    uf = rb / math.cos(alpha1) - rf * math.cos(tf)
    sf = 2 * rf * tf
    kf = (
        math.cos(alpha1) ** 2
        / (e * b)
        * (x[0] * (uf / sf) ** 2 + x[1] * uf / sf + x[2] * (1 + x[3] * math.tan(alpha1) ** 2))
    )
    assert float(c.fillet[0]) == pytest.approx(kf, rel=1e-12)


ALPHA0 = math.radians(20.0)


def test_pair_stiffness_symmetric_for_equal_gears_and_chebyshev_exact():
    g = float(GEAR.path_of_contact)
    u = jnp.linspace(0.0, g, 41)
    k = ms.tooth_pair_stiffness(GEAR, u)
    np.testing.assert_allclose(k, k[::-1], rtol=1e-12)  # u <-> g − u swaps the two teeth
    table = ms.MeshStiffness(GEAR)
    s = jnp.linspace(-1.0, 2.0, 1201)
    np.testing.assert_allclose(table(s), mesh_k(GEAR, s), rtol=1e-9)


def test_mesh_stiffness_periodic_and_bounded_by_single_and_double_levels():
    s = jnp.linspace(0.0, 1.0, 2001)
    k = mesh_k(GEAR, s)
    np.testing.assert_allclose(mesh_k(GEAR, s + 1.0), k, rtol=1e-10)
    np.testing.assert_allclose(mesh_k(GEAR, s + 7.0), k, rtol=1e-9)
    # Periodic in time with the mesh period at 600 rpm.
    t = jnp.linspace(0.0, 0.01, 301)
    period = float(GEAR.mesh_period(600.0))
    k_at = jax.jit(ms.mesh_stiffness_at)
    np.testing.assert_allclose(k_at(GEAR, t + period, 600.0), k_at(GEAR, t, 600.0), rtol=1e-9)
    # Bounded by the sharp k's extremes: the single-pair minimum (pair at the ends of the single
    # zone) and the double-pair maximum.
    k0 = mesh_k(GEAR, s, 0.0)
    eps = float(GEAR.contact_ratio)
    single = (np.asarray(s) > eps - 1.0) & (np.asarray(s) < 1.0)
    k_single_min = float(jnp.min(jnp.where(single, k0, jnp.inf)))
    k_double_max = float(jnp.max(k0))
    assert float(jnp.min(k)) >= k_single_min * (1 - 1e-9)
    assert float(jnp.max(k)) <= k_double_max * (1 + 1e-9)
    ks, kd = ms.single_double_stiffness(GEAR)
    assert k_single_min <= float(ks) < float(kd) <= k_double_max * (1 + 1e-6)
    # Sharp k has exactly two levels of contact: 2 pairs on [0, ε−1), 1 pair on (ε−1, 1).
    n0 = pairs_k(GEAR, s, 0.0)
    assert set(np.unique(np.asarray(n0)).tolist()) <= {1.0, 2.0, 3.0}
    assert float(jnp.mean(n0)) == pytest.approx(eps, abs=2e-3)  # mean pairs in contact = ε_α


def test_mean_stiffness_between_potential_energy_and_iso_and_iso_mean_closed_form():
    eps = float(GEAR.contact_ratio)
    c_p, c_ga = (float(v) * float(GEAR.face_width) for v in ms.iso_stiffness(GEAR))
    # ISO wave with sharp transitions: single c'b on (ε−1, 1), double 1.75 c'b: mean = c_γα b.
    k_iso = float(ms.mean_mesh_stiffness(GEAR, transition_width=0.0, model="iso", n=20000))
    assert k_iso == pytest.approx(c_p * ((2 - eps) + 1.75 * (eps - 1)), rel=1e-3)
    assert k_iso == pytest.approx(c_ga, rel=1e-3)
    # Potential-energy mean lies below ISO (whose C_M, C_B are already empirical reductions)
    # and above its own single-pair mid value; the literature puts it at 60-100 % of ISO.
    k_pe = float(ms.mean_mesh_stiffness(GEAR))
    ks, _ = ms.single_double_stiffness(GEAR)
    assert float(ks) < k_pe < c_ga
    assert 0.5 * c_ga < k_pe


def test_smoothing_width_to_zero_recovers_sharp_transitions():
    # The Chebyshev table equals the direct sum to 1e-9 (test above) and is cheap to evaluate.
    s = jnp.linspace(0.0, 1.0, 200001)
    call = jax.jit(lambda table, s: table(s))
    k0 = call(ms.MeshStiffness(GEAR, 0.0), s)
    errs = []
    for w in (1e-2, 1e-3, 1e-4):
        kw = call(ms.MeshStiffness(GEAR, w), s)
        errs.append(float(jnp.mean(jnp.abs(kw - k0))))
    # The L1 difference is a fixed profile scaled by the width: it shrinks ∝ width.
    assert errs[0] / errs[1] == pytest.approx(10.0, rel=0.1)
    assert errs[1] / errs[2] == pytest.approx(10.0, rel=0.35)
    # Away from the transitions the smoothed and sharp k coincide as the width → 0.
    eps = float(GEAR.contact_ratio)
    far = (
        (np.abs(np.asarray(s) - (eps - 1.0)) > 0.01)
        & (np.asarray(s) > 0.01)
        & (np.asarray(s) < 0.99)
    )
    np.testing.assert_allclose(np.asarray(kw)[far], np.asarray(k0)[far], rtol=1e-12)


def test_stiffness_scales_with_face_width_and_modulus():
    # Every compliance term is ∝ 1/(E b) (Hertz with (1 − ν²)/E): d ln k̄ / d ln b = d ln k̄ / d ln E = 1.
    def log_k(log_b, log_e):
        g = GearPair(face_width=jnp.exp(log_b), youngs_modulus=jnp.exp(log_e))
        return jnp.log(ms.mean_mesh_stiffness(g, n=64))

    db, de = jax.grad(log_k, argnums=(0, 1))(jnp.log(0.03), jnp.log(206e9))
    assert float(db) == pytest.approx(1.0, rel=1e-9)
    assert float(de) == pytest.approx(1.0, rel=1e-9)


def test_unknown_model_raises():
    with pytest.raises(ValueError, match="model"):
        ms.mesh_stiffness(GEAR, 0.0, model="fe")
    with pytest.raises(ValueError, match="model"):
        ms.MeshStiffness(GEAR, model="fe")
