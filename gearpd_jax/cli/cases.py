"""``gearpd cases``: a grid of :func:`simulate` cases (diameters × speeds × load classes × seeds)
through :func:`run_cases`, rows in a resumable JSON-lines file, and the notebooks' figures from it.

This is how the notebooks' full settings are run from the command line (docs/results.md): e.g.
notebook 6's damping effect De is ``gearpd cases --diameters-mm 1:5:1 --rpm 200:1200:200
--seeds 4 --preset xiao2016 --hole-depth-mm 10 --settle 0.02 --periods 10 --carrier --out
de.jsonl --plot de.png``.
"""

from __future__ import annotations

import itertools
import sys

from gearpd_jax.cli.options import SIM_OPTIONS, add_cluster_arguments, add_target_arguments
from gearpd_jax.config import settle_arg
from gearpd_jax.gear.paper import mesh_period

_GRID = ("diameter_mm", "rpm", "load_class", "seed")  # set by the grid options, not one value
FIGURES = ("auto", "damping", "collisions", "split", "diameter", "speed", "history")
_D = " (default: %(default)s)"


def add_subparsers(sub) -> None:
    p = sub.add_parser(
        "cases", help="a grid of simulate cases to a resumable JSON-lines file, with figures",
        description="Run `gearpd simulate` for every (diameter, speed, load class, seed) of a grid "
        "in one process (cases that differ only in values share compiled programs); each case's "
        "summary is appended to --out as one JSON line as soon as it finishes, and a rerun with "
        "the same file skips the cases already there. Options not listed under the grid are "
        "those of `gearpd simulate`, applied to every case.")
    g = p.add_argument_group("the grid")
    g.add_argument("--diameters-mm", default="3", help="particle diameters (mm), start:stop:step or "
                   "a,b,c" + _D)
    g.add_argument("--rpm", default="600", help="gear speeds (rev/min), start:stop:step or a,b,c" + _D)
    g.add_argument("--load-classes", default="4", help="load classes 1–7 (gear excitation), "
                   "start:stop:step or a,b,c" + _D)
    g.add_argument("--seeds", type=int, default=2, help="packing seeds 0 … n−1 per case" + _D)
    g.add_argument("--seed-list", default=None, help="these seeds instead, a,b,c (one process per "
                   "list on a multi-core machine, each with its own --out)")
    add_target_arguments(g, "add seeds to each case (the next unused ones)")
    g.add_argument("--max-cases", type=int, default=None, help="run a grid of more cases than "
                   "1000 (the default limit, against a mistyped range)")
    g.add_argument("--periods", type=float, default=None, help="measured window in mesh periods of "
                   "a 24-tooth gear at each case's speed (overrides --duration; default: --duration)")
    c = p.add_argument_group("every case (as `gearpd simulate`)")
    for flag, key, typ, hlp in SIM_OPTIONS:
        if key not in _GRID:
            c.add_argument(flag, dest=key, type=typ or settle_arg, default=None, help=hlp)
    c.add_argument("--carrier", action="store_true", default=None,
                   help="put the hole on the paper's equivalent carrier (Eq. 2) and report the "
                   "damping effect De (Eq. 17) per case")
    c.add_argument("--share-settle", action="store_true",
                   help="settle each (diameter, fill, seed, hole) bed once from its packing and start "
                   "the grid's other speeds and load classes from that settled bed, each with its "
                   "own settle (--settle auto re-equilibrates it; docs/steady_state.md)")
    c.add_argument("--config", metavar="FILE.toml", help="read the case options from a TOML file "
                   "(the keys of `gearpd simulate --config`); command-line options override it")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="FILE.jsonl", required=True,
                   help="rows file: one JSON summary per case (with its config), appended; resumed "
                   "if it exists")
    o.add_argument("--history", action="store_true", help="keep each case's cumulative "
                   "dissipation per pair-list block in its row (for --figure history)")
    o.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw the figure chosen by --figure from every row in --out")
    o.add_argument("--figure", choices=FIGURES, default="auto",
                   help="damping: De vs speed and diameter (gearpd_jax.plot_damping_effect; "
                   "needs --carrier); collisions: collision counts and energy per collision vs "
                   "diameter (plot_collision_counts, Fig. 17); split: normal / tangential / "
                   "rolling dissipation vs diameter (plot_dissipation_split); diameter: total "
                   "dissipation vs diameter per load class (plot_dissipation_sweep, Fig. 18); "
                   "speed: vs speed per diameter (Fig. 19); history: cumulative dissipation vs "
                   "time (plot_dissipation_history, Fig. 16; needs --history); auto: damping with "
                   "--carrier, else diameter with several diameters, else speed" + _D)
    o.add_argument("--no-progress", action="store_true", help="no progress bars or case lines")
    add_cluster_arguments(p)
    p.set_defaults(func=run_cases_cmd)


def grid_configs(args) -> list:
    """The grid's :class:`SimulationConfig` objects (all validated): ``ValueError`` naming the option."""
    from gearpd_jax.cli.options import check_grid_size, parse_range
    from gearpd_jax.config import SimulationConfig

    ds = parse_range(args.diameters_mm, "--diameters-mm")
    rpms = parse_range(args.rpm, "--rpm")
    lcs = parse_range(args.load_classes, "--load-classes")
    if any(v != int(v) for v in lcs):
        raise ValueError(f"--load-classes: expected integers, got {args.load_classes!r}")
    if args.seed_list is not None:
        try:
            seeds = [int(v) for v in args.seed_list.split(",") if v.strip()]
        except ValueError:
            seeds = []
        if not seeds or min(seeds) < 0:
            raise ValueError(f"--seed-list: expected non-negative integers a,b,c, got {args.seed_list!r}")
    else:
        if args.seeds < 1:
            raise ValueError(f"--seeds: expected a positive integer, got {args.seeds}")
        seeds = list(range(args.seeds))
    check_grid_size(len(ds) * len(rpms) * len(lcs) * len(seeds), args.max_cases)
    if args.target_stderr is not None and not (0 < args.target_stderr < 1):
        raise ValueError(f"--target-stderr: expected a relative standard error in (0, 1), got "
                         f"{args.target_stderr}")
    if args.max_seeds < 1:
        raise ValueError(f"--max-seeds: expected a positive integer, got {args.max_seeds}")
    if args.periods is not None and not args.periods > 0:
        raise ValueError(f"--periods: expected a positive number of mesh periods, got {args.periods}")
    base = SimulationConfig.from_toml(args.config).to_dict() if args.config else {}
    if getattr(args, "material", None) is not None:  # the option overrides the file's values
        for k in ("density", "youngs_modulus", "poisson"):
            base.pop(k, None)
    for _, key, _, _ in SIM_OPTIONS:
        if key not in _GRID and getattr(args, key) is not None:
            base[key] = getattr(args, key)
    if args.carrier:
        base["carrier"] = True
    flag = {"diameter_mm": "--diameters-mm", "rpm": "--rpm", "load_class": "--load-classes",
            "seed": "--seed-list" if args.seed_list is not None else "--seeds"}
    out = []
    for d, n, lc, s in itertools.product(ds, rpms, lcs, seeds):
        c = dict(base, diameter_mm=d, rpm=n, load_class=int(lc), seed=s)
        if args.periods is not None:
            if not n > 0:
                raise ValueError(f"--periods: needs a positive --rpm, got {n:g}")
            c["duration"] = args.periods * mesh_period(n)
        try:
            out.append(SimulationConfig.from_dict(c))
        except ValueError as e:
            key, sep, rest = str(e).partition(":")
            raise ValueError(f"{flag[key]}:{rest}" if sep and key in flag else str(e)) from None
    return out


def _figure(kind, rows, carrier: bool):
    from gearpd_jax import plot as _plot

    ds = {r["diameter_mm"] for r in rows}
    if kind == "auto":
        kind = "damping" if carrier else ("diameter" if len(ds) > 1 else "speed")
    if kind == "damping":
        return _plot.plot_damping_effect(rows)
    if kind == "collisions":
        return _plot.plot_collision_counts(rows)
    if kind == "split":
        return _plot.plot_dissipation_split(rows)
    if kind in ("diameter", "speed"):  # one curve per value of every other grid dimension
        x = "diameter_mm" if kind == "diameter" else "rpm"
        by = tuple(k for k in ("diameter_mm", "rpm", "load_class")
                   if k != x and len({r[k] for r in rows}) > 1) or None
        return _plot.plot_dissipation_sweep(rows, x=x, by=by, title=f"dissipation vs {kind}")
    hist = [r for r in rows if "history" in r]
    if not hist:
        raise ValueError("--figure: history needs rows run with --history")
    return _plot.plot_dissipation_history(hist, labels=[
        f"{r['diameter_mm']:g} mm, {r['rpm']:g} rpm, seed {r['seed']}" for r in hist])


def run_cases_cmd(args) -> int:
    configs = grid_configs(args)  # every input checked before anything runs
    from gearpd_jax.outputs import check_out_file, check_plot_path

    check_out_file(args.out, "cases")
    if args.plot is not None:
        check_plot_path(args.plot)
        if args.figure == "damping" and not any(c.carrier for c in configs):
            raise ValueError("--figure: damping needs --carrier")
        if args.figure == "history" and not args.history:
            raise ValueError("--figure: history needs --history")
        points = {(c.rpm, c.load_class) for c in configs}
        if args.figure in ("collisions", "split") and len(points) > 1:
            raise ValueError(f"--figure: {args.figure} draws one operating point against the "
                             f"diameter; this grid has {len(points)} (speed, load class) pairs: "
                             "run one speed and load class, or use --figure diameter")
    from gearpd_jax import cluster
    from gearpd_jax.design.cases import ensemble_stats, read_cases, run_cases

    flags = dict(workers_flag="--workers", scheduler_flag="--scheduler")
    cluster.check_options(args.workers, args.scheduler, **flags)
    print(f"gearpd: {len(configs)} case(s) → {args.out}", file=sys.stderr)
    with cluster.connect(args.workers, args.scheduler, **flags) as client:
        rows = run_cases(configs, out=args.out, progress=not args.no_progress,
                         history=(lambda c: True) if args.history else None,
                         share_settle=args.share_settle, target_stderr=args.target_stderr,
                         max_seeds=args.max_seeds, client=client)
    print(f"gearpd: {len(rows)} row(s) in {args.out}", file=sys.stderr)
    _print_rows(rows)
    if args.target_stderr is not None:
        _print_ensembles(ensemble_stats(rows, args.target_stderr), args.target_stderr)
    if args.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        every = read_cases(args.out)
        if not every:
            raise ValueError(f"--plot: no case in {args.out} ran (all were skipped)")
        fig = _figure(args.figure, every, any(c.carrier for c in configs))
        fig.savefig(args.plot, dpi=120)
        print(f"gearpd: figure written to {args.plot}", file=sys.stderr)
    return 0


def _print_rows(rows, file=None) -> None:
    """One line per case: the grid values, N, the dissipation (J) and De when there is one."""
    file = file or sys.stdout
    print(" d (mm)    rpm class seed     N  dissipated (J)  per mesh cycle (J)  collisions      De (%)"
          "  settle (s)  steady", file=file)
    for r in rows:
        per = r.get("dissipated_per_cycle_J")
        de = r.get("carrier", {}).get("De")
        print(f"{r['diameter_mm']:7g} {r['rpm']:6g} {r['load_class']:5d} {r['seed']:4d} "
              f"{r['n_particles']:5d}  {r['dissipated_J']['total']:14.4e}  "
              f"{per if per is not None else float('nan'):18.4e}  "
              f"{sum(r['collisions'].values()):10d}  {100 * de if de is not None else float('nan'):10.2f}"
              f"  {r.get('settle_s', float('nan')):10.4g}  {_steady_word(r.get('steady', 'n/a'))}",
              file=file)


def _print_ensembles(stats, target, file=None) -> None:
    """One line per case: its seeds, the mean and s.e. of the dissipation per cycle, the target."""
    file = file or sys.stdout
    print(f" d (mm)    rpm class seeds  mean per cycle (J)  s.e. (%)  target {100 * target:g} %",
          file=file)
    for g in stats:
        c = g["config"]
        print(f"{c['diameter_mm']:7g} {c['rpm']:6g} {c['load_class']:5d} {g['n']:5d}  "
              f"{g['mean']:18.4e}  {100 * g['rel_stderr']:8.3g}  "
              f"{'met' if g['converged'] else 'NOT met'}", file=file)


def _steady_word(v) -> str:
    return {True: "yes", False: "NO", None: "untested"}.get(v, str(v))
