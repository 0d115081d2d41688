"""The paper's Table 4 law and the filling-rate bases: the table's numbers, the law built from
them (forces, restitution), the particle counts of both bases, and bad values refused."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.config import SimulationConfig
from gearpd_jax.dem import table4 as _table4
from gearpd_jax.dem.contact import ContactGeometry, ContactProps
from gearpd_jax.dem.forces import param_values
from gearpd_jax.dem.packing import densest_count, particle_count
from gearpd_jax.simulation import build, estimate

from .test_cli import _error


def test_table_columns_are_what_the_paper_notes_say():
    """Rows 2–9 of k_n are Eq. 15 at E = 210 GPa; row 1 is 2.1× below; k_s/k_n is Eq. 14;
    c_s/c_n = k_n/k_s to the printed digits."""
    r = _table4.D_MM * 0.5e-3
    eq15 = np.sqrt(2 * r) * 210e9 / (3 * (1 - 0.28**2))
    np.testing.assert_allclose(_table4.K_N[1:], eq15[1:], rtol=2e-6)
    assert eq15[0] / _table4.K_N[0] == pytest.approx(2.1, abs=0.01)
    np.testing.assert_allclose(_table4.K_S / _table4.K_N, 0.72 / 0.86, rtol=2e-6)
    np.testing.assert_allclose(_table4.C_N * _table4.K_N / _table4.K_S, _table4.C_S, rtol=5e-4)


@pytest.mark.parametrize("d_mm", [1.0, 2.0, 4.0, 9.0])
def test_the_model_carries_the_tables_row(d_mm):
    cfg = SimulationConfig(diameter_mm=d_mm, law="table4", excitation="none", fill=0.1)
    model, _, _ = build(cfg, n_particles=2)
    pv = param_values(model)
    i = int(d_mm) - 1
    for key in ("e_pp", "e_pw"):
        assert float(pv[key]) == pytest.approx(_table4.K_N[i], rel=1e-12)
    for key in ("g_pp", "g_pw"):
        assert float(pv[key]) == pytest.approx(_table4.C_N[i], rel=1e-12)
    for key in ("kt_pp", "kt_pw"):
        assert float(pv[key]) == pytest.approx(_table4.K_S[i] / _table4.K_N[i], rel=1e-12)


def test_coefficients_interpolate_linearly_between_rows():
    k, ks, c = _table4.coefficients(4.5e-3)
    assert k == pytest.approx(0.5 * (_table4.K_N[3] + _table4.K_N[4]), rel=1e-12)
    assert ks == pytest.approx(0.5 * (_table4.K_S[3] + _table4.K_S[4]), rel=1e-12)
    assert c == pytest.approx(0.5 * (_table4.C_N[3] + _table4.C_N[4]), rel=1e-12)


def _props(k_n, c_n, kt, m_eff):
    one = jnp.ones(1)
    return ContactProps(r_eff=1e-3 * one, m_eff=m_eff * one, e_star=k_n * one, g_star=c_n * one,
                        kt_ratio=kt * one, beta=-0.1 * one, mu=0.3 * one, mu_roll=0.0 * one,
                        i_eff=1e-10 * one)


def test_law_forces_are_the_tables_spring_and_dashpots():
    i = 4  # 5 mm
    k_n, k_s, c_n, c_s = _table4.K_N[i], _table4.K_S[i], _table4.C_N[i], _table4.C_S[i]
    law = gp.TabulatedSpringDashpot(friction_smoothing=0.0)
    delta, v_n, v_t = 2e-7, 0.01, 1e-4  # approaching at v_n, sliding slowly (sticking)
    g = ContactGeometry(jnp.array([delta]), jnp.array([[1.0, 0, 0]]),
                        jnp.array([[-v_n, v_t, 0]]), jnp.zeros((1, 3)))
    out = law(g, _props(k_n, c_n, k_s / k_n, 1e-4), jnp.zeros((1, 3)), 1e-8)
    assert float(out.f_el[0, 0]) == pytest.approx(k_n * delta, rel=1e-12)
    assert float(out.f_nd[0, 0]) == pytest.approx(c_n * v_n, rel=1e-12)
    # tangential: the spring's first step k_s v_t dt and the table's c_s (printed digits)
    assert float(out.f_t[0, 1]) == pytest.approx(-(k_s * v_t * 1e-8 + c_s * v_t), rel=5e-4)
    assert float(out.u_n[0]) == pytest.approx(0.5 * k_n * delta**2, rel=1e-12)


@pytest.mark.parametrize("pair", [True, False])
def test_normal_impact_gives_the_tables_implied_restitution(pair):
    """A head-on impact under the law (velocity Verlet on m* ẍ = −F_n) rebounds with the
    restitution the table's (k_n, c_n) imply, not the 0.7 printed beside them."""
    d_mm = 3.0
    m = 7850 * math.pi / 6 * (d_mm * 1e-3) ** 3
    m_eff = 0.5 * m if pair else m
    k_n, k_s, c_n = (float(v) for v in _table4.coefficients(d_mm * 1e-3))
    law = gp.TabulatedSpringDashpot(friction_smoothing=0.0)
    props = _props(k_n, c_n, k_s / k_n, m_eff)
    dt = math.pi * math.sqrt(m_eff / k_n) / 2000
    x, v = 0.0, -0.1  # x < 0: overlap −x; normal +x
    n = jnp.array([[1.0, 0, 0]])

    def force(x, v):
        g = ContactGeometry(jnp.array([-x]), n, jnp.array([[v, 0, 0]]), jnp.zeros((1, 3)))
        o = law(g, props, jnp.zeros((1, 3)), dt)
        return float(o.f_el[0, 0] + o.f_nd[0, 0])

    a = force(x, v) / m_eff
    for _ in range(10000):
        v_half = v + 0.5 * dt * a
        x = x + dt * v_half
        a = force(x, v_half) / m_eff
        v = v_half + 0.5 * dt * a
        if x > 0:
            break
    e = v / 0.1
    assert e == pytest.approx(_table4.implied_restitution(d_mm, pair=pair), rel=2e-3)
    assert e > 0.85  # far from the table's e = 0.7


@pytest.mark.parametrize("d_mm", [0.5, 9.5])
def test_table4_refuses_diameters_outside_the_table(d_mm):
    with pytest.raises(ValueError, match="^diameter_mm: law 'table4'"):
        SimulationConfig(diameter_mm=d_mm, law="table4", hole_depth_mm=30.0)


def test_table4_time_step_resolves_its_contact():
    cfg = SimulationConfig(diameter_mm=5.0, law="table4", excitation="none")
    _, _, info = build(cfg, n_particles=2)
    m = 7850 * math.pi / 6 * 5e-3**3
    tc = math.pi * math.sqrt(0.5 * m / _table4.K_N[4])
    assert info["contact_time"] == pytest.approx(tc, rel=1e-12)
    assert info["dt_default"] <= tc / 20


# -- filling-rate bases -------------------------------------------------------------------------

def test_solid_basis_counts_the_spheres_own_volume():
    v_cav = math.pi * 7.5e-3**2 * 30e-3
    v_p = math.pi / 6 * 5e-3**3
    bulk = SimulationConfig(diameter_mm=5.0)
    solid = bulk.replace(fill_basis="solid")
    assert estimate(bulk)["n_particles"] == round(0.6 * 0.6 * v_cav / v_p) == 29
    assert estimate(solid)["n_particles"] == round(0.6 * v_cav / v_p) == 49
    assert solid.count_fraction == 1.0 and bulk.count_fraction == 0.6
    assert particle_count(5e-3, 0.6, 7.5e-3, 30e-3, solid.count_fraction) == 49


def test_solid_basis_is_capped_at_the_densest_packing_and_says_so():
    cfg = SimulationConfig(diameter_mm=5.0, fill_basis="solid", excitation="none", seed=1)
    said = []
    _, pos, info = build(cfg, stage=lambda text, part=None: said.append(text))
    cap = densest_count(2.5e-3, 7.5e-3, 30e-3, seed=1)
    assert 30 < cap < 49
    assert pos.shape[0] == cap and info["n_requested"] == 49 and info["fill_capped"]
    assert any("49 spheres asked" in s for s in said)
    # a count that packs is not capped
    _, pos, info = build(cfg.replace(fill=0.3))
    assert pos.shape[0] == info["n_requested"] == 24 and not info["fill_capped"]


def test_bad_basis_and_law_are_refused_naming_the_option(capsys, no_run):
    with pytest.raises(ValueError, match="^fill_basis: unknown basis 'volume'"):
        SimulationConfig(fill_basis="volume")
    for argv, flag in ((["simulate", "--fill-basis", "volume"], "--fill-basis"),
                       (["simulate", "--law", "table5"], "--law"),
                       (["simulate", "--law", "table4", "--diameter-mm", "0.5"], "--diameter-mm"),
                       (["sweep", "--law", "table5", "--out", "x.csv"], "--law"),
                       (["optimize", "--fill-basis", "volume"], "--fill-basis"),
                       (["sweep", "--config", "nonesuch", "--out", "x.csv"], "--config"),
                       (["optimize", "--config", "nonesuch"], "--config")):
        assert flag in _error(capsys, argv), argv


def test_design_path_reads_the_table_at_the_traced_diameter_and_counts_by_the_basis():
    """The design relaxation (sweep, optimize) evaluates Table 4 at its traced diameter
    (differentiable: the slope of the table's segment) and counts by the solid basis."""
    import jax

    from gearpd_jax.design import objective as D

    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0,), settle=0.0, duration=1e-4,
                        config={"law": "table4", "fill_basis": "solid", "hole_depth_mm": 10.0})
    prep = D.prepare(spec, [(4.5, 0.3, 0.7)])
    assert prep.bed_fraction == 1.0

    def k_n(d_mm):
        return param_values(D.design_model(prep, (d_mm, 0.3, 0.7), 0.0))["e_pp"]

    assert float(k_n(4.5)) == pytest.approx(0.5 * (_table4.K_N[3] + _table4.K_N[4]), rel=1e-12)
    slope = (_table4.K_N[4] - _table4.K_N[3]) / 1.0  # per mm
    assert float(jax.grad(k_n)(4.5)) == pytest.approx(slope, rel=1e-9)
    n = float(D.effective_count(prep, 4.5e-3, 0.3))
    assert n == pytest.approx(0.3 * 7.5e-3**2 * 10e-3 * 6 / 4.5e-3**3, rel=1e-12)


def test_the_papers_configuration_ships_by_name(tmp_path):
    from gearpd_jax.config import design_config

    cfg = SimulationConfig.from_toml("xiao2016-paper")
    assert (cfg.law, cfg.frame, cfg.carrier, cfg.fill_basis, cfg.gear_preset) == (
        "table4", "paper", True, "solid", "xiao2016")
    assert cfg.youngs_modulus / (2 * (1 + cfg.poisson)) == pytest.approx(77e9, rel=1e-12)
    # a sweep or a search takes its model keys; a file of another name is still a file
    assert design_config("xiao2016-paper")["law"] == "table4"
    f = tmp_path / "mine.toml"
    f.write_text('law = "linear"\ndiameter_mm = 4.0\n')
    assert design_config(str(f)) == {"law": "linear"}
    with pytest.raises(ValueError, match="^config: cannot read nonesuch.*xiao2016-paper"):
        SimulationConfig.from_toml("nonesuch")
    f.write_text('law = "table5"\n')
    with pytest.raises(ValueError, match="^law: unknown contact law"):
        design_config(str(f))
