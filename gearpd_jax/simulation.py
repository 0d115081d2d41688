"""``simulate``: config → model → settled packing → measured run → result.

The driver runs the compiled scan in chunks. After each chunk it checks the run's health and
never lets a problem pass silently:

* pair-capacity overflow → the chunk is re-run from its start with a larger capacity;
* skin violation (a particle travelled more than skin/2 between rebuilds) → the chunk is
  re-run with half the rebuild cadence;
* NaN/Inf in the state, or an overlap above 10 % of the effective radius (dt too large for the
  stiffness) → ``FloatingPointError`` with the time and the remedy.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import sys
import time
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from gearpd_jax.config import SimulationConfig
from gearpd_jax.dem import pairs as _pairs
from gearpd_jax.dem.carrier import CarrierParams, periodic_start
from gearpd_jax.dem.cavity import Cavity
from gearpd_jax.dem.contact import CONTACT_LAWS
from gearpd_jax.dem.excitation import AbstractExcitation, ConstantSpeed, SineShaker
from gearpd_jax.dem.integrate import State, energies, initial_state, run_blocks
from gearpd_jax.dem.materials import (
    Material,
    effective_youngs,
    hertz_contact_time,
    linear_contact_time,
    rayleigh_time,
)
from gearpd_jax.dem.model import Model
from gearpd_jax.dem.packing import (
    densest_count,
    mixed_counts,
    mixed_packing,
    particle_count,
    random_packing,
)
from gearpd_jax.gear import paper
from gearpd_jax.rollout import resolve_backend
from gearpd_jax.steady import cycle_time, per_cycle_series, revolution_cycles, stationarity

MAX_OVERLAP_RATIO = 0.1
STEPS_PER_CONTACT = 20  # default dt = t_c / 20
MIN_STEPS_PER_CONTACT = 10  # refused below this
RAYLEIGH_FRACTION = 0.3  # default dt ≤ 0.3 T_R; refused above 0.6 T_R


def rpm_to_rad_s(rpm):
    return rpm * 2.0 * math.pi / 60.0


def characteristic_speed(cfg: SimulationConfig) -> float:
    """Impact speed the time step is designed for, m/s: the largest of 1 m/s, the speed gained
    falling across the hole in the body-force field, and twice the shaker's velocity amplitude.
    (From the configuration alone, so a bad dt is refused before any model is built.)"""
    omega = rpm_to_rad_s(cfg.rpm)
    r_out = (cfg.hole_radius_mm + cfg.hole_diameter_mm / 2) * 1e-3
    shake_a = cfg.sine_accel if cfg.excitation == "sine" else 0.0
    shake_v = shake_a / (2 * math.pi * cfg.sine_freq) if (shake_a and cfg.sine_freq > 0) else 0.0
    a_body = omega**2 * r_out + abs(cfg.gravity) + shake_a
    fall = math.sqrt(2.0 * a_body * cfg.hole_diameter_mm * 1e-3)
    return max(1.0, fall, 2.0 * shake_v)


def bed_counts(cfg: SimulationConfig) -> tuple[int, int]:
    """(spheres of ``diameter_mm``, spheres of ``diameter2_mm``) the fill asks for (the second
    0 for a one-size bed)."""
    hole_r, depth = cfg.hole_diameter_mm * 0.5e-3, cfg.hole_depth_mm * 1e-3
    if not cfg.mixed:
        return particle_count(cfg.diameter_mm * 1e-3, cfg.fill, hole_r, depth,
                              cfg.count_fraction), 0
    return mixed_counts(cfg.diameter_mm * 1e-3, cfg.second_diameter_mm * 1e-3, cfg.mix, cfg.fill,
                        hole_r, depth, cfg.count_fraction)


def time_step_bounds(cfg: SimulationConfig, v_char: float) -> tuple[float, float, float]:
    """(default dt, largest safe dt, contact time) in s for this configuration (a mixed bed:
    the smaller sphere's, whose contacts are the shortest)."""
    if cfg.mixed and cfg.second_diameter_mm < cfg.diameter_mm:
        return time_step_bounds(cfg.replace(diameter_mm=cfg.second_diameter_mm, mix=0.0), v_char)
    r = cfg.diameter_mm * 0.5e-3
    mat = Material(cfg.youngs_modulus, cfg.poisson, cfg.density)
    wall = Material(cfg.wall_youngs_modulus, cfg.wall_poisson, cfg.density)
    m = cfg.density * 4.0 / 3.0 * math.pi * r**3
    cases = [(0.5 * r, 0.5 * m, float(effective_youngs(mat, mat))),
             (r, m, float(effective_youngs(mat, wall)))]
    if cfg.law == "hertz":
        tc = min(hertz_contact_time(rr, mm, ee, v_char) for rr, mm, ee in cases)
    elif cfg.law == "table4":  # one k_n for every contact; undamped: the shortest contact
        from gearpd_jax.dem.table4 import coefficients  # noqa: PLC0415

        k_n = float(coefficients(2 * r)[0])
        tc = min(math.pi * math.sqrt(mm / k_n) for _, mm, _ in cases)
    else:
        tc = min(linear_contact_time(4.0 / 3.0 * ee * math.sqrt(rr), mm, cfg.restitution)
                 for rr, mm, ee in cases)
    tr = rayleigh_time(r, mat)
    default = min(tc / STEPS_PER_CONTACT, RAYLEIGH_FRACTION * tr)
    safe = min(tc / MIN_STEPS_PER_CONTACT, 2 * RAYLEIGH_FRACTION * tr)
    return default, safe, tc


# Memory of a run on the CPU, measured (peak RSS of `gearpd simulate`, 456–29 160 particles):
# the JAX runtime and the compiled programs, then about 6.5 kB per particle (state, pair list,
# contact histories, the program's temporaries); the estimate rounds both up.
MEMORY_BASE_BYTES = 1.2 * 2**30
MEMORY_PER_PARTICLE_BYTES = 8 * 2**10


def available_memory() -> int | None:
    """Bytes of memory this machine can still give a run (``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def estimate(cfg: SimulationConfig) -> dict:
    """What a case will cost, from its configuration alone (nothing is allocated): the particle
    count, the estimated peak memory (bytes), the time step (s) and the steps of the settle (at
    most, for ``"auto"``) and of the measured window."""
    n = sum(bed_counts(cfg))
    dt = cfg.dt if cfg.dt is not None else time_step_bounds(cfg, characteristic_speed(cfg))[0]
    settle = cfg.settle_max if cfg.auto_settle else cfg.settle
    return {"n_particles": n, "memory_bytes": MEMORY_BASE_BYTES + MEMORY_PER_PARTICLE_BYTES * n,
            "dt_s": dt, "settle_steps": math.ceil(float(settle) / dt),
            "measure_steps": max(1, round(cfg.duration / dt))}


def check_size(cfg: SimulationConfig, available: int | None = None) -> dict:
    """:func:`estimate`, and a ``ValueError`` naming ``diameter_mm`` when the case needs more
    memory than ``available`` (default: :func:`available_memory`)."""
    est = estimate(cfg)
    avail = available if available is not None else available_memory()
    if avail is not None and est["memory_bytes"] > avail:
        raise ValueError(
            f"diameter_mm: {cfg.diameter_mm:g} mm at fill {cfg.fill:g} gives {est['n_particles']:,} "
            f"spheres, an estimated {est['memory_bytes'] / 2**30:.1f} GiB of memory; this machine "
            f"has {avail / 2**30:.1f} GiB available (larger spheres or a lower --fill)")
    return est


MAX_REBUILD_EVERY = 100  # the longest pair-list cadence build() picks, steps
TABLE_MARGIN_STEPS = 25000  # steps a gear table covers beyond settle + duration (> a chunk)


def make_excitation(cfg: SimulationConfig, t_end: float,
                    table_dt: float | None = None) -> AbstractExcitation:
    """The excitation of ``cfg`` covering DEM times [0, ``t_end``] s; for the gear, its
    kinematics table on a ``table_dt`` grid (s; None: the default spacing)."""
    omega = rpm_to_rad_s(cfg.rpm)
    if cfg.excitation == "none":
        return ConstantSpeed(omega)
    if cfg.excitation == "sine":
        return SineShaker(omega, cfg.sine_accel, cfg.sine_freq)
    from gearpd_jax.gear.excitation import make_gear_excitation  # noqa: PLC0415 (diffrax only when used)

    # The gear's inertia loses its gear_holes holes of this case's size (the DEM's hole).
    # The mesh table is a host pre-computation, solved in float64 whatever the DEM's precision:
    # in float32 the adaptive torsional solve cannot meet its tolerances (it exhausts max_steps).
    # The DEM casts the table to its own dtype.
    with jax.enable_x64(True):
        exc = make_gear_excitation(cfg.rpm, cfg.load_class, t_end, preset=cfg.gear_preset,
                                   pitch_radius=cfg.hole_radius_mm * 1e-3,
                                   hole_diameter=cfg.hole_diameter_mm * 1e-3,
                                   hole_depth=cfg.hole_depth_mm * 1e-3,
                                   n_holes=cfg.gear_holes, dt=table_dt)
        return jax.tree.map(np.asarray, exc)


def cover_excitation(model: Model, cfg: SimulationConfig, t_run: float) -> Model:
    """``model`` with its tabulated excitation (the gear mesh) extended to cover DEM times
    [0, ``t_run``] s; unchanged when the table already does or the excitation is analytic."""
    t_end = getattr(model.excitation, "t_end", None)
    if t_end is None or float(t_end) >= t_run:
        return model
    dtype = model.radius.dtype
    exc = jax.tree.map(lambda a: jnp.asarray(a, dtype), make_excitation(cfg, t_run))
    return eqx.tree_at(lambda mm: mm.excitation, model, exc)


def carrier_params(cfg: SimulationConfig) -> CarrierParams | None:
    if not cfg.carrier:
        return None
    from gearpd_jax.gear.carrier_params import carrier_params_at  # noqa: PLC0415

    base = carrier_params_at(cfg.rpm)
    return CarrierParams(
        cfg.carrier_mass if cfg.carrier_mass is not None else base.mass,
        cfg.carrier_stiffness if cfg.carrier_stiffness is not None else base.stiffness,
        cfg.carrier_damping if cfg.carrier_damping is not None else base.damping,
    )


def forcing_period(cfg: SimulationConfig) -> float | None:
    """Period of the motion ``cfg``'s excitation imposes on the hole, s: the gear's mesh
    period, the shaker's period; None for a constant speed (no forcing)."""
    if cfg.excitation == "gear" and cfg.rpm > 0:
        from gearpd_jax.gear.torsional import preset  # noqa: PLC0415

        return 60.0 / (cfg.rpm * preset(cfg.gear_preset).gear.n_teeth_driving)
    if cfg.excitation == "sine" and cfg.sine_freq > 0:
        return 1.0 / cfg.sine_freq
    return None


def start_carrier(model: Model, cfg: SimulationConfig) -> Model:
    """``model`` with its carrier's start (z0, ż0) set by ``cfg.carrier_start``: on the
    periodic response to ``model``'s excitation, or at rest."""
    if model.carrier is None:
        return model
    period = forcing_period(cfg)
    zero = jnp.zeros_like(model.carrier.mass)
    if cfg.carrier_start == "rest" or period is None:
        z0, zdot0 = zero, zero
    else:
        z0, zdot0 = _PERIODIC_START(model.carrier, model.excitation, model.cavity.pitch_radius,
                                    period)
    return eqx.tree_at(lambda mm: (mm.carrier.z0, mm.carrier.zdot0), model,
                       (jnp.asarray(z0, zero.dtype), jnp.asarray(zdot0, zero.dtype)))


def dtype_of(cfg: SimulationConfig):
    """The floating type of ``cfg.precision``; float64 needs JAX's float64 mode (the library
    does not switch it on behind the caller's back)."""
    if cfg.precision == 64 and not jax.config.read("jax_enable_x64"):
        raise ValueError("precision: 64 needs JAX's float64 mode: call gearpd_jax.setup_jax() or "
                         "jax.config.update('jax_enable_x64', True) before making any array, or "
                         "set JAX_ENABLE_X64=1, or pass precision=32")
    return jnp.float64 if cfg.precision == 64 else jnp.float32


def build(cfg: SimulationConfig, n_particles: int | None = None, stage=None):
    """Model and initial positions for a configuration (host side, validated, no compilation).

    ``stage``: optional callable, told each host-side stage as it starts (the packing, the gear
    model's torsional solve).

    Returns:
        (model, positions (N, 3) numpy array in m, info dict with dt bounds and v_char).
    """
    dtype_of(cfg)  # float64 without x64 mode is refused before any work
    r = cfg.diameter_mm * 0.5e-3
    hole_r = cfg.hole_diameter_mm * 0.5e-3
    depth = cfg.hole_depth_mm * 1e-3
    stage = stage or (lambda text, part=None: None)
    if cfg.mixed:
        if n_particles is not None:
            raise ValueError("n_particles: a mixed bed's counts come from its fill and mix")
        return _build_mixed(cfg, stage)
    n = n_particles if n_particles is not None else particle_count(
        2 * r, cfg.fill, hole_r, depth, cfg.count_fraction)
    n_asked = n
    if n < 1:
        raise ValueError(f"fill: {cfg.fill} gives no particle of {cfg.diameter_mm} mm in this hole")
    v_char = characteristic_speed(cfg)
    dt_default, dt_safe, tc = time_step_bounds(cfg, v_char)
    if cfg.dt is not None and cfg.dt > dt_safe:
        raise ValueError(
            f"dt: {cfg.dt:.3g} s is too large for the contact stiffness (contact time "
            f"{tc:.3g} s at {v_char:.2g} m/s); the largest safe value is {dt_safe:.3g} s"
        )
    stage(f"packing {n} spheres of {cfg.diameter_mm:g} mm", "packing")
    try:
        pos = random_packing(n, r, hole_r, depth, seed=cfg.seed)
    except ValueError:
        if cfg.fill_basis != "solid" or n_particles is not None:
            raise
        # the solid basis asks for more than a random bed holds: capped at the densest count
        n = densest_count(r, hole_r, depth, seed=cfg.seed)
        stage(f"solid fill basis: {n_asked} spheres asked, {n} placed (the densest count "
              f"for seed {cfg.seed})", "packing")
        pos = random_packing(n, r, hole_r, depth, seed=cfg.seed)
    model = _model(cfg, np.full((n,), r), dt_default, v_char, stage)
    info = dict(dt_default=dt_default, dt_safe=dt_safe, contact_time=tc, v_char=v_char,
                n_requested=n_asked, fill_capped=n < n_asked)
    return model, pos, info


def _build_mixed(cfg: SimulationConfig, stage):
    """:func:`build` of a two-size bed (no cap: a bed that does not pack is refused)."""
    n1, n2 = bed_counts(cfg)
    d1, d2 = cfg.diameter_mm, cfg.second_diameter_mm
    if n1 + n2 < 1:
        raise ValueError(f"fill: {cfg.fill} gives no particle of {d1:g}/{d2:g} mm in this hole")
    v_char = characteristic_speed(cfg)
    dt_default, dt_safe, tc = time_step_bounds(cfg, v_char)
    if cfg.dt is not None and cfg.dt > dt_safe:
        raise ValueError(
            f"dt: {cfg.dt:.3g} s is too large for the contact stiffness (contact time "
            f"{tc:.3g} s at {v_char:.2g} m/s); the largest safe value is {dt_safe:.3g} s")
    stage(f"packing {n1} spheres of {d1:g} mm and {n2} of {d2:g} mm", "packing")
    pos = mixed_packing(n1, d1 * 0.5e-3, n2, d2 * 0.5e-3, cfg.hole_diameter_mm * 0.5e-3,
                        cfg.hole_depth_mm * 1e-3, seed=cfg.seed)
    radius = np.r_[np.full(n1, d1 * 0.5e-3), np.full(n2, d2 * 0.5e-3)]
    model = _model(cfg, radius, dt_default, v_char, stage)
    info = dict(dt_default=dt_default, dt_safe=dt_safe, contact_time=tc, v_char=v_char,
                n_requested=n1 + n2, fill_capped=False, n_by_size=(n1, n2))
    return model, pos, info


def _model(cfg: SimulationConfig, radius, dt_default: float, v_char: float, stage) -> Model:
    """The Model of ``cfg`` for particles of ``radius`` (N,), m."""
    dtype = dtype_of(cfg)
    r_max, r_min = float(np.max(radius)), float(np.min(radius))
    hole_r = cfg.hole_diameter_mm * 0.5e-3
    depth = cfg.hole_depth_mm * 1e-3
    carrier = carrier_params(cfg)
    if cfg.excitation == "gear":
        stage(f"gear model ({cfg.gear_preset} preset, load class {cfg.load_class}, "
              f"{cfg.rpm:g} rpm: torsional solve)", "gear_model")
    dt = cfg.dt if cfg.dt is not None else dt_default
    # A run is whole chunks: cover a default chunk more, so that simulate's rounding up does not
    # solve the gear's torsional model a second time (cover_excitation).
    exc = make_excitation(cfg, cfg.settle_horizon + cfg.duration + TABLE_MARGIN_STEPS * dt)
    skin = 0.1 * 2 * r_min
    # Cadence: a particle at 2 v_char covers at most a quarter of the skin between rebuilds.
    rebuild_every = int(max(1, min(MAX_REBUILD_EVERY, skin / (4.0 * 2.0 * v_char * dt))))
    cutoff = 2 * r_max + skin
    margin = cutoff
    box = (2 * hole_r + 2 * margin, 2 * hole_r + 2 * margin, depth + 2 * margin)
    law = CONTACT_LAWS[cfg.law](
        overlap_smoothing=float(cfg.overlap_smoothing),
        friction_smoothing=float(cfg.friction_smoothing),
        rolling=cfg.rolling_friction > 0,
        coulomb=cfg.tangential,
    )
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    model = Model(
        radius=jnp.asarray(radius, dtype),
        material=jax.tree.map(f, Material(cfg.youngs_modulus, cfg.poisson, cfg.density)),
        wall_material=jax.tree.map(f, Material(cfg.wall_youngs_modulus, cfg.wall_poisson, cfg.density)),
        restitution=f(cfg.restitution),
        friction=f(cfg.friction),
        rolling_friction=f(cfg.rolling_friction),
        cavity=jax.tree.map(f, Cavity(hole_r, depth, cfg.hole_radius_mm * 1e-3,
                                      math.radians(cfg.hole_angle_deg))),
        gravity=f(cfg.gravity),
        excitation=jax.tree.map(f, exc),
        carrier=None if carrier is None else jax.tree.map(f, carrier),
        dt=f(dt),
        law=law,
        frame=cfg.frame,
        skin=skin,
        rebuild_every=rebuild_every,
        r_max=r_max,
        box=box,
    )
    return start_carrier(model, cfg)


def shared_step(configs) -> tuple[float, int]:
    """(dt s, rebuild_every) that a set of cases can share: the smallest default time step over
    ``configs`` (or their explicit ``dt``s) and the smallest pair-list cadence at that step.

    Passed as ``simulate(cfg.replace(dt=dt), rebuild_every=cadence)``, cases that differ only in
    array values (speed, shaker amplitude and frequency, seed, restitution, friction, carrier)
    share one compiled program in a session; each case is integrated at least as finely as its
    own default. Host-side (builds each case with one particle, nothing compiled; a gear
    excitation's torsional solve does run).
    """
    configs = list(configs)
    if not configs:
        raise ValueError("configs: no case given")
    # dt and the cadence do not depend on the particle count: build with one particle (cheap)
    dt = min(c.dt if c.dt is not None else build(c, n_particles=1)[2]["dt_default"]
             for c in configs)
    cadence = min(build(c.replace(dt=dt), n_particles=1)[0].rebuild_every for c in configs)
    return float(dt), int(cadence)


def _pair_count(pos, cutoff: float) -> int:
    """Pairs i < j closer than ``cutoff`` (host side, a k-d tree: O(N log N) time, O(N) memory)."""
    from scipy.spatial import cKDTree  # noqa: PLC0415 (a dependency of JAX)

    p = np.asarray(jax.lax.stop_gradient(pos), float)
    return len(cKDTree(p).query_pairs(cutoff, output_type="ndarray"))


def allocate_pairs(model: Model, pos, extra_capacity: int = 0, old=None, min_per_particle: int = 7):
    """Host-side pair-list allocation; capacity at least ``min_per_particle`` pairs per particle
    (about 7 in a dense bed, counting the skin), so that a settling bed rarely overflows.

    jax-md sizes the list as ⌊pairs · capacity_multiplier⌋ + N · extra; the pairs are counted
    here first so that one allocation (hundreds of small eager kernels) usually suffices."""
    n = model.n
    shifted = jnp.asarray(pos, model.radius.dtype) + model.origin_shift
    need = min(min_per_particle * n, n * (n - 1) // 2)
    guess = int(_pair_count(shifted, model.cutoff) * model.capacity_multiplier)
    extra = extra_capacity + max(0, math.ceil((need - guess) / max(n, 1)))
    base = _pairs.allocate(shifted, model.box, model.cutoff, model.capacity_multiplier,
                           extra, old=old)
    if base.idx.shape[1] < need:  # the count above disagreed with jax-md's: top up once
        extra = int(math.ceil((need - base.idx.shape[1]) / n)) + extra
        base = _pairs.allocate(shifted, model.box, model.cutoff, model.capacity_multiplier,
                               extra, old=old)
    return base


@dataclasses.dataclass
class SimulationResult:
    """What a run produced: ``summary`` (the JSON result object), per-block ``records``
    (numpy arrays by column), ``snapshots`` (time, positions, velocities at chunk ends) and
    the final ``state`` and ``model``."""

    summary: dict
    records: dict
    snapshots: list
    state: State
    model: Model


# Compiled chunk programs shared by every ``simulate`` call of the session, keyed by the static
# structure (tree structure, leaf shapes and dtypes, blocks per chunk): a case that differs from an
# earlier one only in array values (speed, restitution, seed, carrier, ...) reuses its program.
_COMPILED: dict = {}
_COMPILED_MAX = 16
_INITIAL_STATE = eqx.filter_jit(initial_state)  # one compilation per (N, pair capacity)
_PERIODIC_START = eqx.filter_jit(periodic_start)


def _leaf_avals(tree) -> tuple:
    return tuple((jnp.shape(x), str(jnp.result_type(x)), bool(getattr(x, "weak_type", False)))
                 for x in jax.tree.leaves(tree))


class _Runner:
    """Compiles and runs chunks for one model; handles overflow and skin re-runs."""

    def __init__(self, model: Model, blocks_per_chunk: int, log, backend):
        self.model = model
        self.backend = backend
        self.blocks = blocks_per_chunk
        self.log = log
        self.compile_time = 0.0
        self.reruns = {"overflow": 0, "skin": 0}

    def _fn(self, model, state, blocks):
        key = (jax.tree.structure((model, state)), _leaf_avals((model, state)), blocks, self.backend)
        if key not in _COMPILED:
            t0 = time.perf_counter()
            run = functools.partial(run_blocks, checkpoint=True, backend=self.backend)
            lowered = jax.jit(run, static_argnums=(2,)).lower(model, state, blocks)
            if len(_COMPILED) >= _COMPILED_MAX:
                _COMPILED.pop(next(iter(_COMPILED)))
            _COMPILED[key] = lowered.compile()
            self.compile_time += time.perf_counter() - t0
        return _COMPILED[key]

    def chunk(self, state: State, extra_capacity: list, steps: int | None = None
              ) -> tuple[State, Any]:
        """One chunk: ``self.blocks`` pair-list blocks, or the fewest whole blocks that cover
        ``steps`` (a measured window's last, partial chunk)."""
        while True:
            m = self.model.rebuild_every
            blocks = self.blocks if steps is None else min(self.blocks, max(1, math.ceil(steps / m)))
            fn = self._fn(self.model, state, blocks)
            new, rec = fn(self.model, state)
            led = new.ledger
            if bool(led.overflow):
                extra_capacity[0] = extra_capacity[0] + max(2, state.pairs.idx.shape[1] // (2 * self.model.n))
                self.reruns["overflow"] += 1
                self.log(f"pair list overflow at t = {float(state.t):.4g} s: re-running the "
                         f"chunk with capacity +{extra_capacity[0]} per particle")
                pairs = allocate_pairs(self.model, state.pos, extra_capacity[0], old=state.pairs,
                                       min_per_particle=0)
                state = eqx.tree_at(lambda s: s.pairs, state, pairs)
                continue
            # A rebuild checks the block before it: the chunk's last block is checked here (else
            # its path reaches the next chunk, whose re-runs cannot clear it).
            if bool(led.skin_violation) or bool(_pairs.skin_violated(
                    new.pairs, self.model.skin, self.model.occupancy)):
                m = self.model.rebuild_every
                if m == 1:
                    raise FloatingPointError(
                        f"particles moved more than half the pair-list skin in one step at "
                        f"t = {float(state.t):.4g} s: speeds are far beyond the design; lower dt")
                # rebuild_every is a static field (not a leaf): eqx.tree_at cannot set it
                self.model = dataclasses.replace(self.model, rebuild_every=max(1, m // 2))
                self.blocks *= 2
                self.reruns["skin"] += 1
                self.log(f"skin violated at t = {float(state.t):.4g} s: re-running the chunk "
                         f"with rebuilds every {self.model.rebuild_every} steps")
                state = eqx.tree_at(lambda s: s.ledger.skin_violation, state, jnp.asarray(False))
                continue
            leaves = [new.pos, new.vel, new.angvel, led.dissipated]
            if not all(bool(jnp.all(jnp.isfinite(x))) for x in leaves):
                raise FloatingPointError(
                    f"NaN or Inf in the state between t = {float(state.t):.4g} s and "
                    f"{float(new.t):.4g} s; lower dt (now {float(self.model.dt):.3g} s)")
            if float(led.max_overlap_ratio) > MAX_OVERLAP_RATIO:
                raise FloatingPointError(
                    f"overlap reached {100 * float(led.max_overlap_ratio):.1f} % of the effective "
                    f"radius by t = {float(new.t):.4g} s: dt is too large for the contact "
                    f"stiffness or the impacts are faster than designed; lower dt")
            self.last_steps = blocks * self.model.rebuild_every
            return new, rec


def _steps_to_chunks(steps: int, m: int, max_blocks: int):
    n_blocks = max(1, math.ceil(steps / m))
    n_chunks = max(1, math.ceil(n_blocks / max_blocks))
    per_chunk = math.ceil(n_blocks / n_chunks)
    return n_chunks, per_chunk


def _check_start(model: Model, start):
    """Positions, velocities and spins of a ``start`` bed (a :class:`State` or a mapping with
    ``pos``, ``vel`` and optionally ``angvel``, m and m/s and rad/s), checked against ``model``."""
    get = (lambda k: start.get(k)) if isinstance(start, dict) else (lambda k: getattr(start, k, None))
    pos, vel, angvel = get("pos"), get("vel"), get("angvel")
    if pos is None or vel is None:
        raise ValueError("start: expected a State or a mapping with 'pos' and 'vel'")
    pos = np.asarray(pos, float)
    shape = (model.n, 3)
    for name, a in (("pos", pos), ("vel", vel), ("angvel", angvel)):
        if a is not None and np.shape(a) != shape:
            raise ValueError(f"start: {name} has shape {np.shape(a)}, this case needs {shape} "
                             f"({model.n} particles); a bed is shared only between cases with "
                             "the same diameter, fill and hole")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        raise ValueError("start: positions or velocities are not finite")
    cav = model.cavity
    r = float(model.r_max)
    rho = np.hypot(pos[:, 0], pos[:, 1])
    if (np.any(rho > float(cav.radius) - 0.5 * r)
            or np.any(np.abs(pos[:, 2]) > 0.5 * float(cav.depth) - 0.5 * r)):
        raise ValueError("start: particles lie outside this case's hole (another hole size?)")
    return pos, np.asarray(vel, float), None if angvel is None else np.asarray(angvel, float)


def simulate(config: SimulationConfig | None = None, *, progress: bool = True, log=None,
             snapshots: int = 0, chunk_steps: int = 20000,
             min_pairs_per_particle: int = 7, capacity_multiplier: float = 1.25,
             rebuild_every: int | None = None, start=None) -> SimulationResult:
    """Run one damper case: settle the bed, then measure over ``duration``.

    The settle is ``config.settle``: ``"auto"`` runs chunks of about one excitation cycle until
    the dissipation per cycle over the last ``settle_window`` cycles passes the stationarity
    test of :mod:`gearpd_jax.steady`, or until ``settle_max`` (reported as
    ``settle_capped``); a number settles that long. Either way the measured window's per-cycle
    series is tested too, and the result says ``steady`` (True, False, or None for a window of
    fewer than 4 cycles); a window that is not steady is also reported on ``log``.

    Args:
        config: the case (defaults: :class:`SimulationConfig`).
        progress: show a tqdm bar on stderr.
        log: callable for messages (default: print to stderr).
        snapshots: keep particle snapshots at about this many chunk ends (for VTK / plots).
        chunk_steps: steps per compiled chunk (health checks and progress between chunks).
        min_pairs_per_particle: initial pair capacity per particle (0: just what the initial
            packing needs; the overflow re-run then grows it as the bed settles).
        capacity_multiplier: jax-md's head-room factor on the counted pairs (tests use < 1 to
            force overflows).
        rebuild_every: steps between pair-list rebuilds (None: the cadence :func:`build` derives
            from dt and the design impact speed). Cases with equal shapes, dt-independent statics
            and cadence share one compiled program in a session, so a speed sweep at a common
            ``dt`` passes the cadence of its fastest speed; a skin violation still halves it.
        start: a settled bed to start from instead of the seed's random packing: the ``state``
            of an earlier result (or a mapping with ``pos``, ``vel``, ``angvel``) of a case with
            the same particle count and hole. Positions, velocities and spins are taken; contact
            histories restart from zero and time from 0 (the excitation's start), so the settle
            (``"auto"`` for a changed speed, load or material) re-equilibrates the bed.

    Returns:
        :class:`SimulationResult`; ``summary`` holds energies in J, times in s.
    """
    t_start = time.perf_counter()
    cfg = config if config is not None else SimulationConfig()
    log = log or (lambda msg: print(f"gearpd: {msg}", file=sys.stderr))
    stage = _Stages(log if progress else None, t_start)
    est = check_size(cfg)  # before anything is allocated
    if progress:
        sizes = (f"{cfg.diameter_mm:g} and {cfg.diameter2_mm:g} mm (number fraction {cfg.mix:g} "
                 "of the second)" if cfg.mixed else f"{cfg.diameter_mm:g} mm")
        stage(f"{est['n_particles']:,} spheres of {sizes}, about "
              f"{est['memory_bytes'] / 2**30:.1f} GiB, dt {est['dt_s']:.3g} s: "
              + (f"settle until steady (at most {est['settle_steps']:,} steps)" if cfg.auto_settle
                 else f"settle {est['settle_steps']:,} steps")
              + f", measure {est['measure_steps']:,} steps ("
              f"{est['n_particles'] * (est['settle_steps'] + est['measure_steps']):.2g} "
              "particle-steps at most)")
    model, pos, info = build(cfg, stage=stage)
    vel0 = angvel0 = None
    if start is not None:
        pos, vel0, angvel0 = _check_start(model, start)
    model = dataclasses.replace(model, capacity_multiplier=float(capacity_multiplier))
    if rebuild_every is not None:
        if int(rebuild_every) < 1:
            raise ValueError(f"rebuild_every: expected a positive integer, got {rebuild_every!r}")
        model = dataclasses.replace(model, rebuild_every=int(rebuild_every))
    dt = float(model.dt)
    m = model.rebuild_every
    max_blocks = max(1, chunk_steps // m)
    cycle = cycle_time(cfg.rpm, cfg.excitation, cfg.sine_freq)
    rev = revolution_cycles(cfg.rpm, cycle, cfg.frame, cfg.gravity)
    auto = cfg.auto_settle
    if auto:
        # chunks of about one cycle, so the settle ends within a cycle of steady state
        bpc = min(max_blocks, max(1, round(cycle / dt / m)))
        settle_chunks = max(1, math.ceil(cfg.settle_max / dt / (bpc * m)))
    else:
        settle_chunks, bpc = _steps_to_chunks(max(1, round(float(cfg.settle) / dt)), m, max_blocks)
        if cfg.settle == 0:
            settle_chunks = 0
    # The measured window: the asked duration in whole pair-list blocks (its last chunk may be
    # shorter than the others); the summary's duration_s is what was measured.
    meas_target = max(1, round(cfg.duration / dt))
    meas_chunks = math.ceil(meas_target / (bpc * m))
    # A gear table must cover every step of the run (its held end values would freeze the gear).
    model = cover_excitation(model, cfg, (settle_chunks * bpc * m + meas_target + m) * dt)
    stage(f"pair-list allocation (rebuilt every {m} steps)", "pair_list")
    extra = [0]
    pairs = allocate_pairs(model, pos, min_per_particle=min_pairs_per_particle)
    stage("contact kernel (the native one is built on first use)", "kernel")
    backend = resolve_backend(model)
    state = _INITIAL_STATE(model, pos, pairs, vel0, 0.0, backend)
    if angvel0 is not None:
        state = eqx.tree_at(lambda s: s.angvel, state, jnp.asarray(angvel0, model.radius.dtype))
    setup = stage.parts(time.perf_counter())
    runner = _Runner(model, bpc, log, backend)
    bar = None
    if progress:
        from tqdm.auto import tqdm  # noqa: PLC0415

        stage("compile and " + ("settle" if settle_chunks else "measure"))
        desc = ("settle (until steady)" if auto else "settle") if settle_chunks else "measure"
        bar = tqdm(total=settle_chunks * bpc * m + meas_target, unit="step", desc=desc,
                   file=sys.stderr, leave=False)
    recs, snaps = [], []
    settle_t, settle_d = [], []
    settle_check = None
    snap_every = max(1, meas_chunks // snapshots) if snapshots else 0
    e0 = None
    t_meas0 = 0.0
    run_time = {"settle": 0.0, "measure": 0.0}
    measured_steps = 0
    all_steps = 0
    k = 0
    meas_k = 0
    in_settle = settle_chunks > 0
    while in_settle or measured_steps < meas_target:
        if not in_settle and e0 is None:
            state = eqx.tree_at(lambda s: s.ledger, state, state.ledger.reset_energies())
            kin, rot = energies(runner.model, state)
            e0 = float(kin + rot + state.u_n + state.u_t)
            t_meas0 = float(state.t)
            if bar is not None:
                bar.set_description("measure")
                bar.set_postfix_str(f"settled {t_meas0:.3g} s" if settle_chunks else "")
        c0 = runner.compile_time
        t0 = time.perf_counter()
        state, rec = runner.chunk(state, extra,
                                  steps=None if in_settle else meas_target - measured_steps)
        jax.block_until_ready(state)
        run_time["settle" if in_settle else "measure"] += (
            time.perf_counter() - t0 - (runner.compile_time - c0))
        steps_now = runner.last_steps
        all_steps += steps_now
        k += 1
        if bar is not None:
            bar.update(steps_now)
        if in_settle:
            if auto:
                settle_t.append(np.asarray(rec.t))
                settle_d.append(np.asarray(rec.dissip_normal + rec.dissip_tangential
                                           + rec.dissip_rolling))
                x = per_cycle_series(np.concatenate(settle_t), np.concatenate(settle_d), 0.0, cycle)
                if len(x) >= cfg.settle_window:
                    settle_check = stationarity(x[-cfg.settle_window:], period=rev)
                    if settle_check.steady:
                        in_settle = False
                if bar is not None and len(x):
                    bar.set_postfix_str(f"{len(x)} cycles, last {x[-1]:.2e} J"
                                        + ("" if settle_check is None else
                                           f", {'steady' if settle_check.steady else 'not yet steady'}"))
                if in_settle and k >= settle_chunks:
                    in_settle = False
                if not in_settle and bar is not None:  # the settle's true length is known now
                    bar.total = all_steps + meas_target
                    bar.refresh()
            elif k >= settle_chunks:
                in_settle = False
            continue
        measured_steps += steps_now
        recs.append(jax.tree.map(np.asarray, rec))
        if snap_every and meas_k % snap_every == 0:
            snaps.append((float(state.t), np.asarray(state.pos), np.asarray(state.vel)))
        meas_k += 1
    if bar is not None:
        bar.close()
    wall = {"total": time.perf_counter() - t_start, **setup, "compile": runner.compile_time,
            **run_time}
    summary = _summary(cfg, runner, state, e0, t_meas0, measured_steps, info, wall, all_steps)
    records = {f.name: np.concatenate([np.asarray(getattr(r, f.name)) for r in recs])
               for f in dataclasses.fields(recs[0])} if recs else {}
    window = stationarity(per_cycle_series(
        records["t"], records["dissip_normal"] + records["dissip_tangential"]
        + records["dissip_rolling"], t_meas0, cycle), period=rev)
    capped = bool(auto and not (settle_check is not None and settle_check.steady))
    summary.update(_steady_fields(cfg, t_meas0, cycle, auto, capped, settle_check, window))
    if "carrier" in summary:
        # De (Eq. 17) counts only when the carrier's ∫a² per cycle is as steady as the dissipation
        cw = stationarity(per_cycle_series(records["t"], records["carrier_a2"], t_meas0, cycle),
                          period=rev, unit="(m/s²)²·s")
        summary["carrier"].update(steady=cw.steady, stationarity=cw.to_dict())
        if cw.steady is False:
            log(f"the carrier's vibration is not stationary over the window ({cw.reason}): De "
                "holds part of its transient; its natural mode decays in 2 Me/Ce = "
                f"{summary['carrier']['decay_time_s']:.3g} s")
    if capped:
        log(f"the automatic settle reached its cap settle_max = {cfg.settle_max:g} s without a "
            f"stationary window ({settle_check.reason if settle_check else 'too few cycles'}); "
            "measuring anyway")
    if window.steady is False:
        log(f"the measured window is not stationary ({window.reason}): the figure may hold "
            "part of the settling transient; settle longer")
    elif window.steady is None:
        log(f"the measured window was not tested for stationarity: {window.reason}")
    wall["total"] = time.perf_counter() - t_start  # with the summary's own work (the carrier)
    summary["wall_time_s"] = wall["total"]
    summary["wall_parts_s"] = _wall_parts(wall)
    return SimulationResult(summary, records, snaps, state, runner.model)


def _steady_fields(cfg, t_meas0, cycle, auto, capped, settle_check, window) -> dict:
    """The result's steady-state fields (see :func:`simulate`)."""
    out = {
        "settle_s": t_meas0,
        "settle_mode": "auto" if auto else "fixed",
        "steady": window.steady,
        "cycle_s": cycle,
        "stationarity": window.to_dict(),
    }
    if auto:
        out["settle_capped"] = capped
        out["settle_check"] = None if settle_check is None else settle_check.to_dict()
    return out


_EMPTY_A2: list = []


def _empty_a2_jit(fn):
    """One jitted carrier-only run for the session (compiled per step counts)."""
    if not _EMPTY_A2:
        _EMPTY_A2.append(jax.jit(fn, static_argnums=(5, 6)))
    return _EMPTY_A2[0]


def _wall_parts(wall: dict) -> dict:
    parts = {k: v for k, v in wall.items() if k != "total"}
    return dict(parts, other=max(0.0, wall["total"] - sum(parts.values())))


class _Stages:
    """``stage(text, part)``: one line per stage of a run as it starts, with the time since the
    run began (none when ``log`` is None); :meth:`parts` is the time spent in each ``part``."""

    def __init__(self, log, t_start):
        self.log, self.t_start, self.marks = log, t_start, []

    def __call__(self, text, part=None):
        now = time.perf_counter()
        if part is not None:
            self.marks.append((part, now))
        if self.log is not None:
            self.log(f"[{now - self.t_start:6.1f} s] {text}")

    def parts(self, t_end) -> dict:
        out: dict[str, float] = {}
        for (part, t0), (_, t1) in zip(self.marks, [*self.marks[1:], (None, t_end)]):
            out[part] = out.get(part, 0.0) + t1 - t0
        return out


def _summary(cfg, runner, state, e0, t_meas0, steps, info, wall, all_steps):
    model = runner.model
    led = state.ledger
    kin, rot = energies(model, state)
    e1 = float(kin + rot + state.u_n + state.u_t)
    d = {k: float(getattr(led, a)) for k, a in
         (("normal", "dissip_normal"), ("tangential", "dissip_tangential"), ("rolling", "dissip_rolling"))}
    total = sum(d.values())
    w = float(led.work_body)
    err = (e1 - e0) - (w - total)
    duration = float(state.t) - t_meas0
    mesh_period = paper.mesh_period(cfg.rpm)
    out = {
        "n_particles": model.n,
        "diameter_mm": cfg.diameter_mm,
        **({"diameter2_mm": cfg.diameter2_mm, "mix": cfg.mix,
            "n_particles_by_size": list(info["n_by_size"])} if cfg.mixed else {}),
        "fill": cfg.fill,
        "rpm": cfg.rpm,
        "excitation": cfg.excitation,
        "load_class": cfg.load_class,
        "frame": cfg.frame,
        "law": cfg.law,
        "fill_basis": cfg.fill_basis,
        "n_particles_requested": info.get("n_requested", model.n),
        "fill_capped": bool(info.get("fill_capped", False)),
        "steps": int(steps),
        "dt_s": float(model.dt),
        "duration_s": duration,
        "dissipated_J": {"total": total, **d},
        "dissipated_per_cycle_J": (total * mesh_period / duration) if (mesh_period and duration > 0) else None,
        "work_input_J": w,
        # relative to the larger of the dissipation and the work input (either may vanish)
        "energy_balance_rel_error": abs(err) / max(total, abs(w)) if max(total, abs(w)) > 0 else (
            0.0 if err == 0 else math.inf),
        "energy_balance_abs_error_J": abs(err),
        "mechanical_energy_J": {"start": e0, "end": e1},
        "collisions": {"particle_particle": int(led.collisions_pp), "particle_wall": int(led.collisions_pw)},
        "rebuild_every": model.rebuild_every,
        "pair_capacity": int(state.pairs.idx.shape[1]),
        "reruns": dict(runner.reruns),
        "max_overlap_ratio": float(led.max_overlap_ratio),
        "contact_time_s": info["contact_time"],
        "dt_safe_s": info["dt_safe"],
        "duration_requested_s": cfg.duration,
        "wall_time_s": wall["total"],
        "compile_time_s": wall["compile"],
        # where the wall time went: packing, gear_model (the torsional solve), pair_list
        # (allocation), kernel (the native build, cached), compile, settle and measure (running),
        # other (checks, records, the carrier's empty run)
        "wall_parts_s": _wall_parts(wall),
        "particle_steps_per_s": (model.n * all_steps / (wall["settle"] + wall["measure"])
                                 if wall["settle"] + wall["measure"] > 0 else None),
        "precision": cfg.precision,
        "seed": cfg.seed,
    }
    if model.carrier is not None and duration > 0:
        out["carrier"] = {
            "mass_kg": float(model.carrier.mass),
            "stiffness_N_per_m": float(model.carrier.stiffness),
            "damping_N_s_per_m": float(model.carrier.damping),
            # the time the natural mode's amplitude takes to fall by e, 2 Me/Ce, s
            "decay_time_s": (2 * float(model.carrier.mass) / float(model.carrier.damping)
                             if float(model.carrier.damping) > 0 else None),
            "start": cfg.carrier_start,
            "accel_rms_m_s2": math.sqrt(float(led.carrier_a2) / duration),
        }
        from gearpd_jax.dem.carrier import empty_carrier_a2  # noqa: PLC0415

        settle_steps = int(round(t_meas0 / float(model.dt)))
        a2e = float(_empty_a2_jit(empty_carrier_a2)(
            model.carrier, model.excitation, model.cavity.pitch_radius, model.dt,
            jnp.zeros_like(model.dt), int(steps), settle_steps))
        out["carrier"]["accel_rms_empty_m_s2"] = math.sqrt(a2e / duration)
        # Eq. 17 with the one (tangential) direction the carrier moves in.
        out["carrier"]["De"] = 1.0 - float(led.carrier_a2) / a2e if a2e > 0 else None
    return out
