"""Integrator invariants: energy conservation, momentum conservation, ledger closure."""


import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp

from .helpers import make_model, start, trajectory

R = 1.5e-3


def _bed(n=12, seed=3):
    pos = gp.dem.random_packing(n, R, 0.006, 0.008, seed=seed)
    vel = np.random.default_rng(seed).normal(size=(n, 3)) * 0.5
    return pos, vel


def _total_energy(model, s):
    kin, rot = gp.energies(model, s, shadow=False)
    return float(kin + rot + s.u_n + s.u_t)


def test_energy_conserved_without_dissipation_and_drift_shrinks_with_dt():
    pos, vel = _bed()
    drifts = []
    for dt in (4e-7, 2e-7, 1e-7):
        model = make_model(jnp.full(12, R), e=1.0, mu=0.0, dt=dt, hole_radius=0.006, depth=0.008)
        s0 = start(model, pos, vel)
        n = int(round(4e-4 / dt)) // 10 * 10
        s1, tr = trajectory(model, s0, n)
        assert int(s1.ledger.collisions_pp + s1.ledger.collisions_pw) > 5
        e0, e1 = _total_energy(model, s0), _total_energy(model, s1)
        drifts.append(abs(e1 - e0) / e0)
        assert float(s1.ledger.dissipated) == pytest.approx(0.0, abs=1e-9 * e0)
    assert drifts[0] < 1e-3
    assert drifts[1] < drifts[0] / 2 and drifts[2] < drifts[1] / 2, drifts


def test_momentum_conserved_in_particle_collisions():
    # Oblique, frictional sphere–sphere impact in free space (no walls reached).
    model = make_model([R, 0.8 * R], e=0.6, mu=0.4, dt=2e-8)
    u = np.array([1.0, -0.2, 0.15]) / np.linalg.norm([1.0, -0.2, 0.15])
    p1 = np.array([-R, 0.3 * R, 0.0])
    pos = [p1, p1 + (1.8 * R + 2e-6) * u]
    vel = [[0.7, 0.1, 0.0], [-0.5, 0.0, 0.3]]
    s0 = start(model, pos, vel, angvel=[[0, 0, 50.0], [10.0, 0, 0]])
    s1, _ = trajectory(model, s0, 2000)
    assert int(s1.ledger.collisions_pp) == 1
    m = np.asarray(model.mass)[:, None]
    p0 = np.sum(m * np.asarray(s0.vel), 0)
    p1 = np.sum(m * np.asarray(s1.vel), 0)
    assert np.allclose(p1, p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    inertia = np.asarray(model.inertia)[:, None]

    def ang(s):
        return np.sum(m * np.cross(np.asarray(s.pos), np.asarray(s.vel)) + inertia * np.asarray(s.angvel), 0)

    assert np.allclose(ang(s1), ang(s0), rtol=0, atol=1e-9 * np.abs(ang(s0)).max())
    # and something happened: spins and velocities changed, energy was dissipated
    assert float(s1.ledger.dissip_normal) > 0 and float(s1.ledger.dissip_tangential) > 0


@pytest.fixture(scope="module")
def damper_run():
    cfg = gp.SimulationConfig(diameter_mm=3.0, hole_depth_mm=10.0, duration=0.004, settle=0.002,
                              rolling_friction=0.02, seed=1, excitation="sine")
    return gp.simulate(cfg, progress=False)


def test_energy_ledger_closes_in_damper_run(damper_run):
    s = damper_run.summary
    assert s["n_particles"] == 45
    d = s["dissipated_J"]
    assert d["total"] > 0 and d["normal"] > 0 and d["tangential"] > 0 and d["rolling"] > 0
    assert d["total"] == pytest.approx(d["normal"] + d["tangential"] + d["rolling"])
    assert s["energy_balance_rel_error"] < 0.01
    assert s["collisions"]["particle_particle"] > 0 and s["collisions"]["particle_wall"] > 0
    assert s["reruns"]["skin"] == 0


def test_shadow_energy_identity_is_exact_for_a_free_fall():
    # Constant body force: K̃ changes by exactly the trapezoidal work (no contact).
    model = make_model([R], gravity=9.81, dt=1e-5, hole_radius=0.05, depth=0.1, frame="paper")
    s0 = start(model, [[0, 0.0, 0]], [[0, 0.2, 0]])
    s1, _ = trajectory(model, s0, 100)
    k0 = sum(float(x) for x in gp.energies(model, s0))
    k1 = sum(float(x) for x in gp.energies(model, s1))
    assert k1 - k0 == pytest.approx(float(s1.ledger.work_body), rel=1e-10)
    # and the work equals m g Δh
    m = float(model.mass[0])
    assert float(s1.ledger.work_body) == pytest.approx(-m * 9.81 * float(s1.pos[0, 1] - s0.pos[0, 1]), rel=1e-9)
