"""``simulate``'s driver: the measured window is what was asked, each stage is shown as it starts,
and the wall time and the energy balance are reported whole."""

import math

import numpy as np
import pytest

import gearpd_jax as gp

TINY = dict(diameter_mm=3.0, hole_depth_mm=10.0, excitation="sine", settle=0.0005)


def test_measured_window_is_the_asked_duration():
    dt = 4e-7
    for duration in (0.0005, 0.00123):  # several chunks and a last, partial one
        res = gp.simulate(gp.SimulationConfig(**TINY, dt=dt, duration=duration), progress=False,
                          chunk_steps=400)
        s = res.summary
        m = s["rebuild_every"]
        target = round(duration / dt)
        assert s["steps"] == math.ceil(target / m) * m  # whole pair-list blocks, no more
        assert abs(s["duration_s"] - duration) <= m * dt * (1 + 1e-9)
        assert s["duration_requested_s"] == duration
        assert len(res.records["t"]) == s["steps"] // m


def test_zero_duration_is_refused():
    with pytest.raises(ValueError, match="^duration:"):
        gp.SimulationConfig(duration=0.0)


def test_stages_wall_time_and_energy_balance():
    msgs = []
    res = gp.simulate(gp.SimulationConfig(**TINY, duration=0.0005), progress=True, log=msgs.append)
    text = "\n".join(msgs)
    order = [text.find(k) for k in ("spheres of 3 mm, about", "packing 45 spheres",
                                    "pair-list allocation", "compile and settle")]
    assert -1 not in order and order == sorted(order), msgs
    s = res.summary
    parts = s["wall_parts_s"]
    assert {"packing", "pair_list", "compile", "settle", "measure", "other"} <= set(parts)
    assert all(v >= 0 for v in parts.values())
    assert sum(parts.values()) == pytest.approx(s["wall_time_s"], rel=1e-9)
    # the balance: |ΔE_mech − (W − D)| in J, and relative to the larger of D and W
    d, w = s["dissipated_J"]["total"], s["work_input_J"]
    e = s["mechanical_energy_J"]
    err = abs((e["end"] - e["start"]) - (w - d))
    assert s["energy_balance_abs_error_J"] == pytest.approx(err, rel=1e-9, abs=1e-18)
    assert s["energy_balance_rel_error"] == pytest.approx(err / max(d, abs(w)), rel=1e-9)
    assert s["energy_balance_rel_error"] < 0.01


def test_float64_without_x64_mode_is_refused_naming_precision():
    """The library does not switch float64 on behind the caller's back: precision=64 in a fresh
    process without x64 mode is refused before anything compiles; precision=32 runs there."""
    import os
    import subprocess
    import sys

    code = (
        "import jax, gearpd_jax as gp\n"
        "assert not jax.config.read('jax_enable_x64')\n"
        "try:\n"
        "    gp.simulate(gp.SimulationConfig(diameter_mm=5, duration=1e-5, settle=0))\n"
        "except ValueError as err:\n"
        "    print('REFUSED', err)\n"
        "r = gp.simulate(gp.SimulationConfig(diameter_mm=5, duration=1e-5, settle=0, precision=32))\n"
        "print('RAN32', r.summary['precision'] == 32)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "REFUSED precision: 64 needs JAX's float64 mode" in out.stdout
    assert "RAN32 True" in out.stdout


def test_two_size_bed_runs_with_the_smaller_spheres_step_and_closes_its_energy_balance():
    cfg = gp.SimulationConfig(diameter_mm=5.0, diameter2_mm=3.0, mix=0.5, fill=0.4,
                              hole_depth_mm=10.0, excitation="sine", settle=2e-3, duration=2e-3)
    r = gp.simulate(cfg, progress=False, log=lambda m: None)
    s = r.summary
    n1, n2 = s["n_particles_by_size"]
    assert n1 > 0 and n2 > 0 and s["n_particles"] == n1 + n2
    assert s["diameter2_mm"] == 3.0 and s["mix"] == 0.5
    np.testing.assert_array_equal(np.asarray(r.model.radius),
                                  np.r_[np.full(n1, 2.5e-3), np.full(n2, 1.5e-3)])
    small = cfg.replace(diameter_mm=3.0, diameter2_mm=None, mix=0.0)
    assert s["dt_s"] == pytest.approx(gp.simulation.time_step_bounds(
        small, gp.simulation.characteristic_speed(small))[0], rel=1e-12)
    assert s["collisions"]["particle_particle"] + s["collisions"]["particle_wall"] > 0
    assert s["energy_balance_rel_error"] < 1e-2
    with pytest.raises(ValueError, match="^mix: a two-size bed is a design of its own"):
        gp.design.DesignSpec(config={"diameter2_mm": 3.0, "mix": 0.5})
