"""Dense and few, or light and many: the particle density under a mass budget.

Under a budget of M grams per hole the bulk bed weighs ψ φ_bed V ρ, so every density ρ has its
filling rate ψ = M / (φ_bed V ρ) on the budget. Part 1 (the grid): the design path's ensemble
dissipation per mesh cycle at densities along that curve (``--densities``), each with its own
automatic settle (the pilot of ``DesignSpec(settle="auto")``) and the window's stationarity test.
Part 2 (the search, unless ``--no-search``): ``gearpd optimize --vary density,fill
--max-added-mass-g M`` from steel at the budget's fill, the same ensemble (the fd estimator; each
iterate projected onto the budget, ``DesignProblem.project``). Both on the same seeds. Not a test.

    python benchmarks/density_under_budget.py [--rpm 600] [--diameter-mm 4] [--budget-g 15]
        [--densities 5000,7850,12000,19000] [--seeds 2] [--duration 0.05] [--steps 4]
        [--out benchmarks/results/density_under_budget_DATE.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from gearpd_jax import setup_jax
from gearpd_jax.outputs import check_result_file

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rpm", type=float, default=600.0)
    p.add_argument("--load-class", type=int, default=4)
    p.add_argument("--diameter-mm", type=float, default=4.0)
    p.add_argument("--restitution", type=float, default=0.7)
    p.add_argument("--budget-g", type=float, default=15.0, help="particle mass per hole, g")
    p.add_argument("--densities", default="5000,7850,12000,19000", help="kg/m³, comma list")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--settle", default="auto")
    p.add_argument("--duration", type=float, default=0.05, help="measured window, s")
    p.add_argument("--steps", type=int, default=4, help="search iterations (0: no search)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    out_path = args.out or time.strftime("benchmarks/results/density_under_budget_%Y-%m-%d.json")
    check_result_file(out_path)

    from gearpd_jax.design.goals import DesignProblem
    from gearpd_jax.design.objective import DesignSpec, evaluate_design
    from optimize._search import search

    settle = args.settle if args.settle == "auto" else float(args.settle)
    spec = DesignSpec(rpm=args.rpm, load_class=args.load_class, seeds=tuple(range(args.seeds)),
                      settle=settle, duration=args.duration)
    problem = DesignProblem(spec, max_added_mass_g=args.budget_g)
    d, e = args.diameter_mm, args.restitution
    base = {"diameter": d, "restitution": e, "friction": 0.3, "rolling_friction": 0.0}
    rows = []
    for rho in (float(v) for v in args.densities.split(",")):
        fill = args.budget_g / problem.mass_at_fill(1.0, {**base, "fill": 0.6, "density": rho})
        row = {"density": rho, "fill": fill}
        if not 0.2 <= fill <= 0.95:
            row["status"] = f"the budget's fill {fill:.3f} is outside [0.2, 0.95]"
            rows.append(row)
            continue
        t0 = time.perf_counter()
        ev = evaluate_design(spec, d, fill, e, 0.3, rolling_friction=0.0, rest=(rho,))
        row.update(dissipated_per_cycle_J=ev.dissipated_per_cycle_J,
                   stderr_per_cycle_J=ev.stderr_per_cycle_J, per_seed_J=ev.per_seed_J,
                   n_particles=ev.n_particles, capped=ev.capped, settle_s=ev.settle_s,
                   steady=ev.steady, mass_g=problem.added_mass_g(
                       (d, fill, e, 0.3, 0.0, rho), ev.n_particles),
                   wall_s=time.perf_counter() - t0)
        rows.append(row)
        print(f"ρ {rho:7.0f} kg/m³  ψ {fill:.3f}  N {ev.n_particles:6.1f}  "
              f"{ev.dissipated_per_cycle_J:.4g} ± {ev.stderr_per_cycle_J:.2g} J/cycle  settle "
              f"{ev.settle_s:.3f} s  steady {ev.steady}  {row['wall_s']:.0f} s", flush=True)
    result = {"what": "dissipation per mesh cycle along a mass budget's curve ψ ρ = const",
              "spec": dataclasses.asdict(spec), "diameter_mm": d, "restitution": e,
              "budget_g_per_hole": args.budget_g, "grid": rows,
              "command": "python benchmarks/density_under_budget.py "
              + " ".join(sys.argv[1:] if argv is None else argv)}
    if args.steps > 0:
        start = {**base, "fill": args.budget_g / problem.mass_at_fill(
            1.0, {**base, "fill": 0.6, "density": 7850.0}), "density": 7850.0}
        t0 = time.perf_counter()
        res = search(spec, start, ("density", "fill"), steps=args.steps, progress=False,
                     problem=problem)
        result["search"] = {"design": res.design, "value": res.value, "stderr": res.stderr,
                            "cost_simulation_equivalents": res.cost,
                            "iterations": res.iterations, "wall_s": time.perf_counter() - t0,
                            "log": res.log,
                            "constraint": problem.constraint(res.design, res.n_particles)}
        print(f"search: ρ {res.design['density']:.0f} kg/m³ ψ {res.design['fill']:.3f}: "
              f"{res.value:.4g} ± {res.stderr:.2g} J/cycle, {res.cost:g} sim-eq, "
              f"{result['search']['wall_s']:.0f} s", flush=True)
    with open(out_path, "w") as fh:
        json.dump(result, fh, indent=1, default=str)
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
