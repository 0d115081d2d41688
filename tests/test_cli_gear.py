"""``gearpd excitation`` / ``gearpd gear-params`` through a parser built here (cli.py is the
lead's)."""

import jax

jax.config.update("jax_enable_x64", True)

import argparse
import csv
import json
import math
import os

import numpy as np
import pytest

from gearpd_jax.cli import gear as _cli_gear

ROW_KEYS = {"rpm", "f_I1_hz", "f_I2_hz", "Me_kg", "Ke_N_per_m", "Ce_N_s_per_m"}
EXCITATION_KEYS = {
    "contact_ratio",
    "mesh_frequency_hz",
    "mean_speed_deg_s",
    "speed_range_deg_s",
    "mean_abs_accel_deg_s2",
    "mesh_stiffness_N_per_m",
}


def _parser():
    parser = argparse.ArgumentParser(prog="gearpd")
    sub = parser.add_subparsers(dest="command", required=True)
    _cli_gear.add_subparsers(sub)
    return parser, sub


def run(argv, capsys):
    parser, _ = _parser()
    args = parser.parse_args(argv)
    rc = args.func(args)
    return rc, capsys.readouterr().out


def test_every_option_has_help_with_units_or_choices():
    _, sub = _parser()
    for name in ("excitation", "gear-params"):
        for action in sub.choices[name]._actions:
            if action.dest == "help":
                continue
            assert action.help and len(action.help) > 15, (name, action.dest)
            if action.dest != "json":
                assert "default" in action.help, (name, action.dest)


def test_gear_params_json_reproduces_tables(capsys):
    rc, out = run(["gear-params", "--rpm", "0:1200:200", "--json"], capsys)
    assert rc == 0
    rows = json.loads(out)  # stdout holds only the JSON list
    assert [r["rpm"] for r in rows] == [0, 200, 400, 600, 800, 1000, 1200]
    assert all(set(r) == ROW_KEYS for r in rows)
    # Table 2 / Table 5 Ke (kN/m) and Table 1 Me at 0, 400, 800 rpm.
    ke = [r["Ke_N_per_m"] / 1e3 for r in rows[1:]]
    np.testing.assert_allclose(ke, [4.5942, 6.3852, 8.1959, 8.9909, 7.7349, 3.3924], rtol=0.015)
    np.testing.assert_allclose(
        [rows[i]["Me_kg"] for i in (0, 2, 4)], [1.643, 2.273, 2.486], rtol=0.015
    )
    np.testing.assert_allclose(rows[0]["f_I1_hz"], 7.296)
    np.testing.assert_allclose(rows[0]["f_I2_hz"], 7.555)
    rc, out = run(["gear-params", "--rpm", "1000,1200", "--me-fit", "table5", "--json"], capsys)
    np.testing.assert_allclose([r["Me_kg"] for r in json.loads(out)], [2.5890, 2.4990], rtol=2e-4)


def test_gear_params_text_table(capsys):
    rc, out = run(["gear-params", "--rpm", "600"], capsys)
    assert rc == 0
    lines = out.strip().splitlines()
    assert "Me/kg" in lines[0] and len(lines) == 3
    assert lines[1].split()[0] == "600"
    assert float(lines[1].split()[3]) == pytest.approx(2.546, rel=0.015)


@pytest.mark.parametrize(
    "argv, option",
    [
        (["gear-params", "--rpm", "0:1300:100"], "--rpm"),
        (["gear-params", "--rpm", "-100"], "--rpm"),
        (["gear-params", "--rpm", "fast"], "--rpm"),
        (["gear-params", "--rpm", "0:100"], "--rpm"),
        (["gear-params", "--me-fit", "eq11"], "--me-fit"),
        (["excitation", "--load-class", "9"], "--load-class"),
        (["excitation", "--load-class", "heavy"], "--load-class"),
        (["excitation", "--rpm", "-600"], "--rpm"),
        (["excitation", "--preset", "adams"], "--preset"),
        (["excitation", "--t-end", "0"], "--t-end"),
        (["excitation", "--steady-from", "0.3"], "--steady-from"),
    ],
)
def test_bad_input_is_a_value_error_naming_the_option(argv, option, capsys):
    parser, _ = _parser()
    args = parser.parse_args(argv)
    with pytest.raises(ValueError, match=option) as err:
        args.func(args)
    assert "\n" not in str(err.value)  # one line for "gearpd: error: ..."
    assert capsys.readouterr().out == ""


def test_excitation_json_and_outputs(capsys, tmp_path):
    out_dir = tmp_path / "exc"
    rc, out = run(
        ["excitation", "--rpm", "600", "--load-class", "3", "--json", "--out", str(out_dir)], capsys
    )
    assert rc == 0
    s = json.loads(out)  # stdout holds only the JSON object
    assert EXCITATION_KEYS <= set(s)
    assert s["contact_ratio"] == pytest.approx(1.602, abs=5e-4)
    assert s["mesh_frequency_hz"] == pytest.approx(240.0)
    assert s["mean_speed_deg_s"] == pytest.approx(3600.0, rel=1e-5)
    lo, hi = s["speed_range_deg_s"]
    assert lo < 3600.0 < hi
    k = s["mesh_stiffness_N_per_m"]
    assert set(k) == {"mean", "min", "max"} and k["min"] < k["mean"] < k["max"]
    assert s["mean_mesh_force_N"] == pytest.approx(
        8.0 / (0.054 * math.cos(math.radians(20))), rel=1e-4
    )
    assert s["mean_abs_accel_deg_s2"] > 0
    # --out: CSV time series from rest, a plot, the summary.
    with open(out_dir / "excitation.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2"]
    assert len(rows) == 1 + 40001
    t, w = float(rows[-1][0]), float(rows[-1][2])
    assert t == pytest.approx(0.2) and w * 180 / math.pi == pytest.approx(3600.0, rel=0.01)
    assert os.path.getsize(out_dir / "excitation.png") > 10_000
    assert json.loads((out_dir / "summary.json").read_text()) == s
