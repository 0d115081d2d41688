"""Steady state: does the fast path (a shared settled bed) give the statistics of a long settle?

For each diameter and seed, three ways to the steady state at the target speed, each measured over
the same window (default one revolution at 600 rpm, 24 mesh periods, so the gravity swing of the
full frame averages out of every figure):

* ``long``: a fixed settle of ``--long-settle`` s from the random packing (the reference);
* ``auto``: ``settle="auto"`` from the random packing;
* ``shared``: the bed settled (``auto``) at ``--source-rpm`` and measured there, then the target
  speed started from its final state with ``settle="auto"`` (``run_cases(share_settle=True)``).

Prints and writes (``--out``) per diameter the ensemble mean ± s.e. of the dissipation per mesh
cycle of each way, the settle times, the stationarity flags, the wall time per case, and whether
``auto`` and ``shared`` agree with ``long`` within two combined standard errors.

    python benchmarks/steady_state.py --diameters-mm 3,4,5 --seeds 4 [--workers N | --scheduler ADDRESS]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import time

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def _stats(rows):
    x = np.array([r["dissipated_per_cycle_J"] for r in rows])
    se = float(x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan
    return {"mean_J": float(x.mean()), "stderr_J": se, "per_seed_J": x.tolist(),
            "settle_s": [r["settle_s"] for r in rows], "steady": [r["steady"] for r in rows],
            "wall_s_per_case": float(np.mean([r["wall_time_s"] for r in rows]))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--diameters-mm", default="3,4,5")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--rpm", type=float, default=600.0)
    p.add_argument("--source-rpm", type=float, default=400.0)
    p.add_argument("--load-class", type=int, default=4)
    p.add_argument("--preset", default="physical")
    p.add_argument("--long-settle", type=float, default=0.15, help="reference settle, s")
    p.add_argument("--duration", type=float, default=0.1, help="measured window, s")
    p.add_argument("--out", default=f"benchmarks/results/steady_state_shared_{datetime.date.today()}.json")
    p.add_argument("--workers", type=int, default=None,
                   help="run the cases on a local Dask cluster of N worker processes")
    p.add_argument("--scheduler", default=None, help="or on the Dask cluster at this address")
    a = p.parse_args(argv)
    from gearpd_jax import cluster

    flags = dict(workers_flag="--workers", scheduler_flag="--scheduler")
    try:
        cluster.check_options(a.workers, a.scheduler, **flags)
    except ValueError as err:
        p.error(str(err))
    with cluster.connect(a.workers, a.scheduler, **flags) as client:
        return _run(a, client)


def _run(a, client):
    ds = [float(v) for v in a.diameters_mm.split(",")]
    base = dict(load_class=a.load_class, gear_preset=a.preset, duration=a.duration)
    out = {"args": vars(a), "diameters": {}}
    tmp = a.out + ".rows"
    os.makedirs(tmp, exist_ok=True)
    for d in ds:
        res = {}
        t0 = time.perf_counter()
        cfg = [gp.SimulationConfig(diameter_mm=d, rpm=a.rpm, seed=s, **base) for s in range(a.seeds)]
        res["long"] = gp.run_cases([c.replace(settle=a.long_settle) for c in cfg],
                                   out=f"{tmp}/long_{d:g}.jsonl", progress=False, client=client)
        res["auto"] = gp.run_cases(cfg, out=f"{tmp}/auto_{d:g}.jsonl", progress=False,
                                   client=client)
        pairs = [c for s in range(a.seeds) for c in (cfg[s].replace(rpm=a.source_rpm), cfg[s])]
        rows = gp.run_cases(pairs, out=f"{tmp}/shared_{d:g}.jsonl", progress=False,
                            share_settle=True, client=client)
        res["source"] = [r for r in rows if r["rpm"] == a.source_rpm]
        res["shared"] = [r for r in rows if r["rpm"] == a.rpm]
        st = {k: _stats(v) for k, v in res.items()}
        ref = st["long"]
        for k in ("auto", "shared"):
            comb = math.hypot(ref["stderr_J"], st[k]["stderr_J"])
            st[k]["ratio_to_long"] = st[k]["mean_J"] / ref["mean_J"]
            st[k]["agrees_with_long_2se"] = bool(abs(st[k]["mean_J"] - ref["mean_J"]) <= 2 * comb)
        st["starts"] = [r.get("start") for r in res["shared"]]
        st["wall_s"] = time.perf_counter() - t0
        out["diameters"][f"{d:g}"] = st
        print(f"{d:g} mm: " + "; ".join(
            f"{k} {st[k]['mean_J']:.3e} ± {st[k]['stderr_J']:.1e} J/cycle (settle "
            f"{np.mean(st[k]['settle_s']):.3f} s, steady {st[k]['steady']}, "
            f"{st[k]['wall_s_per_case']:.0f} s/case)" for k in ("long", "auto", "shared", "source"))
            + f"; auto/long {st['auto']['ratio_to_long']:.2f} "
            f"(agree: {st['auto']['agrees_with_long_2se']}), shared/long "
            f"{st['shared']['ratio_to_long']:.2f} (agree: {st['shared']['agrees_with_long_2se']})",
            flush=True)
        with open(a.out, "w") as fh:
            json.dump(out, fh, indent=1, default=float)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
