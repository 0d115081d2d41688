"""Gradient estimators of the ensemble design objective, selectable by name.

All return a :class:`GradientEstimate` of the ensemble-mean dissipation per mesh cycle (J per
cycle) — or, for ``fd`` and ``spsa`` with a :class:`~gearpd_jax.design.goals.DesignProblem`,
of its objective aggregated over its operating points — with respect to the varied design
variables in their physical units (``diameter`` in mm, ``fill``, ``restitution``,
``friction``), with a standard error where the estimator has one and its cost in
simulation-equivalents (one ensemble forward evaluation of one design at one operating point =
1; autodiff and windowed costs are measured wall-clock ratios).

* ``reverse`` / ``forward`` — exact pathwise derivative of the whole rollout (reverse mode with
  block checkpointing, or forward-mode ``jvp``; forward mode and ``windowed`` run the native
  kernel's C++ dual-number block, ``resolve_backend(model, tangent="native")``: the value and every varied
  variable's derivative in one pass, ~1.5 forward runs for one variable, ~2 for three).
  Exact for the simulated rollout, and *useful only on short horizons* (about 1 ms of dense-bed
  contact dynamics; beyond that the tangent of the chaotic bed grows exponentially, docs/design.md).
  The tool for calibrating contact parameters on impacts.
* ``fd`` — central finite differences of the ensemble mean with common random packings (the same
  seeds and initial positions on both sides, one slot set for the stencil); the standard error is
  that of the per-seed paired differences; the step is ``h = h_rel · |x|`` (``h_rel`` × the
  variable's range where x = 0, e.g. a friction coefficient on its lower bound). Unbiased up to O(h²) for the ensemble-mean objective at
  any horizon; costs 2 evaluations per variable. Where ``x ± h`` would leave the design bounds
  (an iterate on or within ``h`` of a bound) that variable's stencil is one-sided with the same
  ``h``: forward ``(f(x+h) - f(x))/h`` at a lower bound, backward at an upper bound (O(h) bias,
  1 evaluation instead of 2); :attr:`GradientEstimate.stencil` names the kind per variable.
* ``spsa`` — simultaneous perturbation with Rademacher directions in value-scaled coordinates and
  common random packings: 2 evaluations per direction whatever the number of variables; the
  standard error is over directions (and includes the cross-talk between variables). If a varied
  variable is within ``c`` of a bound, its component of every direction points into the box and
  every direction is a one-sided difference against ``f(x)`` (1 evaluation per direction);
  ``stencil`` says ``forward``/``backward`` for the bounded variables and ``one-sided`` for the
  others (their components stay random; the bounded ones' fixed signs no longer average their
  cross-talk out).
* ``windowed`` — windowed differentiation: the primal trajectory is run to K window starts; from
  each (held constant, ``stop_gradient``) the forward-mode derivative of the dissipation over a short
  window of W blocks is taken, averaged over windows and members, and scaled to the measurement
  window. Short windows keep the tangent bounded; the price is a bias: it ignores how the design
  changes the state the windows start from (the bed's statistical steady state). With
  ``start="transported"`` the window's tangent in d starts from the bed moved with the growing
  spheres (:func:`transport_tangent`: every touching contact keeps its overlap) instead of
  resized in place.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from gearpd_jax.dem.cavity import wall_geometry
from gearpd_jax.dem.smooth import safe_norm
from gearpd_jax.design.goals import DesignProblem
from gearpd_jax.design.objective import (
    BOUNDS,
    INDEX,
    VARIABLES,
    DesignSpec,
    Prepared,
    check_bad,
    design_counts,
    design_model,
    ensemble_dissipation,
    jitted_ensemble,
    measure_member,
    per_cycle,
    prepare,
    settle_member,
    stderr_of_mean,
)
from gearpd_jax.rollout import resolve_backend

ESTIMATORS = ("fd", "spsa", "windowed", "forward", "reverse")
# Relative FD / SPSA step. Measured (benchmarks/gradient_ensembles.py, 32 packings, 4 mm, ~28
# spheres): the ensemble-mean objective is rough below ~5 % steps (steps of 0.5, 1 and 2 % give
# slopes that differ by more than their standard errors), and 5 % has a 3× smaller per-seed
# spread than 1 % at the same cost; see docs/design.md "Estimator bias and variance".
DEFAULT_STEP_REL = 0.05


class GradientEstimate(NamedTuple):
    """``value`` (J per cycle), ``grad`` and ``stderr`` (k,) per varied variable in physical
    units, ``cost`` in simulation-equivalents, ``estimator`` its name, ``vary`` the names;
    ``stencil`` (k,) the finite-difference kind per variable (``central``, ``forward``,
    ``backward``, ``one-sided``; empty for the autodiff / windowed estimators) and
    ``value_stderr`` the standard error of ``value`` over the ensemble (NaN where not known);
    ``samples`` (S, k) the per-member gradients whose mean ``grad`` is (``fd``, ``windowed``:
    one row per packing seed; ``None`` for the others) — for bootstrap or sub-ensemble studies;
    ``settle_s`` the settle the ensemble ran, s (``"auto"`` resolved by the stencil's pilot);
    ``capped``: the centre design asks for more spheres than the packing generator places in the
    hole, so its stencil ran the capped count (:func:`gearpd_jax.design.objective.counts`);
    ``summary``: the centre's aggregate value, s.e. and per-operating-point values
    (:meth:`gearpd_jax.design.goals.DesignProblem.summarise`; ``fd`` and ``spsa``);
    ``n_particles``: the centre's particle count per hole (after the cap)."""

    value: float
    grad: np.ndarray
    stderr: np.ndarray
    cost: float
    estimator: str
    vary: tuple
    stencil: tuple = ()
    value_stderr: float = float("nan")
    samples: np.ndarray | None = None
    settle_s: float = float("nan")
    capped: bool = False
    summary: dict | None = None
    n_particles: float = float("nan")


def _capped(prep: Prepared, x) -> bool:
    if not math.isfinite(getattr(prep, "n_cap", math.inf)):  # every count of the stencil packs
        return False
    return bool(design_counts(prep, x)[2])


def _design_tuple(x):
    return tuple(float(v) for v in x)


def _check_vary(vary, x):
    for v in vary:
        if v not in INDEX:
            raise ValueError(f"vary: unknown design variable {v!r}; expected {tuple(INDEX)}")
        if INDEX[v] >= len(x):
            raise ValueError(f"vary: {v!r} needs the design to include it (x = {VARIABLES}, "
                             f"in this order: {v} is entry {INDEX[v] + 1})")


def _scale(name):
    lo, hi = BOUNDS[name]
    return hi - lo


# -- the mean objective as a JAX function (for autodiff) --------------------------------------

def mean_objective(prep: Prepared, x, checkpoint: bool = True):
    """Ensemble-mean dissipation per mesh cycle of design ``x`` (pure, differentiable)."""
    tot, bad = ensemble_dissipation(prep, x, checkpoint)[:2]
    return per_cycle(prep, jnp.mean(tot)), (tot, jnp.max(bad))


_FWD_TIME: dict = {}


def _forward_time(prep: Prepared, x):
    """Wall time of one compiled ensemble forward evaluation (cached per structure)."""
    fn = jitted_ensemble(prep)
    key = id(fn)
    if key not in _FWD_TIME:
        jax.block_until_ready(fn(prep, x))
        t0 = time.perf_counter()
        jax.block_until_ready(fn(prep, x))
        _FWD_TIME[key] = time.perf_counter() - t0
    return _FWD_TIME[key]


def _forward_mode(prep: Prepared) -> Prepared:
    """The same set-up with native tangents (the C++ dual-number block; forward mode only)."""
    return prep._replace(backend=resolve_backend(prep.model, tangent="native"))


def _autodiff(spec, x, vary, mode, prep=None):
    x = jnp.asarray(x, float)
    prep = prep if prep is not None else prepare(spec, [_design_tuple(x)])
    idx = jnp.asarray([INDEX[v] for v in vary])
    fprep = prep if mode == "reverse" else _forward_mode(prep)

    def f(xv):
        return mean_objective(fprep, x.at[idx].set(xv))

    xv = x[idx]
    if mode == "reverse":
        fn = eqx.filter_jit(jax.value_and_grad(f, has_aux=True))
    else:
        def fwd(xv):  # value and every direction from one pass (the primal is not batched)
            basis = jnp.eye(xv.shape[0], dtype=xv.dtype)
            out, jac, aux = jax.vmap(lambda t: jax.jvp(f, (xv,), (t,), has_aux=True),
                                     out_axes=(None, 0, None))(basis)
            return (out, aux), jac
        fn = eqx.filter_jit(fwd)

    def run():
        return fn(xv)

    jax.block_until_ready(run())  # compile
    t0 = time.perf_counter()
    (val, (_, bad)), g = jax.block_until_ready(run())
    elapsed = time.perf_counter() - t0
    check_bad(bad, f"{mode} gradient")
    cost = elapsed / _forward_time(prep, x)
    return GradientEstimate(float(val), np.asarray(g), np.full(len(vary), np.nan), cost, mode, tuple(vary),
                            settle_s=prep.settle_s, capped=_capped(prep, x))


def _step(x, rel, name, bounds=None):
    """The difference step ``rel · |x|``, or ``rel`` × the range where ``x`` is 0 (a friction
    coefficient on its lower bound)."""
    lo, hi = (bounds or BOUNDS)[name]
    return rel * abs(x) if x != 0 else rel * (hi - lo)


def _side(x, h, name, bounds=None):
    """``central`` if ``x ± h`` stays in the bounds of ``name`` (``bounds``: a dict like
    :data:`BOUNDS`, e.g. with a mass budget's fill bound), else the one side that does."""
    lo, hi = (bounds or BOUNDS)[name]
    down, up = x - h >= lo, x + h <= hi
    if down and up:
        return "central"
    if up:
        return "forward"
    if down:
        return "backward"
    raise ValueError(f"{name}: the finite-difference step {h:.3g} exceeds the bounds [{lo}, {hi}] "
                     f"on both sides of {x}")


def _fd(spec, x, vary, h_rel=DEFAULT_STEP_REL, problem=None, client=None):
    problem = problem if problem is not None else DesignProblem(spec)
    x = _design_tuple(x)
    bounds = problem.bounds(x)
    designs = [x]
    plan = []  # (h, kind, index of the + design or None, index of the - design or None)
    for v in vary:
        k = INDEX[v]
        h = _step(x[k], h_rel, v, bounds)
        kind = _side(x[k], h, v, bounds)
        idx = []
        for sgn, ok in ((1, kind != "backward"), (-1, kind != "forward")):
            if ok:
                d = list(x)
                d[k] = x[k] + sgn * h
                designs.append(tuple(d))
                idx.append(len(designs) - 1)
            else:
                idx.append(None)
        plan.append((h, kind, idx[0], idx[1]))
    sv = problem.stencil(designs, client=client)
    tot = sv.samples
    g, se, per_seed = [], [], []
    for h, kind, ip, im in plan:
        plus = tot[ip] if ip is not None else tot[0]
        minus = tot[im] if im is not None else tot[0]
        diff = (plus - minus) / (h if kind != "central" else 2 * h)
        g.append(diff.mean())
        se.append(stderr_of_mean(diff))
        per_seed.append(diff)
    summary = problem.summarise(sv, 0)
    return GradientEstimate(summary["value"], np.asarray(g), np.asarray(se),
                            float(len(designs) * len(problem.points)), "fd", tuple(vary),
                            tuple(p[1] for p in plan), summary["stderr"],
                            np.stack(per_seed, axis=1), sv.settle_s, sv.capped[0], summary,
                            sv.n_particles[0])


def _spsa(spec, x, vary, c_rel=DEFAULT_STEP_REL, directions=4, seed=0, problem=None,
          client=None):
    problem = problem if problem is not None else DesignProblem(spec)
    x = _design_tuple(x)
    bounds = problem.bounds(x)
    rng = np.random.default_rng(seed)
    scale = np.asarray([_step(x[INDEX[v]], 1.0, v, bounds) for v in vary])
    deltas = rng.choice([-1.0, 1.0], size=(directions, len(vary)))
    sides = [_side(x[INDEX[v]], c_rel * scale[i], v, bounds) for i, v in enumerate(vary)]
    one_sided = any(s != "central" for s in sides)
    if one_sided:  # components of bounded variables point into the box; + side only
        for i, s in enumerate(sides):
            if s != "central":
                deltas[:, i] = 1.0 if s == "forward" else -1.0
    designs = [x]
    for dlt in deltas:
        for sgn in ((1,) if one_sided else (1, -1)):
            d = list(x)
            for i, v in enumerate(vary):
                d[INDEX[v]] = x[INDEX[v]] + sgn * c_rel * scale[i] * dlt[i]
            designs.append(tuple(d))
    sv = problem.stencil(designs, client=client)
    seeds_tot = sv.samples
    tot = seeds_tot.mean(axis=1)  # ensemble means, common packings
    samples = []
    for j, dlt in enumerate(deltas):
        if one_sided:
            dd = (tot[1 + j] - tot[0]) / c_rel
        else:
            dd = (tot[1 + 2 * j] - tot[2 + 2 * j]) / (2 * c_rel)
        samples.append(dd / (dlt * scale))  # Rademacher: 1/Δ = Δ
    samples = np.asarray(samples)
    se = samples.std(axis=0, ddof=1) / math.sqrt(directions) if directions > 1 else np.full(len(vary), np.nan)
    stencil = tuple(s if s != "central" else ("one-sided" if one_sided else "central") for s in sides)
    summary = problem.summarise(sv, 0)
    return GradientEstimate(summary["value"], samples.mean(axis=0), se,
                            float(len(designs) * len(problem.points)), "spsa",
                            tuple(vary), stencil, summary["stderr"], settle_s=sv.settle_s,
                            capped=sv.capped[0], summary=summary, n_particles=sv.n_particles[0])


def settled_states(prep: Prepared, x):
    """Settled states of every member (S, H, …) of design ``x`` (pure; no checkpointing)."""
    def one(pos, a):
        return settle_member(prep, design_model(prep, x, a), pos, False)
    return jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None))(prep.pos, prep.angles)


def advance_states(prep: Prepared, x, states, blocks: int):
    """Advance member states (S, H, …) by ``blocks``; returns (states, MemberResult (S, H))."""
    def one(s, a):
        return measure_member(design_model(prep, x, a), s, blocks, False, prep.backend)
    return jax.vmap(jax.vmap(one, in_axes=(0, 0)), in_axes=(0, None))(states, prep.angles)


#: Tikhonov weight of :func:`transport_tangent`'s least squares (unitless, against ≈ the number
#: of contacts per coordinate): a sphere touching nothing stays where it is.
TRANSPORT_RIDGE = 1e-10


def transport_tangent(model, s):
    """∂pos/∂d (N, 3), m per mm of diameter: the position change that keeps every touching
    contact's overlap (pairs and walls, weighted by their slot weights, Model.occupancy) as the
    spheres grow with ``d``, in the least-squares sense (a settled bed has more contacts than
    coordinates), ridge-regularised by :data:`TRANSPORT_RIDGE`. A design-consistent start for
    a windowed tangent in d: resizing the spheres of a frozen state would instead change every
    overlap by Δd/2 per contact."""
    n = model.n
    i, j = s.pairs.idx[0], s.pairs.idx[1]
    valid = j < n
    ic, jc = jnp.minimum(i, n - 1), jnp.minimum(j, n - 1)
    w = model.occupancy if model.occupancy is not None else jnp.ones(n, s.pos.dtype)

    def overlaps(pos, r):
        pair = r[ic] + r[jc] - safe_norm(pos[ic] - pos[jc])
        wall = wall_geometry(model.cavity, pos, r)[0]
        return jnp.concatenate([pair, wall.ravel()])

    pos, r = s.pos, model.radius
    o = overlaps(pos, r)
    weight = jnp.concatenate([jnp.where(valid, w[ic] * w[jc], 0.0), jnp.repeat(w, 3)])
    weight = jnp.where(o > 0, weight, 0.0)
    a = jax.jacfwd(overlaps)(pos, r).reshape(o.shape[0], 3 * n)  # ∂o/∂pos
    b = jax.jvp(lambda rr: overlaps(pos, rr), (r,), (jnp.full_like(r, 0.5e-3),))[1]  # ∂o/∂d
    lhs = a.T @ (weight[:, None] * a) + TRANSPORT_RIDGE * jnp.eye(3 * n, dtype=pos.dtype)
    return jnp.linalg.solve(lhs, -(a.T @ (weight * b))).reshape(n, 3)


def window_objective(prep: Prepared, x, states, blocks: int, checkpoint: bool = True,
                     start: str = "frozen"):
    """Dissipation (S,) summed over holes over ``blocks`` blocks from the member ``states`` held
    fixed (``stop_gradient``): the short-horizon function the pathwise derivative is exact for.
    ``start="transported"``: the window starts from the state moved with the diameter
    (:func:`transport_tangent`, the positions' tangent; the primal is the same state)."""
    def one(s, a):
        s = jax.lax.stop_gradient(s)
        model = design_model(prep, x, a)
        if start == "transported":
            t = jax.lax.stop_gradient(transport_tangent(model, s))
            dd = x[0] - jax.lax.stop_gradient(x[0])  # 0, with the diameter's tangent
            s = eqx.tree_at(lambda st: st.pos, s, s.pos + t * dd)
        end = measure_member(model, s, blocks, checkpoint, prep.backend)[1].dissipated
        return end - s.ledger.dissipated
    tot = jax.vmap(jax.vmap(one, in_axes=(0, 0)), in_axes=(0, None))(states, prep.angles)
    return jnp.sum(tot, axis=1)


WINDOW_STARTS = ("frozen", "transported")


def _windowed(spec, x, vary, window_blocks=10, windows=4, prep=None, start="frozen"):
    if start not in WINDOW_STARTS:
        raise ValueError(f"start: expected one of {WINDOW_STARTS}, got {start!r}")
    x = jnp.asarray(x, float)
    prep = prep if prep is not None else prepare(spec, [_design_tuple(x)])
    idx = jnp.asarray([INDEX[v] for v in vary])
    span = prep.meas_blocks // windows
    if span < window_blocks:
        raise ValueError(f"window_blocks: {window_blocks} blocks × {windows} windows exceed the "
                         f"{prep.meas_blocks}-block measurement window")
    fprep = _forward_mode(prep)

    @eqx.filter_jit
    def window_grad(x, states):
        return jax.jacfwd(lambda xv: window_objective(fprep, x.at[idx].set(xv), states,
                                                      window_blocks, False, start))(x[idx])  # (S, k)

    # compiled ahead of their runs, so that every run counts once and no compilation is timed
    settled = eqx.filter_jit(settled_states).lower(prep, x).compile()
    t0 = time.perf_counter()
    states = jax.block_until_ready(settled(prep, x))
    t_primal = time.perf_counter() - t0
    grad_c = window_grad.lower(x, states).compile()
    advance = eqx.filter_jit(advance_states).lower(prep, x, states, span).compile()
    per_window = []
    t_tangent = 0.0
    for _ in range(windows):
        t0 = time.perf_counter()
        per_window.append(np.asarray(grad_c(x, states)))
        t1 = time.perf_counter()
        states, res = jax.block_until_ready(advance(prep, x, states, span))
        t_tangent += t1 - t0
        t_primal += time.perf_counter() - t1
        check_bad(res.bad, "windowed gradient")
    total = np.asarray(res.dissipated).sum(axis=1)  # the ledger accumulates since settling
    scale = prep.meas_blocks / window_blocks
    g_seed = per_cycle(prep, np.mean(per_window, axis=0) * scale)  # (S, k)
    # measured over windows·span blocks; rescaled to the full window
    value = float(per_cycle(prep, total.mean() * prep.meas_blocks / (windows * span)))
    n = g_seed.shape[0]
    se = g_seed.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(len(vary), np.nan)
    # the primal runs (the settle, then windows·span = the window's blocks up to rounding) are
    # one forward evaluation: the cost is the whole pass over them
    cost = (t_primal + t_tangent) / t_primal
    return GradientEstimate(value, g_seed.mean(axis=0), se, cost, "windowed", tuple(vary),
                            samples=np.asarray(g_seed), settle_s=prep.settle_s,
                            capped=_capped(prep, x))


def estimate_gradient(name: str, spec: DesignSpec, x, vary=("diameter",), **options) -> GradientEstimate:
    """Gradient of the ensemble-mean dissipation per cycle at design ``x = (d_mm, fill, e[, mu])``.

    Args:
        name: one of :data:`ESTIMATORS`.
        spec: operating point and ensemble.
        x: the design (physical units).
        vary: names of the variables to differentiate.
        options: estimator options — ``fd``: ``h_rel`` (step relative to the value, default
            :data:`DEFAULT_STEP_REL` = 0.05; one-sided at a bound); ``spsa``: ``c_rel`` (relative,
            0.05), ``directions``, ``seed``; ``windowed``: ``window_blocks``, ``windows``,
            ``start`` (``"frozen"``, or ``"transported"``: each window's tangent in d starts
            from the bed moved with the spheres, :func:`transport_tangent`);
            ``forward``/``reverse``: none. ``fd`` and ``spsa`` also take ``problem``: a
            :class:`gearpd_jax.design.goals.DesignProblem` (objective, operating points,
            aggregate, mass budget) whose per-seed values they difference (default: the
            dissipation at ``spec``'s point); the others differentiate that dissipation only.
            ``fd`` and ``spsa`` take ``client``: a ``distributed.Client`` on which each design
            and seed of the stencil runs as one task (:meth:`DesignProblem.stencil`; the same estimate).
    """
    if name not in ESTIMATORS:
        raise ValueError(f"estimator: unknown estimator {name!r}; expected one of {ESTIMATORS}")
    vary = tuple(vary)
    _check_vary(vary, x)
    if options.get("client") is not None and name not in ("fd", "spsa"):
        raise ValueError(f"client: the {name!r} estimator runs in this process; fd and spsa "
                         "evaluate their stencils on a cluster")
    options = {k: v for k, v in options.items() if not (k == "client" and v is None)}
    problem = options.get("problem")
    if problem is not None and name not in ("fd", "spsa"):
        if not problem.plain:
            raise ValueError(f"estimator: {name!r} differentiates the dissipation at one operating "
                             f"point; the objective {problem.objective!r} over "
                             f"{len(problem.points)} point(s) needs fd or spsa")
        options = {k: v for k, v in options.items() if k != "problem"}
    if name == "fd":
        return _fd(spec, x, vary, **options)
    if name == "spsa":
        return _spsa(spec, x, vary, **options)
    if name == "windowed":
        return _windowed(spec, x, vary, **options)
    return _autodiff(spec, x, vary, name, **options)
