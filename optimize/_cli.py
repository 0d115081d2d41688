"""Options and driver of ``python -m optimize`` / ``gearpd optimize``."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

from gearpd_jax.cli.options import (
    add_cluster_arguments,
    add_model_arguments,
    add_target_arguments,
    default_excitation,
    model_config,
    parse_grid,
)
from gearpd_jax.config import settle_arg
from gearpd_jax.outputs import check_out_dir, check_plot_path

VARY = ("diameter", "fill", "restitution", "friction")
# gearpd_jax.design.estimators.ESTIMATORS, spelled out so that --help does not import JAX
ESTIMATOR_CHOICES = ("fd", "spsa", "windowed", "forward", "reverse")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rpm", type=float, default=600.0, help="gear speed, rev/min (default 600)")
    p.add_argument("--load-class", type=int, default=4,
                   help="load class 1–7 of the paper's Table 3 (default 4)")
    p.add_argument("--vary", default="diameter",
                   help="comma list of design variables to optimise: diameter,fill,restitution"
                        "[,friction] (default diameter)")
    p.add_argument("--compare-bruteforce", action="store_true",
                   help="also evaluate the brute-force grid (--grid-mm × --grid-fill × "
                        "--grid-restitution) on the same model and ensemble and report its optimum "
                        "and the search/grid comparison")
    p.add_argument("--json", action="store_true", help="only the result object on stdout")
    p.add_argument("--out", default=None, help="directory for result.json and iterates.jsonl "
                   "(default: none)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the result.json and iterates.jsonl of an earlier run in --out "
                        "(without it such a directory is refused)")
    p.add_argument("--diameter-mm", type=float, default=5.0,
                   help="start diameter, mm, within 1–9 (default 5)")
    p.add_argument("--fill", type=float, default=0.6,
                   help="start / fixed filling rate ψ, within 0.2–0.95 (default 0.6)")
    p.add_argument("--restitution", type=float, default=0.7,
                   help="start / fixed coefficient of restitution, within 0.3–0.95 (default 0.7)")
    p.add_argument("--friction", type=float, default=None,
                   help="sliding friction coefficient μ, fixed unless varied (default 0.3)")
    p.add_argument("--estimator", default="fd", choices=ESTIMATOR_CHOICES,
                   help="gradient estimator (default fd: central differences, one-sided with the "
                        "same step at a bound)")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw the search's iterates over the brute-force curve (gearpd_jax.plot_search; "
                        "needs --compare-bruteforce; .png, .pdf or .svg)")
    p.add_argument("--step-rel", type=float, default=None,
                   help="fd / spsa: the difference step relative to each variable's value "
                        "(fd h = step × |x|; default 0.05, chosen from benchmarks/gradient_ensembles.py)")
    p.add_argument("--steps", type=int, default=12, help="Adam iterations per start (default 12)")
    p.add_argument("--starts", type=int, default=1,
                   help="number of starts (multi-start; the given start, then 20–80 %% of each "
                        "varied range; default 1)")
    p.add_argument("--transform", default="box", choices=("box", "logistic"),
                   help="search coordinate: 'box' = each varied variable scaled to [0, 1] (0 = lower, "
                        "1 = upper bound), Adam steps projected onto the box, so bounds and corners "
                        "are reachable; 'logistic' = x = lo + (hi - lo) sigmoid(u), always inside "
                        "(default box)")
    p.add_argument("--learning-rate", type=float, default=None,
                   help="Adam step in the search coordinate (box: fraction of each variable's range "
                        "per step; logistic: units of u); default 0.2 for box, 0.3 for logistic")
    p.add_argument("--seeds", type=int, default=4, 
                   help="ensemble size (packings; default 4, `gearpd sweep` uses 2)")
    p.add_argument("--holes", type=int, default=1, help="1 or the gear's 8 holes (default 1)")
    add_target_arguments(p, "evaluate the optimum found (and each brute-force design) again with "
                         "more seeds")
    p.add_argument("--settle", type=settle_arg, default="auto",
                   help="auto (default: the settle a pilot run of the centre design needs to "
                        "reach a stationary dissipation per cycle, shared by its stencil) or a "
                        "settling time, s")
    p.add_argument("--duration", type=float, default=0.01, help="measurement window, s (default 0.01)")
    p.add_argument("--excitation", default=None, help="gear (default), sine or none")
    p.add_argument("--hole-depth-mm", type=float, default=None, help="hole depth, mm (default 30)")
    add_model_arguments(p)
    p.add_argument("--grid-mm", default="1:9:1",
                   help="brute-force diameters in mm, start:stop:step (inclusive) or a comma list, "
                        "within 1–9 mm (default 1:9:1)")
    p.add_argument("--grid-fill", default=None,
                   help="brute-force filling rates (fraction), start:stop:step or a comma list, "
                        "within 0.2–0.95 (default: none, --fill fixed)")
    p.add_argument("--grid-restitution", default=None,
                   help="brute-force restitution coefficients, start:stop:step or a comma list, "
                        "within 0.3–0.95 (default: none, --restitution fixed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_cluster_arguments(p)


def spec_from_args(args):
    from gearpd_jax.design.objective import DesignSpec

    if args.seeds < 1:
        raise ValueError(f"--seeds: expected a positive integer, got {args.seeds}")
    cfg = model_config(args)
    if args.hole_depth_mm is not None:
        cfg["hole_depth_mm"] = args.hole_depth_mm
    if getattr(args, "friction", None) is not None:
        cfg["friction"] = args.friction
    exc = args.excitation or default_excitation()
    try:
        return DesignSpec(rpm=args.rpm, load_class=args.load_class, excitation=exc, holes=args.holes,
                          seeds=tuple(range(args.seeds)), settle=args.settle, duration=args.duration,
                          config=cfg)
    except ValueError as e:
        msg = str(e)
        name = msg.split(":")[0]
        raise ValueError(f"--{name.replace('_', '-')}:{msg[len(name) + 1:]}") from None


def run(args) -> dict:
    from gearpd_jax.design.estimators import DEFAULT_STEP_REL
    from gearpd_jax.design.objective import validate_design

    from ._search import DEFAULT_LEARNING_RATE, bruteforce, search

    vary = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    for v in vary:
        if v not in VARY:
            raise ValueError(f"--vary: unknown design variable {v!r}; expected some of {VARY}")
    if "friction" in vary and args.friction is None:
        args.friction = 0.3
    try:
        validate_design(args.diameter_mm, args.fill, args.restitution, args.friction)
    except ValueError as e:
        raise ValueError(f"--{str(e).split(':')[0].replace('diameter', 'diameter-mm')}:"
                         f"{str(e).split(':', 1)[1]}") from None
    from gearpd_jax import cluster

    flags = dict(workers_flag="--workers", scheduler_flag="--scheduler")
    distributed = cluster.check_options(getattr(args, "workers", None),
                                        getattr(args, "scheduler", None), **flags)
    if distributed and not args.compare_bruteforce:
        raise ValueError("--workers: the cluster evaluates the brute-force grid's points "
                         "(--compare-bruteforce); the search's own stencils run in this process")
    grid = parse_grid(args.grid_mm, "--grid-mm", "diameter", " mm")
    grid_fill = (None if getattr(args, "grid_fill", None) is None
                 else parse_grid(args.grid_fill, "--grid-fill", "fill"))
    grid_rest = (None if getattr(args, "grid_restitution", None) is None
                 else parse_grid(args.grid_restitution, "--grid-restitution", "restitution"))
    spec = spec_from_args(args)
    start = {"diameter": args.diameter_mm, "fill": args.fill, "restitution": args.restitution}
    if args.friction is not None:
        start["friction"] = args.friction
    if args.steps < 1:
        raise ValueError(f"--steps: expected a positive integer, got {args.steps}")
    if args.starts < 1:
        raise ValueError(f"--starts: expected a positive integer, got {args.starts}")
    if args.learning_rate is not None and not (math.isfinite(args.learning_rate)
                                               and args.learning_rate > 0):
        raise ValueError(f"--learning-rate: expected a positive number, got {args.learning_rate}")
    plot = getattr(args, "plot", None)
    if plot is not None:
        check_plot_path(plot)
        if not args.compare_bruteforce:
            raise ValueError("--plot: draws the search over the brute-force curve; add --compare-bruteforce")
    step_rel = getattr(args, "step_rel", None)
    if step_rel is not None and not (math.isfinite(step_rel) and 0 < step_rel < 0.5):
        raise ValueError(f"--step-rel: expected a relative step in (0, 0.5), got {step_rel}")
    if step_rel is not None and args.estimator not in ("fd", "spsa"):
        raise ValueError(f"--step-rel: only the fd and spsa estimators take a step, not {args.estimator!r}")
    opts = {} if step_rel is None else {"h_rel" if args.estimator == "fd" else "c_rel": step_rel}
    target = getattr(args, "target_stderr", None)
    max_seeds = getattr(args, "max_seeds", 32)
    if target is not None and not (math.isfinite(target) and 0 < target < 1):
        raise ValueError(f"--target-stderr: expected a relative standard error in (0, 1), got {target}")
    if target is not None and max_seeds < args.seeds:
        raise ValueError(f"--max-seeds: expected at least --seeds ({args.seeds}), got {max_seeds}")
    log_file = None
    if args.out:
        from gearpd_jax.outputs import OPTIMIZE_FILES, clear_owned

        overwrite = getattr(args, "overwrite", False)
        check_out_dir(args.out, patterns=OPTIMIZE_FILES, overwrite=overwrite)
        # every input is checked: only now create the output directory
        os.makedirs(args.out, exist_ok=True)
        if overwrite:
            clear_owned(args.out, OPTIMIZE_FILES)
        log_file = os.path.join(args.out, "iterates.jsonl")
    transform = getattr(args, "transform", "box")
    t_search = time.perf_counter()
    res = search(spec, start, vary, estimator=args.estimator, steps=args.steps, starts=args.starts,
                 learning_rate=args.learning_rate, log_file=log_file, progress=not args.no_progress,
                 transform=transform, estimator_options=opts)
    t_search = time.perf_counter() - t_search
    out = {
        "optimum": {"diameter_mm": res.design["diameter"], "fill": res.design["fill"],
                    "restitution": res.design["restitution"],
                    "dissipated_per_cycle_J": res.value, "stderr_per_cycle_J": res.stderr,
                    "spread_last_iterates": res.spread},
        "cost_simulation_equivalents": res.cost,
        "iterations": res.iterations,
        "wall_s": {"search": t_search},
        "converged": res.converged,
        "estimator": args.estimator,
        "step_rel": (step_rel if step_rel is not None else DEFAULT_STEP_REL)
        if args.estimator in ("fd", "spsa") else None,
        "transform": transform,
        "learning_rate": (args.learning_rate if args.learning_rate is not None
                          else DEFAULT_LEARNING_RATE[transform]),
        "starts": args.starts,
        "vary": list(vary),
        "rpm": args.rpm, "load_class": args.load_class, "excitation": spec.excitation,
        "seeds": args.seeds, "holes": args.holes, "settle": args.settle,
        # the settle each evaluation ran ("auto" resolved per stencil by its pilot), s
        "settle_s": _settles(res.log), "duration_s": args.duration,
        "config": getattr(args, "config", None), "model": spec.config,
    }
    if args.friction is not None:
        out["optimum"]["friction"] = res.design.get("friction", args.friction)
    if target is not None:  # the optimum's figure from an ensemble that meets the target
        from gearpd_jax.design.objective import evaluate_to_target

        t_ev = time.perf_counter()
        ev = evaluate_to_target(spec, res.design["diameter"], res.design["fill"],
                                res.design["restitution"], res.design.get("friction"),
                                target_stderr=target, max_seeds=max_seeds)
        out["wall_s"]["target_stderr"] = time.perf_counter() - t_ev
        out["optimum"].update(dissipated_per_cycle_J=ev.dissipated_per_cycle_J,
                              stderr_per_cycle_J=ev.stderr_per_cycle_J, seeds=len(ev.per_seed_J),
                              target_stderr=target)
    if args.compare_bruteforce:
        t_bf = time.perf_counter()
        with cluster.connect(getattr(args, "workers", None), getattr(args, "scheduler", None),
                             **flags) as client:
            bf = bruteforce(spec, start, grid, grid_fill, progress=not args.no_progress,
                            restitutions=grid_rest, target_stderr=target, max_seeds=max_seeds,
                            client=client)
        out["wall_s"]["bruteforce"] = time.perf_counter() - t_bf
        out["bruteforce"] = bf
        best = bf["optimum_dissipated_per_cycle_J"]
        out["comparison"] = {
            "search_over_grid_best": res.value / best if best > 0 else None,
            "cost_ratio": res.cost / bf["cost_simulation_equivalents"],
        }
    if args.out:
        _write_or_fallback(os.path.join(args.out, "result.json"), lambda p: _dump_json(p, out))
    if plot is not None:
        from gearpd_jax.plot import plot_search

        fig = plot_search(out, res.log)
        _write_or_fallback(plot, lambda p: fig.savefig(p, dpi=120))
    return out


def _settles(log) -> dict | None:
    """The settles the search's evaluations ran, s: {"min", "max"} (None without any)."""
    vals = [r["settle_s"] for r in log if isinstance(r.get("settle_s"), float)
            and math.isfinite(r["settle_s"])]
    return {"min": min(vals), "max": max(vals)} if vals else None


def _dump_json(path, obj) -> None:
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=2)
        fh.write("\n")


def _write_or_fallback(path, write) -> str:
    from gearpd_jax.outputs import write_or_fallback

    written, ok = write_or_fallback(path, write)
    if ok:
        print(f"optimize: wrote {path}", file=sys.stderr)
    return written


def print_result(out: dict, as_json: bool) -> None:
    """The search result on stdout: the JSON object, or a readable summary."""
    if as_json:
        print(json.dumps(out))
        return
    o = out["optimum"]
    print(f"optimum: d = {o['diameter_mm']:.3f} mm, fill = {o['fill']:.3f}, e = {o['restitution']:.3f}: "
          f"{o['dissipated_per_cycle_J']:.4g} ± {o['stderr_per_cycle_J']:.2g} J per mesh cycle")
    print(f"cost: {out['cost_simulation_equivalents']:.1f} simulation-equivalents, "
          f"{out['iterations']} iterations")
    if "bruteforce" in out:
        b = out["bruteforce"]
        if "optimum" in b:
            g = b["optimum"]
            print(f"brute force: optimum d = {g['diameter_mm']} mm, fill = {g['fill']}, "
                  f"e = {g['restitution']}: {g['dissipated_per_cycle_J']:.4g} J per mesh cycle, "
                  f"{len(b['grid'])} points, cost {b['cost_simulation_equivalents']:.0f} "
                  f"simulation-equivalents")
        else:
            print(f"brute force: optimum d = {b['optimum_diameter_mm']} mm, "
                  f"cost {b['cost_simulation_equivalents']:.0f} simulation-equivalents")
    if "comparison" in out:
        c = out["comparison"]
        ratio = c["search_over_grid_best"]
        print(f"search / grid best: {'n/a' if ratio is None else f'{ratio:.3f}'}, "
              f"cost ratio {c['cost_ratio']:.2f}")


def main(argv=None, prog="optimize") -> int:
    p = argparse.ArgumentParser(prog=prog, description="Gradient-based particle-damper design search")
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        out = run(args)
    except ValueError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    print_result(out, args.json)
    return 0
