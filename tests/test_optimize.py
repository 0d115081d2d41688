"""The design search loop, the brute-force comparison, the sweep's resume, and the CLIs' input
errors. The optimiser is tested on an objective with a known maximum (the estimator is
replaced by an exact one); the sweep's resume with a counting stand-in for the evaluation."""

import csv
import json
import math

import pytest

import gearpd_jax.design.sweeps as sweep_mod
import optimize._search as search_mod
from gearpd_jax.cli import design as _cli_design
from gearpd_jax.design.estimators import GradientEstimate
from gearpd_jax.design.objective import DesignSpec, Evaluation
from optimize._cli import main as optimize_main

D_STAR, F_STAR = 4.3, 0.55


def _f(d, f):
    return 1e-3 * math.exp(-((d - D_STAR) / 2.0) ** 2 - ((f - F_STAR) / 0.3) ** 2)


def _fake_estimate(name, spec, x, vary, **_):
    d, f = x[0], x[1]
    g = {"diameter": _f(d, f) * (-2 * (d - D_STAR) / 4.0), "fill": _f(d, f) * (-2 * (f - F_STAR) / 0.09)}
    import numpy as np

    return GradientEstimate(_f(d, f), np.array([g[v] for v in vary]), np.full(len(vary), 1e-9), 3.0,
                            name, tuple(vary))


def _fake_eval(spec, d, f, e, mu=None, prep=None):
    return Evaluation((d, f, e), _f(d, f), 1e-7, _f(d, f) * 5, [_f(d, f) * 5], 10.0, 11)


def test_search_reaches_known_optimum_multistart_and_logs(monkeypatch, tmp_path):
    monkeypatch.setattr(search_mod, "estimate_gradient", _fake_estimate)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval)
    log = tmp_path / "it.jsonl"
    res = search_mod.search(DesignSpec(excitation="sine"), {"diameter": 2.0, "fill": 0.8, "restitution": 0.7},
                            ("diameter", "fill"), steps=150, starts=2, learning_rate=0.2,
                            log_file=str(log), progress=False, transform="logistic")
    assert res.design["diameter"] == pytest.approx(D_STAR, abs=0.1)
    assert res.design["fill"] == pytest.approx(F_STAR, abs=0.03)
    assert res.converged
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(rows) == res.iterations and {r["start"] for r in rows} == {0, 1}
    assert {"objective", "gradient", "design", "stderr"} <= set(rows[0])
    assert res.cost == pytest.approx(3.0 * res.iterations + 1.0)
    bf = search_mod.bruteforce(DesignSpec(excitation="sine"), {"fill": F_STAR, "restitution": 0.7},
                               [1, 2, 3, 4, 5, 6, 7, 8, 9], progress=False)
    assert bf["optimum_diameter_mm"] == 4.0 and bf["cost_simulation_equivalents"] == 9.0
    assert abs(res.design["diameter"] - bf["optimum_diameter_mm"]) <= 0.5


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_appends_rows_and_resumes_without_recomputing(monkeypatch, tmp_path):
    calls = []

    def fake(spec, d, f, e):
        if len(calls) == 3 and not getattr(fake, "resumed", False):
            raise KeyboardInterrupt  # interrupted after three finished cases
        calls.append((spec.rpm, d))
        return Evaluation((d, f, e), spec.rpm * d * 1e-6, 1e-8, spec.rpm * d * 1e-5, [0.0], 7.5, 8)

    monkeypatch.setattr(sweep_mod, "evaluate_design", fake)
    out = tmp_path / "s.csv"
    with pytest.raises(KeyboardInterrupt):
        sweep_mod.sweep(str(out), [200, 400], [3, 4, 5], progress=False, log=lambda m: None,
                        batch=False)
    rows = _rows(out)
    assert len(rows) == 3
    fake.resumed = True
    new = sweep_mod.sweep(str(out), [200, 400], [3, 4, 5], progress=False, log=lambda m: None,
                          batch=False)
    assert len(new) == 3 and len(calls) == 6 and len(set(calls)) == 6
    rows = _rows(out)
    assert len(rows) == 6
    assert {(float(r["rpm"]), float(r["diameter_mm"])) for r in rows} == {
        (r, d) for r in (200.0, 400.0) for d in (3.0, 4.0, 5.0)}
    for col in ("rpm", "diameter_mm", "fill", "load_class", "dissipated_J", "dissipated_per_cycle_J",
                "n_particles"):
        assert col in rows[0]
    again = sweep_mod.sweep(str(out), [200, 400], [3, 4, 5], progress=False, log=lambda m: None,
                            batch=False)
    assert again == [] and len(calls) == 6


def test_sweep_rows_carry_the_law_and_fill_basis(monkeypatch, tmp_path):
    """Rows say which law and basis they ran; a file written before those columns resumes as
    hertz / bulk and refuses rows of another law; another law in a new file is its own case."""
    calls = []

    def fake(spec, d, f, e):
        calls.append((spec.config.get("law", "hertz"), d))
        return Evaluation((d, f, e), d * 1e-6, 1e-8, d * 1e-5, [0.0], 7.5, 8)

    monkeypatch.setattr(sweep_mod, "evaluate_design", fake)
    quiet = dict(progress=False, log=lambda m: None, batch=False)
    out = tmp_path / "s.csv"
    sweep_mod.sweep(str(out), [600], [4], config={"law": "table4"}, **quiet)
    sweep_mod.sweep(str(out), [600], [4], **quiet)
    assert calls == [("table4", 4), ("hertz", 4)]
    assert [(r["law"], r["fill_basis"]) for r in _rows(out)] == [("table4", "bulk"), ("hertz", "bulk")]
    sweep_mod.sweep(str(out), [600], [4], config={"law": "table4"}, **quiet)
    assert len(calls) == 2  # resumed
    # a file without the columns: its rows are hertz / bulk
    old = tmp_path / "old.csv"
    rows = _rows(out)
    keep = [c for c in sweep_mod.COLUMNS if c not in ("law", "fill_basis", "gear_preset")]
    with open(old, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keep, extrasaction="ignore")
        w.writeheader()
        w.writerow(rows[1])
    assert sweep_mod.sweep(str(old), [600], [4], **quiet) == [] and len(calls) == 2
    with pytest.raises(ValueError, match="^out_path: .* has no 'law' column"):
        sweep_mod.sweep(str(old), [600], [4], config={"law": "table4"}, **quiet)
    # the gear preset is a model column too: another preset is its own case
    sweep_mod.sweep(str(out), [600], [4], config={"gear_preset": "xiao2016"}, **quiet)
    assert len(calls) == 3 and _rows(out)[-1]["gear_preset"] == "xiao2016"
    assert [r["gear_preset"] for r in _rows(out)] == ["physical", "physical", "xiao2016"]


def test_bad_input_names_the_argument(tmp_path):
    with pytest.raises(ValueError, match="^rpm:"):
        sweep_mod.sweep(str(tmp_path / "x.csv"), [-5], [3], progress=False)
    with pytest.raises(ValueError, match="^diameters_mm:"):
        sweep_mod.sweep(str(tmp_path / "x.csv"), [600], [12], progress=False)
    import argparse

    p = argparse.ArgumentParser()
    _cli_design.add_subparsers(p.add_subparsers(dest="command"))
    args = p.parse_args(["sweep", "--rpm", "200:100:50", "--out", str(tmp_path / "y.csv")])
    with pytest.raises(ValueError, match="^--rpm:"):
        args.func(args)
    args = p.parse_args(["sweep", "--diameters-mm", "1:20:1", "--out", str(tmp_path / "y.csv")])
    with pytest.raises(ValueError, match="^--diameters-mm:"):
        args.func(args)
    assert optimize_main(["--vary", "colour", "--no-progress"]) == 2
    assert optimize_main(["--diameter-mm", "12", "--no-progress"]) == 2


def _fake_eval_3d(spec, d, f, e, mu=None, prep=None):
    v = _f(d, f) * (1.0 + e)
    return Evaluation((d, f, e), v, 1e-7, v * 5, [v * 5], 10.0, 11)


def test_bruteforce_3d_grid_optimum_and_comparison(monkeypatch, tmp_path, capsys):
    import argparse

    from optimize._cli import add_arguments, run

    monkeypatch.setattr(search_mod, "estimate_gradient", _fake_estimate)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval_3d)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--compare-bruteforce",
            "--vary", "diameter,fill", "--steps", "3", "--grid-mm", "3:5:2"]
    argv = base + ["--grid-fill", "0.5:0.6:0.1", "--grid-restitution", "0.7", "--json",
                   "--out", str(tmp_path)]
    assert optimize_main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert json.loads((tmp_path / "result.json").read_text()) == out
    bf = out["bruteforce"]
    assert len(bf["grid"]) == 4 and bf["cost_simulation_equivalents"] == 4.0
    assert {(r["diameter_mm"], r["fill"], r["restitution"]) for r in bf["grid"]} == {
        (d, f, 0.7) for d in (3.0, 5.0) for f in (0.5, 0.6)}
    top = max(bf["grid"], key=lambda r: r["dissipated_per_cycle_J"])
    assert bf["optimum"] == {k: top[k] for k in ("diameter_mm", "fill", "restitution", "value",
                                                 "stderr", "dissipated_per_cycle_J",
                                                 "stderr_per_cycle_J", "added_mass_g")}
    # the fake evaluation's count of steel spheres of the optimum's diameter, one hole
    assert top["added_mass_g"] == pytest.approx(
        1e3 * top["n_particles"] * 7850.0 * math.pi * (top["diameter_mm"] * 1e-3) ** 3 / 6)
    assert bf["optimum_value"] == top["value"] == top["dissipated_per_cycle_J"]
    values = [r["dissipated_per_cycle_J"] for r in bf["grid"]]
    assert bf["optimum"]["dissipated_per_cycle_J"] == max(values) and len(set(values)) == 4
    assert bf["optimum_diameter_mm"] == top["diameter_mm"] and bf["optimum_fill"] == top["fill"]
    assert len(bf["curve"]) == 2 and {r["fill"] for r in bf["curve"]} == {top["fill"]}
    c = out["comparison"]
    assert c["search_over_grid_best"] == pytest.approx(
        out["optimum"]["dissipated_per_cycle_J"] / bf["optimum"]["dissipated_per_cycle_J"])
    assert c["cost_ratio"] == pytest.approx(out["cost_simulation_equivalents"] / 4.0)
    # Without a fill / restitution grid the 1-D output keeps its keys.
    bf1 = search_mod.bruteforce(DesignSpec(excitation="sine"), {"fill": 0.6, "restitution": 0.7},
                                [3, 5], progress=False)
    assert set(bf1) == {"optimum_diameter_mm", "optimum_fill", "optimum_dissipated_per_cycle_J",
                        "optimum_value", "cost_simulation_equivalents", "curve",
                        "tied_with_optimum"}
    assert set(bf1["curve"][0]) == {"diameter_mm", "fill", "dissipated_per_cycle_J",
                                    "stderr_per_cycle_J", "value", "stderr", "n_particles",
                                    "status", "settle_s", "steady", "wall_s"}
    # Bad grids name their option (checked before the search runs).
    p = argparse.ArgumentParser()
    add_arguments(p)
    for opt, bad in (("--grid-fill", "0.1:0.5:0.2"), ("--grid-restitution", "0.9:0.4:0.1"),
                     ("--grid-mm", "0.5:9:1")):
        with pytest.raises(ValueError, match=f"^{opt}:"):
            run(p.parse_args(base + [opt, bad]))
    assert optimize_main(base + ["--grid-fill", "0.1:0.5:0.2"]) == 2
    assert "--grid-fill" in capsys.readouterr().err


def test_tied_with_lists_the_points_within_two_combined_standard_errors():
    rows = [{"diameter_mm": d, "fill": 0.6, "dissipated_per_cycle_J": v, "stderr_per_cycle_J": se}
            for d, v, se in ((3, 6.03, 0.03), (4, 6.48, 0.11), (6, 6.49, 0.12), (7, 7.25, 0.63),
                             (8, 4.95, 0.03), (9, 1.0, None))]
    top = rows[3]
    tied = search_mod.tied_with(top, rows)
    # 3 mm: 1.22 / hypot(0.63, 0.03) = 1.93 s.e. (tied); 8 mm: 2.30 / 0.631 = 3.6 (resolved);
    # 9 mm has no s.e. (one seed): listed, its distance cannot be judged
    assert [r["diameter_mm"] for r in tied] == [3, 4, 6, 7, 9]
    assert search_mod.tied_with(top, rows, k=1.0) == [{"diameter_mm": d, "fill": 0.6}
                                                      for d in (7, 9)]


def _corner_f(d, f):  # maximum on the corner d = 1 mm (lower bound), ψ = 0.95 (upper bound)
    return 1e-3 * (1.0 + 0.05 * (9.0 - d) + 0.5 * f)


def _corner_estimate(name, spec, x, vary, **_):
    import numpy as np

    from gearpd_jax.design.objective import validate_design

    validate_design(*x)  # an iterate outside the bounds would be a bug
    g = {"diameter": -0.05e-3, "fill": 0.5e-3}
    return GradientEstimate(_corner_f(x[0], x[1]), np.array([g[v] for v in vary]),
                            np.full(len(vary), 1e-9), 5.0, name, tuple(vary),
                            ("central",) * len(vary), 1e-8)


def test_box_transform_reaches_a_corner_inside_the_bounds(monkeypatch, tmp_path):
    """Box coordinates with projection: every iterate inside the bounds, the corner (1 mm, 0.95)
    reached exactly in 3 steps from mid-range, the start ends by the 'calm' rule (the projected
    step is 0), the repeated corner is not re-run (cached, cost 0), and the estimate's value SE is
    reported without an extra evaluation. The logistic coordinate is still far from the corner
    after the same budget (its dx/du vanishes at the bounds)."""
    monkeypatch.setattr(search_mod, "estimate_gradient", _corner_estimate)

    def no_eval(*a, **k):
        raise AssertionError("no extra evaluation: the estimate has its value's SE")

    monkeypatch.setattr(search_mod, "evaluate_design", no_eval)
    start = {"diameter": 5.0, "fill": 0.575, "restitution": 0.7}
    log = tmp_path / "it.jsonl"
    res = search_mod.search(DesignSpec(excitation="sine"), start, ("diameter", "fill"), steps=12,
                            starts=2, log_file=str(log), progress=False)
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    for r in rows:
        assert 1.0 <= r["design"]["diameter"] <= 9.0 and 0.2 <= r["design"]["fill"] <= 0.95
        assert r["transform"] == "box" and r["stencil"] == {"diameter": "central", "fill": "central"}
    first = [r for r in rows if r["start"] == 0]
    assert [round(r["design"]["diameter"], 3) for r in first[:4]] == [5.0, 3.4, 1.8, 1.0]
    assert res.design["diameter"] == 1.0 and res.design["fill"] == 0.95
    assert res.value == pytest.approx(_corner_f(1.0, 0.95)) and res.stderr == 1e-8
    assert res.converged and len(first) == 5  # 4 moves + one more at the pinned corner
    cached = [r for r in rows if r.get("cached")]
    assert cached and all(r["cost"] == 0.0 for r in cached)
    assert res.cost == pytest.approx(5.0 * sum(1 for r in rows if not r.get("cached")))
    assert res.iterations == len(rows)
    lg = search_mod.search(DesignSpec(excitation="sine"), start, ("diameter", "fill"), steps=12,
                           transform="logistic", progress=False)
    assert lg.design["diameter"] > 1.2 and lg.design["fill"] < 0.95 and lg.value < res.value
    with pytest.raises(ValueError, match="^transform:"):
        search_mod.search(DesignSpec(excitation="sine"), start, transform="tanh", progress=False)


def test_box_transform_finds_an_interior_optimum(monkeypatch):
    """The projection does not hurt an interior optimum (the analytic objective of the first
    test)."""
    monkeypatch.setattr(search_mod, "estimate_gradient", _fake_estimate)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval)
    res = search_mod.search(DesignSpec(excitation="sine"), {"diameter": 2.0, "fill": 0.8, "restitution": 0.7},
                            ("diameter", "fill"), steps=150, learning_rate=0.05, progress=False)
    assert res.design["diameter"] == pytest.approx(D_STAR, abs=0.15)
    assert res.design["fill"] == pytest.approx(F_STAR, abs=0.03)


def test_cli_transform_and_learning_rate_options(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(search_mod, "estimate_gradient", _corner_estimate)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--vary", "diameter,fill",
            "--json"]
    assert optimize_main(base + ["--steps", "6"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["transform"] == "box" and out["learning_rate"] == 0.2 and out["starts"] == 1
    assert out["optimum"]["diameter_mm"] == 1.0 and out["optimum"]["fill"] == 0.95
    assert optimize_main(base + ["--transform", "logistic", "--learning-rate", "0.5", "--steps", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["transform"] == "logistic" and out["learning_rate"] == 0.5
    assert optimize_main(base + ["--learning-rate", "-1"]) == 2
    assert "--learning-rate" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        optimize_main(base + ["--transform", "tanh"])


# a one-step CLI search on the sine shaker, its designs evaluated by _fake_eval
_SPY_BASE = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--vary", "diameter", "--json",
             "--steps", "1"]


def _spy_estimator(monkeypatch) -> list:
    """Replace the search's estimator by one that records its options (returned list) and
    asserts it gets the CLI's one-point dissipation problem."""
    seen = []

    def spy(name, spec, x, vary, problem=None, **opts):
        assert problem is not None and problem.plain
        seen.append(opts)
        return _corner_estimate(name, spec, x, vary)

    monkeypatch.setattr(search_mod, "estimate_gradient", spy)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval)
    return seen


def test_cli_step_rel_reaches_the_estimator_and_is_checked(monkeypatch, capsys):
    seen = _spy_estimator(monkeypatch)
    base = _SPY_BASE
    assert optimize_main(base) == 0
    assert json.loads(capsys.readouterr().out)["step_rel"] == 0.05 and seen[-1] == {}
    assert optimize_main(base + ["--step-rel", "0.1"]) == 0
    assert json.loads(capsys.readouterr().out)["step_rel"] == 0.1 and seen[-1] == {"h_rel": 0.1}
    assert optimize_main(base + ["--step-rel", "0.02", "--estimator", "spsa"]) == 0
    assert seen[-1] == {"c_rel": 0.02}
    capsys.readouterr()
    for bad in (["--step-rel", "0"], ["--step-rel", "0.7"], ["--step-rel", "0.1", "--estimator", "windowed"]):
        n = len(seen)
        assert optimize_main(base + bad) == 2
        assert "--step-rel" in capsys.readouterr().err and len(seen) == n  # refused before any run


def test_cli_estimator_options_reach_the_search(monkeypatch, capsys):
    """The windowed and spsa estimators' own options reach every estimate of the search, and
    an option of another estimator is refused before the search starts."""
    seen = _spy_estimator(monkeypatch)
    base = _SPY_BASE
    assert optimize_main(base + ["--estimator", "windowed", "--window-start", "transported",
                                 "--windows", "2"]) == 0
    assert seen[-1] == {"start": "transported", "windows": 2}
    assert optimize_main(base + ["--estimator", "spsa", "--directions", "8"]) == 0
    assert seen[-1] == {"directions": 8}
    capsys.readouterr()
    n = len(seen)
    assert optimize_main(base + ["--window-start", "transported"]) == 2  # fd
    assert "--window-start" in capsys.readouterr().err and len(seen) == n


def test_box_step_that_just_reaches_a_bound_lands_on_it(monkeypatch):
    """From 20 % of the range a first Adam step of 0.2 ends ~1e-8 short of the bound (Adam's
    eps); the projection puts it on the bound, so the corner design is the cached one."""
    def steep(*a, **k):  # |dJ/dz| ~ 1e-3 per unit range, as the full-size 2.6 mm gradient
        est = _corner_estimate(*a, **k)
        return est._replace(grad=est.grad * 20)

    monkeypatch.setattr(search_mod, "estimate_gradient", steep)
    res = search_mod.search(DesignSpec(excitation="sine"), {"diameter": 2.6, "fill": 0.6, "restitution": 0.7},
                            ("diameter",), steps=4, progress=False)
    ds = [r["design"]["diameter"] for r in res.log]
    assert ds[0] == pytest.approx(2.6) and ds[1] == 1.0


def test_plot_options_write_the_figures_and_check_their_input(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(search_mod, "estimate_gradient", _fake_estimate)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval_3d)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--vary", "diameter",
            "--steps", "2", "--grid-mm", "3:5:1", "--json"]
    png = tmp_path / "search.png"
    assert optimize_main(base + ["--compare-bruteforce", "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000
    capsys.readouterr()
    for bad, why in ((["--plot", str(tmp_path / "a.png")], "--compare-bruteforce"),
                     (["--compare-bruteforce", "--plot", str(tmp_path / "a.txt")], ".png"),
                     (["--compare-bruteforce", "--plot", str(tmp_path / "no" / "a.png")], "does not exist")):
        assert optimize_main(base + bad) == 2
        err = capsys.readouterr().err
        assert "--plot" in err and why in err
    # gearpd sweep --plot: the CSV's rows of the load class, one curve per speed
    import argparse

    def fake(spec, d, f, e):
        return Evaluation((d, f, e), spec.rpm * d * 1e-6, 1e-8, spec.rpm * d * 1e-5, [0.0], 7.5, 8)

    monkeypatch.setattr(sweep_mod, "evaluate_design", fake)
    p = argparse.ArgumentParser()
    _cli_design.add_subparsers(p.add_subparsers(dest="command"))
    out, fig = tmp_path / "s.csv", tmp_path / "sweep.png"
    args = p.parse_args(["sweep", "--rpm", "200,400", "--diameters-mm", "3,4", "--out", str(out),
                         "--no-progress", "--no-batch", "--plot", str(fig)])
    assert args.func(args) == 0 and fig.stat().st_size > 10_000
    args = p.parse_args(["sweep", "--out", str(out), "--plot", str(tmp_path / "s.jpg")])
    with pytest.raises(ValueError, match="^--plot:"):
        args.func(args)


def _noisy_eval(spec, d, f, e, mu=None, prep=None):
    """An ensemble whose relative s.e. is 0.4/√n at 3 mm (16 seeds meet 10 %), 1e-3 at 4 mm."""
    n = len(spec.seeds)
    mean = spec.rpm * d * 1e-6
    rel = 0.4 / math.sqrt(n) if d == 3 else 1e-3
    return Evaluation((d, f, e), mean, rel * mean, mean * 5, [mean * 5] * n, 7.5, 8)


def test_sweep_target_stderr_reruns_noisy_cases_with_more_seeds(monkeypatch, tmp_path):
    monkeypatch.setattr(sweep_mod, "evaluate_design", _noisy_eval)
    out = tmp_path / "s.csv"
    msgs = []
    sweep_mod.sweep(str(out), [600], [3, 4], seeds=4, progress=False, log=msgs.append,
                    batch=False, target_stderr=0.1, max_seeds=32)
    rows = _rows(out)
    seeds = sorted((float(r["diameter_mm"]), int(r["seeds"])) for r in rows)
    assert seeds == [(3.0, 4), (3.0, 16), (4.0, 4)]  # 0.4/√4 = 20 % → 4·(0.2/0.1)² = 16 seeds
    final = sweep_mod.final_rows(gp_read(out))
    assert sorted((r["diameter_mm"], r["seeds"]) for r in final) == [(3.0, 16.0), (4.0, 4.0)]
    for r in final:
        assert r["stderr_per_cycle_J"] <= 0.1 * r["dissipated_per_cycle_J"] * (1 + 1e-12)
    assert any("re-running with 16 seeds" in m for m in msgs)
    # a cap below what the target needs stops there
    out2 = tmp_path / "capped.csv"
    sweep_mod.sweep(str(out2), [600], [3], seeds=4, progress=False, log=msgs.append, batch=False,
                    target_stderr=0.01, max_seeds=8)
    assert sorted(int(r["seeds"]) for r in _rows(out2)) == [4, 8]
    with pytest.raises(ValueError, match="^max_seeds"):
        sweep_mod.sweep(str(out2), [600], [3], seeds=4, progress=False, target_stderr=0.1,
                        max_seeds=2)


def gp_read(path):
    from gearpd_jax.design import read_sweep_csv

    return read_sweep_csv(str(path))


def test_evaluate_to_target_grows_the_ensemble(monkeypatch):
    import gearpd_jax.design.objective as design

    monkeypatch.setattr(design, "evaluate_design", _noisy_eval)
    spec = DesignSpec(rpm=600, seeds=(0, 1, 2, 3))
    ev = design.evaluate_to_target(spec, 3, 0.6, 0.7, target_stderr=0.1, max_seeds=32)
    assert len(ev.per_seed_J) == 16 and ev.stderr_per_cycle_J <= 0.1 * ev.dissipated_per_cycle_J
    ev = design.evaluate_to_target(spec, 4, 0.6, 0.7, target_stderr=0.1)
    assert len(ev.per_seed_J) == 4  # met at once
    ev = design.evaluate_to_target(spec, 3, 0.6, 0.7, target_stderr=0.01, max_seeds=10)
    assert len(ev.per_seed_J) == 10


def _capped_estimate(name, spec, x, vary, **_):
    """Dissipation rising with d, and every design above 7 mm capped (ψ 0.6 does not pack)."""
    import numpy as np

    d = x[0]
    return GradientEstimate(1e-4 * d, np.array([1e-4]), np.array([1e-9]), 3.0, name, tuple(vary),
                            ("central",), 1e-9, capped=d > 7.0)


def test_search_rejects_capped_iterates_and_closes_in_on_the_cap(monkeypatch):
    monkeypatch.setattr(search_mod, "estimate_gradient", _capped_estimate)
    spec = DesignSpec(excitation="sine")
    res = search_mod.search(spec, {"diameter": 5.0, "fill": 0.6, "restitution": 0.7},
                            steps=20, progress=False)
    rows = [r for r in res.log if "objective" in r]
    rejected = [r for r in rows if r.get("status", "").startswith("capped: rejected")]
    assert rejected and all(r["design"]["diameter"] > 7.0 for r in rejected)
    assert all(r["design"]["diameter"] <= 7.0 for r in rows if r not in rejected)
    # the reported optimum packs and sits just below the cap (halved steps close in on it)
    assert 6.8 < res.design["diameter"] <= 7.0 and res.converged
    capped_start = search_mod.search(spec, {"diameter": 8.0, "fill": 0.6, "restitution": 0.7},
                                     steps=5, progress=False, starts=2)
    assert capped_start.log[0]["status"].startswith("stopped: the start asks for more spheres")
    assert capped_start.design["diameter"] <= 7.0  # the second start (mid-range) packs


def test_bruteforce_optimum_is_the_best_point_that_packs(monkeypatch):
    """As the search rejects capped iterates, the grid's optimum skips capped points; the best
    capped point is reported beside it."""
    def capped_eval(spec, d, f, e, mu=None, prep=None):
        v = _f(d, f) * (10.0 if d >= 7 else 1.0)  # the capped 7 mm point would win
        return Evaluation((d, f, e), v, 1e-7, v * 5, [v * 5], 10.0, 11, capped=d >= 7)

    monkeypatch.setattr(search_mod, "evaluate_design", capped_eval)
    bf = search_mod.bruteforce(DesignSpec(excitation="sine"), {"fill": F_STAR, "restitution": 0.7},
                               [3, 4, 5, 7], progress=False)
    assert bf["optimum_diameter_mm"] == 4.0
    assert bf["best_capped"]["diameter_mm"] == 7.0 and bf["best_capped"]["value"] > bf["optimum_value"]
    assert [r["status"] for r in bf["curve"]] == ["ok", "ok", "ok", "capped"]
    assert all(t["diameter_mm"] != 7.0 for t in bf["tied_with_optimum"])


def test_an_optimum_that_is_not_steady_is_flagged_on_stderr(capsys):
    from optimize._cli import print_result

    pts = [{"rpm": 400.0, "load_class": 4, "value": -5.0, "stderr": 0.5, "steady": False},
           {"rpm": 800.0, "load_class": 4, "value": -4.0, "stderr": 0.5, "steady": True}]
    out = {"optimum": {"diameter_mm": 5.0, "fill": 0.3, "restitution": 0.7, "value": -4.5,
                       "stderr": 0.3, "points": pts},
           "objective": {"name": "damping-effect", "unit": "1", "sense": "max"},
           "aggregate": "mean", "operating_points": [[400.0, 4], [800.0, 4]],
           "cost_simulation_equivalents": 3.0, "wall_s": {"search": 1.0}}
    print_result(out, as_json=True)
    err = capsys.readouterr().err
    assert "not stationary at 400 rpm, load class 4" in err and "800 rpm" not in err
    pts[0]["steady"] = True
    print_result(out, as_json=True)
    assert "not stationary" not in capsys.readouterr().err


def test_cli_workers_reach_the_search_stencils(monkeypatch, capsys):
    """``--workers N`` runs fd / spsa stencils on the cluster: the search's estimator gets the
    connected client; an estimator that runs in one process is refused with it, naming the
    option, unless the cluster has the brute-force grid to run."""
    import contextlib

    from gearpd_jax import cluster

    seen, made = [], []

    @contextlib.contextmanager
    def fake_connect(workers=None, scheduler=None, **kw):
        made.append(workers)
        yield "the-client" if workers else None

    def spy(name, spec, x, vary, problem=None, **opts):
        seen.append(opts.get("client"))
        return _corner_estimate(name, spec, x, vary)

    monkeypatch.setattr(cluster, "connect", fake_connect)
    monkeypatch.setattr(search_mod, "estimate_gradient", spy)
    monkeypatch.setattr(search_mod, "evaluate_design", _fake_eval)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--vary", "diameter", "--json",
            "--steps", "1"]
    assert optimize_main(base + ["--workers", "2"]) == 0
    assert seen == ["the-client"] and made == [2]
    assert optimize_main(base) == 0 and seen[-1] is None
    capsys.readouterr()
    assert optimize_main(base + ["--workers", "2", "--estimator", "forward"]) == 2
    err = capsys.readouterr().err
    assert "--workers: the cluster runs the fd and spsa estimators' stencils" in err
    assert len(seen) == 2  # refused before any run



def _point_spy(monkeypatch, cost):
    """Replace the estimator by one that records (design point, varied names) and returns a
    flat estimate of 20 particles; the list of records."""
    import numpy as np

    seen = []

    def spy(name, spec, x, vary, **_):
        seen.append((tuple(x), tuple(vary)))
        return GradientEstimate(1e-3, np.zeros(len(vary)), np.full(len(vary), 1e-9), cost, name,
                                tuple(vary), value_stderr=1e-5, n_particles=20.0)

    monkeypatch.setattr(search_mod, "estimate_gradient", spy)
    return seen


def test_cli_density_and_hole_variables_reach_the_search(monkeypatch, capsys):
    """``--vary density,hole_diameter,pitch_radius``: the estimator sees the design point with
    the options' start values (friction, rolling friction and depth from the configuration in
    between), the result names them with the hole's ligaments; bad starts name the option."""
    seen = _point_spy(monkeypatch, 7.0)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--json", "--steps", "1",
            "--vary", "density,hole_diameter,pitch_radius", "--diameter-mm", "4"]
    assert optimize_main(base + ["--density", "11340", "--hole-diameter-mm", "16",
                                 "--hole-radius-mm", "31"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert seen[0] == ((4.0, 0.6, 0.7, 0.3, 0.0, 11340.0, 16.0, 30.0, 31.0),
                       ("density", "hole_diameter", "pitch_radius"))
    o = out["optimum"]
    assert (o["density"], o["hole_diameter_mm"], o["pitch_radius_mm"]) == (11340.0, 16.0, 31.0)
    assert o["ligaments_mm"]["bore"] == pytest.approx(31 - 8 - 10) and o["min_rim_mm"] == 4.5
    assert o["added_mass_g"] == pytest.approx(1e3 * 20.0 * 11340.0 * math.pi * 4e-3**3 / 6)
    for extra, flag in ((["--hole-diameter-mm", "24"], "--hole-diameter-mm"),  # 0.96 mm to the next hole
                        (["--min-rim-mm", "25"], "--min-rim-mm"),
                        (["--density", "100"], "--density"),
                        (["--compare-bruteforce"], "--compare-bruteforce")):
        assert optimize_main(base + extra) == 2, extra
        assert f"error: {flag}:" in capsys.readouterr().err, extra


def test_cli_target_stderr_evaluates_the_optimums_full_design_point(monkeypatch, capsys):
    """``--target-stderr``: the optimum's figure comes from :func:`evaluate_to_target` at the
    whole design point (density and hole entries included), and the result reports it."""
    from gearpd_jax.design import objective as D
    from gearpd_jax.design.objective import Evaluation

    _point_spy(monkeypatch, 7.0)
    calls = []

    def to_target(spec, *entries, target_stderr, max_seeds, **kw):
        calls.append((entries, kw, target_stderr, max_seeds))
        return Evaluation(entries, 2e-3, 1e-4, 0.0, [0.0] * 6, 20.0, 20)

    monkeypatch.setattr(D, "evaluate_to_target", to_target)
    argv = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--json", "--steps", "1",
            "--vary", "density", "--diameter-mm", "4", "--density", "11340",
            "--target-stderr", "0.05", "--max-seeds", "16"]
    assert optimize_main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    (entries, kw, target, max_seeds), = calls
    assert entries == (4.0, 0.6, 0.7, 0.3) and target == 0.05 and max_seeds == 16
    assert kw == {"rolling_friction": 0.0, "rest": (11340.0,)}
    o = out["optimum"]
    assert (o["dissipated_per_cycle_J"], o["seeds"], o["target_stderr"]) == (2e-3, 6, 0.05)


def test_cli_two_size_bed_reaches_the_search(monkeypatch, capsys):
    """``--diameter2-mm`` and ``--mix`` make a two-size design (fixed unless varied): the
    estimator sees the full design point; mix without the second diameter is refused."""
    seen = _point_spy(monkeypatch, 5.0)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--json", "--steps", "1",
            "--diameter-mm", "5"]
    assert optimize_main(base + ["--vary", "diameter2,mix", "--diameter2-mm", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert seen[0][0] == pytest.approx((5.0, 0.6, 0.7, 0.3, 0.0, 7850.0, 15.0, 30.0, 30.0, 3.0,
                                        0.5), rel=1e-12)  # the box coordinate's round trip
    assert seen[0][1] == ("diameter2", "mix")
    assert out["optimum"]["diameter2_mm"] == pytest.approx(3.0)
    assert out["optimum"]["mix"] == pytest.approx(0.5)
    assert optimize_main(base + ["--mix", "0.3", "--diameter2-mm", "2"]) == 0  # fixed, d varied
    assert seen[-1] == ((5.0, 0.6, 0.7, 0.3, 0.0, 7850.0, 15.0, 30.0, 30.0, 2.0, 0.3),
                        ("diameter",))
    capsys.readouterr()
    for extra, flag in ((["--mix", "0.3"], "--diameter2-mm"),
                        (["--diameter2-mm", "12"], "--diameter2-mm"),
                        (["--diameter2-mm", "3", "--compare-bruteforce"], "--compare-bruteforce")):
        assert optimize_main(base + extra) == 2, extra
        assert f"error: {flag}:" in capsys.readouterr().err, extra


def test_cli_gear_hole_counts_one_search_each(monkeypatch, capsys, tmp_path):
    """``--gear-holes 4,8 --holes all``: one search per count, each over every hole of a gear
    with that many holes; the best count's optimum is the result, every count's is listed."""
    seen = []

    def spy(name, spec, x, vary, **_):
        import numpy as np

        seen.append((spec.holes, spec.config.get("gear_holes")))
        value = 1e-3 * spec.holes  # the summed objective grows with the holes here
        return GradientEstimate(value, np.zeros(len(vary)), np.full(len(vary), 1e-9), 3.0, name,
                                tuple(vary), value_stderr=1e-5, n_particles=20.0)

    monkeypatch.setattr(search_mod, "estimate_gradient", spy)
    base = ["--excitation", "sine", "--seeds", "2", "--no-progress", "--json", "--steps", "1"]
    out_dir = tmp_path / "o"
    assert optimize_main(base + ["--gear-holes", "4,8", "--holes", "all", "--out",
                                 str(out_dir)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert seen == [(4, 4), (8, 8)]
    assert out["gear_holes"] == 8 and out["holes"] == 8
    assert [r["gear_holes"] for r in out["by_gear_holes"]] == [4, 8]
    assert [r["optimum"]["value"] for r in out["by_gear_holes"]] == [pytest.approx(4e-3),
                                                                      pytest.approx(8e-3)]
    assert out["cost_simulation_equivalents"] == 6.0
    assert json.loads((out_dir / "result.json").read_text())["gear_holes"] == 8
    assert (out_dir / "gear_holes_4" / "iterates.jsonl").exists()
    for extra, flag in ((["--gear-holes", "4,8"], "--gear-holes"),
                        (["--gear-holes", "4,x"], "--gear-holes"),
                        (["--holes", "3"], "--holes"),
                        (["--gear-holes", "6", "--holes", "8"], "--holes")):
        assert optimize_main(base + extra) == 2, extra
        assert f"error: {flag}:" in capsys.readouterr().err, extra
    # every count is checked before the first search: 13 holes of 15 mm at 30 mm overlap
    n_before = len(seen)
    assert optimize_main(base + ["--gear-holes", "4,13", "--holes", "all"]) == 2
    assert "error: --gear-holes: n_holes: 13 holes" in capsys.readouterr().err
    assert len(seen) == n_before
    assert optimize_main(base + ["--gear-holes", "4,40", "--holes", "all"]) == 2
    assert "error: --gear-holes:" in capsys.readouterr().err and len(seen) == n_before
    with pytest.raises(ValueError, match="^holes: 3 is neither 1"):
        DesignSpec(holes=3)


def test_python_m_optimize_runs_a_float64_search(tmp_path):
    """``python -m optimize`` sets JAX up as ``gearpd optimize`` does (float64): a one-step
    search on a small shaker case runs and reports a finite optimum."""
    import os
    import subprocess
    import sys

    toml = tmp_path / "model.toml"
    toml.write_text("hole_depth_mm = 10.0\nhole_diameter_mm = 10.0\nsine_accel = 1000.0\n")
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    cmd = [sys.executable, "-m", "optimize", "--excitation", "sine", "--config", str(toml),
           "--seeds", "2", "--settle", "1e-3", "--duration", "1e-3", "--diameter-mm", "4",
           "--vary", "restitution", "--steps", "1", "--no-progress", "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert math.isfinite(out["optimum"]["value"]) and out["optimum"]["value"] > 0
    assert out["cost_simulation_equivalents"] == 3.0
