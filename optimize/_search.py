"""The optax design search and the brute-force sweep it is compared with (issue 4).

The search maximises the ensemble-mean dissipation per mesh cycle over the varied design variables
in unconstrained coordinates ``u`` (``x = lo + (hi - lo) σ(u)``, so every iterate is feasible):
Adam on ``-f`` with the gradient from a selectable estimator (default: ensemble central finite
differences with common random packings, the estimator that stays unbiased at long horizons),
``dx/du = (x - lo)(hi - x) / (hi - lo)`` by the chain rule. Several starts spread over the bounds;
the best final iterate wins.

An iterate the model cannot evaluate (the packing generator cannot place that many particles,
or a finite-difference stencil would leave the bounds) ends its start, logged with its reason.

Convergence (per start): the largest step in ``u`` below ``tol_u`` for ``patience`` iterates in a
row, or every gradient component within ``z_stop`` standard errors of zero (the estimate can no
longer tell the direction) for ``patience`` iterates, or ``steps`` iterations.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import jax.numpy as jnp
import numpy as np
import optax

# Private modules for now (the lead exports them; see the report): DesignSpec, BOUNDS,
# evaluate_design, estimate_gradient.
from gearpd_jax._design import BOUNDS, DesignSpec, evaluate_design
from gearpd_jax._estimators import estimate_gradient

__all__ = ["SearchResult", "bruteforce", "search"]


@dataclasses.dataclass
class SearchResult:
    """Best design (physical units), its objective and standard error, the iterate log, the
    total cost in simulation-equivalents and the number of iterations (all starts)."""

    design: dict
    value: float
    stderr: float
    iterations: int
    cost: float
    converged: bool
    log: list
    spread: dict


def _phys(u, name):
    lo, hi = BOUNDS[name]
    return lo + (hi - lo) / (1.0 + math.exp(-u))


def _unc(x, name):
    lo, hi = BOUNDS[name]
    p = (x - lo) / (hi - lo)
    return math.log(p) - math.log1p(-p)


def _starts(start: dict, vary, n_starts: int):
    """Start designs: the given one, then points spread over 20–80 % of each varied range."""
    out = [dict(start)]
    for k in range(1, n_starts):
        d = dict(start)
        frac = 0.2 + 0.6 * (k - 1) / max(1, n_starts - 2) if n_starts > 2 else 0.75
        for v in vary:
            lo, hi = BOUNDS[v]
            d[v] = lo + frac * (hi - lo)
        out.append(d)
    return out


def search(spec: DesignSpec, start: dict, vary=("diameter",), *, estimator="fd", steps=20,
           learning_rate=0.3, starts=1, tol_u=0.02, z_stop=1.0, patience=2, log_file=None,
           progress=True, estimator_options=None) -> SearchResult:
    """Maximise dissipation per cycle. ``start``: ``{"diameter": mm, "fill", "restitution"[,
    "friction"]}``; ``vary``: names to optimise (others stay at ``start``)."""
    for v in vary:
        if v not in BOUNDS:
            raise ValueError(f"vary: unknown design variable {v!r}; expected {tuple(BOUNDS)}")
    names = [n for n in ("diameter", "fill", "restitution", "friction") if n in start]
    opts = dict(estimator_options or {})
    log, total_cost, iters = [], 0.0, 0
    best = None
    fh = open(log_file, "a") if log_file else None  # noqa: SIM115
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps * starts, desc="optimize", unit="it", file=sys.stderr, leave=False)
    any_converged = False
    try:
        for k, s0 in enumerate(_starts(start, vary, starts)):
            u = jnp.asarray([_unc(s0[v], v) for v in vary])
            opt = optax.adam(learning_rate)
            state = opt.init(u)
            calm = quiet = 0
            hist = []
            for it in range(steps):
                design = dict(s0)
                for i, v in enumerate(vary):
                    design[v] = _phys(float(u[i]), v)
                x = tuple(design[n] for n in names)
                try:
                    est = estimate_gradient(estimator, spec, x, vary, **opts)
                except ValueError as e:  # e.g. the packing generator cannot place the particles
                    row = {"start": k, "iteration": it, "design": design, "status": f"stopped: {e}"}
                    log.append(row)
                    if fh:
                        fh.write(json.dumps(row) + "\n")
                        fh.flush()
                    break
                total_cost += est.cost
                iters += 1
                dxdu = np.asarray([(design[v] - BOUNDS[v][0]) * (BOUNDS[v][1] - design[v])
                                   / (BOUNDS[v][1] - BOUNDS[v][0]) for v in vary])
                g_u = -np.asarray(est.grad) * dxdu  # minimise -f
                row = {"start": k, "iteration": it, "design": design, "objective": est.value,
                       "gradient": dict(zip(vary, map(float, est.grad))),
                       "stderr": dict(zip(vary, map(float, est.stderr))),
                       "estimator": estimator, "cost": est.cost}
                log.append(row)
                hist.append((est.value, design))
                if fh:
                    fh.write(json.dumps(row) + "\n")
                    fh.flush()
                if best is None or est.value > best[0]:
                    best = (est.value, design)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(d=f"{design.get('diameter', 0):.2f}", f=f"{est.value:.3g}")
                se = np.asarray(est.stderr)
                if np.all(np.isfinite(se)) and np.all(np.abs(est.grad) <= z_stop * se):
                    quiet += 1
                else:
                    quiet = 0
                updates, state = opt.update(jnp.asarray(g_u), state, u)
                u = optax.apply_updates(u, updates)
                calm = calm + 1 if float(jnp.max(jnp.abs(updates))) < tol_u else 0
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
    # Standard error of the objective at the best design: a fresh ensemble evaluation.
    ev = evaluate_design(spec, *[best[1][n] for n in names])
    total_cost += 1.0
    return SearchResult(best[1], ev.dissipated_per_cycle_J, ev.stderr_per_cycle_J, iters, total_cost,
                        any_converged, log, spread)


def bruteforce(spec: DesignSpec, base: dict, diameters_mm, fills=None, progress=True, *,
               restitutions=None) -> dict:
    """Ensemble objective on the Cartesian grid diameters × fills × restitutions, each point
    evaluated like the search's (:func:`evaluate_design` with the same ``spec``: seeds, settle,
    duration; friction ``base.get("friction")``); one simulation-equivalent per point.

    ``fills`` / ``restitutions``: ``None`` keeps ``base["fill"]`` / ``base["restitution"]``
    fixed (then only the diameter is swept, the 1-D form). Always returns
    ``optimum_diameter_mm``, ``optimum_fill``, ``optimum_dissipated_per_cycle_J``,
    ``cost_simulation_equivalents`` (the number of points, infeasible ones included) and
    ``curve`` (rows with diameter_mm, fill, dissipated_per_cycle_J, stderr_per_cycle_J,
    n_particles, status). With a fill or restitution grid also ``optimum`` (diameter_mm, fill,
    restitution, dissipated_per_cycle_J, stderr_per_cycle_J of the best point) and ``grid`` (every
    point, rows as in ``curve`` plus restitution); ``curve`` is then the diameter slice of
    ``grid`` through the best point's fill and restitution."""
    multi = fills is not None or restitutions is not None
    fills = [base["fill"]] if fills is None else list(fills)
    restitutions = [base["restitution"]] if restitutions is None else list(restitutions)
    pts = [(float(d), float(f), float(e)) for e in restitutions for f in fills for d in diameters_mm]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(pts), desc="bruteforce", unit="case", file=sys.stderr, leave=False)
    rows = []
    for d, f, e in pts:
        row = {"diameter_mm": d, "fill": f}
        if multi:
            row["restitution"] = e
        try:
            ev = evaluate_design(spec, d, f, e, base.get("friction"))
        except ValueError as err:  # the packing generator cannot place the particles
            row.update({"dissipated_per_cycle_J": None, "stderr_per_cycle_J": None,
                        "n_particles": None, "status": str(err)})
        else:
            row.update({"dissipated_per_cycle_J": ev.dissipated_per_cycle_J,
                        "stderr_per_cycle_J": ev.stderr_per_cycle_J, "n_particles": ev.n_particles,
                        "status": "capped" if getattr(ev, "capped", False) else "ok"})
        rows.append(row)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(d=f"{d:.2f}", fill=f"{f:.2f}", e=f"{e:.2f}")
    if bar is not None:
        bar.close()
    feasible = [r for r in rows if r["dissipated_per_cycle_J"] is not None]
    if not feasible:
        raise ValueError("grid: no feasible case in the brute-force grid")
    top = max(feasible, key=lambda r: r["dissipated_per_cycle_J"])
    out = {"optimum_diameter_mm": top["diameter_mm"], "optimum_fill": top["fill"],
           "optimum_dissipated_per_cycle_J": top["dissipated_per_cycle_J"],
           "cost_simulation_equivalents": float(len(pts)), "curve": rows}
    if multi:
        out["curve"] = [r for r in rows
                        if r["fill"] == top["fill"] and r["restitution"] == top["restitution"]]
        out["optimum"] = {k: top[k] for k in ("diameter_mm", "fill", "restitution",
                                              "dissipated_per_cycle_J", "stderr_per_cycle_J")}
        out["grid"] = rows
    return out
