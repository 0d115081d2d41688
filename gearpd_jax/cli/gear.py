"""``gearpd excitation`` and ``gearpd gear-params``: the gear-mesh excitation and the carrier fits.

:func:`add_subparsers` registers both subcommands on an ``argparse`` subparsers object; each
handler returns an exit code and raises ``ValueError`` (message naming the option) for bad
input, which the main ``gearpd`` entry point turns into a one-line ``gearpd: error: ...``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys

from gearpd_jax.gear.paper import (
    ADAMS_600RPM as PAPER_600RPM,  # the paper's Adams values (°/s, °/s²)
)
from gearpd_jax.gear.paper import mesh_period

DEG = 180.0 / math.pi


def add_subparsers(subparsers) -> None:
    """Register ``excitation`` and ``gear-params`` on ``subparsers`` (from
    ``ArgumentParser.add_subparsers``)."""
    ex = subparsers.add_parser(
        "excitation",
        help="solve the gear-mesh torsional model and summarise the driven-gear motion",
        description=(
            "Solve the torsional mesh-stiffness model of the paper's gear pair from rest "
            "(Adams-style STEP start-up) and summarise the driven (damping) gear's steady "
            "speed fluctuation and angular acceleration."
        ),
    )
    ex.add_argument(
        "--rpm",
        type=str,
        default="600",
        help="driving-gear speed, rev/min (default 600; 600 rpm = 3600 deg/s)",
    )
    ex.add_argument(
        "--load-class",
        type=str,
        default="3",
        help="load class of Table 3, 1..7 = 2, 4, 8, 16, 34, 60, 96 N·m on the driven gear "
        "(default 3)",
    )
    ex.add_argument(
        "--preset",
        type=str,
        default="physical",
        help="model parameters: 'physical' (derived from the geometry, default) or "
        "'xiao2016' (calibrated to the paper's Adams results)",
    )
    ex.add_argument(
        "--t-end",
        type=str,
        default="0.2",
        help="simulated time from rest, s (default 0.2; the start-up takes 0.1 s)",
    )
    ex.add_argument(
        "--steady-from",
        type=str,
        default="0.15",
        help="start of the steady-state window used for the summary, s (default 0.15)",
    )
    ex.add_argument(
        "--json",
        action="store_true",
        help="print only a JSON object on stdout (default: a text summary)",
    )
    ex.add_argument(
        "--out",
        type=str,
        default=None,
        metavar="DIR",
        help="write excitation.csv (time series, SI units), excitation.png and summary.json "
        "into DIR (created if missing; default: write nothing)",
    )
    ex.add_argument(
        "--plot",
        type=str,
        default=None,
        metavar="FILE.png",
        help="write the figure of notebook 02 (gearpd_jax.plot_gear_dynamics): driven-gear "
        "speed (rad/s, with °/s) and angular acceleration (rad/s², with °/s²) from rest and over "
        "the last mesh period, with the paper's Adams values at 600 rpm, classes 3 and 7 "
        "(default: no figure)",
    )
    ex.set_defaults(func=run_excitation)

    gp = subparsers.add_parser(
        "gear-params",
        help="tabulate the equivalent carrier parameters f_I1, f_I2, Me, Ke, Ce (Eqs. 9-12)",
        description=(
            "Equivalent single-degree-of-freedom carrier parameters of the damping gear versus "
            "speed, from the paper's fits (Eqs. 9-12)."
        ),
    )
    gp.add_argument(
        "--rpm",
        type=str,
        default="0:1200:100",
        help="speeds, rev/min: START:STOP:STEP (STOP included), a comma list or one value, "
        "all within 0..1200 (default 0:1200:100)",
    )
    gp.add_argument(
        "--me-fit",
        type=str,
        default="auto",
        help="equivalent-mass fit: 'auto' (Eq. 10 up to 800 rpm, Table 5 from 1000 rpm, "
        "blended between; default), 'eq10' or 'table5'",
    )
    gp.add_argument(
        "--json",
        action="store_true",
        help="print only a JSON list of rows on stdout (default: a text table)",
    )
    gp.set_defaults(func=run_gear_params)


# --- argument parsing ---------------------------------------------------------------------------
def _float(option: str, text: str, minimum: float | None = None, positive: bool = False) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{option} must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{option} must be finite, got {text!r}")
    if positive and v <= 0:
        raise ValueError(f"{option} must be positive, got {text!r}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{option} must be >= {minimum:g}, got {text!r}")
    return v


def _load_class(text: str) -> int:
    from gearpd_jax.gear.torsional import LOAD_CLASSES

    try:
        lc = int(text)
    except (TypeError, ValueError):
        lc = None
    if lc is None or str(lc) != str(text).strip() or lc not in LOAD_CLASSES:
        raise ValueError(
            f"--load-class must be one of {', '.join(map(str, sorted(LOAD_CLASSES)))} "
            f"(Table 3), got {text!r}"
        )
    return lc


def parse_rpm_list(text: str) -> list[float]:
    """Speeds from ``START:STOP:STEP`` (STOP included), ``a,b,c`` or one value; ValueError
    naming ``--rpm``."""
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"--rpm range must be START:STOP:STEP, got {text!r}")
        start, stop, step = (_float("--rpm", p) for p in parts)
        if step <= 0 or stop < start:
            raise ValueError(f"--rpm range needs STEP > 0 and STOP >= START, got {text!r}")
        n = math.floor((stop - start) / step + 1e-9) + 1
        if n > 10_000:
            raise ValueError(f"--rpm range has too many values ({n}), got {text!r}")
        values = [start + i * step for i in range(n)]
    else:
        values = [_float("--rpm", p) for p in text.split(",") if p.strip()]
        if not values:
            raise ValueError(f"--rpm needs at least one speed, got {text!r}")
    for v in values:
        if v < 0 or v > 1200:
            raise ValueError(
                f"--rpm values must lie in 0..1200 rev/min (the fits' range), got {v:g}"
            )
    return values


# --- excitation ---------------------------------------------------------------------------------
def excitation_summary(rpm: float, load_class: int, preset: str, t_end: float, steady_from: float):
    """Solve and summarise; returns (summary dict, solution, params)."""
    import numpy as np

    from gearpd_jax.gear.mesh import iso_stiffness
    from gearpd_jax.gear.torsional import load_torque, solve_torsional, steady_metrics
    from gearpd_jax.gear.torsional import preset as make_preset

    params = make_preset(preset)
    gear = params.gear
    torque = load_torque(load_class)
    ts = np.arange(0.0, t_end + 1e-12, 5e-6)
    sol = solve_torsional(rpm, torque, params, ts=ts)
    m = {k: float(v) for k, v in steady_metrics(sol, rpm, gear, steady_from).items()}
    rb2 = float(gear.base_radii()[1])
    summary = {
        "rpm": rpm,
        "load_class": load_class,
        "load_torque_N_m": torque,
        "preset": preset,
        "contact_ratio": float(gear.contact_ratio),
        "mesh_frequency_hz": float(gear.mesh_frequency(rpm)),
        "mesh_period_s": float(gear.mesh_period(rpm)) if rpm > 0 else None,
        "driving_speed_deg_s": rpm * 6.0,
        "mean_speed_deg_s": m["mean_speed"] * DEG,
        "speed_range_deg_s": [m["speed_min"] * DEG, m["speed_max"] * DEG],
        "mean_abs_accel_deg_s2": m["mean_abs_accel"] * DEG,
        "mesh_stiffness_N_per_m": {
            "mean": m["mean_stiffness"],
            "min": m["min_stiffness"],
            "max": m["max_stiffness"],
        },
        "iso_c_prime_N_per_mm_um": float(iso_stiffness(gear)[0]) / 1e9,
        "iso_c_gamma_alpha_N_per_mm_um": float(iso_stiffness(gear)[1]) / 1e9,
        "mean_mesh_force_N": m["mean_force"],
        "load_over_base_radius_N": torque / rb2,
        "mean_dte_m": m["mean_dte"],
        "steady_window_s": [steady_from, t_end],
        "solver_steps": int(sol.num_steps),
    }
    if preset == "xiao2016" and abs(rpm - 600.0) < 1e-9 and load_class in PAPER_600RPM:
        summary["paper_adams"] = PAPER_600RPM[load_class]
    return summary, sol, params


def _write_outputs(out: str, summary: dict, sol) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np

    os.makedirs(out, exist_ok=True)
    cols = {
        "t_s": sol.ts,
        "theta_rad": sol.theta,
        "omega_rad_s": sol.omega,
        "alpha_rad_s2": sol.alpha,
        "dte_m": sol.dte,
        "mesh_force_N": sol.mesh_force,
        "mesh_stiffness_N_per_m": sol.stiffness,
        "driving_omega_rad_s": sol.driving_omega,
    }
    arr = np.stack([np.asarray(v) for v in cols.values()], axis=1)
    with open(os.path.join(out, "excitation.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cols))
        w.writerows(arr.tolist())
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)

    write_plot(os.path.join(out, "excitation.png"), summary, sol)


def write_plot(path: str, summary: dict, sol) -> None:
    """The notebook-02 figure (:func:`gearpd_jax.plot_gear_dynamics`) of one solve, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gearpd_jax.gear.torsional import preset as make_preset
    from gearpd_jax.plot.gear import plot_gear_dynamics

    fig = plot_gear_dynamics(
        {summary["load_class"]: sol},
        summary["rpm"],
        make_preset(summary["preset"]).gear,
        steady_from=summary["steady_window_s"][0],
        paper=summary["preset"] == "xiao2016",
    )
    fig.suptitle(f"gear excitation, preset {summary['preset']}", fontsize=9)
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_excitation(args) -> int:
    """Handler of ``gearpd excitation``."""
    from gearpd_jax.gear.torsional import PRESETS

    rpm = _float("--rpm", args.rpm, minimum=0.0)
    load_class = _load_class(args.load_class)
    if args.preset not in PRESETS:
        raise ValueError(f"--preset must be one of {', '.join(PRESETS)}, got {args.preset!r}")
    t_end = _float("--t-end", args.t_end, positive=True)
    steady_from = _float("--steady-from", args.steady_from, minimum=0.0)
    if steady_from >= t_end:
        raise ValueError(f"--steady-from ({steady_from:g} s) must be below --t-end ({t_end:g} s)")
    period = mesh_period(rpm)
    if period is not None and t_end - steady_from < period:
        raise ValueError("--steady-from leaves less than one mesh period before --t-end")

    summary, sol, _ = excitation_summary(rpm, load_class, args.preset, t_end, steady_from)
    if args.out:
        _write_outputs(args.out, summary, sol)
    if args.plot:
        write_plot(args.plot, summary, sol)
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
        return 0
    lo, hi = summary["speed_range_deg_s"]
    k = summary["mesh_stiffness_N_per_m"]
    lines = [
        (
            f"gear excitation: {rpm:g} rpm, load class {load_class} "
            f"({summary['load_torque_N_m']:g} N·m), preset {args.preset}"
        ),
        f"  contact ratio          {summary['contact_ratio']:.4f}",
        f"  mesh frequency         {summary['mesh_frequency_hz']:.2f} Hz",
        (
            f"  mean driven speed      {summary['mean_speed_deg_s']:.2f} °/s "
            f"(driving {summary['driving_speed_deg_s']:g} °/s)"
        ),
        f"  speed range (1 period) {lo:.1f} .. {hi:.1f} °/s",
        f"  mean |accel|           {summary['mean_abs_accel_deg_s2']:.4g} °/s²",
        f"  mesh stiffness         mean {k['mean']:.4g}, min {k['min']:.4g}, max {k['max']:.4g} N/m",
        (
            f"  mean mesh force        {summary['mean_mesh_force_N']:.2f} N "
            f"(T/r_b2 = {summary['load_over_base_radius_N']:.2f} N)"
        ),
    ]
    if "paper_adams" in summary:
        pa = summary["paper_adams"]
        lines.append(
            f"  paper (Adams)          mean {pa['mean_speed_deg_s']} °/s, range "
            f"{pa['speed_range_deg_s'][0]:g} .. {pa['speed_range_deg_s'][1]:g} °/s, "
            f"mean |accel| {pa['mean_abs_accel_deg_s2']:.3g} °/s²"
        )
    if args.out:
        lines.append(f"  wrote {os.path.join(args.out, 'excitation.csv')} and excitation.png")
    if args.plot:
        lines.append(f"  wrote {args.plot}")
    print("\n".join(lines))
    return 0


# --- gear-params --------------------------------------------------------------------------------
def gear_params_rows(rpms: list[float], me_fit: str = "auto") -> list[dict]:
    """Rows of f_I1, f_I2 (Hz), Me (kg), Ke (N/m), Ce (N·s/m) at the given speeds."""
    import numpy as np

    from gearpd_jax.gear.carrier_params import carrier_params_at, f_i1, f_i2

    n = np.asarray(rpms, dtype=float)
    cp = carrier_params_at(n, me_fit)
    f1, f2 = np.asarray(f_i1(n)), np.asarray(f_i2(n))
    me, ke, ce = (np.asarray(x) for x in (cp.mass, cp.stiffness, cp.damping))
    return [
        {
            "rpm": float(n[i]),
            "f_I1_hz": float(f1[i]),
            "f_I2_hz": float(f2[i]),
            "Me_kg": float(me[i]),
            "Ke_N_per_m": float(ke[i]),
            "Ce_N_s_per_m": float(ce[i]),
        }
        for i in range(n.shape[0])
    ]


def run_gear_params(args) -> int:
    """Handler of ``gearpd gear-params``."""
    from gearpd_jax.gear.carrier_params import ME_FITS

    rpms = parse_rpm_list(args.rpm)
    if args.me_fit not in ME_FITS:
        raise ValueError(f"--me-fit must be one of {', '.join(ME_FITS)}, got {args.me_fit!r}")
    rows = gear_params_rows(rpms, args.me_fit)
    if args.json:
        json.dump(rows, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(
        f"{'rpm':>7} {'f_I1/Hz':>9} {'f_I2/Hz':>9} {'Me/kg':>8} {'Ke/(N/m)':>10} {'Ce/(N s/m)':>11}"
    )
    for r in rows:
        print(
            f"{r['rpm']:7g} {r['f_I1_hz']:9.4f} {r['f_I2_hz']:9.4f} {r['Me_kg']:8.4f} "
            f"{r['Ke_N_per_m']:10.1f} {r['Ce_N_s_per_m']:11.4f}"
        )
    print(f"(Me fit: {args.me_fit}; Eq. 9 frequencies, Eq. 12 Ke and Ce; see docs/gear.md)")
    return 0


def main(argv=None) -> int:  # pragma: no cover - convenience for running this module alone
    parser = argparse.ArgumentParser(prog="gearpd")
    sub = parser.add_subparsers(dest="command", required=True)
    add_subparsers(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:
        print(f"gearpd: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
