"""The design study (paper Figs. 18–19), timed end to end in one process.

Diameters 1–9 mm × load classes 1–7 at 600 rpm, and × 200–1200 rpm at load class 4, with the
library's default sweep ensemble (``gearpd sweep`` defaults: 2 seeds, 1 hole, ψ 0.6, e 0.7,
gear excitation, 15 × 30 mm hole; ``--settle auto``: each diameter's batch settles as long as the
longest pilot run over its speeds needs to reach a stationary dissipation per cycle, and every
row records that settle and its window's stationarity test), ``--duration`` measured: 108 cases. It runs
``gearpd_jax.design.sweeps.sweep`` (what ``gearpd sweep`` runs) for the speed sweep at class 4 and for
classes 1–3, 5–7 at 600 rpm (600 rpm at class 4 is in the speed sweep), with the batch sharded
over ``--devices`` host devices (``XLA_FLAGS=--xla_force_host_platform_device_count``; one per
core), and writes the CSVs and ``benchmarks/results/study.json`` (wall time per part, total).
Resumable (the CSVs are): a rerun computes only what is missing.

    python benchmarks/study.py [--devices 2 | --workers 2 | --scheduler ADDR] [--out-dir DIR] [--json FILE]
                               [--seeds 2] [--settle auto] [--duration 0.1] [--diameters-mm 1:9:1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def settle_arg(text):
    """``auto`` or seconds (gearpd_jax is imported only after XLA_FLAGS is set)."""
    return text if text == "auto" else float(text)


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    day = time.strftime("%Y-%m-%d")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--devices", type=int, default=os.cpu_count() or 1,
                    help="host devices to shard each batch over (default: one per core)")
    ap.add_argument("--out-dir", default=os.path.join(here, "results", f"study_steady_{day}"))
    ap.add_argument("--json", default=os.path.join(here, "results", f"study_steady_{day}.json"),
                    help="timings file")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--settle", type=settle_arg, default="auto")
    ap.add_argument("--duration", type=float, default=0.1,
                    help="measured window, s (default 0.1: one revolution at 600 rpm)")
    ap.add_argument("--diameters-mm", default="1:9:1")
    ap.add_argument("--load-classes", default="1,2,3,5,6,7")
    ap.add_argument("--rpms", default="200:1200:200")
    ap.add_argument("--workers", type=int, default=None,
                    help="run each diameter's batch on a local Dask cluster of N single-threaded "
                         "workers instead of sharding it over --devices (gearpd_jax.cluster)")
    ap.add_argument("--scheduler", default=None, help="or on the Dask cluster at this address")
    a = ap.parse_args()
    from gearpd_jax import cluster

    try:
        distributed = cluster.check_options(a.workers, a.scheduler, workers_flag="--workers",
                                            scheduler_flag="--scheduler")
    except ValueError as err:
        ap.error(str(err))
    if distributed:
        a.devices = 1  # each worker is one single-threaded process with one host device
    if a.devices > 1:
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={a.devices}".strip()
    t_start = time.perf_counter()
    import jax

    from gearpd_jax.cli.options import parse_range
    from gearpd_jax.design.sweeps import sweep
    from gearpd_jax.engine import build as _native

    os.makedirs(a.out_dir, exist_ok=True)
    ds = parse_range(a.diameters_mm, "--diameters-mm")
    parts = [("rpm_sweep_lc4", parse_range(a.rpms, "--rpms"), 4)]
    parts += [(f"lc{int(lc)}_600rpm", [600.0], int(lc)) for lc in parse_range(a.load_classes, "--load-classes")]
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.platform(),
            "cpus": os.cpu_count(), "devices": len(jax.devices()), "jax": jax.__version__,
            "native_kernel": _native.available(), "seeds": a.seeds, "settle_s": a.settle,
            "duration_s": a.duration, "diameters_mm": ds, "load_average_start": os.getloadavg()[0]}
    meta.update(workers=a.workers, scheduler=a.scheduler)
    timings = []
    with cluster.connect(a.workers, a.scheduler) as client:
        for name, rpms, lc in parts:
            t0 = time.perf_counter()
            c0 = time.process_time()
            rows = sweep(os.path.join(a.out_dir, f"{name}.csv"), rpms, ds, load_class=lc,
                         excitation="gear", seeds=a.seeds, settle=a.settle, duration=a.duration,
                         client=client)
            timings.append({"part": name, "cases": len(rows), "wall_s": time.perf_counter() - t0,
                            "cpu_s": time.process_time() - c0, "load_average": os.getloadavg()[0]})
            print(json.dumps(timings[-1]), flush=True)
    total = time.perf_counter() - t_start
    out = {"meta": meta, "parts": timings, "total_wall_s": total,
           "cases": sum(t["cases"] for t in timings)}
    with open(a.json, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"study: {out['cases']} cases in {total / 60:.1f} min wall "
          f"({len(jax.devices())} devices)", file=sys.stderr)


if __name__ == "__main__":
    main()
