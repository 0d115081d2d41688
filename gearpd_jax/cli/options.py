"""Options shared by the multi-case commands (``simulate``, ``cases``, ``sweep``, ``optimize``).

Parsing only: nothing here imports JAX, so ``--help`` and a refused option stay instant.
"""

from __future__ import annotations

import argparse
import math

SIM_OPTIONS = [
    # (flag, config key, type, help)
    ("--diameter-mm", "diameter_mm", float, "particle diameter, mm (default 3)"),
    ("--diameter2-mm", "diameter2_mm", float, "a second particle diameter, mm, for a two-size "
     "bed (with --mix)"),
    ("--mix", "mix", float, "number fraction of --diameter2-mm spheres in the bed, in [0, 1) "
     "(default 0: one size)"),
    ("--fill", "fill", float, "filling rate ψ in (0, 1]: bulk bed volume / hole volume (default 0.6)"),
    ("--bed-fraction", "bed_fraction", float, "solid fraction of the bed φ_bed (default 0.6)"),
    ("--restitution", "restitution", float, "coefficient of restitution e in (0, 1] (default 0.7)"),
    ("--friction", "friction", float, "sliding friction coefficient μ (default 0.3)"),
    ("--rolling-friction", "rolling_friction", float,
     "rolling friction coefficient μ_r, 0 = off (default 0)"),
    ("--rpm", "rpm", float, "gear speed, rev/min (default 600)"),
    ("--load-class", "load_class", int, "load class 1–7 of the paper's Table 3 (gear excitation; default 4)"),
    ("--frame", "frame", str, "full: rotating gravity, centrifugal, Euler, Coriolis; paper: Eq. 1 (default full)"),
    ("--excitation", "excitation", str,
     "gear (diffrax gear-mesh model), sine (shaker) or none (constant speed) (default gear)"),
    ("--preset", "gear_preset", str,
     "gear model parameters: physical or xiao2016 (calibrated to the paper's Adams runs) (default physical)"),
    ("--sine-accel", "sine_accel", float, "shaker acceleration amplitude, m/s² (default 200)"),
    ("--sine-freq", "sine_freq", float, "shaker frequency, Hz (default 240)"),
    ("--hole-diameter-mm", "hole_diameter_mm", float, "hole diameter, mm (default 15)"),
    ("--hole-depth-mm", "hole_depth_mm", float, "hole depth between the cover plates, mm (default 30)"),
    ("--hole-radius-mm", "hole_radius_mm", float, "pitch radius of the hole centre, mm (default 30)"),
    ("--gear-holes", "gear_holes", int, "lightening holes in the driven gear, each with a "
     "damper; the gear model's inertia loses them (default 8)"),
    ("--duration", "duration", float, "measured time after settling, s (default 0.1: one revolution at 600 rpm)"),
    ("--settle", "settle", None, "auto (default: settle until the dissipation per cycle is "
     "stationary, see --settle-window and --settle-max) or a settling time, s"),
    ("--settle-max", "settle_max", float, "cap of the automatic settle, s (default 0.5)"),
    ("--settle-window", "settle_window", int,
     "cycles of the excitation the automatic settle tests for stationarity, ≥ 4 (default 24: "
     "one gear revolution under the mesh excitation)"),
    ("--carrier-mass", "carrier_mass", float, "with --carrier: equivalent mass Me, kg (default: "
     "the paper's fit at --rpm, Eqs. 10 and Table 5)"),
    ("--carrier-stiffness", "carrier_stiffness", float, "with --carrier: equivalent stiffness "
     "Ke, N/m (default: Eq. 12 at --rpm)"),
    ("--carrier-damping", "carrier_damping", float, "with --carrier: equivalent damping Ce, "
     "N·s/m (default: Eq. 12 at --rpm)"),
    ("--carrier-start", "carrier_start", str, "with --carrier: periodic (the carrier starts on "
     "its periodic response to the gear's motion, no start-up ringing) or rest (default periodic)"),
    ("--youngs-modulus", "youngs_modulus", float, "particle Young's modulus, Pa (default 206e9)"),
    ("--material", "material", str, "particle material: steel, tungsten-alloy or lead (sets "
     "density, Young's modulus and Poisson ratio; gearpd_jax.config.MATERIALS) (default steel)"),
    ("--dt", "dt", float, "time step, s (default: contact time / 20, capped by 0.3 Rayleigh times)"),
    ("--seed", "seed", int, "seed of the random initial packing (default 0)"),
    ("--precision", "precision", int, "floating-point bits, 64 or 32 (default 64)"),
    ("--law", "law", str, "contact law: hertz (Hertz–Mindlin), linear (the paper's Eq. 5, k from "
     "Eq. 15, damping from e) or table4 (Eq. 5 with the paper's Table 4 coefficients, 1–9 mm) "
     "(default hertz)"),
    ("--fill-basis", "fill_basis", str, "how --fill counts spheres: bulk (bulk bed volume, N = ψ "
     "φ_bed V/v) or solid (the spheres' own volume, N = ψ V/v, capped at the densest packing) "
     "(default bulk)"),
    ("--tangential", "tangential", str, "Coulomb cap of the tangential force: trial (spring + "
     "damping at most μ max(F_n, 0)) or liggghts (as LIGGGHTS: spring at most μ|F_n|, damping "
     "only while sticking) (default trial)"),
]


MAX_RANGE_VALUES = 10_000  # values one range option may expand to
MAX_CASES = 1000  # cases a `gearpd cases` or `gearpd sweep` grid runs without --max-cases


def parse_range(text: str, name: str) -> list[float]:
    """``a:b:step`` (inclusive) or ``a,b,c`` → floats; ``ValueError`` naming ``name``."""
    try:
        if ":" in text:
            a, b, s = (float(t) for t in text.split(":"))
            if not (s > 0 and b >= a and math.isfinite(a) and math.isfinite(b)):
                raise ValueError
            n = round((b - a) / s)
            if n + 1 > MAX_RANGE_VALUES:
                raise OverflowError(n + 1)
            return [round(a + k * s, 10) for k in range(n + 1)]
        vals = [float(t) for t in text.split(",") if t.strip()]
        if not vals:
            raise ValueError
        return vals
    except OverflowError as e:
        raise ValueError(f"{name}: {text!r} expands to {e.args[0]:,} values, more than the "
                         f"{MAX_RANGE_VALUES:,} one range may hold") from None
    except ValueError:
        raise ValueError(f"{name}: expected 'start:stop:step' or a comma list, got {text!r}") from None


def check_grid_size(count: int, max_cases: int | None) -> None:
    """``ValueError`` naming ``--max-cases`` when a grid has more cases than it allows."""
    limit = MAX_CASES if max_cases is None else max_cases
    if limit < 1:
        raise ValueError(f"--max-cases: expected a positive integer, got {limit}")
    if count > limit:
        raise ValueError(f"--max-cases: the grid has {count:,} cases, more than {limit:,}"
                         + (f" (the default; pass --max-cases {count} to run them)"
                            if max_cases is None else ""))


def parse_grid(text: str, option: str, variable: str, unit: str = "") -> list[float]:
    """:func:`parse_range` within the design bounds of ``variable``; ``ValueError`` naming
    ``option``."""
    from gearpd_jax.design.objective import BOUNDS

    vals = parse_range(text, option)
    lo, hi = BOUNDS[variable]
    for v in vals:
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"{option}: {v!r} is outside the {variable} bounds [{lo}, {hi}]{unit} "
                             f"(in {text!r})")
    return vals


def add_target_arguments(p, what: str) -> None:
    """``--target-stderr REL`` and ``--max-seeds N`` (``cases``, ``sweep``, ``optimize``);
    ``what`` says what each command does to meet the target."""
    p.add_argument("--target-stderr", type=float, default=None, metavar="REL",
                   help=f"{what}, up to --max-seeds, until the standard error of its mean "
                        "dissipation per cycle is below REL × the mean, e.g. 0.1 (default: --seeds "
                        "only)")
    p.add_argument("--max-seeds", type=int, default=32,
                   help="the largest ensemble --target-stderr grows to (default 32)")


def add_cluster_arguments(p) -> None:
    """``--workers N`` and ``--scheduler ADDRESS``: where a multi-case command runs its cases
    (:mod:`gearpd_jax.cluster`; default: one after another in this process)."""
    g = p.add_argument_group("where the cases run (Dask; pip install -e '.[cluster]')")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run the cases on a local Dask cluster of N single-threaded worker "
                        "processes (e.g. one per core); rows are the serial run's, written by this "
                        "process as each case finishes (default: one case after another here)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run them on an existing Dask cluster instead (tcp://host:8786: `dask "
                        "scheduler` and `dask worker` processes, or dask-jobqueue on SLURM / PBS); "
                        "every worker needs gearpd-jax installed")


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """``--config``, ``--law``, ``--fill-basis``, ``--material`` and ``--preset`` (the model
    choices of ``gearpd simulate``)."""
    p.add_argument("--config", metavar="FILE.toml", default=None,
                   help="model keys from a TOML file as gearpd simulate reads it, or a shipped "
                   "configuration by name (xiao2016-paper: the paper's model); the design "
                   "variables and operating point come from this command's options")
    p.add_argument("--law", default=None, choices=("hertz", "linear", "table4"),
                   help="contact law: hertz (Hertz–Mindlin), linear (the paper's Eq. 5, damping "
                   "from e) or table4 (the paper's Table 4 coefficients) (default hertz)")
    p.add_argument("--fill-basis", default=None, choices=("bulk", "solid"),
                   help="how --fill counts spheres: bulk (N = ψ φ_bed V/v) or solid (N = ψ V/v, "
                   "capped at the densest packing) (default bulk)")
    p.add_argument("--material", default=None, choices=("steel", "tungsten-alloy", "lead"),
                   help="particle material (density, Young's modulus, Poisson ratio from "
                   "gearpd_jax.config.MATERIALS; the mass budget weighs it) (default steel)")
    p.add_argument("--preset", dest="gear_preset", default=None, choices=("physical", "xiao2016"),
                   help="gear model parameters of the mesh excitation: physical (derived from "
                   "the geometry) or xiao2016 (calibrated to the paper's Adams runs) (default "
                   "physical)")


def model_config(args) -> dict:
    """The SimulationConfig fields of ``--config`` (its model keys) and of the options
    ``add_model_arguments`` set (those given, overriding the file)."""
    from gearpd_jax.config import design_config

    cfg = {}
    if getattr(args, "config", None):
        try:
            cfg = design_config(args.config)
        except ValueError as e:
            raise ValueError(f"--config: {e}") from None
    from gearpd_jax.config import expand_material

    given = {k: getattr(args, k) for k in ("law", "fill_basis", "gear_preset")
             if getattr(args, k, None) is not None}
    material = getattr(args, "material", None)
    if material is not None:  # the option overrides the file's material values
        cfg = {k: v for k, v in cfg.items() if k not in ("density", "youngs_modulus", "poisson")}
        try:
            given |= expand_material({"material": material})
        except ValueError as e:
            raise ValueError(f"--{e}") from None
    return cfg | given


def default_excitation() -> str:
    """The gear-mesh excitation (part of the package), as in ``gearpd simulate``."""
    return "gear"
