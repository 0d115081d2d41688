"""The equivalent carrier (Eq. 2): base-excited response, and two-way momentum exchange."""

import math

import jax
import jax.numpy as jnp
import pytest

import gearpd_jax as gp
from gearpd_jax.dem.carrier import empty_carrier_a2

from .helpers import make_model, start, trajectory


def test_empty_carrier_matches_transmissibility():
    m, k, c = 1.0, 1e4, 100.0  # ζ = 0.5, f_n = 15.9 Hz
    amp, f = 5.0, 30.0
    exc = gp.SineShaker(0.0, amp, f)
    dt = 1e-5
    settle, n = 20000, 20000  # 0.2 s of transient, then 0.2 s = 6 periods measured
    a2 = jax.jit(empty_carrier_a2, static_argnums=(5, 6))(
        gp.CarrierParams(m, k, c), exc, 0.03, jnp.asarray(dt), jnp.asarray(0.0), n, settle)
    rms = math.sqrt(float(a2) / (n * dt))
    r = f / (math.sqrt(k / m) / (2 * math.pi))
    zeta = c / (2 * math.sqrt(k * m))
    trans = math.sqrt(1 + (2 * zeta * r) ** 2) / math.sqrt((1 - r**2) ** 2 + (2 * zeta * r) ** 2)
    assert rms == pytest.approx(amp * trans / math.sqrt(2), rel=5e-3)


def test_particle_and_carrier_exchange_momentum():
    # Free carrier (K = C = 0): carrier + particle momentum along y is conserved through an
    # impact on the mantle; the particle's hole-frame velocity is relative to the carrier.
    r = 1.5e-3
    carrier = gp.CarrierParams(0.01, 0.0, 0.0)
    model = make_model([r], e=0.5, mu=0.3, dt=2e-8, hole_radius=0.005, depth=0.02, carrier=carrier)
    s0 = start(model, [[0.0, 0.005 - r - 1e-6, 0.0]], [[0.05, 0.8, 0.0]])
    s1, _ = trajectory(model, s0, 2000)
    assert int(s1.ledger.collisions_pw) == 1
    m = float(model.mass[0])

    def p(s):
        return 0.01 * float(s.carrier.zdot) + m * (float(s.vel[0, 1]) + float(s.carrier.zdot))

    assert p(s1) == pytest.approx(p(s0), rel=1e-9, abs=1e-15)
    # 1-D impact with restitution e: the carrier gains (1+e) m v / (m + M).
    assert float(s1.carrier.zdot) == pytest.approx(1.5 * m * 0.8 / (m + 0.01), rel=0.01)
    # and the relative velocity reverses with the restitution
    assert float(s1.vel[0, 1]) == pytest.approx(-0.5 * 0.8, rel=0.01)


def test_gear_table_covers_the_whole_chunked_run():
    """A run is whole chunks, so it outlasts settle + duration; the gear table must cover every
    step (held end values froze the gear and shook the empty carrier: a_rms 0.80 → 6.0 m/s² at
    400 rpm in notebook 06's full setting). The empty-carrier rms equals an independent
    computation on a table built for the actual end time."""
    from gearpd_jax import simulation as S

    cfg = gp.SimulationConfig(diameter_mm=5.0, fill=0.3, hole_depth_mm=10.0, excitation="gear",
                              gear_preset="xiao2016", load_class=4, rpm=400.0, settle=1e-3,
                              duration=1.5e-3, carrier=True)
    dt = float(S.build(cfg, n_particles=1)[0].dt)
    chunk = int(round(1e-3 / dt))  # 1 ms chunks: 1 + 2 chunks = 3 ms run for 2.5 ms asked
    r = gp.simulate(cfg, progress=False, chunk_steps=chunk)
    t_final = float(r.state.t)
    assert t_final > cfg.settle + cfg.duration + 0.1e-3  # the run does overshoot
    assert float(r.model.excitation.t_end) >= t_final
    exc = S.make_excitation(cfg, 2 * t_final)
    steps = int(r.summary["steps"])
    settle_steps = int(round((t_final - r.summary["duration_s"]) / dt))
    a2 = jax.jit(empty_carrier_a2, static_argnums=(5, 6))(
        r.model.carrier, exc, 0.03, r.model.dt, jnp.asarray(0.0), steps, settle_steps)
    rms = math.sqrt(float(a2) / r.summary["duration_s"])
    assert r.summary["carrier"]["accel_rms_empty_m_s2"] == pytest.approx(rms, rel=1e-4)


def _light_carrier():
    m, k = 2.5, 8000.0  # f_n = 9.0 Hz, ζ = 1e-3 as in the paper's fits: a 18 s decay time
    return m, k, 2e-3 * math.sqrt(k * m)


def test_periodic_start_is_the_closed_form_steady_response():
    # z'' + (c/m) z' + (k/m) z = -A sin(Ωt): steady z = Im(Z e^{iΩt}), Z = -A / (k/m - Ω² + iΩc/m)
    m, k, c = _light_carrier()
    amp, f = 5.0, 30.0
    w = 2 * math.pi * f
    z_amp = -amp / complex(k / m - w**2, w * c / m)
    z0, zdot0 = jax.jit(gp.dem.carrier.periodic_start)(
        gp.CarrierParams(m, k, c), gp.SineShaker(0.0, amp, f), 0.03, 1.0 / f)
    assert float(z0) == pytest.approx(z_amp.imag, rel=1e-7)
    assert float(zdot0) == pytest.approx(w * z_amp.real, rel=1e-7)


def test_periodic_start_removes_the_start_up_ringing():
    """From rest, a carrier with ζ = 1e-3 rings at f_n for tens of seconds: its rms over a window
    depends on when the window starts and is not the steady response. From the periodic start
    every window reads the steady (closed-form transmissibility) value."""
    m, k, c = _light_carrier()
    amp, f = 5.0, 30.0
    exc = gp.SineShaker(0.0, amp, f)
    dt, n = 1e-5, 20000  # 0.2 s = 6 periods measured
    run = jax.jit(empty_carrier_a2, static_argnums=(5, 6))
    rest = gp.CarrierParams(m, k, c)
    z0, zdot0 = gp.dem.carrier.periodic_start(rest, exc, 0.03, 1.0 / f)
    periodic = gp.CarrierParams(m, k, c, z0, zdot0)
    r = f / (math.sqrt(k / m) / (2 * math.pi))
    zeta = c / (2 * math.sqrt(k * m))
    steady = amp * math.sqrt(1 + (2 * zeta * r) ** 2) / math.sqrt((1 - r**2) ** 2 + (2 * zeta * r) ** 2)

    def rms(p, settle):
        return math.sqrt(float(run(p, exc, 0.03, jnp.asarray(dt), jnp.asarray(0.0), n, settle)) / (n * dt))

    for settle in (0, 7000, 30000):
        assert rms(periodic, settle) == pytest.approx(steady / math.sqrt(2), rel=1e-4)
    # from rest the windows disagree with each other and with the steady value
    from_rest = [rms(rest, s) for s in (0, 7000, 30000)]
    # (the free ringing of ~1 m/s² outweighs the 0.35 m/s² steady response)
    assert max(from_rest) / min(from_rest) > 1.03
    assert all(v > 2 * steady / math.sqrt(2) for v in from_rest)


def test_build_starts_the_carrier_on_its_periodic_response_to_the_gear():
    from gearpd_jax import simulation as S

    cfg = gp.SimulationConfig(diameter_mm=5.0, fill=0.3, hole_depth_mm=10.0, excitation="gear",
                              gear_preset="xiao2016", load_class=4, rpm=400.0, settle=1e-3,
                              duration=0.03, carrier=True)
    model = S.build(cfg, n_particles=1)[0]  # its gear table covers 0.03 s and more
    z0, zdot0 = gp.dem.carrier.periodic_start(model.carrier, model.excitation, 0.03,
                                              60.0 / (400.0 * 24))
    assert float(model.carrier.z0) == pytest.approx(float(z0), rel=1e-12)
    assert float(model.carrier.zdot0) == pytest.approx(float(zdot0), rel=1e-12)
    assert float(model.carrier.zdot0) != 0.0
    # the empty carrier is periodic from t = 0: two windows a mesh period apart agree
    period_steps = 60.0 / (400.0 * 24) / float(model.dt)
    n = int(round(2 * period_steps))
    run = jax.jit(empty_carrier_a2, static_argnums=(5, 6))
    a = float(run(model.carrier, model.excitation, 0.03, model.dt, jnp.asarray(0.0), n, 0))
    b = float(run(model.carrier, model.excitation, 0.03, model.dt, jnp.asarray(0.0), n, n))
    assert b == pytest.approx(a, rel=1e-3)
    # from rest the same two windows hold the start-up ringing (here 4 500× the steady ∫a²)
    rest = S.build(cfg.replace(carrier_start="rest"), n_particles=1)[0]
    assert float(rest.carrier.z0) == 0.0 and float(rest.carrier.zdot0) == 0.0
    a = float(run(rest.carrier, rest.excitation, 0.03, rest.dt, jnp.asarray(0.0), n, 0))
    b = float(run(rest.carrier, rest.excitation, 0.03, rest.dt, jnp.asarray(0.0), n, n))
    assert b > 2 * a
