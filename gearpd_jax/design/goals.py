"""What a design search optimises: an objective, over operating points, under a mass budget.

A :class:`DesignProblem` is a :class:`~gearpd_jax.design.objective.DesignSpec` (the ensemble,
settle, window, hole, model) plus

* ``objective`` (:data:`OBJECTIVES`), per seed of the ensemble:

  - ``dissipation`` — energy dissipated in the particles per mesh cycle, J (maximised);
  - ``damping-effect`` — De = 1 − ∫a_p² dt / ∫a_e² dt (Eq. 17): the hole on the equivalent
    carrier (Eq. 2, two-way coupled; ``carrier`` is switched on), a_p the hole's absolute
    tangential acceleration with the particles, a_e without them over the same window with the
    same scheme and excitation (the empty run is computed once per operating point, dt and
    window and reused by every design), averaged over the holes; dimensionless, maximised;
  - ``carrier-rms`` — the carrier's rms acceleration √(∫a_p² dt / T) over the window T, m/s²
    (minimised);
  - ``specific-dissipation`` — ``dissipation`` per gram of particles over all holes,
    J per mesh cycle per g (maximised).

  The carrier's natural period is 0.1–0.2 s and its damping ratio ~1e-3 (Eqs. 9–12): started
  at rest it would ring for tens of seconds, so both runs start on the empty carrier's periodic
  orbit (``carrier_start = "periodic"``, :func:`gearpd_jax.dem.carrier.periodic_start`) and De
  compares them over the same window; the particle-loaded carrier still drifts slowly from that
  orbit, so De ranks designs at equal settle and window, and its stationarity is checked.

* ``points`` — operating points ``(rpm, load_class)``; several points are one compiled batch
  (:func:`gearpd_jax.design.batch.evaluate_speeds`: one program for points × seeds × holes, with
  the shared time step, cadence, table grid and settle of :func:`~gearpd_jax.design.batch.speed_settings`).
  One point with the ``dissipation`` objective runs the one-point path
  (:func:`~gearpd_jax.design.objective.run_stencil`), bitwise the figures of earlier studies.

* ``aggregate`` over the points — ``mean``: the per-seed mean over the points (the packings are
  common to every point, so the standard error is over the seeds of that mean); ``pooled``: the
  objective over the points' windows taken together, per seed — for ``damping-effect``
  ``1 − Σ_q ∫a_p² dt / Σ_q ∫a_e² dt`` (each point weighted by how much its carrier vibrates
  without particles: a ratio De of a point whose empty carrier barely moves, e.g. 0.018 m/s² rms
  at 800 rpm under the ``xiao2016`` preset against 0.9 and 1.6 m/s² at 400 and 1 200 rpm, does
  not swamp the others as it does in the mean), for ``carrier-rms`` the rms over all windows, for
  the dissipation objectives the mean; ``worst``: the
  point whose ensemble mean is worst at the stencil's centre design (lowest for a maximised
  objective, highest for a minimised one), and its per-seed values: the value of ``min`` (or
  ``max``) and a subgradient of it (the active point's gradient; where two points are within
  their noise the active one can alternate from iterate to iterate).

* ``max_added_mass_g`` — the particle mass over all holes at most M grams. On the bulk-fraction
  count rule the mass is ``holes · ψ · φ_bed · V_hole · ρ``, independent of d (and of a two-size
  bed's sizes), so the budget is an upper bound on the filling rate
  (:meth:`DesignProblem.fill_bounds`) — a projection: the search's box and every
  finite-difference stencil stay inside it. When the density or the hole is varied the bound
  moves with them, and each iterate is projected onto the budget instead
  (:meth:`DesignProblem.project`). A capped count (more spheres than pack) weighs less than the
  bound; the reported ``added_mass_g`` is that of the count run.

* ``min_rim_mm`` — when the hole is a design variable, the gear material it must leave to the
  bore, the root circle and the next hole (:meth:`DesignProblem.ligaments`); every iterate is
  projected onto these linear constraints (:meth:`DesignProblem.project`).

Values per seed go to the finite-difference estimators (``fd``, ``spsa``) through
:meth:`DesignProblem.stencil`; the autodiff and windowed estimators differentiate the
dissipation of one point only.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from gearpd_jax.design.objective import (
    BOUNDS,
    CONFIG_FIELD,
    HOLE_VARIABLES,
    RERUN_EXTRA_CAPACITY,
    DesignSpec,
    design_arguments,
    design_counts,
    per_cycle,
    rerun_cadence,
    run_stencil,
    stderr_of_mean,
    window_stationarity,
)


class Objective(NamedTuple):
    """``sense`` +1 (maximised) or −1 (minimised), ``unit``, ``carrier``: needs the carrier."""

    name: str
    sense: int
    unit: str
    carrier: bool


OBJECTIVES = {o.name: o for o in (
    Objective("dissipation", +1, "J per mesh cycle", False),
    Objective("damping-effect", +1, "1 (De, Eq. 17)", True),
    Objective("carrier-rms", -1, "m/s^2", True),
    Objective("specific-dissipation", +1, "J per mesh cycle per g", False),
)}
AGGREGATES = ("mean", "worst", "pooled")


def _both(a: bool | None, b: bool | None) -> bool | None:
    """Two stationarity verdicts together: False if either failed, None if either is untested."""
    if a is False or b is False:
        return False
    return None if a is None or b is None else True


class StencilValues(NamedTuple):
    """Per-seed objective values of a stencil of designs.

    ``per_point`` (Q, P, S) in the objective's unit for every operating point, design, seed;
    ``samples`` (P, S) what the estimators difference (the aggregate: the mean over points, or
    the active point's values); ``active`` the index of the worst point at the centre (``None``
    for the mean); ``settle_s`` the settle the stencil ran, s; ``capped`` per design;
    ``n_particles`` per design (after the cap); ``steady`` the centre's window stationarity per
    point (True/False/None; for a carrier objective the dissipation's and the carrier's
    ∫a² dt's together)."""

    per_point: np.ndarray
    samples: np.ndarray
    active: int | None
    settle_s: float
    capped: tuple
    n_particles: tuple
    steady: tuple


@dataclasses.dataclass(frozen=True)
class DesignProblem:
    """A design objective over operating points under a mass budget (module docstring).

    Attributes:
        spec: the ensemble, settle, window, hole and model (its ``rpm`` / ``load_class`` are the
            single operating point when ``points`` is empty).
        objective: one of :data:`OBJECTIVES`.
        points: operating points ``((rpm, load_class), …)``; empty: ``spec``'s one point.
        aggregate: ``mean``, ``worst`` or ``pooled`` (:data:`AGGREGATES`).
        max_added_mass_g: particle mass budget over all holes, g (``None``: none).
        min_rim_mm: the least gear material a hole design leaves to the bore, the root circle
            and the next hole, mm (``None``: one module of the gear, 4.5 mm on the paper's,
            whose 15 mm holes at 30 mm leave 12.5, 10.9 and 8.0 mm); checked when the hole is
            a design variable (:meth:`project`).
    """

    spec: DesignSpec
    objective: str = "dissipation"
    points: tuple = ()
    aggregate: str = "mean"
    max_added_mass_g: float | None = None
    min_rim_mm: float | None = None

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective: unknown objective {self.objective!r}; expected one of "
                             f"{tuple(OBJECTIVES)}")
        if self.aggregate not in AGGREGATES:
            raise ValueError(f"aggregate: expected one of {AGGREGATES}, got {self.aggregate!r}")
        pts = tuple((float(r), int(lc)) for r, lc in self.points) if self.points else (
            (float(self.spec.rpm), int(self.spec.load_class)),)
        for rpm, lc in pts:
            if not (math.isfinite(rpm) and rpm > 0):
                raise ValueError(f"rpm: speeds must be positive, got {rpm}")
            if not 1 <= lc <= 7:
                raise ValueError(f"load_class: expected 1–7 (the paper's Table 3), got {lc}")
        if len(set(pts)) != len(pts):
            raise ValueError(f"rpm: an operating point is given twice in {pts}")
        object.__setattr__(self, "points", pts)
        spec = self.spec
        if OBJECTIVES[self.objective].carrier and not spec.config.get("carrier", False):
            spec = dataclasses.replace(spec, config={**spec.config, "carrier": True})
        if pts[0] != (spec.rpm, spec.load_class):
            spec = dataclasses.replace(spec, rpm=pts[0][0], load_class=pts[0][1])
        object.__setattr__(self, "spec", spec)
        r = self.min_rim_mm
        if r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r >= 0):
            raise ValueError(f"min_rim_mm: expected a non-negative rim in mm, got {r!r}")
        m = self.max_added_mass_g
        if m is not None:
            if not (isinstance(m, (int, float)) and math.isfinite(m) and m > 0):
                raise ValueError(f"max_added_mass_g: expected a positive mass in g, got {m!r}")
            lo = BOUNDS["fill"][0]
            if self.fill_bounds()[1] < lo:
                raise ValueError(
                    f"max_added_mass_g: {m:g} g is below the lightest bed the bounds allow "
                    f"({self.mass_at_fill(lo):.4g} g at the lowest filling rate {lo}); no design "
                    "satisfies it")

    @property
    def sense(self) -> int:
        return OBJECTIVES[self.objective].sense

    @property
    def plain(self) -> bool:
        """The one-point dissipation problem (the path of earlier studies)."""
        return self.objective == "dissipation" and len(self.points) == 1

    # -- mass and geometry ---------------------------------------------------------------------

    def _config(self, design=None):
        """The SimulationConfig of ``design`` (a point ``x``, a ``{name: value}`` dict or a
        diameter in mm; None: the spec's configuration at 3 mm)."""
        if design is None or isinstance(design, (int, float)):
            return self.spec.base_config(3.0 if design is None else float(design), 0.6, 0.7)
        x = self.spec.point(design) if isinstance(design, dict) else tuple(design)
        return self.spec.base_config(*x)

    def _hole(self, design=None):
        cfg = self._config(design)
        return (cfg.hole_diameter_mm * 0.5e-3, cfg.hole_depth_mm * 1e-3, cfg.count_fraction,
                cfg.density)

    def mass_at_fill(self, fill: float, design=None) -> float:
        """Particle mass over all holes at filling rate ``fill`` (uncapped bulk count), g, in
        the hole and of the density of ``design`` (default: the configuration's)."""
        r, depth, frac, rho = self._hole(design)
        return 1e3 * self.spec.holes * fill * frac * math.pi * r * r * depth * rho

    def added_mass_g(self, design, n_particles: float) -> float:
        """Mass of ``n_particles`` spheres of ``design`` (a diameter in mm, a point ``x`` or a
        ``{name: value}`` dict; its density where it has one; a two-size bed: n₂ = X n spheres
        of the second diameter) in every hole, g."""
        cfg = self._config(design)
        v1 = math.pi * (cfg.diameter_mm * 1e-3) ** 3 / 6
        vol = n_particles * v1
        if cfg.mixed:
            v2 = math.pi * (cfg.second_diameter_mm * 1e-3) ** 3 / 6
            vol = n_particles * ((1.0 - cfg.mix) * v1 + cfg.mix * v2)
        return 1e3 * self.spec.holes * vol * cfg.density

    def fill_bounds(self, design=None) -> tuple[float, float]:
        """The filling rate's bounds under the mass budget at ``design``'s hole and density
        (the design bound otherwise)."""
        lo, hi = BOUNDS["fill"]
        if self.max_added_mass_g is None:
            return lo, hi
        return lo, min(hi, self.max_added_mass_g / self.mass_at_fill(1.0, design))

    def bounds(self, design=None) -> dict:
        """:data:`~gearpd_jax.design.objective.BOUNDS` with the fill bound of the budget at
        ``design`` (default: the configuration's hole and density)."""
        return {**BOUNDS, "fill": self.fill_bounds(design)}

    def check_design(self, design: dict, flag: str = "fill") -> None:
        """``ValueError`` naming ``flag`` when ``design['fill']`` exceeds the mass budget, or
        naming the hole's variable when a hole ``design`` leaves less than the minimum rim
        (:meth:`ligaments`)."""
        hi = self.fill_bounds(design)[1]
        if self.max_added_mass_g is not None and design["fill"] > hi * (1 + 1e-12):
            raise ValueError(
                f"{flag}: {design['fill']:g} puts {self.mass_at_fill(design['fill'], design):.4g} g of "
                f"particles in the {self.spec.holes} hole(s), over the budget "
                f"--max-added-mass-g {self.max_added_mass_g:g} (the largest fill within it: "
                f"{hi:.4g})")
        if any(v in design for v in HOLE_VARIABLES):
            lig = self.ligaments(design)
            if lig.pop("face") < -1e-9:
                raise ValueError(f"hole_depth: {self._config(design).hole_depth_mm:g} mm is "
                                 f"deeper than the gear's face width "
                                 f"({1e3 * float(self.gear.face_width):g} mm)")
            short = {k: v for k, v in lig.items() if v < self.rim_mm * (1 - 1e-9)}
            if short:
                # no hole at all leaves the rim: say so (naming min_rim_mm)
                self.project(design, [v for v in HOLE_VARIABLES if v in design])
                name = "hole_diameter"
                raise ValueError(
                    f"{name}: the hole (diameter {self._config(design).hole_diameter_mm:g} mm, "
                    f"depth {self._config(design).hole_depth_mm:g} mm, pitch radius "
                    f"{self._config(design).hole_radius_mm:g} mm) leaves "
                    + ", ".join(f"{v:.3g} mm to the {k}" for k, v in short.items())
                    + f", less than the minimum rim {self.rim_mm:g} mm (min_rim_mm); a "
                    "smaller hole or another pitch radius leaves it")

    @property
    def gear(self):
        """The gear of the spec's preset with its ``gear_holes`` holes
        (:class:`gearpd_jax.gear.geometry.GearPair`; the hole's size is the design's)."""
        cfg = self._config()
        return _gear(cfg.gear_preset, cfg.gear_holes)

    @property
    def rim_mm(self) -> float:
        """The least material a hole leaves to the bore, the root circle and the next hole, mm
        (``min_rim_mm``; default one module of the gear)."""
        return (float(self.min_rim_mm) if self.min_rim_mm is not None
                else 1e3 * float(self.gear.module))

    def ligaments(self, design=None) -> dict[str, float]:
        """The gear's material around the hole of ``design``, mm: ``bore``, ``root``,
        ``neighbour`` (:meth:`gearpd_jax.gear.geometry.GearPair.hole_ligaments`, the gear's
        ``n_holes``) and ``face``: the face width less the hole's depth (≥ 0: a hole may go
        through the gear)."""
        cfg = self._config(design)
        lig = self.gear.hole_ligaments(cfg.hole_diameter_mm * 1e-3, cfg.hole_radius_mm * 1e-3)
        out = {k: 1e3 * v for k, v in lig.items()}
        out["face"] = 1e3 * float(self.gear.face_width) - cfg.hole_depth_mm
        return out

    def project(self, design: dict, vary, bounds: dict | None = None) -> dict:
        """The design the search evaluates for ``design`` (its varied variables ``vary`` moved,
        the others kept): within ``bounds`` (default :data:`BOUNDS`),

        * the hole's rim constraints (:meth:`ligaments` ≥ :attr:`rim_mm`; linear in the hole
          diameter and pitch radius): the nearest feasible point in the search's box
          coordinate (each variable scaled to its range), by Dykstra's alternating
          projections, and the depth at most the face width;
        * the mass budget: when it depends on a varied variable other than the fill (density,
          hole size), the first varied of fill, density, hole depth, hole diameter is lowered
          until the bed weighs the budget (the fill's own bound is a box bound,
          :meth:`fill_bounds`).

        ``ValueError`` naming ``min_rim_mm`` or ``max_added_mass_g`` when no design satisfies
        them."""
        b = bounds or BOUNDS
        out = dict(design)
        hv = [v for v in ("hole_diameter", "pitch_radius") if v in vary]
        if hv:
            out = self._project_rim(out, hv, b)
        if "hole_depth" in vary:
            face = 1e3 * float(self.gear.face_width)
            out["hole_depth"] = min(out["hole_depth"], face)
        if self.budget_moves(vary):
            out = self._project_mass(out, vary, b)
        return out

    def budget_moves(self, vary) -> bool:
        """Whether the mass budget's fill bound moves with a varied variable (density, the
        hole's size): then :meth:`project` holds each iterate to the budget, not a box bound."""
        return self.max_added_mass_g is not None and any(v in vary for v in _MASS_VARIABLES[1:])

    def _project_rim(self, design: dict, hv, b) -> dict:
        cfg = self._config(design)
        g, rim = self.gear, self.rim_mm
        bore, rf = 1e3 * float(g.bore_radius), 1e3 * float(g.root_radii()[1])
        s = math.sin(math.pi / g.n_holes) if g.n_holes > 1 else 0.0
        # rows a_D·D + a_R·R_p ≤ c (mm): bore, root, neighbour
        rows = [(0.5, -1.0, -bore - rim), (0.5, 1.0, rf - rim)]
        if g.n_holes > 1:
            rows.append((1.0, -2.0 * s, -rim))
        val = {"hole_diameter": cfg.hole_diameter_mm, "pitch_radius": cfg.hole_radius_mm}
        lo = np.array([b[v][0] for v in hv])
        w = np.array([b[v][1] - b[v][0] for v in hv])
        half = []  # half-spaces a·z ≤ c in the box coordinate of the varied variables
        for a_d, a_r, c in rows:
            coef = {"hole_diameter": a_d, "pitch_radius": a_r}
            c_z = c - sum(coef[v] * val[v] for v in coef if v not in hv)
            a = np.array([coef[v] for v in hv])
            c_z -= float(a @ lo)
            half.append((a * w, c_z))
        z = np.clip((np.array([val[v] for v in hv]) - lo) / w, 0.0, 1.0)
        inc = [np.zeros_like(z) for _ in range(len(half) + 1)]
        for _ in range(2000):
            z_old = z.copy()
            for i in range(len(half) + 1):
                y = z + inc[i]
                if i < len(half):
                    a, c = half[i]
                    viol = float(a @ y) - c
                    new = y - max(0.0, viol) / float(a @ a) * a if a @ a > 0 else y
                else:
                    new = np.clip(y, 0.0, 1.0)
                inc[i] = y - new
                z = new
            if np.max(np.abs(z - z_old)) < 1e-13:
                break
        if any(float(a @ z) - c > 1e-9 for a, c in half):
            raise ValueError(
                f"min_rim_mm: no hole within the bounds of {', '.join(hv)} leaves {rim:g} mm to "
                f"the bore, the root circle and the next hole (pitch radius "
                f"{cfg.hole_radius_mm:g} mm, diameter {cfg.hole_diameter_mm:g} mm)")
        out = dict(design)
        for v, zv, l0, wv in zip(hv, z, lo, w):
            out[v] = float(min(b[v][1], max(b[v][0], l0 + wv * zv)))
        return out

    def _project_mass(self, design: dict, vary, b) -> dict:
        out = dict(design)
        budget = float(self.max_added_mass_g)  # type: ignore[arg-type]
        for v in _MASS_VARIABLES:
            mass = self.mass_at_fill(out["fill"], out)
            if mass <= budget * (1 + 1e-12):
                return out
            if v not in vary:
                continue
            cur = out[v] if v in out else getattr(self._config(out), CONFIG_FIELD[v])
            ratio = budget / mass
            new = cur * (math.sqrt(ratio) if v == "hole_diameter" else ratio)
            out[v] = max(b[v][0], new)
        if self.mass_at_fill(out["fill"], out) > budget * (1 + 1e-9):
            raise ValueError(
                f"max_added_mass_g: no design within the bounds of {', '.join(vary)} keeps the "
                f"bed under {budget:g} g ({self.mass_at_fill(out['fill'], out):.4g} g at "
                f"{out})")
        return out

    # -- evaluation ---------------------------------------------------------------------------

    def _values(self, dissipation_per_cycle, a2, window_s, a2_empty, mass_g):
        """Per-seed objective values from the per-seed dissipation per cycle (J), the carrier's
        ∫a² dt ((m/s²)²·s), the window (s), the empty carrier's ∫a² dt and the mass (g)."""
        if self.objective == "dissipation":
            return np.asarray(dissipation_per_cycle, float)
        if self.objective == "specific-dissipation":
            return np.asarray(dissipation_per_cycle, float) / mass_g
        if self.objective == "carrier-rms":
            return np.sqrt(np.asarray(a2, float) / window_s)
        if not a2_empty > 0:
            raise FloatingPointError("damping-effect: the carrier without particles did not move "
                                     "over the window (∫a_e² dt = 0); De is undefined")
        return 1.0 - np.asarray(a2, float) / a2_empty

    def stencil(self, designs, client=None) -> StencilValues:
        """Per-seed objective values of ``designs`` ``[(d_mm, fill, e[, mu]), …]`` (the first is
        the centre) at every operating point, common packings (one slot set).

        ``client``: a ``distributed.Client`` (:mod:`gearpd_jax.cluster`) that runs each design
        and seed as one task: the same values as in this process (``"auto"`` settles are resolved first,
        by the same pilots, as tasks; each task then builds the stencil's common slot set and
        packings itself; a tripped health flag re-runs the whole stencil with the documented
        settings, as here)."""
        designs = [tuple(float(v) for v in x) for x in designs]
        if client is not None:
            return self._cluster_stencil(designs, client)
        if self.plain:
            return self._plain_stencil(designs)
        return self._batch_stencil(designs)

    # -- the one-point dissipation path -------------------------------------------------------
    def _plain_design(self, prep, x, tot) -> tuple:
        """(values (S,), capped, count) of design ``x`` from its per-seed totals."""
        n_eff, _, capped = design_counts(prep, x)
        vals = self._values(np.asarray(per_cycle(prep, np.asarray(tot))), None, None, None,
                            self.added_mass_g(x, n_eff))
        return vals, capped, n_eff

    def _plain_values(self, rows, steady, settle_s) -> StencilValues:
        per_point = np.stack([r[0] for r in rows])[None]
        return StencilValues(per_point, per_point[0], None, float(settle_s),
                             tuple(r[1] for r in rows), tuple(r[2] for r in rows), (steady,))

    def _plain_stencil(self, designs) -> StencilValues:
        win: list = []
        prep, tots = run_stencil(self.spec, designs, what="finite-difference stencil", windows=win)
        rows = [self._plain_design(prep, x, tot) for x, tot in zip(designs, tots)]
        steady = window_stationarity(prep, win[0]).steady if win else None
        return self._plain_values(rows, steady, prep.settle_s)

    # -- the batch over operating points ------------------------------------------------------
    def _batch_design(self, batch, x, ev, a2e) -> tuple:
        """(values (Q, S), carrier ∫a² dt (Q, S), capped, count) of design ``x``."""
        q_n, s_n = np.shape(ev.per_seed_J)  # the seeds this evaluation ran
        vals, a2_all = np.empty((q_n, s_n)), np.zeros((q_n, s_n))
        mass = self.added_mass_g(x, ev.n_particles)
        for q in range(q_n):
            a2 = ev.carrier_a2_per_seed[q] if ev.carrier_a2_per_seed is not None else None
            if a2 is not None:
                a2_all[q] = a2
            per_cycle_J = ev.per_seed_J[q] * (batch.preps[q].mesh_period
                                              / batch.preps[q].measured_time)
            vals[q] = self._values(per_cycle_J, a2, ev.measured_s, a2e[q], mass)
        return vals, a2_all, ev.capped, ev.n_particles

    def _batch_steady(self, ev) -> tuple:
        """The centre's window stationarity per point (a carrier objective: and the carrier's)."""
        steady = tuple(None if ev.window is None else w.steady for w in ev.window or ())
        if OBJECTIVES[self.objective].carrier and ev.carrier_window is not None and steady:
            # a carrier objective counts only when the carrier's vibration is steady as well
            steady = tuple(_both(d, c.steady) for d, c in zip(steady, ev.carrier_window))
        return steady or (None,) * len(self.points)

    def _batch_values(self, rows, steady, settle_s, measured_s, a2e) -> StencilValues:
        per_point = np.stack([r[0] for r in rows], axis=1)  # (Q, P, S)
        a2_all = np.stack([r[1] for r in rows], axis=1)
        samples, active = self._aggregate(per_point, a2_all, a2e, measured_s)
        return StencilValues(per_point, samples, active, float(settle_s),
                             tuple(r[2] for r in rows), tuple(r[3] for r in rows), steady)

    def _empty_a2_for(self, batch) -> list:
        if OBJECTIVES[self.objective].carrier:
            return self._empty_a2(batch)
        return [None] * len(self.points)

    def _batch_stencil(self, designs) -> StencilValues:
        from gearpd_jax.design.batch import evaluate_speeds, prepare_speeds, speed_settings

        settings = speed_settings(self.spec, self.points, designs[0])
        extra = 4
        for attempt in (0, 1):
            batch = prepare_speeds(self.spec, self.points, designs, settings=settings,
                                   extra_capacity=extra)
            try:
                evs = [evaluate_speeds(self.spec, self.points, *entries, batch=batch, devices=1,
                                       **kw)
                       for entries, kw in map(design_arguments, designs)]
            except FloatingPointError:
                if attempt:
                    raise
                # the documented re-run (objective.rerun_settings): more head-room, half cadence
                settings, extra = _rerun_batch_settings(settings)
                continue
            break
        a2e = self._empty_a2_for(batch)
        rows = [self._batch_design(batch, x, ev, a2e) for x, ev in zip(designs, evs)]
        return self._batch_values(rows, self._batch_steady(evs[0]), evs[0].settle_s,
                                  evs[0].measured_s, a2e)

    # -- on a cluster -------------------------------------------------------------------------
    def _cluster_plain(self, designs, client, x64: bool) -> StencilValues:
        """One task per design and seed; the seeds' values in the ensemble's order."""
        from gearpd_jax.design.objective import block_stationarity

        items = [(j, s) for j in range(len(designs)) for s in range(len(self.spec.seeds))]
        outs = _stencil_tasks(client, _plain_task, items, ({"rerun": False}, {"rerun": True}),
                              problem=self, designs=designs, x64=x64)
        seeds = range(len(self.spec.seeds))
        rows = []
        for j in range(len(designs)):
            first = outs[(j, 0)]["row"]
            rows.append((np.concatenate([outs[(j, s)]["row"][0] for s in seeds]),) + first[1:])
        centre = [outs[(0, s)]["window"] for s in seeds]
        steady = None
        if centre[0] is not None:
            steady = block_stationarity(np.concatenate(centre), *outs[(0, 0)]["clock"]).steady
        return self._plain_values(rows, steady, outs[(0, 0)]["settle_s"])

    def _cluster_batch(self, designs, client, x64: bool) -> StencilValues:
        """One task per design and seed of a stencil over operating points; the seeds' values
        in the ensemble's order, each point's stationarity tested on the whole ensemble."""
        from gearpd_jax.design.batch import CARRIER_UNIT, speed_settings
        from gearpd_jax.design.objective import block_stationarity

        settings = speed_settings(self.spec, self.points, designs[0])  # a fixed settle: no pilot
        rerun, rerun_extra = _rerun_batch_settings(settings)
        items = [(j, s) for j in range(len(designs)) for s in range(len(self.spec.seeds))]
        outs = _stencil_tasks(client, _batch_task, items,
                              ({"settings": settings, "extra": 4},
                               {"settings": rerun, "extra": rerun_extra}),
                              problem=self, designs=designs, x64=x64)
        seeds = range(len(self.spec.seeds))
        rows = []
        for j in range(len(designs)):
            parts = [outs[(j, s)]["row"] for s in seeds]
            rows.append((np.concatenate([p[0] for p in parts], axis=1),
                         np.concatenate([p[1] for p in parts], axis=1)) + parts[0][2:])
        c = outs[(0, 0)]
        steady: tuple = (None,) * len(self.points)
        if c["window"] is not None:
            win = np.concatenate([outs[(0, s)]["window"] for s in seeds], axis=1)  # (Q, S, B)
            steady = tuple(block_stationarity(w, *clk).steady
                           for w, clk in zip(win, c["clocks"]))
            if OBJECTIVES[self.objective].carrier and c["carrier_window"] is not None:
                cw = np.concatenate([outs[(0, s)]["carrier_window"] for s in seeds], axis=1)
                steady = tuple(_both(d, block_stationarity(w, b, cy, rev, unit=CARRIER_UNIT).steady)
                               for d, w, (b, cy, rev) in zip(steady, cw, c["clocks"]))
        return self._batch_values(rows, steady, c["settle_s"], c["measured_s"], c["a2e"])

    def _cluster_stencil(self, designs, client) -> StencilValues:
        import jax

        from gearpd_jax import cluster
        from gearpd_jax.design.batch import _spec_at

        x64 = bool(jax.config.read("jax_enable_x64"))
        spec = self.spec
        if isinstance(spec.settle, str):  # "auto": the pilots first, as tasks (one per point)
            specs = [spec] if self.plain else [_spec_at(spec, p) for p in self.points]
            settles = dict(cluster.as_completed(client, _pilot_task, specs, design=designs[0],
                                                x64=x64))
            spec = dataclasses.replace(spec, settle=max(settles.values()))
        problem = dataclasses.replace(self, spec=spec)
        if self.plain:
            return problem._cluster_plain(designs, client, x64)
        return problem._cluster_batch(designs, client, x64)

    def _empty_a2(self, batch) -> list:
        """∫a_e² dt of the carrier without particles over each point's window (Eq. 17)."""
        import jax.numpy as jnp

        from gearpd_jax.dem.carrier import empty_carrier_a2
        from gearpd_jax.simulation import _empty_a2_jit

        out = []
        for prep in batch.preps:
            m = prep.model
            steps = prep.model.rebuild_every
            out.append(float(_empty_a2_jit(empty_carrier_a2)(
                m.carrier, m.excitation, m.cavity.pitch_radius, m.dt, jnp.zeros_like(m.dt),
                int(prep.meas_blocks * steps), int(prep.settle_blocks * steps))))
        return out

    def _aggregate(self, per_point, a2=None, a2e=None, window_s=None):
        if len(self.points) == 1:
            return per_point[0], None
        if self.aggregate == "pooled" and self.objective == "damping-effect":
            # Eq. 17 over the points' windows together: 1 − Σ∫a_p² / Σ∫a_e²
            return 1.0 - a2.sum(axis=0) / float(np.sum(a2e)), None
        if self.aggregate == "pooled" and self.objective == "carrier-rms":
            return np.sqrt(a2.mean(axis=0) / window_s), None
        if self.aggregate in ("mean", "pooled"):
            return per_point.mean(axis=0), None
        centre = per_point[:, 0].mean(axis=1)  # (Q,) ensemble means of the centre design
        active = int(np.argmin(self.sense * centre))
        return per_point[active], active

    def summarise(self, sv: StencilValues, k: int = 0) -> dict:
        """Design ``k`` of a stencil: the aggregate value and its s.e., the per-point values,
        the mass and the constraint status (the ``optimum`` block of a result)."""
        agg = sv.samples[k]
        pts = []
        for q, (rpm, lc) in enumerate(self.points):
            v = sv.per_point[q, k]
            pts.append({"rpm": rpm, "load_class": lc, "value": float(v.mean()),
                        "stderr": stderr_of_mean(v), "steady": sv.steady[q] if q < len(sv.steady) else None})
        if self.aggregate == "worst" and len(self.points) > 1:
            means = sv.per_point[:, k].mean(axis=1)
            q = int(np.argmin(self.sense * means))
            value, se = float(means[q]), stderr_of_mean(sv.per_point[q, k])
        else:
            value, se = float(agg.mean()), stderr_of_mean(agg)
        return {"value": value, "stderr": se, "points": pts}

    def constraint(self, design: dict, n_particles: float) -> dict:
        """The mass budget's status at ``design`` with ``n_particles`` spheres per hole, and,
        for a hole design, the gear material around the hole (``ligaments_mm``, the minimum
        ``min_rim_mm``)."""
        mass = self.added_mass_g(design, n_particles)
        out: dict[str, Any] = {"added_mass_g": mass, "max_added_mass_g": self.max_added_mass_g}
        if any(v in design for v in HOLE_VARIABLES):
            out["ligaments_mm"] = self.ligaments(design)
            out["min_rim_mm"] = self.rim_mm
        if self.max_added_mass_g is None:
            out["status"] = "unconstrained"
        else:
            hi = self.fill_bounds(design)[1]
            active = design["fill"] >= hi * (1 - 1e-9) and hi < BOUNDS["fill"][1]
            out["status"] = ("active (fill on the budget's bound)" if active else
                             "satisfied") if mass <= self.max_added_mass_g * (1 + 1e-9) else "violated"
            out["fill_upper_bound"] = hi
        return out


__all__ = ["AGGREGATES", "OBJECTIVES", "DesignProblem", "Objective", "StencilValues"]

#: What the mass budget's projection lowers, in this order (the first varied one).
_MASS_VARIABLES = ("fill", "density", "hole_depth", "hole_diameter")


@functools.lru_cache(maxsize=16)
def _gear(preset_name: str, n_holes: int):
    """The preset's gear with ``n_holes`` holes of no size: the geometry the rim is measured
    in (bore, root circle, face width, hole count); the hole's size is the design's."""
    from gearpd_jax.gear.torsional import preset  # noqa: PLC0415

    gear = preset(preset_name).gear
    return dataclasses.replace(gear, hole_diameter=jnp.zeros_like(gear.hole_diameter),
                               n_holes=n_holes)


def _rerun_batch_settings(settings: dict) -> tuple[dict, int]:
    """The batch's documented re-run (objective.rerun_settings): more head-room, half cadence."""
    return (dict(settings, rebuild_every=rerun_cadence(settings["rebuild_every"])),
            RERUN_EXTRA_CAPACITY)


def _stencil_tasks(client, task, items, attempts, **kw) -> dict:
    """``task(item, **kw, **attempts[0])`` for every item of a stencil, one cluster task each;
    when any task reports a tripped health flag (``{"error": message}``), the whole stencil again
    with the next attempt's settings (the documented re-run), as in one process. Returns
    ``{item: result}``; raises ``FloatingPointError`` when the last attempt trips too."""
    from gearpd_jax import cluster

    failed: list = []
    for again in attempts:
        done = cluster.as_completed(client, task, items, **kw, **again)
        outs = {items[i]: r for i, r in done}
        failed = [outs[k]["error"] for k in items if "error" in outs[k]]
        if not failed:
            return outs
    raise FloatingPointError(failed[0])


# A worker keeps the preparation of the stencil it last ran: the tasks of one stencil that land
# on one worker build its slot set, packings and compiled program once.
_WORKER_PREP: dict = {}


def _worker_prepared(key, make):
    if key not in _WORKER_PREP:
        _WORKER_PREP.clear()
        _WORKER_PREP[key] = make()
    return _WORKER_PREP[key]


def _pilot_task(spec: DesignSpec, *, design, x64: bool) -> float:
    """A cluster task: the settle ``"auto"`` stands for at ``design`` (:func:`pilot_settle`)."""
    from gearpd_jax.cluster import worker_setup
    from gearpd_jax.design.objective import pilot_settle

    worker_setup(x64)
    return pilot_settle(spec, design)


def _plain_task(item, *, problem: DesignProblem, designs, rerun: bool, x64: bool) -> dict:
    """A cluster task: seed ``s`` of design ``j`` (``item = (j, s)``) of a one-point stencil, on
    the stencil's common preparation (every seed's packing built, the slot set and pair-list
    template of the whole ensemble; ``rerun``: with
    :func:`~gearpd_jax.design.objective.rerun_settings`, as ``run_stencil``'s second attempt);
    a tripped health flag comes back as ``{"error": message}`` (the message counts this task's
    members)."""
    import jax.numpy as jnp

    from gearpd_jax.cluster import worker_setup
    from gearpd_jax.design.objective import (
        check_bad,
        jitted_ensemble,
        prepare,
        rerun_settings,
        window_clock,
    )

    worker_setup(x64)
    j, s = item

    def make():
        prep = prepare(problem.spec, designs)
        if rerun:
            prep = prepare(problem.spec, designs, n_slots=prep.model.n, **rerun_settings(prep))
        return prep

    prep = _worker_prepared(("plain", repr(problem), tuple(designs), rerun), make)
    one = prep._replace(pos=prep.pos[s:s + 1])  # the ensemble of this seed alone
    out = jitted_ensemble(one)(one, jnp.asarray(designs[j], float))
    try:
        check_bad(np.asarray(out[1]), "finite-difference stencil")
    except FloatingPointError as e:
        return {"error": str(e)}
    return {"row": problem._plain_design(prep, designs[j], np.asarray(out[0])),
            "window": np.asarray(out[2]) if j == 0 and len(out) > 2 else None,
            "clock": window_clock(prep), "settle_s": float(prep.settle_s)}


def _batch_task(item, *, problem: DesignProblem, designs, settings: dict, extra: int,
                x64: bool) -> dict:
    """A cluster task: seed ``s`` of design ``j`` (``item = (j, s)``) of a stencil over operating
    points, on the stencil's common batch preparation (every seed's packing, one slot set); a
    tripped health flag comes back as ``{"error": message}``."""
    from gearpd_jax.cluster import worker_setup
    from gearpd_jax.design.batch import SpeedBatch, evaluate_speeds, prepare_speeds
    from gearpd_jax.design.objective import window_clock

    worker_setup(x64)
    spec, points = problem.spec, problem.points
    j, s = item

    def make():
        batch = prepare_speeds(spec, points, designs, settings=settings, extra_capacity=extra)
        return batch, problem._empty_a2_for(batch)

    batch, a2e = _worker_prepared(("batch", repr(problem), tuple(designs), repr(settings), extra),
                                  make)
    one = SpeedBatch(batch.rpms, [p._replace(pos=p.pos[s:s + 1]) for p in batch.preps],
                     batch.models, batch.settings)  # the ensemble of this seed alone
    x = designs[j]
    try:
        entries, kw = design_arguments(x)
        ev = evaluate_speeds(spec, points, *entries, batch=one, devices=1, **kw)
    except FloatingPointError as e:
        return {"error": str(e)}
    centre = j == 0
    return {"row": problem._batch_design(batch, x, ev, a2e), "settle_s": float(ev.settle_s),
            "measured_s": float(ev.measured_s), "a2e": a2e,
            "window": ev.window_per_seed if centre else None,
            "carrier_window": ev.carrier_window_per_seed if centre else None,
            "clocks": [window_clock(p) for p in batch.preps]}
