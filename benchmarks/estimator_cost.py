"""Wall time and simulation-equivalents of each gradient estimator as a user runs it
(``gearpd gradient --json``, one fresh process per estimator, compilation included), on the
case of a steady-state reference (``benchmarks/steady_gradient_reference.py``), with each
estimate's error against that reference.

    python benchmarks/estimator_cost.py --reference DIR [--estimators fd:0.1,windowed]
        [--vary restitution,friction] [--seeds 4] [--out FILE.json]

``--estimators``: a comma list of ``fd[:STEP]``, ``spsa[:STEP]``, ``windowed[:frozen|transported]``.
Every run uses the reference's design, operating point, settle (fixed: the reference's, so that
every estimator measures the same windows) and window. The figures: ``wall_s`` (the estimate,
in the process), the process's wall (start-up and compilation included),
``cost_simulation_equivalents`` (the estimator's own count: a member's forward evaluation = 1),
``wall_s / (cost × seeds)`` against the fd run's, and per variable (gradient − reference) /
|reference| with the estimate's s.e. in the same unit. One ensemble per estimator is one draw:
its error is not its rmse (that is the reference study's table); the wall times are the point.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

from gearpd_jax.outputs import check_result_file


def _runs(text):
    out = []
    for item in text.split(","):
        name, _, arg = item.strip().partition(":")
        if name not in ("fd", "spsa", "windowed"):
            raise ValueError(f"--estimators: unknown estimator {name!r} (fd, spsa, windowed)")
        extra = []
        if arg and name in ("fd", "spsa"):
            extra = ["--step-rel", arg]
        elif arg:
            extra = ["--window-start", arg]
        out.append((item.strip(), name, extra))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reference", required=True,
                   help="result folder of benchmarks/steady_gradient_reference.py")
    p.add_argument("--estimators", default="fd:0.1,windowed")
    p.add_argument("--vary", default="restitution,friction")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--out", default=None, help="result JSON (default: DIR/estimator_cost.json)")
    a = p.parse_args(argv)
    runs = _runs(a.estimators)
    path = a.out or os.path.join(a.reference, "estimator_cost.json")
    check_result_file(path)  # before the runs, not after them
    with open(os.path.join(a.reference, "summary.json")) as fh:
        ref = json.load(fh)
    case = ref["case"]
    d, fill, e, mu = case["design"]
    base = [sys.executable, "-m", "gearpd_jax.cli", "gradient", "--json", "--no-progress",
            "--vary", a.vary, "--seeds", str(a.seeds), "--diameter-mm", repr(d), "--fill",
            repr(fill), "--restitution", repr(e), "--friction", repr(mu), "--rpm",
            repr(case["rpm"]), "--load-class", str(case["load_class"]), "--preset",
            case["gear_preset"], "--settle", repr(case["settle_s"]), "--duration",
            repr(case["duration_s"])]
    rows = []
    for label, name, extra in runs:
        cmd = base + ["--estimator", name] + extra
        print(f"estimator_cost: {label}: {' '.join(cmd[2:])}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        wall_process = time.perf_counter() - t0
        if r.returncode != 0:
            print(r.stderr, file=sys.stderr)
            raise SystemExit(f"estimator_cost: {label} failed (exit {r.returncode})")
        out = json.loads(r.stdout)
        errors = {}
        for v, g in out["gradient"].items():
            rv = ref["variables"].get(v, {}).get("reference")
            if rv:
                se = out["stderr"][v]
                errors[v] = {"reference": rv, "error_over_ref": (g - rv) / abs(rv),
                             "stderr_over_ref": None if se is None else se / abs(rv)}
        rows.append({"label": label, "estimator": name, "options": out["estimator_options"],
                     "wall_s": out["wall_s"], "wall_process_s": wall_process,
                     "cost_simulation_equivalents": out["cost_simulation_equivalents"],
                     "wall_s_per_member_equivalent": out["wall_s"] / (
                         out["cost_simulation_equivalents"] * a.seeds),
                     "gradient": out["gradient"], "stderr": out["stderr"], "errors": errors,
                     "value": out["value"], "settle_s": out["settle_s"]})
        print(f"  wall {out['wall_s']:.0f} s (process {wall_process:.0f} s), "
              f"{out['cost_simulation_equivalents']:.3g} sim-eq", file=sys.stderr, flush=True)
    fd = next((r for r in rows if r["estimator"] == "fd"), None)
    print(f"{'estimator':<22} {'wall (s)':>9} {'process':>8} {'sim-eq':>7} {'s/member-eq':>11}"
          f" {'wall / fd':>9}  per variable: (g − ref)/|ref| ± s.e./|ref|")
    for r in rows:
        ratio = r["wall_s"] / fd["wall_s"] if fd else float("nan")
        errs = "  ".join(f"{v} {x['error_over_ref']:+.2f} ± {x['stderr_over_ref'] or float('nan'):.2f}"
                         for v, x in r["errors"].items())
        print(f"{r['label']:<22} {r['wall_s']:9.0f} {r['wall_process_s']:8.0f} "
              f"{r['cost_simulation_equivalents']:7.3g} {r['wall_s_per_member_equivalent']:11.1f}"
              f" {ratio:9.2f}  {errs}")
    with open(path, "w") as fh:
        json.dump({"case": case, "vary": a.vary.split(","), "seeds": a.seeds, "runs": rows,
                   "command": " ".join(["benchmarks/estimator_cost.py", *(argv or sys.argv[1:])]),
                   "machine": platform.platform(), "cpus": os.cpu_count(),
                   "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}, fh, indent=2)
        fh.write("\n")
    print(f"estimator_cost: wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
