"""The model-form study's summary (benchmarks/model_form.py): the ensemble statistics, the best and
tied diameters, De on the carrier, and the gear presets' hole acceleration."""

import importlib.util
import json
import math
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def model_form():
    spec = importlib.util.spec_from_file_location("model_form", ROOT / "benchmarks" / "model_form.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _row(level, d, seed, diss, de=None, start=None):
    carrier = None
    if de is not None:
        carrier = {"De": de, "steady": seed % 2 == 0}
        if start is not None:
            carrier["start"] = start
    return {"tag": level, "config": {"seed": seed, "diameter_mm": d, "carrier": de is not None},
            "rpm": 600.0, "load_class": 4, "diameter_mm": d, "n_particles": int(300 / d),
            "dissipated_per_cycle_J": diss, "steady": True, "settle_s": 0.1,
            "energy_balance_rel_error": 1e-4, "wall_time_s": 10.0, "carrier": carrier}


def test_best_and_tied(model_form):
    # 5 mm best; 4 mm 0.8 below, inside two combined s.e. (2·√(0.3² + 0.3²) = 0.85): tied; 3 mm
    # far below; 6 mm has one seed (no s.e.) and is counted as tied
    stats = {3.0: (5.0, 0.1), 4.0: (9.2, 0.3), 5.0: (10.0, 0.3), 6.0: (1.0, math.nan)}
    best, tied = model_form.best_and_tied(stats)
    assert best == 5.0
    assert tied == [4.0, 5.0, 6.0]
    best, tied = model_form.best_and_tied({4.0: (9.0, 0.3), 5.0: (10.0, 0.3)})
    assert tied == [5.0]  # 1.0 > 2·hypot(0.3, 0.3) = 0.85


def test_summary_statistics_and_de(model_form, tmp_path, monkeypatch):
    monkeypatch.setattr(model_form, "hole_acceleration", lambda *a, **k: {})
    rng = np.random.default_rng(0)
    diss = {d: rng.uniform(1e-6, 2e-6, 4) for d in (3.0, 4.0)}
    de = {d: rng.uniform(-20.0, 0.3, 4) for d in (3.0, 4.0)}  # fractions, as rows hold De
    with open(tmp_path / "rows_carrier=on.jsonl", "w") as fh:
        for d in (3.0, 4.0):
            for s in range(4):
                # seed 0 recorded without a start: such rows predate the option, from rest
                start = None if s == 0 else "periodic"
                fh.write(json.dumps(_row("carrier=on", d, s, diss[d][s], de[d][s], start)) + "\n")
    with open(tmp_path / "rows_base.jsonl", "w") as fh:
        for s in range(2):
            fh.write(json.dumps(_row("base", 3.0, s, diss[3.0][s])) + "\n")
    res = model_form.summarize(str(tmp_path))
    by = {(s["level"], p["diameter_mm"]): p for s in res["summary"] for p in s["per_diameter"]}
    for d in (3.0, 4.0):
        p = by[("carrier=on", d)]
        assert p["seeds"] == 4
        assert p["dissipated_per_cycle_J"] == pytest.approx(diss[d].mean())
        assert p["stderr_per_cycle_J"] == pytest.approx(diss[d].std(ddof=1) / 2)
        assert p["De_percent"] == pytest.approx(100 * de[d].mean())
        assert p["De_stderr_percent"] == pytest.approx(100 * de[d].std(ddof=1) / 2)
        assert p["carrier_start"] == ["periodic", "rest"]
        assert p["carrier_steady_windows"] == 2
    assert "De_percent" not in by[("base", 3.0)]
    md = model_form.markdown(res)
    assert "De on the carrier" in md and "| carrier=on | 600 | periodic, rest |" in md


def test_hole_acceleration_matches_the_table(model_form):
    """The interpolated R_h α(t) has the rms of the gear model's own samples of α."""
    import jax.numpy as jnp

    import gearpd_jax as gp
    from gearpd_jax.simulation import make_excitation

    h = model_form.hole_acceleration("xiao2016", 600.0, 4)
    exc = make_excitation(gp.SimulationConfig(gear_preset="xiao2016", rpm=600.0, load_class=4), 0.31)
    dt = float(jnp.asarray(exc.dt))
    alpha = np.asarray(exc.alpha)[int(round(0.1 / dt)):int(round(0.3 / dt))]
    a = 0.03 * (alpha - alpha.mean())
    assert h["rms_m_s2"] == pytest.approx(float(np.sqrt(np.mean(a * a))), rel=0.02)
    omega = 600.0 * 2 * np.pi / 60
    assert h["gamma_rms_equivalent"] == pytest.approx(math.sqrt(2) * h["rms_m_s2"] / (omega**2 * 0.03))
    assert h["mesh_hz"] == 240.0 and h["dominant_hz"] > h["mesh_hz"]
