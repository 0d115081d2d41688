"""The plotting module: each figure draws the data it is given, and ``--plot`` writes a PNG."""

import json
import math
import types

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import gearpd_jax as gp
from gearpd_jax.cli.app import main, snapshot_schedule
from gearpd_jax.gear import paper as _paper

DEG = 180.0 / math.pi
RPM = 600.0
PERIOD = 60.0 / (24 * RPM)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _solution(t_end=0.02, dt=1e-5, load=1.0):
    """A synthetic torsional solution with distinct, known signals."""
    ts = np.arange(0.0, t_end + 1e-12, dt)
    w = 62.83 + load * 0.5 * np.sin(2 * np.pi * 3000 * ts)
    a = load * 0.5 * 2 * np.pi * 3000 * np.cos(2 * np.pi * 3000 * ts)
    k = 4e8 + 1e8 * np.sign(np.sin(2 * np.pi * 240 * ts))
    return gp.gear.TorsionalSolution(ts, np.cumsum(w) * dt, w, a, load * 1e-6 * (1 + 0.1 * ts),
                                1000.0 * load + 0 * ts, k, np.full_like(ts, 62.83),
                                num_steps=np.asarray(10))


def test_gear_dynamics_draws_the_solution_and_the_papers_numbers():
    sols = {3: _solution(load=1.0), 7: _solution(load=2.0)}
    fig = gp.plot.plot_gear_dynamics(sols, RPM, steady_from=0.01)
    axes = np.array(fig.axes).reshape(-1)
    main_axes = [ax for ax in axes if ax.get_ylabel() and "(°" not in ax.get_ylabel()]
    assert len(main_axes) == 8  # 2 rows x 4 columns (secondary degree axes apart)
    for row, (lc, sol) in enumerate(sols.items()):
        full, zoom, acc, acc_zoom = main_axes[4 * row: 4 * row + 4]
        np.testing.assert_array_equal(full.lines[0].get_ydata(), np.asarray(sol.omega))
        np.testing.assert_array_equal(full.lines[1].get_ydata(), np.asarray(sol.driving_omega))
        np.testing.assert_array_equal(acc.lines[0].get_ydata(), np.asarray(sol.alpha))
        t = zoom.lines[0].get_xdata()
        assert t[-1] == pytest.approx(0.02) and t[-1] - t[0] == pytest.approx(PERIOD, abs=1e-5)
        np.testing.assert_array_equal(zoom.lines[0].get_ydata(), np.asarray(sol.omega)[-len(t):])
        # the paper's mean speed and mean |α| (rad/s, rad/s²) are drawn at 600 rpm
        ref = _paper.ADAMS_600RPM[lc]
        levels = {round(float(ln.get_ydata()[0]), 9) for ln in zoom.lines[1:]}
        assert round(ref["mean_speed_deg_s"] / DEG, 9) in levels
        levels = {round(float(ln.get_ydata()[0]), 6) for ln in acc_zoom.lines[1:]}
        assert round(ref["mean_abs_accel_deg_s2"] / DEG, 6) in levels
        steady = np.asarray(sol.ts) >= 0.01
        assert round(float(np.mean(np.abs(np.asarray(sol.alpha)[steady]))), 6) in levels
    # no paper overlay at another speed
    fig = gp.plot.plot_gear_dynamics({3: _solution()}, 1200.0, steady_from=0.01)
    zoom = next(ax for ax in fig.axes if ax.get_title().startswith("one mesh period"))
    assert len(zoom.lines) == 2  # ours and our mean only


def test_mesh_stiffness_plot_draws_k_dte_and_the_iso_levels():
    gear = gp.gear.GearPair()
    sol = _solution()
    fig = gp.plot.plot_mesh_stiffness(sol, RPM, gear, periods=2)
    ax_k, ax_x, ax_s = fig.axes
    n = len(ax_k.lines[0].get_ydata())
    assert n == len(ax_x.lines[0].get_ydata())
    assert ax_k.lines[0].get_xdata()[-1] - ax_k.lines[0].get_xdata()[0] == pytest.approx(
        2 * PERIOD, abs=1e-5)
    np.testing.assert_array_equal(ax_k.lines[0].get_ydata(), np.asarray(sol.stiffness)[-n:])
    np.testing.assert_allclose(ax_x.lines[0].get_ydata(), 1e6 * np.asarray(sol.dte)[-n:])
    # the sharp ISO curve takes exactly the two levels c'b (single) and 1.75 c'b (double contact)
    c_prime_b = float(gp.gear.iso_stiffness(gear)[0]) * float(gear.face_width)
    iso_sharp = ax_s.lines[2].get_ydata()
    np.testing.assert_allclose(np.unique(np.round(iso_sharp / c_prime_b, 9)), [1.0, 1.75])


def test_load_classes_plot():
    rows = {lc: {"mean_abs_accel": 1e4 * lc, "speed_min": 60.0, "speed_max": 60.0 + lc}
            for lc in range(1, 8)}
    fig = gp.plot.plot_load_classes({"test": rows})
    ax_a, ax_w = [ax for ax in fig.axes if ax.get_yscale() == "log"][:2]
    np.testing.assert_allclose(ax_a.lines[0].get_ydata(), [1e4 * lc for lc in range(1, 8)])
    np.testing.assert_allclose(ax_w.lines[0].get_ydata(), np.arange(1, 8))
    np.testing.assert_allclose(ax_w.lines[1].get_ydata(), [135 / DEG, 360 / DEG])  # paper


def _fake_result(n=5, snaps=10):
    rng = np.random.default_rng(1)
    model = types.SimpleNamespace(radius=np.full(n, 1.5e-3), mass=np.full(n, 1.1e-4),
                                  cavity=gp.Cavity(7.5e-3, 30e-3))
    shots = [(0.01 + 5e-4 * i, rng.uniform(-4e-3, 4e-3, (n, 3)), rng.normal(size=(n, 3)))
             for i in range(snaps)]
    rec = {"t": np.linspace(0, 1e-3, 4), "kinetic": np.ones(4), "dissip_normal": np.arange(4.0),
           "dissip_tangential": np.zeros(4), "dissip_rolling": np.zeros(4)}
    return types.SimpleNamespace(snapshots=shots, model=model, records=rec)


def test_particle_snapshots_colour_by_kinetic_energy():
    res = _fake_result()
    fig = gp.plot.plot_particle_snapshots(res, n=4, view="xy")
    panels = [ax for ax in fig.axes if ax.get_title().startswith("+")]
    assert len(panels) == 4
    for ax, (t, pos, vel) in zip(panels, res.snapshots[-4:]):
        coll = ax.collections[0]
        order = np.argsort(pos[:, 2])
        ke = 0.5 * 1.1e-4 * np.sum(vel**2, axis=1)[order]
        np.testing.assert_allclose(coll.get_array(), np.clip(ke, coll.norm.vmin, None))
        # discs at the particle centres (mm), of the particle radius
        v = [path.vertices for path in coll.get_paths()]
        centres = np.array([(q.max(0) + q.min(0)) / 2 for q in v])
        np.testing.assert_allclose(centres, 1e3 * pos[order, :2], atol=1e-9)
        np.testing.assert_allclose([np.ptp(q[:, 0]) / 2 for q in v], 1.5, rtol=1e-6)
        assert ax.get_title() == f"+{1e3 * (t - res.snapshots[-4][0]):.2f} ms"
    fig = gp.plot.plot_particle_snapshots(res)  # side view, the last 8
    assert len([ax for ax in fig.axes if ax.get_title().startswith("+")]) == 8
    with pytest.raises(ValueError, match="view"):
        gp.plot.plot_particle_snapshots(res, view="yz")


def test_particle_bed_histogram_counts_every_centre():
    res = _fake_result(n=5, snaps=10)
    fig = gp.plot.plot_particle_bed(res)
    hist = next(ax for ax in fig.axes if ax.get_xlabel().startswith("radial coordinate"))
    assert sum(p.get_height() for p in hist.patches) == 50
    xs = np.concatenate([p[:, 0] for _, p, _ in res.snapshots])
    assert f"{1e3 * xs.mean():+.2f} mm" in hist.get_title()


def test_snapshot_schedule_is_eight_per_mesh_period():
    cfg = gp.SimulationConfig(dt=1e-6, duration=0.01, rpm=600.0)
    chunk, n = snapshot_schedule(cfg)
    assert chunk * 1e-6 == pytest.approx(PERIOD / 8, rel=1e-3)
    assert n >= 0.01 / (chunk * 1e-6)


def test_excitation_plot_option_writes_the_png(tmp_path, capsys):
    png = tmp_path / "fig" / "exc.png"
    # the arguments of test_cli_gear's run (one compilation for both in a session)
    assert main(["excitation", "--rpm", "600", "--load-class", "3", "--plot", str(png)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_plot_option_writes_the_png(tmp_path, capsys, monkeypatch):
    # The DEM itself runs in notebook 03's test; here a stand-in result checks the wiring: the
    # snapshot schedule reaches simulate() and the figure is drawn from what it returns.
    import gearpd_jax.simulation as sim

    seen = {}

    def fake_simulate(cfg, *, progress, snapshots, chunk_steps=20000):
        seen.update(cfg=cfg, snapshots=snapshots, chunk_steps=chunk_steps)
        res = _fake_result(n=6, snaps=snapshots)
        res.summary = {"n_particles": 6, "diameter_mm": cfg.diameter_mm, "rpm": cfg.rpm,
                       "excitation": cfg.excitation, "load_class": cfg.load_class}
        return res

    monkeypatch.setattr(sim, "simulate", fake_simulate)
    png = tmp_path / "sim.png"
    argv = ["simulate", "--diameter-mm", "5", "--dt", "1e-6", "--duration", "0.01",
            "--no-progress", "--json", "--plot", str(png)]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["n_particles"] == 6
    assert (seen["chunk_steps"], seen["snapshots"]) == snapshot_schedule(seen["cfg"])
    assert seen["chunk_steps"] * 1e-6 == pytest.approx(PERIOD / 8, rel=1e-3)
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- notebooks 4 and 6: dissipation and damping-effect figures -----------------------------------
def _rows():
    rows = []
    for d in (4.0, 5.0):
        for rpm in (600.0, 1200.0):
            for seed in (0, 1):
                n, t, r = 1e-5 * d + seed * 1e-6, 2e-5 * d, 1e-6 * (rpm / 600)
                rows.append({"diameter_mm": d, "rpm": rpm, "seed": seed, "load_class": 4,
                             "dissipated_J": {"total": n + t + r, "normal": n, "tangential": t,
                                              "rolling": r},
                             "dissipated_per_cycle_J": (n + t + r) / 2,
                             "collisions": {"particle_particle": int(100 / d) + seed,
                                            "particle_wall": 20},
                             "carrier": {"De": 0.01 * d + 0.001 * seed + rpm * 1e-5,
                                         "accel_rms_m_s2": 1.0, "accel_rms_empty_m_s2": 2.0}})
    return rows


def test_aggregate_means_and_standard_errors():
    rows = _rows()
    s = gp.design.aggregate(rows, "diameter_mm", "dissipated_J.total", by="rpm")
    assert list(s) == [600.0, 1200.0]
    np.testing.assert_array_equal(s[600.0]["x"], [4.0, 5.0])
    np.testing.assert_array_equal(s[600.0]["n"], [2, 2])
    tot = [r["dissipated_J"]["total"] for r in rows if r["rpm"] == 600.0 and r["diameter_mm"] == 4.0]
    assert s[600.0]["mean"][0] == pytest.approx(np.mean(tot))
    assert s[600.0]["stderr"][0] == pytest.approx(np.std(tot, ddof=1) / np.sqrt(2))
    one = gp.design.aggregate(rows[:1], "rpm", lambda r: 2.0)[None]
    assert one["mean"][0] == 2.0 and np.isnan(one["stderr"][0])


def test_dissipation_sweep_and_split_draw_the_ensemble():
    rows = _rows()
    fig = gp.plot.plot_dissipation_sweep(rows, x="diameter_mm", by="rpm")
    ax = fig.axes[0]
    s = gp.design.aggregate(rows, "diameter_mm", "dissipated_J.total", by="rpm")
    np.testing.assert_allclose(ax.containers[0].lines[0].get_ydata(), s[600.0]["mean"])
    np.testing.assert_allclose(ax.containers[1].lines[0].get_ydata(), s[1200.0]["mean"])
    assert "(J)" in ax.get_ylabel()
    fig = gp.plot.plot_dissipation_sweep(rows, x="rpm", by="diameter_mm", quantity="per_cycle")
    assert "per mesh period" in fig.axes[0].get_ylabel()
    with pytest.raises(ValueError, match="quantity"):
        gp.plot.plot_dissipation_sweep(rows, quantity="energy")
    fig = gp.plot.plot_dissipation_split(rows)
    bars, shares = fig.axes
    heights = np.array([p.get_height() for p in bars.patches]).reshape(3, 2)  # split x diameter
    total = gp.design.aggregate(rows, "diameter_mm", "dissipated_J.total")[None]["mean"]
    np.testing.assert_allclose(heights.sum(axis=0), total)
    np.testing.assert_allclose(np.array([p.get_height() for p in shares.patches]).reshape(3, 2)
                               .sum(axis=0), 100.0)


def test_collision_counts_and_history():
    rows = _rows()
    fig = gp.plot.plot_collision_counts(rows)
    counts = fig.axes[0]
    pp = [p.get_height() for p in counts.patches[:2]]
    want = gp.design.aggregate(rows, "diameter_mm", "collisions.particle_particle")[None]["mean"]
    np.testing.assert_allclose(pp, want)
    res = _fake_result()
    res.summary = {"diameter_mm": 3.0}
    fig = gp.plot.plot_dissipation_history([res], mesh_period=PERIOD)
    total = fig.axes[0].lines[0]
    np.testing.assert_allclose(total.get_ydata(), res.records["dissip_normal"])
    assert total.get_label() == "3 mm: total"


def test_damping_effect_draws_de_in_percent_and_the_experiment():
    rows = _rows()
    fig = gp.plot.plot_damping_effect(rows)
    ax_n, ax_d, _ = fig.axes
    s = gp.design.aggregate(rows, "rpm", "carrier.De", by="diameter_mm")
    np.testing.assert_allclose(ax_n.containers[0].lines[0].get_ydata(), 100 * s[4.0]["mean"])
    marks = {(float(ln.get_xdata()[0]), float(ln.get_ydata()[0])) for ln in ax_n.lines
             if ln.get_label().startswith("experiment")}
    assert marks == {(600.0, 20.0), (1200.0, 30.0)}
    assert {float(ln.get_xdata()[0]) for ln in ax_d.lines if "best" in ln.get_label()} == {4.0, 5.0}
    with pytest.raises(ValueError, match="carrier"):
        gp.plot.plot_damping_effect([{"rpm": 600.0, "diameter_mm": 4.0}])


def test_plot_search_draws_the_curve_and_the_iterates():
    result = {
        "optimum": {"diameter_mm": 2.5, "dissipated_per_cycle_J": 3.0},
        "cost_simulation_equivalents": 7.0,
        "bruteforce": {"optimum_diameter_mm": 2.0, "cost_simulation_equivalents": 3.0, "curve": [
            {"diameter_mm": 1.0, "dissipated_per_cycle_J": 1.0, "stderr_per_cycle_J": 0.1, "status": "ok"},
            {"diameter_mm": 2.0, "dissipated_per_cycle_J": 3.5, "stderr_per_cycle_J": 0.2, "status": "ok"},
            {"diameter_mm": 3.0, "dissipated_per_cycle_J": 2.0, "stderr_per_cycle_J": 0.3, "status": "capped: 4"},
        ]},
    }
    its = [{"start": 0, "iteration": k, "design": {"diameter": d}, "objective": o}
           for k, (d, o) in enumerate([(3.0, 2.0), (2.5, 3.0)])]
    fig = gp.plot.plot_search(result, its)
    ax, axc = fig.axes[:2]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    it = lines["search iterates (start 0)"]
    np.testing.assert_array_equal(it.get_xdata(), [3.0, 2.5])
    np.testing.assert_array_equal(it.get_ydata(), [2.0, 3.0])
    # the uncapped sweep points, in order
    whole = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [1.0, 2.0]]
    assert whole and list(whole[0].get_ydata()) == [1.0, 3.5]
    assert [p.get_height() for p in axc.patches] == [7.0, 3.0]


def test_sweep_table_reads_the_csv_and_draws_one_curve_per_class(tmp_path):
    path = tmp_path / "s.csv"
    lines = ["rpm,diameter_mm,load_class,dissipated_per_cycle_J,stderr_per_cycle_J,status"]
    for lc in (1, 4):
        for d in (1, 2, 3):
            lines.append(f"600,{d},{lc},{lc * d * 1e-4},{1e-5},ok")
    lines.append("600,9,4,,,infeasible")
    path.write_text("\n".join(lines) + "\n")
    rows = gp.design.read_sweep_csv(path)
    assert rows[-1]["dissipated_per_cycle_J"] is None and rows[0]["rpm"] == 600.0
    fig = gp.plot.plot_sweep_table(rows, x="diameter_mm", by="load_class")
    ax = fig.axes[0]
    curves = [c.lines[0] for c in ax.containers]  # one errorbar container per curve
    assert len(curves) == 2 and all(len(c.get_xdata()) == 3 for c in curves)  # 9 mm left out
    np.testing.assert_allclose(np.asarray(curves[1].get_ydata(), float), [4e-4, 8e-4, 12e-4])
    assert "load class 4" in [t.get_text() for t in ax.get_legend().get_texts()]
    with pytest.raises(ValueError, match="rows"):
        gp.plot.plot_sweep_table(rows[-1:])


def test_sweep_optimum_picks_the_best_diameter_and_its_statistical_tie():
    """Best per group and the diameters within z combined standard errors (hand-computed)."""
    rows = []
    for rpm, (e, se) in {200.0: ([5.0, 4.0, 1.0], [0.1, 0.1, 0.1]),     # 1 mm clearly best
                         600.0: ([5.0, 5.2, 4.95], [0.2, 0.2, 0.01])}.items():  # 2 mm; 1 and 3 tie
        for d, ei, si in zip((1.0, 2.0, 3.0), e, se):
            rows.append({"rpm": rpm, "diameter_mm": d, "dissipated_per_cycle_J": ei * 1e-4,
                         "stderr_per_cycle_J": si * 1e-4})
    rows.append({"rpm": 600.0, "diameter_mm": 9.0, "dissipated_per_cycle_J": None})
    opt = gp.design.sweep_optimum(rows, "rpm")
    assert [o["rpm"] for o in opt] == [200.0, 600.0]
    assert opt[0]["optimum_diameter_mm"] == 1.0 and opt[0]["tied_mm"] == [1.0]  # 1.0 / 0.141 = 7 s.e.
    assert opt[1]["optimum_diameter_mm"] == 2.0
    # 5.2 − 5.0 = 0.2 < 2·0.283; 5.2 − 4.95 = 0.25 < 2·0.200: both tie
    assert opt[1]["tied_mm"] == [1.0, 2.0, 3.0] and opt[1]["diameters_mm"] == [1.0, 2.0, 3.0]
    assert gp.design.sweep_optimum(rows, "rpm", z=0.5)[1]["tied_mm"] == [2.0]  # 0.25 > 0.5·0.200
    fig = gp.plot.plot_design_map({"rpm": rows})
    ax = fig.axes[0]
    best = [ln for ln in ax.lines if ln.get_label().startswith("best")][0]
    np.testing.assert_allclose(best.get_ydata(), [1.0, 2.0])
    with pytest.raises(ValueError, match="^z:"):
        gp.design.sweep_optimum(rows, z=0)
    with pytest.raises(ValueError, match="^rows:"):
        gp.design.sweep_optimum([{"diameter_mm": 1.0, "dissipated_per_cycle_J": 1.0}], "load_class")
