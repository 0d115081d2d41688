"""Design objectives, operating points, aggregates and the mass budget (gearpd_jax.design.goals).

The objectives are checked against an independent computation: ``simulate`` runs (its own
chunked rollout, pair allocation, carrier-free reference run and summary) started from the same
packings as the design path, at a design whose particle count is an integer (where the design
path's relaxation is exact), with the design path's time step, cadence, settle and window. The
search's reported optimum, for a robust (two-speed) damping-effect and a worst-case carrier-rms
problem, equals the value those runs give at the optimum's design."""

import argparse
import json
import math

import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.design import batch as B
from gearpd_jax.design import goals as G
from gearpd_jax.design import objective as D
from optimize._search import search

CFG = {"hole_depth_mm": 10.0, "hole_diameter_mm": 10.0, "sine_accel": 1000.0, "carrier": True}
SPEC = D.DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle=1.5e-3, duration=1e-3,
                    config=CFG)
K = 7  # 4 mm spheres in the 10 mm × 10 mm hole
FILL_K = K / float(D.continuous_count(4e-3, 1.0, 5e-3, 10e-3, 0.6))  # the fill of exactly K
POINTS = ((600.0, 4), (900.0, 4))


def _independent(problem, x):
    """Per point and seed, from ``simulate`` at the design path's packings and settings:
    dissipation per cycle (J), De, the carrier's rms acceleration (m/s²)."""
    if problem.plain:
        preps = [D.prepare(problem.spec, [x])]
    else:
        settings = B.speed_settings(problem.spec, problem.points, x)
        preps = B.prepare_speeds(problem.spec, problem.points, [x], settings=settings).preps
    out = np.empty((len(preps), len(problem.spec.seeds), 3))
    for q, (p, (rpm, lc)) in enumerate(zip(preps, problem.points)):
        for s in range(len(problem.spec.seeds)):
            cfg = problem.spec.base_config(*x).replace(
                rpm=rpm, load_class=lc, seed=s, settle=float(p.settle_s),
                duration=float(p.measured_time), dt=float(p.model.dt))
            pos = np.asarray(p.pos[s][:K])
            sm = gp.simulate(cfg, progress=False, log=lambda m: None,
                             rebuild_every=p.model.rebuild_every,
                             start={"pos": pos, "vel": np.zeros_like(pos),
                                    "angvel": np.zeros_like(pos)}).summary
            assert sm["n_particles"] == K
            out[q, s] = (sm["dissipated_per_cycle_J"], sm["carrier"]["De"],
                         sm["carrier"]["accel_rms_m_s2"])
    return out


def _expected(problem, ind, x):
    """The problem's aggregate from the independent per-seed values."""
    col = {"dissipation": 0, "specific-dissipation": 0, "damping-effect": 1, "carrier-rms": 2}
    v = ind[:, :, col[problem.objective]]
    if problem.objective == "specific-dissipation":
        v = v / (1e3 * K * 7850.0 * math.pi * (x[0] * 1e-3) ** 3 / 6)
    if problem.aggregate == "worst" and len(problem.points) > 1:
        means = v.mean(axis=1)
        return float(means[np.argmin(problem.sense * means)])
    return float(v.mean(axis=0).mean())


@pytest.fixture(scope="module")
def searched():
    """Two searches over restitution (the count stays K): damping-effect, mean over two speeds,
    and carrier-rms, worst case over them; their optima evaluated independently."""
    out = {}
    for obj, agg in (("damping-effect", "mean"), ("carrier-rms", "worst")):
        prob = G.DesignProblem(SPEC, obj, POINTS, agg)
        res = search(SPEC, {"diameter": 4.0, "fill": FILL_K, "restitution": 0.7}, ("restitution",),
                     steps=2, learning_rate=0.3, progress=False, problem=prob)
        x = (4.0, FILL_K, res.design["restitution"])
        out[obj] = (prob, res, x, _independent(prob, x))
    return out


@pytest.mark.parametrize("obj", ["damping-effect", "carrier-rms"])
def test_search_optimum_equals_independent_simulate_runs(searched, obj):
    prob, res, x, ind = searched[obj]
    assert res.iterations == 2 and res.cost == pytest.approx(2 * 3 * len(POINTS))
    assert res.value == pytest.approx(_expected(prob, ind, x), rel=1e-6, abs=1e-9)
    assert math.isfinite(res.stderr) and res.stderr > 0
    pts = res.summary["points"]
    assert [(p["rpm"], p["load_class"]) for p in pts] == list(POINTS)
    col = 1 if obj == "damping-effect" else 2
    for q, p in enumerate(pts):
        assert p["value"] == pytest.approx(ind[q, :, col].mean(), rel=1e-6, abs=1e-9)
    if obj == "carrier-rms":  # the worst case of a minimised objective: the larger rms
        assert res.value == pytest.approx(max(p["value"] for p in pts))
        assert prob.sense == -1
    else:
        assert res.value == pytest.approx(np.mean([p["value"] for p in pts]))
        assert all(abs(p["value"]) < 1 for p in pts)


@pytest.mark.parametrize("obj", ["dissipation", "specific-dissipation", "damping-effect"])
def test_one_point_objectives_equal_independent_simulate_runs(searched, obj):
    x = searched["damping-effect"][2]
    prob = G.DesignProblem(SPEC, obj)
    sv = prob.stencil([x])
    assert sv.per_point.shape == (1, 1, 2) and sv.n_particles == (K,) and sv.capped == (False,)
    ind = _independent(prob, x)
    assert prob.summarise(sv)["value"] == pytest.approx(_expected(prob, ind, x), rel=1e-6,
                                                       abs=1e-12)
    assert prob.plain == (obj == "dissipation")


def test_mass_budget_bounds_the_fill_and_is_reported():
    prob = G.DesignProblem(SPEC, "dissipation", max_added_mass_g=2.0)
    per_fill_g = 1e3 * 0.6 * math.pi * 5e-3**2 * 10e-3 * 7850.0  # bulk bed of ψ = 1, one hole
    assert prob.mass_at_fill(1.0) == pytest.approx(per_fill_g)
    assert prob.fill_bounds() == (0.2, pytest.approx(2.0 / per_fill_g))
    assert prob.bounds()["diameter"] == D.BOUNDS["diameter"]
    # the bulk count's mass does not depend on d
    for d in (2.0, 3.0, 4.0):
        n = float(D.continuous_count(d * 1e-3, 0.5, 5e-3, 10e-3, 0.6))
        assert prob.added_mass_g(d, n) == pytest.approx(prob.mass_at_fill(0.5))
    hi = prob.fill_bounds()[1]
    with pytest.raises(ValueError, match="^--fill: 0.6 puts .* over the budget --max-added-mass-g 2"):
        prob.check_design({"diameter": 4.0, "fill": 0.6}, "--fill")
    n_hi = float(D.continuous_count(4e-3, hi, 5e-3, 10e-3, 0.6))
    st = prob.constraint({"diameter": 4.0, "fill": hi}, n_hi)
    assert st["status"].startswith("active") and st["added_mass_g"] == pytest.approx(2.0)
    assert prob.constraint({"diameter": 4.0, "fill": 0.3}, n_hi * 0.3 / hi)["status"] == "satisfied"
    assert G.DesignProblem(SPEC).constraint({"diameter": 4.0, "fill": 0.3}, 3.0)["status"] == \
        "unconstrained"
    # a budget below the lightest bed is refused, naming the argument
    with pytest.raises(ValueError, match="^max_added_mass_g: .*no design satisfies it"):
        G.DesignProblem(SPEC, max_added_mass_g=0.1 * prob.mass_at_fill(0.2))
    # the search's box and its stencils stay inside the budget
    from gearpd_jax.design import estimators as E

    calls = []

    def fake_stencil(self, designs, client=None):
        calls.append(designs)
        v = np.asarray([[d[1], d[1] + 1e-3] for d in designs])  # rises with the fill
        return G.StencilValues(v[None], v, None, 0.0, (False,) * len(designs),
                               (n_hi,) * len(designs), (None,))

    mp = pytest.MonkeyPatch()
    mp.setattr(G.DesignProblem, "stencil", fake_stencil)
    try:
        res = search(SPEC, {"diameter": 4.0, "fill": 0.3, "restitution": 0.7}, ("fill",),
                     steps=8, progress=False, problem=prob)
        est = E.estimate_gradient("fd", SPEC, (4.0, hi, 0.7), ("fill",), problem=prob)
    finally:
        mp.undo()
    assert res.design["fill"] == pytest.approx(hi)
    assert max(d[1] for c in calls for d in c) <= hi * (1 + 1e-12)
    assert est.stencil == ("backward",)


def test_worst_case_picks_the_worst_point_for_either_sense():
    per_point = np.array([[[1.0, 1.2]], [[0.5, 0.7]], [[2.0, 2.2]]])  # (Q=3, P=1, S=2)
    pts = ((400.0, 4), (800.0, 4), (1200.0, 4))
    mx = G.DesignProblem(SPEC, "dissipation", pts, "worst")
    mn = G.DesignProblem(SPEC, "carrier-rms", pts, "worst")
    s, a = mx._aggregate(per_point)
    assert a == 1 and np.allclose(s, [[0.5, 0.7]])
    s, a = mn._aggregate(per_point)
    assert a == 2 and np.allclose(s, [[2.0, 2.2]])
    s, a = G.DesignProblem(SPEC, "dissipation", pts, "mean")._aggregate(per_point)
    assert a is None and np.allclose(s, [[3.5 / 3, 4.1 / 3]])
    # pooled: Eq. 17 over all windows (Σ∫a_p² / Σ∫a_e²), and the rms over all windows
    a2 = np.array([[[2.0, 4.0]], [[0.3, 0.1]], [[1.0, 1.0]]])  # (Q, P, S), (m/s²)²·s
    a2e = [1.0, 0.01, 2.0]
    pool = G.DesignProblem(SPEC, "damping-effect", pts, "pooled")
    s, a = pool._aggregate(1.0 - a2 / np.asarray(a2e)[:, None, None], a2, a2e, 0.5)
    assert a is None and np.allclose(s, [[1 - 3.3 / 3.01, 1 - 5.1 / 3.01]])
    s, _ = G.DesignProblem(SPEC, "carrier-rms", pts, "pooled")._aggregate(
        np.sqrt(a2 / 0.5), a2, a2e, 0.5)
    assert np.allclose(s, [[np.sqrt(3.3 / 1.5), np.sqrt(5.1 / 1.5)]])
    # De (Eq. 17) from the carrier's ∫a² dt with and without particles
    de = G.DesignProblem(SPEC, "damping-effect")._values(None, np.array([0.8, 1.0]), 1.0, 1.0, 1.0)
    assert np.allclose(de, [0.2, 0.0])
    with pytest.raises(FloatingPointError, match="^damping-effect:"):
        G.DesignProblem(SPEC, "damping-effect")._values(None, np.array([0.8]), 1.0, 0.0, 1.0)


def test_bad_problems_name_the_argument():
    for kw, name in (({"objective": "loudness"}, "objective"), ({"aggregate": "median"}, "aggregate"),
                     ({"points": ((600.0, 9),)}, "load_class"),
                     ({"points": ((600.0, 4), (600.0, 4))}, "rpm"),
                     ({"points": ((-1.0, 4),)}, "rpm"),
                     ({"max_added_mass_g": -1.0}, "max_added_mass_g")):
        with pytest.raises(ValueError, match=f"^{name}:"):
            G.DesignProblem(SPEC, **kw)
    # carrier objectives switch the carrier on; the first point becomes the spec's
    p = G.DesignProblem(D.DesignSpec(excitation="sine"), "carrier-rms", ((900.0, 2), (600.0, 4)))
    assert p.spec.config["carrier"] is True and (p.spec.rpm, p.spec.load_class) == (900.0, 2)


def test_cli_objective_options(tmp_path, capsys):
    from optimize._cli import add_arguments, main, run

    toml = tmp_path / "model.toml"
    toml.write_text("hole_depth_mm = 10.0\nhole_diameter_mm = 10.0\nsine_accel = 1000.0\n")
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--config", str(toml),
            "--settle", "1.5e-3", "--duration", "1e-3", "--diameter-mm", "4",
            "--fill", f"{FILL_K:.12f}", "--vary", "restitution"]
    argv = base + ["--objective", "damping-effect", "--rpm", "600,900", "--aggregate", "worst",
                   "--max-added-mass-g", "3", "--steps", "1", "--confirm-seeds", "2", "--json",
                   "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["objective"] == {"name": "damping-effect", "unit": "1 (De, Eq. 17)",
                                "sense": "maximise"}
    assert out["aggregate"] == "worst"
    assert out["operating_points"] == [{"rpm": 600.0, "load_class": 4}, {"rpm": 900.0, "load_class": 4}]
    o = out["optimum"]
    assert len(o["points"]) == 2 and o["value"] == pytest.approx(min(p["value"] for p in o["points"]))
    assert o["added_mass_g"] == pytest.approx(1e3 * K * 7850.0 * math.pi * 4e-3**3 / 6)
    assert o["max_added_mass_g"] == 3.0 and o["status"] == "satisfied"
    assert "dissipated_per_cycle_J" not in o
    # the optimum once more on fresh packings (seeds 2, 3): the problem's value there
    c = o["confirmation"]
    assert c["seeds"] == [2, 3] and out["cost_confirmation_simulation_equivalents"] == 2.0
    fresh = G.DesignProblem(D.DesignSpec(rpm=600.0, excitation="sine", seeds=(2, 3), settle=1.5e-3,
                                         duration=1e-3, config={k: v for k, v in CFG.items()
                                                                if k != "carrier"}),
                            "damping-effect", POINTS, "worst")
    x = (o["diameter_mm"], o["fill"], o["restitution"])
    assert c["value"] == pytest.approx(fresh.summarise(fresh.stencil([x]))["value"], rel=1e-12)
    p = argparse.ArgumentParser()
    add_arguments(p)
    for extra, flag in ((["--max-added-mass-g", "1"], "--fill"),
                        (["--max-added-mass-g", "0.01"], "--max-added-mass-g"),
                        (["--load-class", "2,x"], "--load-class"),
                        (["--rpm", "600,600"], "--rpm"),
                        (["--objective", "carrier-rms", "--estimator", "forward"], "--estimator"),
                        (["--rpm", "600,900", "--target-stderr", "0.1"], "--target-stderr"),
                        (["--confirm-seeds", "1"], "--confirm-seeds")):
        with pytest.raises(ValueError, match=f"^{flag}:"):
            run(p.parse_args(base + extra))


def test_material_sets_the_three_fields_and_weighs_in_the_budget():
    from gearpd_jax.cli.options import add_model_arguments, model_config
    from gearpd_jax.config import MATERIALS, SimulationConfig

    cfg = SimulationConfig.from_dict({"material": "tungsten-alloy"})
    assert (cfg.density, cfg.youngs_modulus, cfg.poisson) == (17000.0, 320e9, 0.28)
    with pytest.raises(ValueError, match="^material: 'lead' sets density"):
        SimulationConfig.from_dict({"material": "lead", "density": 8000.0})
    with pytest.raises(ValueError, match="^material: unknown material 'wood'"):
        SimulationConfig.from_dict({"material": "wood"})
    p = argparse.ArgumentParser()
    add_model_arguments(p)
    kw = model_config(p.parse_args(["--material", "lead"]))
    assert kw == MATERIALS["lead"]
    spec = D.DesignSpec(excitation="sine", config={**CFG, **kw})
    lead = G.DesignProblem(spec, max_added_mass_g=2.0)
    steel = G.DesignProblem(SPEC, max_added_mass_g=2.0)
    # the same budget allows a fill lower by the density ratio
    assert lead.fill_bounds()[1] == pytest.approx(steel.fill_bounds()[1] * 7850.0 / 11340.0)
    assert lead.added_mass_g(4.0, 1.0) == pytest.approx(1e3 * 11340.0 * math.pi * 4e-3**3 / 6)


def test_rolling_friction_is_a_design_variable_equal_to_simulate():
    """x = (d, ψ, e, μ, μ_r): the design path with rolling resistance equals simulate at the same
    packings; a stencil whose centre has μ_r = 0 switches the static rolling term on for its
    μ_r > 0 points (a forward difference of h = 5 % of the range)."""
    from gearpd_jax.design import estimators as E

    x = (4.0, FILL_K, 0.7, 0.3, 0.05)
    prob = G.DesignProblem(SPEC, "dissipation")
    sv = prob.stencil([x, x[:4] + (0.0,)])
    ind = _independent(prob, x)
    assert sv.samples[0].mean() == pytest.approx(ind[0, :, 0].mean(), rel=1e-6)
    assert not np.allclose(sv.samples[0], sv.samples[1])  # the rolling term acts
    est = E.estimate_gradient("fd", SPEC, x[:4] + (0.0,), ("rolling_friction",), problem=prob)
    assert est.stencil == ("forward",) and est.cost == 2.0 and np.isfinite(est.grad[0])
    assert est.grad[0] != 0.0
    with pytest.raises(ValueError, match="^rolling_friction:"):
        D.validate_design(4.0, 0.5, 0.7, None, 0.01)
    with pytest.raises(ValueError, match="^rolling_friction: 0.2 is outside"):
        D.validate_design(4.0, 0.5, 0.7, 0.3, 0.2)


def test_batch_carrier_window_equals_the_simulate_records():
    """The speed batch's per-point stationarity test of the carrier's ∫a² dt (the one a carrier
    objective's ``steady`` depends on) is the test of the same cumulative series that
    ``simulate`` records, started from the design path's packings."""
    # a shaker at 5 kHz: ten cycles in the 2 ms window, enough to test
    spec = D.DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle=1.5e-3,
                        duration=2e-3, config=dict(CFG, sine_freq=5000.0))
    x = (4.0, FILL_K, 0.7)
    settings = B.speed_settings(spec, POINTS, x)
    batch = B.prepare_speeds(spec, POINTS, [x], settings=settings)
    ev = B.evaluate_speeds(spec, POINTS, *x, batch=batch, devices=1)
    assert ev.carrier_window is not None and len(ev.carrier_window) == len(POINTS)
    for q, (p, (rpm, lc)) in enumerate(zip(batch.preps, POINTS)):
        cum = []
        for s in range(len(spec.seeds)):
            cfg = spec.base_config(*x).replace(rpm=rpm, load_class=lc, seed=s,
                                               settle=float(p.settle_s),
                                               duration=float(p.measured_time),
                                               dt=float(p.model.dt))
            pos = np.asarray(p.pos[s][:K])
            r = gp.simulate(cfg, progress=False, log=lambda m: None,
                            rebuild_every=p.model.rebuild_every,
                            start={"pos": pos, "vel": np.zeros_like(pos),
                                   "angvel": np.zeros_like(pos)})
            cum.append(r.records["carrier_a2"])
            assert r.records["carrier_a2"][-1] == pytest.approx(ev.carrier_a2_per_seed[q, s],
                                                                rel=1e-6)
        mine = D.window_stationarity(p, np.stack(cum), unit="(m/s²)²·s")
        got = ev.carrier_window[q]
        assert got.n == mine.n >= 8 and got.steady == mine.steady
        assert got.mean == pytest.approx(mine.mean, rel=1e-6)


HOLE_SPEC = D.DesignSpec(excitation="sine", seeds=(0, 1))
HOLE = {"diameter": 3.0, "fill": 0.6, "restitution": 0.7}


def test_hole_ligaments_and_rim_checks_on_the_papers_gear():
    """The paper's gear (m 4.5 mm, 24 teeth: root radius 48.375 mm; bore 10 mm; 8 holes of
    15 mm at 30 mm) leaves 12.5 mm to the bore, 10.875 mm to the root circle and
    2·30·sin(π/8) − 15 mm between holes; the default minimum rim is one module."""
    prob = G.DesignProblem(HOLE_SPEC)
    assert prob.rim_mm == pytest.approx(4.5)
    lig = prob.ligaments({**HOLE, "hole_diameter": 15.0})
    assert lig["bore"] == pytest.approx(12.5) and lig["root"] == pytest.approx(10.875)
    assert lig["neighbour"] == pytest.approx(60 * math.sin(math.pi / 8) - 15)
    assert lig["face"] == pytest.approx(0.0)
    prob.check_design({**HOLE, "hole_diameter": 15.0})
    with pytest.raises(ValueError, match="^hole_diameter: .*less than the minimum rim 4.5 mm"):
        prob.check_design({**HOLE, "hole_diameter": 20.0})
    with pytest.raises(ValueError, match="^min_rim_mm:"):
        G.DesignProblem(HOLE_SPEC, min_rim_mm=-1.0)
    # only D varied, at r_p = 30 mm: the neighbour ligament binds, D = 60 sin(π/8) − 4.5
    out = prob.project({**HOLE, "hole_diameter": 40.0}, ("hole_diameter",))
    assert out["hole_diameter"] == pytest.approx(60 * math.sin(math.pi / 8) - 4.5)
    assert out["fill"] == 0.6 and "pitch_radius" not in out
    with pytest.raises(ValueError, match="^min_rim_mm: no hole"):
        G.DesignProblem(HOLE_SPEC, min_rim_mm=30.0).project({**HOLE, "hole_diameter": 15.0},
                                                            ("hole_diameter",))


def test_rim_projection_is_the_nearest_feasible_hole():
    """Both the hole's diameter and pitch radius varied: the projection of an infeasible hole
    is feasible and no feasible point of a fine grid in the box coordinate is nearer."""
    prob = G.DesignProblem(HOLE_SPEC)
    b = D.BOUNDS
    lo = np.array([b["hole_diameter"][0], b["pitch_radius"][0]])
    w = np.array([b["hole_diameter"][1], b["pitch_radius"][1]]) - lo
    zd, zr = np.meshgrid(np.linspace(0, 1, 601), np.linspace(0, 1, 601), indexing="ij")
    dd, rr = lo[0] + w[0] * zd, lo[1] + w[1] * zr
    rim = prob.rim_mm
    ok = ((rr - dd / 2 - 10.0 >= rim) & (48.375 - rr - dd / 2 >= rim)
          & (2 * rr * math.sin(math.pi / 8) - dd >= rim))
    for start in ((40.0, 45.0), (35.0, 16.0), (6.5, 49.0), (30.0, 30.0)):
        out = prob.project({**HOLE, "hole_diameter": start[0], "pitch_radius": start[1]},
                           ("hole_diameter", "pitch_radius"))
        lig = prob.ligaments(out)
        assert min(lig["bore"], lig["root"], lig["neighbour"]) >= rim - 1e-9, (start, lig)
        z = (np.array([out["hole_diameter"], out["pitch_radius"]]) - lo) / w
        z0 = (np.array(start) - lo) / w
        grid_best = np.min(np.hypot(zd[ok] - z0[0], zr[ok] - z0[1]))
        assert np.hypot(*(z - z0)) <= grid_best + 1e-9, start
        assert np.hypot(*(z - z0)) >= grid_best - 2.5e-3, start  # the grid's spacing
    inside = {**HOLE, "hole_diameter": 15.0, "pitch_radius": 30.0}
    assert prob.project(inside, ("hole_diameter", "pitch_radius")) == inside


def test_mass_budget_with_density_and_hole_varied():
    """The bed's mass holes·ψ·φ·V·ρ: with density varied the budget moves with it; the
    projection lowers the fill (when varied), else the density, to the budget."""
    m = 2.0
    prob = G.DesignProblem(SPEC, max_added_mass_g=m)
    heavy = {"diameter": 4.0, "fill": 0.6, "restitution": 0.7, "friction": 0.3,
             "rolling_friction": 0.0, "density": 15000.0}
    per_fill = 1e3 * 0.6 * math.pi * 5e-3**2 * 10e-3  # g per (ψ = 1) per kg/m³
    assert prob.mass_at_fill(1.0, heavy) == pytest.approx(per_fill * 15000.0)
    assert prob.fill_bounds(heavy)[1] == pytest.approx(m / (per_fill * 15000.0))
    assert prob.added_mass_g(D.DesignSpec.point(SPEC, heavy), 1.0) == pytest.approx(
        1e3 * 15000.0 * math.pi * 4e-3**3 / 6)
    out = prob.project(heavy, ("density", "fill"))
    assert out["density"] == 15000.0 and prob.mass_at_fill(out["fill"], out) == pytest.approx(m)
    out = prob.project({**heavy, "fill": 0.3}, ("density",))
    assert out["fill"] == 0.3 and prob.mass_at_fill(0.3, out) == pytest.approx(m)
    assert out["density"] == pytest.approx(m / (per_fill * 0.3))
    light = {**heavy, "density": 3000.0, "fill": 0.3}
    assert prob.project(light, ("density", "fill")) == light  # under budget: unchanged
    with pytest.raises(ValueError, match="^max_added_mass_g: no design"):
        # 0.9 g at ψ 0.95 with the lightest density, 2 000 kg/m³
        G.DesignProblem(SPEC, max_added_mass_g=0.8).project({**heavy, "fill": 0.95}, ("density",))
    # the hole's diameter lowers the mass as D²
    hole = {**heavy, "density": 7850.0, "fill": 0.3, "hole_diameter": 10.0}
    out = G.DesignProblem(SPEC, max_added_mass_g=0.8).project(hole, ("hole_diameter",))
    assert G.DesignProblem(SPEC).mass_at_fill(0.3, out) == pytest.approx(0.8)
    assert out["hole_diameter"] == pytest.approx(10.0 * math.sqrt(0.8 / (0.3 * 7850.0 * per_fill)))


def test_search_over_the_hole_stays_feasible_and_reaches_the_rim_vertex():
    """Maximising D + r_p over the hole: along the root-circle constraint the objective grows
    towards smaller r_p until the neighbour ligament binds — the vertex r_p + D/2 = r_f − rim,
    D = 2 r_p sin(π/8) − rim. Every iterate and stencil centre is feasible."""
    prob = G.DesignProblem(HOLE_SPEC)
    centres = []

    def fake_stencil(self, designs, client=None):
        centres.append(designs[0])
        v = np.asarray([[x[6] + x[8]] * 2 for x in designs])
        return G.StencilValues(v[None], v, None, 0.0, (False,) * len(designs),
                               (10.0,) * len(designs), (None,))

    mp = pytest.MonkeyPatch()
    mp.setattr(G.DesignProblem, "stencil", fake_stencil)
    try:
        res = search(HOLE_SPEC, {**HOLE, "hole_diameter": 15.0, "pitch_radius": 30.0},
                     ("hole_diameter", "pitch_radius"), steps=40, progress=False, problem=prob)
    finally:
        mp.undo()
    s = math.sin(math.pi / 8)
    r_star = (48.375 - 4.5 + 2.25) / (1 + s)
    assert res.design["pitch_radius"] == pytest.approx(r_star, abs=0.05)
    assert res.design["hole_diameter"] == pytest.approx(2 * r_star * s - 4.5, abs=0.05)
    for x in centres:
        lig = prob.ligaments(dict(zip(D.VARIABLES, x)))
        assert min(lig["bore"], lig["root"], lig["neighbour"]) >= 4.5 - 1e-9
    assert res.value == pytest.approx(res.design["hole_diameter"] + res.design["pitch_radius"])


def test_two_size_bed_mass_is_the_bulk_beds():
    """On the bulk count rule a two-size bed of the fill's count weighs ψ φ_bed V ρ whatever its
    sizes and mix; its mass is n₁ m₁ + n₂ m₂ with n₂ = X n."""
    prob = G.DesignProblem(SPEC)
    for d2, mix, fill in ((2.5, 0.5, 0.3), (3.0, 0.25, 0.4), (1.5, 0.9, 0.5)):
        x = SPEC.point({"diameter": 4.0, "fill": fill, "restitution": 0.7, "diameter2": d2,
                        "mix": mix})
        n = float(D.mixed_continuous_count(4e-3, d2 * 1e-3, mix, fill, 5e-3, 10e-3, 0.6))
        assert prob.added_mass_g(x, n) == pytest.approx(prob.mass_at_fill(fill, x))
        n2 = 10.0 * mix
        assert prob.added_mass_g(x, 10.0) == pytest.approx(
            1e3 * 7850.0 * math.pi * ((10.0 - n2) * 4e-3**3 + n2 * (d2 * 1e-3) ** 3) / 6)
