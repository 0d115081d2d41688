"""The equivalent carrier's start: its rms acceleration from rest and from its periodic response.

Part 1 (``empty``): the carrier without particles (Eq. 2, Me/Ke/Ce of Eqs. 9–12 at each speed)
under the gear mesh (``--preset``, load class 4), integrated with the particle run's scheme
(``dem.carrier.empty_carrier_a2``), rms acceleration over a ``--window`` after several settles,
started at rest and on its periodic response (``dem.carrier.periodic_start``). From rest the
carrier rings at its natural frequency for 2 Me/Ce = 18–90 s; from the periodic start every
window reads the same.

Part 2 (``--energy-csv``, optional): the hole's acceleration recorded by a long ``gearpd
simulate --carrier --out DIR`` run (its energy.csv), cut into ``--segment`` s pieces: rms per
piece and the fraction of a² near the carrier's natural frequency (4–14 Hz), between it and the
mesh (14–140 Hz) and at the mesh frequency and above (≥ 140 Hz). Not a test.

    python benchmarks/carrier_start.py [--rpm 400,800,1200] [--preset xiao2016]
        [--energy-csv DIR/energy.csv ...] [--out benchmarks/results/carrier_start_DATE.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

from gearpd_jax import setup_jax
from gearpd_jax.outputs import check_result_file

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def empty_rms(rpm: float, preset: str, window: float, settles, dt: float) -> dict:
    import jax
    import jax.numpy as jnp

    from gearpd_jax import SimulationConfig
    from gearpd_jax.dem.carrier import CarrierParams, empty_carrier_a2, periodic_start
    from gearpd_jax.simulation import carrier_params, forcing_period, make_excitation

    cfg = SimulationConfig(rpm=rpm, load_class=4, gear_preset=preset, carrier=True)
    exc = jax.tree.map(jnp.asarray, make_excitation(cfg, max(settles) + window + 0.01))
    p = carrier_params(cfg)
    radius = cfg.hole_radius_mm * 1e-3
    z0, zdot0 = periodic_start(p, exc, radius, forcing_period(cfg))
    run = jax.jit(empty_carrier_a2, static_argnums=(5, 6))
    n = int(round(window / dt))
    out = {"rpm": rpm, "preset": preset, "window_s": window, "dt_s": dt,
           "natural_frequency_Hz": math.sqrt(float(p.stiffness / p.mass)) / (2 * math.pi),
           "decay_time_s": 2 * float(p.mass) / float(p.damping),
           "periodic_start": {"z0_m": float(z0), "zdot0_m_s": float(zdot0)}}
    for name, params in (("rest", p), ("periodic", CarrierParams(p.mass, p.stiffness, p.damping,
                                                                 z0, zdot0))):
        out[name] = {f"{s:g}": math.sqrt(float(run(params, exc, radius, dt, 0.0, n,
                                                   int(round(s / dt)))) / window)
                     for s in settles}
    return out


def segments(path: str, segment: float) -> dict:
    import numpy as np

    data = np.genfromtxt(path, delimiter=",", names=True)
    t, a = data["t_s"], data["hole_accel_y_m_s2"]
    step = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1], step)
    au = np.interp(tu, t, a)
    m = int(round(segment / step))
    rows = []
    for k in range(len(au) // m):
        x = au[k * m:(k + 1) * m]
        power = np.abs(np.fft.rfft(x)) ** 2
        f = np.fft.rfftfreq(len(x), step)
        tot = float(power[1:].sum())

        def band(lo, hi, power=power, f=f, tot=tot):
            return float(power[(f >= lo) & (f < hi)].sum()) / tot

        rows.append({"t_s": float(tu[k * m]), "rms_m_s2": float(np.sqrt(np.mean(x**2))),
                     "near_fn_4_14Hz": band(4, 14), "between_14_140Hz": band(14, 140),
                     "mesh_140Hz_up": band(140, math.inf)})
    return {"energy_csv": path, "segment_s": segment, "segments": rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rpm", default="400,800,1200")
    ap.add_argument("--preset", default="xiao2016")
    ap.add_argument("--window", type=float, default=0.05, help="window, s (default 0.05)")
    ap.add_argument("--settles", default="0,0.25,0.5,1", help="settles, s")
    ap.add_argument("--dt", type=float, default=2e-6, help="time step, s (default 2e-6)")
    ap.add_argument("--energy-csv", nargs="*", default=[], help="energy.csv files of long runs")
    ap.add_argument("--segment", type=float, default=1.0, help="piece of an energy.csv, s")
    ap.add_argument("--out", default=time.strftime("benchmarks/results/carrier_start_%Y-%m-%d.json"))
    args = ap.parse_args(argv)
    check_result_file(args.out)
    settles = [float(s) for s in args.settles.split(",")]
    res = {"empty": [], "recorded": []}
    for rpm in (float(r) for r in args.rpm.split(",")):
        e = empty_rms(rpm, args.preset, args.window, settles, args.dt)
        res["empty"].append(e)
        print(f"{rpm:g} rpm (f_n {e['natural_frequency_Hz']:.2f} Hz, 2Me/Ce {e['decay_time_s']:.1f} s): "
              "empty-carrier rms over %g s after settles %s s" % (args.window, args.settles))
        for name in ("rest", "periodic"):
            print(f"   {name:8s} " + "  ".join(f"{v:.4g}" for v in e[name].values()) + " m/s²")
    for path in args.energy_csv:
        s = segments(path, args.segment)
        res["recorded"].append(s)
        print(path)
        for r in s["segments"]:
            print(f"   {r['t_s']:6.2f} s: rms {r['rms_m_s2']:.4f} m/s², a² near f_n "
                  f"{r['near_fn_4_14Hz']:.2f}, 14-140 Hz {r['between_14_140Hz']:.2f}, "
                  f"mesh and above {r['mesh_140Hz_up']:.2f}")
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=2)
        fh.write("\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
