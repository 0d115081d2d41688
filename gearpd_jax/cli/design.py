"""``gearpd optimize`` and ``gearpd sweep``. :func:`add_subparsers` registers both on an
``argparse`` subparsers object (hooked into :mod:`gearpd_jax.cli.app` like :mod:`gearpd_jax.cli.gear`)."""

from __future__ import annotations

import sys

from gearpd_jax import cluster
from gearpd_jax.cli.options import (
    add_cluster_arguments,
    add_model_arguments,
    add_target_arguments,
    check_grid_size,
    default_excitation,
    model_config,
    parse_range,
)
from gearpd_jax.config import settle_arg
from gearpd_jax.outputs import check_out_file, check_plot_path


def run_sweep(args) -> int:
    from gearpd_jax.design.sweeps import sweep

    rpms = parse_range(args.rpm, "--rpm")
    ds = parse_range(args.diameters_mm, "--diameters-mm")
    check_grid_size(len(rpms) * len(ds), args.max_cases)
    check_out_file(args.out, "sweep")
    if args.plot is not None:
        check_plot_path(args.plot)
    cfg = model_config(args)
    if args.hole_depth_mm is not None:
        cfg["hole_depth_mm"] = args.hole_depth_mm
    flags = dict(workers_flag="--workers", scheduler_flag="--scheduler")
    distributed = cluster.check_options(args.workers, args.scheduler, **flags)
    if distributed and args.no_batch:
        raise ValueError("--workers: a sweep on a cluster runs each diameter's speeds as one "
                         "batch; drop --no-batch")
    try:
        with cluster.connect(args.workers, args.scheduler, **flags) as client:
            rows = sweep(args.out, rpms, ds, fill=args.fill, restitution=args.restitution,
                         load_class=args.load_class,
                         excitation=args.excitation or default_excitation(), holes=args.holes,
                         seeds=args.seeds, settle=args.settle, duration=args.duration,
                         config=cfg, progress=not args.no_progress, batch=not args.no_batch,
                         target_stderr=args.target_stderr, max_seeds=args.max_seeds,
                         client=client)
    except ValueError as e:
        name, _, rest = str(e).partition(":")
        flag = {"rpm": "--rpm", "diameters_mm": "--diameters-mm", "seeds": "--seeds",
                "fill": "--fill", "restitution": "--restitution", "holes": "--holes",
                "load_class": "--load-class", "duration": "--duration", "settle": "--settle",
                "target_stderr": "--target-stderr", "max_seeds": "--max-seeds",
                "diameter_mm": "--diameters-mm", "fill_basis": "--fill-basis", "law": "--law",
                "out_path": "--out"}.get(name)
        raise ValueError(f"{flag}:{rest}" if flag else str(e)) from None
    print(f"gearpd: {len(rows)} case(s) computed, written to {args.out}", file=sys.stderr)
    from gearpd_jax.design.sweeps import final_rows
    from gearpd_jax.design.tables import read_sweep_csv
    from gearpd_jax.plot.dissipation import plot_sweep_table

    if args.target_stderr is not None:
        _print_target(final_rows(read_sweep_csv(args.out)), set(rpms), set(ds), args)
    if args.plot is not None:
        done = [r for r in final_rows(read_sweep_csv(args.out))
                if r.get("load_class") == args.load_class]
        fig = plot_sweep_table(done, x="diameter_mm", by="rpm",
                               title=f"dissipation per mesh period, load class {args.load_class}")
        fig.savefig(args.plot, dpi=120)
        print(f"gearpd: figure written to {args.plot}", file=sys.stderr)
    return 0


def _print_target(rows, rpms, ds, args, file=None) -> None:
    """Per case of this sweep: the seeds its final ensemble has and its relative s.e."""
    file = file or sys.stdout
    print(f"    rpm  d (mm)  seeds  per cycle (J)  s.e. (%)  target {100 * args.target_stderr:g} %",
          file=file)
    for r in rows:
        if r["rpm"] not in rpms or r["diameter_mm"] not in ds or r["load_class"] != args.load_class:
            continue
        mean, se = r.get("dissipated_per_cycle_J"), r.get("stderr_per_cycle_J")
        rel = se / abs(mean) if mean and se is not None else float("inf")
        print(f"{r['rpm']:7g} {r['diameter_mm']:7g} {int(r['seeds']):6d}  {mean or float('nan'):13.4e}"
              f"  {100 * rel:8.3g}  {'met' if rel <= args.target_stderr else 'NOT met'}", file=file)


def run_optimize(args) -> int:
    from optimize._cli import print_result, run

    out = run(args)
    print_result(out, args.json)
    return 0


_D = " (default: %(default)s)"


def add_subparsers(subparsers) -> None:
    """Register ``optimize`` and ``sweep``."""
    from optimize._cli import add_arguments

    op = subparsers.add_parser("optimize", help="gradient-based design search (optax)",
                               description="Maximise dissipation per mesh cycle over the design.")
    add_arguments(op)
    op.set_defaults(func=run_optimize)

    sw = subparsers.add_parser("sweep", help="resumable speed × diameter sweep to CSV",
                               description="Ensemble dissipation for every (rpm, diameter) case; "
                                           "each diameter's speeds run as one batch, rows appended "
                                           "as each batch finishes; reruns resume.")
    sw.add_argument("--rpm", default="200:1200:200", help="speeds (rpm), start:stop:step or a,b,c" + _D)
    sw.add_argument("--diameters-mm", default="1:9:1", help="diameters (mm), start:stop:step or a,b,c" + _D)
    sw.add_argument("--load-class", type=int, default=4, help="load class 1–7" + _D)
    sw.add_argument("--fill", type=float, default=0.6, help="filling rate ψ" + _D)
    sw.add_argument("--restitution", type=float, default=0.7, help="restitution e" + _D)
    sw.add_argument("--duration", type=float, default=0.01, help="measurement window (s)" + _D)
    sw.add_argument("--settle", type=settle_arg, default="auto",
                    help="auto (settle until stationary, one pilot run per speed) or a settling "
                         "time, s" + _D)
    sw.add_argument("--seeds", type=int, default=2, help="ensemble size" + _D)
    add_target_arguments(sw, "re-run a case with more seeds (a new row)")
    sw.add_argument("--holes", type=int, default=1, help="1 or the gear's 8 holes" + _D)
    sw.add_argument("--excitation", default=None, help="gear (default), sine or none")
    sw.add_argument("--hole-depth-mm", type=float, default=None,
                    help="hole depth (mm; default: the paper's 30 mm)")
    add_model_arguments(sw)
    sw.add_argument("--out", required=True, help="CSV file (appended; resumed if it exists)")
    sw.add_argument("--max-cases", type=int, default=None, help="run a sweep of more (rpm, "
                    "diameter) cases than 1000 (the default limit, against a mistyped range)")
    sw.add_argument("--plot", metavar="FILE.png", default=None,
                    help="draw the CSV's rows of this load class: dissipation per mesh period vs "
                         "diameter, one curve per speed (gearpd_jax.plot_sweep_table)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument("--no-batch", action="store_true",
                    help="case by case at each speed's own dt (default: each diameter's speeds as "
                         "one compiled batch, sharded over all JAX devices)")
    add_cluster_arguments(sw)
    sw.set_defaults(func=run_sweep)
