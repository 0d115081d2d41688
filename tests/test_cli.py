"""The command line's messages name what is wrong, big problems are refused before anything is
allocated, ``--help`` does not import JAX, and Ctrl-C leaves a clean exit and an intact rows file."""

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from gearpd_jax import simulation as _simulate
from gearpd_jax.cli import app as cli
from gearpd_jax.config import SimulationConfig
from gearpd_jax.dem.packing import particle_count
from gearpd_jax.engine import build as _native


def _error(capsys, argv):
    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse's own checks
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("gearpd: error:"), (rc, err)
    return err[0]


@pytest.mark.parametrize("argv, flag", [
    (["sweep", "--fill", "1.5", "--out", "x.csv"], "--fill:"),
    (["sweep", "--restitution", "0.1", "--out", "x.csv"], "--restitution:"),
    (["sweep", "--diameters-mm", "12", "--out", "x.csv"], "--diameters-mm:"),
    (["optimize", "--estimator", "foo"], "--estimator"),
    (["simulate", "--dt", "-1e-7"], "--dt:"),
    (["simulate", "--duration", "0"], "--duration:"),
    (["simulate", "--duration", "-2.5e-3"], "--duration:"),
    (["simulate", "--carrier", "--carrier-stiffness", "-5"], "--carrier-stiffness:"),
    (["simulate", "--carrier", "--carrier-start", "still"], "--carrier-start:"),
    (["simulate", "--mix", "0.5"], "--mix:"),
    (["cases", "--diameter2-mm", "20", "--mix", "0.5", "--out", "x.jsonl"], "--diameter2-mm:"),
    (["cases", "--rpm", "1:1000000:1", "--out", "x.jsonl"], "--rpm:"),
    (["cases", "--rpm", "1:2000:1", "--out", "x.jsonl"], "--max-cases:"),
    (["sweep", "--rpm", "1:2000:1", "--out", "x.csv"], "--max-cases:"),
    (["cases", "--rpm", "600,900", "--diameters-mm", "3,4", "--figure", "split", "--plot", "f.png",
      "--out", "x.jsonl"], "--figure:"),
])
def test_messages_name_the_option(argv, flag, capsys, no_run, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert flag in _error(capsys, argv)
    assert os.listdir(tmp_path) == []  # nothing written


def test_max_cases_lets_a_large_grid_through(capsys, monkeypatch, tmp_path):
    from gearpd_jax.design import cases as _cases

    seen = []
    monkeypatch.setattr(_cases, "run_cases", lambda configs, **kw: seen.append(len(configs)) or [])
    monkeypatch.chdir(tmp_path)
    assert cli.main(["cases", "--rpm", "1:1100:1", "--seeds", "1", "--max-cases", "1100",
                     "--out", "x.jsonl", "--no-progress"]) == 0
    assert seen == [1100]


def test_kernel_variable_is_named(capsys, monkeypatch, no_run):
    monkeypatch.setenv("GEARPD_KERNEL", "foo")
    assert "GEARPD_KERNEL" in _error(capsys, ["simulate"])
    # the native kernel asked for where it cannot be built: one line naming the variable
    monkeypatch.setenv("GEARPD_KERNEL", "native")
    monkeypatch.setattr(_native, "_STATE", {"path": None, "ok": False,
                                            "reason": "no C++ compiler found (set CXX)"})
    with pytest.raises(ValueError, match=r"^GEARPD_KERNEL=native: .*no C\+\+ compiler"):
        _native.resolve("auto")


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("gearpd 0.")
    # every optimize option with a value has its default in its help
    p = argparse.ArgumentParser()
    from optimize._cli import add_arguments

    add_arguments(p)
    for a in p._actions:
        if a.option_strings and a.nargs != 0 and a.dest != "help" and a.default is not None:
            assert "default" in (a.help or ""), a.option_strings


def test_help_does_not_import_jax():
    code = ("import sys\nfrom gearpd_jax import cli\ntry:\n    cli.main(['--help'])\n"
            "except SystemExit:\n    pass\nprint(sorted(m for m in ('jax', 'numpy', 'matplotlib') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == "[]", r.stdout + r.stderr


def test_size_is_estimated_and_too_large_refused(capsys, monkeypatch):
    cfg = SimulationConfig(diameter_mm=0.1)
    est = _simulate.estimate(cfg)
    assert est["n_particles"] == particle_count(1e-4, 0.6, 7.5e-3, 30e-3, 0.6) == 3_645_000
    assert est["memory_bytes"] > 20 * 2**30
    assert est["measure_steps"] == round(cfg.duration / est["dt_s"])
    small = _simulate.check_size(SimulationConfig(diameter_mm=3.0), available=8 * 2**30)
    assert small["memory_bytes"] < 2 * 2**30
    with pytest.raises(ValueError, match=r"^diameter_mm: 0.1 mm .*3,645,000 spheres.*8.0 GiB"):
        _simulate.check_size(cfg, available=8 * 2**30)
    monkeypatch.setattr(_simulate, "available_memory", lambda: 8 * 2**30)
    monkeypatch.setattr(_simulate, "build", lambda *a, **k: pytest.fail("allocated"))
    msg = _error(capsys, ["simulate", "--diameter-mm", "0.1", "--no-progress"])
    assert msg.startswith("gearpd: error: --diameter-mm:") and "GiB" in msg


def test_ctrl_c_exits_130_and_keeps_the_rows(tmp_path):
    out = tmp_path / "rows.jsonl"
    # A job started in the background by a shell without job control inherits SIGINT ignored,
    # and Python then keeps it ignored: the child installs Python's handler itself (a
    # preexec_fn would fork the JAX-threaded test process).
    boot = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "sys.argv[0] = 'gearpd'; runpy.run_module('gearpd_jax.cli', run_name='__main__')")
    cmd = [sys.executable, "-c", boot, "cases", "--out", str(out),
           "--diameters-mm", "3", "--hole-depth-mm", "10", "--rpm", "600:1200:20", "--seeds", "1",
           "--excitation", "sine", "--settle", "5e-4", "--duration", "5e-4", "--no-progress"]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while (not out.exists() or len(out.read_text().splitlines()) < 2) and time.time() - t0 < 300:
        time.sleep(0.2)
    assert p.poll() is None, p.communicate()[1]
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1] == "gearpd: interrupted"
    rows = [json.loads(line) for line in out.read_text().splitlines()]  # every line whole
    assert len(rows) >= 2 and all("dissipated_J" in r for r in rows)
    assert not (tmp_path / "rows.jsonl.lock").exists()


def test_carrier_and_two_size_options_reach_the_configuration(monkeypatch, capsys):
    seen = {}

    def fake(cfg, **kw):
        seen["cfg"] = cfg
        raise KeyboardInterrupt  # stop before anything runs

    monkeypatch.setattr(_simulate, "simulate", fake)
    rc = cli.main(["simulate", "--carrier", "--carrier-mass", "2.5", "--carrier-stiffness", "1e8",
                   "--carrier-damping", "600", "--carrier-start", "rest", "--diameter2-mm", "2",
                   "--mix", "0.3", "--no-progress"])
    cfg = seen["cfg"]
    assert rc == 130 and cfg.carrier and cfg.carrier_start == "rest"
    assert (cfg.carrier_mass, cfg.carrier_stiffness, cfg.carrier_damping) == (2.5, 1e8, 600.0)
    assert (cfg.diameter2_mm, cfg.mix) == (2.0, 0.3)
