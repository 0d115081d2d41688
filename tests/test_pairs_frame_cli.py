"""Pair-list overflow handling, rotating-frame accelerations, packing, config and CLI errors."""

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.dem.excitation import Kinematics
from gearpd_jax.dem.frame import body_acceleration

SMALL = dict(diameter_mm=3.0, hole_depth_mm=10.0, duration=0.001, settle=0.001, seed=2,
             excitation="sine")


def test_small_pair_capacity_gives_same_result_as_large():
    cfg = gp.SimulationConfig(**SMALL)
    big = gp.simulate(cfg, progress=False, min_pairs_per_particle=12, chunk_steps=2000)
    # Capacity below the initial pair count: the first chunk overflows and is re-run.
    small = gp.simulate(cfg, progress=False, min_pairs_per_particle=0, chunk_steps=2000,
                        capacity_multiplier=0.5)
    assert small.summary["reruns"]["overflow"] >= 1
    assert big.summary["reruns"]["overflow"] == 0
    assert small.summary["collisions"] == big.summary["collisions"]
    assert small.summary["dissipated_J"]["total"] == pytest.approx(
        big.summary["dissipated_J"]["total"], rel=1e-9)
    np.testing.assert_allclose(np.asarray(small.state.pos), np.asarray(big.state.pos), rtol=0, atol=1e-12)


def test_body_acceleration_matches_inertial_motion():
    # A free particle in the inertial frame (gravity only), seen from the rotating hole frame:
    # its second time derivative there must equal the frame's body acceleration.
    c = 0.03
    g0 = 9.81
    theta = lambda t: 0.4 + 50.0 * t + 2e4 * t**2 + 3e5 * t**3  # noqa: E731
    x0 = jnp.array([0.035, 0.004, 0.001])
    v0 = jnp.array([-0.3, 1.2, 0.2])

    def inertial(t):
        return x0 + v0 * t + 0.5 * jnp.array([0.0, -g0, 0.0]) * t**2

    def rotating(t):
        th = theta(t)
        ct, st = jnp.cos(th), jnp.sin(th)
        p = inertial(t)
        return jnp.array([ct * p[0] + st * p[1] - c, -st * p[0] + ct * p[1], p[2]])

    t = 0.013
    pos = rotating(t)
    vel = jax.jacfwd(rotating)(t)
    acc = jax.jacfwd(jax.jacfwd(rotating))(t)
    om = jax.jacfwd(theta)(t)
    al = jax.jacfwd(jax.jacfwd(theta))(t)
    kin = Kinematics(theta(t), om, al, jnp.zeros(3))
    a = body_acceleration("full", kin, pos[None], vel[None], c, 0.0, g0, jnp.zeros(3))[0]
    np.testing.assert_allclose(np.asarray(a), np.asarray(acc), rtol=1e-10, atol=1e-9)
    # paper frame: constant gravity along −y plus centrifugal only
    ap = body_acceleration("paper", kin, pos[None], vel[None], c, 0.0, g0, jnp.zeros(3))[0]
    expect = np.array([om**2 * (pos[0] + c), om**2 * pos[1] - g0, 0.0])
    np.testing.assert_allclose(np.asarray(ap), expect, rtol=1e-12)


def test_particle_count_and_packing():
    # N = round(ψ φ V / v): 3 mm spheres, 15 × 10 mm hole, ψ = φ = 0.6 → 45
    assert gp.dem.particle_count(3e-3, 0.6, 7.5e-3, 10e-3, 0.6) == round(0.36 * math.pi * 7.5**2 * 10 / (math.pi / 6 * 27))
    p1 = gp.dem.random_packing(45, 1.5e-3, 7.5e-3, 10e-3, seed=4)
    p2 = gp.dem.random_packing(45, 1.5e-3, 7.5e-3, 10e-3, seed=4)
    np.testing.assert_array_equal(p1, p2)
    d = np.linalg.norm(p1[:, None] - p1[None], axis=-1) + np.eye(45)
    assert d.min() >= 3e-3
    assert np.hypot(p1[:, 0], p1[:, 1]).max() <= 7.5e-3 - 1.5e-3 + 1e-15
    assert np.abs(p1[:, 2]).max() <= 5e-3 - 1.5e-3 + 1e-15
    with pytest.raises(ValueError, match="fill"):
        gp.dem.random_packing(500, 1.5e-3, 7.5e-3, 10e-3)


@pytest.mark.parametrize("kw, name", [
    (dict(diameter_mm=-1.0), "diameter_mm"), (dict(diameter_mm=15.0), "diameter_mm"),
    (dict(fill=0.0), "fill"), (dict(fill=1.2), "fill"), (dict(restitution=1.5), "restitution"),
    (dict(load_class=9), "load_class"), (dict(frame="lab"), "frame"),
    (dict(excitation="quake"), "excitation"), (dict(precision=16), "precision"),
    (dict(carrier_start="still"), "carrier_start"),
    (dict(mix=0.5), "mix"), (dict(mix=1.0, diameter2_mm=2.0), "mix"),
    (dict(mix=0.5, diameter2_mm=15.0), "diameter2_mm"),
    (dict(mix=0.5, diameter2_mm=2.0, law="table4"), "law"),
])
def test_bad_config_names_the_argument(kw, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        gp.SimulationConfig(**kw)


def test_too_large_dt_is_refused_with_safe_value():
    with pytest.raises(ValueError, match=r"^dt: .*largest safe value is"):
        gp.build(gp.SimulationConfig(dt=1e-5))


def _gearpd(*args):
    return subprocess.run([sys.executable, "-m", "gearpd_jax.cli", *args], capture_output=True, text=True)


def test_cli_errors_are_one_line(tmp_path):
    for args, flag in ((["--fill", "2"], "--fill"), (["--diameter-mm", "0"], "--diameter-mm"),
                       (["--bogus", "1"], "--bogus")):
        r = _gearpd("simulate", *args)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("gearpd: error:") and flag in lines[0]
    bad = tmp_path / "bad.toml"
    bad.write_text("fill = [\n")
    r = _gearpd("simulate", "--config", str(bad))
    assert r.returncode == 2 and "config" in r.stderr and "Traceback" not in r.stderr
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("colour = 'red'\n")
    r = _gearpd("simulate", "--config", str(unknown))
    assert r.returncode == 2 and "colour" in r.stderr


def test_cli_json_result_object(tmp_path, capsys):
    from gearpd_jax.cli import app as cli

    cfgf = tmp_path / "case.toml"
    cfgf.write_text("diameter_mm = 3.0\nhole_depth_mm = 10.0\nduration = 0.0005\nsettle = 0.0005\n"
                    "excitation = 'sine'\n")
    rc = cli.main(["simulate", "--config", str(cfgf), "--json", "--no-progress", "--out",
                   str(tmp_path / "o")])
    out = capsys.readouterr()
    assert rc == 0, out.err
    obj = json.loads(out.out)
    for key in ("n_particles", "steps", "dt_s", "work_input_J", "energy_balance_rel_error",
                "wall_time_s", "compile_time_s", "particle_steps_per_s"):
        assert key in obj
    assert set(obj["dissipated_J"]) >= {"total", "normal", "tangential", "rolling"}
    assert set(obj["collisions"]) == {"particle_particle", "particle_wall"}
    assert obj["n_particles"] == 45
    out = tmp_path / "o"
    assert (out / "result.json").exists() and (out / "energy.csv").exists()
    assert list(out.glob("particles_*.vtk"))


def test_float32_run_stays_float32_and_matches_float64():
    cfg = gp.SimulationConfig(**{**SMALL, "duration": 0.0005, "settle": 0.0005})
    r64 = gp.simulate(cfg, progress=False)
    r32 = gp.simulate(cfg.replace(precision=32), progress=False)
    assert r32.state.pos.dtype == jnp.float32 and r64.state.pos.dtype == jnp.float64
    d32, d64 = r32.summary["dissipated_J"]["total"], r64.summary["dissipated_J"]["total"]
    assert np.isfinite(d32) and d32 == pytest.approx(d64, rel=0.2)
