"""Bias and variance of the long-horizon gradient estimators as ensemble size and window change.
Not a test: prints a table and writes benchmarks/results/gradient_ensembles.json.

One pool of M packings (seeds 0…M−1) is run once per estimator setting; every estimator used here
is a mean over members (``GradientEstimate.samples``, one row per seed), so the estimate of an
ensemble of S members is the mean of S rows. For S in ``--ensembles`` the pool is split into
M/S disjoint sub-ensembles; the table gives, per estimator setting and variable:

* ``bias``: mean over the whole pool minus the reference (same seeds: common random packings);
* ``sd_seed``: standard deviation of one member's gradient; ``se(S) = sd_seed/√S``;
* ``sd_sub(S)``: the measured spread of the M/S disjoint sub-ensemble estimates (checks 1/√S);
* ``rmse(S) = √(bias² + se(S)²)`` — what a user with S seeds should expect.

Reference: central differences of the whole pool's mean, one variable at a time, with the FD
step whose signal-to-noise ratio is largest among the stencils whose shared packing does not cap
the centre design's count (its own standard error is reported; capped stencils are flagged).
Estimators: ``fd`` at several relative steps, ``windowed`` at several window lengths
(``window_blocks``, 4 windows), ``spsa`` on the whole pool, and the pathwise derivative of the
whole rollout (``forward``) to show its growth.

    python benchmarks/gradient_ensembles.py                      # ≈ 10–15 min on 2 cores
    python benchmarks/gradient_ensembles.py --seeds 8 --ensembles 1,2,4,8 --window-blocks 1,5 \
        --settle 2e-3 --duration 4e-3
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

import numpy as np

from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.design import estimators as E
from gearpd_jax.design import objective as D

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def _ints(s):
    return [int(v) for v in s.split(",") if v]


def _floats(s):
    return [float(v) for v in s.split(",") if v]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=32, help="pool size M (packings)")
    p.add_argument("--ensembles", default="1,2,4,8,16,32", help="sub-ensemble sizes S (divide M)")
    p.add_argument("--settle", type=float, default=5e-3, help="settling time, s")
    p.add_argument("--duration", type=float, default=1e-2, help="measurement window, s")
    p.add_argument("--diameter-mm", type=float, default=4.0)
    p.add_argument("--fill", type=float, default=0.6)
    p.add_argument("--restitution", type=float, default=0.7)
    p.add_argument("--hole-depth-mm", type=float, default=15.0)
    p.add_argument("--excitation", default="gear")
    p.add_argument("--vary", default="diameter,fill,restitution")
    p.add_argument("--fd-steps", default="0.005,0.01,0.02,0.05,0.1", help="relative FD steps")
    p.add_argument("--window-blocks", default="1,5,20,100", help="windowed: blocks per window")
    p.add_argument("--spsa-directions", default="4,8")
    p.add_argument("--no-pathwise", action="store_true", help="skip the whole-rollout jvp")
    p.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                 "gradient_ensembles.json"))
    a = p.parse_args(argv)
    vary = tuple(a.vary.split(","))
    ens = _ints(a.ensembles)
    for s in ens:
        if s < 1 or a.seeds % s:
            raise ValueError(f"--ensembles: {s} does not divide the pool of {a.seeds} seeds")
    x = (a.diameter_mm, a.fill, a.restitution)
    cfg = {"hole_depth_mm": a.hole_depth_mm, "overlap_smoothing": 1e-8}
    spec = D.DesignSpec(rpm=600, excitation=a.excitation, seeds=tuple(range(a.seeds)),
                        settle=a.settle, duration=a.duration, config=cfg)
    runs = []  # (estimator, params, GradientEstimate, wall)

    def run(kind, params, vary_one=None, **opts):
        t0 = time.perf_counter()
        est = E.estimate_gradient(kind, spec, x, (vary_one,) if vary_one else vary, **opts)
        wall = time.perf_counter() - t0
        runs.append((kind, params, est, wall))
        g = ", ".join(f"{v} {est.grad[i]:+.3e} ± {est.stderr[i]:.1e}" for i, v in enumerate(est.vary))
        print(f"[{time.strftime('%H:%M:%S')}] {kind} {params}: {g} (cost {est.cost:.1f}, "
              f"{wall:.0f} s)", file=sys.stderr, flush=True)
        return est

    # FD one variable at a time: a joint stencil shares one packing sized for its largest
    # sphere, so a large diameter step would cap the counts of the fill/restitution designs too.
    def capped(h, v):
        k = E.INDEX[v]
        designs = [x] + [tuple(xi + (s * h * abs(xi) if i == k else 0.0) for i, xi in enumerate(x))
                         for s in (1, -1)]
        prep = D.prepare(spec, designs)
        n0 = D.continuous_count(x[0] * 1e-3, x[1], prep.hole_radius, prep.hole_depth, prep.bed_fraction)
        return bool(prep.n_cap < float(n0)), float(prep.n_cap)

    for h in _floats(a.fd_steps):
        for v in vary:
            cap, n_cap = capped(h, v)
            run("fd", {"h_rel": h, "variable": v, "centre_capped": cap, "n_cap": n_cap}, h_rel=h,
                vary_one=v)
    for wb in _ints(a.window_blocks):
        run("windowed", {"window_blocks": wb, "windows": 4}, window_blocks=wb, windows=4)
    for nd in _ints(a.spsa_directions):
        if len(vary) > 1:
            run("spsa", {"c_rel": 0.1, "directions": nd}, c_rel=0.1, directions=nd)
    if not a.no_pathwise:
        run("forward", {"horizon": "settle+window"})

    ref = {}
    for v in vary:  # uncapped FD of this variable with the best signal-to-noise ratio
        fds = [(p_, e) for k, p_, e, _ in runs
               if k == "fd" and p_["variable"] == v and not p_["centre_capped"]]
        if not fds:
            raise SystemExit(f"no uncapped FD stencil for {v}: use smaller --fd-steps")
        p_, e = max(fds, key=lambda pe: abs(pe[1].grad[0]) / max(pe[1].stderr[0], 1e-300))
        ref[v] = {"grad": float(e.grad[0]), "stderr": float(e.stderr[0]), "h_rel": p_["h_rel"]}

    rows = []
    for kind, params, est, wall in runs:
        row = {"estimator": kind, **params, "cost": est.cost, "wall_s": wall, "value": est.value,
               "grad": dict(zip(est.vary, map(float, est.grad))),
               "stderr": dict(zip(est.vary, map(float, est.stderr))), "per_variable": {}}
        for i, v in enumerate(est.vary):
            bias = float(est.grad[i] - ref[v]["grad"])
            pv = {"bias": bias, "relative_bias": bias / abs(ref[v]["grad"])}
            if est.samples is not None:
                smp = np.asarray(est.samples)[:, i]
                sd = float(smp.std(ddof=1))
                pv["sd_seed"] = sd
                pv["by_ensemble"] = []
                for s in ens:
                    sub = smp.reshape(a.seeds // s, s).mean(axis=1)
                    se = sd / math.sqrt(s)
                    pv["by_ensemble"].append({
                        "S": s, "se": se,
                        "sd_sub": float(sub.std(ddof=1)) if len(sub) > 1 else None,
                        "rmse": math.sqrt(bias ** 2 + se ** 2),
                        "relative_rmse": math.sqrt(bias ** 2 + se ** 2) / abs(ref[v]["grad"]),
                        "sign_agreement": float(np.mean(np.sign(sub) == np.sign(ref[v]["grad"]))),
                    })
            row["per_variable"][v] = pv
        rows.append(row)

    out = {"case": {"design": x, "vary": vary, "pool_seeds": a.seeds, "ensembles": ens,
                    "settle_s": a.settle, "duration_s": a.duration, "config": cfg, "rpm": 600,
                    "excitation": a.excitation},
           "reference_fd": ref, "rows": rows, "command": " ".join(sys.argv),
           "machine": platform.platform(), "cpus": os.cpu_count(),
           "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(out, fh, indent=2)

    print("reference: " + ", ".join(f"{v} {r['grad']:+.3e} ± {r['stderr']:.1e} (fd h_rel "
                                      f"{r['h_rel']})" for v, r in ref.items()))
    print("| estimator | setting | variable | cost | bias/|ref| | sd_seed/|ref| | "
          + " | ".join(f"rmse/|ref| S={s}" for s in ens) + " |")
    print("|" + "---|" * (6 + len(ens)))
    for row in rows:
        setting = ", ".join(f"{k}={row[k]}" for k in ("h_rel", "window_blocks", "directions",
                                                       "horizon") if k in row)
        if row.get("centre_capped"):
            setting += f" (capped at {row['n_cap']:g}: the stencil's packing)"
        for v, pv in row["per_variable"].items():
            r = abs(ref[v]["grad"])
            sd = f"{pv['sd_seed'] / r:.2f}" if "sd_seed" in pv else "–"
            rm = (" | ".join(f"{b['relative_rmse']:.2f}" for b in pv["by_ensemble"])
                  if "by_ensemble" in pv else " | ".join("–" for _ in ens))
            print(f"| {row['estimator']} | {setting} | {v} | {row['cost']:.1f} | "
                  f"{pv['relative_bias']:+.2f} | {sd} | {rm} |")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
