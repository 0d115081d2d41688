"""The stationarity test (``_steady``) and the steady-state settle of ``simulate``."""

import dataclasses
import math

import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.steady import (
    MIN_CYCLES,
    cycle_time,
    per_cycle_series,
    stationarity,
)

# A fast damper case: 3 mm spheres in a 10 mm deep hole, shaken at 1 kHz (a 1 ms cycle).
FAST = dict(diameter_mm=3.0, hole_depth_mm=10.0, excitation="sine", sine_freq=1000.0,
            sine_accel=500.0)


def _rates(series, trials=400):
    return np.mean([bool(stationarity(s).steady) for s in series[:trials]])


def test_decaying_transients_are_rejected():
    rng = np.random.default_rng(0)
    for n in (8, 12, 24):
        k = np.arange(n)
        # the steady level plus a transient decaying 100-fold over the window, 20 % noise
        tr = [1e-6 * (1 + 100 * np.exp(-k * math.log(100) / n))
              * rng.lognormal(0, 0.2, n) for _ in range(400)]
        assert _rates(tr) == 0.0
        # a slow creep: 40 % down across the window, little noise (a bed locking into place)
        creep = [1e-6 * (1 - 0.4 * k / n) * rng.lognormal(0, 0.02, n) for _ in range(400)]
        assert _rates(creep) == 0.0


def test_stationary_noisy_series_are_accepted():
    rng = np.random.default_rng(1)
    for n, sigma in ((8, 0.3), (16, 0.6), (40, 1.0)):
        st = [1e-6 * rng.lognormal(0, sigma, n) for _ in range(400)]
        # measured: 83-92 % of uncorrelated series pass both tests at z = 2 (2 000 draws each)
        assert _rates(st) > 0.8
    # noise-free but for a gravity-like swing of ±5 % over a third of a revolution: steady
    k = np.arange(8)
    assert stationarity(1e-6 * (1 + 0.05 * np.sin(2 * np.pi * k / 24))).steady


def test_short_empty_and_bad_windows():
    assert stationarity(np.ones(MIN_CYCLES - 1)).steady is None
    assert stationarity([]).steady is None
    assert stationarity([1.0, 2.0, np.nan, 1.0, 1.0]).steady is False
    # zeros: the log scale has an offset; a mean that is not positive: the linear scale
    assert stationarity(np.zeros(6)).steady
    assert stationarity(np.array([0.0, 0.0, 1e-6, 2e-5, 1e-4, 1e-4, 1e-4, 1e-4])).steady is False
    assert stationarity(np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.0, -1.0, -2.0])).steady is False
    with pytest.raises(ValueError, match="z:"):
        stationarity(np.ones(8), z=0)
    with pytest.raises(ValueError, match="rtol:"):
        stationarity(np.ones(8), rtol=-1)


def test_per_cycle_series_of_a_known_cumulative_curve():
    # dissipation at a rate 2 + sin(2π t / T): per cycle 2T exactly; samples every T/50
    T = 4e-3
    t = np.arange(1, 501) * T / 50
    cum = 2 * t + T / (2 * np.pi) * (1 - np.cos(2 * np.pi * t / T))
    x = per_cycle_series(t, cum, 0.0, T)
    assert len(x) == 10
    np.testing.assert_allclose(x, 2 * T, rtol=1e-3)
    # a later start with its cumulative value; only whole cycles
    x2 = per_cycle_series(t[100:], cum[100:], t[99], T, e0=cum[99])
    assert len(x2) == 8
    with pytest.raises(ValueError, match="cycle:"):
        per_cycle_series(t, cum, 0.0, 0.0)


def test_cycle_time():
    assert cycle_time(600.0, "gear") == pytest.approx(60 / (24 * 600))
    assert cycle_time(600.0, "sine", 240.0) == pytest.approx(1 / 240)
    assert cycle_time(0.0, "none") > 0


def test_settle_auto_is_default_and_validated():
    cfg = gp.SimulationConfig()
    assert cfg.settle == "auto" and cfg.auto_settle and cfg.settle_horizon == cfg.settle_max
    for bad, name in ((dict(settle="long"), "settle"), (dict(settle=-1.0), "settle"),
                      (dict(settle_max=0.0), "settle_max"), (dict(settle_window=3), "settle_window"),
                      (dict(settle_window=4.5), "settle_window")):
        with pytest.raises(ValueError, match=f"^{name}:"):
            gp.SimulationConfig(**bad)


def test_a_settle_too_short_is_flagged_and_auto_settles_it():
    msgs = []
    short = gp.simulate(gp.SimulationConfig(**FAST, settle=0.0, duration=0.008), progress=False,
                        log=msgs.append).summary
    # from the loose packing the window holds the fall and the first impacts
    assert short["settle_mode"] == "fixed" and short["settle_s"] == 0.0
    assert short["steady"] is False and short["stationarity"]["cycles"] == 8
    assert any("not stationary" in m for m in msgs)
    # 16 cycles: over 8 the halves of a stationary window of this bed differ by more than the
    # test allows in one seed of four (halves of 4 cycles); over 16, in none of the four
    auto = gp.simulate(gp.SimulationConfig(**FAST, duration=0.016), progress=False).summary
    assert auto["settle_mode"] == "auto" and not auto["settle_capped"]
    assert auto["settle_check"]["steady"] and auto["settle_s"] >= 0.008
    assert auto["steady"] is True
    # the transient (fall, first impacts, collapse) dissipates twice the settled bed per cycle
    assert short["dissipated_per_cycle_J"] > 1.5 * auto["dissipated_per_cycle_J"]


def test_a_capped_auto_settle_is_reported():
    msgs = []
    s = gp.simulate(gp.SimulationConfig(**FAST, settle_max=0.002, duration=0.004), progress=False,
                    log=msgs.append).summary
    assert s["settle_capped"] is True and s["settle_s"] == pytest.approx(0.002, rel=0.5)
    assert any("cap settle_max" in m for m in msgs)


def test_a_whole_revolution_window_is_judged_without_gravitys_swing():
    rng = np.random.default_rng(2)
    k = np.arange(24)
    swing = 1e-6 * (1 + 0.25 * np.cos(2 * np.pi * (k + 5) / 24)) * rng.lognormal(0, 0.02, 24)
    assert stationarity(swing).steady is False  # the halves see the swing
    assert stationarity(swing, period=24).steady  # the harmonic removed: steady
    # a transient under the same swing is still rejected
    decay = swing * (1 + 3 * np.exp(-k / 4))
    assert stationarity(decay, period=24).steady is False
    from gearpd_jax.steady import revolution_cycles
    assert revolution_cycles(600.0, 60 / (24 * 600)) == pytest.approx(24)
    assert revolution_cycles(600.0, 1e-3, frame="paper") is None


def test_design_path_auto_settle_is_the_pilots_and_its_window_is_tested():
    from gearpd_jax.design import objective as D

    cfg = {k: v for k, v in FAST.items() if k not in ("diameter_mm", "excitation")}
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0, 1), duration=0.006, config=cfg)
    assert spec.settle == "auto"
    x = (3.0, 0.6, 0.7)
    pilot = gp.simulate(spec.base_config(*x).replace(seed=0, duration=1e-3), progress=False)
    t = D.pilot_settle(spec, x)
    assert t == pytest.approx(D.PILOT_MARGIN * pilot.summary["settle_s"], rel=1e-12)
    ev = D.evaluate_design(spec, *x)
    # the ensemble settled the pilot's time (whole blocks) and its 6-cycle window was tested
    assert ev.settle_s == pytest.approx(t, abs=200 * 1e-6)
    assert ev.stationarity["cycles"] == 6 and ev.steady is not None
    # a fixed settle stays as given
    fixed = D.evaluate_design(dataclasses.replace(spec, settle=0.0), *x)
    assert fixed.settle_s == 0.0
    # the search's estimates carry the settle their stencil ran (optimize reports it)
    from gearpd_jax.design.estimators import estimate_gradient
    from optimize._cli import _settles

    est = estimate_gradient("fd", spec, x, ("diameter",))
    assert est.settle_s == pytest.approx(t, abs=200 * 1e-6)
    assert _settles([{"settle_s": est.settle_s}, {"settle_s": 0.5 * t}, {}]) == {
        "min": 0.5 * t, "max": est.settle_s}
    # from the loose packing the window holds the fall and the first impacts, and twice the
    # settled bed's dissipation
    assert fixed.steady is False
    assert fixed.dissipated_per_cycle_J > 1.5 * ev.dissipated_per_cycle_J


@pytest.mark.slow  # 55 s: an ensemble of real steady-state runs
def test_shared_settled_bed_gives_the_long_settles_mean():
    """A bed settled at 400 rpm starts the 600 rpm case (its own automatic settle after it):
    the ensemble mean matches independent long settles from the packings within 2 s.e."""
    seeds = range(4)
    base = dict(FAST, duration=0.012)
    long = gp.run_cases([gp.SimulationConfig(**base, seed=s, settle=0.08) for s in seeds],
                        progress=False)
    pairs = [gp.SimulationConfig(**base, seed=s, rpm=r) for s in seeds for r in (400.0, 600.0)]
    rows = gp.run_cases(pairs, progress=False, share_settle=True)
    shared = [r for r in rows if r["rpm"] == 600.0]
    assert [r["start"] for r in shared] == [f"3 mm, 400 rpm, seed {s}" for s in seeds]
    assert all(r["start"] == "packing" for r in rows if r["rpm"] == 400.0)

    def mean_se(rs):
        x = np.array([r["dissipated_per_cycle_J"] for r in rs])
        return x.mean(), x.std(ddof=1) / math.sqrt(len(x))

    (m1, s1), (m2, s2) = mean_se(long), mean_se(shared)
    assert abs(m1 - m2) <= 2 * math.hypot(s1, s2)
    assert all(r["settle_mode"] == "auto" and not r["settle_capped"] for r in shared)


def test_a_start_bed_of_another_case_is_refused_naming_start():
    cfg = gp.SimulationConfig(**FAST, settle=0.0, duration=0.001)
    model, pos, _ = gp.build(cfg)
    vel = np.zeros_like(pos)
    with pytest.raises(ValueError, match="^start: pos has shape"):
        gp.simulate(cfg, start={"pos": pos[:-1], "vel": vel[:-1]}, progress=False)
    with pytest.raises(ValueError, match="^start: .*outside this case's hole"):
        gp.simulate(cfg, start={"pos": pos * 3.0, "vel": vel}, progress=False)
    with pytest.raises(ValueError, match="^start: expected"):
        gp.simulate(cfg, start={"pos": pos}, progress=False)
    with pytest.raises(ValueError, match="^start: .*not finite"):
        gp.simulate(cfg, start={"pos": pos, "vel": vel * np.nan}, progress=False)


def test_design_path_pilot_settles_the_capped_bed_when_the_count_does_not_pack():
    """ψ 0.6 of 8 mm spheres asks for 2 in a 15 × 10 mm hole, where one fits: the design path
    caps the count at what packs, and its settle pilot settles that capped bed (the packing
    generator's error is for simulate, where the count is what was asked for)."""
    from gearpd_jax.dem.packing import densest_count
    from gearpd_jax.design import objective as D

    cfg = {k: v for k, v in FAST.items() if k not in ("diameter_mm", "excitation")}
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0,), duration=0.002,
                        config=dict(cfg, settle_max=0.01))
    x = (8.0, 0.6, 0.7)
    with pytest.raises(ValueError, match="^fill: 2 particles"):
        gp.simulate(spec.base_config(*x).replace(seed=0), progress=False)
    capped = D._capped_config(spec.base_config(*x).replace(seed=0))
    n_cap = densest_count(4e-3, 7.5e-3, 10e-3, seed=0)
    model, _, _ = gp.build(capped)
    assert n_cap == 1 and model.n == n_cap and capped.fill < 0.6
    t = D.pilot_settle(spec, x)
    assert 0 < t <= D.PILOT_MARGIN * (0.01 + 2e-3)  # the cap, rounded up to whole cycles
    ev = D.evaluate_design(spec, *x)
    assert ev.capped and ev.n_particles == 1 and ev.settle_s == pytest.approx(t, abs=2e-4)
