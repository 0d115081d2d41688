"""Options and driver of ``python -m optimize`` / ``gearpd optimize``."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import TYPE_CHECKING, NamedTuple

from gearpd_jax.cli.options import (
    add_cluster_arguments,
    add_model_arguments,
    add_target_arguments,
    default_excitation,
    model_config,
    parse_grid,
    parse_range,
)
from gearpd_jax.config import settle_arg
from gearpd_jax.outputs import check_out_dir, check_plot_path

if TYPE_CHECKING:  # the design modules import JAX; --help must not
    from gearpd_jax.design.goals import DesignProblem
    from gearpd_jax.design.objective import DesignSpec

VARY = ("diameter", "fill", "restitution", "friction", "rolling_friction", "density",
        "hole_diameter", "hole_depth", "pitch_radius", "diameter2", "mix")
#: A two-size bed's entries: design entries (fixed unless varied) whenever given.
MIXED = {"diameter2": "--diameter2-mm", "mix": "--mix"}
#: The design variables (beyond d, ψ, e, μ, μ_r) whose start / fixed value is an option, with
#: the SimulationConfig field it sets (gearpd_jax.design.objective.CONFIG_FIELD).
EXTRA = {"density": ("--density", "density"), "hole_diameter": ("--hole-diameter-mm", "hole_diameter_mm"),
         "hole_depth": ("--hole-depth-mm", "hole_depth_mm"),
         "pitch_radius": ("--hole-radius-mm", "hole_radius_mm")}
# gearpd_jax.design.estimators.ESTIMATORS and gearpd_jax.design.goals.OBJECTIVES / AGGREGATES,
# spelled out so that --help does not import JAX
ESTIMATOR_CHOICES = ("fd", "spsa", "windowed", "forward", "reverse")
WINDOW_START_CHOICES = ("frozen", "transported")  # gearpd_jax.design.estimators.WINDOW_STARTS
OBJECTIVE_CHOICES = ("dissipation", "damping-effect", "carrier-rms", "specific-dissipation")
AGGREGATE_CHOICES = ("mean", "worst", "pooled")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``gearpd optimize``: the design point's and the estimator's
    (:func:`add_design_arguments`), then the search's."""
    add_design_arguments(p)
    add_search_arguments(p)


def add_design_arguments(p: argparse.ArgumentParser) -> None:
    """The options that set a design point, its operating points and objective, the model, the
    ensemble and the gradient estimator: shared by ``gearpd optimize`` and ``gearpd gradient``."""
    p.add_argument("--rpm", default="600",
                   help="gear speed, rev/min, or several: start:stop:step (inclusive) or a comma "
                        "list, e.g. 400:1200:200 (default 600); with several speeds or load "
                        "classes the design is judged on every operating point (--aggregate)")
    p.add_argument("--load-class", default="4",
                   help="load class 1–7 of the paper's Table 3, or a comma list, e.g. 2,4,7 "
                        "(default 4)")
    p.add_argument("--objective", default="dissipation", choices=OBJECTIVE_CHOICES,
                   help="what the search optimises (gearpd_jax.design.goals): dissipation (J per "
                        "mesh cycle, maximised; default), damping-effect (De of Eq. 17 with the "
                        "hole on the equivalent carrier, maximised), carrier-rms (the carrier's "
                        "rms acceleration, m/s², minimised) or specific-dissipation (J per mesh "
                        "cycle per g of particles, maximised)")
    p.add_argument("--aggregate", default="mean", choices=AGGREGATE_CHOICES,
                   help="over several operating points: the mean (default), the worst case, "
                        "or pooled (damping-effect: 1 − Σ∫a_p²/Σ∫a_e² over the points, so a "
                        "point whose carrier barely moves without particles does not dominate; "
                        "carrier-rms: the rms over all windows; otherwise the mean)")
    p.add_argument("--max-added-mass-g", type=float, default=None, metavar="M",
                   help="particle mass budget over all holes, g: the filling rate is bounded so "
                        "that the bed weighs at most M (the bulk count's mass does not depend "
                        "on d; default: no budget)")
    p.add_argument("--vary", default="diameter",
                   help="comma list of design variables to optimise: diameter,fill,restitution"
                        "[,friction][,rolling_friction][,density][,hole_diameter][,hole_depth]"
                        "[,pitch_radius][,diameter2][,mix] (default diameter; the hole's "
                        "variables keep --min-rim-mm of gear material around the hole; "
                        "diameter2 and mix: a two-size bed, --diameter2-mm and --mix)")
    p.add_argument("--min-rim-mm", type=float, default=None, metavar="MM",
                   help="when the hole is varied: the least gear material between a hole and "
                        "the bore, the root circle and the next hole, mm (default: one module, "
                        "4.5 mm; the paper's 15 mm holes at 30 mm leave 12.5, 10.9 and 8.0 mm)")
    p.add_argument("--json", action="store_true", help="only the result object on stdout")
    p.add_argument("--diameter-mm", type=float, default=5.0,
                   help="design / start diameter, mm, within 1–9 (default 5)")
    p.add_argument("--fill", type=float, default=0.6,
                   help="design / start filling rate ψ, within 0.2–0.95 (default 0.6)")
    p.add_argument("--restitution", type=float, default=0.7,
                   help="design / start coefficient of restitution, within 0.3–0.95 (default 0.7)")
    p.add_argument("--friction", type=float, default=None,
                   help="sliding friction coefficient μ, fixed unless varied (default 0.3)")
    p.add_argument("--rolling-friction", type=float, default=None,
                   help="rolling friction coefficient μ_r within 0–0.1, fixed unless varied "
                        "(default 0: off; 0.01 when varied without a start)")
    p.add_argument("--estimator", default="fd", choices=ESTIMATOR_CHOICES,
                   help="gradient estimator (default fd: central differences, one-sided with the "
                        "same step at a bound)")
    p.add_argument("--step-rel", type=float, default=None,
                   help="fd / spsa: the difference step relative to each variable's value "
                        "(fd h = step × |x|; default 0.05, chosen from benchmarks/gradient_ensembles.py)")
    p.add_argument("--directions", type=int, default=None, metavar="N",
                   help="spsa: random ±1 directions per gradient, 2 simulations each (default 4)")
    p.add_argument("--window-start", default=None, choices=WINDOW_START_CHOICES,
                   help="windowed: each window's tangent in d starts from the bed resized in "
                        "place (frozen, default) or moved with the growing spheres so that "
                        "touching contacts keep their overlaps (transported)")
    p.add_argument("--windows", type=int, default=None, metavar="K",
                   help="windowed: window starts over the measured span (default 4)")
    p.add_argument("--window-blocks", type=int, default=None, metavar="W",
                   help="windowed: pair-list blocks per differentiated window (default 10)")
    p.add_argument("--seeds", type=int, default=4, 
                   help="ensemble size (packings; default 4, `gearpd sweep` uses 2)")
    p.add_argument("--holes", default="1",
                   help="1 (one hole) or all (every hole of the gear, summed: --gear-holes) "
                        "(default 1)")
    p.add_argument("--gear-holes", default=None, metavar="N[,N…]",
                   help="lightening holes in the driven gear, each with a damper (default 8); "
                        "a comma list compares hole counts: one search per count, with "
                        "--holes all, the best count reported (with --max-added-mass-g the "
                        "budget is shared by all the holes)")
    p.add_argument("--settle", type=settle_arg, default="auto",
                   help="auto (default: the settle a pilot run of the centre design needs to "
                        "reach a stationary dissipation per cycle, shared by its stencil) or a "
                        "settling time, s")
    p.add_argument("--duration", type=float, default=0.01, help="measurement window, s (default 0.01)")
    p.add_argument("--excitation", default=None, help="gear (default), sine or none")
    p.add_argument("--hole-depth-mm", type=float, default=None,
                   help="design / start hole depth, mm, within 6–30 when varied (default 30)")
    p.add_argument("--hole-diameter-mm", type=float, default=None,
                   help="design / start hole diameter, mm, within 6–40 when varied (default 15)")
    p.add_argument("--hole-radius-mm", type=float, default=None,
                   help="design / start pitch radius of the hole centre, mm, within 15–50 when "
                        "varied as pitch_radius (default 30)")
    p.add_argument("--diameter2-mm", type=float, default=None,
                   help="a two-size bed: design / start second diameter, mm, within 1–9 (needed "
                        "with --mix or --vary …,diameter2,mix)")
    p.add_argument("--mix", type=float, default=None,
                   help="a two-size bed: design / start number fraction of the --diameter2-mm "
                        "spheres, within 0–0.95 (default 0.5 when mix is varied)")
    p.add_argument("--density", type=float, default=None, metavar="KG_M3",
                   help="design / start particle density, kg/m³, within 2 000–19 000 when varied "
                        "(Young's modulus and Poisson ratio stay the --material's; default: "
                        "the material's, 7 850 for steel)")
    add_model_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_cluster_arguments(p)


def add_search_arguments(p: argparse.ArgumentParser) -> None:
    """The search's own options (Adam, starts, the brute-force grid, outputs, confirmation)."""
    p.add_argument("--compare-bruteforce", action="store_true",
                   help="also evaluate the brute-force grid (--grid-mm × --grid-fill × "
                        "--grid-restitution) on the same model and ensemble and report its optimum "
                        "and the search/grid comparison")
    p.add_argument("--out", default=None, help="directory for result.json and iterates.jsonl "
                   "(default: none)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the result.json and iterates.jsonl of an earlier run in --out "
                        "(without it such a directory is refused)")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw the search's iterates over the brute-force curve (gearpd_jax.plot_search; "
                        "needs --compare-bruteforce; .png, .pdf or .svg)")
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
    add_target_arguments(p, "evaluate the optimum found (and each brute-force design) again with "
                         "more seeds")
    p.add_argument("--confirm-seeds", type=int, default=0, metavar="N",
                   help="evaluate the search's optimum (and the grid's, with --compare-bruteforce) "
                        "once more on N fresh packings (seeds --seeds … --seeds+N−1), so that "
                        "the reported figure is not the best of noisy evaluations (default 0: "
                        "no confirmation)")
    p.add_argument("--grid-mm", default="1:9:1",
                   help="brute-force diameters in mm, start:stop:step (inclusive) or a comma list, "
                        "within 1–9 mm (default 1:9:1)")
    p.add_argument("--grid-fill", default=None,
                   help="brute-force filling rates (fraction), start:stop:step or a comma list, "
                        "within 0.2–0.95 (default: none, --fill fixed)")
    p.add_argument("--grid-restitution", default=None,
                   help="brute-force restitution coefficients, start:stop:step or a comma list, "
                        "within 0.3–0.95 (default: none, --restitution fixed)")


def operating_points(args) -> list[tuple[float, int]]:
    """``--rpm`` × ``--load-class`` as ``[(rpm, load_class), …]`` (``ValueError`` naming the
    option)."""
    rpms = [args.rpm] if isinstance(args.rpm, (int, float)) else parse_range(str(args.rpm), "--rpm")
    for r in rpms:
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"--rpm: speeds must be positive, got {r:g}")
    text = str(args.load_class)
    try:
        loads = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--load-class: expected integers 1–7 or a comma list, got {text!r}") from None
    if not loads:
        raise ValueError("--load-class: no load class given")
    for lc in loads:
        if not 1 <= lc <= 7:
            raise ValueError(f"--load-class: expected 1–7 (the paper's Table 3), got {lc}")
    pts = [(float(r), lc) for r in rpms for lc in loads]
    if len(set(pts)) != len(pts):
        raise ValueError(f"--rpm: an operating point is given twice in {args.rpm!r} × "
                         f"{args.load_class!r}")
    return pts


def spec_from_args(args):
    from gearpd_jax.design.objective import DesignSpec

    rpm, load = operating_points(args)[0]
    if args.seeds < 1:
        raise ValueError(f"--seeds: expected a positive integer, got {args.seeds}")
    cfg = model_config(args)
    n_holes = gear_hole_counts(args)[0]
    if n_holes is not None:
        cfg["gear_holes"] = n_holes
    holes = hole_count(args, cfg.get("gear_holes"))
    for _flag, field in EXTRA.values():
        value = getattr(args, field, None)
        if value is not None:
            cfg[field] = value
    if getattr(args, "friction", None) is not None:
        cfg["friction"] = args.friction
    if getattr(args, "rolling_friction", None) is not None:
        cfg["rolling_friction"] = args.rolling_friction
    exc = args.excitation or default_excitation()
    try:
        return DesignSpec(rpm=rpm, load_class=load, excitation=exc, holes=holes,
                          seeds=tuple(range(args.seeds)), settle=args.settle, duration=args.duration,
                          config=cfg)
    except ValueError as e:
        msg = str(e)
        name = msg.split(":")[0]
        raise ValueError(f"--{name.replace('_', '-')}:{msg[len(name) + 1:]}") from None


def gear_hole_counts(args) -> list:
    """``--gear-holes`` as a list of counts (``[None]``: the configuration's)."""
    text = getattr(args, "gear_holes", None)
    if text is None:
        return [None]
    try:
        counts = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--gear-holes: expected integers or a comma list, got {text!r}") from None
    if not counts or len(set(counts)) != len(counts):  # each count's range: the configuration's
        raise ValueError(f"--gear-holes: expected distinct hole counts, got {text!r}")
    return counts


def hole_count(args, n_holes) -> int:
    """``--holes`` (1 or ``all``) as the number of holes a design is evaluated in."""
    from gearpd_jax.config import SimulationConfig

    text = str(getattr(args, "holes", "1")).strip()
    n = SimulationConfig.gear_holes if n_holes is None else n_holes
    if text == "all":
        return n
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"--holes: expected 1 or all, got {text!r}") from None
    if value not in (1, n):
        raise ValueError(f"--holes: expected 1 or all (the gear's {n}), got {value}")
    return value


def problem_from_args(args, spec):
    """The :class:`gearpd_jax.design.goals.DesignProblem` of the options (``ValueError`` naming
    the option)."""
    from gearpd_jax.design.goals import DesignProblem

    flags = {"objective": "--objective", "aggregate": "--aggregate", "rpm": "--rpm",
             "load_class": "--load-class", "max_added_mass_g": "--max-added-mass-g",
             "min_rim_mm": "--min-rim-mm"}
    try:
        return DesignProblem(spec, getattr(args, "objective", "dissipation"),
                             tuple(operating_points(args)), getattr(args, "aggregate", "mean"),
                             getattr(args, "max_added_mass_g", None),
                             getattr(args, "min_rim_mm", None))
    except ValueError as e:
        name, rest = str(e).split(":", 1)
        raise ValueError(f"{flags.get(name, name)}:{rest}") from None


def run(args) -> dict:
    counts = gear_hole_counts(args)
    if len(counts) > 1:
        return _run_hole_counts(args, counts)
    return _run_one(args)


def _run_hole_counts(args, counts) -> dict:
    """One search per number of holes per gear (``--gear-holes N,N,…``), each over every hole
    (``--holes all``); the result is the best count's, with every count's optimum in
    ``by_gear_holes`` (each count's result.json and iterates.jsonl under
    ``--out/gear_holes_N``)."""
    import copy

    if str(args.holes).strip() != "all":
        raise ValueError("--gear-holes: comparing hole counts needs --holes all (the objective "
                         "summed over every hole of the gear)")
    if args.compare_bruteforce or getattr(args, "plot", None):
        raise ValueError("--gear-holes: a list of hole counts runs the search only "
                         "(no --compare-bruteforce, --plot)")
    from gearpd_jax.outputs import OPTIMIZE_FILES

    overwrite = getattr(args, "overwrite", False)
    if args.out:  # every directory is checked before the first search
        check_out_dir(args.out, patterns=OPTIMIZE_FILES, overwrite=overwrite)
    subs = []
    for n in counts:
        a = copy.copy(args)
        a.gear_holes = str(n)
        if args.out:
            a.out = os.path.join(args.out, f"gear_holes_{n}")
            check_out_dir(a.out, patterns=OPTIMIZE_FILES, overwrite=overwrite)
        # each count's model checked now, not after the searches before it: its options, and
        # its holes on the gear (GearPair refuses holes that overlap their neighbours)
        cfg = spec_from_args(a).base_config(a.diameter_mm, a.fill, a.restitution)
        from gearpd_jax.gear.torsional import preset

        try:
            preset(cfg.gear_preset).gear.with_holes(cfg.hole_diameter_mm * 1e-3,
                                                    cfg.hole_radius_mm * 1e-3, n_holes=n)
        except ValueError as e:
            raise ValueError(f"--gear-holes: {e}") from None
        subs.append(a)
    results = [_run_one(a) for a in subs]
    sense = 1 if results[0]["objective"]["sense"] == "maximise" else -1
    k = max(range(len(counts)), key=lambda i: sense * results[i]["optimum"]["value"])
    out = dict(results[k])
    out["gear_holes"] = counts[k]
    out["by_gear_holes"] = [{"gear_holes": n, "optimum": r["optimum"],
                             "cost_simulation_equivalents": r["cost_simulation_equivalents"],
                             "wall_s": r["wall_s"]} for n, r in zip(counts, results)]
    out["cost_simulation_equivalents"] = sum(r["cost_simulation_equivalents"] for r in results)
    if args.out:
        _write_or_fallback(os.path.join(args.out, "result.json"), lambda p: _dump_json(p, out))
    return out


class DesignOptions(NamedTuple):
    """The checked options of a design point and its estimator (:func:`design_options`)."""

    spec: DesignSpec
    problem: DesignProblem
    vary: tuple
    start: dict  # {variable: value}: the design point (the search's start)
    rolling: float | None
    step_rel: float | None
    opts: dict  # estimator options for gearpd_jax.design.estimators.estimate_gradient


def design_options(args) -> DesignOptions:
    """The design point, problem and estimator options of ``args`` (the options of
    :func:`add_design_arguments`), every one checked before anything runs (``ValueError``
    naming the option)."""
    from gearpd_jax.design.objective import BOUNDS, validate_design

    vary = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    if not vary:
        raise ValueError("--vary: no design variable given")
    for v in vary:
        if v not in VARY:
            raise ValueError(f"--vary: unknown design variable {v!r}; expected some of {VARY}")
    if len(set(vary)) != len(vary):
        raise ValueError(f"--vary: a design variable is named twice in {args.vary!r}")
    rolling = getattr(args, "rolling_friction", None)
    if "rolling_friction" in vary and rolling is None:
        rolling = args.rolling_friction = 0.01
    if ("friction" in vary or rolling is not None) and args.friction is None:
        args.friction = 0.3
    try:
        validate_design(args.diameter_mm, args.fill, args.restitution, args.friction, rolling)
    except ValueError as e:
        name = str(e).split(':')[0].replace('diameter', 'diameter-mm').replace('_', '-')
        raise ValueError(f"--{name}:{str(e).split(':', 1)[1]}") from None
    from gearpd_jax import cluster

    distributed = cluster.check_options(getattr(args, "workers", None),
                                        getattr(args, "scheduler", None),
                                        workers_flag="--workers", scheduler_flag="--scheduler")
    if (distributed and args.estimator not in ("fd", "spsa")
            and not getattr(args, "compare_bruteforce", False)):
        raise ValueError(f"--workers: the cluster runs the fd and spsa estimators' stencils and "
                         f"the brute-force grid (--compare-bruteforce); --estimator "
                         f"{args.estimator} runs in this process")
    spec = spec_from_args(args)
    problem = problem_from_args(args, spec)
    spec = problem.spec
    start = {"diameter": args.diameter_mm, "fill": args.fill, "restitution": args.restitution}
    if args.friction is not None:
        start["friction"] = args.friction
    if rolling is not None:
        start["rolling_friction"] = rolling
    base = spec.base_config(args.diameter_mm, args.fill, args.restitution)
    for v, (_flag, field) in EXTRA.items():
        if v in vary:
            start[v] = float(getattr(base, field))
    mix = getattr(args, "mix", None)
    if "mix" in vary and mix is None:
        mix = 0.5
    d2 = getattr(args, "diameter2_mm", None)
    if (mix is not None or "diameter2" in vary) and d2 is None:
        raise ValueError("--diameter2-mm: a two-size bed (--mix, --vary …,diameter2,mix) needs "
                         "the second diameter")
    if d2 is not None:
        start["diameter2"] = d2
        start["mix"] = 0.5 if mix is None else mix
    for v, flag in {**{v: f for v, (f, _) in EXTRA.items()}, **MIXED}.items():
        lo, hi = BOUNDS[v]
        if v in start and not lo <= start[v] <= hi:
            raise ValueError(f"{flag}: {start[v]:g} is outside the design bounds [{lo:g}, "
                             f"{hi:g}] of {v}")
    try:
        problem.check_design(start, "--fill")
    except ValueError as e:  # the hole's variables by their options
        name, rest = str(e).split(":", 1)
        flags_of = {"hole_diameter": "--hole-diameter-mm", "hole_depth": "--hole-depth-mm",
                    "min_rim_mm": "--min-rim-mm"}
        raise ValueError(f"{flags_of.get(name, name)}:{rest}") from None
    if not problem.plain and args.estimator not in ("fd", "spsa"):
        raise ValueError(f"--estimator: {args.estimator!r} differentiates the dissipation at one "
                         f"operating point; --objective {problem.objective} over "
                         f"{len(problem.points)} point(s) needs fd or spsa")
    step_rel = getattr(args, "step_rel", None)
    return DesignOptions(spec, problem, vary, start, rolling, step_rel,
                         estimator_options(args, step_rel))


def estimator_options(args, step_rel) -> dict:
    """The options of ``--estimator`` (``--step-rel``, ``--directions``, ``--window-start``,
    ``--windows``, ``--window-blocks``) as ``estimate_gradient``'s keywords; an option of
    another estimator is refused naming it."""
    name = args.estimator
    if step_rel is not None and not (math.isfinite(step_rel) and 0 < step_rel < 0.5):
        raise ValueError(f"--step-rel: expected a relative step in (0, 0.5), got {step_rel}")
    if step_rel is not None and name not in ("fd", "spsa"):
        raise ValueError(f"--step-rel: only the fd and spsa estimators take a step, not {name!r}")
    opts = {} if step_rel is None else {"h_rel" if name == "fd" else "c_rel": step_rel}
    own = {"--directions": ("directions", "spsa"), "--window-start": ("start", "windowed"),
           "--windows": ("windows", "windowed"), "--window-blocks": ("window_blocks", "windowed")}
    for flag, (key, owner) in own.items():
        value = getattr(args, flag[2:].replace("-", "_"), None)
        if value is None:
            continue
        if name != owner:
            raise ValueError(f"{flag}: an option of the {owner} estimator, not of {name!r}")
        if key != "start" and value < 1:
            raise ValueError(f"{flag}: expected a positive integer, got {value}")
        opts[key] = value
    return opts


def _run_one(args) -> dict:
    grid = parse_grid(args.grid_mm, "--grid-mm", "diameter", " mm")
    grid_fill = (None if getattr(args, "grid_fill", None) is None
                 else parse_grid(args.grid_fill, "--grid-fill", "fill"))
    grid_rest = (None if getattr(args, "grid_restitution", None) is None
                 else parse_grid(args.grid_restitution, "--grid-restitution", "restitution"))
    spec, problem, vary, start, rolling, step_rel, opts = design_options(args)
    beyond = ([v for v in vary if v in EXTRA or v in MIXED]
              or (["a two-size bed"] if "diameter2" in start else []))
    if args.compare_bruteforce and beyond:
        raise ValueError("--compare-bruteforce: the grid spans --grid-mm × --grid-fill × "
                         "--grid-restitution of one-size beds at the fixed material and hole; a "
                         f"search over {', '.join(beyond)} has no grid to compare with")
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
    target = getattr(args, "target_stderr", None)
    max_seeds = getattr(args, "max_seeds", 32)
    if target is not None and not (math.isfinite(target) and 0 < target < 1):
        raise ValueError(f"--target-stderr: expected a relative standard error in (0, 1), got {target}")
    if target is not None and max_seeds < args.seeds:
        raise ValueError(f"--max-seeds: expected at least --seeds ({args.seeds}), got {max_seeds}")
    confirm = getattr(args, "confirm_seeds", 0) or 0
    if confirm < 0 or confirm == 1:
        raise ValueError(f"--confirm-seeds: expected 0 or at least 2 fresh packings (a standard "
                         f"error needs two), got {confirm}")
    if target is not None and not problem.plain:
        raise ValueError("--target-stderr: growing the ensemble is supported for --objective "
                         "dissipation at one operating point")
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
    from gearpd_jax import cluster

    with cluster.connect(getattr(args, "workers", None), getattr(args, "scheduler", None),
                         workers_flag="--workers", scheduler_flag="--scheduler") as client:
        return _run(args, spec, problem, start, vary, grid, grid_fill, grid_rest, opts, target,
                    max_seeds, step_rel, rolling, log_file, transform, plot, confirm, client)


def _run(args, spec, problem, start, vary, grid, grid_fill, grid_rest, opts, target, max_seeds,
         step_rel, rolling, log_file, transform, plot, confirm, client):
    """The checked command: the search (its stencils on ``client`` for fd / spsa), the optional
    ensemble to the target s.e., the brute-force grid (its points on ``client``), the result."""
    from gearpd_jax.design.estimators import DEFAULT_STEP_REL
    from gearpd_jax.design.goals import OBJECTIVES

    from ._search import DEFAULT_LEARNING_RATE, bruteforce, search

    t_search = time.perf_counter()
    res = search(spec, start, vary, estimator=args.estimator, steps=args.steps, starts=args.starts,
                 learning_rate=args.learning_rate, log_file=log_file, progress=not args.no_progress,
                 transform=transform, estimator_options=opts, problem=problem,
                 client=client if args.estimator in ("fd", "spsa") else None)
    t_search = time.perf_counter() - t_search
    obj = OBJECTIVES[problem.objective]
    optimum = {"diameter_mm": res.design["diameter"], "fill": res.design["fill"],
               "restitution": res.design["restitution"], "value": res.value, "stderr": res.stderr,
               "spread_last_iterates": res.spread}
    if problem.objective == "dissipation":
        optimum.update(dissipated_per_cycle_J=res.value, stderr_per_cycle_J=res.stderr)
    if res.summary is not None:
        optimum["points"] = res.summary["points"]
    optimum.update(problem.constraint(res.design, res.n_particles))
    out = {
        "objective": {"name": obj.name, "unit": obj.unit,
                      "sense": "maximise" if obj.sense > 0 else "minimise"},
        "aggregate": problem.aggregate,
        "operating_points": [{"rpm": r, "load_class": lc} for r, lc in problem.points],
        "optimum": optimum,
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
        "rpm": spec.rpm, "load_class": spec.load_class, "excitation": spec.excitation,
        "seeds": args.seeds, "holes": spec.holes, "gear_holes": spec.base_config(
            3.0, 0.6, 0.7).gear_holes, "settle": args.settle,
        # the settle each evaluation ran ("auto" resolved per stencil by its pilot), s
        "settle_s": _settles(res.log), "duration_s": args.duration,
        "config": getattr(args, "config", None), "model": spec.config,
    }
    if args.friction is not None:
        out["optimum"]["friction"] = res.design.get("friction", args.friction)
    if rolling is not None:
        out["optimum"]["rolling_friction"] = res.design.get("rolling_friction", rolling)
    for v in (*EXTRA, *MIXED):
        if v in res.design:
            out["optimum"][v if v in ("density", "mix") else f"{v}_mm"] = res.design[v]
    if target is not None:  # the optimum's figure from an ensemble that meets the target
        from gearpd_jax.design.objective import design_arguments, evaluate_to_target

        t_ev = time.perf_counter()
        entries, kw = design_arguments(spec.point(res.design))
        ev = evaluate_to_target(spec, *entries, target_stderr=target, max_seeds=max_seeds, **kw)
        out["wall_s"]["target_stderr"] = time.perf_counter() - t_ev
        out["optimum"].update(dissipated_per_cycle_J=ev.dissipated_per_cycle_J,
                              stderr_per_cycle_J=ev.stderr_per_cycle_J, seeds=len(ev.per_seed_J),
                              target_stderr=target, value=ev.dissipated_per_cycle_J,
                              stderr=ev.stderr_per_cycle_J)
    if args.compare_bruteforce:
        t_bf = time.perf_counter()
        bf = bruteforce(spec, start, grid, grid_fill, progress=not args.no_progress,
                        restitutions=grid_rest, target_stderr=target, max_seeds=max_seeds,
                        client=client, problem=problem)
        out["wall_s"]["bruteforce"] = time.perf_counter() - t_bf
        out["bruteforce"] = bf
        best, found = bf["optimum_value"], out["optimum"]["value"]
        # the search's value over the grid best's (maximised) or the grid best's over the
        # search's (minimised): 1 = as good, below 1 = worse
        ratio = (found / best if obj.sense > 0 else best / found) if best > 0 and found > 0 else None
        g_se = bf.get("optimum", {}).get("stderr")
        if g_se is None:
            g_se = next((r["stderr"] for r in bf["curve"]
                         if r["diameter_mm"] == bf["optimum_diameter_mm"]
                         and r["fill"] == bf["optimum_fill"]), None)
        out["comparison"] = {
            "search_over_grid_best": ratio,
            # the search's value minus the grid best's, signed so that > 0 is better, and the
            # combined standard error of the two (same seeds: conservative)
            "search_minus_grid_best": obj.sense * (found - best),
            "difference_stderr": (math.hypot(out["optimum"]["stderr"], g_se)
                                  if g_se is not None else None),
            "cost_ratio": res.cost / bf["cost_simulation_equivalents"],
        }
    if confirm:
        t_c = time.perf_counter()
        designs = {"optimum": res.design}
        if args.compare_bruteforce:
            designs["bruteforce"] = {"diameter": bf["optimum_diameter_mm"], "fill": bf["optimum_fill"],
                                     "restitution": bf.get("optimum", {}).get("restitution",
                                                                              args.restitution)}
            if args.friction is not None:
                designs["bruteforce"]["friction"] = args.friction
            if rolling is not None:
                designs["bruteforce"]["rolling_friction"] = rolling
        conf = confirm_designs(problem, designs, args.seeds, confirm)
        out["wall_s"]["confirmation"] = time.perf_counter() - t_c
        out["optimum"]["confirmation"] = conf["optimum"]
        if "bruteforce" in conf:
            out["bruteforce"]["confirmation"] = conf["bruteforce"]
        out["cost_confirmation_simulation_equivalents"] = float(len(designs) * len(problem.points))
    if args.out:
        _write_or_fallback(os.path.join(args.out, "result.json"), lambda p: _dump_json(p, out))
    if plot is not None:
        from gearpd_jax.plot import plot_search

        fig = plot_search(out, res.log)
        _write_or_fallback(plot, lambda p: fig.savefig(p, dpi=120))
    return out


def confirm_designs(problem, designs: dict, first_seed: int, n: int) -> dict:
    """Each design of ``designs`` (name → design dict) evaluated on the fresh packings
    ``first_seed … first_seed + n − 1`` (the problem's objective and points): ``{name: {"seeds",
    "value", "stderr", "points"}}`` — the figure of the chosen design free of the selection
    among noisy evaluations (the winner's curse)."""
    import dataclasses

    fresh = dataclasses.replace(problem, spec=dataclasses.replace(
        problem.spec, seeds=tuple(range(first_seed, first_seed + n))))
    out = {}
    for name, d in designs.items():
        x = problem.spec.point({k: v for k, v in d.items() if v is not None})
        summ = fresh.summarise(fresh.stencil([x]), 0)
        out[name] = {"seeds": [first_seed, first_seed + n - 1], **summ}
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


def unsteady_points(optimum: dict) -> list[str]:
    """The operating points of ``optimum`` whose window failed the steady-state test."""
    pts = optimum.get("points") or []
    if pts:
        return [f"{p['rpm']:g} rpm, load class {p['load_class']}" for p in pts
                if p.get("steady") is False]
    return ["its operating point"] if optimum.get("steady") is False else []


def print_result(out: dict, as_json: bool) -> None:
    """The search result on stdout: the JSON object, or a readable summary; on stderr, a
    warning when the optimum's window is not stationary at some operating point."""
    bad = unsteady_points(out["optimum"])
    if bad:
        print(f"optimize: warning: the optimum's window is not stationary at {'; '.join(bad)} "
              "(the steady-state test of its dissipation, and of the carrier's vibration for a "
              "carrier objective): its value may hold part of a transient; settle or measure "
              "longer", file=sys.stderr)
    if as_json:
        print(json.dumps(out))
        return
    o = out["optimum"]
    obj = out.get("objective", {"name": "dissipation", "unit": "J per mesh cycle"})
    what = "" if obj["name"] == "dissipation" else f"{obj['name']} "
    agg = f" ({out['aggregate']} of {len(out['operating_points'])} operating points)" if len(
        out.get("operating_points", ())) > 1 else ""
    print(f"optimum: d = {o['diameter_mm']:.3f} mm, fill = {o['fill']:.3f}, e = {o['restitution']:.3f}: "
          f"{what}{o['value']:.4g} ± {o['stderr']:.2g} {obj['unit']}{agg}")
    for r in out.get("by_gear_holes", []):
        ro = r["optimum"]
        print(f"  {r['gear_holes']} holes per gear: d = {ro['diameter_mm']:.3f} mm, fill = "
              f"{ro['fill']:.3f}: {ro['value']:.4g} ± {ro['stderr']:.2g}"
              + ("  (best)" if r["gear_holes"] == out.get("gear_holes") else ""))
    for pt in o.get("points", []) if agg else []:
        print(f"  {pt['rpm']:g} rpm, load class {pt['load_class']}: {pt['value']:.4g} ± "
              f"{pt['stderr']:.2g}" + ("  (not steady)" if pt.get("steady") is False else ""))
    if "confirmation" in o:
        c = o["confirmation"]
        print(f"  on fresh seeds {c['seeds'][0]}–{c['seeds'][1]}: {c['value']:.4g} ± "
              f"{c['stderr']:.2g} {obj['unit']}")
    if "added_mass_g" in o:
        budget = o.get("max_added_mass_g")
        print(f"added mass: {o['added_mass_g']:.4g} g" + (
            "" if budget is None else f" (budget {budget:g} g: {o['status']})"))
    print(f"cost: {out['cost_simulation_equivalents']:.1f} simulation-equivalents, "
          f"{out['iterations']} iterations")
    if "bruteforce" in out:
        b = out["bruteforce"]
        if "optimum" in b:
            g = b["optimum"]
            print(f"brute force: optimum d = {g['diameter_mm']} mm, fill = {g['fill']}, "
                  f"e = {g['restitution']}: {g['value']:.4g} {obj['unit']}, "
                  f"{len(b['grid'])} points, cost {b['cost_simulation_equivalents']:.0f} "
                  f"simulation-equivalents")
        else:
            print(f"brute force: optimum d = {b['optimum_diameter_mm']} mm, "
                  f"cost {b['cost_simulation_equivalents']:.0f} simulation-equivalents")
    if "comparison" in out:
        c = out["comparison"]
        ratio = c["search_over_grid_best"]
        diff, dse = c.get("search_minus_grid_best"), c.get("difference_stderr")
        gap = "" if diff is None else (f", search − grid best {diff:.3g}"
                                       + ("" if dse is None else f" ± {dse:.2g}"))
        print(f"search / grid best: {'n/a' if ratio is None else f'{ratio:.3f}'}{gap}, "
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
