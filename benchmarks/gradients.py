"""Bias and variance of the gradient estimators against central finite differences of the
ensemble-mean objective. Not a test: writes benchmarks/results/gradients.json.

Reference: central differences of the ensemble mean with common random packings at the largest
step (the one whose standard error is smallest relative to the signal), for each variable. Each
estimator's estimate, standard error, bias (estimate − reference) and cost in
simulation-equivalents are recorded, for several FD steps, windowed-differentiation window
lengths, SPSA direction counts, and the pathwise (forward / reverse) derivative of the whole
rollout at short and longer horizons.

    python benchmarks/gradients.py                 # small case (a few minutes on 2 cores)
    python benchmarks/gradients.py --seeds 8 --duration 0.01 --settle 0.005
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.design import estimators as E
from gearpd_jax.design import objective as D

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--settle", type=float, default=1.5e-3)
    p.add_argument("--duration", type=float, default=2e-3)
    p.add_argument("--diameter-mm", type=float, default=4.0)
    p.add_argument("--hole-depth-mm", type=float, default=15.0)
    p.add_argument("--vary", default="restitution")
    p.add_argument("--fd-steps", default="0.05,0.1,0.25")
    p.add_argument("--windows", default="2,4")
    p.add_argument("--pathwise-durations", default="3e-4")
    p.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "gradients.json"))
    a = p.parse_args(argv)
    vary = tuple(a.vary.split(","))
    x = (a.diameter_mm, 0.6, 0.7)
    cfg = {"hole_depth_mm": a.hole_depth_mm, "overlap_smoothing": 1e-8}
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=tuple(range(a.seeds)), settle=a.settle,
                        duration=a.duration, config=cfg)
    rows = []

    def rec(kind, params, est, wall):
        row = {"estimator": kind, **params, "value": est.value, "grad": dict(zip(vary, map(float, est.grad))),
               "stderr": dict(zip(vary, map(float, est.stderr))), "cost": est.cost, "wall_s": wall}
        rows.append(row)
        print(json.dumps(row), flush=True)

    for h in map(float, a.fd_steps.split(",")):
        t0 = time.perf_counter()
        rec("fd", {"h_rel": h}, E.estimate_gradient("fd", spec, x, vary, h_rel=h), time.perf_counter() - t0)
    for wb in map(int, a.windows.split(",")):
        t0 = time.perf_counter()
        est = E.estimate_gradient("windowed", spec, x, vary, window_blocks=wb, windows=4)
        rec("windowed", {"window_blocks": wb, "windows": 4}, est, time.perf_counter() - t0)
    t0 = time.perf_counter()
    rec("spsa", {"c_rel": 0.1, "directions": 4},
        E.estimate_gradient("spsa", spec, x, vary, c_rel=0.1, directions=4), time.perf_counter() - t0)
    # pathwise derivative of the whole rollout (no settling: from the packing) vs FD at that horizon
    for dur in map(float, a.pathwise_durations.split(",")):
        sp = D.DesignSpec(rpm=600, excitation="sine", seeds=tuple(range(a.seeds)), settle=a.settle,
                          duration=dur, config=cfg)
        for mode in ("forward", "reverse"):
            t0 = time.perf_counter()
            rec(mode, {"duration_s": dur}, E.estimate_gradient(mode, sp, x, vary), time.perf_counter() - t0)
        t0 = time.perf_counter()
        rec("fd", {"h_rel": 1e-6, "duration_s": dur}, E.estimate_gradient("fd", sp, x, vary, h_rel=1e-6),
            time.perf_counter() - t0)
    # reference: the FD step with the best signal-to-noise ratio per variable
    fds = [r for r in rows if r["estimator"] == "fd" and "duration_s" not in r]
    ref = {}
    for v in vary:
        best = max(fds, key=lambda r: abs(r["grad"][v]) / max(r["stderr"][v], 1e-300))
        ref[v] = {"grad": best["grad"][v], "stderr": best["stderr"][v], "h_rel": best["h_rel"]}
    for r in rows:
        if "duration_s" not in r:
            r["bias"] = {v: r["grad"][v] - ref[v]["grad"] for v in vary}
    out = {"case": {"design": x, "vary": vary, "seeds": a.seeds, "settle_s": a.settle,
                    "duration_s": a.duration, "config": cfg, "rpm": 600, "excitation": "sine"},
           "reference_fd": ref, "rows": rows, "machine": platform.platform(), "cpus": os.cpu_count()}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
