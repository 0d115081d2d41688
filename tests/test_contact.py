"""Contact laws against closed forms: Chung & Ooi (2011) tests 1–4, restitution, smoothing."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import gearpd_jax as gp
from gearpd_jax.dem.materials import effective_youngs

from .helpers import STEEL, make_model, start, trajectory

R = 1.5e-3
M = 7850.0 * 4 / 3 * math.pi * R**3
E_STAR = float(effective_youngs(STEEL, STEEL))


def hertz_time_exact(r_eff, m_eff, v):
    # t_c = 2 δ_max/v ∫_0^1 dx / sqrt(1 - x^{5/2}), independent of the 2.868 approximation.
    integral = quad(lambda x: 1.0 / math.sqrt(1.0 - x**2.5), 0.0, 1.0)[0]
    return 2.0 * float(gp.dem.hertz_peak_overlap(r_eff, m_eff, E_STAR, v)) / v * integral


def _pair_impact(v, e=1.0, law=None, dt_frac=1 / 400, n_steps=None):
    """Two spheres approaching head-on at relative speed v; returns per-step overlap/force."""
    r_eff, m_eff = R / 2, M / 2
    tc = hertz_time_exact(r_eff, m_eff, v)
    dt = tc * dt_frac
    model = make_model([R, R], e=e, dt=dt, law=law)
    gap = 0.5 * v * dt * 3
    pos = [[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]]
    vel = [[v / 2, 0, 0], [-v / 2, 0, 0]]
    n = n_steps or int(1.6 / dt_frac) // 10 * 10
    s, tr = trajectory(model, start(model, pos, vel), n)
    dist = np.linalg.norm(np.asarray(tr[0][:, 0] - tr[0][:, 1]), axis=1)
    delta = 2 * R - dist
    return model, s, tr, delta, dt, tc


@pytest.mark.parametrize("v", [0.2, 3.0])
def test_elastic_pair_impact_matches_hertz(v):
    model, s, tr, delta, dt, tc = _pair_impact(v)
    r_eff, m_eff = R / 2, M / 2
    d_max = float(gp.dem.hertz_peak_overlap(r_eff, m_eff, E_STAR, v))
    f_max = float(gp.dem.hertz_peak_force(r_eff, m_eff, E_STAR, v))
    assert delta.max() == pytest.approx(d_max, rel=0.01)
    f = 4 / 3 * E_STAR * math.sqrt(r_eff) * np.maximum(delta, 0) ** 1.5
    assert f.max() == pytest.approx(f_max, rel=0.01)
    t_contact = np.sum(delta > 0) * dt
    assert t_contact == pytest.approx(tc, rel=0.01)
    # the 2.868 closed form used for the default time step agrees with the exact integral
    assert float(gp.dem.hertz_contact_time(r_eff, m_eff, E_STAR, v)) == pytest.approx(tc, rel=1e-3)
    # elastic: rebound speed equals impact speed
    vrel = float(s.vel[1, 0] - s.vel[0, 0])
    assert vrel == pytest.approx(v, rel=1e-3)


@pytest.mark.parametrize("e", [1.0, 0.6])
def test_unequal_pair_impact_matches_hertz_and_conserves_momentum(e):
    """A 3 mm and a 1.8 mm sphere (a two-size bed's contact): Hertz with R* = r1 r2/(r1 + r2) and
    m* = m1 m2/(m1 + m2) sets the peak overlap and contact time; momentum is conserved and the
    relative speed comes back times e."""
    r2 = 0.6 * R
    m2 = 7850.0 * 4 / 3 * math.pi * r2**3
    r_eff, m_eff = R * r2 / (R + r2), M * m2 / (M + m2)
    v = 0.5
    tc = hertz_time_exact(r_eff, m_eff, v)
    dt = tc / 400
    model = make_model([R, r2], e=e, dt=dt)
    gap = 1.5 * v * dt
    pos = [[-R - gap / 2, 0, 0], [r2 + gap / 2, 0, 0]]
    vel = [[v * m2 / (M + m2), 0, 0], [-v * M / (M + m2), 0, 0]]  # centre of mass at rest
    s, tr = trajectory(model, start(model, pos, vel), 700)
    delta = R + r2 - np.linalg.norm(np.asarray(tr[0][:, 0] - tr[0][:, 1]), axis=1)
    if e == 1.0:
        assert delta.max() == pytest.approx(float(gp.dem.hertz_peak_overlap(r_eff, m_eff, E_STAR, v)),
                                            rel=0.01)
        assert np.sum(delta > 0) * dt == pytest.approx(tc, rel=0.01)
    p = M * float(s.vel[0, 0]) + m2 * float(s.vel[1, 0])
    assert abs(p) <= 1e-9 * M * v
    assert float(s.vel[1, 0] - s.vel[0, 0]) == pytest.approx(e * v, rel=0.01)


def test_elastic_wall_impact_matches_hertz():
    v = 1.0
    tc = hertz_time_exact(R, M, v)
    dt = tc / 400
    model = make_model([R], e=1.0, dt=dt, hole_radius=0.01, depth=0.02)
    z0 = -0.01 + R + 2 * v * dt
    s, tr = trajectory(model, start(model, [[0, 0, z0]], [[0, 0, -v]]), 700)
    delta = R - (np.asarray(tr[0][:, 0, 2]) + 0.01)
    assert delta.max() == pytest.approx(float(gp.dem.hertz_peak_overlap(R, M, E_STAR, v)), rel=0.01)
    assert np.sum(delta > 0) * dt == pytest.approx(tc, rel=0.01)
    assert float(s.vel[0, 2]) == pytest.approx(v, rel=1e-3)
    assert int(s.ledger.collisions_pw) == 1


@pytest.mark.parametrize("e", [0.2, 0.4, 0.6, 0.8, 1.0])
def test_restitution_recovered_independent_of_speed(e):
    for v in (0.1, 2.0):
        model, s, tr, delta, dt, tc = _pair_impact(v, e=e, dt_frac=1 / 200)
        vrel = float(s.vel[1, 0] - s.vel[0, 0])
        assert vrel / v == pytest.approx(e, rel=0.01), (e, v)
        # the ledger books the lost kinetic energy as normal dissipation
        lost = 0.5 * (M / 2) * v**2 * (1 - e**2)
        assert float(s.ledger.dissip_normal) == pytest.approx(lost, rel=0.01, abs=1e-3 * 0.5 * M * v**2)
        assert int(s.ledger.collisions_pp) == 1


@pytest.mark.parametrize("e", [0.3, 0.7])
def test_linear_law_restitution_and_contact_time(e):
    law = gp.LinearSpringDashpot()
    r_eff, m_eff = R / 2, M / 2
    k = 4 / 3 * E_STAR * math.sqrt(r_eff)
    zeta = -float(gp.dem.damping_beta(e))
    t_lin = math.pi / (math.sqrt(k / m_eff) * math.sqrt(1 - zeta**2))
    v = 0.5
    dt = t_lin / 400
    model = make_model([R, R], e=e, dt=dt, law=law)
    gap = v * dt
    s, tr = trajectory(model, start(model, [[-R - gap, 0, 0], [R + gap, 0, 0]],
                                    [[v / 2, 0, 0], [-v / 2, 0, 0]]), 600)
    vrel = float(s.vel[1, 0] - s.vel[0, 0])
    assert vrel / v == pytest.approx(e, rel=0.01)
    delta = 2 * R - np.linalg.norm(np.asarray(tr[0][:, 0] - tr[0][:, 1]), axis=1)
    assert np.sum(delta > 0) * dt == pytest.approx(t_lin, rel=0.01)


def _oblique(mu, tan_theta, e=0.7, friction_smoothing=1e-3, v=1.0, coulomb="liggghts"):
    vn = v / math.sqrt(1 + tan_theta**2)
    vt = vn * tan_theta
    tc = hertz_time_exact(R, M, vn)
    dt = tc / 300
    law = gp.HertzMindlin(friction_smoothing=friction_smoothing, coulomb=coulomb)
    model = make_model([R], e=e, mu=mu, dt=dt, law=law, hole_radius=0.02, depth=0.02)
    z0 = -0.01 + R + 2 * vn * dt
    s, _ = trajectory(model, start(model, [[0, 0, z0]], [[vt, 0, -vn]]), 600)
    return s, vn, vt


@pytest.mark.parametrize("coulomb,spin_tol", [("trial", 0.02), ("liggghts", 0.05)])
def test_oblique_impact_sliding_regime(coulomb, spin_tol):
    """Gross sliding (tan θ ≥ 3 > 7μ(1+e)/2) against the rigid-body Coulomb impulse μ(1+e)m v_n.

    The damped Hertz contact ends in tension (F_n < 0), which the rigid-body theory has not:
    "trial" (friction on max(F_n, 0)) overshoots the spin by ~1 %; "liggghts" by ~3.5–4 % (e 0.7),
    from the friction it keeps in the tensile end (μ|F_n|) and the uncapped damping −γ_t v_t of
    its sticking onset (the spring alone is tested: while k_t ξ ≤ μ|F_n| at the first instants
    of the contact, |F_t| ≈ γ_t v_t exceeds μ F_n)."""
    mu, e = 0.3, 0.7
    for tan_theta in (3.0, 6.0):
        s, vn, vt = _oblique(mu, tan_theta, e, coulomb=coulomb)
        e_t = float(s.vel[0, 0]) / vt
        assert e_t == pytest.approx(1 - mu * (1 + e) / tan_theta, rel=0.02)
        spin = float(jnp.linalg.norm(s.angvel[0]))
        assert spin == pytest.approx(5 * mu * (1 + e) * vn / (2 * R), rel=spin_tol)
        assert float(s.vel[0, 2]) / vn == pytest.approx(e, rel=0.01)
        # Friction (−x) acts at the contact point −R ẑ: torque (−R ẑ) × (−F x̂) = +R F ŷ.
        assert float(s.angvel[0, 1]) == pytest.approx(spin, rel=1e-6)
        assert abs(float(s.angvel[0, 0])) < 1e-6 * spin


def test_smoothed_friction_converges_to_sharp_law():
    sharp, _, vt = _oblique(0.3, 4.0, friction_smoothing=0.0)
    errs = []
    for eps in (0.3, 0.1, 0.03, 0.01):
        s, _, _ = _oblique(0.3, 4.0, friction_smoothing=eps)
        errs.append(abs(float(s.vel[0, 0] - sharp.vel[0, 0])) / vt)
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.05 * errs[0]


def test_smoothed_contact_switch_converges_to_sharp_law():
    v, e = 1.0, 0.5
    res = {}
    for eps in (0.0, 1e-7, 1e-8, 1e-9):
        law = gp.HertzMindlin(overlap_smoothing=eps)
        _, s, *_ = _pair_impact(v, e=e, law=law, dt_frac=1 / 200)
        res[eps] = float(s.vel[1, 0] - s.vel[0, 0]) / v
    errs = [abs(res[k] - res[0.0]) for k in (1e-7, 1e-8, 1e-9)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-3


# -- the Coulomb cap: LIGGGHTS `tangential history` against an independent integrator ---------

def _numpy_oblique(theta_deg, mu=0.3, e=0.7, v=1.0, dt_frac=1 / 300):
    """One sphere (radius R, steel) hitting the flat z = -0.01 at ``theta_deg`` from the normal.

    A plain explicit loop written from LIGGGHTS 3.8 (``fix nve/sphere`` velocity Verlet, forces
    from the half-step velocities; ``normal_model_hertz`` with the tensile end of the damped
    contact kept; ``tangential_model_history``: ξ += v_t dt, then the spring force −k_t ξ alone
    is tested against μ|F_n|: sliding rescales ξ and the force to the cone, sticking adds the
    damping −γ_t v_t). Lever arm R − δ/2 as in gearpd_jax.dem.forces. Returns (e_n, e_t, ω_y)."""
    from gearpd_jax.dem.materials import effective_shear

    g_star = float(effective_shear(STEEL, STEEL))
    th = math.radians(theta_deg)
    vn, vt = v * math.cos(th), v * math.sin(th)
    dt = hertz_time_exact(R, M, vn) * dt_frac
    inertia = 0.4 * M * R * R
    le = math.log(e)
    beta = le / math.sqrt(le * le + math.pi**2)
    z_wall = -0.01
    x = np.array([0.0, 0.0, z_wall + R + 2 * vn * dt])
    vel = np.array([vt, 0.0, -vn])
    w = np.zeros(3)
    f = np.zeros(3)
    tq = np.zeros(3)
    xi = np.zeros(3)
    nrm = np.array([0.0, 0.0, 1.0])
    for _ in range(600):
        vh = vel + 0.5 * dt * f / M
        wh = w + 0.5 * dt * tq / inertia
        x = x + dt * vh
        delta = R - (x[2] - z_wall)
        f = np.zeros(3)
        tq = np.zeros(3)
        if delta > 0:
            arm = R - 0.5 * delta
            vrel = vh + np.cross(wh, -arm * nrm)
            vnr = vrel @ nrm
            vtr = vrel - vnr * nrm
            srd = math.sqrt(R * delta)
            kt = 8.0 * g_star * srd
            gn = -2.0 * math.sqrt(5 / 6) * beta * math.sqrt(2.0 * E_STAR * srd * M)
            gt = -2.0 * math.sqrt(5 / 6) * beta * math.sqrt(kt * M)
            fn = 4.0 / 3.0 * E_STAR * srd * delta - gn * vnr
            xi = xi + vtr * dt
            xi = xi - (xi @ nrm) * nrm
            ft = -kt * xi
            fs, cap = np.linalg.norm(ft), mu * abs(fn)
            if fs > cap:
                ft = ft * (cap / fs) if np.linalg.norm(xi) > 0 else np.zeros(3)
                xi = -ft / kt
            else:
                ft = ft - gt * vtr
            f = fn * nrm + ft
            tq = np.cross(-arm * nrm, ft)
        else:
            xi = np.zeros(3)
        vel = vh + 0.5 * dt * f / M
        w = wh + 0.5 * dt * tq / inertia
    return vel[2] / vn, vel[0] / vt, w[1]


def _jax_oblique(theta_deg, coulomb, friction_smoothing=0.0, mu=0.3, e=0.7, v=1.0):
    from gearpd_jax.dem.integrate import JAX

    th = math.radians(theta_deg)
    vn, vt = v * math.cos(th), v * math.sin(th)
    dt = hertz_time_exact(R, M, vn) / 300
    law = gp.HertzMindlin(friction_smoothing=friction_smoothing, coulomb=coulomb)
    model = make_model([R], e=e, mu=mu, dt=dt, law=law, hole_radius=0.02, depth=0.02)
    z0 = -0.01 + R + 2 * vn * dt
    s, _ = trajectory(model, start(model, [[0, 0, z0]], [[vt, 0, -vn]], backend=JAX), 600, JAX)
    return float(s.vel[0, 2]) / vn, float(s.vel[0, 0]) / vt, float(s.angvel[0, 1])


@pytest.mark.parametrize("theta", [5.0, pytest.param(30.0, marks=pytest.mark.slow),
                                   pytest.param(80.0, marks=pytest.mark.slow)],
                         ids=["stick", "mixed", "slide"])
def test_liggghts_coulomb_matches_independent_integrator(theta):
    ref = _numpy_oblique(theta)
    got = _jax_oblique(theta, "liggghts")
    # the same arithmetic in another order: agreement to rounding (measured ≤ 5e-16)
    assert got[0] == pytest.approx(ref[0], rel=1e-12)  # e_n
    assert got[1] == pytest.approx(ref[1], rel=1e-12)  # e_t
    assert got[2] == pytest.approx(ref[2], rel=1e-12)  # rebound spin ω′
    if theta == 5.0:  # where the forms differ most: the damping of the stuck spring
        trial = _jax_oblique(theta, "trial")
        assert abs(trial[2] / ref[2] - 1) > 0.03


def test_coulomb_forms_agree_in_the_sliding_limit():
    """Gross sliding throughout (85°): both forms give F_t = μF_n while F_n > 0; they differ
    only by the friction the "liggghts" form keeps in the tensile end (μ|F_n|), ~1 % of the
    spin and < 0.1 % of e_t here."""
    a = _jax_oblique(85.0, "trial", friction_smoothing=1e-3)
    b = _jax_oblique(85.0, "liggghts", friction_smoothing=1e-3)
    assert a[0] == pytest.approx(b[0], rel=1e-12)  # the normal law is the same
    assert b[1] == pytest.approx(a[1], rel=1e-3)
    assert b[2] == pytest.approx(a[2], rel=0.02)


def test_coulomb_form_refused_for_unknown_values():
    with pytest.raises(ValueError, match="coulomb"):
        gp.HertzMindlin(coulomb="lammps")
    with pytest.raises(ValueError, match="tangential"):
        gp.SimulationConfig(tangential="lammps")
    cfg = gp.SimulationConfig(tangential="trial")
    assert gp.SimulationConfig.from_dict(cfg.to_dict()).tangential == "trial"
    from gearpd_jax.config import TANGENTIAL
    from gearpd_jax.dem.contact import COULOMB_DEFAULT, COULOMB_FORMS

    assert set(TANGENTIAL) == set(COULOMB_FORMS)
    assert gp.SimulationConfig().tangential == COULOMB_DEFAULT
