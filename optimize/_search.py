"""The optax design search and the brute-force sweep it is compared with.

The search maximises the ensemble-mean dissipation per mesh cycle over the varied design variables
with Adam on ``-f`` in one of two coordinates (``transform``):

* ``box`` (default) — each varied variable scaled to ``z = (x - lo) / (hi - lo)`` in [0, 1]; Adam
  steps in ``z`` (``dx/dz = hi - lo``) and every iterate is projected (clipped) onto the box, so a
  bound or a corner is reached in a few steps (from mid-range in ``0.5 / learning_rate`` steps)
  and an iterate can sit exactly on it. The default because the optima measured so far lie on the
  bounds (d = 1 mm, ψ 0.9; docs/design.md "Done-criteria"): on the reduced 3-D case (b) the
  logistic search reached 0.61 of the grid best, the box search reached the corner region (see
  docs/design.md for the numbers), and on an analytic objective with a corner maximum the box
  search reaches the corner (1 mm, 0.95) exactly in 3 steps from (5 mm, 0.575) while the
  logistic one is at (1.36 mm, 0.916) after 12 (tests/test_optimize.py).
* ``logistic`` — unconstrained ``u`` with ``x = lo + (hi - lo) σ(u)`` (every iterate strictly
  inside), ``dx/du = (x - lo)(hi - x) / (hi - lo)`` by the chain rule; the derivative vanishes at
  the bounds, so a boundary optimum is approached ever more slowly. Smooth for interior optima.

The gradient comes from a selectable estimator (default: ensemble central finite differences with
common random packings, the estimator that stays unbiased at long horizons; at a bound its stencil
is one-sided, see :mod:`gearpd_jax.design.estimators`, and the log row's ``stencil`` says which).
Several starts spread over the bounds; the best iterate over all starts wins. A design already
evaluated (e.g. the box search staying on a corner, or another start arriving there) is not run
again: the estimate is reused (the model is deterministic for a given ensemble), logged with
``"cached": true`` and cost 0.

An iterate the model cannot evaluate ends its start, logged with its reason. An iterate whose
count is capped (ψ asks for more spheres of that size than the packing generator places in the
hole: the design path then runs the capped count, a different and looser design, and its
gradient sees neither the cap nor the objective's drop at each step down in count) is rejected:
logged with ``status = "capped: rejected, step halved"``, never the reported optimum, and the
search goes back half way from the last iterate that packs, and every later Adam step of that
start is halved once more per rejection (so it closes in on the largest design that packs
instead of stepping across the cap again). A start that is capped ends that start.

Convergence (per start): the largest step in the search coordinate (``u`` or ``z``, after the
projection) below ``tol_u`` for ``patience`` iterates in a row (a box iterate pinned on a bound by
its gradient moves 0), or every gradient component within ``z_stop`` standard errors of zero (the
estimate can no longer tell the direction) for ``patience`` iterates, or ``steps`` iterations.

The reported objective and standard error are those of the best iterate's ensemble (the
estimate's centre point, same seeds); only where the estimator has no standard error of its value
(autodiff, windowed) is the design evaluated once more (one more simulation-equivalent).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time

import jax.numpy as jnp
import numpy as np
import optax

from gearpd_jax.design.estimators import estimate_gradient
from gearpd_jax.design.goals import DesignProblem

# Private modules for now (the lead exports them; see the report): DesignSpec, BOUNDS,
# evaluate_design, estimate_gradient.
from gearpd_jax.design.objective import (
    BOUNDS,
    DesignSpec,
    design_arguments,
    evaluate_design,
    evaluate_to_target,
)

__all__ = ["DEFAULT_LEARNING_RATE", "TRANSFORMS", "SearchResult", "bruteforce", "search"]

TRANSFORMS = ("box", "logistic")
DEFAULT_LEARNING_RATE = {"box": 0.2, "logistic": 0.3}
SNAP = 1e-6  # box coordinate: a projected iterate this close to a bound is put on it


@dataclasses.dataclass
class SearchResult:
    """Best design (physical units), its objective (the problem's aggregate, in its unit) and
    standard error, the iterate log, the total cost in simulation-equivalents (one ensemble
    evaluation of one design at one operating point) and the number of iterations (all
    starts); ``summary``: the best design's per-operating-point values
    (:meth:`gearpd_jax.design.goals.DesignProblem.summarise`, None where the estimator has none)
    and ``n_particles`` its count per hole."""

    design: dict
    value: float
    stderr: float
    iterations: int
    cost: float
    converged: bool
    log: list
    spread: dict
    summary: dict | None = None
    n_particles: float = math.nan


def _phys(u, name, transform="logistic", bounds=None):
    lo, hi = (bounds or BOUNDS)[name]
    if transform == "box":
        return min(hi, max(lo, lo + (hi - lo) * min(1.0, max(0.0, u))))
    return lo + (hi - lo) / (1.0 + math.exp(-u))


def _unc(x, name, transform="logistic", bounds=None):
    lo, hi = (bounds or BOUNDS)[name]
    p = (x - lo) / (hi - lo)
    if transform == "box":
        return min(1.0, max(0.0, p))
    p = min(1.0 - 1e-9, max(1e-9, p))  # a start on a bound: just inside
    return math.log(p) - math.log1p(-p)


def _dxdu(x, name, transform="logistic", bounds=None):
    lo, hi = (bounds or BOUNDS)[name]
    if transform == "box":
        return hi - lo
    return (x - lo) * (hi - x) / (hi - lo)


def _starts(start: dict, vary, n_starts: int, bounds=None):
    """Start designs: the given one, then points spread over 20–80 % of each varied range."""
    out = [dict(start)]
    for k in range(1, n_starts):
        d = dict(start)
        frac = 0.2 + 0.6 * (k - 1) / max(1, n_starts - 2) if n_starts > 2 else 0.75
        for v in vary:
            lo, hi = (bounds or BOUNDS)[v]
            d[v] = lo + frac * (hi - lo)
        out.append(d)
    return out


def search(spec: DesignSpec, start: dict, vary=("diameter",), *, estimator="fd", steps=20,
           learning_rate=None, starts=1, tol_u=0.02, z_stop=1.0, patience=2, log_file=None,
           progress=True, estimator_options=None, transform="box",
           problem: DesignProblem | None = None, client=None) -> SearchResult:
    """Optimise ``problem`` (default: the dissipation per cycle at ``spec``'s point, maximised;
    a :class:`gearpd_jax.design.goals.DesignProblem` sets the objective, its sense, the
    operating points, the aggregate and the mass budget's fill bound). ``start``: ``{"diameter":
    mm, "fill", "restitution"[, "friction"]}``; ``vary``: names to optimise (others stay at
    ``start``); ``transform``: ``box`` or ``logistic`` (module docstring); ``learning_rate``:
    Adam's step in that coordinate (default :data:`DEFAULT_LEARNING_RATE`); ``client``: a
    ``distributed.Client`` (:mod:`gearpd_jax.cluster`) on which each iterate's stencil runs, one
    task per design and seed (``fd`` and ``spsa``; the same iterates as in this process)."""
    problem = problem if problem is not None else DesignProblem(spec)
    for v in vary:
        if v not in BOUNDS:
            raise ValueError(f"vary: unknown design variable {v!r}; expected {tuple(BOUNDS)}")
    missing = [v for v in vary if v not in start]
    if missing:
        raise ValueError(f"vary: {missing[0]!r} has no start value in start")
    # The fill's box bound is the mass budget's where the budget does not move with a varied
    # variable; otherwise every iterate is projected onto it (DesignProblem.project).
    bounds = dict(BOUNDS) if problem.budget_moves(vary) else problem.bounds(start)
    sense = problem.sense
    problem.check_design(start)
    if transform not in TRANSFORMS:
        raise ValueError(f"transform: expected one of {TRANSFORMS}, got {transform!r}")
    if learning_rate is None:
        learning_rate = DEFAULT_LEARNING_RATE[transform]
    if not (isinstance(learning_rate, (int, float)) and learning_rate > 0):
        raise ValueError(f"learning_rate: expected a positive number, got {learning_rate!r}")
    point = problem.spec.point  # {name: value} → the design point x (its order)
    opts = dict(estimator_options or {})
    on_cluster = {} if client is None else {"client": client}
    log, total_cost, iters = [], 0.0, 0
    best = None  # (value, design, estimate)
    memo: dict = {}
    fh = open(log_file, "a") if log_file else None  # noqa: SIM115
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps * starts, desc="optimize", unit="it", file=sys.stderr, leave=False)
    any_converged = False

    def emit(row):
        log.append(row)
        if fh:
            fh.write(json.dumps(row) + "\n")
            fh.flush()

    try:
        for k, s0 in enumerate(_starts(start, vary, starts, bounds)):
            u = jnp.asarray([_unc(s0[v], v, transform, bounds) for v in vary])
            opt = optax.adam(learning_rate)
            state = opt.init(u)
            calm = quiet = 0
            u_ok = None  # the last iterate whose count packs
            shrink = 1.0  # halved at each rejected (capped) iterate: the steps close in on the cap
            it = -1
            for it in range(steps):
                design = dict(s0)
                for i, v in enumerate(vary):
                    design[v] = _phys(float(u[i]), v, transform, bounds)
                try:
                    # the rim and the moving mass budget: the iterate is the feasible design
                    # nearest the Adam step's (in the box coordinate), u follows it
                    feasible = problem.project(design, vary, bounds)
                except ValueError as e:
                    emit({"start": k, "iteration": it, "design": design, "status": f"stopped: {e}"})
                    break
                if feasible != design:
                    design = feasible
                    u = jnp.asarray([_unc(design[v], v, transform, bounds) for v in vary])
                x = point(design)
                key = tuple(round(float(c), 12) for c in x)
                cached = key in memo
                t0 = time.perf_counter()
                if cached:
                    est = memo[key]
                else:
                    try:
                        est = estimate_gradient(estimator, problem.spec, x, vary, **opts,
                                                problem=problem, **on_cluster)
                    except ValueError as e:  # e.g. the packing generator cannot place the particles
                        emit({"start": k, "iteration": it, "design": design, "status": f"stopped: {e}"})
                        break
                    memo[key] = est
                    total_cost += est.cost
                iters += 1
                dxdu = np.asarray([_dxdu(design[v], v, transform, bounds) for v in vary])
                g_u = -sense * np.asarray(est.grad) * dxdu  # Adam minimises -sense·f
                row = {"start": k, "iteration": it, "design": design, "objective": est.value,
                       "gradient": dict(zip(vary, map(float, est.grad))),
                       "stderr": dict(zip(vary, map(float, est.stderr))),
                       "estimator": estimator, "cost": 0.0 if cached else est.cost,
                       "transform": transform, "wall_s": time.perf_counter() - t0,
                       "settle_s": float(getattr(est, "settle_s", float("nan")))}
                stencil = getattr(est, "stencil", ())
                if stencil:
                    row["stencil"] = dict(zip(vary, stencil))
                summary = getattr(est, "summary", None)
                if summary is not None and len(summary["points"]) > 1:
                    row["points"] = summary["points"]
                if cached:
                    row["cached"] = True
                if getattr(est, "capped", False):
                    # More spheres than the hole holds at this fill: not the design asked for.
                    # Back to half way from the last iterate that packs.
                    row["status"] = ("capped: rejected, step halved" if u_ok is not None else
                                     "stopped: the start asks for more spheres than the hole "
                                     "holds at its fill (capped)")
                    emit(row)
                    if bar is not None:
                        bar.update(1)
                    if u_ok is None:
                        break
                    moved = float(jnp.max(jnp.abs(u - u_ok))) / 2
                    u = u_ok + 0.5 * (u - u_ok)
                    shrink *= 0.5
                    calm = calm + 1 if moved < tol_u else 0
                    if calm >= patience:
                        any_converged = True
                        break
                    continue
                u_ok = u
                emit(row)
                if best is None or sense * est.value > sense * best[0]:
                    best = (est.value, design, est)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(d=f"{design.get('diameter', 0):.2f}", f=f"{est.value:.3g}")
                se = np.asarray(est.stderr)
                if np.all(np.isfinite(se)) and np.all(np.abs(est.grad) <= z_stop * se):
                    quiet += 1
                else:
                    quiet = 0
                updates, state = opt.update(jnp.asarray(g_u), state, u)
                new_u = optax.apply_updates(u, shrink * updates)
                if transform == "box":
                    # projection onto the box; within SNAP of a bound counts as on it (Adam's eps
                    # makes a step of exactly the distance to the bound fall short by ~1e-8)
                    new_u = jnp.clip(new_u, 0.0, 1.0)
                    new_u = jnp.where(new_u < SNAP, 0.0, jnp.where(new_u > 1.0 - SNAP, 1.0, new_u))
                moved = float(jnp.max(jnp.abs(new_u - u)))
                u = new_u
                calm = calm + 1 if moved < tol_u else 0
                if calm >= patience or quiet >= patience:
                    any_converged = True
                    break
            if bar is not None:
                bar.update(steps - 1 - it)
    finally:
        if fh:
            fh.close()
        if bar is not None:
            bar.close()
    if best is None:
        raise ValueError("start: no start design could be evaluated (see the iterate log)")
    tail = [r["design"] for r in log if "objective" in r][-3:]
    spread = {v: float(np.std([d[v] for d in tail])) for v in vary}
    best_value = float(best[0])
    best_se = float(getattr(best[2], "value_stderr", float("nan")))
    n_best = float(getattr(best[2], "n_particles", math.nan))
    if not math.isfinite(best_se):
        # Standard error of the objective at the best design: an ensemble evaluation (the
        # estimators without one differentiate the one-point dissipation only).
        entries, kw = design_arguments(point(best[1]))
        ev = evaluate_design(problem.spec, *entries, **kw)
        total_cost += 1.0
        best_value, best_se = ev.dissipated_per_cycle_J, ev.stderr_per_cycle_J
        n_best = float(ev.n_particles)
    return SearchResult(best[1], best_value, best_se, iters, total_cost, any_converged, log,
                        spread, getattr(best[2], "summary", None), n_best)


def tied_with(top: dict, rows: list, k: float = 2.0, *, sense: int = 1,
              key: str = "dissipated_per_cycle_J", se_key: str = "stderr_per_cycle_J") -> list[dict]:
    """The grid points not resolved from ``top``: their mean (``key``) within ``k`` combined
    standard errors (``se_key``) of its mean (``top`` itself included; a point without an
    s.e., e.g. of one seed, is listed: its distance cannot be judged); ``sense`` −1 for a
    minimised objective."""
    def se(r):
        v = r.get(se_key)
        return math.inf if v is None or not math.isfinite(v) else float(v)

    out = []
    for r in rows:
        gap = sense * (top[key] - r[key])
        if r is top or gap <= k * math.hypot(se(top), se(r)):
            out.append({key: r[key] for key in ("diameter_mm", "fill", "restitution")
                        if key in r})
    return out


def grid_row(point, *, spec, friction, multi, target_stderr, max_seeds,
             problem: DesignProblem | None = None, rolling_friction=None) -> dict:
    """One brute-force point ``(d, ψ, e)``: :func:`evaluate_design` (or, with ``target_stderr``,
    :func:`evaluate_to_target`) as a row of the curve; a design the packing generator cannot
    place is a row with its reason as ``status``. Every row has ``value`` and ``stderr`` (the
    objective); a ``problem`` other than the one-point dissipation is evaluated by its stencil
    of one design (rows then also hold ``points``, ``added_mass_g``), and a point over its
    mass budget is not run (``status`` says so)."""
    d, f, e = point
    row: dict = {"diameter_mm": d, "fill": f}
    if multi:
        row["restitution"] = e
    t0 = time.perf_counter()
    if problem is not None and not problem.plain:
        return _problem_row(row, problem, (d, f, e) + (() if friction is None else (friction,))
                            + (() if rolling_friction is None else (rolling_friction,)), t0)
    try:
        ev = (evaluate_design(spec, d, f, e, friction, **_rolling(rolling_friction))
              if target_stderr is None
              else evaluate_to_target(spec, d, f, e, friction, target_stderr=target_stderr,
                                      max_seeds=max_seeds, **_rolling(rolling_friction)))
    except ValueError as err:  # the packing generator cannot place the particles
        row.update({"dissipated_per_cycle_J": None, "stderr_per_cycle_J": None,
                    "n_particles": None, "status": str(err)})
    else:
        row.update({"dissipated_per_cycle_J": ev.dissipated_per_cycle_J,
                    "stderr_per_cycle_J": ev.stderr_per_cycle_J, "n_particles": ev.n_particles,
                    "status": "capped" if getattr(ev, "capped", False) else "ok",
                    "settle_s": ev.settle_s, "steady": ev.steady})
        if target_stderr is not None:
            row["seeds"] = len(ev.per_seed_J)
    row["value"], row["stderr"] = row["dissipated_per_cycle_J"], row["stderr_per_cycle_J"]
    if problem is not None:
        row["added_mass_g"] = (None if row["n_particles"] is None
                               else problem.added_mass_g(d, row["n_particles"]))
    row["wall_s"] = time.perf_counter() - t0
    return row


def _rolling(mu_r) -> dict:
    """The rolling-friction keyword of an evaluation, only where the design has one."""
    return {} if mu_r is None else {"rolling_friction": mu_r}


def _problem_row(row: dict, problem: DesignProblem, x: tuple, t0: float) -> dict:
    try:
        problem.check_design({"diameter": x[0], "fill": x[1]})
    except ValueError as err:
        row.update({"value": None, "stderr": None, "n_particles": None, "evaluated": False,
                    "status": "over the mass budget: " + str(err).split(": ", 1)[1]})
        row["wall_s"] = time.perf_counter() - t0
        return row
    try:
        sv = problem.stencil([x])
    except ValueError as err:
        row.update({"value": None, "stderr": None, "n_particles": None, "status": str(err)})
    else:
        summ = problem.summarise(sv, 0)
        row.update({"value": summ["value"], "stderr": summ["stderr"],
                    "n_particles": sv.n_particles[0], "points": summ["points"],
                    "added_mass_g": problem.added_mass_g(x[0], sv.n_particles[0]),
                    "status": "capped" if sv.capped[0] else "ok", "settle_s": sv.settle_s,
                    "steady": (None if any(s is None for s in sv.steady)
                               else all(bool(s) for s in sv.steady))})
    row["wall_s"] = time.perf_counter() - t0
    return row


def _grid_task(point, *, x64, **kw) -> dict:
    """A cluster worker's task: one brute-force point (:func:`grid_row`)."""
    from gearpd_jax.cluster import worker_setup

    worker_setup(x64)
    return grid_row(point, **kw)


def bruteforce(spec: DesignSpec, base: dict, diameters_mm, fills=None, progress=True, *,
               restitutions=None, target_stderr=None, max_seeds=32, client=None,
               problem: DesignProblem | None = None) -> dict:
    """Ensemble objective on the Cartesian grid diameters × fills × restitutions, each point
    evaluated like the search's (:func:`evaluate_design` with the same ``spec``: seeds, settle,
    duration; friction ``base.get("friction")``, rolling friction ``base.get("rolling_friction")``);
    one simulation-equivalent per point.

    ``fills`` / ``restitutions``: ``None`` keeps ``base["fill"]`` / ``base["restitution"]``
    fixed (then only the diameter is swept, the 1-D form). Always returns
    ``optimum_diameter_mm``, ``optimum_fill``, ``optimum_dissipated_per_cycle_J`` (the best
    point whose count packs; ``best_capped``: the best capped point where it is better),
    ``cost_simulation_equivalents`` (the number of points, infeasible ones included),
    ``tied_with_optimum`` (the points within 2 combined s.e. of the best, :func:`tied_with`) and
    ``curve`` (rows with diameter_mm, fill, dissipated_per_cycle_J, stderr_per_cycle_J,
    n_particles, status, settle_s, steady, wall_s). With a fill or restitution grid also ``optimum`` (diameter_mm, fill,
    restitution, dissipated_per_cycle_J, stderr_per_cycle_J of the best point) and ``grid`` (every
    point, rows as in ``curve`` plus restitution); ``curve`` is then the diameter slice of
    ``grid`` through the best point's fill and restitution. With ``target_stderr`` each point is
    :func:`evaluate_to_target` (more seeds until its relative s.e. is below it, at most
    ``max_seeds``; rows then also have ``seeds``). ``client``: a ``distributed.Client``
    (:mod:`gearpd_jax.cluster`) to evaluate the points on, one task each (same rows).

    ``problem``: a :class:`gearpd_jax.design.goals.DesignProblem` (objective, operating
    points, aggregate, mass budget); its value per row is ``value`` ± ``stderr``, the optimum is
    the best by its sense (``optimum_value``; ``optimum_dissipated_per_cycle_J`` only for the
    dissipation objective), points over its mass budget are rows that were not run (no cost),
    and each evaluated point costs one simulation-equivalent per operating point;
    ``target_stderr`` needs the one-point dissipation problem."""
    if problem is not None and problem.plain:
        spec = problem.spec
    elif problem is not None and target_stderr is not None:
        raise ValueError("target_stderr: growing the ensemble is supported for the dissipation "
                         "objective at one operating point")
    multi = fills is not None or restitutions is not None
    fills = [base["fill"]] if fills is None else list(fills)
    restitutions = [base["restitution"]] if restitutions is None else list(restitutions)
    pts = [(float(d), float(f), float(e)) for e in restitutions for f in fills for d in diameters_mm]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(pts), desc="bruteforce", unit="case", file=sys.stderr, leave=False)
    kw = dict(spec=spec, friction=base.get("friction"), multi=multi,
              target_stderr=target_stderr, max_seeds=max_seeds, problem=problem,
              rolling_friction=base.get("rolling_friction"))
    if client is None:
        done = ((i, grid_row(pt, **kw)) for i, pt in enumerate(pts))
    else:
        import jax

        from gearpd_jax.cluster import as_completed

        done = as_completed(client, _grid_task, pts, x64=bool(jax.config.read("jax_enable_x64")),
                            **kw)
    by_point: dict = {}
    for i, row in done:
        by_point[i] = row
        if bar is not None:
            bar.update(1)
            bar.set_postfix(d=f"{pts[i][0]:.2f}", fill=f"{pts[i][1]:.2f}", e=f"{pts[i][2]:.2f}")
    if bar is not None:
        bar.close()
    rows = [by_point[i] for i in range(len(pts))]
    feasible = [r for r in rows if r["value"] is not None]
    if not feasible:
        raise ValueError("grid: no feasible case in the brute-force grid")
    sense = 1 if problem is None else problem.sense
    # A capped point ran fewer spheres than its fill asks for (a different, looser design): as
    # the search rejects such iterates, the grid's optimum is the best point that packs, and
    # the best capped point, where it would have won, is reported beside it.
    packs = [r for r in feasible if r.get("status") != "capped"] or feasible
    top = max(packs, key=lambda r: sense * r["value"])
    top_all = max(feasible, key=lambda r: sense * r["value"])
    n_points = 1 if problem is None else len(problem.points)
    cost = float(n_points * sum(1 for r in rows if r.get("evaluated", True)))
    out = {"optimum_diameter_mm": top["diameter_mm"], "optimum_fill": top["fill"],
           "optimum_value": top["value"], "cost_simulation_equivalents": cost, "curve": rows,
           "tied_with_optimum": tied_with(top, packs, sense=sense, key="value",
                                          se_key="stderr")}
    if top_all is not top:
        out["best_capped"] = {k: top_all[k] for k in ("diameter_mm", "fill", "restitution", "value",
                                                      "stderr", "n_particles") if k in top_all}
    if problem is None or problem.objective == "dissipation":
        out["optimum_dissipated_per_cycle_J"] = top["value"]
    if multi:
        out["curve"] = [r for r in rows
                        if r["fill"] == top["fill"] and r["restitution"] == top["restitution"]]
        keys = ("diameter_mm", "fill", "restitution", "value", "stderr", "dissipated_per_cycle_J",
                "stderr_per_cycle_J", "points", "added_mass_g")
        out["optimum"] = {k: top[k] for k in keys if k in top}
        out["grid"] = rows
    return out
