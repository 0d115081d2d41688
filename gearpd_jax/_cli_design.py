"""``gearpd optimize`` and ``gearpd sweep`` (issue 4). :func:`add_subparsers` registers both on an
``argparse`` subparsers object (hooked into :mod:`gearpd_jax.cli` like ``_cli_gear``)."""

from __future__ import annotations

import sys

from ._config import settle_arg

from optimize._cli import check_plot_path, default_excitation, parse_range, print_result


def run_sweep(args) -> int:
    from ._sweep import sweep

    rpms = parse_range(args.rpm, "--rpm")
    ds = parse_range(args.diameters_mm, "--diameters-mm")
    if args.plot is not None:
        check_plot_path(args.plot)
    cfg = {}
    if args.hole_depth_mm is not None:
        cfg["hole_depth_mm"] = args.hole_depth_mm
    try:
        rows = sweep(args.out, rpms, ds, fill=args.fill, restitution=args.restitution,
                     load_class=args.load_class, excitation=args.excitation or default_excitation(),
                     holes=args.holes, seeds=args.seeds, settle=args.settle, duration=args.duration,
                     config=cfg, progress=not args.no_progress, batch=not args.no_batch)
    except ValueError as e:
        name, _, rest = str(e).partition(":")
        flag = {"rpm": "--rpm", "diameters_mm": "--diameters-mm", "seeds": "--seeds",
                "fill": "--fill", "restitution": "--restitution", "holes": "--holes",
                "load_class": "--load-class", "duration": "--duration", "settle": "--settle"}.get(name)
        raise ValueError(f"{flag}:{rest}" if flag else str(e)) from None
    print(f"gearpd: {len(rows)} case(s) computed, written to {args.out}", file=sys.stderr)
    if args.plot is not None:
        from ._plot import plot_sweep_table, read_sweep_csv

        done = [r for r in read_sweep_csv(args.out) if r.get("load_class") == args.load_class]
        fig = plot_sweep_table(done, x="diameter_mm", by="rpm",
                               title=f"dissipation per mesh period, load class {args.load_class}")
        fig.savefig(args.plot, dpi=120)
        print(f"gearpd: figure written to {args.plot}", file=sys.stderr)
    return 0


def run_optimize(args) -> int:
    from optimize._cli import run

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
    sw.add_argument("--holes", type=int, default=1, help="1 or the gear's 8 holes" + _D)
    sw.add_argument("--excitation", default=None, help="gear (default), sine or none")
    sw.add_argument("--hole-depth-mm", type=float, default=None,
                    help="hole depth (mm; default: the paper's 30 mm)")
    sw.add_argument("--out", required=True, help="CSV file (appended; resumed if it exists)")
    sw.add_argument("--plot", metavar="FILE.png", default=None,
                    help="draw the CSV's rows of this load class: dissipation per mesh period vs "
                         "diameter, one curve per speed (gearpd_jax.plot_sweep_table)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument("--no-batch", action="store_true",
                    help="case by case at each speed's own dt (default: each diameter's speeds as "
                         "one compiled batch, sharded over all JAX devices)")
    sw.set_defaults(func=run_sweep)
