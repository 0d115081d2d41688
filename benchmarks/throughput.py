"""Throughput of the damper case: particle-steps per second, compile time, peak memory.

Each case runs in its own subprocess (so peak RSS is per case). Cases: N = 45, 304, 3037
(3 mm in the 15 × 10 mm hole, 2 mm in 15 × 20 mm, 1 mm in 15 × 25 mm, ψ = 0.6), in
float64 and float32. Writes ``benchmarks/results/throughput.json`` and prints a table.

    python benchmarks/throughput.py [--steps 4000] [--compare-xla-flags] [--out benchmarks/results/throughput.json]

CPU time (process_time) is reported next to wall time: on a shared machine it is the steadier
figure. ``--compare-xla-flags`` also runs each case with ``GEARPD_KEEP_XLA_FLAGS=1`` (XLA's
defaults, see gearpd_jax/_xla_flags.py). ``--compare-kernels`` also runs each case with
``GEARPD_KERNEL=jax`` (the pure-JAX contact kernel instead of the native one, see
gearpd_jax/_native).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import resource
import subprocess
import sys
import time

CASES = [  # (label, diameter_mm, hole_depth_mm, fill)
    ("N=45", 3.0, 10.0, 0.6),  # the design study's damper case: 15 × 10 mm hole, 3 mm spheres
    ("N~300", 2.0, 20.0, 0.6),
    ("N~3000", 1.0, 25.0, 0.6),
]


def run_case(diameter, depth, fill, precision, steps):
    from gearpd_jax import setup_jax

    setup_jax()  # in the case's own process: its environment decides the XLA flag
    import jax

    import gearpd_jax as gp
    from gearpd_jax.rollout import resolve_backend, run_blocks

    cfg = gp.SimulationConfig(diameter_mm=diameter, hole_depth_mm=depth, fill=fill,
                              precision=precision, excitation="sine")
    model, pos, info = gp.build(cfg)
    pairs = gp.allocate_pairs(model, pos)
    backend = resolve_backend(model)
    state = gp.initial_state(model, pos, pairs, backend=backend)
    n_blocks = max(1, steps // model.rebuild_every)
    t0 = time.perf_counter()
    run = functools.partial(run_blocks, checkpoint=True, backend=backend)
    fn = jax.jit(run, static_argnums=(2,)).lower(model, state, n_blocks).compile()
    compile_s = time.perf_counter() - t0
    state, _ = fn(model, state)  # warm-up (settles a little, too)
    jax.block_until_ready(state)
    t0, c0 = time.perf_counter(), time.process_time()
    state, _ = fn(model, state)
    jax.block_until_ready(state)
    run_s = time.perf_counter() - t0
    cpu_s = time.process_time() - c0
    n_steps = n_blocks * model.rebuild_every
    return {
        "n_particles": model.n, "precision": precision, "steps": n_steps,
        "rebuild_every": model.rebuild_every, "pair_capacity": int(state.pairs.idx.shape[1]),
        "overflow": bool(state.ledger.overflow), "dt_s": float(model.dt),
        "compile_time_s": compile_s, "run_time_s": run_s, "cpu_time_s": cpu_s,
        "particle_steps_per_s": model.n * n_steps / run_s,
        "particle_steps_per_cpu_s": model.n * n_steps / cpu_s,
        "kernel": backend.name,
        "xla_flags": os.environ.get("XLA_FLAGS", ""), "load_average_1min": os.getloadavg()[0],
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "throughput.json"))
    ap.add_argument("--precisions", default="64,32", help="comma list of 64 and/or 32")
    ap.add_argument("--compare-xla-flags", action="store_true",
                    help="run every case twice: with gearpd's XLA:CPU flag and with GEARPD_KEEP_XLA_FLAGS=1")
    ap.add_argument("--compare-kernels", action="store_true",
                    help="run every case twice: native contact kernel and GEARPD_KERNEL=jax")
    ap.add_argument("--case", nargs=4, metavar=("D", "DEPTH", "FILL", "PREC"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.case:
        d, depth, fill, prec = a.case
        print(json.dumps(run_case(float(d), float(depth), float(fill), int(prec), a.steps)))
        return
    rows = []
    variants = [("library", {})]
    if a.compare_xla_flags:
        variants.append(("keep", {"GEARPD_KEEP_XLA_FLAGS": "1"}))
    if a.compare_kernels:
        variants.append(("jax-kernel", {"GEARPD_KERNEL": "jax"}))
    for label, d, depth, fill in CASES:
        precs = [int(p) for p in a.precisions.split(",")]
        for prec, (flags, env) in ((p, v) for p in precs for v in variants):
            r = subprocess.run([sys.executable, __file__, "--steps", str(a.steps), "--case",
                                str(d), str(depth), str(fill), str(prec)], capture_output=True, text=True,
                               env={**os.environ, **env})
            if r.returncode != 0:
                print(r.stderr[-2000:], file=sys.stderr)
                continue
            row = {"case": label, "diameter_mm": d, "flags": flags,
                   **json.loads(r.stdout.strip().splitlines()[-1])}
            rows.append(row)
            print(f"{label:7s} N={row['n_particles']:5d} f{prec} {flags:10s} {row['kernel']:6s} "
                  f"{row['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s "
                  f"({row['particle_steps_per_cpu_s'] / 1e6:5.2f} M per CPU-s)  compile "
                  f"{row['compile_time_s']:5.1f} s  peak RSS {row['peak_rss_MB']:6.0f} MB  "
                  f"load {row['load_average_1min']:.1f}", flush=True)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    meta = {"date": time.strftime("%Y-%m-%d"), "machine": platform.platform(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "steps": a.steps}
    try:
        import jax

        meta["jax"] = jax.__version__
    except ImportError:
        pass
    with open(a.out, "w") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=2)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
