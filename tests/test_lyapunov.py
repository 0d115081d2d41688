"""Benettin's method against known spectra: a linear flow (the real parts of its eigenvalues) and
the Lorenz system (λ ≈ 0.906, 0, −14.57; Kaplan–Yorke dimension ≈ 2.06), and on a DEM bed the
exponents are finite and ordered and the native and JAX tangents agree."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.design.lyapunov import dem_lyapunov, kaplan_yorke, lyapunov_spectrum


def test_linear_flow_exponents_are_the_eigenvalues_real_parts():
    m = jnp.array([[0.5, 1.0, 0.0], [0.0, -0.2, 2.0], [0.0, 0.0, -1.0]])  # non-normal
    a = jax.scipy.linalg.expm(m * 0.1)
    r = lyapunov_spectrum(lambda x: a @ x, jnp.ones(3), 3, 20_000, 0.1)
    np.testing.assert_allclose(r.exponents, [0.5, -0.2, -1.0], atol=2e-3)
    assert r.n_positive == 1


def _lorenz_flow(h=0.01, steps=10):
    def f(x, s=10.0, r=28.0, b=8.0 / 3.0):
        return jnp.array([s * (x[1] - x[0]), x[0] * (r - x[2]) - x[1], x[0] * x[1] - b * x[2]])

    def rk4(x):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    return lambda x: jax.lax.fori_loop(0, steps, lambda i, y: rk4(y), x)


def test_lorenz_spectrum_and_dimension():
    r = lyapunov_spectrum(_lorenz_flow(), jnp.array([1.0, 1.0, 20.0]), 3, 10_000, 0.1,
                          transient=200)
    lam = r.exponents
    assert abs(lam[0] - 0.906) < 0.03 and abs(lam[1]) < 0.01 and abs(lam[2] + 14.57) < 0.05
    assert abs(r.kaplan_yorke - 2.06) < 0.01
    # the sum of the exponents is the mean divergence of the flow, −(σ + 1 + b)
    assert abs(lam.sum() + (10.0 + 1.0 + 8.0 / 3.0)) < 0.02


def test_kaplan_yorke_edge_cases():
    assert kaplan_yorke([-1.0, -2.0]) == 0.0
    assert kaplan_yorke([1.0, 0.5]) == 2.0
    assert kaplan_yorke([1.0, -2.0]) == pytest.approx(1.5)


def test_bad_direction_counts_are_refused():
    with pytest.raises(ValueError, match="k"):
        lyapunov_spectrum(lambda x: x, jnp.ones(2), 3, 10, 0.1)
    with pytest.raises(ValueError, match="n_renorm"):
        lyapunov_spectrum(lambda x: x, jnp.ones(2), 1, 0, 0.1)


def test_dem_native_and_jax_tangents_give_the_same_exponents():
    from gearpd_jax.dem.integrate import JAX

    cfg = gp.SimulationConfig(diameter_mm=5.0, hole_depth_mm=10.0, excitation="sine",
                              sine_accel=500.0, settle=0.005, duration=0.001)
    res = gp.simulate(cfg, progress=False, log=lambda m: None)
    nat = dem_lyapunov(res.model, res.state, 2, 1, 6)
    ref = dem_lyapunov(res.model, res.state, 2, 1, 6, backend=JAX)
    assert np.all(np.isfinite(nat.exponents)) and nat.exponents[0] >= nat.exponents[1]
    np.testing.assert_allclose(nat.exponents, ref.exponents, rtol=1e-6)
