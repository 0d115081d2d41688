"""Wall time of a grid of cases, or of a design search, in this process and on a local Dask
cluster of N workers.

    python benchmarks/cluster.py [--workers 2] [--diameters-mm 4,5,6] [--seeds 2]
                                 [--settle 0.02] [--duration 0.02] [--out FILE]
    python benchmarks/cluster.py --what search [--workers 2] [--diameter-mm 3] [--vary diameter,fill]
                                 [--steps 2] [--seeds 2] [--settle 0.1] [--duration 0.1] [--out FILE]

``cases``: the grid ``--diameters-mm`` × ``--seeds`` (:func:`run_cases`). ``search``: the fd
search of ``optimize`` from ``--diameter-mm`` ψ 0.6 e 0.7 over ``--vary`` for ``--steps``
iterates, its stencils (1 + 2k designs each) one task per design on the cluster. Both runs start
cold (the serial run in this process, each worker in its own process, so both pay their
compilations) and must give the same rows or iterates (timing fields aside); the script refuses
to report a speed-up otherwise. Writes ``benchmarks/results/cluster_<date>.json`` (``cases``) or
``cluster_search_<date>.json`` (or ``--out``).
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
    p.add_argument("--what", choices=("cases", "search"), default="cases")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--diameters-mm", default="4,5,6")
    p.add_argument("--diameter-mm", type=float, default=3.0, help="the search's start, mm")
    p.add_argument("--vary", default="diameter,fill")
    p.add_argument("--steps", type=int, default=2)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--settle", type=float, default=0.02)
    p.add_argument("--duration", type=float, default=0.02)
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    if a.out is None:
        stem = "cluster" if a.what == "cases" else "cluster_search"
        a.out = os.path.join(os.path.dirname(__file__), "results",
                             f"{stem}_{datetime.date.today()}.json")
    try:
        check_result_file(a.out)
    except ValueError as err:
        p.error(str(err))
    # Cold for both: the workers' persistent compilation cache starts empty (the serial run, in
    # this process, does not use one), so neither reads programs an earlier run compiled.
    os.environ["GEARPD_CACHE_DIR"] = tempfile.mkdtemp(prefix="gearpd-cluster-bench-")
    setup_jax()
    if a.what == "search":
        return _search(a)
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


def _search(a) -> int:
    from gearpd_jax import cluster
    from gearpd_jax.design.objective import DesignSpec
    from optimize._search import search

    spec = DesignSpec(seeds=tuple(range(a.seeds)), settle=a.settle, duration=a.duration)
    start = {"diameter": a.diameter_mm, "fill": 0.6, "restitution": 0.7}
    vary = tuple(a.vary.split(","))
    walls, logs = {}, {}
    keep = ("design", "objective", "gradient", "stderr", "cost", "settle_s", "stencil")
    for name, workers in (("serial", None), (f"workers={a.workers}", a.workers)):
        t0 = time.perf_counter()
        with cluster.connect(workers) as client:
            res = search(spec, start, vary, steps=a.steps, progress=False, client=client)
        walls[name] = time.perf_counter() - t0
        logs[name] = [{k: r.get(k) for k in keep} for r in res.log]
        print(f"{name}: {res.iterations} iterates, {res.cost:g} simulation-equivalents in "
              f"{walls[name]:.1f} s", file=sys.stderr)
    same = logs["serial"] == logs[f"workers={a.workers}"]
    if not same:
        print("cluster: the cluster's iterates differ from the serial ones", file=sys.stderr)
        return 1
    result = {
        "command": " ".join(sys.argv), "date": str(datetime.date.today()),
        "cpus": os.cpu_count(), "what": "search", "vary": list(vary), "steps": a.steps,
        "seeds": a.seeds, "settle_s": a.settle, "duration_s": a.duration,
        "designs_per_stencil": 1 + 2 * len(vary),
        "wall_s": {k: round(v, 2) for k, v in walls.items()},
        "speedup": round(walls["serial"] / walls[f"workers={a.workers}"], 3),
        "iterates_identical": same, "iterates": logs["serial"],
    }
    print(json.dumps({k: v for k, v in result.items() if k != "iterates"}))
    with open(a.out, "w") as fh:
        json.dump(result, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
