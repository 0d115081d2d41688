"""The ``gearpd`` command.

Subcommands: ``simulate`` (one damper case), ``excitation`` and ``gear-params`` (the gear
model), ``optimize`` and ``sweep`` (the design search), ``cases`` (a grid of simulate cases, the
notebooks' full settings). Bad input exits with status 2 and a one-line
``gearpd: error: ...`` naming the argument, before anything is compiled.
"""

from __future__ import annotations

import time

_T0 = time.perf_counter()  # the command's start (before JAX is imported), for its whole wall time

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402

from gearpd_jax.cli.options import SIM_OPTIONS  # noqa: E402
from gearpd_jax.config import settle_arg  # noqa: E402
from gearpd_jax.gear.paper import mesh_period  # noqa: E402
from gearpd_jax.xla_flags import enable_compilation_cache  # noqa: E402, F401 (the command line's name)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # "-1e-7" is a value, not an option: the range check then names the option (argparse's
        # own pattern misses exponents and reports "expected one argument")
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):  # one line, no usage dump
        self.exit(2, f"gearpd: error: {message}\n")


_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        return version("gearpd-jax")
    except PackageNotFoundError:  # pragma: no cover (a source tree without install)
        return "unknown"


def _add_simulate(sub):
    p = sub.add_parser(
        "simulate", help="simulate one particle damper case",
        description="Settle a random packing of steel spheres in one lightening hole, then "
        "measure the energy it dissipates under the gear's motion. Prints a summary "
        "(or, with --json, the result object).",
    )
    for flag, key, typ, hlp in SIM_OPTIONS:
        p.add_argument(flag, dest=key, type=typ or settle_arg, default=None, help=hlp)
    p.add_argument("--carrier", dest="carrier", action="store_true", default=None,
                   help="put the hole on the paper's equivalent carrier (Eq. 2) and report the "
                   "damping effect De (Eq. 17)")
    p.add_argument("--config", metavar="FILE.toml", help="read options from a TOML file (same keys, "
                   "with underscores), or a shipped configuration by name (xiao2016-paper: the "
                   "paper's model, docs/model-form.md); command-line options override it")
    p.add_argument("--out", metavar="DIR", help="write result.json, energy.csv and particle VTK snapshots")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the result.json, energy.csv and particles_*.vtk of an earlier run "
                   "in --out (without it such a directory is refused)")
    p.add_argument("--json", action="store_true", help="print only the result object on stdout")
    p.add_argument("--plot", metavar="FILE.png",
                   help="write the figure of notebook 03 (gearpd_jax.plot_particle_snapshots): "
                   "the hole seen from the side (mm; x radially outward, z along the gear "
                   "axis) at 8 instants over the last mesh period of a 24-tooth gear at --rpm, "
                   "particles coloured by their kinetic energy relative to the gear (J); the "
                   "compiled chunks are shortened to 1/8 mesh period to take the snapshots "
                   "(default: no figure)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)


def _config_from_args(args):
    from gearpd_jax.config import SimulationConfig  # noqa: PLC0415

    base = SimulationConfig.from_toml(args.config).to_dict() if args.config else {}
    if getattr(args, "material", None) is not None:  # the option overrides the file's values
        for k in ("density", "youngs_modulus", "poisson"):
            base.pop(k, None)
    for _, key, _, _ in SIM_OPTIONS:
        v = getattr(args, key)
        if v is not None:
            base[key] = v
    if args.carrier is not None:
        base["carrier"] = True
    return SimulationConfig.from_dict(base)


def _print_summary(s: dict, file=None):
    file = file or sys.stdout
    d = s["dissipated_J"]
    lines = [
        f"particle damper: {s['n_particles']} spheres of {s['diameter_mm']:g} mm, fill {s['fill']:g}, "
        f"{s['rpm']:g} rpm, excitation {s['excitation']}, frame {s['frame']}, law {s['law']}",
        f"  measured {s['duration_s']:.4g} s in {s['steps']} steps of {s['dt_s']:.3g} s "
        f"(contact time {s['contact_time_s']:.3g} s)",
        f"  dissipated  {d['total']:.4e} J  (normal {d['normal']:.3e}, tangential {d['tangential']:.3e}, "
        f"rolling {d['rolling']:.3e})",
    ]
    if s.get("dissipated_per_cycle_J") is not None:
        lines.append(f"  per mesh cycle {s['dissipated_per_cycle_J']:.4e} J")
    if "settle_s" in s:
        how = "until steady" if s["settle_mode"] == "auto" and not s.get("settle_capped") else (
            "capped by --settle-max" if s["settle_mode"] == "auto" else "fixed")
        verdict = {True: "stationary", False: "NOT stationary", None: "too short to test"}[s["steady"]]
        lines.append(f"  settled {s['settle_s']:.4g} s ({how}); measured window {verdict} "
                     f"({s['stationarity']['reason']})")
    lines += [
        f"  work input  {s['work_input_J']:.4e} J; energy balance error "
        f"{s['energy_balance_abs_error_J']:.3e} J ({100 * s['energy_balance_rel_error']:.3f} % of "
        "the larger of the dissipation and the work input)",
        f"  collisions  {s['collisions']['particle_particle']} particle–particle, "
        f"{s['collisions']['particle_wall']} particle–wall",
    ]
    if "carrier" in s:
        c = s["carrier"]
        lines.append(f"  carrier     rms acceleration {c['accel_rms_m_s2']:.4g} m/s²"
                     + (f" (without particles {c['accel_rms_empty_m_s2']:.4g}; De = {c['De']:.3f})"
                        if c.get("De") is not None else "")
                     + {True: ", stationary", False: ", NOT stationary (settle longer)",
                        None: ""}[c.get("steady")])
    pps = s["particle_steps_per_s"]
    parts = ", ".join(f"{k} {v:.1f}" for k, v in s.get("wall_parts_s", {}).items())
    lines.append(f"  wall time {s['wall_time_s']:.1f} s ({parts} s)"
                 + (f", {pps / 1e6:.2f} M particle-steps/s while running" if pps else "")
                 + f"; the whole command {time.perf_counter() - _T0:.1f} s")
    print("\n".join(lines), file=file)


def _cmd_simulate(args) -> int:
    cfg = _config_from_args(args)  # validates: ValueError before any compilation
    from gearpd_jax.outputs import check_out_dir, check_plot_path  # noqa: PLC0415

    if args.out:
        check_out_dir(args.out, overwrite=args.overwrite)
    if args.plot:
        check_plot_path(args.plot)
    if not args.no_progress:
        print(f"gearpd: [{time.perf_counter() - _T0:6.1f} s] loading JAX and the engine",
              file=sys.stderr)
    from gearpd_jax.simulation import simulate  # noqa: PLC0415

    if args.plot:
        chunk_steps, n_snap = snapshot_schedule(cfg, PLOT_SNAPSHOTS)
        res = simulate(cfg, progress=not args.no_progress, snapshots=n_snap,
                       chunk_steps=chunk_steps)
    else:
        res = simulate(cfg, progress=not args.no_progress, snapshots=8 if args.out else 0)
    # the result first: an output that cannot be written does not lose it
    if args.json:
        json.dump(res.summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        _print_summary(res.summary)
    sys.stdout.flush()
    ok = True
    if args.out:
        ok &= _write_or_fallback(args.out, lambda p: _write_run_dir(p, res, args.overwrite))
    if args.plot:
        ok &= _write_or_fallback(args.plot, lambda p: _write_snapshot_plot(p, res))
    return 0 if ok else 1


def _write_run_dir(path, res, overwrite: bool) -> None:
    from gearpd_jax.outputs import clear_owned  # noqa: PLC0415
    from gearpd_jax.write import write_outputs  # noqa: PLC0415

    if overwrite:
        clear_owned(path)
    paths = write_outputs(path, res)
    print(f"gearpd: wrote {len(paths)} files to {path}", file=sys.stderr)


def _write_or_fallback(name, write) -> bool:
    from gearpd_jax.outputs import write_or_fallback  # noqa: PLC0415

    return write_or_fallback(name, write)[1]


PLOT_SNAPSHOTS = 8  # snapshots per mesh period in ``--plot``


def snapshot_schedule(cfg, per_period: int = PLOT_SNAPSHOTS) -> tuple[int, int]:
    """(chunk_steps, snapshots) for :func:`simulate` that keep a snapshot every
    1/``per_period`` of a mesh period (24 teeth at ``cfg.rpm``) over the whole measured window."""
    import math

    from gearpd_jax.simulation import characteristic_speed, time_step_bounds

    dt = cfg.dt if cfg.dt is not None else time_step_bounds(cfg, characteristic_speed(cfg))[0]
    period = mesh_period(cfg.rpm) or cfg.duration
    chunk = max(1, round(period / per_period / dt))
    return chunk, max(per_period, math.ceil(cfg.duration / (chunk * dt)) + 1)


def _write_snapshot_plot(path: str, res) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gearpd_jax.plot.particles import plot_particle_snapshots

    fig = plot_particle_snapshots(res, n=PLOT_SNAPSHOTS)
    s = res.summary
    fig.suptitle(f"{s['n_particles']} spheres of {s['diameter_mm']:g} mm, {s['rpm']:g} rpm, "
                 f"excitation {s['excitation']}, load class {s['load_class']}", fontsize=9)
    try:
        fig.savefig(path, dpi=120)
    finally:
        plt.close(fig)
    print(f"gearpd: wrote {path}", file=sys.stderr)


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gearpd", description="Differentiable DEM of particle dampers in gear holes.",
        epilog="Environment: GEARPD_CACHE_DIR (persistent XLA compilation cache, default "
               "~/.cache/gearpd-jax/xla), GEARPD_NO_CACHE=1 (no cache), GEARPD_KEEP_XLA_FLAGS=1 "
               "(leave XLA_FLAGS as given), GEARPD_DEBUG=1 (tracebacks instead of one-line errors).")
    parser.add_argument("--version", action="version", version=f"gearpd {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_simulate(sub)
    from gearpd_jax.cli import gear as _cli_gear  # noqa: PLC0415

    _cli_gear.add_subparsers(sub)
    from gearpd_jax.cli import design as _cli_design  # noqa: PLC0415

    _cli_design.add_subparsers(sub)
    from gearpd_jax.cli import gradient as _cli_gradient  # noqa: PLC0415

    _cli_gradient.add_subparsers(sub)
    from gearpd_jax.cli import cases as _cli_cases  # noqa: PLC0415

    _cli_cases.add_subparsers(sub)
    return parser


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    from gearpd_jax.xla_flags import setup_jax  # noqa: PLC0415

    setup_jax()  # float64 and the measured XLA:CPU flag, before JAX starts
    enable_compilation_cache()
    try:
        from gearpd_jax.engine.build import check_kernel_env  # noqa: PLC0415

        check_kernel_env()
        return int(args.func(args) or 0)
    except ValueError as exc:
        if os.environ.get("GEARPD_DEBUG"):
            raise
        msg = str(exc)
        key, sep, rest = msg.partition(":")
        flags = {k: f for f, k, _, _ in SIM_OPTIONS} | {"out": "--out", "out_path": "--out"}
        if sep and key in flags:  # name the option as the user typed it
            msg = f"{flags[key]}:{rest}"
        print(f"gearpd: error: {msg}", file=sys.stderr)
        return 2
    except FloatingPointError as exc:
        print(f"gearpd: error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        # Every file this run wrote is closed by now (rows are appended and closed one by one,
        # the output lock released). XLA's worker threads may still be running a dispatched
        # chunk: tearing the interpreter down under them crashed (SIGSEGV, "pure virtual method
        # called"), so the command line leaves at once; an in-process caller gets 130 back.
        print("gearpd: interrupted", file=sys.stderr)
        if argv is None:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
