"""``gearpd gradient``: one gradient estimate of the design objective at one design point.

The options are ``gearpd optimize``'s design, model, ensemble and estimator options
(:func:`optimize._cli.add_design_arguments`); the estimate is
:func:`gearpd_jax.design.estimators.estimate_gradient`'s, with its cost in
simulation-equivalents and its wall time, so that the estimators can be compared (and a search's
first step checked) from the command line.
"""

from __future__ import annotations

import json
import math
import sys
import time

#: The unit of each design variable (the derivative's denominator).
VARIABLE_UNITS = {"diameter": "mm", "fill": "1", "restitution": "1", "friction": "1",
                  "rolling_friction": "1", "density": "kg/m^3", "hole_diameter": "mm",
                  "hole_depth": "mm", "pitch_radius": "mm", "diameter2": "mm", "mix": "1"}


def run_gradient(args) -> dict:
    """The checked options' estimate as a JSON-ready dict: ``gradient`` and ``stderr`` per
    varied variable (the objective's unit per the variable's, :data:`VARIABLE_UNITS`), ``value``
    (the objective at the design: J per mesh cycle for the dissipation), its ``value_stderr``,
    ``cost_simulation_equivalents``, ``wall_s``, ``estimator`` and the run's settings."""
    from optimize._cli import design_options, gear_hole_counts

    if len(gear_hole_counts(args)) > 1:
        raise ValueError("--gear-holes: a gradient is taken at one hole count; compare counts "
                         "with gearpd optimize --gear-holes N,N,…")
    if args.seeds < 2 and args.estimator in ("fd", "windowed"):
        raise ValueError(f"--seeds: the {args.estimator} estimator's standard error needs at "
                         f"least 2 packings, got {args.seeds}")
    spec, problem, vary, start, _rolling, step_rel, opts = design_options(args)
    from gearpd_jax import cluster
    from gearpd_jax.design.estimators import DEFAULT_STEP_REL, estimate_gradient
    from gearpd_jax.design.goals import OBJECTIVES

    x = spec.point(start)
    obj = OBJECTIVES[problem.objective]
    if not args.no_progress:
        print(f"gearpd: {args.estimator} gradient in {', '.join(vary)} at "
              + ", ".join(f"{k} {v:g}" for k, v in start.items())
              + f" ({len(spec.seeds)} packings, {len(problem.points)} operating point(s))…",
              file=sys.stderr)
    on_cluster = args.estimator in ("fd", "spsa")
    t0 = time.perf_counter()
    with cluster.connect(getattr(args, "workers", None), getattr(args, "scheduler", None),
                         workers_flag="--workers", scheduler_flag="--scheduler") as client:
        est = estimate_gradient(args.estimator, spec, x, vary, problem=problem, **opts,
                                **({"client": client} if on_cluster else {}))
    wall = time.perf_counter() - t0
    unit = obj.unit
    out = {
        "gradient": {v: float(g) for v, g in zip(vary, est.grad)},
        "stderr": {v: float(s) for v, s in zip(vary, est.stderr)},
        "units": {v: f"{unit} per {VARIABLE_UNITS[v]}" if VARIABLE_UNITS[v] != "1" else unit
                  for v in vary},
        "value": float(est.value),
        "value_stderr": float(est.value_stderr),
        "cost_simulation_equivalents": float(est.cost),
        "wall_s": wall,
        "estimator": est.estimator,
        "estimator_options": dict(opts, **({"step_rel": step_rel if step_rel is not None
                                            else DEFAULT_STEP_REL} if on_cluster else {})),
        "stencil": dict(zip(vary, est.stencil)) if est.stencil else None,
        "objective": {"name": obj.name, "unit": unit,
                      "sense": "maximise" if obj.sense > 0 else "minimise"},
        "aggregate": problem.aggregate,
        "operating_points": [{"rpm": r, "load_class": lc} for r, lc in problem.points],
        "design": {k: float(v) for k, v in start.items()},
        "vary": list(vary),
        "seeds": len(spec.seeds),
        "n_particles": float(est.n_particles),
        "capped": bool(est.capped),
        # the settle the ensemble ran ("auto" resolved by the stencil's pilot), s
        "settle": args.settle, "settle_s": float(est.settle_s), "duration_s": args.duration,
        "excitation": spec.excitation, "holes": spec.holes,
        "config": getattr(args, "config", None), "model": spec.config,
    }
    if problem.objective == "dissipation":
        out["dissipated_per_cycle_J"] = out["value"]
    if est.summary is not None and len(est.summary.get("points", ())) > 1:
        out["points"] = est.summary["points"]
    return out


def print_gradient(out: dict, as_json: bool, file=None) -> None:
    """The estimate on stdout: the JSON object (``--json``), or a table."""
    file = file or sys.stdout
    if as_json:
        print(json.dumps(_finite(out)), file=file)
        return
    obj = out["objective"]
    se = out["value_stderr"]
    print(f"{obj['name']} at the design: {out['value']:.4g}"
          + ("" if not math.isfinite(se) else f" ± {se:.2g}") + f" {obj['unit']}", file=file)
    print(f"  {'variable':<17} {'gradient':>12} {'s.e.':>10}  unit", file=file)
    for v in out["vary"]:
        kind = (out["stencil"] or {}).get(v)
        print(f"  {v:<17} {out['gradient'][v]:12.4g} {out['stderr'][v]:10.2g}  {out['units'][v]}"
              + (f"  ({kind})" if kind and kind != "central" else ""), file=file)
    print(f"estimator {out['estimator']}: {out['cost_simulation_equivalents']:.3g} "
          f"simulation-equivalents, {out['wall_s']:.1f} s wall, settle {out['settle_s']:.3g} s, "
          f"{out['seeds']} packings", file=file)


def _finite(obj):
    """``obj`` with every non-finite float as ``None`` (strict JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def add_subparsers(subparsers) -> None:
    """Register ``gradient``."""
    from optimize._cli import add_design_arguments

    p = subparsers.add_parser(
        "gradient", help="one gradient estimate of the design objective",
        description="Estimate the gradient of the ensemble-mean objective (default: the "
                    "dissipation per mesh cycle, J) with respect to the --vary design variables "
                    "at the design point the options give (their design / start values; a "
                    "variable not varied is held there too), with its standard error, cost in "
                    "simulation-equivalents and wall time.")
    add_design_arguments(p)
    p.set_defaults(func=_cmd_gradient)


def _cmd_gradient(args) -> int:
    out = run_gradient(args)
    print_gradient(out, args.json)
    return 0
