"""The design relaxation and the design objective.

Design variables (physical units of the CLI): particle diameter ``d`` (mm), filling rate ``ψ``,
restitution ``e`` and, optionally, sliding friction ``μ``, rolling friction ``μ_r``, particle
density ``ρ`` (kg/m³; Young's modulus and Poisson ratio stay those of the configuration's
material), the hole: its diameter ``D_h``, depth ``L_h`` and pitch radius ``R_p`` (mm), and a
two-size bed: a second diameter ``d₂`` (mm) and its number fraction ``X`` — a design point
``x = (d, ψ, e[, μ[, μ_r[, ρ[, D_h[, L_h[, R_p[, d₂[, X]]]]]]]]])`` (:data:`VARIABLES` in order,
:func:`design_tuple`; :meth:`DesignSpec.point` fills the entries before the last one given from
the configuration). Bounds (:data:`BOUNDS`) are handled by
the logistic transform ``x = lo + (hi - lo) σ(u)``, ``u ∈ ℝ`` (:func:`to_physical`,
:func:`to_unconstrained`): the optimiser works on ``u``, every ``u`` is a feasible design.

Occupancy relaxation (why: N(d, ψ) is an integer, so the plain objective is piecewise constant in
``ψ`` and jumps in ``d``). The continuous particle count

.. math::  n(d, ψ) = ψ\\,φ_{bed}\\,V_{hole} / (π d^3 / 6)

fills ``n_slots ≥ ⌊n⌋ + 1`` fixed slots with weights ``w_k = clip(n − k, 0, 1)`` (k = 0, 1, …):
⌊n⌋ whole particles, one partial slot of weight ``n − ⌊n⌋`` and zero-weight slots. The weights
scale a slot's mass, inertia and contact forces (the rule of :attr:`gearpd_jax.Model.occupancy`).
Properties and limits:

* exact at integer n: weights in {0, 1}, and a zero-weight slot has no effect on the whole
  particles and no share in any energy; the initial packing is *nested* (the first k slots of a
  packing with more slots are the k-particle packing, :func:`nested_packing`), so the objective
  at integer n equals the unrelaxed k-particle run with the same seed (tested);
* continuous in (d, ψ) and differentiable almost everywhere (the weights are piecewise linear in
  n, so ``dE/dd`` contains ``∂E/∂n · dn/dd``, the change in particle count);
* between integers the partial slot is a sphere of the full size with a fraction of the mass and
  of the contact forces — not a physical particle; zero-weight slots move (pushed by whole
  particles and walls) and pass through each other;
* the initial positions are constants of the design (generated at the largest radius of a
  finite-difference stencil so that no stencil point starts overlapped): gradients are at a fixed
  initial packing, and the settling phase removes the packing's memory in the ensemble mean.

Two-size beds (a point with ``d₂`` and ``X``): the bed's solid volume ψ φ_bed V is shared as
``n₁ v₁ + n₂ v₂`` with ``n₂ = X (n₁ + n₂)`` (the count rule of
:func:`gearpd_jax.dem.packing.mixed_counts`, not rounded), so the total ``n = ψ φ_bed V /
((1 − X) v₁ + X v₂)``; the first slots (as many as the stencil's largest ``n₁`` needs) are spheres
of ``d``, the rest of ``d₂``, each group weighted like a one-size bed (``clip(n₁ − k, 0, 1)``,
``clip(n₂ − k, 0, 1)``). The packing is :func:`gearpd_jax.dem.packing.mixed_packing` of the two
groups (not nested in the counts; a bed that does not pack is refused naming ``fill``: there is
no count cap). Exact at integer ``n₁, n₂``: the run of those spheres (tested against
``simulate``).

Objective: energy dissipated in the particles over a measurement window after settling, per mesh
cycle (60 / (24 rpm) s) and in total, for one hole or the gear's holes at angles ``2π k / holes``
(gravity's phase differs), summed over holes and averaged over an ensemble of packings (seeds);
members are evaluated as one ``vmap`` (see :func:`member_dissipation`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from gearpd_jax.config import SimulationConfig
from gearpd_jax.dem import pairs as _pairs
from gearpd_jax.dem.integrate import shifted
from gearpd_jax.dem.packing import _fcc_sites, densest_count, random_packing
from gearpd_jax.gear.paper import mesh_period
from gearpd_jax.rollout import initial_state, resolve_backend, run_blocks
from gearpd_jax.simulation import (
    MAX_REBUILD_EVERY,
    allocate_pairs,
    build,
    make_excitation,
    simulate,
    start_carrier,
)
from gearpd_jax.steady import cycle_time, per_cycle_series, revolution_cycles, stationarity

#: Bounds of the design variables (physical units: diameter, hole_diameter, hole_depth and
#: pitch_radius in mm, density in kg/m³, the rest dimensionless). Density: from aluminium-like
#: (2 000) to tungsten alloy (19 000); the hole's depth at most the paper gear's face width
#: (30 mm). The hole's rim constraints on the gear: :meth:`gearpd_jax.design.goals.DesignProblem.project`.
BOUNDS = {
    "diameter": (1.0, 9.0),
    "fill": (0.2, 0.95),
    "restitution": (0.3, 0.95),
    "friction": (0.0, 1.0),
    "rolling_friction": (0.0, 0.1),
    "density": (2000.0, 19000.0),
    "hole_diameter": (6.0, 40.0),
    "hole_depth": (6.0, 30.0),
    "pitch_radius": (15.0, 50.0),
    "diameter2": (1.0, 9.0),
    "mix": (0.0, 0.95),
}
VARIABLES = tuple(BOUNDS)
#: Position of each design variable in a design point x = (d_mm, fill, e[, mu[, …]]).
INDEX = {name: k for k, name in enumerate(VARIABLES)}
#: The SimulationConfig field each design variable sets (same units).
CONFIG_FIELD = {"diameter": "diameter_mm", "fill": "fill", "restitution": "restitution",
                "friction": "friction", "rolling_friction": "rolling_friction",
                "density": "density", "hole_diameter": "hole_diameter_mm",
                "hole_depth": "hole_depth_mm", "pitch_radius": "hole_radius_mm",
                "diameter2": "diameter2_mm", "mix": "mix"}
#: The design entries that change the hole (the packing and the pair-list box then follow
#: the stencil's smallest and largest hole, :func:`prepare`).
HOLE_VARIABLES = ("hole_diameter", "hole_depth", "pitch_radius")


def to_physical(u, name):
    """Unconstrained ``u`` → bounded design value (logistic transform)."""
    lo, hi = BOUNDS[name]
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def to_unconstrained(x, name):
    """Bounded design value → ``u`` (inverse logistic); ``x`` strictly inside the bounds."""
    lo, hi = BOUNDS[name]
    x = jnp.asarray(x, float)
    if not bool(jnp.all((x > lo) & (x < hi))):
        raise ValueError(f"{name}: {x} must lie strictly inside the bounds ({lo}, {hi})")
    p = (x - lo) / (hi - lo)
    return jnp.log(p) - jnp.log1p(-p)


def validate_design(*x) -> None:
    """``ValueError`` naming the first design variable of ``x = (d, ψ, e[, μ[, …]])`` (in
    :data:`VARIABLES` order; ``None`` entries skipped, but not before a given one) outside its
    bounds."""
    if len(x) > len(VARIABLES):
        raise ValueError(f"design: {len(x)} entries, at most {len(VARIABLES)} ({VARIABLES})")
    given = [k for k, v in enumerate(x) if v is not None]
    last = given[-1] if given else -1
    for k in range(last):
        if x[k] is None:
            raise ValueError(f"{VARIABLES[last]}: a design with {VARIABLES[last]} also gives "
                             f"{VARIABLES[k]} (x = {VARIABLES[:last + 1]}, in this order)")
    for name, v in zip(VARIABLES, x):
        if v is None:
            continue
        lo, hi = BOUNDS[name]
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"{name}: {v!r} is outside the design bounds [{lo}, {hi}]")


def design_tuple(*x) -> tuple:
    """The design point ``x = (d_mm, ψ, e[, μ[, …]])`` (:data:`INDEX`) without trailing
    ``None`` entries, validated (:func:`validate_design`)."""
    validate_design(*x)
    x = tuple(x)
    while x and x[-1] is None:
        x = x[:-1]
    return x


def design_arguments(x) -> tuple[tuple, dict]:
    """Design point ``x`` (:data:`VARIABLES` order) as :func:`evaluate_design`,
    :func:`evaluate_to_target` and :func:`gearpd_jax.design.batch.evaluate_speeds` take it:
    ``((d, ψ, e, μ or None), {"rolling_friction": μ_r, "rest": (ρ, …)})``, each keyword only
    where ``x`` has the entry."""
    x = tuple(x)
    kw: dict = {}
    if len(x) > 4:
        kw["rolling_friction"] = x[4]
    if len(x) > 5:
        kw["rest"] = x[5:]
    return (*x[:3], x[3] if len(x) > 3 else None), kw


def stderr_of_mean(a) -> float:
    """Standard error of the mean of the samples ``a`` (NaN for fewer than two)."""
    a = np.asarray(a, float)
    return float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1 else float("nan")


def continuous_count(diameter_m, fill, hole_radius, hole_depth, bed_fraction=0.6):
    """n(d, ψ) = ψ φ_bed π R² L / (π d³ / 6) (differentiable, not rounded)."""
    return fill * bed_fraction * hole_radius**2 * hole_depth * 6.0 / diameter_m**3


def slot_weights(n_cont, n_slots: int):
    """Occupancy weights (n_slots,): ``clip(n − k, 0, 1)``; whole slots first."""
    k = jnp.arange(n_slots, dtype=jnp.result_type(n_cont, float))
    return jnp.clip(n_cont - k, 0.0, 1.0)


def slots_for(n_cont: float) -> int:
    """Slots needed for a continuous count: ⌊n⌋ + 1 (the partial slot; at integer n a zero slot)."""
    return math.floor(n_cont + 1e-12) + 1


def nested_packing(n: int, radius: float, hole_radius: float, hole_depth: float, seed: int = 0,
                   gap: float = 0.02) -> np.ndarray:
    """Random non-overlapping positions (n, 3) whose first k rows do not depend on n.

    A random permutation of the sites of the richest of 16 randomly shifted FCC lattices
    (jittered inside the gap), so packings with different slot counts share their leading slots.
    When the lattice has fewer than n sites: random sequential addition (also nested), and when
    that jams, :func:`gearpd_jax.random_packing` (not nested)."""
    rng = np.random.default_rng(seed)
    spacing = 2 * radius * (1 + gap)
    # The richest of 16 random lattice shifts (the choice does not depend on n: nested).
    shifts = rng.uniform(-0.5, 0.5, (16, 3)) * spacing
    sites = max((_fcc_sites(radius, hole_radius, hole_depth / 2, spacing, sh) for sh in shifts), key=len)
    if len(sites) < n:
        pts = _rsa(n, radius * (1 + gap), radius, hole_radius, hole_depth, rng)
        if pts is not None:
            return pts
        return random_packing(n, radius, hole_radius, hole_depth, seed=seed, gap=gap)
    order = rng.permutation(len(sites))
    jit = rng.uniform(-1.0, 1.0, (len(sites), 3)) * (0.45 * gap * radius)
    pts = (sites[order] + jit[order])[:n]
    rho = np.hypot(pts[:, 0], pts[:, 1])
    lim = hole_radius - radius
    pts[:, :2] *= np.where(rho > lim, lim / np.maximum(rho, 1e-300), 1.0)[:, None]
    pts[:, 2] = np.clip(pts[:, 2], -(hole_depth / 2 - radius), hole_depth / 2 - radius)
    return pts


def _rsa(n, r_excl, radius, hole_radius, hole_depth, rng, candidates=200_000):
    """Random sequential addition (nested by construction: candidates are drawn one by one
    from one stream, so the first k accepted do not depend on n); None if it jams."""
    rmax, zmax = hole_radius - radius, hole_depth / 2 - radius
    if rmax < 0 or zmax < 0:
        return None
    acc = np.empty((n, 3))
    k = 0
    batch = 4096
    drawn = 0
    while k < n and drawn < candidates:
        rr = rmax * np.sqrt(rng.uniform(size=batch))
        ph = rng.uniform(0, 2 * np.pi, batch)
        cand = np.stack([rr * np.cos(ph), rr * np.sin(ph), rng.uniform(-zmax, zmax, batch)], 1)
        drawn += batch
        # Candidates too close to a point accepted before this batch are rejected in one
        # vectorised test; the survivors are then checked in order against the points accepted
        # within the batch (the same acceptances as a one-by-one loop).
        if k:
            d2 = np.min(np.sum((cand[:, None, :] - acc[None, :k]) ** 2, axis=-1), axis=1)
            cand = cand[d2 >= (2 * r_excl) ** 2]
        k0 = k
        for c in cand:
            if k == k0 or np.min(np.sum((acc[k0:k] - c) ** 2, axis=1)) >= (2 * r_excl) ** 2:
                acc[k] = c
                k += 1
                if k == n:
                    break
    return acc if k == n else None


@dataclasses.dataclass(frozen=True)
class DesignSpec:
    """Operating point and ensemble of a design evaluation.

    Attributes:
        rpm, load_class: speed and the paper's load class.
        excitation: ``gear`` (the mesh model), ``sine`` or ``none`` (see SimulationConfig).
        holes: 1 (the hole at ``hole_angle_deg``) or the number of holes on the gear
            (``gear_holes`` of the configuration, 8 in the paper), at angles
            ``hole_angle + 2π k / holes``; their dissipations are summed.
        seeds: initial packings of the ensemble (common to every design: common random numbers).
        settle: ``"auto"`` (default) or a settling time, s. ``"auto"`` is resolved per stencil
            (or speed batch) by :func:`pilot_settle`: one ``simulate`` of the centre design
            with the first seed and ``settle="auto"``, times :data:`PILOT_MARGIN`, shared by
            every design and seed of the stencil (one compiled settle, common random numbers).
        duration: measurement window, s.
        config: other SimulationConfig fields (hole size, friction, dt, law, …) as a dict.
    """

    rpm: float = 600.0
    load_class: int = 4
    excitation: str = "gear"
    holes: int = 1
    seeds: tuple = (0, 1, 2, 3)
    settle: float | str = "auto"
    duration: float = 0.01
    config: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.holes, int) or self.holes < 1:
            raise ValueError(f"holes: expected a positive integer, got {self.holes!r}")
        if len(self.seeds) < 1:
            raise ValueError("seeds: need at least one seed")
        cfg = self.base_config(3.0, 0.6, 0.7)  # validates the rest
        if self.holes not in (1, cfg.gear_holes):
            raise ValueError(f"holes: {self.holes} is neither 1 (one hole) nor the gear's "
                             f"{cfg.gear_holes} holes (gear_holes)")
        if cfg.mixed:
            raise ValueError("mix: a two-size bed is a design of its own: give diameter2 and "
                             "mix as design entries (x = (…, diameter2, mix)), not in config")

    def base_config(self, diameter_mm, fill, restitution, *rest) -> SimulationConfig:
        """The SimulationConfig of design ``(d, ψ, e[, μ[, …]])`` (:data:`CONFIG_FIELD`: each
        entry given replaces the configuration's value) at the spec's operating point."""
        kw = dict(self.config)
        for name, v in zip(VARIABLES[3:], rest):
            if v is not None:
                kw[CONFIG_FIELD[name]] = float(v)
        return SimulationConfig(diameter_mm=float(diameter_mm), fill=float(fill),
                                restitution=float(restitution), rpm=float(self.rpm),
                                load_class=int(self.load_class), excitation=self.excitation,
                                settle=self.settle if isinstance(self.settle, str)
                                else float(self.settle), duration=float(self.duration), **kw)

    def point(self, design: dict) -> tuple:
        """The design point ``x`` of ``{name: value}`` (:data:`VARIABLES`): up to the last
        variable ``design`` names (d, ψ, e at least), the entries it does not name taken from
        the configuration (d, ψ, e: 3 mm, 0.6, 0.7) (``ValueError`` naming an unknown
        variable; the point is validated)."""
        unknown = [k for k in design if k not in INDEX]
        if unknown:
            raise ValueError(f"vary: unknown design variable {unknown[0]!r}; expected {VARIABLES}")
        last = max([2] + [INDEX[k] for k in design])  # d, ψ, e at least
        cfg = self.base_config(design.get("diameter", 3.0), design.get("fill", 0.6),
                               design.get("restitution", 0.7))
        x = []
        for n in VARIABLES[:last + 1]:
            v = design[n] if n in design else getattr(cfg, CONFIG_FIELD[n])
            if v is None:
                raise ValueError(f"{n}: a design with {VARIABLES[last]} needs a {n} value")
            x.append(float(v))
        return design_tuple(*x)

    @property
    def mesh_period(self) -> float:
        period = mesh_period(self.rpm)
        return float("nan") if period is None else period


#: The design path's settle is the pilot's automatic settle times this factor (other seeds and
#: the stencil's other designs may settle a little later than the pilot).
PILOT_MARGIN = 1.25


@functools.lru_cache(maxsize=256)
def _pilot(cfg: SimulationConfig) -> tuple[float, bool]:
    msgs: list[str] = []
    cfg = cfg.replace(duration=cycle_time(cfg.rpm, cfg.excitation, cfg.sine_freq))
    try:
        res = simulate(cfg, progress=False, log=msgs.append)
    except ValueError as err:
        if not str(err).startswith("fill:") or cfg.mixed:  # a two-size bed has no count cap
            raise
        # The design's count does not pack: its stencil is capped at what the generator places
        # (_packings), so the pilot settles that capped bed (the first seed's densest count).
        res = simulate(_capped_config(cfg), progress=False, log=msgs.append)
    return float(res.summary["settle_s"]), bool(res.summary["settle_capped"])


def _capped_config(cfg: SimulationConfig) -> SimulationConfig:
    """``cfg`` with its filling rate lowered to the densest count the packing generator places
    for its seed (the count cap of the design path)."""
    r, hole_r, depth = cfg.diameter_mm * 0.5e-3, cfg.hole_diameter_mm * 0.5e-3, cfg.hole_depth_mm * 1e-3
    n_cap = densest_count(r, hole_r, depth, seed=cfg.seed)
    if n_cap < 1:
        raise ValueError(f"diameter: a sphere of {cfg.diameter_mm:g} mm does not fit in the hole")
    per_fill = float(continuous_count(2 * r, 1.0, hole_r, depth, cfg.count_fraction))
    return cfg.replace(fill=n_cap / per_fill)


def pilot_settle(spec: DesignSpec, design, log=None) -> float:
    """The fixed settle (s) that ``spec.settle="auto"`` stands for at ``design``: the automatic
    settle of one ``simulate`` run (the first seed's random packing, one hole at the spec's hole
    angle) times :data:`PILOT_MARGIN`. A numeric ``spec.settle`` is returned as is. Cached per
    configuration for the session; a capped pilot is reported on ``log``."""
    if not isinstance(spec.settle, str):
        return float(spec.settle)
    cfg = spec.base_config(*design).replace(seed=int(spec.seeds[0]), carrier=False)
    t, capped = _pilot(cfg)
    if capped:
        (log or (lambda m: print(f"gearpd: {m}", file=sys.stderr)))(
            f"the settle pilot at {design[0]:g} mm, {spec.rpm:g} rpm reached settle_max = "
            f"{cfg.settle_max:g} s without a stationary window; using it")
    return PILOT_MARGIN * t


class Prepared(NamedTuple):
    """Host-side set-up shared by every design of a stencil (same shapes, one compilation).

    ``model``: template Model (statics, dt, excitation) with ``n_slots`` slots; ``pos``:
    packings (S, n_slots, 3); ``angles`` (H,) hole angles; ``pairs``: pair-list template;
    ``settle_blocks``, ``meas_blocks``: block counts; ``hole_radius``, ``hole_depth``,
    ``bed_fraction``: for the continuous count; ``n_cap``: the count cap (the number of
    spheres the packing generator places, ``inf`` when the designs' counts fit); ``settle_s``:
    the settle the blocks stand for, s (``"auto"`` resolved); ``cycle_s`` and
    ``revolution_cycles``: the excitation's cycle and the gravity swing's period in cycles for
    the window's stationarity test (:func:`window_stationarity`); ``backend``: the engine the
    members run on (:func:`gearpd_jax.rollout.resolve_backend`)."""

    model: Any
    pos: jnp.ndarray
    angles: jnp.ndarray
    pairs: Any
    settle_blocks: int
    meas_blocks: int
    hole_radius: float
    hole_depth: float
    bed_fraction: float
    mesh_period: float
    measured_time: float
    n_cap: float = math.inf
    settle_s: float = math.nan
    cycle_s: float = math.nan
    revolution_cycles: float | None = None
    backend: Any = None  # the rollout's Backend (None: resolve_backend(model))
    first_slots: int = 0  # a two-size bed: the slots of the first diameter (0: one size)


@functools.lru_cache(maxsize=64)
def _packings(n_slots: int, r_pack: float, hole_r: float, depth: float, seeds: tuple,
              explicit: bool):
    """Nested packings (S, n, 3) for ``seeds`` and the cap (``inf`` if not capped).

    The count rule: when the generator (:func:`nested_packing` and its fallbacks) cannot place
    ``n_slots`` spheres for every seed, the slots are capped at the largest smaller count it
    places for every seed (unless the slot count was asked for explicitly: then the
    generator's ``ValueError`` naming ``fill``)."""
    try:
        pos = np.stack([nested_packing(n_slots, r_pack, hole_r, depth, seed=s) for s in seeds])
        return _frozen(pos), math.inf
    except ValueError:
        if explicit:
            raise
    for n in range(n_slots - 1, 0, -1):
        try:
            pos = np.stack([nested_packing(n, r_pack, hole_r, depth, seed=s) for s in seeds])
        except ValueError:
            continue
        return _frozen(pos), float(n)
    raise ValueError(f"diameter: a sphere of {2e3 * r_pack:.3g} mm does not fit in the hole "
                     f"({2e3 * hole_r:.3g} mm × {1e3 * depth:.3g} mm)")


@functools.lru_cache(maxsize=64)
def _mixed_packings(n1: int, r1: float, n2: int, r2: float, hole_r: float, depth: float,
                    seeds: tuple):
    """Two-size packings (S, n1 + n2, 3): ``n1`` slots of radius ``r1`` first
    (:func:`gearpd_jax.dem.packing.mixed_packing`: the larger spheres packed, the smaller added by
    random sequential addition). Where that finds no room (two sizes close to each other: the
    gaps between the larger spheres are too small for the second), every slot is placed at the
    larger radius (:func:`nested_packing`), the first ``n1`` sites to the first group; a bed
    neither places raises ``ValueError`` naming ``fill``."""
    from gearpd_jax.dem.packing import mixed_packing  # noqa: PLC0415

    def one(seed):
        try:
            return mixed_packing(n1, r1, n2, r2, hole_r, depth, seed=seed)
        except ValueError as err:
            try:
                return nested_packing(n1 + n2, max(r1, r2), hole_r, depth, seed=seed)
            except ValueError:
                raise err from None

    return _frozen(np.stack([one(s) for s in seeds]))


def mixed_continuous_count(diameter_m, diameter2_m, mix, fill, hole_radius, hole_depth,
                           bed_fraction=0.6):
    """The total n = n₁ + n₂ of a two-size bed, ψ φ_bed π R² L / ((1 − X) v₁ + X v₂)
    (differentiable, not rounded; n₂ = X n)."""
    v1 = diameter_m**3 / 6.0
    v2 = diameter2_m**3 / 6.0
    return fill * bed_fraction * hole_radius**2 * hole_depth / ((1.0 - mix) * v1 + mix * v2)


def _frozen(a):
    a.setflags(write=False)
    return a


def _template_model(cfg: SimulationConfig, n_slots: int, table_dt: float | None):
    """The Model of ``cfg`` with ``n_slots`` slots (no packing is generated here; the gear's
    kinematics table on a ``table_dt`` grid when given, so tables of several speeds stack)."""
    gear_table = cfg.excitation == "gear" and table_dt is not None
    model, _, _ = build(cfg.replace(excitation="none") if gear_table else cfg, n_particles=1)
    dtype = model.radius.dtype
    model = eqx.tree_at(lambda mm: mm.radius, model, jnp.full((n_slots,), model.radius[0], dtype))
    if gear_table:
        # Blocks round the settle and the window up: cover two blocks more at the longest
        # cadence build() picks, so no step sees the table's held end values.
        t_end = float(cfg.settle) + cfg.duration + 2 * MAX_REBUILD_EVERY * float(model.dt)
        exc = make_excitation(cfg, t_end, table_dt=float(table_dt))  # type: ignore[arg-type]
        model = start_carrier(eqx.tree_at(lambda mm: mm.excitation, model,
                                          jax.tree.map(lambda a: jnp.asarray(a, dtype), exc)), cfg)
    return model


def prepare(spec: DesignSpec, designs, n_slots: int | None = None, r_margin: float = 0.02,
            extra_capacity: int = 4, *, dt: float | None = None, rebuild_every: int | None = None,
            table_dt: float | None = None, settle: float | None = None) -> Prepared:
    """Set up a stencil of designs ``[(d_mm, fill, e[, μ[, …]]), …]`` (:data:`VARIABLES`; the
    first is the centre: dt, cadence and skin come from it). ``n_slots`` defaults to the most
    any design needs, capped at the number the packing generator can place (see
    :func:`_packings`); a two-size stencil has two groups of slots (``first_slots``), packed by
    :func:`_mixed_packings`, not capped.

    ``dt``, ``rebuild_every``, ``table_dt``: overrides of the time step (s), the pair-list
    cadence (steps) and the gear table's spacing (s), so that the set-ups of several speeds
    share their static structure (:mod:`gearpd_jax.design.batch`); ``settle``: the settle in s
    (default: ``spec.settle``, ``"auto"`` resolved by :func:`pilot_settle` at the centre)."""
    designs = [tuple(float(v) for v in x) for x in designs]
    for x in designs:
        validate_design(*x)
    spec = dataclasses.replace(spec, settle=float(settle) if settle is not None
                               else pilot_settle(spec, designs[0]))
    cfg = spec.base_config(*designs[0])
    if dt is not None:
        cfg = cfg.replace(dt=float(dt))
    hole_r, depth = cfg.hole_diameter_mm * 0.5e-3, cfg.hole_depth_mm * 1e-3
    holes = [_hole_m(x, hole_r, depth) for x in designs]
    mixed = len(designs[0]) > INDEX["mix"]
    groups = [_group_counts(x, h, cfg.count_fraction) for x, h in zip(designs, holes)]
    # slots per group (one group for a one-size bed): the most any design needs
    need_by = [max(slots_for(g[k]) for g in groups) for k in range(len(groups[0]))]
    need = sum(need_by)
    explicit = n_slots is not None
    n_slots = need if n_slots is None else int(n_slots)
    if n_slots < need:
        raise ValueError(f"n_slots: {n_slots} is fewer than the {need} slots the designs need")
    # Packing radius: the centre's plus a margin (so a stencil around it shares the packing),
    # or the largest design's when that is bigger; the packing's hole likewise the centre's
    # less the margin, or the smallest design's (every design's hole then holds the packing).
    def packing_radius(k):
        return max(max(x[k] for x in designs) * 0.5e-3, designs[0][k] * 0.5e-3 * (1 + r_margin))

    r_pack = packing_radius(0)
    pack_r, pack_depth = hole_r, depth
    if len(designs[0]) > INDEX["hole_diameter"]:
        pack_r = min(min(h[0] for h in holes), hole_r * (1 - r_margin))
    if len(designs[0]) > INDEX["hole_depth"]:
        pack_depth = min(min(h[1] for h in holes), depth * (1 - r_margin))
    first = 0
    if mixed:  # the first need_by[0] slots of d, the rest of d₂; no count cap
        first = need_by[0]
        r2_pack = packing_radius(INDEX["diameter2"])
        pos = _mixed_packings(first, r_pack, n_slots - first, r2_pack, pack_r, pack_depth,
                              tuple(spec.seeds))
        n_cap = math.inf
        r_pack = max(r_pack, r2_pack)
        cfg_t = template_config(cfg, designs[0])
    else:
        pos, n_cap = _packings(n_slots, r_pack, pack_r, pack_depth, tuple(spec.seeds), explicit)
        cfg_t = cfg
    n_slots = pos.shape[1]
    # Rolling resistance is a static switch of the contact law (on when μ_r > 0): on for the
    # whole stencil when any design has μ_r > 0 (a design at μ_r = 0 then has a zero torque).
    mu_r = max([x[4] for x in designs if len(x) > 4], default=0.0)
    model = _template_model(cfg_t if cfg_t.rolling_friction > 0 or mu_r <= 0
                            else cfg_t.replace(rolling_friction=mu_r), n_slots, table_dt)
    model = dataclasses.replace(model, r_max=r_pack)
    if len(designs[0]) > INDEX["hole_diameter"] or mixed:
        # the pair-list box holds the stencil's largest hole (the build's margin: one cutoff)
        big_r, big_depth = max(h[0] for h in holes), max(h[1] for h in holes)
        margin = model.cutoff
        model = dataclasses.replace(model, box=(2 * big_r + 2 * margin, 2 * big_r + 2 * margin,
                                                big_depth + 2 * margin))
    if rebuild_every is not None:
        model = dataclasses.replace(model, rebuild_every=int(rebuild_every))
    pairs = allocate_pairs(model, pos[0], extra_capacity=extra_capacity, min_per_particle=10)
    dt = float(model.dt)
    m = model.rebuild_every
    settle_blocks = max(0, math.ceil(float(spec.settle) / dt / m))
    cycle = cycle_time(cfg.rpm, cfg.excitation, cfg.sine_freq)
    meas_blocks = max(1, math.ceil(spec.duration / dt / m))
    angles = cfg.hole_angle_deg * math.pi / 180 + 2 * math.pi * np.arange(spec.holes) / spec.holes
    return Prepared(model, jnp.asarray(pos), jnp.asarray(angles), pairs, settle_blocks, meas_blocks,
                    hole_r, depth, cfg.count_fraction, spec.mesh_period, meas_blocks * m * dt, n_cap,
                    settle_blocks * m * dt, cycle,
                    revolution_cycles(cfg.rpm, cycle, cfg.frame, cfg.gravity),
                    resolve_backend(model), first)


def template_config(cfg: SimulationConfig, x) -> SimulationConfig:
    """The one-size configuration a stencil centred on ``x`` builds its template from: ``cfg``,
    or for a two-size design the bed of its smaller sphere (whose contacts are the shortest:
    the time step, skin and cadence of simulate's two-size bed)."""
    if len(x) <= INDEX["mix"]:
        return cfg
    small = min(float(x[0]), float(x[INDEX["diameter2"]]))
    return cfg.replace(diameter_mm=small, diameter2_mm=None, mix=0.0)


def _group_counts(x, hole, bed_fraction) -> tuple:
    """The continuous counts of design ``x`` per group of slots, host floats: ``(n,)`` for a
    one-size bed, ``(n₁, n₂)`` for a two-size bed (``x`` with ``diameter2`` and ``mix``)."""
    if len(x) <= INDEX["mix"]:
        return (float(continuous_count(x[0] * 1e-3, x[1], hole[0], hole[1], bed_fraction)),)
    mix = x[INDEX["mix"]]
    n = float(mixed_continuous_count(x[0] * 1e-3, x[INDEX["diameter2"]] * 1e-3, mix, x[1],
                                     hole[0], hole[1], bed_fraction))
    return ((1.0 - mix) * n, mix * n)


def design_counts(prep: Prepared, x) -> tuple[float, float, bool]:
    """(effective count, requested count, capped) of design ``x`` in its hole, host floats;
    a two-size bed: its total n₁ + n₂ (no cap)."""
    hole = design_hole(prep, x)
    if prep.first_slots:
        n = sum(_group_counts(tuple(float(v) for v in x), hole, prep.bed_fraction))
        return n, n, False
    return counts(prep, float(x[0]), float(x[1]), hole)


def _hole_m(x, hole_radius: float, hole_depth: float) -> tuple:
    """(radius, depth) of design ``x``'s hole, m: its ``hole_diameter`` / ``hole_depth``
    entries where it has them, else the given ones (arrays or floats)."""
    r = x[INDEX["hole_diameter"]] * 0.5e-3 if len(x) > INDEX["hole_diameter"] else hole_radius
    depth = x[INDEX["hole_depth"]] * 1e-3 if len(x) > INDEX["hole_depth"] else hole_depth
    return r, depth


def design_hole(prep: Prepared, x) -> tuple:
    """(radius, depth) of design ``x``'s hole, m (the preparation's when ``x`` does not set it)."""
    return _hole_m(x, prep.hole_radius, prep.hole_depth)


def effective_count(prep: Prepared, diameter_m, fill, hole=None):
    """The continuous count of the relaxation, capped at ``prep.n_cap`` (differentiable);
    ``hole``: the design's (radius, depth), m (default: the preparation's)."""
    hole_r, depth = hole if hole is not None else (prep.hole_radius, prep.hole_depth)
    n = continuous_count(diameter_m, fill, hole_r, depth, prep.bed_fraction)
    return n if math.isinf(prep.n_cap) else jnp.minimum(n, prep.n_cap)


def design_model(prep: Prepared, x, angle):
    """The Model of design ``x = (d_mm, fill, e[, μ[, …]])`` (arrays, differentiable) in the hole
    at ``angle``; radius d/2, occupancy from the continuous count in the design's hole (capped,
    see :func:`prepare`); density, hole diameter, depth and pitch radius where ``x`` has them.

    The gear's mesh excitation is the preparation's (its torsional model holds the centre
    design's holes: the gear's inertia without the holes changes by a fraction of a percent
    over a finite-difference stencil of the hole, which the stencil's derivative ignores)."""
    base = prep.model
    n = base.n
    dtype = base.radius.dtype
    # the design vector may be float64 (the host's) while the model is float32: cast, so that no
    # leaf of the member's Model or State is promoted (the rollout's carry keeps its types)
    d = jnp.asarray(x[0], dtype) * 1e-3
    cast = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    hole = design_hole(prep, [cast(v) for v in x])
    if prep.first_slots:  # a two-size bed: the first slots of d, the rest of d₂
        s1 = prep.first_slots
        d2, mix = cast(x[INDEX["diameter2"]]) * 1e-3, cast(x[INDEX["mix"]])
        n_tot = mixed_continuous_count(d, d2, mix, cast(x[1]), hole[0], hole[1],
                                       prep.bed_fraction)
        radius = jnp.concatenate([jnp.full((s1,), 0.5, dtype) * d,
                                  jnp.full((n - s1,), 0.5, dtype) * d2])
        weights = jnp.concatenate([slot_weights((1.0 - mix) * n_tot, s1),
                                   slot_weights(mix * n_tot, n - s1)])
    else:
        n_cont = effective_count(prep, d, jnp.asarray(x[1], dtype), hole)
        radius = jnp.full((n,), 0.5, dtype) * d
        weights = slot_weights(n_cont, n)
    model = eqx.tree_at(lambda mm: (mm.radius, mm.restitution, mm.cavity.angle),
                        base, (radius, jnp.asarray(x[2], dtype), jnp.asarray(angle, dtype)))
    model = dataclasses.replace(model, occupancy=weights.astype(dtype))
    if len(x) > INDEX["friction"]:
        model = eqx.tree_at(lambda mm: mm.friction, model, cast(x[INDEX["friction"]]))
    if len(x) > INDEX["rolling_friction"]:
        model = eqx.tree_at(lambda mm: mm.rolling_friction, model,
                            cast(x[INDEX["rolling_friction"]]))
    if len(x) > INDEX["density"]:
        rho = cast(x[INDEX["density"]])
        model = eqx.tree_at(lambda mm: (mm.material.density, mm.wall_material.density), model,
                            (rho, rho))
    if len(x) > INDEX["hole_diameter"]:
        model = eqx.tree_at(lambda mm: mm.cavity.radius, model, hole[0])
    if len(x) > INDEX["hole_depth"]:
        model = eqx.tree_at(lambda mm: mm.cavity.depth, model, hole[1])
    if len(x) > INDEX["pitch_radius"]:
        model = eqx.tree_at(lambda mm: mm.cavity.pitch_radius, model,
                            cast(x[INDEX["pitch_radius"]]) * 1e-3)
    return model


def start_state(prep: Prepared, model, pos):
    """Initial state of one member: the pair-list template rebuilt at ``pos`` (jittable)."""
    template = prep.pairs
    ps = eqx.tree_at(lambda p: (p.xi, p.touching, p.path), template,
                     (jnp.zeros_like(template.xi), jnp.zeros_like(template.touching),
                      jnp.zeros((model.n,), template.path.dtype)))
    ps, _, _ = _pairs.rebuild(ps, shifted(model, jnp.asarray(pos, model.radius.dtype)), model.skin)
    ps = eqx.tree_at(lambda p: (p.xi, p.touching), ps, (jnp.zeros_like(ps.xi), jnp.zeros_like(ps.touching)))
    return initial_state(model, pos, ps, backend=prep.backend)


class MemberResult(NamedTuple):
    """One member's measurement: dissipated energy (J), cumulative dissipation per block (B,)
    over the window, the health flag (pair overflow, skin violation or non-finite) and the
    carrier's ∫ a_hole² dt over the window ((m/s²)²·s; 0 without the carrier, Eq. 17) and its
    cumulative value at each block end (B,)."""

    dissipated: jnp.ndarray
    per_block: jnp.ndarray
    bad: jnp.ndarray
    carrier_a2: jnp.ndarray | float = 0.0
    carrier_per_block: jnp.ndarray | None = None


def settle_member(prep: Prepared, model, pos, checkpoint: bool = True):
    """Settled state of one member (energies reset)."""
    s = start_state(prep, model, pos)
    if prep.settle_blocks:
        s, _ = run_blocks(model, s, prep.settle_blocks, checkpoint, prep.backend)
    return eqx.tree_at(lambda st: st.ledger, s, s.ledger.reset_energies())


def measure_member(model, s, n_blocks: int, checkpoint: bool = True, backend=None) -> tuple:
    """Run ``n_blocks`` from state ``s``; returns (final state, MemberResult)."""
    s, rec = run_blocks(model, s, n_blocks, checkpoint, backend)
    per_block = rec.dissip_normal + rec.dissip_tangential + rec.dissip_rolling
    led = s.ledger
    # a block's path is checked by the rebuild after it: the window's last block is checked here
    last = _pairs.skin_violated(s.pairs, model.skin, model.occupancy)
    bad = health_code(led) | jnp.where(last, 2, 0).astype(jnp.int32)
    return s, MemberResult(led.dissipated, per_block, bad, led.carrier_a2, rec.carrier_a2)


def member_dissipation(prep: Prepared, x, pos, angle, checkpoint: bool = True) -> MemberResult:
    """Settle, then measure one member (one packing in one hole) of design ``x`` (pure)."""
    model = design_model(prep, x, angle)
    s = settle_member(prep, model, pos, checkpoint)
    return measure_member(model, s, prep.meas_blocks, checkpoint, prep.backend)[1]


def ensemble_dissipation(prep: Prepared, x, checkpoint: bool = True):
    """Per-seed dissipation summed over holes (S,), J, a bad flag (S,), the per-seed
    cumulative dissipation at each block end of the window (S, B), J, and the carrier's
    ∫ a_hole² dt averaged over the holes (S,), (m/s²)²·s (zeros without the carrier); vmapped
    (pure)."""
    def per_seed(pos):
        res = jax.vmap(lambda a: member_dissipation(prep, x, pos, a, checkpoint))(prep.angles)
        return (jnp.sum(res.dissipated), jnp.max(res.bad), jnp.sum(res.per_block, axis=0),
                jnp.mean(jnp.asarray(res.carrier_a2) + jnp.zeros_like(res.dissipated)))

    return jax.vmap(per_seed)(prep.pos)


def window_stationarity(prep: Prepared, per_block, unit: str = "J"):
    """The stationarity test (:func:`gearpd_jax.steady.stationarity`) of an ensemble's window:
    ``per_block`` (S, B) or (B,) cumulative dissipation at the window's block ends (J; or
    another cumulative quantity in ``unit``, such as the carrier's ∫a² dt), seeds averaged,
    cut into the excitation's cycles (``prep.cycle_s``); the gravity swing is removed from
    windows of a revolution or more (full frame). Returns a :class:`gearpd_jax.steady.Stationarity`."""
    return block_stationarity(per_block, *window_clock(prep), unit=unit)


def window_clock(prep: Prepared) -> tuple[float, float, float | None]:
    """What the window's stationarity test needs of a preparation: the block's duration (s),
    the excitation's cycle (s) and the gravity swing's period in cycles."""
    m = prep.model
    return m.rebuild_every * float(m.dt), float(prep.cycle_s), prep.revolution_cycles


def block_stationarity(per_block, block_s: float, cycle_s: float,
                       revolution_cycles: float | None, unit: str = "J"):
    """:func:`window_stationarity` from the window's clock (:func:`window_clock`)."""
    cum = np.asarray(per_block, float)
    cum = cum.mean(axis=0) if cum.ndim == 2 else cum
    t = block_s * np.arange(1, cum.shape[-1] + 1)
    cycle = cycle_s if math.isfinite(cycle_s) and cycle_s > 0 else block_s
    return stationarity(per_cycle_series(t, cum, 0.0, cycle), period=revolution_cycles,
                        unit=unit)


def per_cycle(prep: Prepared, total):
    """Energy over the measurement window → energy per mesh cycle."""
    return total * prep.mesh_period / prep.measured_time


@dataclasses.dataclass
class Evaluation:
    """Ensemble objective of one design (host values): per-cycle mean, its standard error, the
    per-seed totals (J), the particle count (continuous, after the cap), the slot count, and
    whether the count was capped (``n_requested``: the count ψ asked for), the settle
    before the window, s (``settle_s``), and the window's stationarity test on the seeds' mean
    per-cycle series (``steady``: True, False or None = too short to test; ``stationarity``:
    its details, :func:`window_stationarity`)."""

    design: tuple
    dissipated_per_cycle_J: float
    stderr_per_cycle_J: float
    dissipated_J: float
    per_seed_J: list
    n_particles: float
    n_slots: int
    capped: bool = False
    n_requested: float = math.nan
    settle_s: float = math.nan
    steady: bool | None = None
    stationarity: dict | None = None


_JIT: dict = {}


def neutral(prep: Prepared) -> Prepared:
    """``prep`` without its host-side per-speed floats (mesh period, window), which the compiled
    rollout does not use: as static arguments they would recompile it for every speed."""
    return prep._replace(mesh_period=0.0, measured_time=0.0, settle_s=0.0, cycle_s=0.0,
                         revolution_cycles=None)


_ENSEMBLE = eqx.filter_jit(ensemble_dissipation)


def _ensemble(prep, x, *args, **kwargs):
    return _ENSEMBLE(neutral(prep), x, *args, **kwargs)


def jitted_ensemble(prep: Prepared):
    """One compiled function per static structure (shapes, cadence), shared by every speed."""
    key = (prep.model.n, prep.pairs.idx.shape[1], prep.model.rebuild_every, prep.settle_blocks,
           prep.meas_blocks, prep.pos.shape, prep.angles.shape)
    if key not in _JIT:
        _JIT[key] = _ensemble
    return _JIT[key]


_HEALTH = ((1, "pair-list overflow"), (2, "skin violation"), (4, "non-finite energies"))


def health_code(led):
    """Run-health flags of a ledger as one int32: 1 pair-list overflow, 2 skin violation (a
    particle moved more than half the skin between rebuilds), 4 non-finite dissipation; several
    members combine with ``jnp.max`` (any flag set stays non-zero) and are decoded per member by
    :func:`check_bad`."""
    return (led.overflow.astype(jnp.int32) + 2 * led.skin_violation.astype(jnp.int32)
            + 4 * (~jnp.isfinite(led.dissipated)).astype(jnp.int32))


def check_bad(bad, what="design evaluation"):
    """Raise ``FloatingPointError`` naming the tripped flags (any member's ``bad`` non-zero)."""
    codes = np.asarray(bad).astype(np.int64).ravel()
    if codes.any():
        mask = int(np.bitwise_or.reduce(codes))
        names = [name for bit, name in _HEALTH if mask & bit] or ["unknown flag"]
        raise FloatingPointError(
            f"{what}: {', '.join(names)} in {int(np.count_nonzero(codes))} of {codes.size} "
            "member(s); raise extra_capacity (overflow) or lower dt / rebuild_every (skin)")


RERUN_EXTRA_CAPACITY = 8  # twice prepare()'s default head-room


def rerun_cadence(rebuild_every: int) -> int:
    """Half the pair-list cadence, for the re-run after a tripped health flag."""
    return max(1, int(rebuild_every) // 2)


def rerun_settings(prep: Prepared) -> dict:
    """The documented re-run after a tripped health flag: twice the pair head-room, half the
    pair-list cadence (same dt and settle, so the same physics). The batched sweep uses the
    same two."""
    return {"extra_capacity": RERUN_EXTRA_CAPACITY,
            "rebuild_every": rerun_cadence(prep.model.rebuild_every), "dt": float(prep.model.dt),
            "settle": float(prep.settle_s)}


def run_stencil(spec: DesignSpec, designs, n_slots=None, prep: Prepared | None = None,
                what="design evaluation", windows: list | None = None,
                carrier: list | None = None):
    """Per-seed totals of each design of a stencil with one slot set and common packings:
    ``(prep, [tot (S,), …])``. A tripped health flag (pair-list overflow, skin violation,
    non-finite energy) re-runs the stencil once with :func:`rerun_settings`; tripping again raises
    ``FloatingPointError`` naming the flags — never a silently wrong number. ``windows``: a list
    that receives each design's per-seed cumulative window (S, B) (:func:`window_stationarity`);
    ``carrier``: a list that receives each design's per-seed carrier ∫ a² dt (S,)."""
    prep = prep if prep is not None else prepare(spec, designs, n_slots=n_slots)
    for attempt in (0, 1):
        fn = jitted_ensemble(prep)
        outs = [fn(prep, jnp.asarray(d, float)) for d in designs]
        bad = np.stack([np.asarray(o[1]) for o in outs])
        try:
            check_bad(bad, what)
        except FloatingPointError:
            if attempt:
                raise
            prep = prepare(spec, designs, n_slots=prep.model.n, **rerun_settings(prep))
            continue
        if windows is not None:
            windows.extend(np.asarray(o[2]) for o in outs if len(o) > 2)
        if carrier is not None:
            carrier.extend(np.asarray(o[3]) for o in outs if len(o) > 3)
        return prep, [np.asarray(o[0]) for o in outs]
    raise AssertionError("unreachable")


def counts(prep: Prepared, diameter_mm, fill, hole=None) -> tuple[float, float, bool]:
    """(effective count, requested count, capped) of a design, host floats; ``hole``: the
    design's (radius, depth), m (:func:`design_hole`; default: the preparation's)."""
    hole_r, depth = hole if hole is not None else (prep.hole_radius, prep.hole_depth)
    n_req = float(continuous_count(diameter_mm * 1e-3, fill, hole_r, depth, prep.bed_fraction))
    return min(n_req, prep.n_cap), n_req, n_req > prep.n_cap


def evaluate_design(spec: DesignSpec, diameter_mm, fill, restitution, friction=None,
                    prep: Prepared | None = None, rolling_friction=None,
                    rest: tuple = ()) -> Evaluation:
    """Ensemble objective of one design (host side: prepares, runs the vmapped ensemble);
    ``rest``: the design's entries after the rolling friction (density, hole, …;
    :data:`VARIABLES`)."""
    x = design_tuple(diameter_mm, fill, restitution, friction, rolling_friction, *rest)
    win: list = []
    prep, (tot,) = run_stencil(spec, [x], prep=prep, windows=win)
    st = window_stationarity(prep, win[0])
    tot = np.asarray(tot)
    n_eff, n_req, capped = design_counts(prep, x)
    mean = float(tot.mean())
    se = stderr_of_mean(tot)
    return Evaluation(x, float(per_cycle(prep, mean)), float(per_cycle(prep, se)), mean,
                      tot.tolist(), n_eff, prep.model.n, capped, n_req, prep.settle_s, st.steady,
                      st.to_dict())


def evaluate_to_target(spec: DesignSpec, diameter_mm, fill, restitution, friction=None, *,
                       target_stderr: float, max_seeds: int = 32,
                       rolling_friction=None, rest: tuple = ()) -> Evaluation:
    """:func:`evaluate_design`, again with more seeds (0 … n−1, n from 1/√n scaling, at most
    ``max_seeds``; each ensemble run whole) until the standard error of the mean dissipation per
    cycle is at most ``target_stderr`` × the mean (``len(result.per_seed_J)`` seeds)."""
    if not (math.isfinite(target_stderr) and target_stderr > 0):
        raise ValueError(f"target_stderr: expected a positive relative standard error, got "
                         f"{target_stderr!r}")
    n = len(spec.seeds)
    if not (isinstance(max_seeds, int) and max_seeds >= n):
        raise ValueError(f"max_seeds: expected an integer ≥ the {n} seeds of spec, got {max_seeds!r}")
    while True:
        more: dict[str, Any] = {} if rolling_friction is None else {
            "rolling_friction": rolling_friction}
        if rest:
            more["rest"] = tuple(rest)
        ev = evaluate_design(spec, diameter_mm, fill, restitution, friction, **more)
        mean, se = ev.dissipated_per_cycle_J, ev.stderr_per_cycle_J
        rel = se / abs(mean) if mean and math.isfinite(se) else math.inf
        if rel <= target_stderr or n >= max_seeds:
            return ev
        n = min(max_seeds, max(n + 1, math.ceil(n * (rel / target_stderr) ** 2)
                               if math.isfinite(rel) else 2 * n))
        spec = dataclasses.replace(spec, seeds=tuple(range(n)))
