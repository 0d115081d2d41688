"""``run_cases`` / ``read_cases`` (a grid of simulate runs in a resumable JSON-lines file) and
``gearpd cases``."""

import json

import matplotlib
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax import simulation as _simulate
from gearpd_jax.cli import app as cli

matplotlib.use("Agg")

TINY = dict(diameter_mm=3.0, hole_depth_mm=10.0, duration=0.0005, settle=0.0005, excitation="sine")


def _no_simulate(*a, **k):
    raise AssertionError("simulate was called for a case already in the file")


def test_rows_are_written_resumed_and_match_simulate(tmp_path, monkeypatch):
    out = tmp_path / "rows.jsonl"
    cfgs = [gp.SimulationConfig(**TINY, seed=s) for s in (0, 1)]
    rows = gp.run_cases(cfgs, out=out, tags=["a", "b"], progress=False,
                        history=lambda c: c.seed == 0)
    assert [r["seed"] for r in rows] == [0, 1] and [r["tag"] for r in rows] == ["a", "b"]
    assert len(out.read_text().splitlines()) == 2
    # the row is simulate's summary of that config (an independent run of the same case)
    ref = gp.simulate(cfgs[1], progress=False).summary
    assert rows[1]["dissipated_J"]["total"] == pytest.approx(ref["dissipated_J"]["total"], rel=1e-12)
    assert rows[1]["collisions"] == ref["collisions"]
    assert gp.SimulationConfig.from_dict(rows[1]["config"]) == cfgs[1]
    # history kept only where asked; its cumulative total ends at the summary's total
    assert "history" not in rows[1]
    h = rows[0]["history"]
    total = np.add(np.add(h["dissip_normal"], h["dissip_tangential"]), h["dissip_rolling"])
    assert len(h["t"]) == len(total) > 1
    assert total[-1] == pytest.approx(rows[0]["dissipated_J"]["total"], rel=1e-9)
    gp.plot.plot_dissipation_history(rows[:1])  # draws from a row's history
    # rerun with the same file: nothing is simulated, the same rows come back
    monkeypatch.setattr(_simulate, "simulate", _no_simulate)
    again = gp.run_cases(cfgs, out=out, progress=False)
    assert again == json.loads(json.dumps(rows))
    assert gp.read_cases(str(tmp_path / "*.jsonl")) == again


def test_unplaceable_packing_is_skipped_recorded_and_not_retried(tmp_path, monkeypatch):
    out = tmp_path / "rows.jsonl"
    # ψ 0.6 of 8 mm spheres in the 15 × 30 mm hole asks for 7; at most 6 fit (docs/design.md)
    bad = gp.SimulationConfig(**{**TINY, "diameter_mm": 8.0, "hole_depth_mm": 30.0})
    msgs = []
    assert gp.run_cases([bad], out=out, progress=False, log=msgs.append) == []
    assert any("skipped" in m and "8 mm" in m for m in msgs)
    line = json.loads(out.read_text())
    assert line["skipped"].startswith("fill:")
    monkeypatch.setattr(_simulate, "simulate", _no_simulate)
    assert gp.run_cases([bad], out=out, progress=False) == [] and gp.read_cases(out) == []


def test_interrupted_last_line_is_ignored_and_that_case_reruns(tmp_path):
    out = tmp_path / "rows.jsonl"
    cfg = gp.SimulationConfig(**TINY)
    out.write_text('{"config": {"diameter_mm": 3.0, "fi')  # a write cut off by a kill
    rows = gp.run_cases([cfg], out=out, progress=False)
    assert len(rows) == 1 and len(gp.read_cases(out)) == 1


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="configs"):
        gp.run_cases([dict(TINY)], progress=False)
    with pytest.raises(ValueError, match="tags"):
        gp.run_cases([gp.SimulationConfig(**TINY)], tags=["a", "b"], progress=False)


def _cases(*args):
    return cli.main(["cases", *args])


def test_cli_grid_rows_and_figure(tmp_path, capsys):
    out, png = tmp_path / "de.jsonl", tmp_path / "de.png"
    rc = _cases("--diameters-mm", "3", "--rpm", "600,1200", "--seeds", "1", "--excitation", "sine",
                "--hole-depth-mm", "10", "--settle", "0.0005", "--periods", "0.5", "--carrier",
                "--out", str(out), "--plot", str(png), "--no-progress")
    assert rc == 0
    rows = gp.read_cases(out)
    assert sorted(r["rpm"] for r in rows) == [600.0, 1200.0]
    for r in rows:  # --periods: half a mesh period of a 24-tooth gear at each speed
        assert r["config"]["duration"] == pytest.approx(0.5 * 60 / (24 * r["rpm"]))
        assert r["config"]["carrier"] and np.isfinite(r["carrier"]["De"])
    assert png.stat().st_size > 0
    table = capsys.readouterr().out
    assert "De (%)" in table and len(table.strip().splitlines()) == 3


@pytest.mark.parametrize("args, flag", [
    (["--diameters-mm", "0"], "--diameters-mm"),
    (["--rpm", "x"], "--rpm"),
    (["--load-classes", "8"], "--load-classes"),
    (["--seed-list", "-1"], "--seed-list"),
    (["--periods", "0"], "--periods"),
    (["--fill", "1.5"], "--fill"),
    (["--plot", "f.txt"], "--plot"),
    (["--plot", "f.png", "--figure", "history"], "--figure"),
])
def test_cli_bad_input_is_refused_before_running(args, flag, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(_simulate, "simulate", _no_simulate)
    monkeypatch.chdir(tmp_path)
    assert _cases("--out", str(tmp_path / "x.jsonl"), *args) == 2
    err = capsys.readouterr().err
    assert err.startswith("gearpd: error:") and flag in err
    assert not (tmp_path / "x.jsonl").exists()


def test_default_figure_draws_one_curve_per_speed():
    from gearpd_jax.cli.cases import _figure

    rows = [{"diameter_mm": d, "rpm": n, "load_class": 4, "seed": s,
             "dissipated_J": {"total": d * n * (1 + 0.01 * s)}}
            for d in (3.0, 4.0) for n in (600.0, 900.0) for s in (0, 1)]
    ax = _figure("auto", rows, carrier=False).axes[0]
    labels = sorted(c.get_label() for c in ax.containers)
    assert labels == ["600 rpm", "900 rpm"]  # never one curve averaged over the speeds
    y = {c.get_label(): c.lines[0].get_ydata() for c in ax.containers}
    assert y["600 rpm"][0] == pytest.approx(3 * 600 * 1.005)
    ax = _figure("speed", rows, carrier=False).axes[0]
    assert sorted(c.get_label() for c in ax.containers) == ["3 mm", "4 mm"]


def test_target_stderr_adds_seeds_until_met(tmp_path, monkeypatch):
    import types

    # a bistable bed: every third packing rattles (200 µJ per cycle), the others settle (100 µJ):
    # a relative s.d. of about 0.35, so about 13 seeds meet 10 %
    def fake(cfg, **kw):
        v = (200e-6 if cfg.seed % 3 == 0 else 100e-6) * (1 + 0.01 * cfg.seed)
        if cfg.diameter_mm == 4.0:  # a quiet bed: every packing alike
            v = 50e-6 * (1 + 1e-3 * cfg.seed)
        return types.SimpleNamespace(summary={"seed": cfg.seed, "diameter_mm": cfg.diameter_mm,
                                              "dissipated_per_cycle_J": v,
                                              "dissipated_J": {"total": v}})

    monkeypatch.setattr(_simulate, "simulate", fake)
    out = tmp_path / "rows.jsonl"
    cfgs = [gp.SimulationConfig(**dict(TINY, diameter_mm=d), seed=s) for d in (3.0, 4.0)
            for s in range(4)]
    msgs = []
    rows = gp.run_cases(cfgs, out=out, progress=False, log=msgs.append, target_stderr=0.1,
                        max_seeds=32)
    stats = {g["config"]["diameter_mm"]: g for g in gp.design.ensemble_stats(rows, 0.1)}
    quiet, bistable = stats[4.0], stats[3.0]
    assert quiet["n"] == 4 and quiet["converged"]  # met at once: no seed added
    assert bistable["converged"] and bistable["n"] > 4
    assert bistable["seeds"] == list(range(bistable["n"]))  # the next unused seeds
    v = np.array([r["dissipated_per_cycle_J"] for r in rows if r["diameter_mm"] == 3.0])
    assert v.std(ddof=1) / np.sqrt(v.size) / v.mean() <= 0.1  # the target, recomputed
    assert len(gp.read_cases(out)) == len(rows)
    # a tight target stops at max_seeds and says so
    msgs.clear()
    rows = gp.run_cases(cfgs[:4], out=tmp_path / "tight.jsonl", progress=False, log=msgs.append,
                        target_stderr=0.001, max_seeds=9)
    assert len(rows) == 9 and any("max_seeds 9 reached" in m for m in msgs)
    with pytest.raises(ValueError, match="^target_stderr:"):
        gp.run_cases(cfgs, progress=False, target_stderr=-1)


def test_target_stderr_pools_rows_written_before_a_field_existed(tmp_path, monkeypatch):
    import json
    import types

    # rows of an older run lack the fields added since; they read as the defaults (as resuming
    # reads them), so their seeds and the new ones make one ensemble
    ran = []

    def fake(cfg, **kw):
        ran.append(cfg.seed)
        v = (200e-6 if cfg.seed % 3 == 0 else 100e-6) * (1 + 0.01 * cfg.seed)
        return types.SimpleNamespace(summary={"seed": cfg.seed, "diameter_mm": cfg.diameter_mm,
                                              "dissipated_per_cycle_J": v,
                                              "dissipated_J": {"total": v}})

    monkeypatch.setattr(_simulate, "simulate", fake)
    out = tmp_path / "rows.jsonl"
    cfgs = [gp.SimulationConfig(**dict(TINY, diameter_mm=3.0), seed=s) for s in range(6)]
    gp.run_cases(cfgs, out=out, progress=False, log=lambda m: None)
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    for r in rows:  # as an older code wrote them
        del r["config"]["mix"], r["config"]["gear_holes"]
    out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    (g,) = gp.design.ensemble_stats(rows)
    assert g["n"] == 6 and "mix" in g["config"]
    ran.clear()
    rows = gp.run_cases(cfgs, out=out, progress=False, log=lambda m: None, target_stderr=0.1,
                        max_seeds=32)
    v = np.array([r["dissipated_per_cycle_J"] for r in rows])
    # the six stored seeds count: the new seeds follow them, as many as 1/√n scaling asks
    rel6 = v[:6].std(ddof=1) / np.sqrt(6) / v[:6].mean()
    assert ran and ran[0] == 6 and len(ran) >= int(np.ceil(6 * (rel6 / 0.1) ** 2)) - 6
    (g,) = gp.design.ensemble_stats(rows, 0.1)
    assert g["converged"] and g["seeds"] == list(range(g["n"])) and g["n"] == 6 + len(ran)
