"""Design relaxation: bounds transform, slot weights, exactness at integer N,
continuity of the ensemble objective in the filling rate."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.design import objective as D
from gearpd_jax.rollout import run_blocks

from .helpers import make_model, start


def test_bounds_transform_roundtrip_and_errors():
    for name, (lo, hi) in D.BOUNDS.items():
        x = jnp.linspace(lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo), 7)
        np.testing.assert_allclose(D.to_physical(D.to_unconstrained(x, name), name), x, rtol=1e-12)
        assert float(D.to_physical(jnp.asarray(-50.0), name)) >= lo
        assert float(D.to_physical(jnp.asarray(50.0), name)) <= hi
    with pytest.raises(ValueError, match="^diameter:"):
        D.to_unconstrained(9.5, "diameter")
    with pytest.raises(ValueError, match="^fill:"):
        D.validate_design(4.0, 0.1, 0.7)
    with pytest.raises(ValueError, match="^restitution:"):
        D.validate_design(4.0, 0.6, 0.99)


def test_slot_weights_exact_at_integers_and_continuous():
    n_slots = 6
    for k in range(1, n_slots):
        w = np.asarray(D.slot_weights(jnp.asarray(float(k)), n_slots))
        assert set(w.tolist()) <= {0.0, 1.0} and w.sum() == k
        assert D.slots_for(float(k)) == k + 1
    grid = np.linspace(0.5, 5.5, 1001)
    sums = np.array([float(jnp.sum(D.slot_weights(jnp.asarray(n), n_slots))) for n in grid])
    np.testing.assert_allclose(sums, grid, atol=1e-12)  # total weight = continuous count
    # the count follows N = round(ψ φ V / v) of the engine at integer values
    n = float(D.continuous_count(4e-3, 0.6, 7.5e-3, 30e-3, 0.6))
    assert round(n) == gp.dem.particle_count(4e-3, 0.6, 7.5e-3, 30e-3, 0.6)


def test_nested_packing_shares_leading_slots():
    a = D.nested_packing(12, 2e-3, 7.5e-3, 15e-3, seed=3)
    b = D.nested_packing(20, 2e-3, 7.5e-3, 15e-3, seed=3)
    np.testing.assert_array_equal(a, b[:12])
    d = np.linalg.norm(b[:, None] - b[None], axis=-1) + np.eye(20)
    assert d.min() >= 4e-3


@pytest.fixture(scope="module")
def bed():
    r, n = 1.5e-3, 8
    pos = gp.dem.random_packing(n + 1, r * 1.001, 0.0045, 0.007, seed=5, gap=0.004)
    vel = np.random.default_rng(5).normal(size=(n + 1, 3)) * 0.6
    kw = {"e": 0.7, "mu": 0.3, "mu_roll": 0.01, "dt": 2e-7, "omega": 60.0, "gravity": 9.81, "hole_radius": 0.0045,
              "depth": 0.007, "rebuild_every": 10}
    return r, n, pos, vel, kw


def test_relaxation_exact_at_integer_n(bed):
    """n + 1 slots with weights (1, …, 1, 0) == the n-particle model; all-ones == no field."""
    r, n, pos, vel, kw = bed
    small = make_model(jnp.full(n, r), **kw)
    big = make_model(jnp.full(n + 1, r), **kw)
    relaxed = eqx.tree_at(lambda m: m.occupancy, big, jnp.r_[jnp.ones(n), 0.0],
                          is_leaf=lambda x: x is None)
    ones = eqx.tree_at(lambda m: m.occupancy, big, jnp.ones(n + 1), is_leaf=lambda x: x is None)
    s_small, _ = run_blocks(small, start(small, pos[:n], vel[:n]), 30)
    s_rel, _ = run_blocks(relaxed, start(relaxed, pos, vel), 30)
    s_big, _ = run_blocks(big, start(big, pos, vel), 30)
    s_one, _ = run_blocks(ones, start(ones, pos, vel), 30)
    assert float(s_small.ledger.dissipated) > 0
    for a, b in ((s_small.ledger, s_rel.ledger),):
        for f in ("dissip_normal", "dissip_tangential", "dissip_rolling", "work_body"):
            assert float(getattr(b, f)) == pytest.approx(float(getattr(a, f)), rel=1e-10, abs=1e-18)
        assert int(a.collisions_pp) == int(b.collisions_pp)
        assert int(a.collisions_pw) == int(b.collisions_pw)
    np.testing.assert_allclose(np.asarray(s_rel.pos[:n]), np.asarray(s_small.pos), rtol=0, atol=1e-13)
    ke_small = gp.energies(small, s_small)
    ke_rel = gp.energies(relaxed, s_rel)
    np.testing.assert_allclose(np.asarray(ke_rel), np.asarray(ke_small), rtol=1e-10)
    # all weights one: bit-identical to the model without occupancy
    assert float(s_one.ledger.dissipated) == float(s_big.ledger.dissipated)
    np.testing.assert_array_equal(np.asarray(s_one.pos), np.asarray(s_big.pos))


def test_ensemble_objective_continuous_in_fill_across_an_integer():
    # shaken hard enough that the partial slot (grown in at the wall) meets its neighbours
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0, 1), settle=1.5e-3, duration=5e-4,
                        config={"hole_depth_mm": 15.0, "sine_accel": 1000.0})
    d = 4.0
    per_fill = float(D.continuous_count(d * 1e-3, 1.0, 7.5e-3, 15e-3, 0.6))
    k = 25
    f_k = k / per_fill  # the fill at which n(d, ψ) = k exactly
    eps = 1e-11  # the bed is chaotic: continuity is tested at a tiny step
    designs = [(d, f_k, 0.7), (d, f_k - eps, 0.7), (d, f_k + eps, 0.7), (d, f_k + 0.3 / per_fill, 0.7)]
    prep = D.prepare(spec, designs)
    assert prep.model.n == k + 1
    fn = D.jitted_ensemble(prep)
    vals = []
    for x in designs:
        tot, bad = fn(prep, jnp.asarray(x))[:2]
        assert not bool(np.any(bad))
        vals.append(np.asarray(tot))
    assert np.all(vals[0] > 0)
    # continuous at the integer (per seed), and the partial slot changes the objective
    np.testing.assert_allclose(vals[1], vals[0], rtol=1e-3)
    np.testing.assert_allclose(vals[2], vals[0], rtol=1e-3)
    assert np.max(np.abs(vals[3] - vals[0])) > np.max(np.abs(vals[2] - vals[0]))


def test_a_tripped_stencil_is_rerun_once_then_raises_naming_the_flag(monkeypatch):
    """No silent loss: skin violation -> one re-run with half the cadence and more head-room;
    a second trip raises FloatingPointError naming the flag."""
    import types

    import numpy as np

    from gearpd_jax.design import objective as D

    calls = []

    def fake_prepare(spec, designs, n_slots=None, **kw):
        calls.append(kw)
        model = types.SimpleNamespace(rebuild_every=kw.get("rebuild_every") or 40, dt=1e-7, n=12)
        return types.SimpleNamespace(model=model, attempt=len(calls), settle_s=0.004)

    def fake_jit(prep):
        def fn(p, x):  # first preparation: member 1 tripped the skin check
            bad = np.array([0, 2]) if p.attempt == 1 or fake_jit.always else np.array([0, 0])
            return np.array([1.0, 2.0]), bad
        return fn

    fake_jit.always = False
    monkeypatch.setattr(D, "prepare", fake_prepare)
    monkeypatch.setattr(D, "jitted_ensemble", fake_jit)
    prep, out = D.run_stencil(None, [(4.0, 0.6, 0.7)])
    assert [c.get("rebuild_every") for c in calls] == [None, 20] and calls[1]["extra_capacity"] == 8
    assert calls[1]["settle"] == 0.004  # the re-run keeps the first preparation's settle
    assert prep.attempt == 2 and np.allclose(out[0], [1.0, 2.0])
    fake_jit.always = True
    calls.clear()
    with pytest.raises(FloatingPointError, match="skin violation in 1 of 2"):
        D.run_stencil(None, [(4.0, 0.6, 0.7)])
    assert len(calls) == 2


def test_the_windows_last_block_is_skin_checked():
    """A block's path is checked by the rebuild after it; the window's last block has none, so
    the member's final pair state is checked: a bed moving 0.3 mm in one block (skin / 2 =
    0.15 mm for 3 mm spheres) is flagged (code 2) in a window of that one block; a bed at rest
    is not."""
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0,), settle=0.0, duration=1e-4,
                        config={"hole_depth_mm": 10.0})
    x = (3.0, 0.6, 0.7)
    prep = D.prepare(spec, [x])
    model = D.design_model(prep, jnp.asarray(x), prep.angles[0])
    rest = D.start_state(prep, model, prep.pos[0])
    _, res = D.measure_member(model, rest, 1)
    assert int(res.bad) & 2 == 0
    v = 0.3e-3 / (model.rebuild_every * float(model.dt))
    moving = eqx.tree_at(lambda st: st.vel, rest, jnp.zeros_like(rest.vel).at[:, 0].set(v))
    _, res = D.measure_member(model, moving, 1)
    assert int(res.bad) & 2


@pytest.mark.parametrize("kernel", ["auto", "jax"])
def test_design_path_runs_in_float32_and_agrees_with_float64(kernel, monkeypatch):
    """precision=32 in the design path: every floating leaf of a member's Model is float32 even
    though the design vector is float64 (the native kernel's operands and the JAX rollout's scan
    carry need one type); over 4 ms the ensemble objective agrees with float64 to float32's
    accuracy, amplified by the bed's chaos (2 %)."""
    monkeypatch.setenv("GEARPD_KERNEL", kernel)
    cfg = {"hole_depth_mm": 10.0, "sine_freq": 1000.0, "sine_accel": 500.0}
    vals = {}
    for prec in (64, 32):
        spec = D.DesignSpec(excitation="sine", seeds=(0, 1), settle=2e-3, duration=2e-3,
                            config=dict(cfg, precision=prec))
        prep = D.prepare(spec, [(5.0, 0.6, 0.7)])
        assert prep.model.radius.dtype == (jnp.float32 if prec == 32 else jnp.float64)
        model = D.design_model(prep, jnp.asarray((5.0, 0.6, 0.7)), 0.0)
        assert {leaf.dtype for leaf in jax.tree.leaves(model)
                if jnp.issubdtype(leaf.dtype, jnp.floating)} == {prep.model.radius.dtype}
        vals[prec] = D.evaluate_design(spec, 5.0, 0.6, 0.7, prep=prep).dissipated_per_cycle_J
    assert vals[64] > 0
    assert vals[32] == pytest.approx(vals[64], rel=0.02)


def test_density_and_hole_designs_equal_simulate_runs():
    """Density, hole diameter, depth and pitch radius as design entries: in one stencil (the
    centre's template model, one packing for both designs) the second design's per-seed
    dissipation equals ``simulate`` of its configuration (a rotating hole under the shaker:
    the pitch radius sets the centrifugal field) from the same packing, time step, cadence,
    settle and window; the packing lies inside the smaller hole and the pair-list box holds
    the larger."""
    spec = D.DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle=1.5e-3,
                        duration=1e-3, config={"sine_accel": 1000.0})
    d, k = 4.0, 7

    def fill_for(hole_d, depth):  # the fill of exactly k spheres: the relaxation is exact
        return k / float(D.continuous_count(d * 1e-3, 1.0, hole_d * 0.5e-3, depth * 1e-3, 0.6))

    x0 = (d, fill_for(10.0, 10.0), 0.7, 0.3, 0.0, 7850.0, 10.0, 10.0, 30.0)
    x1 = (d, fill_for(10.5, 11.0), 0.7, 0.3, 0.0, 11340.0, 10.5, 11.0, 36.0)
    prep = D.prepare(spec, [x0, x1])
    pos = np.asarray(prep.pos)
    assert np.all(np.hypot(pos[..., 0], pos[..., 1]) <= 5e-3 * 0.98 - 0.5 * d * 1e-3 + 1e-12)
    assert np.all(np.abs(pos[..., 2]) <= 5e-3 * 0.98 - 0.5 * d * 1e-3 + 1e-12)
    assert prep.model.box[0] == pytest.approx(10.5e-3 + 2 * prep.model.cutoff)
    assert prep.model.box[2] == pytest.approx(11e-3 + 2 * prep.model.cutoff)
    prep, (tot0, tot1) = D.run_stencil(spec, [x0, x1], prep=prep)
    assert D.counts(prep, d, x1[1], D.design_hole(prep, x1)) == (pytest.approx(k), pytest.approx(k), False)
    for x, tot in ((x0, tot0), (x1, tot1)):
        for s in range(2):
            cfg = spec.base_config(*x).replace(seed=s, settle=float(prep.settle_s),
                                               duration=float(prep.measured_time),
                                               dt=float(prep.model.dt))
            assert (cfg.density, cfg.hole_diameter_mm, cfg.hole_depth_mm,
                    cfg.hole_radius_mm) == x[5:]
            p0 = pos[s][:k]
            sm = gp.simulate(cfg, progress=False, log=lambda m: None,
                             rebuild_every=prep.model.rebuild_every,
                             start={"pos": p0, "vel": np.zeros_like(p0),
                                    "angvel": np.zeros_like(p0)}).summary
            assert sm["n_particles"] == k
            assert float(tot[s]) == pytest.approx(sm["dissipated_J"]["total"], rel=1e-9)
    # the second design differs in every entry that moves the physics: it dissipates differently
    assert not np.allclose(tot0, tot1, rtol=1e-3)
    with pytest.raises(ValueError, match="^density: 500.0 is outside"):
        D.validate_design(*x0[:5], 500.0)
    with pytest.raises(ValueError, match="^hole_diameter: .*also gives density"):
        D.validate_design(*x0[:5], None, 12.0)
    assert spec.point({"diameter": 4.0, "fill": 0.5, "restitution": 0.7, "pitch_radius": 33.0}) \
        == (4.0, 0.5, 0.7, 0.3, 0.0, 7850.0, 15.0, 30.0, 33.0)


def test_two_size_designs_equal_simulate_runs():
    """A two-size bed as design entries (diameter2, mix): in one stencil of two mixed designs
    (4 + 2.5 mm, X 0.5 and 4 + 3 mm, X 0.25, each with integer counts n₁, n₂), each design's
    per-seed dissipation equals ``simulate`` of its two-size configuration started from the
    stencil's packing (the first n₁ slots of the first group, the first n₂ of the second)."""
    spec = D.DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle=1.5e-3,
                        duration=1e-3, config={"sine_accel": 1000.0, "hole_diameter_mm": 12.0,
                                               "hole_depth_mm": 12.0})

    def fill_for(n, d2, mix):
        return n / float(D.mixed_continuous_count(4e-3, d2 * 1e-3, mix, 1.0, 6e-3, 12e-3, 0.6))

    base = {"diameter": 4.0, "restitution": 0.7}
    x0 = spec.point({**base, "fill": fill_for(8, 2.5, 0.5), "diameter2": 2.5, "mix": 0.5})
    x1 = spec.point({**base, "fill": fill_for(8, 3.0, 0.25), "diameter2": 3.0, "mix": 0.25})
    assert len(x0) == len(D.VARIABLES) and x0[5:9] == (7850.0, 12.0, 12.0, 30.0)
    prep, tots = D.run_stencil(spec, [x0, x1])
    s1 = prep.first_slots
    assert (s1, prep.model.n) == (7, 12)  # n₁ = 4 and 6: 7 slots; n₂ = 4 and 2: 5 slots
    radius = np.asarray(D.design_model(prep, jnp.asarray(x1), 0.0).radius)
    np.testing.assert_allclose(radius, np.r_[np.full(s1, 2e-3), np.full(5, 1.5e-3)])
    for x, tot, (n1, n2) in ((x0, tots[0], (4, 4)), (x1, tots[1], (6, 2))):
        assert D.design_counts(prep, x) == (pytest.approx(8.0), pytest.approx(8.0), False)
        for s in range(2):
            cfg = spec.base_config(*x).replace(seed=s, settle=float(prep.settle_s),
                                               duration=float(prep.measured_time),
                                               dt=float(prep.model.dt))
            assert cfg.mixed and gp.simulation.bed_counts(cfg) == (n1, n2)
            p0 = np.concatenate([np.asarray(prep.pos[s][:n1]),
                                 np.asarray(prep.pos[s][s1:s1 + n2])])
            sm = gp.simulate(cfg, progress=False, log=lambda m: None,
                             rebuild_every=prep.model.rebuild_every,
                             start={"pos": p0, "vel": np.zeros_like(p0),
                                    "angvel": np.zeros_like(p0)}).summary
            assert sm["n_particles"] == n1 + n2
            assert float(tot[s]) == pytest.approx(sm["dissipated_J"]["total"], rel=1e-9)
    with pytest.raises(ValueError, match="^diameter2: a design with mix needs"):
        spec.point({**base, "fill": 0.3, "mix": 0.5})


def test_two_size_packing_of_close_sizes_falls_back_to_the_larger_radius():
    """12 spheres of 5.1 mm and 5 of 4.83 mm in the 15 × 30 mm hole: random sequential addition
    finds no room for the second size after the first is packed; the design path then places
    every slot at the larger radius. The packing is non-overlapping for the slots' radii and
    inside the walls."""
    n1, r1, n2, r2, hole_r, depth = 12, 2.55e-3, 5, 2.415e-3, 7.5e-3, 30e-3
    failed = 0
    for seed in range(4):
        try:
            gp.dem.packing.mixed_packing(n1, r1, n2, r2, hole_r, depth, seed=seed)
        except ValueError:
            failed += 1
    assert failed > 0  # the fallback is exercised
    pos = D._mixed_packings(n1, r1, n2, r2, hole_r, depth, (0, 1, 2, 3))
    r = np.r_[np.full(n1, r1), np.full(n2, r2)]
    for p in pos:
        dist = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p))
        assert (dist >= r[:, None] + r[None]).all()
        assert (np.hypot(p[:, 0], p[:, 1]) <= hole_r - r + 1e-12).all()
        assert (np.abs(p[:, 2]) <= depth / 2 - r + 1e-12).all()
