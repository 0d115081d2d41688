"""Is the engine's pathwise tangent the derivative of the long-window mean at steady state? A
check against the ensemble finite difference on the same packings.

Settled beds are locked (a neutral Lyapunov spectrum: seed 0's 4-5 mm beds) or rattling (about
+800 to +2 100 1/s: other 5 mm seeds, 3 and 2 mm; benchmarks/lyapunov.py). Where nothing grows,
a tangent over the whole measured window stays bounded, and what is left of the windowed
estimator's bias is what it ignores: how the design moves the settled state the window starts
from. The restitution e is the design variable that changes no geometry (no resized spheres, no
new overlaps at the window start), so it isolates that question. ``--window-scan`` measures how
the parameter tangent grows with the window instead.

For each diameter: ``fd`` (central, 5 % step, common packings; each side settles on its own) and
``windowed`` with one window over the whole measured window and with the default 4 windows of
10 blocks (tangents from the settled state held fixed), all on the same seeds, settle and window.

    python benchmarks/steady_gradient_check.py [--diameters-mm 5,3] [--seeds 8] [--out FILE]

Writes ``benchmarks/results/steady_gradient_check_<date>.json`` (or ``--out``) after each
estimate.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time

from gearpd_jax import setup_jax
from gearpd_jax.outputs import check_result_file

setup_jax()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--diameters-mm", default="5")
    p.add_argument("--vary", default="restitution")
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--fill", type=float, default=0.6,
                   help="filling rate ψ (a value giving a whole count has no partial slot)")
    p.add_argument("--rpm", type=float, default=600.0)
    p.add_argument("--duration", type=float, default=0.1, help="measured window, s")
    p.add_argument("--window-scan", default=None, metavar="B1,B2,…",
                   help="instead of the three estimators: the windowed tangent over one window "
                        "of each of these many pair-list blocks from the settled state (how the "
                        "parameter tangent grows with the horizon)")
    p.add_argument("--out", default=os.path.join(
        os.path.dirname(__file__), "results", f"steady_gradient_check_{datetime.date.today()}.json"))
    a = p.parse_args(argv)
    try:
        check_result_file(a.out)
    except ValueError as err:
        p.error(str(err))
    from gearpd_jax.design.estimators import estimate_gradient
    from gearpd_jax.design.objective import DesignSpec, pilot_settle, prepare

    vary = tuple(a.vary.split(","))
    rows: list = []
    for d in (float(v) for v in a.diameters_mm.split(",")):
        spec0 = DesignSpec(rpm=a.rpm, seeds=tuple(range(a.seeds)), duration=a.duration)
        x = (d, a.fill, 0.7)
        settle = pilot_settle(spec0, x)  # one settle for every estimator: like with like
        spec = DesignSpec(rpm=a.rpm, seeds=spec0.seeds, duration=a.duration, settle=settle)
        meas_blocks = prepare(spec, [x]).meas_blocks
        runs = [("fd", {}), ("windowed", {"window_blocks": meas_blocks, "windows": 1}),
                ("windowed", {})]
        if a.window_scan:
            runs = [("windowed", {"window_blocks": int(b), "windows": 1})
                    for b in a.window_scan.split(",")]
        for name, opts in runs:
            t0 = time.perf_counter()
            est = estimate_gradient(name, spec, x, vary, **opts)
            row = {"diameter_mm": d, "fill": a.fill, "rpm": a.rpm, "estimator": name,
                   "options": opts,
                   "seeds": a.seeds, "settle_s": settle, "duration_s": a.duration,
                   "value_J_per_cycle": est.value, "value_stderr": est.value_stderr,
                   "vary": list(vary), "grad": [float(g) for g in est.grad],
                   "stderr": [float(s) for s in est.stderr],
                   "samples": None if est.samples is None else
                   [[float(v) for v in s] for s in est.samples],
                   "cost_simulation_equivalents": est.cost, "wall_s": time.perf_counter() - t0}
            rows.append(row)
            print(json.dumps({k: row[k] for k in ("diameter_mm", "estimator", "options", "grad",
                                                  "stderr", "value_J_per_cycle", "wall_s")}),
                  flush=True)
            with open(a.out, "w") as fh:
                json.dump({"command": " ".join(sys.argv), "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
