"""Throughput of the pure-JAX path batched over speeds × seeds (the path a GPU runs).

For each bed size N (set by the sphere diameter in the 15 × 30 mm hole, ψ 0.6), each batch size
B (members = speeds × seeds, the speeds spread over 200–1 200 rpm) and each precision, one design
is evaluated by :func:`gearpd_jax.design.batch.evaluate_speeds` as one ``vmap`` over all B
members (``chunk=B``) on the pure-JAX kernel (``GEARPD_KERNEL=jax``: jax-md's neighbour lists, no
C++), sine excitation (no gear table to solve), a fixed settle and window. Reported per case:
compile + first run, then the best of ``--repeats`` compiled runs, particle-steps per second
(B · N · steps / run time) and XLA's compiled memory per member where the backend reports it.

    python benchmarks/batched_sweep.py                          # CPU: N ≈ 45, B 1–64
    python benchmarks/batched_sweep.py --diameters-mm 4.33,2.3,1.07 --batches 64,256,1024 \\
        --precisions 32,64 --out benchmarks/results/gpu-<date>.json   # what benchmarks/gpu.sh runs

Not a test: numbers depend on the machine and on what else runs on it. Writes
``benchmarks/results/batched_sweep_<date>.json`` (or ``--out``) after every case, so a run cut
short keeps what it measured.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time

os.environ.setdefault("GEARPD_KERNEL", "jax")  # the pure-JAX path, before anything resolves it

from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.outputs import check_result_file  # noqa: E402

setup_jax()


def run_case(d_mm: float, batch: int, precision: int, seeds: int, settle: float,
             duration: float, repeats: int) -> dict:
    import jax
    import numpy as np

    from gearpd_jax.design import batch as B
    from gearpd_jax.design.objective import DesignSpec

    n_speeds = max(1, batch // seeds)
    rpms = np.linspace(200.0, 1200.0, n_speeds).tolist()
    spec = DesignSpec(rpm=rpms[0], excitation="sine", seeds=tuple(range(min(seeds, batch))),
                      settle=settle, duration=duration, config={"precision": precision})
    design = (d_mm, 0.6, 0.7)
    settings = B.speed_settings(spec, rpms, design)
    t0 = time.perf_counter()
    sb = B.prepare_speeds(spec, rpms, [design], settings=settings)
    t_prep = time.perf_counter() - t0
    members = len(rpms) * len(spec.seeds)

    def once():
        t = time.perf_counter()
        ev = B.evaluate_speeds(spec, rpms, *design, settings=settings, batch=sb, chunk=members,
                               devices=1)
        return ev, time.perf_counter() - t

    ev, first = once()
    best = min(once()[1] for _ in range(repeats))
    n = sb.template.model.n
    steps = (sb.template.settle_blocks + sb.template.meas_blocks) * sb.template.model.rebuild_every
    return {"diameter_mm": d_mm, "n_particles": int(n), "members": members, "speeds": len(rpms),
            "seeds": len(spec.seeds), "precision": precision, "steps": int(steps),
            "dt_s": float(sb.template.model.dt), "prepare_s": round(t_prep, 3),
            "compile_and_first_run_s": round(first, 3), "run_s": round(best, 4),
            "particle_steps_per_s": members * n * steps / best,
            "mean_dissipated_per_cycle_J": float(np.mean(ev.dissipated_per_cycle_J)),
            "backend": jax.default_backend(), "device": str(jax.devices()[0])}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--diameters-mm", default="4.33", help="comma list (4.33 / 2.3 / 1.07 mm: N ≈ 45 / 300 / 3 000 at ψ 0.6)")
    p.add_argument("--batches", default="1,4,16,64", help="members per batch, comma list")
    p.add_argument("--precisions", default="64,32")
    p.add_argument("--seeds", type=int, default=4, help="seeds per speed (members = speeds × seeds)")
    p.add_argument("--settle", type=float, default=5e-4)
    p.add_argument("--duration", type=float, default=1e-3)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", default=os.path.join(
        os.path.dirname(__file__), "results", f"batched_sweep_{datetime.date.today()}.json"))
    a = p.parse_args(argv)
    try:
        check_result_file(a.out)
    except ValueError as err:
        p.error(str(err))
    rows: list = []
    meta = {"command": " ".join(sys.argv), "date": str(datetime.date.today()),
            "host": platform.node(), "cpus": os.cpu_count(),
            "kernel": os.environ.get("GEARPD_KERNEL")}
    for d in (float(x) for x in a.diameters_mm.split(",")):
        for prec in (int(x) for x in a.precisions.split(",")):
            for b in (int(x) for x in a.batches.split(",")):
                try:
                    row = run_case(d, b, prec, a.seeds, a.settle, a.duration, a.repeats)
                except Exception as err:  # noqa: BLE001 (an out-of-memory batch is a result too)
                    row = {"diameter_mm": d, "members": b, "precision": prec,
                           "error": f"{type(err).__name__}: {str(err).splitlines()[0][:300]}"}
                rows.append(row)
                print(json.dumps(row), flush=True)
                with open(a.out, "w") as fh:
                    json.dump(dict(meta, rows=rows), fh, indent=1)
    print(f"batched_sweep: wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
