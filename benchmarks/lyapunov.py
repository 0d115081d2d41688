"""Lyapunov exponents of the damper bed (Benettin's method on the engine's tangents).

For each case: a settled bed (``simulate`` with a fixed settle), then ``--renorms``
re-orthonormalisations of ``--k`` tangent directions, one pair-list block apart, the first
``--transient`` discarded. Prints and writes, per case, the exponents (1/s, sorted), their running
estimates at five points of the window (convergence), the number of positive exponents and the
Kaplan–Yorke dimension of the K exponents measured. Not a test.

    python benchmarks/lyapunov.py [--cases 5:gear,5:sine] [--k 4] [--renorms 4000]
                                  [--rpm 600] [--gear-preset xiao2016] [--out benchmarks/results/lyapunov_2026-12-17.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from gearpd_jax import setup_jax
from gearpd_jax.config import settle_arg
from gearpd_jax.outputs import check_result_file

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def run_case(d_mm: float, excitation: str, k: int, renorms: int, transient: int, settle: float,
             seed: int = 0, rpm: float = 600.0, gear_preset: str | None = None):
    import gearpd_jax as gp
    from gearpd_jax.design.lyapunov import dem_lyapunov

    more = {} if gear_preset is None else {"gear_preset": gear_preset}
    cfg = gp.SimulationConfig(diameter_mm=d_mm, excitation=excitation, sine_accel=500.0,
                              sine_freq=240.0, settle=settle, duration=0.002, seed=seed,
                              rpm=rpm, **more)
    res = gp.simulate(cfg, progress=False, log=lambda m: None)
    settled = float(res.summary["settle_s"])
    t0 = time.perf_counter()
    r = dem_lyapunov(res.model, res.state, k, 1, renorms, transient=transient)
    marks = [int(f * renorms) - 1 for f in (0.2, 0.4, 0.6, 0.8, 1.0)]
    return {"diameter_mm": d_mm, "excitation": excitation, "seed": seed, "rpm": cfg.rpm,
            "gear_preset": cfg.gear_preset,
            "load_class": cfg.load_class, "n_particles": res.model.n, "k": k,
            "settle": settle, "settle_s": settled,
            "settle_capped": res.summary.get("settle_capped"), "window_s": r.time, "dt_s": float(res.model.dt),
            "rebuild_every": res.model.rebuild_every,
            "exponents_per_s": sorted(map(float, r.exponents), reverse=True),
            "running_estimates_per_s": {f"{(m + 1) / renorms:.1f}": [float(v) for v in r.history[m]]
                                        for m in marks},
            "n_positive": r.n_positive, "kaplan_yorke": r.kaplan_yorke,
            "wall_s": time.perf_counter() - t0}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default="5:gear,5:sine",
                   help="d_mm:excitation[:seed], comma-separated (seed of the packing, default 0)")
    p.add_argument("--k", type=int, default=4)
    p.add_argument("--renorms", type=int, default=4000)
    p.add_argument("--transient", type=int, default=100)
    p.add_argument("--settle", type=settle_arg, default=0.03,
                   help="settle before the tangents start: a time, s, or auto (until the "
                        "dissipation per cycle is stationary, as simulate's default)")
    p.add_argument("--rpm", type=float, default=600.0)
    p.add_argument("--gear-preset", default=None, help="the gear excitation's preset (default: "
                                                       "the configuration's)")
    p.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                 "lyapunov_2026-12-17.json"))
    a = p.parse_args(argv)
    try:
        check_result_file(a.out)
    except ValueError as err:
        p.error(str(err))
    rows = []
    for item in a.cases.split(","):
        d, exc, *seed = item.split(":")
        row = run_case(float(d), exc, a.k, a.renorms, a.transient, a.settle,
                       int(seed[0]) if seed else 0, a.rpm, a.gear_preset)
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("diameter_mm", "excitation", "n_particles",
                                              "window_s", "exponents_per_s", "n_positive",
                                              "kaplan_yorke", "wall_s")}), flush=True)
        with open(a.out, "w") as fh:
            json.dump({"command": " ".join(sys.argv), "rows": rows}, fh, indent=1)
    print(f"lyapunov: wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
