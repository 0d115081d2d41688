"""User-facing configuration: one flat, validated record (the CLI options and TOML keys).

Units follow the option names: ``*_mm`` in millimetres, ``rpm`` in revolutions per minute,
``duration``/``settle``/``dt`` in seconds, ``sine_accel`` in m/s², ``sine_freq`` in Hz,
``youngs_modulus`` in Pa. Internally everything is converted to SI. Validation happens here,
before anything is compiled; every error is a ``ValueError`` that names the argument.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from typing import Any

from gearpd_jax.gear import paper as _paper

FRAMES = ("full", "paper")
EXCITATIONS = ("none", "sine", "gear")
LAWS = ("hertz", "linear", "table4")
# How the filling rate ψ sets the particle count (gearpd_jax.dem.packing.particle_count)
FILL_BASES = ("bulk", "solid")
# Table 4's diameters (mm): the range over which law "table4" interpolates its coefficients
TABLE4_RANGE_MM = (1.0, 9.0)
# Coulomb cap of the tangential spring (gearpd_jax.dem.contact.COULOMB_FORMS; kept here jax-free)
TANGENTIAL = ("trial", "liggghts")
GEAR_PRESETS = ("physical", "xiao2016")
CARRIER_STARTS = ("periodic", "rest")
PRECISIONS = (64, 32)
LOAD_CLASSES = tuple(sorted(_paper.LOAD_CLASSES))  # Table 3's classes


@dataclasses.dataclass(frozen=True)
class SimulationConfig:
    """A damper simulation case. Defaults: the small default case of ``gearpd simulate``.

    Attributes (units in the names; see the module docstring):
        diameter_mm: particle diameter (default 3 mm).
        diameter2_mm, mix: a two-size bed: the second diameter (mm) and its number fraction
            ``mix`` in [0, 1) (0, the default: one size). The fill counts both sizes' volume
            (:func:`gearpd_jax.dem.packing.mixed_counts`); the time step is the smaller
            sphere's. The ``table4`` law (one row per diameter) and the design path (one
            diameter per design) refuse a mixed bed.
        fill: filling rate ψ in (0, 1], read as ``fill_basis`` says.
        fill_basis: ``bulk`` (default: ψ is the bulk bed volume over the cavity volume,
            N = round(ψ φ_bed V / v_p)) or ``solid`` (ψ is the spheres' own volume over the
            cavity volume, N = round(ψ V / v_p), capped at the densest count the packing
            generator places for the seed; the cap is reported as ``fill_capped``).
        bed_fraction: solid fraction of the bed φ_bed (bulk basis only).
        restitution: coefficient of restitution e in (0, 1].
        friction: sliding friction μ ≥ 0.
        rolling_friction: rolling friction μ_r ≥ 0 (0 switches rolling resistance off).
        youngs_modulus, poisson, density: particle material (steel). A mapping given to
            :meth:`from_dict` (a TOML file, the command line's ``--material``) may name one of
            :data:`MATERIALS` as ``material`` instead; it sets these three.
        wall_youngs_modulus, wall_poisson: the gear's steel (40Cr).
        rpm: gear speed.
        load_class: the paper's load class 1–7 (gear excitation only).
        frame: ``full`` (gravity rotating, centrifugal, Euler, Coriolis) or ``paper`` (Eq. 1).
        excitation: ``gear`` (the diffrax mesh model, default), ``sine`` (shaker) or ``none``
            (constant speed).
        gear_preset: ``physical`` (derived from the gear's geometry and materials) or
            ``xiao2016`` (calibrated to the paper's Adams results; see docs/gear.md).
        sine_accel, sine_freq: shaker amplitude (m/s²) and frequency (Hz).
        hole_diameter_mm, hole_depth_mm, hole_radius_mm: the hole (hole_radius is the pitch
            radius of its centre).
        hole_angle_deg: angular position of the hole on the gear (gravity phase).
        gear_holes: lightening holes in the driven gear, each holding a damper (8, the paper's
            gear): the gear model's inertia loses that many holes (gear excitation), and a
            design evaluated over all holes (:class:`gearpd_jax.design.DesignSpec`, ``holes``)
            places them at ``2π k / gear_holes``.
        duration: measured time after settling, s.
        settle: ``"auto"`` (default: settle until the dissipation per cycle is stationary over
            the last ``settle_window`` cycles, see :mod:`gearpd_jax.steady`, at most
            ``settle_max`` s) or a fixed settling time, s (its measured window is checked by
            the same test).
        settle_max: the cap of the automatic settle, s (reaching it is reported, never silent).
        settle_window: cycles of the excitation the automatic settle tests (at least 4; the
            default 24 is one revolution of the 24-tooth gear under the mesh excitation, the
            period of gravity's swing, which the test removes from such a window; a shorter
            window cannot tell a bed that still locks in, losing 10–40 % per revolution, from
            that swing: docs/steady_state.md).
        dt: time step, s (None: from the Hertz contact and Rayleigh times).
        seed: packing seed. precision: 64 or 32 (bits).
        law: ``hertz``, ``linear`` (the paper's Eq. 5, k from Eq. 15 and damping from e) or
            ``table4`` (Eq. 5 with k_n, k_s, c_n, c_s exactly as the paper's Table 4 lists them,
            interpolated linearly in d over its 1–9 mm; ``restitution`` is then unused, the
            table's c_n sets the damping: see :mod:`gearpd_jax.dem.table4`).
        carrier: put the hole on the equivalent carrier (Eq. 2) and report De (Eq. 17).
        carrier_mass, carrier_stiffness, carrier_damping: Me (kg), Ke (N/m), Ce (N·s/m);
            None: the paper's values at this speed.
        carrier_start: ``periodic`` (default: the carrier starts on its periodic response to
            the imposed motion, :func:`gearpd_jax.dem.carrier.periodic_start`, so its lightly
            damped natural mode, with a decay time of 20–90 s, carries no start-up ringing
            into the window) or ``rest`` (z = ż = 0 at t = 0, as a run from standstill).
        overlap_smoothing (m), friction_smoothing (-): smoothing scales of the contact switch
            and of the Coulomb (and rolling-torque) limit; 0 gives the sharp law.
        tangential: the Coulomb cap of the tangential spring–dashpot (the contact law's
            ``coulomb``, see :mod:`gearpd_jax.dem.contact`): ``trial`` (default: the whole trial
            force −k_t ξ − γ_t v_t capped at μ max(F_n, 0)) or ``liggghts`` (LIGGGHTS
            ``tangential history``: the spring force −k_t ξ capped at μ|F_n|, the damping
            −γ_t v_t added only while sticking).
    """

    diameter_mm: float = 3.0
    diameter2_mm: float | None = None
    mix: float = 0.0
    fill: float = 0.6
    fill_basis: str = "bulk"
    bed_fraction: float = 0.6
    restitution: float = 0.7
    friction: float = 0.3
    rolling_friction: float = 0.0
    youngs_modulus: float = 206e9
    poisson: float = 0.28
    density: float = 7850.0
    wall_youngs_modulus: float = 206e9
    wall_poisson: float = 0.28
    rpm: float = 600.0
    load_class: int = 4
    frame: str = "full"
    excitation: str = "gear"
    gear_preset: str = "physical"
    sine_accel: float = 200.0
    sine_freq: float = 240.0
    hole_diameter_mm: float = 15.0
    hole_depth_mm: float = 30.0
    hole_radius_mm: float = 30.0
    hole_angle_deg: float = 0.0
    gear_holes: int = 8
    duration: float = 0.1
    settle: float | str = "auto"
    settle_max: float = 0.5
    settle_window: int = 24
    dt: float | None = None
    seed: int = 0
    precision: int = 64
    law: str = "hertz"
    carrier: bool = False
    carrier_mass: float | None = None
    carrier_stiffness: float | None = None
    carrier_damping: float | None = None
    carrier_start: str = "periodic"
    overlap_smoothing: float = 0.0
    friction_smoothing: float = 1e-3
    tangential: str = "trial"
    gravity: float = 9.81

    def __post_init__(self):
        validate(self)

    def replace(self, **changes) -> SimulationConfig:
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimulationConfig:
        """Build from a mapping whose keys are field names (``-`` accepted for ``_``); a
        ``material`` key names a row of :data:`MATERIALS` (:func:`expand_material`)."""
        names = {f.name for f in dataclasses.fields(cls)}
        clean = {}
        for k, v in expand_material({k.replace("-", "_"): v for k, v in d.items()}).items():
            if k not in names:
                raise ValueError(f"config: unknown key {k!r}")
            clean[k] = v
        return cls(**clean)

    @classmethod
    def from_toml(cls, path) -> SimulationConfig:
        """Read a TOML file with the same keys (a ``[simulate]`` table or top level), or a
        shipped configuration by name (:data:`SHIPPED`, e.g. ``"xiao2016-paper"``)."""
        return cls.from_dict(read_toml(path))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def count_fraction(self) -> float:
        """The solid fraction N counts with: φ_bed on the bulk basis, 1 on the solid basis."""
        return float(self.bed_fraction) if self.fill_basis == "bulk" else 1.0

    @property
    def mixed(self) -> bool:
        """Whether the bed has two sizes (``mix > 0``)."""
        return self.mix > 0

    @property
    def second_diameter_mm(self) -> float:
        """``diameter2_mm`` of a mixed bed (``ValueError`` naming it when unset)."""
        if self.diameter2_mm is None:
            raise ValueError("diameter2_mm: a mixed bed needs the second diameter")
        return float(self.diameter2_mm)

    @property
    def auto_settle(self) -> bool:
        """Whether the settle ends at steady state (``settle="auto"``)."""
        return isinstance(self.settle, str)

    @property
    def settle_horizon(self) -> float:
        """The longest settle this case can run, s: ``settle`` or, when automatic, ``settle_max``."""
        return float(self.settle_max) if self.auto_settle else float(self.settle)


#: Configurations shipped with the package (``gearpd_jax/configs/NAME.toml``), by name.
SHIPPED = ("xiao2016-paper",)

#: Particle materials by name: density (kg/m³), Young's modulus (Pa), Poisson ratio. Steel is the
#: default of :class:`SimulationConfig`; the tungsten heavy alloy is a 90 % W grade (ASTM B777
#: class 1, typical datasheet values: 17.0 g/cm³, 320 GPa); lead is the handbook's pure lead
#: (11.34 g/cm³, 16 GPa, ν 0.44). Restitution and friction stay separate design variables.
MATERIALS = {
    "steel": {"density": 7850.0, "youngs_modulus": 206e9, "poisson": 0.28},
    "tungsten-alloy": {"density": 17000.0, "youngs_modulus": 320e9, "poisson": 0.28},
    "lead": {"density": 11340.0, "youngs_modulus": 16e9, "poisson": 0.44},
}


def expand_material(d: dict[str, Any]) -> dict[str, Any]:
    """``d`` with a ``material`` name replaced by its :data:`MATERIALS` fields; ``ValueError``
    naming ``material`` for an unknown name or when ``d`` also sets one of those fields."""
    if d.get("material") is None:
        return {k: v for k, v in d.items() if k != "material"}
    name = d["material"]
    if name not in MATERIALS:
        raise ValueError(f"material: unknown material {name!r}; expected one of {tuple(MATERIALS)}")
    both = [k for k in MATERIALS[name] if d.get(k) is not None]
    if both:
        raise ValueError(f"material: {name!r} sets {', '.join(both)}; give either the material "
                         "or the values")
    return {k: v for k, v in d.items() if k != "material"} | MATERIALS[name]
#: Keys a sweep or a search sets itself (its design variables and operating point).
DESIGN_KEYS = ("diameter_mm", "fill", "restitution", "rpm", "load_class", "excitation", "settle",
               "duration", "seed")


def config_path(path) -> str:
    """``path``, or the shipped configuration of that name when no such file exists."""
    import os  # noqa: PLC0415

    if not os.path.exists(path) and str(path) in SHIPPED:
        return os.path.join(os.path.dirname(__file__), "configs", f"{path}.toml")
    return str(path)


def read_toml(path) -> dict:
    """The keys of a configuration file (or a shipped one by name), validated as a config."""
    path = config_path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ValueError(f"config: cannot read {path}: {exc.strerror} (shipped configurations: "
                         f"{', '.join(SHIPPED)})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config: {path} is not valid TOML: {exc}") from None
    if "simulate" in data and isinstance(data["simulate"], dict):
        data = data["simulate"]
    SimulationConfig.from_dict(data)  # unknown keys and bad values, named
    return expand_material({k.replace("-", "_"): v for k, v in data.items()})


def design_config(path) -> dict:
    """A configuration file's model keys for a sweep or a search: everything but the design
    variables and the operating point (:data:`DESIGN_KEYS`), which their own options set."""
    return {k: v for k, v in read_toml(path).items() if k not in DESIGN_KEYS}


def settle_arg(text: str):
    """The command line's ``--settle``: ``auto`` or a time in s (an ``argparse`` type)."""
    import argparse  # noqa: PLC0415

    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or a time in s, got {text!r}") from None


def _num(name, value, lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    if integer and int(value) != value:
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ValueError(f"{name}: must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    if hi is not None and (value >= hi if hi_open else value > hi):
        raise ValueError(f"{name}: must be {'<' if hi_open else '<='} {hi}, got {value!r}")


def validate(c: SimulationConfig) -> None:
    """Raise ``ValueError`` naming the first bad argument."""
    _num("hole_diameter_mm", c.hole_diameter_mm, 0, lo_open=True)
    _num("hole_depth_mm", c.hole_depth_mm, 0, lo_open=True)
    _num("hole_radius_mm", c.hole_radius_mm, 0)
    _num("diameter_mm", c.diameter_mm, 0, lo_open=True)
    limit = min(c.hole_diameter_mm, c.hole_depth_mm)
    if c.diameter_mm >= limit:
        raise ValueError(
            f"diameter_mm: {c.diameter_mm} mm does not fit in the hole "
            f"({c.hole_diameter_mm} mm diameter × {c.hole_depth_mm} mm deep)"
        )
    _num("mix", c.mix, 0, 1, hi_open=True)
    if c.diameter2_mm is not None:
        _num("diameter2_mm", c.diameter2_mm, 0, lo_open=True)
        if c.diameter2_mm >= limit:
            raise ValueError(
                f"diameter2_mm: {c.diameter2_mm} mm does not fit in the hole "
                f"({c.hole_diameter_mm} mm diameter × {c.hole_depth_mm} mm deep)")
    if c.mix > 0 and c.diameter2_mm is None:
        raise ValueError(f"mix: {c.mix} of a second size needs diameter2_mm")
    _num("fill", c.fill, 0, 1, lo_open=True)
    _num("bed_fraction", c.bed_fraction, 0, 0.74048, lo_open=True)
    _num("restitution", c.restitution, 0, 1, lo_open=True)
    _num("friction", c.friction, 0)
    _num("rolling_friction", c.rolling_friction, 0)
    _num("youngs_modulus", c.youngs_modulus, 0, lo_open=True)
    _num("wall_youngs_modulus", c.wall_youngs_modulus, 0, lo_open=True)
    _num("poisson", c.poisson, -1, 0.5, lo_open=True, hi_open=True)
    _num("wall_poisson", c.wall_poisson, -1, 0.5, lo_open=True, hi_open=True)
    _num("density", c.density, 0, lo_open=True)
    _num("rpm", c.rpm, 0)
    _num("load_class", c.load_class, integer=True)
    if c.load_class not in LOAD_CLASSES:
        raise ValueError(f"load_class: unknown load class {c.load_class!r}; expected 1–7")
    if c.frame not in FRAMES:
        raise ValueError(f"frame: unknown frame {c.frame!r}; expected one of {FRAMES}")
    if c.excitation not in EXCITATIONS:
        raise ValueError(f"excitation: unknown excitation {c.excitation!r}; expected one of {EXCITATIONS}")
    if c.gear_preset not in GEAR_PRESETS:
        raise ValueError(f"gear_preset: unknown preset {c.gear_preset!r}; expected one of {GEAR_PRESETS}")
    if c.law not in LAWS:
        raise ValueError(f"law: unknown contact law {c.law!r}; expected one of {LAWS}")
    lo, hi = TABLE4_RANGE_MM
    if c.law == "table4" and not lo <= c.diameter_mm <= hi:
        raise ValueError(f"diameter_mm: law 'table4' tabulates {lo:g}–{hi:g} mm, got "
                         f"{c.diameter_mm!r} mm (use law 'linear' for Eq. 15's stiffness at any size)")
    if c.law == "table4" and c.mix > 0:
        raise ValueError("law: 'table4' has one row of coefficients per diameter and no rule for "
                         "a mixed bed; use 'hertz' or 'linear' with mix > 0")
    if c.fill_basis not in FILL_BASES:
        raise ValueError(f"fill_basis: unknown basis {c.fill_basis!r}; expected one of {FILL_BASES}")
    _num("sine_accel", c.sine_accel, 0)
    _num("sine_freq", c.sine_freq, 0)
    _num("hole_angle_deg", c.hole_angle_deg)
    _num("duration", c.duration, 0, lo_open=True)
    if isinstance(c.settle, str):
        if c.settle != "auto":
            raise ValueError(f"settle: expected 'auto' or a time in s, got {c.settle!r}")
    else:
        _num("settle", c.settle, 0)
    _num("settle_max", c.settle_max, 0, lo_open=True)
    _num("settle_window", c.settle_window, 4, integer=True)
    _num("gear_holes", c.gear_holes, 1, 36, integer=True)
    if c.dt is not None:
        _num("dt", c.dt, 0, lo_open=True)
    _num("seed", c.seed, 0, integer=True)
    if c.precision not in PRECISIONS:
        raise ValueError(f"precision: expected 64 or 32, got {c.precision!r}")
    if not isinstance(c.carrier, bool):
        raise ValueError(f"carrier: expected true or false, got {c.carrier!r}")
    for name in ("carrier_mass", "carrier_stiffness"):
        v = getattr(c, name)
        if v is not None:
            _num(name, v, 0, lo_open=True)
    if c.carrier_damping is not None:
        _num("carrier_damping", c.carrier_damping, 0)
    if c.carrier_start not in CARRIER_STARTS:
        raise ValueError(f"carrier_start: unknown start {c.carrier_start!r}; expected one of "
                         f"{CARRIER_STARTS}")
    _num("overlap_smoothing", c.overlap_smoothing, 0)
    _num("friction_smoothing", c.friction_smoothing, 0)
    if c.tangential not in TANGENTIAL:
        raise ValueError(f"tangential: unknown Coulomb form {c.tangential!r}; expected one of {TANGENTIAL}")
    _num("gravity", c.gravity)
