"""Wall time of a grid of cases: one after another, and on a local Dask cluster of N workers.

    python benchmarks/cluster.py [--workers 2] [--diameters-mm 4,5,6] [--seeds 2]
                                 [--settle 0.02] [--duration 0.02] [--out FILE]

Both runs start cold (fresh files; the serial run in this process, each worker in its own
process, so both pay their compilations) and must give the same rows (timing fields aside);
the script refuses to report a speed-up otherwise. Writes
``benchmarks/results/cluster_<date>.json`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import tempfile
import time

from gearpd_jax import setup_jax
from gearpd_jax.outputs import check_result_file

_TIMING = ("wall_time_s", "wall_parts_s", "compile_time_s", "particle_steps_per_s")


def _physics(row) -> str:
    return json.dumps({k: v for k, v in row.items() if k not in _TIMING}, sort_keys=True,
                      default=float)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--diameters-mm", default="4,5,6")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--settle", type=float, default=0.02)
    p.add_argument("--duration", type=float, default=0.02)
    p.add_argument("--out", default=os.path.join(
        os.path.dirname(__file__), "results", f"cluster_{datetime.date.today()}.json"))
    a = p.parse_args(argv)
    try:
        check_result_file(a.out)
    except ValueError as err:
        p.error(str(err))
    setup_jax()
    import gearpd_jax as gp
    from gearpd_jax.design.cases import run_cases

    cfgs = [gp.SimulationConfig(diameter_mm=float(d), seed=s, settle=a.settle,
                                duration=a.duration)
            for d in a.diameters_mm.split(",") for s in range(a.seeds)]
    walls, rows = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, kw in (("serial", {}), (f"workers={a.workers}", {"workers": a.workers})):
            t0 = time.perf_counter()
            rows[name] = run_cases(cfgs, out=os.path.join(tmp, f"{len(walls)}.jsonl"),
                                   progress=False, **kw)
            walls[name] = time.perf_counter() - t0
            print(f"{name}: {len(cfgs)} cases in {walls[name]:.1f} s", file=sys.stderr)
    serial, dist = rows.values()
    same = [_physics(r) for r in serial] == [_physics(r) for r in dist]
    if not same:
        print("cluster: the cluster's rows differ from the serial rows", file=sys.stderr)
        return 1
    result = {
        "command": " ".join(sys.argv), "date": str(datetime.date.today()),
        "cpus": os.cpu_count(), "cases": len(cfgs),
        "case_wall_s": [round(float(r["wall_time_s"]), 2) for r in serial],
        "wall_s": {k: round(v, 2) for k, v in walls.items()},
        "speedup": round(walls["serial"] / walls[f"workers={a.workers}"], 3),
        "rows_identical": same,
    }
    print(json.dumps(result))
    with open(a.out, "w") as fh:
        json.dump(result, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
