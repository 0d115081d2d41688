"""GearExcitation: the torsional solution as the DEM's excitation."""

import jax

jax.config.update("jax_enable_x64", True)

import math

import jax.numpy as jnp
import numpy as np
import pytest

from gearpd_jax.dem.excitation import AbstractExcitation
from gearpd_jax.gear import torsional as tr
from gearpd_jax.gear.excitation import GearExcitation, make_gear_excitation

N = 4001  # the sample count of tests/test_torsional.py: shared compilations
DT = 5e-6
T_END = DT * (N - 1)  # 0.02 s of DEM time


@pytest.fixture(scope="module")
def exc():
    return make_gear_excitation(600.0, 3, T_END)


def test_table_is_the_torsional_solution_from_t_offset(exc):
    assert isinstance(exc, AbstractExcitation)
    assert exc.dtheta.shape == (N,)
    assert exc.nominal_omega() == pytest.approx(20 * math.pi)
    # DEM t = 0 is gear time 0.15 s (start-up 0.1 s + 0.05 s settling).
    ts = 0.15 + DT * np.arange(N)
    sol = tr.solve_torsional(600.0, 8.0, ts=ts)
    k = jax.vmap(exc.kinematics)(jnp.asarray(DT * np.arange(N)))
    np.testing.assert_allclose(k.omega, sol.omega, rtol=1e-12)
    np.testing.assert_allclose(k.alpha, sol.alpha, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(k.theta, sol.theta - sol.theta[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(k.accel, 0.0)
    assert k.accel.shape == (N, 3)


def test_interpolation_between_samples(exc):
    # Midpoints against the solver's own dense output there.
    ts = 0.15 + DT * (np.arange(N) + 0.5)
    sol = tr.solve_torsional(600.0, 8.0, ts=ts)
    t = jnp.asarray(DT * (np.arange(N - 1) + 0.5))
    k = jax.vmap(exc.kinematics)(t)
    dev = np.asarray(sol.omega[:-1]) - 20 * math.pi
    np.testing.assert_allclose(k.omega - 20 * math.pi, dev, atol=1e-4 * np.max(np.abs(dev)))
    amax = float(np.max(np.abs(sol.alpha)))
    np.testing.assert_allclose(k.alpha, sol.alpha[:-1], atol=2e-3 * amax)
    np.testing.assert_allclose(k.theta, sol.theta[:-1] - float(exc_theta0(sol)), atol=2e-8)


def exc_theta0(sol):
    # θ2 at gear time 0.15 s, the table's origin: the first sample is half a step later.
    return sol.theta[0] - 0.5 * DT * sol.omega[0]


def test_derivatives_of_the_interpolant_are_the_tabulated_rates(exc):
    # Cubic Hermite: dθ/dt = ω and dω/dt = α exactly at the nodes.
    t = jnp.asarray(DT * np.array([10, 1234, 3999]))
    dth = jax.vmap(jax.grad(lambda s: exc.kinematics(s).theta))(t)
    dom = jax.vmap(jax.grad(lambda s: exc.kinematics(s).omega))(t)
    k = jax.vmap(exc.kinematics)(t)
    np.testing.assert_allclose(dth, k.omega, rtol=1e-10)
    np.testing.assert_allclose(dom, k.alpha, rtol=1e-8, atol=1e-6)


def test_runs_inside_a_compiled_scan(exc):
    # The engine evaluates kinematics at every DEM step inside lax.scan.
    dt = 1.3e-6

    @jax.jit
    def integrate(e: GearExcitation):
        def step(theta, i):
            kin = e.kinematics(i * dt)
            return theta + kin.omega * dt, kin.theta

        return jax.lax.scan(step, jnp.zeros(()), jnp.arange(10000))

    theta_sum, thetas = integrate(exc)
    # Σ ω dt reproduces the tabulated angle (left Riemann sum, error O(dt)).
    assert float(theta_sum) == pytest.approx(float(exc.kinematics(10000 * dt).theta), rel=1e-5)
    assert float(thetas[0]) == 0.0


def test_bad_input_raises_before_solving():
    with pytest.raises(ValueError, match="rpm"):
        make_gear_excitation(-1.0, 3, 0.01)
    with pytest.raises(ValueError, match="load_class"):
        make_gear_excitation(600.0, 9, 0.01)
    with pytest.raises(ValueError, match="t_end"):
        make_gear_excitation(600.0, 3, 0.0)
    with pytest.raises(ValueError, match="t_offset"):
        make_gear_excitation(600.0, 3, 0.01, t_offset=-1.0)
    with pytest.raises(ValueError, match="preset"):
        make_gear_excitation(600.0, 3, 0.01, preset="adams")
    with pytest.raises(ValueError, match="pitch_radius"):
        make_gear_excitation(600.0, 3, 0.01, pitch_radius=0.045)


def test_hermite_table_of_a_closed_form_motion_and_float32():
    # θ = Ω t + A sin(w t): the table interpolates it to O(dt⁴) (θ, ω) and O(dt²) (α).
    omega, amp, w, dt = 62.8, 2e-4, 2 * math.pi * 3000.0, 5e-6
    t = dt * np.arange(2001)
    exc = GearExcitation(
        omega, dt, amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)
    )
    tq = jnp.asarray(np.random.default_rng(0).uniform(0, t[-1], 500))
    k = jax.vmap(exc.kinematics)(tq)
    tq = np.asarray(tq)
    np.testing.assert_allclose(k.theta, omega * tq + amp * np.sin(w * tq), atol=1e-12)
    np.testing.assert_allclose(k.omega, omega + amp * w * np.cos(w * tq), atol=1e-6 * amp * w)
    np.testing.assert_allclose(k.alpha, -amp * w**2 * np.sin(w * tq), atol=2e-3 * amp * w**2)
    # A float32 model (the engine casts every leaf) stays float32 inside the step.
    exc32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), exc)
    k32 = jax.jit(lambda e, s: e.kinematics(s))(exc32, jnp.float32(1e-3))
    assert all(v.dtype == jnp.float32 for v in k32)
    assert exc32.nominal_omega() == pytest.approx(omega)


def test_the_number_of_holes_reaches_the_gear_model(exc):
    """``n_holes`` (``SimulationConfig.gear_holes``): the driven gear with 4 holes is heavier
    than with 8, so its speed ripple under the same mesh differs; the configuration's count is
    the excitation's."""
    from gearpd_jax import SimulationConfig
    from gearpd_jax.simulation import make_excitation

    four = make_gear_excitation(600.0, 3, T_END, n_holes=4)
    eight = make_gear_excitation(600.0, 3, T_END, n_holes=8)
    assert np.max(np.abs(np.asarray(eight.dtheta) - np.asarray(exc.dtheta))) == 0.0  # the default
    assert np.max(np.abs(np.asarray(four.dtheta) - np.asarray(eight.dtheta))) > 0.0
    cfg = SimulationConfig(rpm=600.0, load_class=3, gear_holes=4)
    via_cfg = make_excitation(cfg, T_END)
    ref = make_gear_excitation(600.0, 3, T_END, n_holes=4, pitch_radius=30e-3,
                               hole_diameter=15e-3, hole_depth=30e-3)
    np.testing.assert_array_equal(np.asarray(via_cfg.dtheta), np.asarray(ref.dtheta))
    for bad in (0, 2.5, 40):
        with pytest.raises(ValueError, match="^gear_holes:"):
            SimulationConfig(gear_holes=bad)
