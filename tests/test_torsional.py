"""Torsional mesh dynamics: steady state, quasi-static limit, presets, gradients."""

import jax

jax.config.update("jax_enable_x64", True)

import itertools
import math

import jax.numpy as jnp
import numpy as np
import pytest

from gearpd_jax.cli.gear import PAPER_600RPM
from gearpd_jax.gear import torsional as tr
from gearpd_jax.gear.excitation import make_gear_excitation

DEG = 180.0 / math.pi
N = 4001  # one sample count for every solve below, so they share compilations
PHYS = tr.preset("physical")
RB2 = float(PHYS.gear.base_radii()[1])


def _solve(rpm, torque, params=PHYS, t0=0.15, t1=0.2, **kw):
    return tr.solve_torsional(rpm, torque, params, ts=np.linspace(t0, t1, N), **kw)


def test_load_classes_of_table_3_and_bad_input():
    assert [tr.load_torque(c) for c in range(1, 8)] == [2, 4, 8, 16, 34, 60, 96]
    for bad in (0, 8, 3.5, "3", None, True):
        with pytest.raises(ValueError, match="load_class"):
            tr.load_torque(bad)
    with pytest.raises(ValueError, match="rpm"):
        tr.solve_torsional(-600.0, 8.0, ts=np.linspace(0, 0.1, 3))
    with pytest.raises(ValueError, match="torque"):
        tr.solve_torsional(600.0, -8.0, ts=np.linspace(0, 0.1, 3))
    with pytest.raises(ValueError, match="preset"):
        tr.preset("adams")
    with pytest.raises(ValueError, match="damping_ratio"):
        tr.TorsionalParams(damping_ratio=-0.1)


def test_startup_profile_is_the_adams_step():
    omega, t_ramp = 20 * math.pi, 0.1
    th, w, a = tr.startup_profile(jnp.array([0.0, 0.05, 0.1, 0.3]), omega, t_ramp)
    np.testing.assert_allclose(w, [0.0, omega / 2, omega, omega], rtol=1e-12)
    # θ = ∫ω dt: Ω T/2 at the end of the ramp, then Ω per second.
    np.testing.assert_allclose(th[2], omega * t_ramp / 2, rtol=1e-12)
    np.testing.assert_allclose(th[3], omega * (t_ramp / 2 + 0.2), rtol=1e-12)
    np.testing.assert_allclose(a, [0.0, 1.5 * omega / t_ramp, 0.0, 0.0], atol=1e-9)
    dth = jax.vmap(jax.grad(lambda t: tr.startup_profile(t, omega, t_ramp)[0]))(
        jnp.array([0.03, 0.07])
    )
    dw = jax.vmap(jax.grad(lambda t: tr.startup_profile(t, omega, t_ramp)[1]))(
        jnp.array([0.03, 0.07])
    )
    np.testing.assert_allclose(dth, tr.startup_profile(jnp.array([0.03, 0.07]), omega, t_ramp)[1])
    np.testing.assert_allclose(dw, tr.startup_profile(jnp.array([0.03, 0.07]), omega, t_ramp)[2])


@pytest.fixture(scope="module")
def steady():
    return {lc: _solve(600.0, tr.load_torque(lc)) for lc in (3, 7)}


def test_steady_state_means_match_statics(steady):
    # The window 0.15-0.2 s is 12 whole mesh periods at 600 rpm; drop the duplicated endpoint.
    for lc, sol in steady.items():
        torque = tr.load_torque(lc)
        force = torque / RB2
        omega, fm = np.asarray(sol.omega)[:-1], np.asarray(sol.mesh_force)[:-1]
        x, k = np.asarray(sol.dte)[:-1], np.asarray(sol.stiffness)[:-1]
        # 1:1 ratio: mean driven speed = driving speed (3600 °/s).
        assert np.mean(omega) * DEG == pytest.approx(3600.0, rel=1e-6)
        # Mean mesh force = load torque / base radius (moment balance).
        assert np.mean(fm) == pytest.approx(force, rel=1e-6)
        # Mean elastic force k x equals the load; the static deflection is load over stiffness:
        # quasi-statically F ⟨1/k⟩, and within the stiffness variation of F / k̄.
        assert np.mean(k * x) == pytest.approx(force, rel=1e-5)
        assert np.mean(x) == pytest.approx(force * np.mean(1.0 / k), rel=0.02)
        assert np.mean(x) == pytest.approx(force / np.mean(k), rel=0.1)
        assert np.allclose(sol.driving_omega, 20 * math.pi)


def test_physical_model_is_linear_in_load(steady):
    # No transmission error, no backlash: the fluctuation scales with the load, 96/8 = 12.
    def width(sol):
        w = np.asarray(sol.omega)
        return w.max() - w.min()

    assert width(steady[7]) / width(steady[3]) == pytest.approx(12.0, rel=1e-3)
    dev7 = np.asarray(steady[7].omega) - 20 * math.pi
    dev3 = np.asarray(steady[3].omega) - 20 * math.pi
    np.testing.assert_allclose(dev7, 12.0 * dev3, atol=1e-3 * np.max(np.abs(dev7)))


def test_quasi_static_limit_dte_is_load_over_stiffness():
    # At 10 rpm the mesh period (0.25 s) is ~700 mesh-mode periods: x(t) = F / k(t).
    torque = 34.0
    sol = _solve(10.0, torque, t0=0.2, t1=2.0)
    x, k = np.asarray(sol.dte), np.asarray(sol.stiffness)
    np.testing.assert_allclose(x, torque / RB2 / k, rtol=3e-3)
    assert np.ptp(k) > 0.3 * np.mean(k)  # the window spans single and double contact


def test_backlash_inactive_while_loaded(steady):
    # Under load the teeth never leave the working flank: the dead zone changes nothing.
    p = tr.TorsionalParams(backlash=50e-6)
    sol = _solve(600.0, 96.0, params=p)
    np.testing.assert_allclose(sol.omega, steady[7].omega, rtol=1e-9)
    np.testing.assert_allclose(sol.dte, steady[7].dte, rtol=1e-5)


def test_flexible_drive_shaft_steady_state():
    p = tr.TorsionalParams(drive_stiffness=2e4, drive_damping_ratio=0.1)
    sol = _solve(600.0, 16.0, params=p)
    omega = np.asarray(sol.omega)[:-1]
    assert np.mean(omega) * DEG == pytest.approx(3600.0, rel=1e-5)
    assert np.mean(np.asarray(sol.mesh_force)[:-1]) == pytest.approx(16.0 / RB2, rel=1e-4)
    assert np.mean(np.asarray(sol.driving_omega)[:-1]) == pytest.approx(20 * math.pi, rel=1e-5)


@pytest.fixture(scope="module")
def xiao():
    p = tr.preset("xiao2016")
    out = {}
    for lc in (1, 3, 5, 7):
        sol = _solve(600.0, tr.load_torque(lc), params=p)
        out[lc] = {k: float(v) for k, v in tr.steady_metrics(sol, 600.0, p.gear, 0.15).items()}
    return out


def test_xiao2016_preset_against_the_paper(xiao):
    widths = [xiao[lc]["speed_max"] - xiao[lc]["speed_min"] for lc in (1, 3, 5, 7)]
    assert all(b > a for a, b in itertools.pairwise(widths))  # fluctuation grows with load
    for lc in (3, 7):
        paper = PAPER_600RPM[lc]
        m = xiao[lc]
        # Mean speed: exactly the driving speed (the paper's 3587.9 / 3598.6 °/s are 0.3 % low).
        assert m["mean_speed"] * DEG == pytest.approx(paper["mean_speed_deg_s"], rel=4e-3)
        # Mean |α|: within 10 % of the paper (docs/gear.md: -3 % and +7 %).
        assert m["mean_abs_accel"] * DEG == pytest.approx(paper["mean_abs_accel_deg_s2"], rel=0.1)
        # Range: extremes within 100 °/s of the paper's (docs: class 3 too wide, 7 too narrow).
        lo, hi = paper["speed_range_deg_s"]
        assert abs(m["speed_min"] * DEG - lo) < 100 and abs(m["speed_max"] * DEG - hi) < 100
        assert m["speed_min"] * DEG < 3600 < m["speed_max"] * DEG


@pytest.mark.slow  # 35 s
def test_fluctuation_gradients_match_central_differences():
    # Through the DEM excitation, so this also checks that make_gear_excitation is
    # differentiable with respect to rpm and load torque. Short start-up to stay quick: the
    # table covers gear times 0.05-0.07 s (~5 mesh periods) on N samples (5 µs apart).
    p = tr.TorsionalParams(startup_time=0.02)

    def amplitude(rpm, torque):
        exc = make_gear_excitation(
            rpm,
            t_end=0.02,
            load_torque=torque,
            params=p,
            t_offset=0.05,
            dt=5e-6,
            nominal_rpm=600.0,
            rtol=1e-9,
            atol=1e-9,
        )
        assert exc.dtheta.shape == (N,)
        return jnp.std(exc.domega)

    g_rpm, g_t = jax.grad(amplitude, argnums=(0, 1))(600.0, 16.0)
    h_t, h_r = 0.5, 0.01
    fd_t = (amplitude(600.0, 16.0 + h_t) - amplitude(600.0, 16.0 - h_t)) / (2 * h_t)
    fd_r = (amplitude(600.0 + h_r, 16.0) - amplitude(600.0 - h_r, 16.0)) / (2 * h_r)
    assert float(g_t) == pytest.approx(float(fd_t), rel=1e-4)
    # Linear model: the amplitude is proportional to the load.
    assert float(g_t) == pytest.approx(float(amplitude(600.0, 16.0)) / 16.0, rel=1e-4)
    assert float(g_rpm) == pytest.approx(float(fd_r), rel=0.02)
    assert abs(float(g_rpm)) > 1e-6  # not trivially zero
