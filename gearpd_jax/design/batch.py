"""Batched design evaluation over rotational speeds × seeds × holes.

:func:`evaluate_speeds` evaluates one design at a vector of speeds (e.g. 200…1200 rpm) and the
spec's ensemble of packings (and holes) as **one** compiled program; with ``grad=`` its pathwise
gradient is batched the same way (each member's ``jacfwd`` or reverse-mode ``grad`` inside the
same map). Compile once, run many: a new set of speeds with the same static structure reuses the
compiled program.

Why the speeds stack. A member is (speed, packing, hole). Every member of a batch shares the
static structure of one :class:`~gearpd_jax.design.objective.Prepared` set-up: slot count N and pair slots
K (``allocate_pairs(model, pos, min_per_particle=…)``: the pair state's shapes depend on (N, K)
only), the time step ``dt`` and the pair-list cadence (the smallest over the batch's speeds —
the highest speed's — so every member is integrated at least as finely as its own default), the
block counts, and, for the gear excitation, the kinematics table's grid (the finest of the
speeds' defaults: tables of equal spacing over the same DEM window have equal lengths). Only
array leaves differ from speed to speed: ``omega`` of :class:`~gearpd_jax.SineShaker` /
:class:`~gearpd_jax.ConstantSpeed`, the tabulated ``dtheta``/``domega``/``alpha`` of
:class:`~gearpd_jax.GearExcitation`, the carrier's parameters. They are stacked into a Model
whose leaves carry a leading member axis (:func:`stack_models`).

Never slower than a loop. The members are mapped with ``lax.map(…, batch_size=chunk)``: a
sequential scan over chunks, each chunk ``vmap``-ed. ``chunk="auto"`` is the number of members
per speed (seeds × holes) on CPU — the vectorisation the one-speed-at-a-time loop already uses
(:func:`gearpd_jax.design.objective.ensemble_dissipation`), so the batch does the same arithmetic as the
loop, minus the loop's per-speed compilations and dispatches (on XLA:CPU a wider vmap of the
contact kernels ran slower than a loop, ``benchmarks/batch.py``) — and the whole
local batch on accelerators, where width is what makes them fast. Pair lists do not defeat the
batch: ``run_blocks`` rebuilds once per block unconditionally, so there is no data-dependent
``lax.cond`` for ``vmap`` to turn into "rebuild every step".

Sharding. With several devices (``devices=None`` takes all of ``jax.devices()``) the member axis
is split over a 1-D :class:`jax.sharding.Mesh` with ``jax.shard_map``: each device runs the same
``lax.map`` over its share (the member count is padded to a multiple of the device count; padding
is dropped). JAX's own runtime does the placement; on CPU
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` makes two host devices (each gets a share
of the cores). For several hosts, call ``jax.distributed.initialize()`` on every process first:
``jax.devices()`` then lists every host's devices and the same mesh spans them.
"""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from gearpd_jax.design.objective import (
    INDEX,
    DesignSpec,
    Evaluation,
    Prepared,
    check_bad,
    design_counts,
    design_tuple,
    member_dissipation,
    neutral,
    pilot_settle,
    prepare,
    template_config,
    window_stationarity,
)
from gearpd_jax.rollout import resolve_backend
from gearpd_jax.simulation import build, characteristic_speed, time_step_bounds

AXIS = "members"
GRAD_MODES = (None, "forward", "reverse")


def point_of(point) -> tuple[float, int | None]:
    """``(rpm, load_class)`` of an operating point given as a speed (rev/min; the spec's load
    class) or as a pair ``(rpm, load_class)``."""
    if isinstance(point, (tuple, list)):
        if len(point) != 2:
            raise ValueError(f"rpm: an operating point is a speed or (rpm, load_class), got {point!r}")
        return float(point[0]), int(point[1])
    return float(point), None


def _spec_at(spec: DesignSpec, point) -> DesignSpec:
    rpm, load = point_of(point)
    if load is None:
        return dataclasses.replace(spec, rpm=rpm)
    return dataclasses.replace(spec, rpm=rpm, load_class=load)


def speed_settings(spec: DesignSpec, rpms, design) -> dict:
    """The static settings every speed of a batch shares, for the centre ``design``
    ``(d_mm, fill, e[, mu])``: ``dt`` (the smallest default time step of the speeds, or the
    spec's explicit ``dt``), ``rebuild_every`` (the smallest cadence at that dt), ``settle`` (s:
    the spec's, or with ``"auto"`` the longest :func:`pilot_settle` over the speeds, which runs
    one short ``simulate`` per speed) and, for the gear excitation, ``table_dt`` (the finest
    default grid of the kinematics tables). Host-side (no packing, no torsional solve beyond the
    pilots'). Pass the same dict for every batch of a sweep so that
    its rows do not depend on how the speeds were grouped."""
    rpms = list(rpms)
    if not rpms:
        raise ValueError("rpm: no speed given")
    cfgs = [template_config(_spec_at(spec, r).base_config(*design), design) for r in rpms]
    dts = [c.dt if c.dt is not None else time_step_bounds(c, characteristic_speed(c))[0] for c in cfgs]
    dt = min(dts)
    cadence = min(build(c.replace(excitation="none" if c.excitation == "gear" else c.excitation, dt=dt),
                        n_particles=1)[0].rebuild_every for c in cfgs)
    out = {"dt": float(dt), "rebuild_every": int(cadence), "table_dt": None,
           # one settle for the batch: the longest that any speed's pilot asks for
           "settle": max(pilot_settle(_spec_at(spec, r), design) for r in rpms)}
    if cfgs[0].excitation == "gear":
        from gearpd_jax.gear.excitation import MAX_GRID_DT
        from gearpd_jax.gear.torsional import preset

        z1 = preset(cfgs[0].gear_preset).gear.n_teeth_driving
        out["table_dt"] = float(min(min(MAX_GRID_DT,
                                        1.0 / (400.0 * max(point_of(r)[0], 1.0) * z1 / 60.0))
                                    for r in rpms))
    return out


def stack_models(models):
    """One Model whose array leaves carry a leading axis over ``models`` (equal statics and
    shapes required; ``ValueError`` otherwise). A gear excitation's host-side ``nominal`` speed
    (a static field, used only for reporting) is taken from the first model."""
    from gearpd_jax.gear.excitation import GearExcitation

    first = models[0]
    if isinstance(first.excitation, GearExcitation):
        nom = first.excitation.nominal

        def renominal(m):
            e = m.excitation
            return eqx.tree_at(lambda mm: mm.excitation, m, GearExcitation(
                e.omega_nominal, e.dt, e.dtheta, e.domega, e.alpha, e.theta0, nominal=nom))

        models = [renominal(m) for m in models]
    leaves0, tdef = jax.tree.flatten(models[0])
    cols = [[leaf] for leaf in leaves0]
    for k, m in enumerate(models[1:], 1):
        leaves, td = jax.tree.flatten(m)
        if td != tdef:
            raise ValueError(f"rpm: the model of speed #{k} differs in static structure from the "
                             "first (dt, cadence, slot count or excitation grid); use one "
                             "speed_settings dict for the batch")
        for c, leaf in zip(cols, leaves):
            if jnp.shape(leaf) != jnp.shape(c[0]):
                raise ValueError(f"rpm: the model of speed #{k} has an array of shape "
                                 f"{jnp.shape(leaf)} where the first has {jnp.shape(c[0])}")
            c.append(leaf)
    return jax.tree.unflatten(tdef, [jnp.stack(c) for c in cols])


@dataclasses.dataclass
class SpeedBatch:
    """Host-side set-up of a speed batch: the speeds, their :class:`Prepared` set-ups (equal
    static structure), the stacked Model (leading axis = speeds) and the shared settings."""

    rpms: tuple
    preps: list
    models: object
    settings: dict

    @property
    def template(self) -> Prepared:
        return self.preps[0]


def prepare_speeds(spec: DesignSpec, rpms, designs, n_slots: int | None = None,
                   settings: dict | None = None, extra_capacity: int = 4) -> SpeedBatch:
    """Set up ``designs`` (a stencil, as :func:`gearpd_jax.design.objective.prepare`) at every
    operating point of ``rpms``: speeds (rev/min, the spec's load class) or ``(rpm,
    load_class)`` pairs (:func:`point_of`; the load class changes the gear table's values only,
    so such points stack like speeds)."""
    rpms = tuple(r if point_of(r)[1] is not None else float(r) for r in rpms)
    for r in rpms:
        rpm = point_of(r)[0]
        if not (math.isfinite(rpm) and rpm > 0):
            raise ValueError(f"rpm: speeds must be positive, got {rpm}")
    settings = dict(settings) if settings is not None else speed_settings(spec, rpms, designs[0])
    preps = [prepare(_spec_at(spec, r), designs, n_slots, extra_capacity=extra_capacity, **settings)
             for r in rpms]
    return SpeedBatch(rpms, preps, stack_models([p.model for p in preps]), settings)


# -- the compiled batch ------------------------------------------------------------------------

#: The unit of the carrier's cumulative ∫ a_hole² dt in its stationarity test.
CARRIER_UNIT = "(m/s²)²·s"

TRACES = {"count": 0}  # incremented each time the batch program is traced (tests: one compile)


def _member(prep: Prepared, x, model, pos, angle, mode, idx, checkpoint):
    p = prep._replace(model=model)
    if mode is None:
        res = member_dissipation(p, x, pos, angle, checkpoint)
        return (res.dissipated, res.bad, jnp.zeros((0,), res.dissipated.dtype), res.per_block,
                jnp.asarray(res.carrier_per_block, res.dissipated.dtype))
    ii = jnp.asarray(idx)

    def f(xv):
        res = member_dissipation(p, x.at[ii].set(xv), pos, angle, checkpoint)
        return res.dissipated, (res.dissipated, res.bad)

    if mode == "forward" and len(idx) == 1:  # one tangent: a plain jvp (no vmap over a basis)
        xv = x[ii]
        val, tan, (_, bad) = jax.jvp(f, (xv,), (jnp.ones_like(xv),), has_aux=True)
        g = tan[None]
    elif mode == "forward":
        g, (val, bad) = jax.jacfwd(f, has_aux=True)(x[ii])
    else:
        g, (val, bad) = jax.grad(f, has_aux=True)(x[ii])
    return val, bad, g, jnp.zeros((0,), val.dtype), jnp.zeros((0,), val.dtype)


def _run(prep, x, shared, varying, pos, angles, *, mask, mesh, chunk, mode, idx, checkpoint):
    """``shared``: a Model whose leaves are common to every member; ``varying``: the leaves that
    differ between speeds (``mask`` marks them in leaf order), each with a leading member axis.
    Only those are batched: the rest stay scalars/arrays shared by the vmap, as in the loop."""
    TRACES["count"] += 1
    dyn_p, st_p = eqx.partition(prep, eqx.is_array)
    dyn_s, st_s = eqx.partition(shared, eqx.is_array)

    def local(dyn_p, x, dyn_s, varying, pos, angles):
        pr = eqx.combine(dyn_p, st_p)
        leaves, tdef = jax.tree.flatten(eqx.combine(dyn_s, st_s))
        n_local = pos.shape[0]

        def one(args):
            var, p, a = args
            it = iter(var)
            model = jax.tree.unflatten(tdef, [next(it) if m else leaf for leaf, m in zip(leaves, mask)])
            return _member(pr, x, model, p, a, mode, idx, checkpoint)

        xs = (varying, pos, angles)
        if chunk >= n_local:
            return jax.vmap(one)(xs)
        # lax.map(batch_size=…) by hand: its reshape fails on zero-size leaves (the empty
        # gradient); n_local is a multiple of chunk (evaluate_speeds pads).
        xs = jax.tree.map(lambda a: a.reshape((n_local // chunk, chunk) + a.shape[1:]), xs)
        out = jax.lax.map(jax.vmap(one), xs)
        return jax.tree.map(lambda a: a.reshape((n_local,) + a.shape[2:]), out)

    if mesh is not None:
        from jax.sharding import PartitionSpec as P

        local = jax.shard_map(local, mesh=mesh, in_specs=(P(), P(), P(), P(AXIS), P(AXIS), P(AXIS)),
                              out_specs=P(AXIS), check_vma=False)
    return local(dyn_p, x, dyn_s, varying, pos, angles)


_RUN = eqx.filter_jit(_run)


def _mesh(devices):
    if devices is None:
        devices = jax.devices()
    elif isinstance(devices, int):
        devices = jax.devices()[:devices]
    devices = list(devices)
    if len(devices) <= 1:
        return None, 1
    from jax.sharding import Mesh

    return Mesh(np.array(devices), (AXIS,)), len(devices)


def default_chunk(members_per_speed: int, n_local: int, platform: str | None = None) -> int:
    """``chunk="auto"``: seeds × holes on CPU (the loop's own vmap width), everything elsewhere."""
    platform = platform or jax.default_backend()
    return min(n_local, members_per_speed) if platform == "cpu" else n_local


@dataclasses.dataclass
class SpeedEvaluation:
    """Per-speed ensemble objective of one design (host values, arrays over ``rpms``).

    ``dissipated_per_cycle_J``, ``stderr_per_cycle_J``, ``dissipated_J`` (R,); ``per_seed_J``
    (R, S) totals over the holes; with a gradient: ``grad_per_cycle`` (R, k) of the ensemble
    mean per cycle with respect to ``vary`` (physical units, d in mm) and its standard error
    over seeds; ``n_particles`` (after the cap), ``n_requested``, ``capped``, ``n_slots``;
    ``dt``, ``rebuild_every`` shared by the batch; ``wall_s`` (compilation included) and
    ``members``/``devices``/``chunk`` of the run; ``settle_s`` (s) and, without a gradient,
    ``window``: each speed's stationarity test of the window (the seeds' mean per-cycle series,
    :func:`gearpd_jax.design.objective.window_stationarity`); ``carrier_a2_per_seed`` (R, S):
    the carrier's ∫ a_hole² dt over the window, (m/s²)²·s, averaged over the holes (zeros
    without the carrier); ``measured_s``: the window the blocks stand for, s;
    ``carrier_window``: with the carrier and without a gradient, each speed's stationarity test
    of the carrier's ∫ a_hole² dt per cycle (Eq. 17 counts only when it is steady too);
    ``window_per_seed`` and ``carrier_window_per_seed`` (R, S, B): the per-seed cumulative
    series those tests read (dissipation summed, ∫a² averaged over the holes), so that an
    ensemble run in parts can be tested whole."""

    rpms: np.ndarray
    design: tuple
    dissipated_per_cycle_J: np.ndarray
    stderr_per_cycle_J: np.ndarray
    dissipated_J: np.ndarray
    per_seed_J: np.ndarray
    grad_per_cycle: np.ndarray | None
    grad_stderr: np.ndarray | None
    vary: tuple
    n_particles: float
    n_requested: float
    capped: bool
    n_slots: int
    dt: float
    rebuild_every: int
    wall_s: float
    members: int
    devices: int
    chunk: int
    settle_s: float = math.nan
    window: list | None = None
    carrier_a2_per_seed: np.ndarray | None = None
    measured_s: float = math.nan
    carrier_window: list | None = None
    window_per_seed: np.ndarray | None = None
    carrier_window_per_seed: np.ndarray | None = None

    def evaluation(self, k: int) -> Evaluation:
        """The :class:`Evaluation` of speed ``k`` (as :func:`evaluate_design` returns it)."""
        return Evaluation(self.design, float(self.dissipated_per_cycle_J[k]),
                          float(self.stderr_per_cycle_J[k]), float(self.dissipated_J[k]),
                          self.per_seed_J[k].tolist(), self.n_particles, self.n_slots,
                          self.capped, self.n_requested, self.settle_s,
                          None if self.window is None else self.window[k].steady,
                          None if self.window is None else self.window[k].to_dict())


def _se(a, axis):
    n = a.shape[axis]
    return a.std(axis=axis, ddof=1) / math.sqrt(n) if n > 1 else np.full(np.delete(a.shape, axis), np.nan)


def evaluate_speeds(spec: DesignSpec, rpms, diameter_mm, fill, restitution, friction=None, *,
                    rolling_friction=None, rest: tuple = (),
                    grad: str | None = None, vary=("diameter", "fill", "restitution"),
                    devices=None, chunk="auto", checkpoint: bool = True,
                    settings: dict | None = None, batch: SpeedBatch | None = None) -> SpeedEvaluation:
    """Ensemble objective of one design at every speed of ``rpms``: one compiled program for
    all speeds × seeds × holes, sharded over ``devices`` (None: all JAX devices; an int: the
    first that many; 1: unsharded).

    Args:
        grad: None, ``"forward"`` (``jacfwd`` per member on the native kernel's dual-number
            block, ``tangent="native"``: O(1) memory in time) or ``"reverse"``
            (``grad`` per member, block-checkpointed when ``checkpoint``): the pathwise
            derivative of each member's rollout — exact for the rollout, informative on short
            horizons only (see :mod:`gearpd_jax.design.estimators`).
        vary: the design variables of the gradient.
        chunk: members per ``vmap`` inside the sequential map (``"auto"``: see
            :func:`default_chunk`; 1: a compiled loop; a large number: one ``vmap``).
        settings: shared dt / cadence / table grid (default :func:`speed_settings` of ``rpms``).
        batch: a :class:`SpeedBatch` from :func:`prepare_speeds` to reuse.

    Raises:
        ValueError naming the argument; FloatingPointError when a member overflowed its pair
        slots, violated the skin or went non-finite.
    """
    if grad not in GRAD_MODES:
        raise ValueError(f"grad: expected one of {GRAD_MODES}, got {grad!r}")
    x = tuple(float(v) for v in design_tuple(diameter_mm, fill, restitution, friction,
                                             rolling_friction, *rest))
    vary = tuple(vary)
    for v in vary:
        if v not in INDEX or INDEX[v] >= len(x):
            raise ValueError(f"vary: {v!r} is not a design variable of {x} "
                             f"(expected among {tuple(INDEX)[:len(x)]})")
    t0 = time.perf_counter()
    if batch is None:
        batch = prepare_speeds(spec, rpms, [x], settings=settings)
    prep = batch.template
    r_n, s_n, h_n = len(batch.rpms), prep.pos.shape[0], prep.angles.shape[0]
    b = r_n * s_n * h_n
    mesh, n_dev = _mesh(devices)
    n_local = -(-b // n_dev)
    ch = default_chunk(s_n * h_n, n_local) if chunk == "auto" else max(1, min(int(chunk), n_local))
    n_local = -(-n_local // ch) * ch  # whole chunks on every device; padding members are dropped
    pad = n_local * n_dev - b
    r_idx, s_idx, h_idx = (a.ravel() for a in np.meshgrid(np.arange(r_n), np.arange(s_n),
                                                          np.arange(h_n), indexing="ij"))
    take = np.r_[np.arange(b), np.zeros(pad, int)]
    stacked = jax.tree.leaves(batch.models)
    mask = tuple(bool(np.any(np.asarray(leaf) != np.asarray(leaf)[:1])) for leaf in stacked)
    shared = jax.tree.map(lambda leaf: leaf[0], batch.models)
    varying = tuple(leaf[r_idx[take]] for leaf, m in zip(stacked, mask) if m)
    pos = prep.pos[s_idx[take]]
    angles = prep.angles[h_idx[take]]
    if mesh is not None:
        from jax.sharding import NamedSharding
        from jax.sharding import PartitionSpec as P

        sh = NamedSharding(mesh, P(AXIS))
        varying, pos, angles = jax.device_put((varying, pos, angles), sh)
    idx = tuple(INDEX[v] for v in vary) if grad else ()
    # Another set of speeds with the same structure reuses the compiled program.
    run_prep = neutral(prep)
    if grad == "forward":  # the native dual-number block (the value and all directions in one pass)
        run_prep = run_prep._replace(backend=resolve_backend(prep.model, tangent="native"))
    # Block checkpointing matters only to reverse mode (forward and jvp store nothing).
    ck = bool(checkpoint) and grad == "reverse"
    out = _RUN(run_prep, jnp.asarray(x, float), shared, varying, pos, angles, mask=mask,
                       mesh=mesh, chunk=ch, mode=grad, idx=idx, checkpoint=ck)
    val, bad, g, win, a2_win = (np.asarray(a)[:b] for a in jax.block_until_ready(out))
    a2 = a2_win[:, -1] if a2_win.shape[-1] else np.zeros(b)
    check_bad(bad, "speed batch")
    wall = time.perf_counter() - t0
    per_seed = val.reshape(r_n, s_n, h_n).sum(axis=2)
    scale = np.array([p.mesh_period / p.measured_time for p in batch.preps])
    mean = per_seed.mean(axis=1)
    gp = gse = None
    if grad:
        gs = g.reshape(r_n, s_n, h_n, len(vary)).sum(axis=2)
        gp = gs.mean(axis=1) * scale[:, None]
        gse = _se(gs, 1) * scale[:, None]
    n_eff, n_req, capped = design_counts(prep, x)
    steady = carrier_steady = win_seed = cw = None
    if grad is None:  # the window's stationarity per speed (the seeds' mean series)
        win_seed = win.reshape(r_n, s_n, h_n, -1).sum(axis=2)
        steady = [window_stationarity(p, w) for p, w in zip(batch.preps, win_seed)]
        if prep.model.carrier is not None:
            cw = a2_win.reshape(r_n, s_n, h_n, -1).mean(axis=2)
            carrier_steady = [window_stationarity(p, w, unit=CARRIER_UNIT)
                              for p, w in zip(batch.preps, cw)]
    rpms_out = np.asarray([point_of(r)[0] for r in batch.rpms])
    return SpeedEvaluation(rpms_out, x, mean * scale, _se(per_seed, 1) * scale, mean,
                           per_seed, gp, gse, vary, n_eff, n_req, capped, prep.model.n,
                           float(prep.model.dt), prep.model.rebuild_every, wall, b, n_dev, ch,
                           prep.settle_s, steady, a2.reshape(r_n, s_n, h_n).mean(axis=2),
                           float(prep.measured_time), carrier_steady, win_seed, cw)
